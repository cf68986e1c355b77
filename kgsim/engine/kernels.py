"""Engine kernels that do not depend on the active effects (njit, cache=True).

Conventions: quaternions q = (w, x, y, z) map body to world; bodies carry world angular momentum
L and principal inertia I (body frame = principal frame); omega_world = R diag(1/I) R^T L.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# ip (int params) slots
IP_STEP, IP_INIT, IP_PHASE, IP_NREBUILD, IP_NPAIRS, IP_NWCAND, IP_GROW, IP_ROLL = range(8)
# gp (float params) slots
GP_DT, GP_TIME, GP_SKIN, GP_OVERLAP, GP_VMAX, GP_ETAR, GP_KEMAX = range(7)
# info slots: code, step, body, value
ERR_NONE, ERR_NAN, ERR_OVERLAP, ERR_SPEED, ERR_ENERGY = 0, 1, 2, 3, 4
ST_DONE, ST_GROW_PAIRS, ST_GROW_WALL, ST_HEALTH = 0, 1, 2, 3
H = 7   # history per contact: tangential overlap (3), EPSD rolling torque (3), impact vn (1)


# ---------------------------------------------------------------- quaternions (scalar)
@njit(cache=True)
def qrot(q0, q1, q2, q3, x, y, z):
    # v' = q v q*, expanded (e.g. Kuipers, Quaternions and Rotation Sequences, 1999)
    tx = 2.0 * (q2 * z - q3 * y)
    ty = 2.0 * (q3 * x - q1 * z)
    tz = 2.0 * (q1 * y - q2 * x)
    return (x + q0 * tx + (q2 * tz - q3 * ty),
            y + q0 * ty + (q3 * tx - q1 * tz),
            z + q0 * tz + (q1 * ty - q2 * tx))


@njit(cache=True)
def qrot_inv(q0, q1, q2, q3, x, y, z):
    return qrot(q0, -q1, -q2, -q3, x, y, z)


@njit(cache=True)
def qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@njit(cache=True)
def axis_angle_rot(ax, ay, az, th, x, y, z):
    # Rodrigues' rotation formula about the unit axis a by angle th
    c = math.cos(th)
    s = math.sin(th)
    d = (ax * x + ay * y + az * z) * (1.0 - c)
    return (x * c + (ay * z - az * y) * s + ax * d,
            y * c + (az * x - ax * z) * s + ay * d,
            z * c + (ax * y - ay * x) * s + az * d)


# ---------------------------------------------------------------- integration
@njit(cache=True)
def half_kick(nb, dt, b_vel, b_L, b_force, b_torque, b_mass, b_flags):
    # velocity Verlet half kick (as LIGGGHTS fix nve/sphere): v += dt/2 F/m, L += dt/2 T
    h = 0.5 * dt
    for b in range(nb):
        if b_flags[b] & 1:
            continue
        im = h / b_mass[b]
        b_vel[b, 0] += im * b_force[b, 0]
        b_vel[b, 1] += im * b_force[b, 1]
        b_vel[b, 2] += im * b_force[b, 2]
        b_L[b, 0] += h * b_torque[b, 0]
        b_L[b, 1] += h * b_torque[b, 1]
        b_L[b, 2] += h * b_torque[b, 2]


SMALL_ANGLE = 0.015625   # 2^-6: below it the polynomials of _cos_sin_poly are exact to round-off


@njit(cache=True)
def _cos_sin_poly(x):
    """(cos x, sin x) for |x| < SMALL_ANGLE: Taylor polynomials to x^8 and x^7, whose first
    omitted term is below 2^-66 of the result there (a rotation's half angle per step is
    ~1e-4 rad). Branch-free, so a loop over bodies vectorises; libm's sin and cos do not."""
    x2 = x * x
    s = x + x * x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0)))
    c = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0))))
    return c, s


@njit(cache=True)
def _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, k, h):
    # exact free rotation about principal body axis k for time h (Dullweber, Leimkuhler &
    # McLachlan 1997, J. Chem. Phys. 107, 5840; NO_SQUISH of Miller et al. 2002 is equivalent)
    bx, by, bz = qrot_inv(q0, q1, q2, q3, Lx, Ly, Lz)
    if k == 0:
        phi = h * bx / I0
        c, s = math.cos(0.5 * phi), math.sin(0.5 * phi)
        return qmul(q0, q1, q2, q3, c, s, 0.0, 0.0)
    if k == 1:
        phi = h * by / I1
        c, s = math.cos(0.5 * phi), math.sin(0.5 * phi)
        return qmul(q0, q1, q2, q3, c, 0.0, s, 0.0)
    phi = h * bz / I2
    c, s = math.cos(0.5 * phi), math.sin(0.5 * phi)
    return qmul(q0, q1, q2, q3, c, 0.0, 0.0, s)


@njit(cache=True)
def _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, k, h, amax):
    """_rot_sub with _cos_sin_poly; amax becomes max(amax, |half angle|), for the caller to
    check against SMALL_ANGLE."""
    bx, by, bz = qrot_inv(q0, q1, q2, q3, Lx, Ly, Lz)
    if k == 0:
        x = 0.5 * (h * bx / I0)
        c, s = _cos_sin_poly(x)
        r0, r1, r2, r3 = qmul(q0, q1, q2, q3, c, s, 0.0, 0.0)
    elif k == 1:
        x = 0.5 * (h * by / I1)
        c, s = _cos_sin_poly(x)
        r0, r1, r2, r3 = qmul(q0, q1, q2, q3, c, 0.0, s, 0.0)
    else:
        x = 0.5 * (h * bz / I2)
        c, s = _cos_sin_poly(x)
        r0, r1, r2, r3 = qmul(q0, q1, q2, q3, c, 0.0, 0.0, s)
    return r0, r1, r2, r3, max(amax, abs(x))


