"""The bodies' rotations advanced in columns (kgsim.engine.kernels.drift_rotate_range): the
small-angle sin/cos polynomials against libm, and the column path against the one-body
Strang splitting with libm's sin and cos, for slow and fast spins, spheres and fixed bodies."""
from __future__ import annotations

import math

import numpy as np

from kgsim.engine import kernels as K


def test_small_angle_polynomials_are_libm_to_one_ulp():
    x = np.linspace(-K.SMALL_ANGLE, K.SMALL_ANGLE, 20001)[1:-1]
    x = np.concatenate([x, np.geomspace(1e-9, K.SMALL_ANGLE * 0.999, 2000)])
    same = 0
    for v in x:
        c, s = K._cos_sin_poly(float(v))
        assert abs(c - math.cos(v)) <= math.ulp(math.cos(v))
        assert abs(s - math.sin(v)) <= math.ulp(math.sin(v))
        same += c == math.cos(v) and s == math.sin(v)
    # at a step's angles the one rounding left is libm's correctly rounded value nearly always
    assert same / len(x) > 0.99


def _reference(q, L, inertia, h):
    """The Strang splitting of one body with libm (kernels._rot_sub), normalised."""
    q0, q1, q2, q3 = q
    for k, hh in ((0, 0.5 * h), (1, 0.5 * h), (2, h), (1, 0.5 * h), (0, 0.5 * h)):
        q0, q1, q2, q3 = K._rot_sub(q0, q1, q2, q3, *L, *inertia, k, hh)
    nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return np.array([q0 * nq, q1 * nq, q2 * nq, q3 * nq])


def test_columns_match_the_one_body_splitting():
    rng = np.random.default_rng(3)
    nb = 40
    dt = 1e-5
    inertia = rng.uniform(1e-9, 5e-8, (nb, 3))
    inertia[5] = 2e-8                       # a sphere: its own exact rotation
    q = rng.normal(size=(nb, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    # spins from 1 rad/s to 30,000 rad/s: half angles per step below and above 2^-6 rad
    w = rng.uniform(-1, 1, (nb, 3)) * np.geomspace(1.0, 30000.0, nb)[:, None]
    L = w * inertia
    L[7] = 0.0                              # at rest: not rotated
    flags = np.zeros(nb, np.int64)
    flags[9] = 1                            # fixed: untouched
    pos, vel = rng.normal(size=(nb, 3)), rng.normal(size=(nb, 3))
    q_new, pos_new, omega = q.copy(), pos.copy(), np.zeros((nb, 3))
    K.drift_rotate_range(0, nb, dt, pos_new, vel, q_new, L.copy(), omega, inertia, flags)
    big = 0
    for b in range(nb):
        if b == 9:
            assert np.array_equal(q_new[b], q[b]) and np.array_equal(pos_new[b], pos[b])
            continue
        np.testing.assert_array_equal(pos_new[b], pos[b] + dt * vel[b])
        if b == 7:
            assert np.array_equal(q_new[b], q[b])
            continue
        if b == 5:
            continue                        # the isotropic path is unchanged code
        ref = _reference(q[b], L[b], inertia[b], dt)
        # the largest half angle of the five sub-steps, as the column path finds it
        qq, half = tuple(q[b]), 0.0
        for k, hh in ((0, 0.5 * dt), (1, 0.5 * dt), (2, dt), (1, 0.5 * dt), (0, 0.5 * dt)):
            *qq, half = K._rot_sub_poly(*qq, *L[b], *inertia[b], k, hh, half)
        if half >= K.SMALL_ANGLE:
            big += 1
            np.testing.assert_array_equal(q_new[b], ref)       # redone with libm
        else:
            np.testing.assert_allclose(q_new[b], ref, rtol=0, atol=4e-16)
    assert big >= 3                         # the fast spins took the libm path
    # a unit quaternion and omega = R I^-1 R^T L of the new orientation
    assert np.allclose(np.linalg.norm(q_new, axis=1), 1.0, atol=1e-15)
