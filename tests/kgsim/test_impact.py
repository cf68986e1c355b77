"""Normal impact: restitution and contact duration against an independent ODE solution and
Hertz theory; momentum conservation of a central impact."""
import numpy as np
import pytest

from kgsim import Scene, sphere_template
from kgsim.validation import impact, one_pair_materials


@pytest.mark.parametrize("target", ["plate", "sphere"])
def test_rebound_ratio_matches_ode_and_input(target):
    for e in (0.3, 0.5, 0.7, 0.9):
        r = impact(e, target, steps_per_contact=250)
        assert abs(r["ratio"] / r["ode_ratio"] - 1) < 0.005, (e, r["ratio"], r["ode_ratio"])
        # the EDEM map claims the input e (and the ODE confirms it): within 0.5 %
        assert abs(r["ratio"] / e - 1) < 0.005, (e, r["ratio"])
        assert abs(r["ode_ratio"] / e - 1) < 1e-6


def test_contact_duration_hertz():
    for target in ("plate", "sphere"):
        r = impact(1.0, target, v0=0.8, steps_per_contact=400)
        assert abs(r["duration"] / r["hertz_duration"] - 1) < 0.02
        r = impact(0.95, target, v0=0.8, steps_per_contact=400)
        assert abs(r["duration"] / r["hertz_duration"] - 1) < 0.02
        assert abs(r["duration"] / r["ode_duration"] - 1) < 0.01


def test_central_impact_conserves_momentum():
    sc = Scene(one_pair_materials(0.5, 0.3, 0.05), dt=5e-7, gravity=(0, 0, 0))
    a = sc.add_body(sphere_template(0.004), (0, 0, 0), velocity=(0.0, 0.0, 1.3))
    b = sc.add_body(sphere_template(0.005), (0, 0, 0.0091), velocity=(0.0, 0.0, -0.7))
    m = sc.masses
    p0 = m @ sc.velocities
    sc.run_steps(2000)
    p1 = m @ sc.velocities
    assert np.abs(p1 - p0).max() <= 1e-9 * np.abs(p0).max()
    # and it did collide: the velocities reversed
    assert sc.velocities[a, 2] < 0 < sc.velocities[b, 2]


def test_impact_on_fixed_sphere_acts_as_infinite_mass():
    # a fixed body is a wall for the contact law: m* = m of the moving sphere, R* = R/2
    from kgsim.validation import ode_reference, hertz_duration
    from kgsim.contact.normal import effective_moduli
    from kgsim.materials import STALK
    e, R, v0 = 0.6, 0.0045, 1.0
    tpl = sphere_template(R)
    m = tpl.mass(STALK.density)
    Es, _ = effective_moduli(STALK.youngs_modulus, STALK.poisson, STALK.shear_modulus,
                             STALK.youngs_modulus, STALK.poisson, STALK.shear_modulus)
    dt = hertz_duration(m, R / 2, Es, v0) / 300
    sc = Scene(one_pair_materials(e), dt=dt, gravity=(0, 0, 0))
    f = sc.add_body(tpl, (0, 0, 0), fixed=True)
    b = sc.add_body(tpl, (0, 0, 2 * R + 0.5 * v0 * dt), velocity=(0, 0, -v0))
    sc.run_steps(900)
    ratio = sc.velocities[b, 2] / v0
    assert abs(ratio / ode_reference(e, Es, R / 2, m, v0)[0] - 1) < 0.005
    assert np.all(sc.positions[f] == 0.0) and np.all(sc.velocities[f] == 0.0)
