"""kg demo's plumbing on two runs of sample_media (``--tiny``): every stage runs, the report
and calibration.json are written, the table has the six names, and the two calibrated
parameters reproduce the sample's measured slope angle and steel bounce height.

The full demo (twelve runs, every stage, under 10 minutes on two cores) is timed by hand; the
closing note of issue 6 gives its time.
"""
from __future__ import annotations

import json

import pandas as pd

from pipelines import cli
from pipelines.cli_calibrate import PARAMETER_NAMES
from pipelines.cli_demo import sample_media, tiny_lab


def test_tiny_lab_is_a_subset_of_sample_media(tmp_path):
    lab = tiny_lab(sample_media(), tmp_path / "lab")
    runs = pd.read_csv(lab / "runs.csv")
    assert list(runs["run_id"]) == ["bounce_steel_400_1", "slope_longitudinal_1"]
    assert all((lab / m).exists() for m in runs["media"])
    truth = pd.read_csv(lab / "truth.csv")
    assert set(truth["run_id"]) == set(runs["run_id"])


def test_demo_tiny_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    assert cli.main(["demo", "-o", str(out), "--tiny", "--workers", "0", "--no-progress"]) == 0
    text = capsys.readouterr().out
    for stage in ("[1/6] measure", "[2/6] calibrate", "[3/6] verify", "[4/6] compare",
                  "[5/6] diagnose", "[6/6] report"):
        assert stage in text
    assert f"report: {out / 'report.html'}" in text
    html = (out / "report.html").read_text()
    assert "Calibrated parameters" in html or "calibrated parameters" in html
    cal = json.loads((out / "calibration.json").read_text())
    assert set(cal["parameters"]) == set(PARAMETER_NAMES)
    # the printed table: six names, and beside the paper's set (sample_media has no truth)
    table = text[text.index("parameter "):]
    assert all(n in table for n in PARAMETER_NAMES)
    assert "paper" in table and "no true contact parameters" in text
    # the calibrated set reproduces what the sample's media show: the instrument's slope
    # angle (22.48 deg in runs.csv) and the steel bounce measured from the video
    ver = pd.read_csv(out / "verification.csv").set_index("step")
    assert abs(ver.loc["slope", "bench"] - 22.48) < 0.05
    assert ver.loc["slope", "rel_error_pct"] < 1.0
    assert ver.loc["bounce_steel", "rel_error_pct"] < 3.0
    truth = pd.read_csv(out / "tiny_lab" / "truth.csv").set_index("run_id")
    assert abs(ver.loc["bounce_steel", "bench"] - truth.loc["bounce_steel_400_1", "H1_mm"]) < 3.0
    prov = json.loads((out / "provenance.json").read_text())
    assert {"measure", "calibrate", "verify", "compare", "diagnose"} <= set(prov["run_times_s"])
