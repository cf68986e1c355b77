"""Rolling friction: constant directional torque (CDT) and elastic-plastic spring-dashpot (EPSD).

Signatures (scalars; wr = omega_i - omega_j, the relative angular velocity; torques act on i,
the opposite torque acts on j):
    cdt_torque(nx, ny, nz, wrx, wry, wrz, mu_r, Reff, Fn) -> (tx, ty, tz)
        EDEM "type A" / LIGGGHTS rolling_friction cdt: tau = -mu_r Fn R* w_t/|w_t|, w_t the part of
        wr in the tangent plane (torsion removed), Fn the elastic normal force (LIGGGHTS: k_n delta).
    epsd_stiffness(Sn, mu_r, Reff) -> kr           k_r = 2.25 k_n mu_r^2 R*^2 (Ai et al. 2011,
        Powder Technol. 206, 269, eq. 13; LIGGGHTS epsd), k_n = the Hertz tangent stiffness here.
    epsd_damping(eta_r, kr, Ir) -> Cr              C_r = eta_r 2 sqrt(I_r k_r) (Ai et al. 2011),
        1/I_r = 1/(I_i + m_i r_i^2) + 1/(I_j + m_j r_j^2).
    epsd_torque(nx, ny, nz, wrx, wry, wrz, mrx, mry, mrz, kr, Cr, mu_r, Reff, Fn, dt)
        -> (tx, ty, tz, mrx, mry, mrz)
        EDEM "type C" / LIGGGHTS epsd: spring torque M += -k_r w_t dt, limited to mu_r R* Fn;
        viscous -C_r w_t only while below the limit (LIGGGHTS: damping off at full mobilisation).
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy")
def cdt_torque(nx, ny, nz, wrx, wry, wrz, mu_r, Reff, Fn):
    wn = wrx * nx + wry * ny + wrz * nz
    wx = wrx - wn * nx
    wy = wry - wn * ny
    wz = wrz - wn * nz
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    if w <= 1e-300 or Fn <= 0.0:
        return 0.0, 0.0, 0.0
    s = -mu_r * Reff * Fn / w
    return s * wx, s * wy, s * wz


@njit(cache=True)
def epsd_stiffness(Sn, mu_r, Reff):
    return 2.25 * Sn * mu_r * mu_r * Reff * Reff


@njit(cache=True)
def epsd_damping(eta_r, kr, Ir):
    return eta_r * 2.0 * math.sqrt(Ir * kr)


@njit(cache=True, error_model="numpy")
def epsd_torque(nx, ny, nz, wrx, wry, wrz, mrx, mry, mrz, kr, Cr, mu_r, Reff, Fn, dt):
    wn = wrx * nx + wry * ny + wrz * nz
    wx = wrx - wn * nx
    wy = wry - wn * ny
    wz = wrz - wn * nz
    # keep the stored spring torque in the tangent plane (as the tangential history)
    mn = mrx * nx + mry * ny + mrz * nz
    mrx -= mn * nx
    mry -= mn * ny
    mrz -= mn * nz
    mrx -= kr * wx * dt
    mry -= kr * wy * dt
    mrz -= kr * wz * dt
    m = math.sqrt(mrx * mrx + mry * mry + mrz * mrz)
    mmax = mu_r * Reff * max(Fn, 0.0)
    if m > mmax:
        if m > 0.0:
            r = mmax / m
            mrx *= r
            mry *= r
            mrz *= r
        return mrx, mry, mrz, mrx, mry, mrz
    return mrx - Cr * wx, mry - Cr * wy, mrz - Cr * wz, mrx, mry, mrz
