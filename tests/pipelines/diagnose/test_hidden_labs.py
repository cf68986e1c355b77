"""kg diagnose on lab folders made by the DEM with a hidden effect (sample_media/hidden_*).

The folders' media are measured by kgvision (once per folder for the whole module), the
diagnosis sees only the measurements and the paper's calibrated parameters, never the truth
below (which is how the folders were made, see docs/worked_example.md):

  hidden_1: kg synth --hidden quadratic_drag:cd=2 --tests throw --small --seed 3
  hidden_2: kg synth --hidden viscoelastic_restitution:x_ref=0.02 --tests bounce --small --seed 3
  hidden_3: kg synth --hidden air_jet:U0=8 --tests throw --small --seed 3
  hidden_4: kg synth --hidden none --tests throw,bounce --small --seed 4
  hidden_5: kg synth --hidden magnus_lift:c_m=4 --tests throw --small --seed 5 (not a candidate)
  hidden_6: kg synth --hidden cohesion:k_coh=6e5 --tests bounce --small --seed 6
"""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from kgsim.effects import EFFECTS
from kgsim.experiments import Params
from pipelines.diagnosis import run_diagnosis
from pipelines.effects_library import LIBRARY
from pipelines.models import measure_or_reuse

SAMPLES = Path(__file__).resolve().parents[3] / "sample_media"


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            out = tmp_path_factory.mktemp(name)
            cache[name] = measure_or_reuse(SAMPLES / name, out, progress=False)
        return cache[name]
    return get


@pytest.fixture(scope="module")
def diagnosed(measured):
    cache = {}

    def get(name):
        if name not in cache:
            table, traj = measured(name)
            cache[name] = run_diagnosis(table, traj, Params())[0]
        return cache[name]
    return get


@pytest.mark.parametrize("folder, effect, param, truth, rel", [
    ("hidden_1", "quadratic_drag", "cd", 2.0, 0.15),
    ("hidden_3", "air_jet", "U0", 8.0, 0.15),
])
def test_hidden_throw_effect_is_ranked_first(diagnosed, folder, effect, param, truth, rel):
    d = diagnosed(folder)
    names = [r["effect"] for r in d.ranked]
    # every candidate that can change a throw was tried, the truth came first
    assert set(names) == {"quadratic_drag", "linear_drag", "power_drag", "air_jet",
                          "outlet_jet"}
    best = d.ranked[0]
    assert d.status == "found"
    # the family of the same physics fits as well with one parameter more: the fixed form,
    # the simpler, is named
    assert best["effect"] == effect and d.missing_effect == effect
    assert best["error_removed_frac"] >= 0.7
    assert best["error_after"] < 0.3 * best["error_before"]
    assert best["delta_bic"] < -6 and best["p_value"] < 0.01
    assert best["parameters"][param] == pytest.approx(truth, rel=rel)
    # the best candidate of another physics explains clearly less
    other = [r for r in d.ranked if r["physics"] != best["physics"]]
    assert other[0]["delta_bic"] > best["delta_bic"] + 10
    assert d.verdict.startswith(f"Missing effect: {effect}.")


@pytest.mark.parametrize("folder, effect, param, lo, hi, trend", [
    # made with x_ref = 0.02 and k_coh = 6e5; the lab's e is read by the vision from 1.2 mm/px
    # frames, so the fits are looser than on the throws
    ("hidden_2", "viscoelastic_restitution", "x_ref", 0.005, 0.04, "grows"),
    ("hidden_6", "cohesion", "k_coh", 3e5, 9e5, "falls"),
])
def test_hidden_bounce_effect_is_ranked_first(diagnosed, folder, effect, param, lo, hi, trend):
    d = diagnosed(folder)
    assert {r["effect"] for r in d.ranked} == {"viscoelastic_restitution", "cohesion",
                                               "power_restitution"}
    best = d.ranked[0]
    truth = next(r for r in d.ranked if r["effect"] == effect)
    # the true physics first: the fixed form, or (a restitution falling with impact speed)
    # the restitution family, whose fitted law then says so
    assert best["physics"] == truth["physics"] and d.status == "found"
    assert d.missing_effect == best["effect"]
    if best["effect"] != effect:
        assert best["physics"] == "restitution" and "falling with impact speed" in best["shape"]
    assert best["error_removed_frac"] >= 0.7
    assert best["delta_bic"] < -6 and best["p_value"] < 0.01
    # the true form fitted to the lab gives the parameter it was made with
    assert lo < truth["parameters"][param] < hi and truth["delta_bic"] < -6
    # the restitution re-tuned with the effect returns to the one the lab was made with
    # (cohesion alone lowers e, so the baseline's re-fit had pulled it down to about 0.59)
    assert best["refitted_baseline"]["stalk_steel_cr"] == pytest.approx(0.656, abs=0.03)
    # another physics explains clearly less, or the verdict says the data cannot tell them
    # apart (cohesion and a restitution rising with impact speed look alike on five heights)
    other = [r for r in d.ranked if r["physics"] != best["physics"]]
    assert other[0]["delta_bic"] > best["delta_bic"] + 6 or (
        f"cannot tell it apart from {other[0]['effect']}" in d.verdict)
    # viscoelastic: e falls with impact speed, the model's error grows with height; cohesion:
    # slow impacts lose most, the error falls with height
    assert f"{trend} with release_height_mm" in d.verdict


