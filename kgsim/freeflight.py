"""Free-flight stepping: the engine's own step for bodies that touch nothing.

While no sphere of a free body is within reach of a wall or of another body, and the only
body force is uniform gravity, a velocity-Verlet step of the engine (``kgsim.engine``'s
``run_steps``) reduces to: half kick with F = m g, drift and free rotation, F = m g again,
half kick, omega from L. ``flight_steps`` does exactly that, calling the engine's own
integration kernels (``half_kick``, ``drift_rotate``, ``update_omega``, ``check_bodies``) in
the engine's order, so a step gives the same numbers bit for bit; it skips the contact search
and force loop, whose result is zero there, and it records the bodies' state at given steps
in its loop instead of returning to Python for each sample. ``Scene.run_sampled`` decides
when it may be used (``safe_steps``) and hands every other step to the engine.

Why the bound in ``safe_steps`` holds: over a time T a body's centre moves at most
|v| T + |g| T^2 / 2 (constant g, exact for velocity Verlet), and a point at distance rho from
the centre moves at most rho times the angle turned; each step's rotation is the product of
the splitting's five sub-rotations (Dullweber, Leimkuhler & McLachlan 1997), whose angles add
to at most dt (|Lx'|/I0 + |Ly'|/I1 + |Lz'|/I2) <= sqrt(3) dt |L| / I_min, with |L| constant
without torque. A moving facet's points move at most (|v_wall| + |omega_wall| r) T, r their
distance from its axis point. Two free bodies close at most twice one body's bound.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from kgsim.engine.kernels import (SMALL_ANGLE, _rot_sub, _rot_sub_poly, closest_on_facet_s, qmul,
                                  qrot, update_omega)


@njit(cache=True)
def _rotate(dt, q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2):
    """One step's free rotation of one body: kernels.drift_rotate_range's arithmetic for a
    single body (the isotropic exact rotation, or the Strang splitting with the polynomial
    sine and cosine, redone with libm's above SMALL_ANGLE), then the normalisation."""
    if I0 == I1 and I1 == I2:
        wx, wy, wz = Lx / I0, Ly / I0, Lz / I0
        wn = math.sqrt(wx * wx + wy * wy + wz * wz)
        if wn > 0.0:
            c = math.cos(0.5 * wn * dt)
            sn = math.sin(0.5 * wn * dt) / wn
            q0, q1, q2, q3 = qmul(c, sn * wx, sn * wy, sn * wz, q0, q1, q2, q3)
            nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            return q0 * nq, q1 * nq, q2 * nq, q3 * nq
        return q0, q1, q2, q3
    if Lx == 0.0 and Ly == 0.0 and Lz == 0.0:
        return q0, q1, q2, q3
    a = 0.0
    r0, r1, r2, r3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt, a)
    r0, r1, r2, r3, a = _rot_sub_poly(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt, a)
    r0, r1, r2, r3, a = _rot_sub_poly(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 2, dt, a)
    r0, r1, r2, r3, a = _rot_sub_poly(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt, a)
    r0, r1, r2, r3, a = _rot_sub_poly(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt, a)
    if a < SMALL_ANGLE:
        nq = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
        return r0 * nq, r1 * nq, r2 * nq, r3 * nq
    r0, r1, r2, r3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt)
    r0, r1, r2, r3 = _rot_sub(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt)
    r0, r1, r2, r3 = _rot_sub(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 2, dt)
    r0, r1, r2, r3 = _rot_sub(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt)
    r0, r1, r2, r3 = _rot_sub(r0, r1, r2, r3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt)
    nq = 1.0 / math.sqrt(r0 * r0 + r1 * r1 + r2 * r2 + r3 * r3)
    return r0 * nq, r1 * nq, r2 * nq, r3 * nq


