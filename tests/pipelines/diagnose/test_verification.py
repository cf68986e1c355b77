"""Verification rows that know their power (pipelines.verification)."""
import math

import pandas as pd
import pytest

from pipelines.verification import decide, decide_row, summary


def test_two_runs_against_a_wide_spread_cannot_tell():
    # the demo's throw: 8 bench throws spread 244-664 mm (sd ~150 mm, u of the mean ~53 mm),
    # 2 simulated throws 23 % off: the interval of the difference holds 0
    r = decide_row(bench=450.0, bench_u=53.0, simulation=553.0, sim_std=150.0, n_sim=2)
    assert r["decision"] == "cannot tell"
    assert r["rel_diff_lo_pct"] < 0 < r["rel_diff_hi_pct"]
    # the simulated mean is known as well as the bench's after sd^2 / u^2 = 8 runs
    assert r["n_sim_needed"] == math.ceil(150.0 ** 2 / 53.0 ** 2)
    assert "too few runs" in r["why"]


def test_precise_rows_decide():
    agree = decide_row(100.0, 0.5, 100.8, 1.0, 20)
    assert agree["decision"] == "agrees"
    assert agree["diff_u"] == pytest.approx(math.hypot(0.5, 1.0 / math.sqrt(20)))
    differ = decide_row(100.0, 0.5, 110.0, 1.0, 20)
    assert differ["decision"] == "differs"
    assert differ["rel_diff_lo_pct"] > 0


def test_one_simulated_run_uses_the_bench_scatter_or_says_unknown():
    assert decide_row(100.0, 0.5, 100.2, float("nan"), 1)["decision"] == "cannot tell"
    # with the bench's repeat count, its trial scatter (0.5 * sqrt(16) = 2) is the
    # simulated run's: u = hypot(0.5, 2) = 2.06, interval -3.8..+4.3 %: within 5 %
    r = decide_row(100.0, 0.5, 100.2, float("nan"), 1, bench_n=16)
    assert r["diff_u"] == pytest.approx(math.hypot(0.5, 2.0))
    assert r["decision"] == "agrees"


def test_table_and_summary():
    t = pd.DataFrame({"bench": [450.0, 100.0], "bench_u": [53.0, 0.5],
                      "simulation": [553.0, 110.0], "simulation_std": [150.0, 1.0],
                      "n_sim": [2, 20]})
    out = decide(t)
    assert list(out["decision"]) == ["cannot tell", "differs"]
    assert summary(out).startswith("verification: 1 differs, 1 cannot tell of 2 rows")