@njit(cache=True, error_model="numpy")
def _split_rotate(m, dt, w):
    """The Strang splitting x(h/2) y(h/2) z(h) y(h/2) x(h/2) of m bodies, one per column of w
    (rows: q 0-3, L 4-6, I 7-9; the new unit q goes to rows 0-3, the largest half angle to
    row 10). Columns of independent bodies and no branch: the loop runs on SIMD lanes."""
    for k in range(m):
        q0, q1, q2, q3 = w[0, k], w[1, k], w[2, k], w[3, k]
        Lx, Ly, Lz, I0, I1, I2 = w[4, k], w[5, k], w[6, k], w[7, k], w[8, k], w[9, k]
        a = 0.0
        q0, q1, q2, q3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt, a)
        q0, q1, q2, q3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt, a)
        q0, q1, q2, q3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 2, dt, a)
        q0, q1, q2, q3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt, a)
        q0, q1, q2, q3, a = _rot_sub_poly(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt, a)
        nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        w[0, k], w[1, k], w[2, k], w[3, k], w[10, k] = q0 * nq, q1 * nq, q2 * nq, q3 * nq, a


@njit(cache=True)
def drift_rotate(nb, dt, b_pos, b_vel, b_q, b_L, b_omega, b_inertia, b_flags):
    drift_rotate_range(0, nb, dt, b_pos, b_vel, b_q, b_L, b_omega, b_inertia, b_flags)


@njit(cache=True)
def drift_rotate_range(b0, b1, dt, b_pos, b_vel, b_q, b_L, b_omega, b_inertia, b_flags):
    """drift_rotate of bodies b0..b1-1 (each body on its own: a threaded caller splits them).

    The non-spherical bodies' rotations are gathered into columns and advanced together
    (_split_rotate, on SIMD lanes); a body whose half angle in a step reaches SMALL_ANGLE (a
    spin above ~2,700 rad/s at dt = 1.16e-5 s) is redone with libm's sin and cos."""
    nmax = max(b1 - b0, 1)
    w = np.empty((11, nmax))
    idx = np.empty(nmax, np.int64)
    m = 0
    for b in range(b0, b1):
        if b_flags[b] & 1:
            continue
        b_pos[b, 0] += dt * b_vel[b, 0]
        b_pos[b, 1] += dt * b_vel[b, 1]
        b_pos[b, 2] += dt * b_vel[b, 2]
        q0, q1, q2, q3 = b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3]
        Lx, Ly, Lz = b_L[b, 0], b_L[b, 1], b_L[b, 2]
        I0, I1, I2 = b_inertia[b, 0], b_inertia[b, 1], b_inertia[b, 2]
        if I0 == I1 and I1 == I2:
            # isotropic body (a sphere): omega = L/I is constant during the drift, one exact
            # rotation q <- exp(omega dt / 2) q (world-frame angular velocity)
            wx, wy, wz = Lx / I0, Ly / I0, Lz / I0
            wn = math.sqrt(wx * wx + wy * wy + wz * wz)
            if wn > 0.0:
                c = math.cos(0.5 * wn * dt)
                sn = math.sin(0.5 * wn * dt) / wn
                q0, q1, q2, q3 = qmul(c, sn * wx, sn * wy, sn * wz, q0, q1, q2, q3)
                nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
                b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3] = q0 * nq, q1 * nq, q2 * nq, q3 * nq
        elif Lx != 0.0 or Ly != 0.0 or Lz != 0.0:
            idx[m] = b
            w[0, m], w[1, m], w[2, m], w[3, m] = q0, q1, q2, q3
            w[4, m], w[5, m], w[6, m] = Lx, Ly, Lz
            w[7, m], w[8, m], w[9, m] = I0, I1, I2
            m += 1
    _split_rotate(m, dt, w)
    for k in range(m):
        b = idx[k]
        if w[10, k] < SMALL_ANGLE:
            b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3] = w[0, k], w[1, k], w[2, k], w[3, k]
        else:
            q0, q1, q2, q3 = b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3]
            Lx, Ly, Lz = b_L[b, 0], b_L[b, 1], b_L[b, 2]
            I0, I1, I2 = b_inertia[b, 0], b_inertia[b, 1], b_inertia[b, 2]
            # symmetric (Strang) splitting x(h/2) y(h/2) z(h) y(h/2) x(h/2)
            q0, q1, q2, q3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt)
            q0, q1, q2, q3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt)
            q0, q1, q2, q3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 2, dt)
            q0, q1, q2, q3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 1, 0.5 * dt)
            q0, q1, q2, q3 = _rot_sub(q0, q1, q2, q3, Lx, Ly, Lz, I0, I1, I2, 0, 0.5 * dt)
            nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
            b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3] = q0 * nq, q1 * nq, q2 * nq, q3 * nq
    update_omega_range(b0, b1, b_q, b_L, b_omega, b_inertia, b_flags)


