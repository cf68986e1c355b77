"""Achieved restitution of the Hertz + EDEM damping law, and the exact map.

The 1-D contact ODE (dimensionless, see kgsim.contact.damping):
    X'' = -X^1.5 - sqrt(5) |beta| X^(1/4) X',  X(0) = 0, X'(0) = 1,
integrated with scipy's solve_ivp (DOP853, rtol 1e-11) until X returns to 0; the rebound ratio
is -X'(t_end). ``exact_beta(e)`` root-finds beta (brentq) so the ratio equals e
(it agrees with the EDEM map to 1e-10; see docs/kgsim.md).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

SQRT5 = math.sqrt(5.0)


def ode_rebound(beta: float, rtol: float = 1e-11) -> tuple[float, float]:
    """(rebound ratio, dimensionless contact duration) of the scaled Hertz ODE for damping beta."""
    c = SQRT5 * abs(beta)

    def rhs(t, y):
        x = max(y[0], 0.0)
        return [y[1], -x ** 1.5 - c * x ** 0.25 * y[1]]

    def leave(t, y):
        return y[0]
    leave.terminal = True
    leave.direction = -1
    # start just inside the contact so the event at X = 0 is the exit, not the entry
    sol = solve_ivp(rhs, (1e-12, 50.0), [1e-12, 1.0], method="DOP853", rtol=rtol, atol=1e-14,
                    events=leave)
    if len(sol.t_events[0]) == 0:      # over-damped: the surfaces never separate
        return 0.0, math.inf
    return float(-sol.y_events[0][0][1]), float(sol.t_events[0][0])


def ode_rebound_dimensional(e_or_beta: float, Estar: float, Rstar: float, mstar: float,
                            v0: float, beta: float | None = None) -> tuple[float, float]:
    """Rebound ratio and contact duration [s] of the dimensional problem (for tests)."""
    k = 4.0 / 3.0 * Estar * math.sqrt(Rstar)
    L = (mstar * v0 ** 2 / k) ** 0.4
    r, T = ode_rebound(beta if beta is not None else e_or_beta)
    return r, T * L / v0


def exact_beta(e: float) -> float:
    if e >= 1.0:
        return 0.0
    return brentq(lambda b: ode_rebound(b)[0] - e, -0.999, 0.0, xtol=1e-13)
