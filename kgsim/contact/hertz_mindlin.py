"""All Hertz-Mindlin (no slip) coefficients of one contact in one call, with three square roots.

Signature (scalars, SI):
    hertz_mindlin(Estar, Gstar, beta, Rstar, mstar, delta) -> (Fn, Sn, St, gn, gt)
        Fn = 4/3 E* sqrt(R* delta) delta, Sn = 2 E* sqrt(R* delta), St = 8 G* sqrt(R* delta)
        (EDEM 2.x Theory Reference Guide), gn = -2 sqrt(5/6) beta sqrt(Sn m*) and
        gt = -2 sqrt(5/6) beta sqrt(St m*) (the same guide).

The same numbers as ``hertz_normal`` + ``mindlin_stiffness`` + two ``damping_coefficient``
calls, which take five square roots; here sqrt(R* delta) is shared and St / Sn = 4 G* / E*
gives gt = gn sqrt(4 G* / E*), whose root does not depend on the contact (hoisted out of a
loop over contacts of one pair type).  The pair loop is ~85 % of a step (NUMBA_NOTES), so the
two roots saved per contact are measurable (docs/benchmarks.md).
"""
from __future__ import annotations

import math

from numba import njit

from kgsim.contact.damping import SQRT_5_6


@njit(cache=True, inline="always")
def hertz_mindlin(Estar, Gstar, beta, Rstar, mstar, delta):
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    sq = math.sqrt(Rstar * delta)
    sn = 2.0 * Estar * sq
    st = 8.0 * Gstar * sq
    gn = -2.0 * SQRT_5_6 * beta * math.sqrt(sn * mstar)
    gt = gn * math.sqrt(4.0 * Gstar / Estar)
    return (4.0 / 3.0) * Estar * sq * delta, sn, st, gn, gt


@njit(cache=True, inline="always")
def hertz_mindlin_rt(Estar, Gstar, beta, Rstar, mstar, delta, rt):
    """hertz_mindlin with rt = sqrt(4 G* / E*) given (a property of the pair of materials, so
    a caller with a table of them takes the root once per table entry, not per contact).
    The same arithmetic: bit-identical results when rt is math.sqrt(4.0 * Gstar / Estar)."""
    if delta <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    sq = math.sqrt(Rstar * delta)
    sn = 2.0 * Estar * sq
    st = 8.0 * Gstar * sq
    gn = -2.0 * SQRT_5_6 * beta * math.sqrt(sn * mstar)
    gt = gn * rt
    return (4.0 / 3.0) * Estar * sq * delta, sn, st, gn, gt
