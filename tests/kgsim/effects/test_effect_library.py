"""The candidate effects against closed-form physics."""
import math

import numpy as np
import pytest

from kgsim import Scene
from kgsim.effects import EFFECTS
from kgsim.effects.drag_quadratic import cd_haider_levenspiel
from kgsim.effects.restitution_viscoelastic import restitution_viscoelastic
from kgsim.effects.cohesion_sjkr import normal_cohesion_sjkr
from kgsim.effects.air_jet import jet_velocity
from kgsim.shapes import sphere_template


def _fall(effect, t_end=2.0, **params):
    sc = Scene(gravity=(0.0, 0.0, -9.81))
    sc.set_effect(effect, **params)
    sc.add_body(sphere_template(0.01), position=(0.0, 0.0, 30.0))
    sc.run(t_end)
    return sc.a["b_vel"][0].copy(), float(sc.a["b_mass"][0])


def test_registry_lists_every_candidate_with_metadata():
    for name in ("quadratic_drag", "linear_drag", "air_jet", "viscoelastic_restitution",
                 "cohesion", "magnus_lift"):
        e = EFFECTS[name]
        assert e.description and e.tests and all(p.bounds[0] <= p.default <= p.bounds[1]
                                                 for p in e.params)


def test_quadratic_drag_fall_follows_tanh_law():
    v, m = _fall("quadratic_drag", cd=1.0)
    area = 1.395 * (m / 1090.0) ** (2 / 3)
    vt = math.sqrt(2 * m * 9.81 / (1.205 * area))
    # v(t) = -vt tanh(g t / vt) for a body dropped from rest with F = -k v|v|
    assert v[2] == pytest.approx(-vt * math.tanh(9.81 * 2.0 / vt), rel=2e-3)


def test_linear_drag_fall_follows_exponential_law():
    v, _ = _fall("linear_drag", b=0.8)
    assert v[2] == pytest.approx(-9.81 / 0.8 * (1 - math.exp(-0.8 * 2.0)), rel=2e-3)


def test_haider_levenspiel_sphere_limit():
    # phi = 1: the law reduces to the standard sphere drag curve (Cd ~ 0.47 at Re 1e4)
    assert cd_haider_levenspiel(1e4, 1.0) == pytest.approx(0.41, abs=0.06)
    assert cd_haider_levenspiel(0.1, 1.0) == pytest.approx(240.0, rel=0.05)  # Stokes 24/Re


def test_viscoelastic_restitution_equals_input_at_reference_and_falls_with_speed():
    e_ref = restitution_viscoelastic(0.05, 2.62, 0.0, 0.6, 2.62, 0.0, 0.0, 0.0, 1)
    assert e_ref == pytest.approx(0.6, rel=1e-12)
    slow = restitution_viscoelastic(0.05, 2.62, 0.0, 0.6, 1.0, 0.0, 0.0, 0.0, 1)
    fast = restitution_viscoelastic(0.05, 2.62, 0.0, 0.6, 4.0, 0.0, 0.0, 0.0, 1)
    assert slow > 0.6 > fast
    # series: g(x) = 1 - 1.15344 x^0.2 + 0.79826 x^0.4
    g = lambda x: 1 - 1.15344 * x ** 0.2 + 0.79826 * x ** 0.4
    assert fast == pytest.approx(0.6 * g(0.05 * 4 / 2.62) / g(0.05), rel=1e-12)


def test_cohesion_is_energy_density_times_intersection_area():
    f = normal_cohesion_sjkr(2e4, 1.0, 1e-4, 0.0, 0.004, 1e7, 0)
    assert f == pytest.approx(-2e4 * 2 * math.pi * 0.004 * 1e-4, rel=1e-12)
    assert normal_cohesion_sjkr(2e4, 0.0, 1e-4, 0.0, 0.004, 1e7, 1) == 0.0


def test_plane_jet_centreline_decay():
    ux, uz = jet_velocity(10.0, 0.02, 0.0, 0.0, 0.0, 0.5, 0.0)
    assert ux == pytest.approx(10.0 * 2.47 * math.sqrt(0.02 / 0.5), rel=1e-12) and uz == 0.0
    assert jet_velocity(10.0, 0.02, 0.0, 0.0, 0.0, -0.5, 0.0) == (0.0, 0.0)


def test_outlet_jet_family_decay_laws():
    from kgsim.effects.air_jet_family import body_outlet_jet

    U0, L, w, cd, rho, rho_p, kappa, m = 12.0, 0.2, 0.05, 1.0, 1.205, 600.0, 1.4, 0.003
    area = kappa * (m / rho_p) ** (2.0 / 3.0)

    def speed(q, s, z=0.0):
        # a stalk at rest in the flow feels F = 1/2 rho C_d A u^2 along the flow
        fx = body_outlet_jet(U0, L, w, cd, q, rho, rho_p, kappa, 0.0, m, s, 0.0, z,
                             0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)[0]
        return math.sqrt(fx / (0.5 * rho * cd * area))

    bh = w + 0.1 * L
    for q in (0.0, 0.3, 1.0, 2.0):
        # L is the distance at which the centreline speed halves, whatever the law
        assert speed(q, L) == pytest.approx(U0 / 2, rel=1e-9)
        # the Gaussian profile: half the centreline speed at the half-width
        assert speed(q, L, bh) == pytest.approx(U0 / 4, rel=1e-3)
    s = 0.7
    # q = 1: a round jet's hyperbolic decay; q = 2: a plane jet's inverse square root; q = 0
    # the exponential, and the power law tends to it as q -> 0
    assert speed(1.0, s) == pytest.approx(U0 / (1 + s / L), rel=1e-9)
    assert speed(2.0, s) == pytest.approx(U0 / math.sqrt(1 + 3 * s / L), rel=1e-9)
    assert speed(0.0, s) == pytest.approx(U0 * 2.0 ** (-s / L), rel=1e-9)
    assert speed(1e-4, s) == pytest.approx(speed(0.0, s), rel=1e-3)
    assert speed(0.0, s) < speed(0.5, s) < speed(1.0, s) < speed(2.0, s)
