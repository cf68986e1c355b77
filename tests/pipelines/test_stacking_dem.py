"""The quick stacking step (pipelines.campaign.stacking): space-filling design, surface,
bounded optimum, confirmation, intervals and the identifiability statement.

The DEM pile is replaced here by a stand-in with the quick DEM pile's measured behaviour
(docs/virtual_tests.md, Stacking): an angle that grows with stalk-stalk static and rolling
friction and hardly feels the stalk-steel rolling friction, plus a seed-dependent offset
(another filling, another pile). Its truth is known, so the step's answers can be checked.
One real quick DEM pile is run in tests/kgsim/experiments/test_pile_quick.py.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pipelines.campaign import load_campaign, run_campaign
from pipelines.campaign.stacking import height_ratio, pile_row

TRUTH = {"stalk_stalk_csf": 0.393, "stalk_stalk_crf": 0.072, "stalk_steel_crf": 0.144}


def angle_of(p: dict, seed: int) -> float:
    # 20 deg at the truth; +12 deg over the csf box, +8 over the crf box, ~0 for steel crf
    off = 0.4 * math.sin(3.7 * seed + 1.0)          # seed scatter (a different filling)
    return (20.0 + 30.0 * (p["stalk_stalk_csf"] - 0.393) + 42.0 * (p["stalk_stalk_crf"] - 0.072)
            + 0.5 * (p["stalk_steel_crf"] - 0.144) + off)


class FakePile:
    version = "fake-pile-1"
    effects = ()

    def __call__(self, spec):
        if spec.test != "pile":
            raise AssertionError("only the stacking step runs here")
        a = angle_of(spec.params, spec.seed)
        return {"angle_deg": a + 0.2, "angle_left_deg": a - 0.5, "angle_right_deg": a + 0.9,
                "angle_views_mean_deg": a,
                "funnel_empty_s": 1.0 + 0.8 * spec.params["stalk_stalk_csf"],
                "height_ratio": 0.3 + 0.5 * spec.params["stalk_stalk_crf"]}


def _campaign():
    camp = load_campaign(None)      # the paper's file for parameters; keep only stacking
    raw = dict(camp.raw)
    from pipelines.calibration import default_campaign
    dem = load_campaign(default_campaign()).raw
    raw["steps"] = [s for s in dem["steps"] if s["name"] == "stacking"]
    raw["parameters"] = dem["parameters"]
    raw["quick"] = dem["quick"]
    raw["identifiability"] = {"enabled": True}
    return raw


def test_quick_stacking_step_reproduces_lab_angle_and_says_what_is_pinned(tmp_path):
    lab_angle = angle_of(TRUTH, 0)       # the lab's pile: seed 0, not used by the design
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": lab_angle, "std": 0.6, "n": 8}])
    res = run_campaign(lab, FakePile(), _campaign(), out_dir=tmp_path, quick=True, workers=0,
                       progress=False)
    t = res.tables
    design = t["1_stacking_design"]
    # 8 LHS points + the centre on the design seed, the centre again on a second seed; the
    # lab's seed (0) is never used
    assert len(design) >= 10 and 0 not in set(design["seed"])
    assert (design["seed"] == 1).sum() >= 9
    conf = t["1_stacking_confirm_runs"]
    rounds = t["1_stacking_confirm_rounds"]
    cal = rounds[rounds["calibrated_set"]].iloc[0]
    # replicates on fresh seeds (neither the design's nor the lab's), mean within 0.5 deg
    assert not ({0, 1, 2} & set(conf["seed"])) and cal["n_sim"] >= 3
    runs = conf[conf["kind"] == f"confirm{int(cal['round'])}"]["angle_views_mean_deg"]
    assert cal["sim_mean"] == pytest.approx(runs.mean())
    assert abs(cal["sim_mean"] - lab_angle) <= 0.5 and bool(cal["within_tolerance"])
    assert cal["sim_ci95_low"] < cal["sim_mean"] < cal["sim_ci95_high"]
    assert any("(confirmation)" in w and "95 % CI" in w for w in res.warnings)
    opt = t["1_stacking_optimum"].set_index("factor")
    # stalk-steel rolling friction has no effect on this angle: its interval is the whole box
    assert not bool(opt.loc["stalk_steel_crf", "pinned_by_data"])
    assert opt.loc["stalk_steel_crf", "high95"] - opt.loc["stalk_steel_crf", "low95"] > 0.25
    # every truth lies in its 95 % interval
    for f, v in TRUTH.items():
        assert opt.loc[f, "low95"] - 1e-9 <= v <= opt.loc[f, "high95"] + 1e-9, f
    # the calibrated set is on the solution surface (the angle, not the parameters)
    p = {f: res.parameters[f].value for f in TRUTH}
    assert abs(angle_of(p, 1) - lab_angle) < 0.6
    assert any("does not pin down" in w and "stalk_steel_crf" in w for w in res.warnings)
    # the design's sensitivities include what only the simulation sees (funnel time)
    sens = t["1_stacking_sensitivity"].set_index("observable")
    assert sens.loc["funnel_empty_s", "stalk_stalk_csf"] > 0.05
    assert not bool(sens.loc["funnel_empty_s", "in_lab_media"])
    # no separate screening design for a space-filling step
    assert "1_stacking_screening" not in t
    assert res.n_simulations == len(design.drop_duplicates(
        ["seed", "stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf"])) + len(conf)


def test_height_ratio_of_a_triangle():
    x = np.linspace(-100, 100, 201)
    h = np.clip(50 - 0.5 * np.abs(x), 0, None)      # apex 50 mm, toe at +-100 mm
    # half width at 15 % of the height: 85 mm -> 50 / 85
    assert height_ratio(x, h) == pytest.approx(50 / 85, rel=0.02)
    assert math.isnan(height_ratio(None, None))


def test_pile_row_carries_sim_only_values():
    from kgvision.records import PileRecord
    x = np.linspace(-100, 100, 201)
    rec = PileRecord(run_id="s", source="sim", angle_left_deg=20.0, angle_right_deg=22.0,
                     angle_deg=21.0, profile_x=x, profile_h=np.clip(50 - 0.5 * np.abs(x), 0, None),
                     provenance={"funnel_empty_s": 1.25, "angle_views_mean_deg": 20.5,
                                 "n_fell_off": 3})
    row = pile_row(rec)
    assert row["angle_deg"] == 21.0 and row["funnel_empty_s"] == 1.25
    assert row["angle_views_mean_deg"] == 20.5 and row["n_fell_off"] == 3.0
    assert row["height_ratio"] == pytest.approx(50 / 85, rel=0.02)


def test_funnel_time_from_a_video_pins_static_friction(tmp_path):
    # a lab that also timed the funnel (pile/funnel_empty_s): a second equation; in the
    # stand-in the funnel time depends on stalk-stalk static friction only
    lab_angle = angle_of(TRUTH, 0)
    lab = pd.DataFrame([
        {"test": "pile", "observable": "angle_deg", "condition": "", "mean": lab_angle,
         "std": 0.6, "n": 8},
        {"test": "pile", "observable": "funnel_empty_s", "condition": "",
         "mean": 1.0 + 0.8 * TRUTH["stalk_stalk_csf"], "std": 0.01, "n": 4}])
    res = run_campaign(lab, FakePile(), _campaign(), out_dir=tmp_path, quick=True, workers=0,
                       progress=False)
    csf = res.parameters["stalk_stalk_csf"]
    assert csf.pinned_by_data and abs(csf.value - TRUTH["stalk_stalk_csf"]) < 0.03
    assert csf.interval[0] <= TRUTH["stalk_stalk_csf"] <= csf.interval[1]
    assert not res.parameters["stalk_steel_crf"].pinned_by_data
    assert any("pins stalk_stalk_csf" in w for w in res.warnings)


def test_a_jammed_funnel_is_not_a_pile_result():
    from kgvision.records import PileRecord
    rec = PileRecord(run_id="s", source="sim", angle_deg=8.0, flags=("funnel_jammed",),
                     provenance={"n_in_funnel": 134, "n_stalks": 200})
    with pytest.raises(RuntimeError, match="134 of 200"):
        pile_row(rec)


def test_quick_stacking_anova_matches_least_squares():
    """The quick step's ANOVA (statsmodels, type II) against a direct least-squares check."""
    import numpy as np
    from pipelines.campaign.stacking import _anova, _surface
    rng = np.random.default_rng(3)
    Z = rng.uniform(-1, 1, size=(12, 3))
    y = 25.0 + 4.0 * Z[:, 0] + 1.0 * Z[:, 1] + rng.normal(0, 0.5, 12)
    a = _anova(Z, y, ["csf", "crf", "steel_crf"]).set_index("source")
    res, build = _surface(Z, y)           # the model the step chose (linear or + squares)
    X = build(Z)
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    sse = float(np.sum((y - X @ beta) ** 2))
    assert abs(a.loc["residual", "sum_sq"] - sse) < 1e-9 * max(sse, 1)
    assert a.loc["residual", "df"] == 12 - X.shape[1]
    assert abs(a.loc["total", "sum_sq"] - np.sum((y - y.mean()) ** 2)) < 1e-9
    # type II SS of a factor = SSE without its column - SSE with it
    Xr = np.delete(X, 1, axis=1)
    br, *_ = np.linalg.lstsq(Xr, y, rcond=None)
    ss1 = float(np.sum((y - Xr @ br) ** 2)) - sse
    assert abs(a.loc["csf", "sum_sq"] - ss1) < 1e-8
    assert a.loc["csf", "p"] < 1e-4 and a.loc["steel_crf", "p"] > 0.01
