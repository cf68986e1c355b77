"""The foundation: CLI registry, record rows, paper tables, stand-alone project."""
import math
import pathlib
import subprocess
import sys

import pytest

from kgvision.errors import MeasurementFailure, Problem
from kgvision.records import BounceRecord, TRUTH_COLUMNS
from pipelines import cli, paper

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_kg_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "pipelines", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "kg check LAB" in out and "kg demo" in out


def test_every_registered_module_has_the_interface():
    for name in cli.COMMANDS:
        mod = cli._load(name)
        if mod is None:
            continue
        for attr in ("HELP", "EXAMPLE", "add_arguments", "run"):
            assert hasattr(mod, attr), f"{cli.COMMANDS[name]} lacks {attr}"
        assert mod.EXAMPLE.strip().startswith("kg "), name


def test_bounce_record_row_has_truth_columns_and_uncertainties():
    r = BounceRecord(run_id="b1", conditions={"surface": "steel"}, H0_mm=350.0, H1_mm=99.8,
                     e=math.sqrt(99.8 / 350.0), H1_mm_u=0.3, flags=("late_release",))
    row = r.to_row()
    for c in TRUTH_COLUMNS["bounce"]:
        assert c in row and c + "_u" in row
    assert row["surface"] == "steel" and row["flags"] == "late_release"
    assert row["e"] == pytest.approx(0.534, abs=1e-3)   # paper: 350 mm -> 99.8 mm, e = 0.534


def test_failure_is_falsy_and_problem_names_place():
    assert not MeasurementFailure("never bounces", run_id="b3")
    assert str(Problem("runs.csv", "not a number", row=4, column="fps")) == \
        "runs.csv, row 4, column 'fps': not a number"


def test_paper_tables_are_packaged():
    t = paper.tables()
    assert t["stacking_test"]["anova_table8"]["model"]["ss"] == 217.82
    assert paper.CALIBRATED == t["calibrated_parameters"]


def test_nothing_reads_shared_at_run_time():
    marker = "/".join(["..", "shared"])      # spelt so that this file does not match itself
    bad = []
    for p in list(ROOT.glob("kgvision/**/*.py")) + list(ROOT.glob("kgsim/**/*.py")) + \
            list(ROOT.glob("pipelines/**/*.py")):
        if marker in p.read_text():
            bad.append(str(p))
    assert not bad, bad