def test_no_hidden_effect_reports_nothing(diagnosed, measured):
    table, _ = measured("hidden_4")
    assert set(table["test"]) == {"throw", "bounce"}      # both tests, one diagnosis
    d = diagnosed("hidden_4")
    assert d.status == "nothing_missing"
    assert d.missing_effect is None and d.ranked == []
    assert "no missing effect" in d.verdict
    assert d.baseline["n_failing"] == 0


def test_effect_outside_library_is_not_forced(diagnosed):
    assert "magnus_lift" not in LIBRARY and "magnus_lift" in EFFECTS
    d = diagnosed("hidden_5")
    assert d.status == "none_explains"
    assert d.missing_effect is None
    assert d.verdict.startswith("No candidate in the library explains the residual")
    assert "The residual's pattern:" in d.verdict
    # something is wrong and the diagnosis says so: failing observables, candidates tried
    assert d.baseline["n_failing"] > 5 and len(d.ranked) == 5
    assert not any(r["explains"] for r in d.ranked)


def test_folders_do_not_name_their_effect():
    names = [e.lower() for e in EFFECTS if e != "gravity"]
    words = names + ["drag", "jet", "magnus", "viscoelastic", "cohesion", "hidden_effect"]
    for k in range(1, 7):
        folder = SAMPLES / f"hidden_{k}"
        texts = [p.name.lower() for p in folder.rglob("*")]
        for f in ("runs.csv", "truth.csv"):
            texts.append((folder / f).read_text().lower())
            texts += [c.lower() for c in pd.read_csv(folder / f).columns]
        for w in words:
            assert not any(w in t for t in texts), (folder, w)
        assert {p.name for p in folder.iterdir()} <= {"runs.csv", "truth.csv", "throw",
                                                       "bounce"}


def test_compare_on_bounces_finds_the_trend_and_draws_the_series(measured, tmp_path):
    from pipelines.comparison import compare_lab
    from pipelines.comparison_figures import write_figures
    table, traj = measured("hidden_2")
    res, observed, model, pred = compare_lab(table, traj, Params())
    t = res.table
    assert set(t["quantity"]) == {"e"} and len(t) == 5
    # the calibrated model's e barely changes with height; the lab's falls (it was made with
    # a restitution falling with impact speed): the error grows with the release height
    tr = res.trends.set_index("condition").loc["release_height_mm"]
    # five heights, a law curved in height (e ~ v^-a) and u with the pooled repeat scatter:
    # the straight-line trend has p = 0.011, so it is asserted at 0.05, and the error must
    # grow with every step in height
    assert tr["slope"] > 0 and tr["p_value"] < 0.05
    e = t.assign(h=[float(c.split("=")[-1]) for c in t["condition"]]).sort_values("h")
    assert (np.diff(e["error"].to_numpy()) > 0).all()
    assert e["measured_mean"].iloc[0] - e["measured_mean"].iloc[-1] > 0.03
    assert abs(e["predicted"].iloc[0] - e["predicted"].iloc[-1]) < 0.01
    paths = write_figures(tmp_path / "fig", res, model, traj)
    assert {p.name for p in paths} >= {"parity.png", "bounce_series.png",
                                       "residual_vs_release_height_mm.png"}
