"""The throw distance's u: the lines, the scale and the quadratic's lack of fit (seconds)."""
import math

import numpy as np

from kgvision.measure.throw import LINE_U_PX, SCALE_U_REL, measure_throw

MMPP = 1.6
OUTLET = (60.0, 170.0)
DROP_MM = 300.0
FLOOR = OUTLET[1] + DROP_MM / MMPP


def _points(t, x_mm, y_mm, rng, sigma_px=0.3):
    px = OUTLET[0] + x_mm / MMPP + sigma_px * rng.standard_normal(len(t))
    py = OUTLET[1] - y_mm / MMPP + sigma_px * rng.standard_normal(len(t))
    return np.stack([px, py], 1)


def _drag_flight(k_per_m, v=3.0, ang=14.0, dt=1e-4):
    """Quadratic drag, a = -k |v| v - g (explicit small steps), to below the landing level."""
    x = y = 0.0
    vx, vy = v * math.cos(math.radians(ang)), v * math.sin(math.radians(ang))
    out = [(0.0, 0.0, 0.0)]
    t = 0.0
    while y > -(DROP_MM + 30) / 1000:
        s = math.hypot(vx, vy)
        vx += dt * (-k_per_m * s * vx)
        vy += dt * (-k_per_m * s * vy - 9.81)
        x += dt * vx
        y += dt * vy
        t += dt
        out.append((t, x * 1000, y * 1000))
    return np.array(out)


def _landing(tr):
    i = np.flatnonzero(tr[:, 2] <= -DROP_MM)[0]
    return float(np.interp(-DROP_MM, tr[i - 1:i + 1, 2][::-1], tr[i - 1:i + 1, 1][::-1]))


def _measure(tr, rng, fps=120.0):
    tf = np.arange(1 / fps, tr[-1, 0], 1 / fps)
    x, y = np.interp(tf, tr[:, 0], tr[:, 1]), np.interp(tf, tr[:, 0], tr[:, 2])
    return measure_throw(_points(tf, x, y, rng), MMPP, OUTLET, FLOOR, t_s=tf)


def test_drag_flight_u_holds_the_quadratic_bias():
    """A strongly dragged flight: the quadratic's crossing misses the true landing by more than
    its noise; the u (with the lack of fit) covers the miss in >= 90 % of 40 noisy throws, and
    the u without it (the fit and Type B terms alone) would cover far fewer."""
    tr = _drag_flight(0.25)
    true = _landing(tr)
    rng = np.random.default_rng(3)
    z, z_no_lof = [], []
    for _ in range(40):
        rec = _measure(tr, rng)
        assert rec
        z.append((rec.distance_mm - true) / rec.distance_mm_u)
        # the same record's u without the lack-of-fit term
        slope_u2 = (LINE_U_PX * MMPP) ** 2 * 2 + (SCALE_U_REL * rec.distance_mm) ** 2
        z_no_lof.append((rec.distance_mm - true) / math.sqrt(slope_u2 + 0.3 ** 2))
    z = np.abs(np.array(z))
    assert np.mean(z <= 1.96) >= 0.9, np.mean(z <= 1.96)
    assert np.mean(np.abs(z_no_lof) <= 1.96) < 0.6
    # and not by a huge u: the interval stays within a few mm
    assert np.median(rec.distance_mm_u) < 6.0


def test_ballistic_flight_u_is_the_fit_and_type_b_only():
    """No air force: the lack-of-fit term is (nearly) zero, the u is the fit's with the lines
    and the scale: at 1.6 mm/px and ~900 mm, sqrt(2 (0.289 * 1.6)^2 + 0.9^2) ~ 1.1 mm."""
    tr = _drag_flight(0.0, v=3.2)
    rng = np.random.default_rng(4)
    us = [_measure(tr, rng).distance_mm_u for _ in range(20)]
    tb = math.sqrt((LINE_U_PX * MMPP) ** 2 * (1 + 1 / 1.2 ** 2) +
                   (SCALE_U_REL * _landing(tr)) ** 2)
    assert tb <= np.median(us) <= tb + 0.6, (np.median(us), tb)
