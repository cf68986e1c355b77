"""Normal/tangential damping from the coefficient of restitution.

Signatures (scalars):
    beta_edem(e) -> beta                  beta = ln e / sqrt(ln^2 e + pi^2)   (EDEM theory guide,
                                          also LIGGGHTS model hertz)  -- the default map
    damping_coefficient(beta, S, mstar) -> gamma   gamma = -2 sqrt(5/6) beta sqrt(S m*) >= 0;
                                          the damping force is -gamma * (relative velocity)
                                          (EDEM: F_n^d = -2 sqrt(5/6) beta sqrt(S_n m*) v_n^rel)

For Hertz contact with this damping, the rebound ratio depends only on beta: scaling the ODE
m x'' = -k x^1.5 - gamma(x) x' with x = L X, t = (L/v0) T, L = (m v0^2/k)^(2/5) gives
X'' = -X^1.5 - sqrt(5) |beta| X^(1/4) X' with X(0) = 0, X'(0) = 1.
"""
from __future__ import annotations

import math

from numba import njit

SQRT_5_6 = math.sqrt(5.0 / 6.0)


@njit(cache=True)
def beta_edem(e):
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


@njit(cache=True)
def damping_coefficient(beta, S, mstar):
    return -2.0 * SQRT_5_6 * beta * math.sqrt(S * mstar)


# Measured (kgsim.contact.restitution, docs/kgsim.md): for Hertz contact this map is exact; the
# scaled ODE rebounds with the input e to 1e-10 over e = 0.02..0.99, so no corrected ("exact")
# map is needed; the deficit seen at large time steps is time-integration error.
