"""kg demo's plumbing on two runs of the DEM-made sample ``sample_media/dem`` (``--tiny``):
every stage runs, the report and calibration.json are written, the table has the six names
beside the truth the sample was made with (its ``dem_params.json``), and the two calibrated
parameters land on that truth and reproduce the sample's measured slope angle and steel bounce.

The full demo (56 runs, every test in the DEM) is timed by hand, not here: 14 min 16 s on the
shared two-core machine at load average 4.2, 11 min of CPU (README, Set-up).
"""
from __future__ import annotations

import json

import pandas as pd

from pipelines import cli
from pipelines.calibration import PARAMETER_NAMES
from pipelines.demo import TINY_RUNS, sample_media, tiny_lab, tiny_runs


def test_sample_is_dem_made_with_known_parameters():
    lab = sample_media()
    assert lab.name == "dem"
    made = json.loads((lab / "dem_params.json").read_text())
    asked = json.loads((lab / "params.json").read_text())
    assert {n: made["params"][n] for n in PARAMETER_NAMES} == asked
    # neither the paper's calibrated set nor the campaign's start values
    import tomllib

    from pipelines.calibration import default_campaign
    from pipelines.paper import CALIBRATED
    camp = tomllib.loads(default_campaign().read_text())["parameters"]
    assert all(asked[n] != CALIBRATED[n] for n in PARAMETER_NAMES)
    assert all(asked[n] != camp[n]["start"] for n in PARAMETER_NAMES)
    assert all(camp[n]["bounds"][0] < asked[n] < camp[n]["bounds"][1] for n in PARAMETER_NAMES)
    runs = pd.read_csv(lab / "runs.csv")
    assert all((lab / m).is_file() for m in runs["media"])
    assert set(runs["test"]) == {"bounce", "slope", "pile", "throw"}
    assert sum(f.stat().st_size for f in lab.rglob("*") if f.is_file()) < 8e6


def test_tiny_lab_is_a_subset_of_the_sample(tmp_path):
    lab = tiny_lab(sample_media(), tmp_path / "lab")
    runs = pd.read_csv(lab / "runs.csv")
    assert tuple(runs["run_id"]) == TINY_RUNS
    assert all((lab / m).exists() for m in runs["media"])
    truth = pd.read_csv(lab / "truth.csv")
    assert set(truth["run_id"]) == set(runs["run_id"])
    assert (lab / "dem_params.json").read_text() == \
        (sample_media() / "dem_params.json").read_text()


def test_tiny_runs_of_another_lab(tmp_path):
    # the embedded sample has the named runs; the vision synth's sample (--lab sample_media)
    # gives its first steel bounce and first slope run
    assert tiny_runs(sample_media()) == TINY_RUNS
    assert tiny_runs(sample_media(dem=False)) == ("bounce_steel_300_1", "slope_transverse_1")
    (tmp_path / "runs.csv").write_text("run_id,test,media,surface\nb1,bounce,b.mp4,stalk\n")
    import pytest

    from kgvision.errors import UserError
    with pytest.raises(UserError, match="runs.csv.*steel bounce"):
        tiny_runs(tmp_path)


def test_demo_tiny_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "-o", str(out), "--tiny", "--workers", "0", "--no-progress"]) == 0
    text = capsys.readouterr().out
    for stage in ("[1/6] measure", "[2/6] calibrate", "[3/6] verify", "[4/6] compare",
                  "[5/6] diagnose", "[6/6] report"):
        assert stage in text
    assert "simulator dem" in text
    assert f"report: {out / 'report.html'}" in text
    html = (out / "report.html").read_text()
    assert "Calibrated parameters" in html or "calibrated parameters" in html
    cal = json.loads((out / "calibration.json").read_text())
    assert set(cal["parameters"]) == set(PARAMETER_NAMES)
    # the printed table: six names beside the truth of dem_params.json
    assert "beside the truth the lab was made with" in text
    table = text[text.index("parameter "):]
    assert all(n in table for n in PARAMETER_NAMES) and " truth " in table.splitlines()[0]
    pinned = next(ln for ln in text.splitlines() if ln.startswith("pinned down by the data:"))
    assert "stalk_steel_csf" in pinned and "stalk_steel_cr" in pinned
    assert "stalk_stalk_cr" not in pinned          # no stalk-row bounce in the tiny lab
    # the sequential calibrator records which lab value pinned each (calibration.json), and
    # leaves the unpinned ones empty
    by = {n: p["pinned_by"] for n, p in cal["parameters"].items()}
    assert by["stalk_steel_csf"].startswith("slope angle_deg")
    assert by["stalk_steel_cr"].startswith("bounce H1_mm")
    assert all(by[n] == "" for n in by if not cal["parameters"][n]["pinned_by_data"])
    # the two parameters the two runs pin land near the truth (0.45, 0.62): one slope video
    # (the placement by hand scatters the onset by ~0.2 deg) and one steel drop, its tilt replayed
    truth = json.loads((sample_media() / "params.json").read_text())
    assert abs(cal["parameters"]["stalk_steel_csf"]["value"] - truth["stalk_steel_csf"]) < 0.02
    assert abs(cal["parameters"]["stalk_steel_cr"]["value"] - truth["stalk_steel_cr"]) < 0.02
    # and reproduce what the media show
    ver = pd.read_csv(out / "verification.csv").set_index("step")
    runs_truth = pd.read_csv(out / "tiny_lab" / "truth.csv").set_index("run_id")
    slope_id, steel_id = "dem_slope_transverse_1", "dem_bounce_steel_350_1"
    assert abs(ver.loc["slope", "bench"] - runs_truth.loc[slope_id, "angle_deg"]) < 0.5
    assert ver.loc["slope", "rel_error_pct"] < 1.0
    assert abs(ver.loc["bounce_steel", "bench"] - runs_truth.loc[steel_id, "H1_mm"]) < 1.0
    assert ver.loc["bounce_steel", "rel_error_pct"] < 3.0
    prov = json.loads((out / "provenance.json").read_text())
    assert {"measure", "calibrate", "verify", "compare", "diagnose"} <= set(prov["run_times_s"])
    stages = [r["stage"] for r in prov["demo_stages"]]
    assert stages == ["measure", "calibrate", "verify", "compare", "diagnose", "report"]
    assert all(r["wall_s"] >= 0 and r["cpu_s"] >= 0 for r in prov["demo_stages"])


