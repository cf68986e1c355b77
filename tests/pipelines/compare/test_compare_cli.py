"""kg compare and kg diagnose from the command line on a DEM lab with a hidden effect, the
ledger watching the error fall, calibration files, and a user effect loaded with --effects.

hidden_1 was made with quadratic drag (cd = 2) on the throws (see tests/pipelines/diagnose/
test_hidden_labs.py); the media are measured once for the module, then reused by every command
(OUT/measurements.csv from the same folder).
"""
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from kgvision.errors import UserError
from pipelines.cli import main
from pipelines.models import load_calibration, measure_or_reuse

SAMPLES = Path(__file__).resolve().parents[3] / "sample_media"
LAB = SAMPLES / "hidden_1"


@pytest.fixture(scope="module")
def measured_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("measured")
    measure_or_reuse(LAB, out, progress=False)
    return out


def _out_with_measurements(measured_out, tmp_path, name="out"):
    out = tmp_path / name
    out.mkdir()
    for f in ("measurements.csv", "trajectories.csv", "measured_from.json"):
        shutil.copy(measured_out / f, out / f)
    return out


def _cal(path, effects=None, cr=0.656):
    d = {"parameters": {"stalk_steel_cr": {"value": cr, "uncertainty": 0.01}}}
    if effects:
        d["effects"] = effects
    path.write_text(json.dumps(d))
    return path


def test_compare_then_add_the_effect_and_watch_the_error_fall(measured_out, tmp_path):
    out = _out_with_measurements(measured_out, tmp_path)
    assert main(["compare", str(LAB), "--params", str(_cal(tmp_path / "v1.json")),
                 "-o", str(out), "--no-report"]) == 0
    c = pd.read_csv(out / "compare.csv")
    for col in ("test", "condition", "quantity", "measured_mean", "measured_u", "predicted",
                "predicted_u", "error", "rel_error", "flag"):
        assert col in c.columns
    # without drag the model throws too far: distances too long, flagged, growing with rpm
    d = c[c["quantity"] == "distance_mm"]
    assert len(d) == 8 and (d["error"] > 0).all() and d["flag"].sum() >= 6
    tr = pd.read_csv(out / "trends.csv")
    row = tr[(tr["quantity"] == "distance_mm") & (tr["condition"] == "rpm")].iloc[0]
    assert row["significant"] and row["slope"] > 0 and "grows with rpm" in row["statement"]
    for f in ("parity.png", "residual_vs_rpm.png", "throw_overlays.png"):
        assert (out / "figures" / f).stat().st_size > 5000
    # version 2: the effect the diagnosis names, switched on in the calibration file
    v2 = _cal(tmp_path / "v2.json", {"quadratic_drag": {"cd": 2.0}})
    assert main(["compare", str(LAB), "--params", str(v2), "-o", str(out), "--no-report",
                 "--label", "with drag"]) == 0
    led = pd.read_csv(out / "ledger.csv")
    versions = list(dict.fromkeys(led["version"]))
    assert len(versions) == 2
    err = led.groupby("version")["error"].mean()
    assert err[versions[1]] < 0.3 * err[versions[0]]
    assert set(led[led["version"] == versions[1]]["label"]) == {"with drag"}
    assert json.loads(led[led["version"] == versions[1]]["effects"].iloc[0]) == \
        {"quadratic_drag": {"cd": 2.0}}
    c2 = pd.read_csv(out / "compare.csv")
    assert c2["flag"].sum() <= 2
    # rerunning a version replaces its rows, it does not add a third version
    assert main(["compare", str(LAB), "--params", str(v2), "-o", str(out), "--no-report"]) == 0
    assert pd.read_csv(out / "ledger.csv")["version"].nunique() == 2


def test_diagnose_cli_writes_the_contract(measured_out, tmp_path):
    out = _out_with_measurements(measured_out, tmp_path)
    assert main(["diagnose", str(LAB), "--params", str(_cal(tmp_path / "c.json")),
                 "-o", str(out), "--candidates", "linear_drag,quadratic_drag"]) == 0
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["missing_effect"] == "quadratic_drag"
    assert [r["effect"] for r in d["ranked"]] == ["quadratic_drag", "linear_drag"]
    for k in ("effect", "parameters", "error_before", "error_after", "delta_bic", "p_value"):
        assert k in d["ranked"][0]
    assert d["verdict"].startswith("Missing effect: quadratic_drag")
    assert (out / "report.html").exists()


USER_EFFECT = '''
import math
from numba import njit
from kgsim.effects import Effect, Param

@njit(cache=True)
def user_drag(k, t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    # drag ~ |v| v with a per-mass coefficient k [1/m]
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    return -m * k * s * vx, -m * k * s * vy, -m * k * s * vz, 0.0, 0.0, 0.0

EFFECT = Effect(name="my_drag", kind="body", kernel=user_drag,
                params=(Param("k", 0.05, (0.0, 1.0), "1/m", "drag per mass"),),
                description="my own drag law", tests=("throw",))
'''


