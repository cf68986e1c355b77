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


@pytest.mark.parametrize("law", ["jump", "rigid"])
def test_onset_fit_recovers_the_onset_within_its_u(law):
    # Coulomb sliding from rest on a plate tilting at 3 deg/s (px along the plate, 60 fps,
    # 0.05 px of tracking noise): "jump" kinetic friction below static (the acceleration
    # jumps to a finite value, d ~ tau^2 at first), "rigid" the two equal (d ~ tau^3)
    import numpy as np
    from kgvision.measure.slope import onset_fit
    fps, t0 = 60.0, 1.2345
    t = np.arange(0.6, 1.9, 1 / fps)
    tau = np.clip(t - t0, 0, None)
    b = 780.0                                    # px/s^3: g w / cos(th) at 0.7 mm/px
    d = (0.5 * 60.0 * tau ** 2 if law == "jump" else 0.0) + b * tau ** 3 / 6.0
    errs = []
    for seed in range(4):
        dw = d + np.random.default_rng(seed).normal(0, 0.05, len(t))
        im = int(np.flatnonzero(dw > 2.0)[0])
        lo = im - 20
        win = [i for i in range(lo, min(len(t), im + 40)) if dw[i] < 40.0]
        fit = onset_fit(t[win], dw[win], t[0], t[im], fps, 0.05, 2.0)
        errs.append((fit["t0"] - t0) / fit["t0_u"])
        # the u: the profile's, the two start models' difference and the time the start
        # can hide under the noise (some 25 ms here: 0.075 deg at 3 deg/s)
        assert 0.015 < fit["t0_u"] < 0.04
    assert max(abs(z) for z in errs) < 2.0
