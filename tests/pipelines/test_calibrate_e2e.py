"""kg calibrate end to end: a lab made by the DEM with a known restitution, measured from its
rendered video, calibrated with the DEM, recovered within 0.03; a rerun resumes with no new
simulation. Plus the fast parts of the CLI (release tilts, fitting the campaign to a lab,
truth files, bad input) with the analytic bench.

The full recovery with both calibrators is ``bench/dem_recovery.py``.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from pipelines import cli
from pipelines import calibration as C
from pipelines.campaign import load_campaign
from pipelines.campaign.lab import summarize_measurements

TRUE_CR = 0.58            # not the paper's 0.656, so a default cannot pass for a recovery


@pytest.fixture(scope="module")
def dem_lab(tmp_path_factory):
    """One steel bounce from 350 mm simulated by kgsim at stalk_steel_cr = 0.58, rendered as a
    video by kgvision.synth, as ``kg synth --from-dem`` does (pipelines.render_lab.from_dem, whose
    quick lab drops 6 stalks on steel and 24 on the stalk row: bench/dem_recovery.py; a lab
    that filmed steel once keeps this test to one DEM step). The tilt at impact is the lab's
    secret: the calibration reads it off the video."""
    from kgsim.experiments import Params
    from kgsim.experiments.bounce import BounceConfig, run_bounce
    from kgvision.synth import write_lab
    from kgvision.synth._lab import BounceRun
    from kgvision.synth._motion import BounceMotion, StalkShape
    from pipelines.render_lab.from_dem import _pad_before
    lab = tmp_path_factory.mktemp("demlab")
    params = Params(stalk_steel_cr=TRUE_CR)
    rec = run_bounce(BounceConfig(H0_mm=350.0, surface="steel", orientation=(23.0, 0.0)),
                     params, seed=3, run_id="dem_bounce_steel_350_1")
    assert rec, rec
    pv = rec.provenance
    motion = _pad_before(BounceMotion(np.asarray(rec.t_s), np.asarray(pv["x_mm"]),
                                      np.asarray(pv["z_mm"]), np.asarray(rec.orientation_deg),
                                      t_release_s=0.0, t_contact_s=rec.t_contact_s,
                                      t_apex_s=rec.t_apex_s), 0.03)
    write_lab(lab, [BounceRun(run_id="dem_bounce_steel_350_1", surface="steel",
                              release_height_mm=350.0, shape=StalkShape(24.0, pv["diameter_mm"]),
                              motion=motion, media="avi")], seed=3)
    (lab / "dem_params.json").write_text(json.dumps({"params": params.to_dict(), "seed": 3}))
    return lab


def test_steel_restitution_recovered_from_dem_lab(dem_lab, tmp_path, capsys):
    out = tmp_path / "cal"
    rc = cli.main(["calibrate", str(dem_lab), "-o", str(out), "--quick", "--workers", "0",
                   "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    cal = json.loads((out / "calibration.json").read_text())
    assert set(cal["parameters"]) == set(C.PARAMETER_NAMES)
    cr = cal["parameters"]["stalk_steel_cr"]
    assert abs(cr["value"] - TRUE_CR) < 0.03, cr
    assert cr["pinned_by_data"] is True
    # the others had no lab data: start values, said so, not pinned
    assert cal["parameters"]["stalk_stalk_cr"]["pinned_by_data"] is False
    assert any("not calibrated" in w and "stalk_stalk_cr" in w for w in cal["warnings"])
    # one trial, replayed at its measured tilt: the simulated repeats do not scatter, and the
    # output says that a trial's scatter is unknown rather than inventing one
    assert any("stalk_steel_cr" in w and "one bounce trial" in w and "unknown" in w
               for w in cal["warnings"])
    # the truth of the DEM lab is beside it for the report, and in the printed table
    truth = json.loads((out / "truth_params.json").read_text())["parameters"]
    assert truth["stalk_steel_cr"] == pytest.approx(TRUE_CR)
    assert "truth" in text and "stalk_steel_cr" in text
    assert "replay the lab's release tilts" in text
    # the step's tables, the store, the verification and the report
    assert list((out / "tables").glob("*_bounce_steel_runs.csv"))
    ver = pd.read_csv(out / "verification.csv")
    row = ver[ver["step"] == "bounce_steel"].iloc[0]
    assert abs(row["simulation"] - row["bench"]) / row["bench"] < 0.05
    assert (out / "runs.sqlite").is_file() and (out / "report.html").is_file()
    # this session's counts are in provenance.json, not in calibration.json (which holds
    # only what the inputs determine)
    assert "n_simulated_this_session" not in cal["provenance"]
    n1 = json.loads((out / "provenance.json").read_text())["campaign_session"][
        "n_simulated_this_session"]
    assert n1 > 0 and cal["simulations"] >= cal["n_simulations"]
    first = (out / "calibration.json").read_bytes()

    # a rerun into the same folder reuses the measurement and every stored run
    assert cli.main(["calibrate", str(dem_lab), "-o", str(out), "--quick", "--workers", "0",
                     "--no-progress", "--no-report"]) == 0
    assert "reusing" in capsys.readouterr().out
    sess = json.loads((out / "provenance.json").read_text())["campaign_session"]
    assert sess["n_simulated_this_session"] == 0 and sess["n_reused_from_store"] >= n1
    # warm: the same file to the byte
    assert (out / "calibration.json").read_bytes() == first


# ------------------------------------------------------------------ fast parts
def _traj(run_id, tilt, h0=350.0, n=40):
    t = np.linspace(0, 0.4, n)
    h = np.where(t < 0.26, h0 - 0.5 * 9810 * t ** 2, 5.0 + 100 * (t - 0.26))
    ang = np.where(t < 0.26, tilt + 180.0, tilt + 40 * (t - 0.26))   # an axis: mod 180
    return pd.DataFrame({"run_id": run_id, "test": "bounce", "t_s": t, "height_mm": h,
                         "orientation_deg": ang})


def test_release_tilts_read_before_impact_and_grouped():
    meas = pd.DataFrame({"run_id": ["a", "b", "c"], "test": "bounce",
                         "surface": ["steel", "steel", "stalk"],
                         "release_height_mm": [350.0, 350.0, 300.0]})
    traj = pd.concat([_traj("a", 12.0), _traj("b", -20.0), _traj("c", 3.5, 300.0)])
    tilts = C.release_tilts(meas, traj)
    assert tilts == (("stalk", 300.0, (3.5,)), ("steel", 350.0, (12.0, -20.0)))
    b = C.LabDEMBench(bounce_tilts=tilts)
    # repeat with seed s uses tilt s mod n of the lab's trials at that condition
    assert b.tilt_for({"surface": "steel", "release_height_mm": 350}, 4) == 12.0
    assert b.tilt_for({"surface": "steel", "release_height_mm": 350}, 5) == -20.0
    # another height of the same surface: the same tilts (the tilt does not depend on it)
    assert b.tilt_for({"surface": "stalk", "release_height_mm": 400}, 9) == 3.5
    # inplane protocol: within +/- 35 deg, seeded; random: kgsim's own rotation
    ip = C.LabDEMBench(orientation="inplane")
    v = [ip.tilt_for({"surface": "steel"}, s) for s in range(50)]
    assert max(map(abs, v)) <= 35.0 and np.std(v) > 10 and v == [ip.tilt_for(
        {"surface": "steel"}, s) for s in range(50)]
    assert C.LabDEMBench(orientation="random").tilt_for({}, 1) is None
    assert b.version != ip.version          # the protocol enters every run key


def _lab(rows):
    return summarize_measurements(pd.DataFrame(rows))


def test_campaign_fitted_to_the_lab_conditions():
    lab = _lab([
        {"run_id": "s1", "test": "slope", "angle_deg": 22.4},
        {"run_id": "b1", "test": "bounce", "surface": "steel", "release_height_mm": 300,
         "H1_mm": 80.0},
        {"run_id": "b2", "test": "bounce", "surface": "steel", "release_height_mm": 400,
         "H1_mm": 110.0},
        {"run_id": "t1", "test": "throw", "rpm": 500, "distance_mm": 700.0}])
    camp = load_campaign(C.default_campaign(), quick=True)
    notes, skipped = C.fit_campaign_to_lab(camp, lab)
    names = [s["name"] for s in camp.steps]
    assert names == ["slope", "bounce_steel", "throw"]
    steel = camp.steps[1]
    # 350 mm is not in the lab: the nearest height (300 and 400 tie; the first found)
    assert steel["conditions"]["release_height_mm"] in (300, 400)
    assert {c["release_height_mm"] for c in steel["confirm_conditions"]} == {300, 400}
    assert camp.steps[2]["confirm_conditions"] == [{"rpm": 500}]
    assert set(skipped) == {"stalk_stalk_cr", "stalk_stalk_csf", "stalk_stalk_crf",
                            "stalk_steel_crf"}
    assert any("stacking" in n and "no pile" in n for n in notes)


def test_campaign_dem_sweeps_bracket_wider_than_the_paper():
    dem = load_campaign(C.default_campaign())
    paper = load_campaign(None)
    lv = {s["name"]: s.get("levels") for s in dem.steps}
    assert lv["bounce_steel"]["stop"] > 0.9 and lv["bounce_stalk"]["stop"] > 0.9
    # same sequence as the paper's campaign
    assert [s["name"] for s in dem.steps] == [s["name"] for s in paper.steps]


def test_truth_params_from_dem_params_json(tmp_path):
    (tmp_path / "dem_params.json").write_text(json.dumps(
        {"params": {"stalk_steel_cr": 0.6, "stalk_steel_csf": 0.4, "rolling_model": "cdt"},
         "seed": 0}))
    t = C.truth_params(tmp_path)
    assert t["parameters"] == {"stalk_steel_cr": 0.6, "stalk_steel_csf": 0.4}
    assert C.truth_params(tmp_path / "nothing") is None


def test_calibrate_from_measurements_with_analytic_bench(tmp_path, capsys):
    """The CLI from a kg measure table (no media) with the analytic bench: the paper's set is
    its truth, so the slope and both bounces invert to 0.372, 0.656, 0.523 (paper Eq. 2, 4, 5)."""
    from pipelines.campaign.analytic import AnalyticBench
    from pipelines.campaign.spec import RunSpec
    rows = []
    bench = AnalyticBench(noise=0.0)
    for i, (test, cond, obs) in enumerate([
            ("slope", {}, "angle_deg"),
            ("bounce", {"surface": "steel", "release_height_mm": 350}, "H1_mm"),
            ("bounce", {"surface": "stalk", "release_height_mm": 350}, "H1_mm")]):
        r = bench(RunSpec(test, cond, {}, 0, {}))
        rows.append({"run_id": f"r{i}", "test": test, "source": "lab", **cond, obs: r[obs]})
    m = tmp_path / "m" / "measurements.csv"
    m.parent.mkdir()
    pd.DataFrame(rows).to_csv(m, index=False)
    lab = tmp_path / "lab"
    lab.mkdir()
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(lab), "-o", str(out), "--quick", "--workers", "0",
                     "--simulator", "analytic", "--measurements", str(m), "--no-progress",
                     "--no-report"]) == 0
    cal = json.loads((out / "calibration.json").read_text())["parameters"]
    for n, v in (("stalk_steel_csf", 0.372), ("stalk_steel_cr", 0.656),
                 ("stalk_stalk_cr", 0.523)):
        assert math.isclose(cal[n]["value"], v, abs_tol=0.01), (n, cal[n])
    assert "no lab data" in cal["stalk_stalk_csf"]["source"]


def test_calibrate_confirms_the_pile_until_shown_and_counts_piles(tmp_path, capsys):
    """``--confirm-until shown``: the stacking step adds rounds of fresh replicates until the
    pooled 95 % interval of the angle at the calibrated set lies inside the lab's +- 0.5 deg;
    the lab's pile photos name their piles (pile_id), so n counts piles."""
    from pipelines.campaign.analytic import AnalyticBench
    from pipelines.campaign.spec import RunSpec
    bench = AnalyticBench()
    rows = []
    for i, (test, cond, obs) in enumerate([
            ("slope", {}, "angle_deg"),
            ("bounce", {"surface": "steel", "release_height_mm": 350}, "H1_mm"),
            ("bounce", {"surface": "stalk", "release_height_mm": 350}, "H1_mm")]):
        r = AnalyticBench(noise=0.0)(RunSpec(test, cond, {}, 0, {}))
        rows.append({"run_id": f"r{i}", "test": test, "source": "lab", **cond, obs: r[obs]})
    # three piles at the truth, two photos each (front and back view: left and right swapped)
    for k in range(3):
        r = bench(RunSpec("pile", {}, {}, 100 + k, {}))
        for j, (lft, rgt) in enumerate(((r["angle_left_deg"], r["angle_right_deg"]),
                                        (r["angle_right_deg"], r["angle_left_deg"]))):
            rows.append({"run_id": f"p{k}_{j}", "test": "pile", "source": "lab",
                         "pile_id": f"pile{k}", "angle_deg": 0.5 * (lft + rgt),
                         "angle_left_deg": lft, "angle_right_deg": rgt})
    m = tmp_path / "m" / "measurements.csv"
    m.parent.mkdir()
    pd.DataFrame(rows).to_csv(m, index=False)
    lab = tmp_path / "lab"
    lab.mkdir()
    out = tmp_path / "out"
    args = ["calibrate", str(lab), "-o", str(out), "--quick", "--workers", "0", "--simulator",
            "analytic", "--measurements", str(m), "--no-progress", "--no-report"]
    assert cli.main(args + ["--confirm-seeds", "1"]) == 2
    assert "--confirm-seeds: expected 2 or more, got 1" in capsys.readouterr().err
    assert cli.main(args + ["--confirm-until", "shown", "--confirm-seeds", "5",
                            "--refine-rounds", "3"]) == 0
    summ = pd.read_csv(out / "lab_summary.csv", keep_default_na=False)
    pile = summ[(summ["test"] == "pile") & (summ["observable"] == "angle_deg")].iloc[0]
    assert int(pile["n"]) == 3 and int(pile["n_piles"]) == 0
    rounds = pd.read_csv(next((out / "tables").glob("*_stacking_confirm_rounds.csv")))
    assert (rounds["n_sim"] == 5).all() and len(rounds) <= 4
    last = rounds.iloc[-1]
    assert bool(last["shown_within_tolerance"]) and bool(last["calibrated_set"])
    assert last["lab_mean"] - 0.5 <= last["pooled_ci95_low"]
    assert last["pooled_ci95_high"] <= last["lab_mean"] + 0.5
    assert int(last["pooled_n"]) == 5 * len(rounds)
    # ground truth: the analytic pile's noise-free angle at the reported set is in the interval
    cal = json.loads((out / "calibration.json").read_text())
    p = {k: v["value"] for k, v in cal["parameters"].items()}
    true_angle = AnalyticBench(noise=0.0)(RunSpec("pile", {}, p, 0, {}))["angle_deg"]
    assert last["pooled_ci95_low"] <= true_angle <= last["pooled_ci95_high"]
    conf = [c for c in cal["confirmation"] if c.get("step") == "stacking"][0]
    assert conf["shown_within_tolerance"] and conf["n_sim"] == int(last["pooled_n"])


