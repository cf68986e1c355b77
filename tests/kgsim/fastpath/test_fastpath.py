"""Sphere fast path: restitution, conservation, history across rebuilds, threads, the pour."""
from __future__ import annotations

import math

import numpy as np
import pytest

from kgsim.fastpath import (Interaction, Material, Plane, SphereBox, box_planes, pour_box,
                            pour_initial_state)
from kgsim.fastpath.pour import (RADIUS, REFERENCE_TABLE, STALK, STALK_STALK, STALK_STEEL,
                                 STEEL)
from kgvision.errors import UserError

FLOOR = [Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))]


def _bounce(dt, drop=True):
    """One stalk sphere onto the steel floor; LIGGGHTS bounce_check.sh's definition of CR:
    vin = last vz before the lowest point goes below the floor, vout = first vz after."""
    if drop:     # released from rest with its lowest point 350 mm up (bounce.in)
        z0, v0 = 0.35 + RADIUS, 0.0
    else:        # just above the floor with the speed of that drop
        z0, v0 = RADIUS + 1e-5, -math.sqrt(2 * 9.81 * 0.35)
    box = SphereBox([[0.0, 0.0, z0]], [[0.0, 0.0, v0]], RADIUS, STALK, STEEL, STALK_STALK,
                    STALK_STEEL, FLOOR, dt=dt, threads=1)
    if drop:
        # in one call up to 3 ms before the touch at sqrt(2 h / g) = 0.267 s (each run(1) below
        # costs a call; the free fall is the same steps either way)
        box.run(int((math.sqrt(2 * 0.35 / 9.81) - 0.003) / dt))
    vin = None
    while True:
        z_prev, v_prev = box.positions[0, 2] - RADIUS, box.velocities[0, 2]
        box.run(1)
        z = box.positions[0, 2] - RADIUS
        if vin is None and z < 0.0:
            vin = v_prev
        if vin is not None and z >= 0.0:
            return vin, box.velocities[0, 2]


def test_bounce_restitution_matches_liggghts_at_benchmark_step():
    # LIGGGHTS 3.8.0 bounce_check.sh at dt = 2e-5: v_in 2.6204, v_out 1.7090, CR 0.6522
    vin, vout = _bounce(2e-5)
    assert vin == pytest.approx(-2.6204, abs=2e-4)
    assert -vout / vin == pytest.approx(0.6522, abs=0.0015)


def test_bounce_restitution_converges_to_input_at_small_step():
    # LIGGGHTS: 0.6555 at 2e-6, 0.6558 at 2e-7; the EDEM damping map gives the input e = 0.656
    cr6 = -np.divide(*_bounce(2e-6, drop=False)[::-1])
    cr7 = -np.divide(*_bounce(2e-7, drop=False)[::-1])
    assert cr6 == pytest.approx(0.6555, abs=8e-4)
    assert cr7 == pytest.approx(0.656, abs=5e-4)
    assert abs(cr7 - 0.656) < abs(cr6 - 0.656) + 1e-4


def _two_spheres(e, mu, v=1.0, offset=0.0):
    mat = Material(shear_modulus=1e7, poisson=0.3, density=1000.0)
    pp = Interaction(restitution=e, friction=mu, rolling_friction=0.0)
    pos = [[-0.006, 0.0, 0.0], [0.006, offset, 0.0]]
    vel = [[v, 0.0, 0.0], [-v, 0.2 * v, 0.0]]
    return SphereBox(pos, vel, [0.005, 0.004], mat, mat, pp, pp, [], dt=1e-6,
                     gravity=(0.0, 0.0, 0.0), threads=1)


def test_two_sphere_impact_conserves_momentum():
    box = _two_spheres(0.5, 0.4, offset=0.003)
    m = box.masses()[np.argsort(box._ids)]
    p0 = (m[:, None] * box.velocities).sum(axis=0)
    box.run(20000)
    p1 = (m[:, None] * box.velocities).sum(axis=0)
    # a collision happened (both bodies deflected) and momentum is kept to rounding
    assert abs(box.velocities[0, 0] - 1.0) > 0.1
    assert np.abs(p1 - p0).max() <= 1e-12 * np.abs(m).max() * 1.0 + 1e-9 * np.abs(p0).max()


