import math

import pytest

from kgvision.measure import measure_slope_video, slope_from_angle


def test_instrument_angle_gives_tan():
    rec = slope_from_angle(22.42)
    assert rec.mu == pytest.approx(math.tan(math.radians(22.42)), rel=1e-12)
    assert rec.mu == pytest.approx(0.4125, abs=1e-4)       # paper: 22.42 deg -> mu 0.412
    assert rec.mu_u > 0


@pytest.mark.parametrize("theta,mu_k,seed", [(20.0, 0.3, 0), (24.0, 0.40, 1)])
def test_video_onset_angle(draw, theta, mu_k, seed):
    frames, truth = draw.slope_frames(theta_s=theta, mu_k=mu_k, seed=seed)
    rec = measure_slope_video(iter(frames), 30.0)
    assert abs(rec.angle_deg - theta) < 0.2
    assert abs(rec.angle_deg - theta) < 3 * rec.angle_deg_u + 0.05
    assert rec.mu == pytest.approx(math.tan(math.radians(rec.angle_deg)))
    # plate angle per frame follows the tilt (8 deg/s)
    assert rec.plate_angle_deg[30] == pytest.approx(8.0, abs=0.1)
    assert rec.t_onset_s == pytest.approx(theta / 8.0, abs=0.05)


def test_never_slides_is_a_failure(draw):
    frames, _ = draw.slope_frames(slide=False)
    rec = measure_slope_video(iter(frames), 30.0)
    assert not rec and "never slides" in rec.message


def test_equal_static_and_kinetic_friction_has_honest_uncertainty(draw):
    """mu_k = mu_s: the slide starts with zero acceleration and the onset is poorly defined
    (0.27 deg of tilt per frame here); still within half a degree, with a larger stated
    uncertainty than a slide that starts with a jump in acceleration."""
    frames, _ = draw.slope_frames(theta_s=24.0, mu_k=math.tan(math.radians(24.0)), seed=1)
    rec = measure_slope_video(iter(frames), 30.0)
    frames2, _ = draw.slope_frames(theta_s=24.0, mu_k=0.40, seed=1)
    rec2 = measure_slope_video(iter(frames2), 30.0)
    assert abs(rec.angle_deg - 24.0) < 0.5
    assert rec.angle_deg_u > rec2.angle_deg_u
