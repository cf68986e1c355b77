"""The bounce's lack-of-fit term (kgvision.measure.bounce.lack_of_fit) against ground truth:
a fall bent by a known cubic is read back by the extended model, white noise about exact
parabolas gives a nested difference whose variance is the stated one (Hausman), and the
rebound speed's u is not below the track's own centroid noise at a phone's frame rate."""
import math

import numpy as np
import pytest

from kgvision.measure.bounce import _events, _joint_fit, lack_of_fit
from kgvision.measure.extras import bounce_extras


def _track(a=0.06, t_rel=0.0, t_c=100.0, e=0.6, n_skip=30, n_reb=140, bend=0.0):
    """Rows (down = +) of a release at row 100 (frame t_rel), contact at t_c, rebound e;
    the fall seen from frame ``n_skip`` on (its release extrapolated), bent by ``bend``
    (t - mean)^3 px."""
    t1 = np.arange(n_skip, t_c - 1, 1.0)
    y1 = 100.0 + a * (t1 - t_rel) ** 2
    yc = 100.0 + a * (t_c - t_rel) ** 2
    v = 2 * a * (t_c - t_rel)                 # row speed at contact (down)
    t2 = np.arange(t_c + 2, t_c + 2 + n_reb, 1.0)
    y2 = yc - e * v * (t2 - t_c) + a * (t2 - t_c) ** 2
    y1 = y1 + bend * (t1 - t1.mean()) ** 3
    h0 = yc - 100.0
    return t1, y1, t2, y2, math.sqrt((e * v) ** 2 / (4 * a) / h0)


def test_a_bent_fall_is_read_back_by_the_cubic_extension():
    bend = 2e-5
    t1, y1, t2, y2, _ = _track(bend=bend)
    # the generating path's own events, on a dense grid (independent of the fit's roots):
    # the release where the bent fall is highest (least row), the contact where it meets
    # the rebound's parabola, the apex the rebound's least row
    a, tm = 0.06, float(np.mean(t1))
    fall = lambda t: 100.0 + a * t ** 2 + bend * (t - tm) ** 3
    yc0 = 100.0 + a * 100.0 ** 2
    reb = lambda t: yc0 - 0.6 * 2 * a * 100.0 * (t - 100.0) + a * (t - 100.0) ** 2
    tt = np.linspace(-20.0, 20.0, 400001)
    y_rel = float(np.min(fall(tt)))
    tc = np.linspace(95.0, 105.0, 1000001)
    k = int(np.argmin(np.abs(fall(tc) - reb(tc))))
    y_c = float(fall(tc[k]))
    ta = np.linspace(100.0, 200.0, 1000001)
    y_ap = float(np.min(reb(ta)))
    e_path = math.sqrt((y_c - y_ap) / (y_c - y_rel))
    p, cov, r, keep = _joint_fit(t1, y1, t2, y2)
    ev = _events(p)
    e_joint = math.sqrt((ev[3] - ev[5]) / (ev[3] - ev[1]))
    assert abs(e_joint - e_path) > 1e-3               # the bend moves the joint model's e
    d, v = lack_of_fit(t1, y1, t2, y2, keep, ("fall_cubic",))
    # noise-free: the extension fits exactly, so its change is the joint model's whole error
    assert e_joint + d[2] == pytest.approx(e_path, abs=2e-6)
    assert abs(v[2]) < 1e-9


def test_nested_difference_of_exact_parabolas_has_the_stated_variance():
    rng = np.random.default_rng(11)
    t1, y1, t2, y2, _ = _track()
    d2, vv = [], []
    for _ in range(300):
        z1 = y1 + 0.3 * rng.standard_normal(len(y1))
        z2 = y2 + 0.3 * rng.standard_normal(len(y2))
        keep = np.ones(len(z1) + len(z2), bool)
        for terms in (("fall_cubic",), ("own_curvature",)):
            d, v = lack_of_fit(t1, z1, t2, z2, keep, terms)
            d2.append(d[2] ** 2)
            vv.append(v[2])
    # E[d^2] = var_ext - var_joint where the joint model holds (Hausman 1978): the mean
    # squared change over 600 fits within 25 % of the mean stated variance (the
    # sampling error of a mean of 600 squared normals is 6 %; the delta method's e is
    # first order)
    assert np.mean(vv) > 0
    assert np.mean(d2) / np.mean(vv) == pytest.approx(1.0, abs=0.25)


def test_rebound_speed_u_not_below_the_tracks_noise_at_30_fps():
    # a 30 fps drop: five rebound frames, the centroid's x noisy by 0.6 mm in every frame
    G = 9810.0
    fps, H0, e, vx = 30.0, 350.0, 0.6, 0.05
    t = np.arange(0.0, 1.4, 1 / fps) + 0.011
    t1 = math.sqrt(2 * H0 / G)
    v1 = e * G * t1
    h = np.where(t < t1, H0 - 0.5 * G * t ** 2, v1 * (t - t1) - 0.5 * G * (t - t1) ** 2)
    h = np.where(t > t1 + 2 * v1 / G, 0.0, h)
    x0 = np.where(t < t1, 0.0, vx * 1000.0 * (t - t1))
    sel = (t >= t1 + 0.010) & (t <= t1 + v1 / G)
    sxx = float(np.sum((t[sel] - t[sel].mean()) ** 2))
    rng = np.random.default_rng(3)
    errs, us = [], []
    for _ in range(40):
        x = x0 + 0.6 * rng.standard_normal(len(t))
        ex = bounce_extras(t, h, x, None, 0.85)
        errs.append(ex["rebound_vx_mps"] - vx)
        us.append(ex["rebound_vx_mps_u"])
    us = np.asarray(us)
    # never below the noise's own standard error of the slope (a 0.6 mm noise read back
    # from the track's third differences to within its sampling error)
    assert np.median(us) >= 0.8 * 0.6 / math.sqrt(sxx) / 1000.0
    # and the intervals hold the truth about as often as they should
    cover = np.mean(np.abs(np.asarray(errs)) <= 1.96 * us)
    assert 0.85 <= cover <= 1.0


def test_a_flight_of_too_few_frames_is_not_tested_for_lack_of_fit():
    # a 30 fps drop whose release is cut: three fall frames (the real ping-pong clip keeps
    # three), a cubic in the fall would interpolate them; its Hausman difference is noise
    # about a barely determined estimate (it gave e a u of 0.21 on that clip), so no test
    t1, y1, t2, y2, _ = _track(a=6.0, t_c=10.0, n_skip=6, n_reb=11)
    assert len(t1) == 3
    rng = np.random.default_rng(3)
    y1 = y1 + 0.3 * rng.standard_normal(len(y1))
    y2 = y2 + 0.3 * rng.standard_normal(len(y2))
    p, cov, r, keep = _joint_fit(t1, y1, t2, y2)
    d, v = lack_of_fit(t1, y1, t2, y2, keep, ("fall_cubic",))
    assert np.all(np.isnan(d)) and np.all(np.isnan(v))
    # the rebound's 11 frames are enough: its extensions are tested
    d, v = lack_of_fit(t1, y1, t2, y2, keep, ("rebound_cubic",))
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(v))
