"""Parameter recovery on a synthetic-truth lab, both calibrators, through run_campaign."""
import json

import pytest

from pipelines.campaign import RunSpec, load_campaign, run_campaign
from pipelines.campaign.analytic import AnalyticBench, synthetic_lab
from pipelines.campaign.config import sweep_levels
from pipelines.paper import CALIBRATED, PARAMETER_NAMES

# truth: the paper's calibrated set; the lab is 5 noisy repeats of the analytic bench there
SWEPT = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr")
STACKING = ("stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal")
    res = run_campaign(synthetic_lab(), AnalyticBench(), None, out, workers=0, progress=False,
                       calibrators=["sequential", "joint"])
    return res, out


def _expected_sequential_runs(camp):
    n = 0
    for s in camp.steps:
        reps, conf = s.get("repeats", 1), s.get("confirm_repeats", 3)
        ncond = len(s.get("confirm_conditions") or [s.get("conditions", {})])
        if s["kind"] == "sweep":
            n += len(sweep_levels(s)) * reps + conf * ncond
        elif s["kind"] == "rsm":
            k = len(s["factors"])
            n += s["steepest_ascent"]["points"] * reps
            # the CCD is centred on the path's best point: its first centre run (same
            # parameters, same seed) is that path run, taken from the store, not rerun
            n += (2 ** k + 2 * k + s["ccd"]["centre_points"]) * reps + conf - reps
        else:
            n += conf * ncond
    return n


def test_sequential_recovers_the_swept_parameters(both):
    res, out = both
    assert res.method == "sequential"
    for n in SWEPT:
        p = res.parameters[n]
        assert abs(p.value - CALIBRATED[n]) < 0.01, (n, p.value)
        assert p.pinned_by_data and 0 < p.uncertainty < 0.01
        # the truth lies in the stated interval, widened for the lab's own sampling error
        assert p.interval[0] - 3 * p.uncertainty < CALIBRATED[n] < p.interval[1] + 3 * p.uncertainty
    # one pile angle cannot separate the three stacking parameters: said, with intervals
    for n in STACKING:
        p = res.parameters[n]
        assert not p.pinned_by_data and p.interval[0] < CALIBRATED[n] < p.interval[1]
    assert any("cannot separate" in w for w in res.warnings)
    conf = {(c["step"], c["condition"]): c for c in res.confirmation}
    pile = conf[("stacking", "")]
    assert abs(pile["sim_mean"] - pile["lab_mean"]) < 0.5
    # a noise-free pile at the calibrated set reproduces the lab angle within 0.5 deg
    exact = AnalyticBench(noise=0)(RunSpec("pile", {}, res.values()))["angle_deg"]
    assert abs(exact - pile["lab_mean"]) < 0.5
    assert res.n_simulations == _expected_sequential_runs(load_campaign()) == 128
    d = json.loads((out / "calibration.json").read_text())
    assert list(d["parameters"]) == list(PARAMETER_NAMES)
    for n in PARAMETER_NAMES:
        assert set(d["parameters"][n]) >= {"value", "uncertainty", "pinned_by_data", "interval"}
    prov = d["provenance"]
    assert len(prov["campaign_sha256"]) == 64 and prov["n_simulations"]["sequential"] == 128
    assert prov["n_simulations"]["screening"] == 9 and both[0].session["run_time_s"] > 0
    assert (out / "tables" / "4_stacking_anova.csv").is_file()
    assert (out / "tables" / "1_slope_fit.csv").is_file()


def test_joint_recovers_with_fewer_simulations(both):
    res, out = both
    joint = res.others["joint"]
    for n in SWEPT:
        p = joint.parameters[n]
        assert abs(p.value - CALIBRATED[n]) < 0.01, (n, p.value)
        assert p.pinned_by_data and abs(p.value - CALIBRATED[n]) < 4 * p.uncertainty + 0.003
    # the throws feel stalk-steel rolling friction: the joint fit pins it, the pile alone cannot
    p = joint.parameters["stalk_steel_crf"]
    assert p.pinned_by_data and abs(p.value - CALIBRATED["stalk_steel_crf"]) < 0.02
    assert not joint.parameters["stalk_stalk_csf"].pinned_by_data
    exact = AnalyticBench(noise=0)(RunSpec("pile", {}, joint.values()))["angle_deg"]
    lab_pile = [c for c in joint.confirmation if c["test"] == "pile"][0]["lab_mean"]
    assert abs(exact - lab_pile) < 0.5
    assert joint.n_simulations < 0.7 * res.n_simulations
    cmp = (out / "tables" / "calibrator_comparison.csv").read_text()
    assert "joint_value" in cmp and "n_simulations" in cmp
    d = json.loads((out / "calibration.json").read_text())
    assert d["other_calibrators"]["joint"]["n_simulations"] == joint.n_simulations
    print(f"\nsequential {res.n_simulations} runs, joint {joint.n_simulations} runs")
    for n in PARAMETER_NAMES:
        s, j = res.parameters[n], joint.parameters[n]
        print(f"{n:16s} true {CALIBRATED[n]:.3f}  seq {s.value:.4f}+-{s.uncertainty:.4f}"
              f"  joint {j.value:.4f}+-{j.uncertainty:.4f}")


def test_beyond_the_paper_a_second_pile_observable_pins_the_stacking_set(tmp_path):
    """With the funnel's emptying time next to the pile angle (and the throws for stalk-steel
    rolling friction) the joint fit pins all six parameters; the screening says what the
    two pile observables alone cannot separate."""
    from pipelines.campaign.analytic import PAPER_TARGETS
    lab = synthetic_lab(targets=PAPER_TARGETS + [("pile", "discharge_time_s", {})])
    res = run_campaign(lab, AnalyticBench(), None, tmp_path, workers=0, progress=False,
                       calibrators=["joint"])
    for n, p in res.parameters.items():
        assert p.pinned_by_data, n
        assert abs(p.value - CALIBRATED[n]) < max(3 * p.uncertainty, 0.005), (n, p.value)
    assert abs(res.parameters["stalk_stalk_csf"].value - 0.393) < 0.02
    assert abs(res.parameters["stalk_stalk_crf"].value - 0.072) < 0.015
    w = [x for x in res.warnings if "with angle_deg, discharge_time_s" in x]
    assert len(w) == 1 and "stalk_stalk_csf and stalk_steel_crf" in w[0]


def test_joint_leaves_out_an_observable_the_simulator_lacks(tmp_path):
    """A lab value (the rebound spin, from a lab's trajectories) that the analytic stand-in
    does not return is left out with a note, not a crash; the rest still calibrates."""
    import pandas as pd
    lab = pd.concat([synthetic_lab(), pd.DataFrame([{
        "test": "bounce", "observable": "rebound_spin_deg_s",
        "condition": "release_height_mm=350;surface=steel", "mean": 1000.0, "std": 100.0,
        "n": 5, "u_instr": 0.0}])], ignore_index=True)
    r = run_campaign(lab, AnalyticBench(), None, tmp_path, quick=True, workers=0,
                     progress=False, calibrators=["joint"])
    assert any("rebound_spin_deg_s" in w and "left out" in w for w in r.warnings)
    assert abs(r.parameters["stalk_steel_cr"].value - CALIBRATED["stalk_steel_cr"]) < 0.03
