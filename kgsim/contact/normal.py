"""Hertz normal contact (EDEM "Hertz-Mindlin (no slip)", EDEM 2.x Theory Reference Guide).

Signatures (all scalars, SI):
    effective_moduli(E1, nu1, G1, E2, nu2, G2) -> (Estar, Gstar)
    effective_radius(R1, R2) -> Rstar          R2 <= 0 means a wall (infinite radius)
    effective_mass(m1, m2) -> mstar            m2 <= 0 means a wall (infinite mass)
    hertz_normal(Estar, Rstar, delta) -> (Fn, Sn)   elastic force and tangent stiffness dFn/ddelta
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def effective_moduli(E1, nu1, G1, E2, nu2, G2):
    # 1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Hertz; EDEM theory guide)
    # 1/G* = (2-nu1)/G1 + (2-nu2)/G2 (Mindlin; Di Renzo & Di Maio 2004, Chem. Eng. Sci. 59, 525)
    Estar = 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2)
    Gstar = 1.0 / ((2.0 - nu1) / G1 + (2.0 - nu2) / G2)
    return Estar, Gstar


@njit(cache=True)
def effective_radius(R1, R2):
    # 1/R* = 1/R1 + 1/R2; a plane wall has R2 = infinity
    if R2 <= 0.0:
        return R1
    return R1 * R2 / (R1 + R2)


@njit(cache=True)
def effective_mass(m1, m2):
    # 1/m* = 1/m1 + 1/m2; a wall has m2 = infinity
    if m2 <= 0.0:
        return m1
    return m1 * m2 / (m1 + m2)


@njit(cache=True)
def hertz_normal(Estar, Rstar, delta):
    # Fn = 4/3 E* sqrt(R*) delta^1.5 and Sn = 2 E* sqrt(R* delta) (EDEM theory guide; Johnson 1985)
    if delta <= 0.0:
        return 0.0, 0.0
    sq = math.sqrt(Rstar * delta)
    return (4.0 / 3.0) * Estar * sq * delta, 2.0 * Estar * sq
