"""Scalar contact-law pieces used by the sphere fast path (scalars in, scalars out).

These are the Hertz-Mindlin (no slip) formulas in the form EDEM documents them (EDEM 2.x
Theory Reference Guide, "Hertz-Mindlin (no slip) contact model"), which is also exactly what
LIGGGHTS 3.8 implements (``normal_model_hertz.h``, ``tangential_model_history.h``,
``rolling_model_cdt.h``), so that our pour can be cross-checked against LIGGGHTS' run.

They are kept scalar so numba inlines them into the pair loop (array arguments in a hot call
cost ~60 ns each, see docs/benchmarks.md).  When ``kgsim.contact`` provides the same functions
the kernel imports them from there instead (see ``kgsim.fastpath._kernels``).
"""
from __future__ import annotations

import math

from numba import njit

# -2 sqrt(5/6): EDEM / LIGGGHTS damping prefactor
_M2_SQRT56 = -2.0 * math.sqrt(5.0 / 6.0)


def damping_beta(e: float) -> float:
    """beta = ln e / sqrt(ln^2 e + pi^2) (EDEM Hertz-Mindlin; LIGGGHTS createBetaEff)."""
    if e <= 0.0:
        return -1.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def effective_young(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Hertz; EDEM, LIGGGHTS createYeff)."""
    return 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2)


def effective_shear(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """1/G* = 2(2-nu1)(1+nu1)/E1 + 2(2-nu2)(1+nu2)/E2 = (2-nu1)/G1 + (2-nu2)/G2 (Mindlin)."""
    return 1.0 / (2.0 * (2.0 - nu1) * (1.0 + nu1) / E1 + 2.0 * (2.0 - nu2) * (1.0 + nu2) / E2)


@njit(cache=True, inline="always", error_model="numpy")
def hm_normal(Ystar, Gstar, beta, reff, meff, deltan, vn):
    """Hertz normal force with EDEM's viscous damping.

    Fn = 4/3 E* sqrt(R* d) d - 2 sqrt(5/6) beta sqrt(Sn m*) vn,  Sn = 2 E* sqrt(R* d),
    St = 8 G* sqrt(R* d); tangential damping gamma_t = -2 sqrt(5/6) beta sqrt(St m*).
    vn < 0 means approach.  Returns (Fn, kn, kt, gammat) with kn = 4/3 E* sqrt(R* d) so that
    kn * d is the elastic part of Fn (what CDT rolling friction uses).
    """
    sq = math.sqrt(reff * deltan)
    kn = 4.0 / 3.0 * Ystar * sq
    sn = 2.0 * Ystar * sq
    kt = 8.0 * Gstar * sq
    gamman = _M2_SQRT56 * beta * math.sqrt(sn * meff)
    gammat = _M2_SQRT56 * beta * math.sqrt(kt * meff)
    fn = kn * deltan - gamman * vn
    return fn, kn, kt, gammat


@njit(cache=True, inline="always", error_model="numpy")
def mindlin_tangential(sx, sy, sz, vx, vy, vz, enx, eny, enz, kt, gammat, mu, fn, dt, upd):
    """Tangential spring with history and Coulomb cap (Mindlin no-slip as in EDEM / LIGGGHTS).

    The elastic displacement s grows by the tangential contact velocity times dt and is
    projected onto the tangent plane; Ft = -kt s - gammat vt; if kt|s| > mu|Fn| the force is
    scaled to mu|Fn| without damping and s is reset to -Ft/kt (LIGGGHTS
    tangential_model_history.h).  Returns (Ftx, Fty, Ftz, sx, sy, sz).
    """
    if upd:
        sx += vx * dt
        sy += vy * dt
        sz += vz * dt
        rs = sx * enx + sy * eny + sz * enz
        sx -= rs * enx
        sy -= rs * eny
        sz -= rs * enz
    fx = -kt * sx
    fy = -kt * sy
    fz = -kt * sz
    s2 = sx * sx + sy * sy + sz * sz
    ffric = mu * abs(fn)
    fsh2 = kt * kt * s2
    if fsh2 > ffric * ffric:
        if s2 != 0.0:
            ratio = ffric / math.sqrt(fsh2)
            fx *= ratio
            fy *= ratio
            fz *= ratio
            sx = -fx / kt
            sy = -fy / kt
            sz = -fz / kt
        else:
            fx = 0.0
            fy = 0.0
            fz = 0.0
    else:
        fx -= gammat * vx
        fy -= gammat * vy
        fz -= gammat * vz
    return fx, fy, fz, sx, sy, sz


@njit(cache=True, inline="always", error_model="numpy")
def cdt_torque(wx, wy, wz, enx, eny, enz, mur, fn_elastic, rarm):
    """Constant directional torque rolling friction (EDEM type A, LIGGGHTS ``cdt``).

    T = mu_r |Fn_el| R w/|w|, with its component along the normal removed; w is the relative
    angular velocity (omega_i - omega_j; omega_i for a wall), R the lever arm (R* for two
    spheres, the contact radius for a wall, as LIGGGHTS rolling_model_cdt.h).  The torque on
    body i is -T (on j +T).  Returns (Tx, Ty, Tz).
    """
    w2 = wx * wx + wy * wy + wz * wz
    if w2 <= 0.0:
        return 0.0, 0.0, 0.0
    s = mur * fn_elastic * rarm / math.sqrt(w2)
    tx = s * wx
    ty = s * wy
    tz = s * wz
    tn = tx * enx + ty * eny + tz * enz
    return tx - tn * enx, ty - tn * eny, tz - tn * enz