@njit(cache=True)
def update_omega(nb, b_q, b_L, b_omega, b_inertia, b_flags):
    update_omega_range(0, nb, b_q, b_L, b_omega, b_inertia, b_flags)


@njit(cache=True)
def update_omega_range(b0, b1, b_q, b_L, b_omega, b_inertia, b_flags):
    for b in range(b0, b1):
        if b_flags[b] & 1:
            continue
        q0, q1, q2, q3 = b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3]
        bx, by, bz = qrot_inv(q0, q1, q2, q3, b_L[b, 0], b_L[b, 1], b_L[b, 2])
        wx, wy, wz = qrot(q0, q1, q2, q3, bx / b_inertia[b, 0], by / b_inertia[b, 1], bz / b_inertia[b, 2])
        b_omega[b, 0], b_omega[b, 1], b_omega[b, 2] = wx, wy, wz


@njit(cache=True)
def update_spheres(ns, s_body, s_off, s_pos, s_vel, b_pos, b_q, b_vel, b_omega):
    for i in range(ns):
        b = s_body[i]
        rx, ry, rz = qrot(b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3], s_off[i, 0], s_off[i, 1], s_off[i, 2])
        s_pos[i, 0] = b_pos[b, 0] + rx
        s_pos[i, 1] = b_pos[b, 1] + ry
        s_pos[i, 2] = b_pos[b, 2] + rz
        wx, wy, wz = b_omega[b, 0], b_omega[b, 1], b_omega[b, 2]
        s_vel[i, 0] = b_vel[b, 0] + wy * rz - wz * ry
        s_vel[i, 1] = b_vel[b, 1] + wz * rx - wx * rz
        s_vel[i, 2] = b_vel[b, 2] + wx * ry - wy * rx


@njit(cache=True)
def place_spheres(ns, s_body, s_off, s_pos, b_pos, b_q):
    """Sphere centres from their bodies (update_spheres without the velocities): the step
    loop's form. No force reads a sphere velocity (contacts take the body's v + omega x r at
    the contact point), so s_vel is filled once per run call (Scene._advance), for output."""
    place_spheres_range(0, ns, s_body, s_off, s_pos, b_pos, b_q)


@njit(cache=True)
def place_spheres_range(i0, i1, s_body, s_off, s_pos, b_pos, b_q):
    for i in range(i0, i1):
        b = s_body[i]
        rx, ry, rz = qrot(b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3], s_off[i, 0], s_off[i, 1], s_off[i, 2])
        s_pos[i, 0] = b_pos[b, 0] + rx
        s_pos[i, 1] = b_pos[b, 1] + ry
        s_pos[i, 2] = b_pos[b, 2] + rz


@njit(cache=True)
def place_spheres_disp(ns, s_body, s_off, s_pos, b_pos, b_q, s_pos0):
    """place_spheres, returning max_displacement2 of the new centres (the rebuild test's
    figure, found while the centres are in registers instead of in a second pass)."""
    return place_spheres_disp_range(0, ns, s_body, s_off, s_pos, b_pos, b_q, s_pos0)


