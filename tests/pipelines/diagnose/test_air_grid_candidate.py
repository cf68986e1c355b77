"""A CFD export of the chamber's outflow as a candidate: kg diagnose --air-grid.

The grid is the plane jet sampled on a regular x-z grid (13 mm x 5 mm: fine enough for the
jet's 15 mm core, a coarser 20 mm grid biases the scale by 5 %); the lab is the fixed folder made with
a hidden air jet (U0 = 8 m/s). The imported field must explain it with a scale near 1.
"""
import json
import math

import numpy as np
import pandas as pd
import pytest

from kgsim.effects.air_jet import jet_velocity
from pipelines.cli import main
from pipelines.paper import CALIBRATED


def test_imported_flow_field_explains_the_hidden_jet(tmp_path):
    rows = [(x, z, *jet_velocity(8.0, 0.03, 0.0, 0.0, 0.0, x, z))
            for x in np.linspace(0.0, 1.6, 121) for z in np.linspace(-0.6, 0.2, 161)]
    grid = tmp_path / "chamber_flow.csv"
    pd.DataFrame(rows, columns=["x", "z", "u", "w"]).to_csv(grid, index=False)
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(CALIBRATED))
    out = tmp_path / "diag"
    rc = main(["diagnose", "sample_media/hidden_3", "--params", str(cal), "-o", str(out),
               "--air-grid", str(grid), "--candidates", "quadratic_drag,air_grid",
               "--no-report"])
    assert rc == 0
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["missing_effect"] == "air_grid"
    best = d["ranked"][0]
    assert best["parameters"]["scale"] == pytest.approx(1.0, abs=0.05)
    assert best["error_after"] < 0.3 * best["error_before"]
