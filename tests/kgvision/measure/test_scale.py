import numpy as np
import pytest

from kgvision.errors import MeasurementFailure
from kgvision.measure import find_grid_scale


@pytest.mark.parametrize("pitch,rot", [(12.5, 0.0), (17.3, 2.4), (23.7, -6.0)])
def test_rotated_grid_pitch_and_rotation(draw, pitch, rot):
    img = np.clip(draw.grid_image(300, 420, pitch, rot, seed=3), 0, 255).astype(np.uint8)
    sc = find_grid_scale(img, grid_mm=10.0)
    assert abs(sc.pitch_px / pitch - 1) < 2e-4
    assert abs(sc.rotation_deg - rot) < 0.05
    assert sc.mm_per_px == pytest.approx(10.0 / pitch, rel=2e-4)
    # the stated uncertainty covers the error and is not absurdly large
    assert abs(sc.mm_per_px - 10.0 / pitch) <= 5 * sc.mm_per_px_u
    assert sc.mm_per_px_u < 1e-3 * sc.mm_per_px


def test_no_grid_is_a_failure_value():
    rng = np.random.default_rng(0)
    img = np.clip(128 + rng.normal(0, 5, (200, 200)), 0, 255).astype(np.uint8)
    res = find_grid_scale(img, 10.0)
    assert isinstance(res, MeasurementFailure) and not res
    assert "no grid found" in res.message