@njit(cache=True)
def flight_steps(nsteps, dt, gx, gy, gz, step0, rec_steps, rec_ptr, rec_col,
                 out_pos, out_q, b_pos, b_q, b_vel, b_L, b_omega, b_mass, b_inertia,
                 b_force, b_torque, b_flags):
    """Advance ``nsteps`` engine steps of bodies under gravity alone.

    The state on entry must be the engine's at a step boundary with no contact force at the
    last evaluation (b_force = m g, b_torque = 0 for every free body): else nothing is done
    and -1 is returned. Each body is stepped on its own (the engine's step has no term that
    couples free bodies without contacts), with its state in registers. After each step
    whose index equals ``rec_steps[r]`` (r from ``rec_ptr`` on) the centre and orientation
    of each body b with ``rec_col[b] >= 0`` go to ``out_pos[r, rec_col[b]]``,
    ``out_q[r, rec_col[b]]``. Returns (steps done, the new rec_ptr).

    The step is the engine's (kgsim/engine/loop_template.py run_steps) without the contact
    search: half kick (kernels.half_kick), drift and rotation (kernels.drift_rotate_range),
    the force of the gravity effect alone (kgsim/effects/gravity.py, summed on zeroed
    arrays as kgsim.engine.codegen's _body_effects sums it), half kick, omega from L
    (kernels.update_omega), operation for operation. The torque is zero, so L stays as it
    is, and omega, read by nothing in flight, is formed once at the end. The health check
    (kernels.check_bodies) cannot fail here: the caller keeps the speed under the limit."""
    nb = b_pos.shape[0]
    for b in range(nb):
        if b_flags[b] & 1:
            continue
        m = b_mass[b]
        if (b_force[b, 0] != m * gx or b_force[b, 1] != m * gy or b_force[b, 2] != m * gz
                or b_torque[b, 0] != 0.0 or b_torque[b, 1] != 0.0 or b_torque[b, 2] != 0.0):
            return -1, rec_ptr
    nrec = rec_steps.shape[0]
    h = 0.5 * dt
    ptr_end = rec_ptr
    if nsteps > 0:
        for b in range(nb):
            if not b_flags[b] & 1:
                # the engine's L += h T with T = 0 (changes at most a -0.0 into 0.0)
                for d in range(3):
                    b_L[b, d] += h * 0.0
    for b in range(nb):
        if b_flags[b] & 1:
            continue
        m = b_mass[b]
        px, py, pz = b_pos[b, 0], b_pos[b, 1], b_pos[b, 2]
        vx, vy, vz = b_vel[b, 0], b_vel[b, 1], b_vel[b, 2]
        q0, q1, q2, q3 = b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3]
        Lx, Ly, Lz = b_L[b, 0], b_L[b, 1], b_L[b, 2]
        I0, I1, I2 = b_inertia[b, 0], b_inertia[b, 1], b_inertia[b, 2]
        fx, fy, fz = b_force[b, 0], b_force[b, 1], b_force[b, 2]
        col = rec_col[b]
        ptr = rec_ptr
        step = step0
        for n in range(nsteps):
            im = h / m
            vx += im * fx
            vy += im * fy
            vz += im * fz
            px += dt * vx
            py += dt * vy
            pz += dt * vz
            q0, q1, q2, q3 = _rotate(dt, q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2)
            fx = 0.0
            fy = 0.0
            fz = 0.0
            fx += m * gx
            fy += m * gy
            fz += m * gz
            im = h / m
            vx += im * fx
            vy += im * fy
            vz += im * fz
            step += 1
            if ptr < nrec and step == rec_steps[ptr]:
                if col >= 0:
                    out_pos[ptr, col, 0], out_pos[ptr, col, 1], out_pos[ptr, col, 2] = px, py, pz
                    out_q[ptr, col, 0], out_q[ptr, col, 1] = q0, q1
                    out_q[ptr, col, 2], out_q[ptr, col, 3] = q2, q3
                ptr += 1
        b_pos[b, 0], b_pos[b, 1], b_pos[b, 2] = px, py, pz
        b_vel[b, 0], b_vel[b, 1], b_vel[b, 2] = vx, vy, vz
        b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3] = q0, q1, q2, q3
        b_force[b, 0], b_force[b, 1], b_force[b, 2] = fx, fy, fz
        b_torque[b, 0], b_torque[b, 1], b_torque[b, 2] = 0.0, 0.0, 0.0
        ptr_end = ptr
    update_omega(nb, b_q, b_L, b_omega, b_inertia, b_flags)
    # bodies with no free body among them record nothing; fixed ones are still recorded
    if nsteps > 0:
        for r in range(rec_ptr, nrec):
            if rec_steps[r] > step0 + nsteps:
                break
            ptr_end = r + 1
            for b in range(nb):
                if b_flags[b] & 1 and rec_col[b] >= 0:
                    c = rec_col[b]
                    for d in range(3):
                        out_pos[r, c, d] = b_pos[b, d]
                    for d in range(4):
                        out_q[r, c, d] = b_q[b, d]
    return nsteps, ptr_end


