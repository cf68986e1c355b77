"""Scalar contact kernels against closed-form values."""
import math

import numpy as np
import pytest

from kgsim.contact import (beta_edem, cdt_torque, damping_coefficient, effective_moduli, effective_radius,
                           epsd_torque, hertz_normal, mindlin_stiffness, tangential_force)
from kgsim.contact.restitution import exact_beta, ode_rebound
from kgsim.materials import STALK, STEEL, paper_materials, PAPER


def test_paper_defaults():
    ms = paper_materials()
    assert ms.pair("stalk", "steel").friction == 0.372 and ms.pair("steel", "stalk").restitution == 0.656
    assert ms.pair("stalk", "stalk").restitution == 0.523 and ms.pair("stalk", "stalk").friction == 0.393
    assert ms.pair("stalk", "stalk").rolling_friction == 0.072 and ms.pair("stalk", "steel").rolling_friction == 0.144
    # E = 2G(1+nu) as in the LIGGGHTS reference input (2.8006e7 and 2.0992e11 Pa)
    assert STALK.youngs_modulus == pytest.approx(2.8006e7, rel=1e-12)
    assert STEEL.youngs_modulus == pytest.approx(2.0992e11, rel=1e-12)
    assert len(PAPER) == 6


def test_effective_values_and_hertz():
    Es, Gs = effective_moduli(STALK.youngs_modulus, 0.34, STALK.shear_modulus,
                              STALK.youngs_modulus, 0.34, STALK.shear_modulus)
    assert Es == pytest.approx(STALK.youngs_modulus / (2 * (1 - 0.34 ** 2)))
    assert Gs == pytest.approx(STALK.shear_modulus / (2 * (2 - 0.34)))
    assert effective_radius(0.004, -1.0) == 0.004 and effective_radius(0.004, 0.004) == 0.002
    F, S = hertz_normal(1e7, 0.002, 1e-4)
    assert F == pytest.approx(4 / 3 * 1e7 * math.sqrt(0.002) * 1e-4 ** 1.5)
    # the tangent stiffness is dF/ddelta
    F2, _ = hertz_normal(1e7, 0.002, 1e-4 * (1 + 1e-7))
    assert S == pytest.approx((F2 - F) / 1e-11, rel=1e-5)
    assert mindlin_stiffness(2e6, 0.002, 1e-4) == pytest.approx(8 * 2e6 * math.sqrt(0.002 * 1e-4))
    assert damping_coefficient(beta_edem(1.0), S, 1e-3) == 0.0
    assert damping_coefficient(beta_edem(0.5), 100.0, 1e-3) == pytest.approx(
        2 * math.sqrt(5 / 6) * 0.2154537619662468 * math.sqrt(0.1))


def test_edem_map_is_exact_for_hertz():
    # the scaled ODE rebounds with the input e: the EDEM map needs no correction
    for e in (0.05, 0.3, 0.523, 0.656, 0.9):
        r, _ = ode_rebound(beta_edem(e))
        assert abs(r - e) < 1e-8 * max(e, 0.1)
    assert exact_beta(0.6) == pytest.approx(beta_edem(0.6), abs=1e-8)
    # and it is sensitive: 5 % more damping is clearly visible
    assert ode_rebound(1.05 * beta_edem(0.5))[0] < 0.49


def test_tangential_coulomb_and_history_rescale():
    n = (0.0, 0.0, 1.0)
    # sticking: spring + damping
    fx, fy, fz, x0, x1, x2, sl = tangential_force(*n, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1000.0, 2.0, 0.5, 10.0, 1e-3)
    assert sl == 0.0 and x0 == pytest.approx(1e-3) and fx == pytest.approx(-1000 * 1e-3 - 2.0)
    # sliding: force capped at mu Fn, history rescaled so St |xi| = mu Fn
    fx, fy, fz, x0, x1, x2, sl = tangential_force(*n, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1000.0, 2.0, 0.1, 10.0, 1e-2)
    assert sl == 1.0 and math.hypot(fx, fy) == pytest.approx(1.0)
    assert 1000 * math.hypot(x0, x1) == pytest.approx(1.0)
    # history is rotated into the tangent plane with its length kept
    fx, fy, fz, x0, x1, x2, sl = tangential_force(*n, 0.0, 0.0, 0.0, 3e-4, 0.0, 4e-4, 1000.0, 0.0, 1.0, 10.0, 1e-3)
    assert x2 == 0.0 and x0 == pytest.approx(5e-4)


def test_rolling_torques():
    tx, ty, tz = cdt_torque(0.0, 0.0, 1.0, 0.0, 5.0, 3.0, 0.1, 0.004, 2.0)
    assert (tx, tz) == (0.0, 0.0) and ty == pytest.approx(-0.1 * 0.004 * 2.0)   # torsion removed
    # EPSD: elastic below the limit, then capped at mu_r R F_n
    tx, ty, tz, m0, m1, m2 = epsd_torque(0, 0, 1, 0.0, 1.0, 0.0, 0, 0, 0, 10.0, 0.0, 0.1, 0.004, 2.0, 1e-5)
    assert ty == pytest.approx(-10.0 * 1e-5)
    tx, ty, tz, m0, m1, m2 = epsd_torque(0, 0, 1, 0.0, 1.0, 0.0, 0, -7e-4, 0, 10.0, 0.0, 0.1, 0.004, 2.0, 1e-5)
    assert ty == pytest.approx(-0.1 * 0.004 * 2.0) and m1 == ty