@njit(cache=True)
def place_spheres_disp_range(i0, i1, s_body, s_off, s_pos, b_pos, b_q, s_pos0):
    m = 0.0
    for i in range(i0, i1):
        b = s_body[i]
        rx, ry, rz = qrot(b_q[b, 0], b_q[b, 1], b_q[b, 2], b_q[b, 3], s_off[i, 0], s_off[i, 1], s_off[i, 2])
        x = b_pos[b, 0] + rx
        y = b_pos[b, 1] + ry
        z = b_pos[b, 2] + rz
        s_pos[i, 0], s_pos[i, 1], s_pos[i, 2] = x, y, z
        dx = x - s_pos0[i, 0]
        dy = y - s_pos0[i, 1]
        dz = z - s_pos0[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d > m:
            m = d
    return m


# ---------------------------------------------------------------- walls
# w_kin row: px py pz (axis point), ax ay az (unit axis), omega [rad/s], vx vy vz, t0, t1
@njit(cache=True)
def wall_motion(w_kin, w, t):
    """(theta, dx, dy, dz, active): rotation angle and translation of wall w at time t."""
    t0, t1 = w_kin[w, 10], w_kin[w, 11]
    tau = min(max(t, t0), t1) - t0
    active = 1.0 if (t >= t0 and t < t1) else 0.0
    return w_kin[w, 6] * tau, w_kin[w, 7] * tau, w_kin[w, 8] * tau, w_kin[w, 9] * tau, active


@njit(cache=True)
def wall_point_velocity_s(t, px, py, pz, ax, ay, az, om, lvx, lvy, lvz, t0, t1, cx, cy, cz):
    """wall_point_velocity with the w_kin row as scalars (the same arithmetic), for hot loops."""
    tau = min(max(t, t0), t1) - t0
    if not (t >= t0 and t < t1):
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    dx, dy, dz = lvx * tau, lvy * tau, lvz * tau
    wx, wy, wz = om * ax, om * ay, om * az
    rx = cx - (px + dx)
    ry = cy - (py + dy)
    rz = cz - (pz + dz)
    return (lvx + wy * rz - wz * ry, lvy + wz * rx - wx * rz,
            lvz + wx * ry - wy * rx, wx, wy, wz)


@njit(cache=True)
def wall_point_velocity(w_kin, w, t, cx, cy, cz):
    th, dx, dy, dz, act = wall_motion(w_kin, w, t)
    if act == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    om = w_kin[w, 6]
    wx, wy, wz = om * w_kin[w, 3], om * w_kin[w, 4], om * w_kin[w, 5]
    rx = cx - (w_kin[w, 0] + dx)
    ry = cy - (w_kin[w, 1] + dy)
    rz = cz - (w_kin[w, 2] + dz)
    return (w_kin[w, 7] + wy * rz - wz * ry, w_kin[w, 8] + wz * rx - wx * rz,
            w_kin[w, 9] + wx * ry - wy * rx, wx, wy, wz)


@njit(cache=True)
def _move_point(w_kin, w, th, dx, dy, dz, x, y, z):
    px, py, pz = w_kin[w, 0], w_kin[w, 1], w_kin[w, 2]
    rx, ry, rz = axis_angle_rot(w_kin[w, 3], w_kin[w, 4], w_kin[w, 5], th, x - px, y - py, z - pz)
    return rx + px + dx, ry + py + dy, rz + pz + dz


@njit(cache=True)
def wall_static(w_kin, w):
    """No rotation and no translation: the wall's current geometry is the same at every time."""
    return w_kin[w, 6] == 0.0 and w_kin[w, 7] == 0.0 and w_kin[w, 8] == 0.0 and w_kin[w, 9] == 0.0


@njit(cache=True)
def update_walls(t, w_kin, pl_ref, pl_cur, pl_wall, fa_type, fa_ref, fa_cur, fa_wall, moving_only=False):
    """Current plane and facet geometry at time t. moving_only skips the static walls (a caller
    that has placed them once: their place does not depend on t; the pile's 74 facets are)."""
    for p in range(pl_ref.shape[0]):
        w = pl_wall[p]
        if moving_only and wall_static(w_kin, w):
            continue
        th, dx, dy, dz, act = wall_motion(w_kin, w, t)
        x, y, z = _move_point(w_kin, w, th, dx, dy, dz, pl_ref[p, 0], pl_ref[p, 1], pl_ref[p, 2])
        pl_cur[p, 0], pl_cur[p, 1], pl_cur[p, 2] = x, y, z
        x, y, z = axis_angle_rot(w_kin[w, 3], w_kin[w, 4], w_kin[w, 5], th, pl_ref[p, 3], pl_ref[p, 4], pl_ref[p, 5])
        pl_cur[p, 3], pl_cur[p, 4], pl_cur[p, 5] = x, y, z
    for f in range(fa_ref.shape[0]):
        w = fa_wall[f]
        if moving_only and wall_static(w_kin, w):
            continue
        th, dx, dy, dz, act = wall_motion(w_kin, w, t)
        npts = 3 if fa_type[f] == 0 else 1      # tri: 3 points + normal; rect: centre + 3 vectors
        for s in range(4):
            x0, y0, z0 = fa_ref[f, 3 * s], fa_ref[f, 3 * s + 1], fa_ref[f, 3 * s + 2]
            if s < npts:
                x, y, z = _move_point(w_kin, w, th, dx, dy, dz, x0, y0, z0)
            else:
                x, y, z = axis_angle_rot(w_kin[w, 3], w_kin[w, 4], w_kin[w, 5], th, x0, y0, z0)
            fa_cur[f, 3 * s], fa_cur[f, 3 * s + 1], fa_cur[f, 3 * s + 2] = x, y, z


@njit(cache=True)
def closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle abc to p and its region (0 face, 1 edge/vertex).
    Ericson, Real-Time Collision Detection (2005), section 5.1.5."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 1
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 1
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 1
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 1
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0


@njit(cache=True)
def closest_on_facet(fa_type, fa_cur, f, px, py, pz):
    return closest_on_facet_s(fa_type[f], fa_cur[f, 0], fa_cur[f, 1], fa_cur[f, 2], fa_cur[f, 3], fa_cur[f, 4],
                              fa_cur[f, 5], fa_cur[f, 6], fa_cur[f, 7], fa_cur[f, 8], px, py, pz)


@njit(cache=True)
def closest_on_facet_s(typ, f0, f1, f2, f3, f4, f5, f6, f7, f8, px, py, pz):
    """closest_on_facet with the facet row as scalars: the form for hot loops (an array
    argument costs ~60 ns a call, NUMBA_NOTES pitfall 1)."""
    if typ == 0:
        return closest_on_triangle(px, py, pz, f0, f1, f2, f3, f4, f5, f6, f7, f8)
    # rectangle: centre c, half-edge vectors eu, ev; clamp the in-plane coordinates
    cx, cy, cz = f0, f1, f2
    ux, uy, uz = f3, f4, f5
    vx, vy, vz = f6, f7, f8
    rx, ry, rz = px - cx, py - cy, pz - cz
    u = (rx * ux + ry * uy + rz * uz) / (ux * ux + uy * uy + uz * uz)
    v = (rx * vx + ry * vy + rz * vz) / (vx * vx + vy * vy + vz * vz)
    reg = 0
    if u > 1.0:
        u, reg = 1.0, 1
    elif u < -1.0:
        u, reg = -1.0, 1
    if v > 1.0:
        v, reg = 1.0, 1
    elif v < -1.0:
        v, reg = -1.0, 1
    return cx + u * ux + v * vx, cy + u * uy + v * vy, cz + u * uz + v * vz, reg


@njit(cache=True)
def facet_radius(fa_type, fa_cur, f):
    """(centre, bounding radius) of a facet, for the candidate search."""
    if fa_type[f] == 0:
        cx = (fa_cur[f, 0] + fa_cur[f, 3] + fa_cur[f, 6]) / 3.0
        cy = (fa_cur[f, 1] + fa_cur[f, 4] + fa_cur[f, 7]) / 3.0
        cz = (fa_cur[f, 2] + fa_cur[f, 5] + fa_cur[f, 8]) / 3.0
        r = 0.0
        for s in range(3):
            dx = fa_cur[f, 3 * s] - cx
            dy = fa_cur[f, 3 * s + 1] - cy
            dz = fa_cur[f, 3 * s + 2] - cz
            r = max(r, math.sqrt(dx * dx + dy * dy + dz * dz))
        return cx, cy, cz, r
    r = math.sqrt(fa_cur[f, 3] ** 2 + fa_cur[f, 4] ** 2 + fa_cur[f, 5] ** 2
                  + fa_cur[f, 6] ** 2 + fa_cur[f, 7] ** 2 + fa_cur[f, 8] ** 2)
    return fa_cur[f, 0], fa_cur[f, 1], fa_cur[f, 2], r


# ---------------------------------------------------------------- neighbour lists
@njit(cache=True)
def max_displacement2(ns, s_pos, s_pos0):
    m = 0.0
    for i in range(ns):
        dx = s_pos[i, 0] - s_pos0[i, 0]
        dy = s_pos[i, 1] - s_pos0[i, 1]
        dz = s_pos[i, 2] - s_pos0[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d > m:
            m = d
    return m


@njit(cache=True)
def max_facet_displacement(fa_type, fa_cur, fa_build):
    m = 0.0
    for f in range(fa_cur.shape[0]):
        if fa_type[f] == 0:
            for s in range(3):
                d = math.sqrt((fa_cur[f, 3 * s] - fa_build[f, 3 * s]) ** 2 + (fa_cur[f, 3 * s + 1] - fa_build[f, 3 * s + 1]) ** 2
                              + (fa_cur[f, 3 * s + 2] - fa_build[f, 3 * s + 2]) ** 2)
                m = max(m, d)
        else:
            d = 0.0
            for s in range(3):    # centre move + change of both half-edges bounds a corner's move
                d += math.sqrt((fa_cur[f, 3 * s] - fa_build[f, 3 * s]) ** 2 + (fa_cur[f, 3 * s + 1] - fa_build[f, 3 * s + 1]) ** 2
                               + (fa_cur[f, 3 * s + 2] - fa_build[f, 3 * s + 2]) ** 2)
            m = max(m, d)
    return m


@njit(cache=True)
def build_pairs(ns, s_pos, s_rad, s_body, skin, cell_head, cell_next, nl_start, nl_j, nl_h,
                o_start, o_j, o_h):
    """Half Verlet list (i < j, different bodies, gap < skin) from a cell list (O(N)); the
    contact history of pairs already listed is carried over. Returns the pair count, or
    -(needed) if nl_j is too small (nothing is changed then)."""
    if ns == 0:
        nl_start[0] = 0
        return 0
    lox, loy, loz = s_pos[0, 0], s_pos[0, 1], s_pos[0, 2]
    hix, hiy, hiz = lox, loy, loz
    rmax = 0.0
    for i in range(ns):
        lox = min(lox, s_pos[i, 0]); hix = max(hix, s_pos[i, 0])
        loy = min(loy, s_pos[i, 1]); hiy = max(hiy, s_pos[i, 1])
        loz = min(loz, s_pos[i, 2]); hiz = max(hiz, s_pos[i, 2])
        rmax = max(rmax, s_rad[i])
    cs = 2.0 * rmax + skin
    ncap = cell_head.shape[0]
    while True:
        nx = int((hix - lox) / cs) + 1
        ny = int((hiy - loy) / cs) + 1
        nz = int((hiz - loz) / cs) + 1
        if nx * ny * nz <= ncap:
            break
        cs *= 1.26
    # cells as a counting sort (a start offset per cell, the spheres of a cell in ascending
    # order, their positions, radii and bodies copied in that order): the three cells of a row
    # (ex = cx-1..cx+1) are one contiguous range and the search reads memory in order. The
    # candidates come in the order the linked cell list gave (cells in z, y, x order, spheres
    # ascending in each), so the list, and the force sums, are the same.
    ncell = nx * ny * nz
    cstart = np.zeros(ncell + 1, np.int64)
    ccell = np.empty(ns, np.int64)
    for i in range(ns):
        cx = int((s_pos[i, 0] - lox) / cs)
        cy = int((s_pos[i, 1] - loy) / cs)
        cz = int((s_pos[i, 2] - loz) / cs)
        c = (cz * ny + cy) * nx + cx
        ccell[i] = c
        cstart[c + 1] += 1
    for c in range(ncell):
        cstart[c + 1] += cstart[c]
    fill = cstart[:ncell].copy()
    sx = np.empty(ns)
    sy = np.empty(ns)
    sz = np.empty(ns)
    sr = np.empty(ns)
    sb = np.empty(ns, np.int64)
    for i in range(ns):
        c = ccell[i]
        q = fill[c]
        fill[c] = q + 1
        cell_next[q] = i
        sx[q], sy[q], sz[q], sr[q], sb[q] = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2], s_rad[i], s_body[i]
    cap = nl_j.shape[0]
    # the search visits each pair of cells once (half stencil: a cell with itself and its 13
    # neighbours after it in z, y, x order, the same 27-cell neighbourhood) and keeps a pair
    # within r_i + r_j + skin. The list is the full-stencil search's, in its order: a sphere's
    # partners j > i came in cell order, ascending in each cell, i.e. by j's place in the
    # counting sort; each row is put back in that order below. The distance test is the same
    # arithmetic for (i, j) and (j, i) (squares of negated differences, r_i + r_j = r_j + r_i),
    # so the same pairs pass it.
    qpos = np.empty(ns, np.int64)
    for q in range(ns):
        qpos[cell_next[q]] = q
    bi_ = np.empty(cap, np.int64)
    bj_ = np.empty(cap, np.int64)
    n = 0
    nxy = nx * ny
    for c in range(ncell):
        a0, a1 = cstart[c], cstart[c + 1]
        if a0 == a1:
            continue
        cz = c // nxy
        cy = (c - cz * nxy) // nx
        cx = c - cz * nxy - cy * nx
        x0 = max(cx - 1, 0)
        x1 = min(cx + 2, nx)
        for qa in range(a0, a1):
            xa, ya, za, ra, ba = sx[qa], sy[qa], sz[qa], sr[qa], sb[qa]
            ia = cell_next[qa]
            for r in range(5):
                # r = 0: the rest of this cell and the next one in x; 1: the row y + 1;
                # 2-4: the rows y - 1, y, y + 1 of the layer z + 1
                if r == 0:
                    q0, q1 = qa + 1, cstart[(cz * ny + cy) * nx + x1]
                elif r == 1:
                    if cy + 1 >= ny:
                        continue
                    row = (cz * ny + cy + 1) * nx
                    q0, q1 = cstart[row + x0], cstart[row + x1]
                else:
                    ey = cy + r - 3
                    if cz + 1 >= nz or ey < 0 or ey >= ny:
                        continue
                    row = ((cz + 1) * ny + ey) * nx
                    q0, q1 = cstart[row + x0], cstart[row + x1]
                for qb in range(q0, q1):
                    if sb[qb] != ba:
                        dx = sx[qb] - xa
                        dy = sy[qb] - ya
                        dz = sz[qb] - za
                        rc = ra + sr[qb] + skin
                        if dx * dx + dy * dy + dz * dz < rc * rc:
                            if n < cap:
                                ib = cell_next[qb]
                                if ia < ib:
                                    bi_[n], bj_[n] = ia, ib
                                else:
                                    bi_[n], bj_[n] = ib, ia
                            n += 1
    if n > cap:
        return -n       # nothing changed: the caller grows the lists and calls again
    # the old list is kept for the history transfer
    nold = nl_start[ns]
    for i in range(ns + 1):
        o_start[i] = nl_start[i]
    for k in range(nold):
        o_j[k] = nl_j[k]
        for h in range(nl_h.shape[1]):
            o_h[k, h] = nl_h[k, h]
    # rows by i (a counting sort), each row by its partners' place in the cell order
    for i in range(ns + 1):
        nl_start[i] = 0
    for k in range(n):
        nl_start[bi_[k] + 1] += 1
    for i in range(ns):
        nl_start[i + 1] += nl_start[i]
    fill = nl_start[:ns].copy()
    for k in range(n):
        i = bi_[k]
        nl_j[fill[i]] = bj_[k]
        fill[i] += 1
    for i in range(ns):
        k0, k1 = nl_start[i], nl_start[i + 1]
        for k in range(k0 + 1, k1):
            j = nl_j[k]
            qj = qpos[j]
            m = k - 1
            while m >= k0 and qpos[nl_j[m]] > qj:
                nl_j[m + 1] = nl_j[m]
                m -= 1
            nl_j[m + 1] = j
        for k in range(k0, k1):
            j = nl_j[k]
            for h in range(nl_h.shape[1]):
                nl_h[k, h] = 0.0
            for ko in range(o_start[i], o_start[i + 1]):
                if o_j[ko] == j:
                    for h in range(nl_h.shape[1]):
                        nl_h[k, h] = o_h[ko, h]
                    break
    return n


@njit(cache=True)
def build_plane_candidates(ns, s_pos, s_rad, skin, pl_cur, pl_wall, w_kin, sp_h, pl_mask):
    """Bit p of pl_mask[i] = plane p is within r + skin of sphere i (either side), or moves.

    Until the next rebuild a sphere moves less than skin / 2 (the rebuild criterion), so a
    static plane that is no candidate cannot touch it: the force loop skips it. Its contact
    history is zeroed here, which is what the force loop would have done at every step (the
    plane is out of reach). Planes 63 and above are always tested (no bit)."""
    npl = pl_cur.shape[0]
    for i in range(ns):
        px, py, pz, lim = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2], s_rad[i] + skin
        m = 0
        for p in range(min(npl, 63)):
            w = pl_wall[p]
            moving = w_kin[w, 6] != 0.0 or w_kin[w, 7] != 0.0 or w_kin[w, 8] != 0.0 or w_kin[w, 9] != 0.0
            d = (px - pl_cur[p, 0]) * pl_cur[p, 3] + (py - pl_cur[p, 1]) * pl_cur[p, 4] + (pz - pl_cur[p, 2]) * pl_cur[p, 5]
            if moving or (d < lim and d > -lim):
                m |= 1 << p
            elif sp_h[i, p, 6] != 0.0:
                for h in range(sp_h.shape[2]):
                    sp_h[i, p, h] = 0.0
        pl_mask[i] = m


