"""The README's Python example runs as written and measures what the sample was made with."""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_python_block(section: str = "## Python API") -> str:
    """The first ```python block after the heading ``section`` of README.md."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index(section)
    m = re.search(r"```python\n(.*?)```", text[start:], re.S)
    assert m, f"README.md: no python block under {section!r}"
    return m.group(1)


def test_readme_python_example_runs_and_measures_the_truth(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(readme_python_block(), "README.md", "exec"), ns)
    assert "dem_bounce_steel_350_1" in capsys.readouterr().out
    t = ns["res"].table().set_index("run_id")
    truth = pd.read_csv(ROOT / "sample_media" / "dem" / "truth.csv").set_index("run_id")
    rid = "dem_bounce_steel_350_1"
    # the vision's accuracy on a DEM-made bounce: H1 within 1.5 mm, e within 0.01
    assert t.loc[rid, "H1_mm"] == pytest.approx(truth.loc[rid, "H1_mm"], abs=1.5)
    assert t.loc[rid, "e"] == pytest.approx(truth.loc[rid, "e"], abs=0.01)
    written = pd.read_csv(tmp_path / "out" / "notebook" / "measurements.csv")
    assert list(written["run_id"]) == [rid]
