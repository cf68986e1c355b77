"""The measurement bridges on motions with analytic truth (no DEM needed)."""
import math

import numpy as np
import pytest

from kgsim.experiments import _cache
from kgsim.experiments._params import CALIBRATED, PARAMETER_NAMES, Params
from kgsim.experiments._series import bounce_heights, disc_mask, onset_of_sliding
from kgvision.errors import UserError

G = 9.81


def _analytic_bounce(H0, e, dt=1e-4, z_contact=0.0123, tc=1.2e-3):
    """Centroid of a point bouncing with restitution e: free fall of H0, a contact of duration
    tc in which it dips below the contact height (overlap) and comes back to it, then a free
    rise with e times the impact speed (apex e^2 H0 above the contact point)."""
    T = math.sqrt(2 * H0 / G)
    v0 = G * T
    v1 = e * v0
    t = np.arange(0, T + tc + 2 * v1 / G + 0.05, dt)
    tau = t - T - tc
    z = np.where(t < T, z_contact + H0 - 0.5 * G * t ** 2,
                 np.where(t < T + tc, z_contact - 1e-4 * np.sin(np.pi * (t - T) / tc),
                          z_contact + v1 * tau - 0.5 * G * tau ** 2))
    gap = z - z_contact
    return t, z, gap


@pytest.mark.parametrize("H0,e", [(0.35, 0.656), (0.30, 0.4), (0.40, 0.9)])
def test_bounce_heights_analytic(H0, e):
    t, z, gap = _analytic_bounce(H0, e)
    b = bounce_heights(t, z, gap)
    assert b.H0_mm == pytest.approx(H0 * 1e3, rel=1e-6)
    assert b.H1_mm == pytest.approx(e * e * H0 * 1e3, abs=0.01)
    assert b.e == pytest.approx(e, abs=1e-4)
    assert b.t_contact_s == pytest.approx(math.sqrt(2 * H0 / G), abs=1e-4)   # one sample


def test_bounce_heights_failures():
    t = np.linspace(0, 1, 100)
    z = 1 - t
    assert not bounce_heights(t, z, z + 1)                 # never touches
    gap = np.maximum(0.3 - 0.5 * G * t ** 2, -1e-3)
    zz = 0.3 + np.minimum(gap, 0)                          # lands and stays
    fail = bounce_heights(t, zz - (gap < 0) * 1e-3, gap)
    assert not fail and "rise" in fail.message


def test_onset_of_sliding_cubic_law():
    # constant tilt rate, Coulomb sliding from rest: slip = k (t - t0)^3 after the onset
    t = np.linspace(0, 15, 3001)
    ang = 2.0 * t
    t0 = 11.0 + 1.0 / 3.0
    slip = np.where(t > t0, 40.0 * (t - t0) ** 3, 0.0) + 1e-4 * np.sin(t)   # + spring creep
    t_on, a_on = onset_of_sliding(t, ang, slip, threshold_mm=0.5)
    assert t_on == pytest.approx(t0, abs=2e-3)
    assert a_on == pytest.approx(2 * t0, abs=4e-3)
    assert not onset_of_sliding(t, ang, slip * 0, threshold_mm=0.5)


def test_disc_mask_area_and_position():
    s = 0.25
    m = disc_mask([10.0], [20.0], [5.0], mm_per_px=s, x0_mm=0.0, z0_mm=0.0,
                  width_px=200, height_px=200)
    assert m.sum() * s * s == pytest.approx(math.pi * 25, rel=0.01)
    rows, cols = np.nonzero(m)
    # column centres at (c + 0.5) s, rows counted from the top (z = (H - r - 0.5) s)
    assert ((cols + 0.5) * s).mean() == pytest.approx(10.0, abs=0.01)
    assert ((200 - rows - 0.5) * s).mean() == pytest.approx(20.0, abs=0.01)


def test_params_default_is_paper_calibrated():
    from pipelines.paper import CALIBRATED as PAPER
    assert {k: getattr(CALIBRATED, k) for k in PARAMETER_NAMES} == PAPER


def test_params_file_errors(tmp_path):
    p = tmp_path / "p.json"
    p.write_text('{"stalk_steel_cr": 0.6, "values": 1}')
    with pytest.raises(UserError, match="unknown parameter 'values'"):
        Params.from_file(p)
    p.write_text('{"values": {"stalk_steel_cr": {"value": 0.61, "u": 0.01}}}')
    assert Params.from_file(p).stalk_steel_cr == 0.61
    p.write_text('{"stalk_steel_cr": "x"}')
    with pytest.raises(UserError, match="stalk_steel_cr.*expected a number"):
        Params.from_file(p)
    p.write_text('{"stalk_stalk_cr": 1.5}')
    with pytest.raises(UserError, match=r"p.json.*stalk_stalk_cr.*\(0, 1\]"):
        Params.from_file(p)
    with pytest.raises(UserError, match="not found"):
        Params.from_file(tmp_path / "missing.json")


def test_cache_roundtrip(tmp_path):
    k = _cache.key_of({"a": 1, "b": [1.0, 2.0]})
    assert k == _cache.key_of({"b": [1.0, 2.0], "a": 1})
    assert _cache.load("fill", k, tmp_path) is None
    _cache.store("fill", k, {"x": np.arange(5.0)}, tmp_path)
    assert np.array_equal(_cache.load("fill", k, tmp_path)["x"], np.arange(5.0))
    (tmp_path / f"fill-{k}.npz").write_bytes(b"garbage")
    assert _cache.load("fill", k, tmp_path) is None
