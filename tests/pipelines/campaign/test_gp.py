"""The Gaussian-process calibrator: the GP itself against known functions, and all six
parameters recovered on the analytic bench (the paper's calibrated set as the truth) with the
pile's funnel time and the throw's launch as extra observables, in under 100 runs, the same
calibration.json twice."""
from __future__ import annotations

import copy
import json
import tomllib

import numpy as np
import pytest

from pipelines.calibrate.surrogate import GP
from pipelines.campaign import run_campaign
from pipelines.campaign.analytic import PAPER_TARGETS, AnalyticBench, synthetic_lab
from pipelines.campaign.config import default_campaign_path
from pipelines.paper import CALIBRATED, PARAMETER_NAMES


def test_gp_interpolates_and_knows_where_it_does_not_know():
    rng = np.random.default_rng(0)
    Z = rng.uniform(0, 1, (25, 2))

    def f(z):
        return np.sin(3 * z[:, 0]) + 2 * z[:, 1]
    g = GP(Z, f(Z))
    Zt = rng.uniform(0.1, 0.9, (50, 2))
    m, v = g.predict(Zt)
    assert np.max(np.abs(m - f(Zt))) < 0.05
    # far outside the data its variance is larger than inside
    _, v_out = g.predict(np.array([[3.0, 3.0]]))
    assert v_out[0] > 10 * v.max()
    # noisy data: the nugget finds the noise
    y = f(Z) + 0.1 * rng.standard_normal(len(Z))
    Zb = np.vstack([Z, Z, Z])
    gb = GP(Zb, np.r_[y, f(Z) + 0.1 * rng.standard_normal(len(Z)),
                      f(Z) + 0.1 * rng.standard_normal(len(Z))])
    assert 0.05 < gb.noise_sd < 0.2
    with pytest.raises(ValueError, match="needs at least"):
        GP(Z[:3], f(Z[:3]))


TARGETS = PAPER_TARGETS + [("pile", "discharge_time_s", {})] + [
    ("throw", o, {"rpm": r}) for o in ("launch_speed_mps", "launch_angle_deg")
    for r in (400, 700)]


def _campaign():
    raw = tomllib.loads(default_campaign_path().read_text())
    raw = copy.deepcopy(raw)
    raw["campaign"]["calibrators"] = ["gp"]
    raw["identifiability"] = {"enabled": False}
    raw["tests"]["slope"]["parameters"] = ["stalk_steel_csf", "stalk_steel_crf"]
    raw["gp"] = {"max_simulations": 100, "rounds": 2, "walkers": 16, "steps": 150,
                 "burn": 75}
    return raw


@pytest.fixture(scope="module")
def gp_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("gp")
    lab = synthetic_lab(targets=TARGETS)
    res = run_campaign(lab, AnalyticBench(), _campaign(), out, workers=0, progress=False)
    return res, out, lab


def test_gp_recovers_all_six_within_the_issue_tolerances(gp_run):
    res, out, _ = gp_run
    assert res.method == "gp"
    assert res.n_simulations <= 100
    inside = 0
    for n in PARAMETER_NAMES:
        p = res.parameters[n]
        lo, hi = p.interval
        assert abs(p.value - CALIBRATED[n]) < 0.03, (n, p)
        assert hi - lo <= 0.15 and p.pinned_by_data, (n, p)
        # a calibrated posterior misses by 4 sd once in 16,000
        assert abs(p.value - CALIBRATED[n]) <= 4 * p.uncertainty + 1e-3, (n, p)
        inside += lo - 1e-3 <= CALIBRATED[n] <= hi + 1e-3
    # 95 % intervals: 5 or 6 of 6 cover the truth with probability 0.97
    assert inside >= 5
    # which observable pinned which parameter, and the posterior's correlations
    assert any("stalk_steel_cr" in w and "pinned by" in w for w in res.warnings)
    corr = res.tables["gp_correlation"].set_index("parameter")
    assert np.allclose(np.diag(corr.to_numpy(float)), 1.0)
    d = json.loads((out / "calibration.json").read_text())
    assert d["simulations"] == res.n_simulations and d["method"] == "gp"


