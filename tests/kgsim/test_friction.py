"""Sliding on a slowly tilting plane; a sphere rolling with CDT rolling friction."""
import math

import numpy as np

from kgsim import Scene, make_template, sphere_template
from kgsim.geometry import Motion, Plane, Plate
from kgsim.validation import one_pair_materials


def test_tripod_starts_to_slide_at_atan_mu():
    mu = 0.372
    R = 0.0045
    s = 2.2 * R
    # three spheres in an equilateral triangle: a clump that cannot roll
    pts = [[s / math.sqrt(3) * math.cos(a), s / math.sqrt(3) * math.sin(a), 0.0, R]
           for a in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
    tri = make_template({"name": "tripod", "solid": {"type": "spheres"}, "spheres": pts})
    th0 = math.radians(18.0)
    rate = 2.0     # deg/s
    t0 = 0.03
    sc = Scene(one_pair_materials(0.5, mu, 0.0))
    n = np.array([math.sin(th0), 0.0, math.cos(th0)])
    sc.add_wall(Plane((0, 0, 0), tuple(n), "steel", Motion.tilt((0, 0, 0), (0, 1, 0), rate, 10.0, t0=t0)))
    # rotate the clump's triangle into the plane, resting on it (small static overlap)
    q = np.array([math.cos(th0 / 2), 0.0, math.sin(th0 / 2), 0.0])
    m = tri.mass(1090.0)
    from kgsim.contact.normal import effective_moduli
    from kgsim.materials import STALK, STEEL
    Es, _ = effective_moduli(STALK.youngs_modulus, STALK.poisson, STALK.shear_modulus,
                             STEEL.youngs_modulus, STEEL.poisson, STEEL.shear_modulus)
    d_static = (m * 9.81 * math.cos(th0) / 3 / (4 / 3 * Es * math.sqrt(R))) ** (2 / 3)
    b = sc.add_body(tri, tuple((R - d_static) * n), orientation=q)

    def slope_coord(s):
        th = th0 + math.radians(rate) * max(s.time - t0, 0.0)
        d = np.array([math.cos(th), 0.0, -math.sin(th)])
        return s.positions[b] @ d, math.degrees(th)
    rec = []
    sc.run(t0, lambda s: rec.append(slope_coord(s)), 20)
    x_ref = slope_coord(sc)[0]
    onset = None
    while sc.time < t0 + 3.0 / rate * 2 and onset is None:
        sc.run_steps(20)
        x, th = slope_coord(sc)
        if x - x_ref > 2e-5:
            onset = th
    expected = math.degrees(math.atan(mu))
    assert onset is not None
    assert abs(onset - expected) < 0.5, (onset, expected)


def test_cdt_rolling_deceleration():
    # sphere rolling without slip on a plate, CDT torque mu_r R F_n opposing the rolling:
    #   m a = f,  I dw/dt = -f R - mu_r R m g,  a = R dw/dt,  I = 2/5 m R^2
    #   => a = -mu_r g / (1 + I/(m R^2)) = -(5/7) mu_r g   (e.g. Ai et al. 2011, model A)
    mur, mu, R, g = 0.144, 0.372, 0.0045, 9.81
    sc = Scene(one_pair_materials(0.656, mu, mur, rolling="cdt"))
    sc.add_wall(Plate((0.0, 0.0, 0.0), (0.5, 0, 0), (0, 0.5, 0), "steel"))
    tpl = sphere_template(R)
    m = tpl.mass(1090.0)
    from kgsim.contact.normal import effective_moduli
    from kgsim.materials import STALK, STEEL
    Es, _ = effective_moduli(STALK.youngs_modulus, STALK.poisson, STALK.shear_modulus,
                             STEEL.youngs_modulus, STEEL.poisson, STEEL.shear_modulus)
    d_static = (m * g / (4 / 3 * Es * math.sqrt(R))) ** (2 / 3)
    v0 = 0.5
    b = sc.add_body(tpl, (-0.2, 0.0, R - d_static), velocity=(v0, 0, 0), omega=(0, v0 / R, 0))
    t, v = [], []
    sc.run(0.4, lambda s: (t.append(s.time), v.append(s.velocities[b, 0])), 50)
    t, v = np.array(t), np.array(v)
    sel = (t > 0.05) & (t < 0.35)
    a = np.polyfit(t[sel], v[sel], 1)[0]
    expected = -5.0 / 7.0 * mur * g
    assert abs(a / expected - 1) < 0.02, (a, expected)


def test_epsd_rolling_sphere_decelerates_like_cdt_when_mobilised_then_stops():
    # type C (EPSD): while the sphere rolls the spring torque sits at its limit mu_r R F_n, so the
    # deceleration is the CDT one, -(5/7) mu_r g; then the sphere stops instead of chattering
    mur, mu, R, g = 0.144, 0.372, 0.0045, 9.81
    sc = Scene(one_pair_materials(0.656, mu, mur, rolling="epsd"))
    sc.add_wall(Plane((0.0, 0.0, 0.0), (0, 0, 1), "steel"))
    tpl = sphere_template(R)
    v0 = 0.3
    b = sc.add_body(tpl, (0.0, 0.0, R - 1.27e-6), velocity=(v0, 0, 0), omega=(0, v0 / R, 0))
    t, v = [], []
    sc.run(0.45, lambda s: (t.append(s.time), v.append(s.velocities[b, 0])), 50)
    t, v = np.array(t), np.array(v)
    sel = (t > 0.03) & (t < 0.25)
    a = np.polyfit(t[sel], v[sel], 1)[0]
    assert abs(a / (-5.0 / 7.0 * mur * g) - 1) < 0.02, a
    assert abs(v[-1]) < 1e-3 and np.abs(sc.angular_velocities[b]).max() < 0.5