@njit(cache=True)
def clearance(free_sphere, s_pos, s_rad, s_body, pl_cur, fa_type, fa_cur):
    """Smallest clearance (m) between a sphere of a free body (``free_sphere[i]``) and any
    plane, facet or sphere of another body (inf where there is none). Facet distances are
    exact (the closest point on the facet, kernels.closest_on_facet_s)."""
    ns = s_pos.shape[0]
    cmin = np.inf
    for i in range(ns):
        if not free_sphere[i]:
            continue
        xi, yi, zi, Ri, bi = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2], s_rad[i], s_body[i]
        for p in range(pl_cur.shape[0]):
            d = ((xi - pl_cur[p, 0]) * pl_cur[p, 3] + (yi - pl_cur[p, 1]) * pl_cur[p, 4]
                 + (zi - pl_cur[p, 2]) * pl_cur[p, 5])
            cmin = min(cmin, abs(d) - Ri)
        for f in range(fa_cur.shape[0]):
            qx, qy, qz, reg = closest_on_facet_s(fa_type[f], fa_cur[f, 0], fa_cur[f, 1],
                                                 fa_cur[f, 2], fa_cur[f, 3], fa_cur[f, 4],
                                                 fa_cur[f, 5], fa_cur[f, 6], fa_cur[f, 7],
                                                 fa_cur[f, 8], xi, yi, zi)
            cmin = min(cmin, math.sqrt((qx - xi) ** 2 + (qy - yi) ** 2 + (qz - zi) ** 2) - Ri)
        for j in range(ns):
            if s_body[j] == bi or (free_sphere[j] and j < i):
                continue
            c = math.sqrt((s_pos[j, 0] - xi) ** 2 + (s_pos[j, 1] - yi) ** 2
                          + (s_pos[j, 2] - zi) ** 2) - Ri - s_rad[j]
            cmin = min(cmin, c)
    return cmin


@njit(cache=True)
def sphere_series(pos, q, off):
    """Sphere centres (n, m, 3) of one body at n recorded states (pos (n, 3), q (n, 4)) for
    body-frame offsets ``off`` (m, 3): the engine's placement (kernels.update_spheres)."""
    n, m = pos.shape[0], off.shape[0]
    out = np.empty((n, m, 3))
    for k in range(n):
        for i in range(m):
            rx, ry, rz = qrot(q[k, 0], q[k, 1], q[k, 2], q[k, 3], off[i, 0], off[i, 1], off[i, 2])
            out[k, i, 0] = pos[k, 0] + rx
            out[k, i, 1] = pos[k, 1] + ry
            out[k, i, 2] = pos[k, 2] + rz
    return out


@njit(cache=True)
def gap_to_spheres(sp, r, surf_c, surf_r):
    """Per state k the smallest clearance min_ij (|sp[k, i] - surf_c[j]| - r[i] - surf_r[j])
    (the norm as numpy.linalg.norm forms it: sqrt of the sum of squares in axis order)."""
    n, m = sp.shape[0], sp.shape[1]
    out = np.empty(n)
    for k in range(n):
        g = np.inf
        for i in range(m):
            for j in range(surf_c.shape[0]):
                dx = sp[k, i, 0] - surf_c[j, 0]
                dy = sp[k, i, 1] - surf_c[j, 1]
                dz = sp[k, i, 2] - surf_c[j, 2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                g = min(g, d - r[i] - surf_r[j])
        out[k] = g
    return out


def motion_bound(speed: float, g: float, rot: float, T: float) -> float:
    """Largest displacement (m) of a body's sphere centre in time T: centre speed ``speed``,
    gravity ``g``, ``rot`` = sqrt(3) |L| / I_min times the sphere's largest distance from the
    centre (see the module's note)."""
    return speed * T + 0.5 * g * T * T + rot * T


def safe_time(clear: float, speed: float, g: float, rot: float) -> float:
    """Largest T with ``motion_bound(speed, g, rot, T) <= clear`` (0 if clear <= 0)."""
    if clear <= 0.0:
        return 0.0
    b = speed + rot
    if g <= 0.0:
        return clear / b if b > 0.0 else math.inf
    # g T^2 / 2 + b T - clear = 0, the positive root in the cancellation-free form
    return 2.0 * clear / (b + math.sqrt(b * b + 2.0 * g * clear))