def test_gp_calibration_json_is_the_same_twice(gp_run, tmp_path):
    res, out, lab = gp_run
    run_campaign(lab, AnalyticBench(), _campaign(), tmp_path, workers=2, progress=False)
    assert (tmp_path / "calibration.json").read_bytes() == (out / "calibration.json").read_bytes()


def test_a_family_sets_its_own_design_size_and_runs_per_round(tmp_path):
    # [tests.NAME] initial_points / points_per_round: a scattering bench (the stalk row, the
    # pile) takes more runs a round than a deterministic one; 0 runs a round leaves a family
    # its design and the confirmation
    raw = _campaign()
    raw["gp"].update(rounds=1, walkers=16, steps=40, burn=20, stop_ratio=0.0)
    raw["tests"]["slope"].update(initial_points=5, points_per_round=0)
    raw["tests"]["pile"].update(points_per_round=3)
    lab = synthetic_lab(targets=TARGETS)
    res = run_campaign(lab, AnalyticBench(), raw, tmp_path, workers=0, progress=False)
    runs = res.tables["gp_runs"]
    per = runs.groupby("family").size()
    n_lab_levels = {"slope": 1, "pile": 1}
    assert per["slope"] == 5 + n_lab_levels["slope"]         # design + confirmation
    d_pile = len(raw["tests"]["pile"]["parameters"])
    assert per["pile"] == (2 * d_pile + 2) + 3 + n_lab_levels["pile"]


def test_a_later_stage_is_designed_inside_what_the_earlier_stages_leave(tmp_path):
    # [tests.pile] stage = 2: the pile's design comes after the slope and the drops have run,
    # over their posterior's mean +- 4 sd; the slope pins stalk-steel static friction, so the
    # pile's design spans a sliver of its box, while the stacking parameters only the pile
    # sees keep their whole box
    raw = _campaign()
    raw["gp"].update(rounds=0, walkers=16, steps=60, burn=30)
    raw["tests"]["pile"]["stage"] = 2
    lab = synthetic_lab(targets=TARGETS)
    res = run_campaign(lab, AnalyticBench(), raw, tmp_path, workers=0, progress=False)
    runs = res.tables["gp_runs"].query("family == 'pile'")
    box = res.tables["gp_design_stages"].iloc[0]
    lo, hi = raw["parameters"]["stalk_steel_csf"]["bounds"]
    csf_runs = lo + (hi - lo) * runs["stalk_steel_csf"].to_numpy(float)
    assert box["stalk_steel_csf_hi"] - box["stalk_steel_csf_lo"] < 0.1 * (hi - lo)
    assert (csf_runs >= box["stalk_steel_csf_lo"] - 1e-9).all()
    assert (csf_runs <= box["stalk_steel_csf_hi"] + 1e-9).all()
    assert box["stalk_steel_csf_lo"] - 1e-9 <= CALIBRATED["stalk_steel_csf"] \
        <= box["stalk_steel_csf_hi"] + 1e-9
    for n in ("stalk_stalk_csf", "stalk_stalk_crf"):
        a, b = raw["parameters"][n]["bounds"]
        assert box[f"{n}_lo"] == pytest.approx(a) and box[f"{n}_hi"] == pytest.approx(b)
    # and the stacking parameters are still recovered
    for n in ("stalk_steel_csf", "stalk_stalk_csf", "stalk_stalk_crf"):
        p = res.parameters[n]
        assert abs(p.value - CALIBRATED[n]) < 0.03, (n, p)


def test_a_stage_that_is_not_a_positive_integer_is_named(tmp_path):
    from kgvision.errors import UserError
    raw = _campaign()
    raw["tests"]["pile"]["stage"] = "two"
    with pytest.raises(UserError, match=r"\[tests.pile\] stage: expected a positive integer"):
        run_campaign(synthetic_lab(targets=TARGETS), AnalyticBench(), raw, tmp_path, workers=0,
                     progress=False)