@njit(cache=True)
def build_wall_candidates(ns, s_pos, s_rad, skin, fa_type, fa_cur, fa_wall, wl_start, wl_f, wl_h,
                          ow_start, ow_f, ow_h, bs):
    """Sphere-facet candidates (distance < r + skin), history carried over; brute force over
    facets with a bounding-sphere reject. Returns the count or -(needed).

    ``bs`` (>= nf rows, >= 4 columns; the force loop's per-sphere scratch, free during a
    rebuild) receives each facet's bounding sphere once, so the sphere x facet loop is a bare
    distance test: computing it per pair through ``facet_radius`` (an array-argument call,
    ~60 ns each, NUMBA_NOTES) made a rebuild of the paper-scale pile (2,864 spheres, funnel
    mesh) cost more than the ~15 steps between rebuilds."""
    nf = fa_cur.shape[0]
    cap = wl_f.shape[0]
    total = 0
    for f in range(nf):
        bs[f, 0], bs[f, 1], bs[f, 2], bs[f, 3] = facet_radius(fa_type, fa_cur, f)
    # each wall's box around its facets (a facet lies in the box of its corners): a sphere
    # farther than r + skin outside it in one coordinate is farther than that from each of the
    # wall's facets, so they are skipped at one test per wall (the pile's funnel is 72 of its 74
    # facets and most spheres lie on the plate below it; its long triangles' bounding spheres
    # reach the plate). The box is widened by a margin far above round-off, so it never skips
    # a facet the exact test below would keep: the same candidates.
    nw = 0
    for f in range(nf):
        nw = max(nw, fa_wall[f] + 1)
    wbox = np.empty((max(nw, 1), 6))
    for w in range(nw):
        wbox[w, 0] = wbox[w, 1] = wbox[w, 2] = np.inf
        wbox[w, 3] = wbox[w, 4] = wbox[w, 5] = -np.inf
    for f in range(nf):
        w = fa_wall[f]
        for c in range(3):
            if fa_type[f] == 0:      # triangle: its three corners
                lo = min(fa_cur[f, c], fa_cur[f, 3 + c], fa_cur[f, 6 + c])
                hi = max(fa_cur[f, c], fa_cur[f, 3 + c], fa_cur[f, 6 + c])
            else:                    # rectangle: centre +- |half-edge u| +- |half-edge v|
                e = abs(fa_cur[f, 3 + c]) + abs(fa_cur[f, 6 + c])
                lo = fa_cur[f, c] - e
                hi = fa_cur[f, c] + e
            wbox[w, c] = min(wbox[w, c], lo)
            wbox[w, 3 + c] = max(wbox[w, 3 + c], hi)
    inw = np.zeros(max(nw, 1), np.int64)
    # the facets in runs of one wall (a mesh's facets are consecutive): a wall out of reach
    # skips its run at one test instead of one per facet, in the same facet order
    run_start = np.empty(nf + 1, np.int64)
    nrun = 0
    for f in range(nf):
        if f == 0 or fa_wall[f] != fa_wall[f - 1]:
            run_start[nrun] = f
            nrun += 1
    run_start[nrun] = nf
    for sweep in range(2):
        if sweep == 1:
            if total > cap:
                return -total
            for i in range(ns + 1):
                ow_start[i] = wl_start[i]
            for k in range(wl_start[ns]):
                ow_f[k] = wl_f[k]
                for h in range(wl_h.shape[1]):
                    ow_h[k, h] = wl_h[k, h]
        n = 0
        for i in range(ns):
            if sweep == 1:
                wl_start[i] = n
            px, py, pz, r = s_pos[i, 0], s_pos[i, 1], s_pos[i, 2], s_rad[i]
            m = (r + skin) * (1.0 + 1e-6) + 1e-9
            for w in range(nw):
                inw[w] = (px > wbox[w, 0] - m and px < wbox[w, 3] + m and py > wbox[w, 1] - m
                          and py < wbox[w, 4] + m and pz > wbox[w, 2] - m and pz < wbox[w, 5] + m)
            for ru in range(nrun):
                f0 = run_start[ru]
                if inw[fa_wall[f0]] == 0:
                    continue
                for f in range(f0, run_start[ru + 1]):
                    lim = bs[f, 3] + r + skin
                    dx = px - bs[f, 0]
                    dy = py - bs[f, 1]
                    dz = pz - bs[f, 2]
                    if dx * dx + dy * dy + dz * dz > lim * lim:
                        continue
                    lim = r + skin
                    # the distance to the facet's plane bounds the distance to the facet from
                    # below: a sphere farther than lim from the plane is no candidate (the margin
                    # keeps round-off from dropping one the exact test below would keep). The funnel's
                    # long triangles have large bounding spheres, so most spheres in the funnel
                    # pass the test above and end here.
                    dpl = ((px - fa_cur[f, 0]) * fa_cur[f, 9] + (py - fa_cur[f, 1]) * fa_cur[f, 10]
                           + (pz - fa_cur[f, 2]) * fa_cur[f, 11])
                    if abs(dpl) > lim * (1.0 + 1e-9):
                        continue
                    qx, qy, qz, reg = closest_on_facet_s(fa_type[f], fa_cur[f, 0], fa_cur[f, 1], fa_cur[f, 2],
                                                         fa_cur[f, 3], fa_cur[f, 4], fa_cur[f, 5], fa_cur[f, 6],
                                                         fa_cur[f, 7], fa_cur[f, 8], px, py, pz)
                    if (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2 < lim * lim:
                        if sweep == 1:
                            wl_f[n] = f
                            for h in range(wl_h.shape[1]):
                                wl_h[n, h] = 0.0
                            for k in range(ow_start[i], ow_start[i + 1]):
                                if ow_f[k] == f:
                                    for h in range(wl_h.shape[1]):
                                        wl_h[n, h] = ow_h[k, h]
                                    break
                        n += 1
        total = n
    wl_start[ns] = total
    return total


# ---------------------------------------------------------------- health and energy
@njit(cache=True)
def check_bodies(nb, b_pos, b_vel, b_L, b_mass, vmax, kemax, info, step):
    ke = 0.0
    bmax = 0
    kmax = 0.0
    for b in range(nb):
        s = b_pos[b, 0] + b_pos[b, 1] + b_pos[b, 2] + b_vel[b, 0] + b_vel[b, 1] + b_vel[b, 2] + b_L[b, 0] + b_L[b, 1] + b_L[b, 2]
        if not math.isfinite(s):
            info[0], info[1], info[2], info[3] = ERR_NAN, step, b, s
            return 1
        v2 = b_vel[b, 0] ** 2 + b_vel[b, 1] ** 2 + b_vel[b, 2] ** 2
        if v2 > vmax * vmax:
            info[0], info[1], info[2], info[3] = ERR_SPEED, step, b, math.sqrt(v2)
            return 1
        k = 0.5 * b_mass[b] * v2
        ke += k
        if k > kmax:
            kmax, bmax = k, b
    if kemax > 0.0 and ke > kemax:
        # name the body with the largest translational kinetic energy
        info[0], info[1], info[2], info[3] = ERR_ENERGY, step, bmax, ke
        return 1
    return 0


@njit(cache=True)
def kinetic_energy(nb, b_vel, b_L, b_omega, b_mass, b_flags):
    ke = 0.0
    for b in range(nb):
        if b_flags[b] & 1:
            continue
        ke += 0.5 * b_mass[b] * (b_vel[b, 0] ** 2 + b_vel[b, 1] ** 2 + b_vel[b, 2] ** 2)
        ke += 0.5 * (b_L[b, 0] * b_omega[b, 0] + b_L[b, 1] * b_omega[b, 1] + b_L[b, 2] * b_omega[b, 2])
    return ke


@njit(cache=True)
def elastic_energy(ns, s_pos, s_rad, s_mat, nl_start, nl_j, pp, pl_cur, pl_wall, w_mat,
                   fa_type, fa_cur, fa_wall, wl_start, wl_f):
    """Hertz elastic energy sum (8/15) E* sqrt(R*) delta^2.5 (the integral of Fn) over contacts."""
    e = 0.0
    for i in range(ns):
        for k in range(nl_start[i], nl_start[i + 1]):
            j = nl_j[k]
            d = math.sqrt((s_pos[j, 0] - s_pos[i, 0]) ** 2 + (s_pos[j, 1] - s_pos[i, 1]) ** 2 + (s_pos[j, 2] - s_pos[i, 2]) ** 2)
            delta = s_rad[i] + s_rad[j] - d
            if delta > 0:
                Rs = s_rad[i] * s_rad[j] / (s_rad[i] + s_rad[j])
                e += 8.0 / 15.0 * pp[s_mat[i], s_mat[j], 0] * math.sqrt(Rs) * delta ** 2.5
        for p in range(pl_cur.shape[0]):
            d = ((s_pos[i, 0] - pl_cur[p, 0]) * pl_cur[p, 3] + (s_pos[i, 1] - pl_cur[p, 1]) * pl_cur[p, 4]
                 + (s_pos[i, 2] - pl_cur[p, 2]) * pl_cur[p, 5])
            delta = s_rad[i] - d
            if delta > 0 and d > -s_rad[i]:
                e += 8.0 / 15.0 * pp[s_mat[i], w_mat[pl_wall[p]], 0] * math.sqrt(s_rad[i]) * delta ** 2.5
        for k in range(wl_start[i], wl_start[i + 1]):
            f = wl_f[k]
            qx, qy, qz, reg = closest_on_facet(fa_type, fa_cur, f, s_pos[i, 0], s_pos[i, 1], s_pos[i, 2])
            d = math.sqrt((s_pos[i, 0] - qx) ** 2 + (s_pos[i, 1] - qy) ** 2 + (s_pos[i, 2] - qz) ** 2)
            delta = s_rad[i] - d
            if delta > 0:
                e += 8.0 / 15.0 * pp[s_mat[i], w_mat[fa_wall[f]], 0] * math.sqrt(s_rad[i]) * delta ** 2.5
    return e
