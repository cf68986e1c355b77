"""Air flow from a grid file: the interpolated field and its drag against the analytic jet."""
import math

import numpy as np
import pandas as pd
import pytest

from kgsim.effects import EFFECTS
from kgsim.effects.air_grid import load_air_grid, read_grid
from kgsim.effects.air_jet import body_air_jet, jet_velocity
from kgvision.errors import UserError


def _jet_csv(path, n=161):
    xs = np.linspace(0.0, 1.6, n)
    zs = np.linspace(-0.8, 0.4, 121)
    rows = []
    for x in xs:
        for z in zs:
            u, w = jet_velocity(12.0, 0.03, 0.0, 0.0, -5.0, x, z)
            rows.append((x, 0.0, z, u, 0.0, w))
    pd.DataFrame(rows, columns=["x", "y", "z", "u", "v", "w"]).sample(frac=1, random_state=1) \
        .to_csv(path, index=False)


def test_grid_drag_matches_the_analytic_jet(tmp_path):
    f = tmp_path / "chamber_flow.csv"
    _jet_csv(f)
    name = load_air_grid(f, name="air_grid_test", cache_dir=tmp_path / "cache")
    kern = EFFECTS[name].kernel
    m = 0.0069
    for (px, pz, vx, vz) in [(0.3, -0.02, 4.0, 1.0), (0.8, -0.1, 3.5, -1.5), (1.2, -0.2, 3.0, -3.0)]:
        args = (0.0, m, px, 0.0, pz, vx, 0.0, vz, 0, 0, 0, 1, 0, 0, 0)
        ref = body_air_jet(12.0, 0.03, 0.0, 0.0, -5.0, 1.0, 1.205, 1090.0, 1.395, *args)
        got = kern(1.0, 0.0, 0.0, 1.0, 1.205, 1090.0, 1.395, *args)
        assert got[0] == pytest.approx(ref[0], rel=0.02, abs=1e-5)
        assert got[2] == pytest.approx(ref[2], rel=0.02, abs=1e-5)
    # outside the grid the air is at rest: plain drag
    out = kern(1.0, 0.0, 0.0, 1.0, 1.205, 1090.0, 1.395, 0.0, m, 5.0, 0.0, 0.0, 2.0, 0.0, 0.0,
               0, 0, 0, 1, 0, 0, 0)
    area = 1.395 * (m / 1090.0) ** (2 / 3)
    assert out[0] == pytest.approx(-0.5 * 1.205 * area * 4.0, rel=1e-9)


def test_bad_grid_files_are_named(tmp_path):
    f = tmp_path / "g.csv"
    pd.DataFrame({"x": [0, 1], "z": [0, 0], "u": [1, 1]}).to_csv(f, index=False)
    with pytest.raises(UserError, match="missing column.*w"):
        read_grid(f)
    pd.DataFrame({"x": [0, 1, 0, 1], "z": [0, 0, 1, 1], "u": [1, "a", 1, 1],
                  "w": [0, 0, 0, 0]}).to_csv(f, index=False)
    with pytest.raises(UserError, match="row 2, column 'u'"):
        read_grid(f)
    pd.DataFrame({"x": [0, 1, 0], "z": [0, 0, 1], "u": [1, 1, 1],
                  "w": [0, 0, 0]}).to_csv(f, index=False)
    with pytest.raises(UserError, match="full regular grid"):
        read_grid(f)
    pd.DataFrame({"x": [0, 1, 3, 0, 1, 3], "z": [0, 0, 0, 1, 1, 1], "u": [1] * 6,
                  "w": [0] * 6}).to_csv(f, index=False)
    with pytest.raises(UserError, match="column 'x': grid spacing is not uniform"):
        read_grid(f)