def test_elastic_frictionless_impact_keeps_energy():
    box = _two_spheres(1.0, 0.0)
    e0 = sum(box.kinetic_energy())
    box.run(20000)
    e1 = sum(box.kinetic_energy())
    assert box.velocities[0, 0] < 0.0          # rebounded
    assert e1 == pytest.approx(e0, rel=1e-5)


def test_history_survives_rebuilds_and_reordering():
    """Two runs that rebuild (and re-sort) at different steps follow the same trajectory only if
    the tangential history is carried across every rebuild."""
    a = pour_box(1800, threads=1)
    a.run(7000)
    pos, vel, om = a.positions, a.velocities, a.angular_velocities
    runs = []
    for skin in (0.5 * RADIUS, 0.04 * RADIUS):
        b = SphereBox(pos, vel, RADIUS, STALK, STEEL, STALK_STALK, STALK_STEEL,
                      box_planes(0.15, 0.15), dt=2e-5, skin=skin, threads=1,
                      angular_velocities=om)
        b.run(400)
        runs.append(b)
    assert runs[1].rebuilds > runs[0].rebuilds + 5
    assert runs[0].contacts_x2() > 1800        # a dense, frictional bed (~2 contacts each)
    dx = np.abs(runs[0].positions - runs[1].positions).max()
    dw = np.abs(runs[0].angular_velocities - runs[1].angular_velocities).max()
    # measured: 2.6e-9 m (rounding of a different summation order); zeroing the history every
    # 40 steps instead gives 4.5e-5 m
    assert dx < 1e-7
    assert dw < 1e-2 * np.abs(runs[0].angular_velocities).max()


def test_two_threads_agree_with_one():
    # few steps: with 2 threads every step has two barriers, slow when other jobs hold a core
    a = pour_box(1800, threads=1)
    b = pour_box(1800, threads=2)
    a.run(400)
    b.run(400)
    assert b.threads == 2
    assert b.contacts_x2() > 20
    assert np.abs(a.positions - b.positions).max() < 1e-9


def test_small_pour_settles_like_liggghts():
    """N = 5000 pour: centre-of-mass height and contact count at steps 5000 and 10,000 vs the
    LIGGGHTS 3.8.0 run of the same problem (bench/liggghts_ref/README.md)."""
    box = pour_box(5000, threads=1)
    ref = {row[0]: row for row in REFERENCE_TABLE[5000]}
    for step in (5000, 10000):
        box.run(5000)
        d = box.diagnostics()
        assert d.zcm_m == pytest.approx(ref[step][3], rel=0.01)
        assert d.contacts_x2 == pytest.approx(ref[step][2], rel=0.03)
    # settled: KE fell by more than 1000 times, and the bed's solid fraction (from z_cm = h/2)
    # lies between random loose and random close packing
    assert d.ke_J < 1e-3 * REFERENCE_TABLE[5000][0][1]
    phi = 5000 * 4 / 3 * math.pi * RADIUS ** 3 / (0.3 * 0.3 * 2 * d.zcm_m)
    assert 0.50 < phi < 0.64


def test_pour_initial_state_is_the_liggghts_lattice():
    pos, vel = pour_initial_state(20000)
    assert pos.shape == (20000, 3)
    # 23 layers, the top one holds 20000 - 22*900 = 200 points: 6 full rows and 20 more
    top = pos[:, 2] > 22 * 0.0099
    assert top.sum() == 200
    assert np.isclose(pos[:, 2].mean(), 0.110, atol=5e-4)          # README: z_cm(0) = 0.110
    assert np.abs(vel).max() <= 0.5
    ke = 0.5 * 1090 * 4 / 3 * math.pi * RADIUS ** 3 * (vel ** 2).sum()
    assert ke == pytest.approx(1.56, rel=0.005)                     # README: KE(0) = 1.56 J


def test_bad_input_is_a_user_error():
    with pytest.raises(UserError, match="positions"):
        SphereBox(np.zeros((3, 2)), np.zeros((3, 2)), RADIUS, STALK, STEEL, STALK_STALK,
                  STALK_STEEL, FLOOR, dt=2e-5)
    with pytest.raises(UserError, match="restitution"):
        SphereBox(np.zeros((1, 3)), np.zeros((1, 3)), RADIUS, STALK, STEEL,
                  Interaction(0.0, 0.3, 0.0), STALK_STEEL, FLOOR, dt=2e-5)
    with pytest.raises(UserError, match="--n"):
        pour_initial_state(0)