def test_bad_measurements_file_is_a_user_error(tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text("run,value\nx,1\n")
    lab = tmp_path / "lab"
    lab.mkdir()
    rc = cli.main(["calibrate", str(lab), "-o", str(tmp_path / "o"), "--measurements", str(m)])
    assert rc == 2
    err = capsys.readouterr().err
    assert str(m) in err and "missing column 'run_id'" in err
    rc = cli.main(["calibrate", str(tmp_path / "nolab"), "-o", str(tmp_path / "o")])
    assert rc == 2 and "not a folder" in capsys.readouterr().err


class _PileFails:
    """The analytic bench, except that every pile run fails as a DEM pile that never forms."""
    version = "pile-fails-1"
    effects = ()

    def __call__(self, spec):
        from pipelines.campaign.analytic import AnalyticBench
        if spec.test == "pile":
            raise RuntimeError("pile run could not be measured: flanks do not slope outward")
        return AnalyticBench()(spec)


def test_campaign_stopped_by_failed_runs_is_explained(tmp_path, monkeypatch, capsys):
    rows = [{"run_id": "s1", "test": "slope", "source": "lab", "angle_deg": 22.4},
            {"run_id": "p1", "test": "pile", "source": "lab", "angle_deg": 26.2,
             "angle_left_deg": 26.0, "angle_right_deg": 26.4}]
    m = tmp_path / "m.csv"
    pd.DataFrame(rows).to_csv(m, index=False)
    (tmp_path / "lab").mkdir()
    monkeypatch.setattr(C, "make_simulator", lambda *a, **k: _PileFails())
    rc = cli.main(["calibrate", str(tmp_path / "lab"), "-o", str(tmp_path / "o"), "--quick",
                   "--workers", "0", "--measurements", str(m), "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "simulated pile runs failed" in err and "flanks do not slope outward" in err
    assert "a rerun resumes" in err


def test_bounce_repeats_raised_to_replay_every_lab_tilt():
    camp = load_campaign(C.default_campaign(), quick=True)
    tilts = (("steel", 350.0, (10.0, 20.0, 30.0)), ("stalk", 350.0, (5.0,)))
    notes = C.replay_every_tilt(camp, tilts)
    steps = {s["name"]: s for s in camp.steps}
    assert steps["bounce_steel"]["repeats"] == 3            # quick had 1
    assert steps["bounce_steel"]["confirm_repeats"] == 3    # quick had 2
    assert steps["bounce_stalk"]["repeats"] == 1            # one stalk trial: unchanged
    assert steps["slope"]["repeats"] == 1
    assert any("bounce_steel" in n and "repeats 1 -> 3" in n for n in notes)
    # seeds base + r, r = 0..2, replay each of the three tilts once
    b = C.LabDEMBench(bounce_tilts=tilts)
    cond = steps["bounce_steel"]["conditions"]
    assert sorted(b.tilt_for(cond, camp.seed + r) for r in range(3)) == [10.0, 20.0, 30.0]


def test_single_trial_interval_takes_the_simulated_repeat_scatter():
    from pipelines.calibrate.result import CalibrationResult, ParamEstimate
    camp = load_campaign(C.default_campaign(), quick=True)
    lab = _lab([{"run_id": "b1", "test": "bounce", "surface": "steel",
                 "release_height_mm": 350, "H1_mm": 80.0},
                {"run_id": "s1", "test": "bounce", "surface": "stalk",
                 "release_height_mm": 350, "H1_mm": 40.0},
                {"run_id": "s2", "test": "bounce", "surface": "stalk",
                 "release_height_mm": 350, "H1_mm": 50.0}])
    est = lambda v, u, step: ParamEstimate(v, u, True, (v - 1.96 * u, v + 1.96 * u),  # noqa
                                           f"sequential:{step}")
    res = CalibrationResult("sequential", {"stalk_steel_cr": est(0.6, 1e-4, "bounce_steel"),
                                           "stalk_stalk_cr": est(0.5, 0.02, "bounce_stalk")}, 10,
                            tables={"2_bounce_steel_fit": pd.DataFrame([{"slope": 200.0}]),
                                    "3_bounce_stalk_fit": pd.DataFrame([{"slope": 150.0}])},
                            confirmation=[
                                {"step": "bounce_steel", "sim_std": 10.0, "n_sim": 3,
                                 "condition": "release_height_mm=350;surface=steel"},
                                {"step": "bounce_stalk", "sim_std": 30.0, "n_sim": 3,
                                 "condition": "release_height_mm=350;surface=stalk"}])
    notes = C.widen_single_trial_intervals(res, lab, camp)
    p = res.parameters["stalk_steel_cr"]
    # one trial scatters like one simulated run: u^2 = 1e-4^2 + (10 / 200)^2
    assert p.uncertainty == pytest.approx(math.hypot(1e-4, 0.05), rel=1e-9)
    assert p.interval == pytest.approx((0.6 - 1.96 * p.uncertainty, 0.6 + 1.96 * p.uncertainty))
    assert p.pinned_by_data is True              # 0.05 < 0.1 x (0.95 - 0.30)
    # two stalk trials: the lab's own repeat scatter is in the interval already, unchanged
    assert res.parameters["stalk_stalk_cr"].uncertainty == 0.02
    assert len(notes) == 1 and "stalk_steel_cr" in notes[0] and "one bounce trial" in notes[0]
    # replayed deterministically (no simulated scatter either): said, not invented
    res.confirmation[0]["sim_std"] = 0.0
    res.parameters["stalk_steel_cr"] = est(0.6, 1e-4, "bounce_steel")
    notes = C.widen_single_trial_intervals(res, lab, camp)
    assert res.parameters["stalk_steel_cr"].uncertainty == 1e-4 and "unknown" in notes[0]