def test_stage_table_splits_the_calibrate_stage(tmp_path):
    # two workers for 10 s; runs of 3 + 5 s (bounce) and 8 s (pile) this session, one of an
    # earlier session that is not counted: 16 worker-s simulating, 4 without a run
    from pipelines.calibration import update_provenance
    from pipelines.campaign import ResultStore, RunSpec
    from pipelines.demo import stage_table
    with ResultStore(tmp_path / "runs.sqlite", session="s1") as st:
        for i, (test, w) in enumerate([("bounce", 3.0), ("bounce", 5.0), ("pile", 8.0)]):
            st.put(f"k{i}", RunSpec(test, {}, {}, i), {"x": 1.0}, wall_s=w)
    with ResultStore(tmp_path / "runs.sqlite", session="s0") as st:
        st.put("old", RunSpec("pile", {}, {}, 9), {"x": 1.0}, wall_s=99.0)
    update_provenance(tmp_path, campaign_session={"workers": 2, "started_at": "s1",
                                                  "run_time_s": 10.0},
                      demo_stages=[{"stage": "measure", "wall_s": 4.0, "cpu_s": 7.5},
                                   {"stage": "calibrate", "wall_s": 10.5, "cpu_s": 17.0}])
    lines = stage_table(tmp_path)
    assert "3 simulations: 16.0 worker-s (bounce 2 runs 8 s, pile 1 runs 8 s)" in lines[3]
    assert "without a run: 4.0 worker-s of 2 x 10 s" in lines[4]
    assert lines[-1].split() == ["total", "14.5", "24.5"]


def test_the_joint_calibrators_pinned_parameters_name_their_observables(tmp_path):
    # the joint (GP) calibrator on the analytic bench (the paper's calibrated set as the
    # truth, no DEM: seconds): every parameter it pins gets a line naming the observable(s)
    # whose information pinned it, from the calibrator's own account (pinned_by_table)
    import copy
    import tomllib

    from pipelines.campaign import run_campaign
    from pipelines.campaign.analytic import PAPER_TARGETS, AnalyticBench, synthetic_lab
    from pipelines.campaign.config import default_campaign_path
    from pipelines.demo import pinned_by, pinned_lines
    from pipelines.paper import CALIBRATED
    raw = copy.deepcopy(tomllib.loads(default_campaign_path().read_text()))
    raw["campaign"]["calibrators"] = ["gp"]
    raw["identifiability"] = {"enabled": False}
    raw["gp"] = {"max_simulations": 60, "rounds": 1, "walkers": 16, "steps": 60, "burn": 30}
    res = run_campaign(synthetic_lab(targets=PAPER_TARGETS), AnalyticBench(), raw, tmp_path,
                       workers=0, progress=False)
    pinned = [n for n, p in res.parameters.items() if p.pinned_by_data]
    by = pinned_by(res)
    assert pinned and set(by) == set(pinned)
    # the calibrator keeps it in each estimate (calibration.json "pinned_by"), not only in
    # its warnings' text
    import json
    written = json.loads((tmp_path / "calibration.json").read_text())["parameters"]
    assert {n: written[n]["pinned_by"] for n in pinned} == by
    assert all(written[n]["pinned_by"] == "" for n in written if n not in pinned)
    # the slope angle is the one observable of stalk-steel static friction
    assert "stalk_steel_csf" in pinned and "slope angle_deg" in by["stalk_steel_csf"]
    lines = pinned_lines(res, dict(CALIBRATED))
    i = lines.index("which observable pinned which parameter:")
    assert [ln.split()[0] for ln in lines[i + 1:i + 1 + len(pinned)]] == pinned
