"""Mindlin (no slip) tangential spring with history and Coulomb limit.

Signatures (scalars):
    mindlin_stiffness(Gstar, Rstar, delta) -> St      St = 8 G* sqrt(R* delta) (EDEM theory guide)
    tangential_force(nx, ny, nz, vtx, vty, vtz, xix, xiy, xiz, St, gt, mu, Fn, dt)
        -> (ftx, fty, ftz, xix, xiy, xiz, sliding)
       n: unit normal; vt: tangential relative velocity (of body i w.r.t. j at the contact point);
       xi: tangential overlap history; gt: tangential damping coefficient
       (gamma_t = -2 sqrt(5/6) beta sqrt(St m*), EDEM); Fn: normal force for the Coulomb limit.
       Returns the force on i and the updated history; sliding = 1.0 when the limit was hit.

History handling follows LIGGGHTS tangential_model_history (3.8): the stored overlap is first
rotated into the current tangent plane with its length kept, then incremented by vt dt; the
spring force -St xi is compared with mu |Fn|; at sliding the history is rescaled so that
St |xi| = mu |Fn| and the damping is dropped, otherwise the damping -gt vt is added.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def mindlin_stiffness(Gstar, Rstar, delta):
    if delta <= 0.0:
        return 0.0
    return 8.0 * Gstar * math.sqrt(Rstar * delta)


@njit(cache=True, error_model="numpy")
def tangential_force(nx, ny, nz, vtx, vty, vtz, xix, xiy, xiz, St, gt, mu, Fn, dt):
    # rotate the history into the tangent plane, keeping its magnitude (squared lengths: one
    # root instead of two; the Coulomb test below compares squares and takes a root only when
    # the contact slides, the rare case)
    old2 = xix * xix + xiy * xiy + xiz * xiz
    if old2 > 0.0:
        dn = xix * nx + xiy * ny + xiz * nz
        xix -= dn * nx
        xiy -= dn * ny
        xiz -= dn * nz
        new2 = xix * xix + xiy * xiy + xiz * xiz
        if new2 > 0.0:
            s = math.sqrt(old2 / new2)
            xix *= s
            xiy *= s
            xiz *= s
    xix += vtx * dt
    xiy += vty * dt
    xiz += vtz * dt
    ftx = -St * xix
    fty = -St * xiy
    ftz = -St * xiz
    fs2 = ftx * ftx + fty * fty + ftz * ftz
    flim = mu * abs(Fn)
    if fs2 > flim * flim:
        fs = math.sqrt(fs2)
        if fs > 0.0:
            r = flim / fs
            ftx *= r
            fty *= r
            ftz *= r
            if St > 0.0:
                xix = -ftx / St
                xiy = -fty / St
                xiz = -ftz / St
        return ftx, fty, ftz, xix, xiy, xiz, 1.0
    return ftx - gt * vtx, fty - gt * vty, ftz - gt * vtz, xix, xiy, xiz, 0.0