def test_user_effect_file_is_a_candidate_and_runs_in_the_dem(measured_out, tmp_path,
                                                             monkeypatch):
    import subprocess
    import sys

    from kgsim.effects import USER_EFFECTS_ENV, load_effects_file
    from kgsim.experiments import LaunchState, Params, fly
    from pipelines.models import flight

    monkeypatch.setenv(USER_EFFECTS_ENV, "")          # restored after the test
    f = tmp_path / "my_effect.py"
    f.write_text(USER_EFFECT)
    assert load_effects_file(f) == ["my_drag"]
    # a worker process started from here loads the same file (through the environment)
    r = subprocess.run([sys.executable, "-c", "import kgsim.effects as e; "
                        "print(e.get('my_drag').description)"], capture_output=True, text=True)
    assert r.stdout.strip() == "my own drag law", r.stderr
    # the DEM's generated step module imports the user's kernel; its free flight agrees with
    # the point-mass replay the diagnosis uses
    p = Params(effects=(("my_drag", {"k": 0.08}),))
    rec = fly([LaunchState(vel_mps=(3.0, 0.8, 0.0))], p, drop_mm=300.0, fps=1000.0)
    tr = flight([("my_drag", {"k": 0.08})], 0.0, 0.0, 3.0, 0.8, z_end_mm=-300.0)
    x_at = lambda t, x: float(pd.Series(x).iloc[int(round(t * 1000))])
    assert x_at(0.2, rec.x_mm) == pytest.approx(float(pd.Series(tr[:, 1]).iloc[400]), abs=0.3)
    free = [r for r in fly([LaunchState(vel_mps=(3.0, 0.8, 0.0))], Params(), 300.0, 1000.0).x_mm]
    assert free[200] - rec.x_mm[200] > 5.0          # the user's drag acts in the DEM
    out = _out_with_measurements(measured_out, tmp_path)
    assert main(["diagnose", str(LAB), "--params", str(_cal(tmp_path / "c.json")),
                 "-o", str(out), "--effects", str(f), "--no-report",
                 "--candidates", "my_drag,linear_drag"]) == 0
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["ranked"][0]["effect"] == "my_drag" and d["missing_effect"] == "my_drag"
    assert d["ranked"][0]["error_removed_frac"] >= 0.7


def test_bad_user_effect_files(tmp_path):
    from kgsim.effects import load_effects_file
    with pytest.raises(UserError, match="not found"):
        load_effects_file(tmp_path / "nope.py")
    bad = tmp_path / "bad.py"
    bad.write_text(USER_EFFECT.replace("def user_drag(k, t,", "def user_drag(k, j, t,"))
    with pytest.raises(UserError, match="takes 16 arguments"):
        load_effects_file(bad)
    none = tmp_path / "none.py"
    none.write_text("x = 1\n")
    with pytest.raises(UserError, match="defines no EFFECT"):
        load_effects_file(none)
    broken = tmp_path / "broken.py"
    broken.write_text("import numpy as np\nraise ValueError('oops')\n")
    with pytest.raises(UserError, match="could not be imported: ValueError: oops"):
        load_effects_file(broken)


def test_calibration_files(tmp_path):
    p, eff, vals = load_calibration(_cal(tmp_path / "a.json", {"linear_drag": {"b": 0.2}}))
    assert p.stalk_steel_cr == 0.656 and eff == {"linear_drag": {"b": 0.2}}
    assert p.effect_settings() == [("linear_drag", {"b": 0.2})]
    flat = tmp_path / "flat.json"
    flat.write_text(json.dumps({"stalk_steel_cr": 0.6, "stalk_stalk_cr": 0.5}))
    p, eff, vals = load_calibration(flat)
    assert (p.stalk_steel_cr, p.stalk_stalk_cr, eff) == (0.6, 0.5, {})
    cases = [
        ("{not json", r"bad\.json: not valid JSON \(line 1, column 2\)"),
        ('{"parameters": {"stalk_steel_cr": {"val": 1}}}', r"parameters\.stalk_steel_cr: "
                                                           r"expected a 'value' key"),
        ('{"stalk_steel_cr": 0.6, "friction": 1}', r"unknown parameter 'friction'"),
        ('{"stalk_steel_cr": 1.6}', r"must lie in \(0, 1\]"),
        ('{"stalk_steel_cr": 0.6, "effects": {"warp_drive": {}}}', r"effects\.warp_drive: "
                                                                    r"unknown effect"),
        ('{"stalk_steel_cr": 0.6, "effects": {"linear_drag": {"b": 99}}}',
         r"effects\.linear_drag: .*'b' = 99.0 outside"),
        ('[1, 2]', r"expected a JSON object"),
    ]
    for text, msg in cases:
        f = tmp_path / "bad.json"
        f.write_text(text)
        with pytest.raises(UserError, match=msg):
            load_calibration(f)
    with pytest.raises(UserError, match="calibration file not found"):
        load_calibration(tmp_path / "missing.json")


def test_cli_reports_user_errors(tmp_path, capsys):
    assert main(["compare", str(tmp_path), "--params", str(_cal(tmp_path / "c.json")),
                 "-o", str(tmp_path / "o")]) != 0
    assert "not a lab folder (no runs.csv)" in capsys.readouterr().err
    assert main(["diagnose", str(LAB), "--params", str(tmp_path / "none.json"),
                 "-o", str(tmp_path / "o")]) != 0
    assert "calibration file not found" in capsys.readouterr().err
    assert main(["diagnose", str(LAB), "--params", str(_cal(tmp_path / "c.json")),
                 "-o", str(tmp_path / "o"), "--candidates", "warp"]) != 0
    assert "unknown candidate(s) warp" in capsys.readouterr().err
