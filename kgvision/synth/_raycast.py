"""Ray casting of the realistic renderer's primitives: one numba kernel over the pixels of a
box, the sub-pixel rays and the sub-frame times of an exposure.

Primitives (``kind``; 9 parameters each, per sub-frame time, sub-row and row):

* 0 sphere: centre (3), unused (3), radius;
* 1 finite cylinder with flat ends: centre (3), unit axis (3), half length, radius;
* 2 axis-aligned ellipsoid: centre (3), unused (3), three semi-axes.

Intersections are the textbook quadratics (a ray ``o + t d``; Glassner, "An Introduction to
Ray Tracing", 1989, ch. 2); shading is Lambert's cosine law with an ambient term.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _sphere(o, d, c0, c1, c2, r):
    ox, oy, oz = o[0] - c0, o[1] - c1, o[2] - c2
    b = d[0] * ox + d[1] * oy + d[2] * oz
    cc = ox * ox + oy * oy + oz * oz - r * r
    disc = b * b - cc
    if disc <= 0:
        return np.inf, 0.0, 0.0, 0.0
    t = -b - math.sqrt(disc)
    if t <= 0:
        return np.inf, 0.0, 0.0, 0.0
    return t, (ox + t * d[0]) / r, (oy + t * d[1]) / r, (oz + t * d[2]) / r


@njit(cache=True)
def _ellipsoid(o, d, c0, c1, c2, a, b, c):
    ox, oy, oz = (o[0] - c0) / a, (o[1] - c1) / b, (o[2] - c2) / c
    dx, dy, dz = d[0] / a, d[1] / b, d[2] / c
    A = dx * dx + dy * dy + dz * dz
    B = dx * ox + dy * oy + dz * oz
    C = ox * ox + oy * oy + oz * oz - 1.0
    disc = B * B - A * C
    if disc <= 0:
        return np.inf, 0.0, 0.0, 0.0
    t = (-B - math.sqrt(disc)) / A
    if t <= 0:
        return np.inf, 0.0, 0.0, 0.0
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    nx, ny, nz = px / a, py / b, pz / c
    n = math.sqrt(nx * nx + ny * ny + nz * nz)
    return t, nx / n, ny / n, nz / n


@njit(cache=True)
def _cylinder(o, d, c0, c1, c2, a0, a1, a2, h, r):
    wx, wy, wz = o[0] - c0, o[1] - c1, o[2] - c2
    da = d[0] * a0 + d[1] * a1 + d[2] * a2
    wa = wx * a0 + wy * a1 + wz * a2
    dpx, dpy, dpz = d[0] - da * a0, d[1] - da * a1, d[2] - da * a2
    wpx, wpy, wpz = wx - wa * a0, wy - wa * a1, wz - wa * a2
    A = dpx * dpx + dpy * dpy + dpz * dpz
    B = 2.0 * (dpx * wpx + dpy * wpy + dpz * wpz)
    C = wpx * wpx + wpy * wpy + wpz * wpz - r * r
    best = np.inf
    nx = ny = nz = 0.0
    disc = B * B - 4.0 * A * C
    if disc > 0 and A > 1e-12:
        t = (-B - math.sqrt(disc)) / (2.0 * A)
        s = wa + t * da
        if t > 0 and abs(s) <= h:
            best = t
            px, py, pz = wx + t * d[0], wy + t * d[1], wz + t * d[2]
            nx, ny, nz = (px - s * a0) / r, (py - s * a1) / r, (pz - s * a2) / r
    if abs(da) > 1e-12:
        for sign in (1.0, -1.0):
            t = (sign * h - wa) / da
            if 0 < t < best:
                px, py, pz = wx + t * d[0], wy + t * d[1], wz + t * d[2]
                pa = px * a0 + py * a1 + pz * a2
                qx, qy, qz = px - pa * a0, py - pa * a1, pz - pa * a2
                if qx * qx + qy * qy + qz * qz <= r * r:
                    best = t
                    nx, ny, nz = sign * a0, sign * a1, sign * a2
    return best, nx, ny, nz


@njit(cache=True)
def cast(rays, y0, x0, bh, bw, ss, o, kinds, params, cols, light, ambient):
    """Accumulated colour (bh, bw, 3) and hit count (bh, bw) over ``rays`` (S = ss*ss, H, W,
    3; sub-ray ``s`` lies in sub-row ``s // ss``) and the sub-frame times of ``params``
    (P, n_t, ss, bh, 9)."""
    S = rays.shape[0]
    n_t = params.shape[1]
    P = kinds.shape[0]
    acc = np.zeros((bh, bw, 3), np.float32)
    cov = np.zeros((bh, bw), np.float32)
    for i in range(bh):
        for j in range(bw):
            for s in range(S):
                d = rays[s, y0 + i, x0 + j]
                iy = s // ss
                for k in range(n_t):
                    best = np.inf
                    nx = ny = nz = 0.0
                    pb = -1
                    for p in range(P):
                        q = params[p, k, iy, i]
                        if kinds[p] == 0:
                            t, ax, ay, az = _sphere(o, d, q[0], q[1], q[2], q[6])
                        elif kinds[p] == 1:
                            t, ax, ay, az = _cylinder(o, d, q[0], q[1], q[2], q[3], q[4],
                                                      q[5], q[6], q[7])
                        else:
                            t, ax, ay, az = _ellipsoid(o, d, q[0], q[1], q[2], q[6], q[7],
                                                       q[8])
                        if t < best:
                            best, nx, ny, nz, pb = t, ax, ay, az, p
                    if pb >= 0:
                        lam = nx * light[0] + ny * light[1] + nz * light[2]
                        lam = ambient + (1.0 - ambient) * max(lam, 0.0)
                        for ch in range(3):
                            acc[i, j, ch] += lam * cols[pb, ch]
                        cov[i, j] += 1.0
    return acc, cov


@njit(cache=True)
def shadow(P, y0, y1, x0, x1, centres, r, light, penumbra):
    """Shadow factor (0..1) on the background points ``P[y0:y1, x0:x1]`` of spheres of
    radius ``r`` at ``centres`` lit from the direction ``light``: the lamp's ray from a point
    passes a centre closer than ``r`` (a soft edge ``penumbra`` mm wide: the lamp's size)."""
    out = np.zeros((y1 - y0, x1 - x0), np.float32)
    for i in range(y0, y1):
        for j in range(x0, x1):
            best = 0.0
            for k in range(centres.shape[0]):
                vx = centres[k, 0] - P[i, j, 0]
                vy = centres[k, 1] - P[i, j, 1]
                vz = centres[k, 2] - P[i, j, 2]
                along = vx * light[0] + vy * light[1] + vz * light[2]
                if along <= 0:
                    continue
                dp = math.sqrt(max(vx * vx + vy * vy + vz * vz - along * along, 0.0))
                s = min(max((r - dp) / penumbra + 0.5, 0.0), 1.0)
                if s > best:
                    best = s
            out[i - y0, j - x0] = best
    return out


@njit(cache=True)
def _pile_height(x, z, xa, hc, top_h, s_left, s_right):
    r = math.sqrt((x - xa) ** 2 + z * z)
    s = s_left if x < xa else s_right
    return min(max(hc - s * r, 0.0), top_h)


@njit(cache=True)
def cast_pile(rays, o, xa, hc, top_h, s_left, s_right, r_max, z_max, step, light, ambient):
    """A heap on the plane Y = 0: two half-cones of slopes ``s_left`` (X < xa) and
    ``s_right`` about the vertical axis through (xa, 0, 0), apex height ``hc``, cut flat at
    ``top_h``. Rays (H, W, 3) from ``o`` are marched in ``step`` mm through the heap's box
    and refined by bisection; returns the shading (H, W) (NaN: no hit) and the hit points."""
    H, W = rays.shape[0], rays.shape[1]
    lum = np.full((H, W), np.nan, np.float32)
    pts = np.zeros((H, W, 3), np.float32)
    for i in range(H):
        for j in range(W):
            d = rays[i, j]
            # the box |X - xa| <= r_max, 0 <= Y <= top_h, |Z| <= z_max: slab intersection
            t0, t1 = 0.0, 1e9
            for ax, lo, hi in ((0, xa - r_max, xa + r_max), (1, -1e-6, top_h + 1e-6),
                               (2, -z_max, z_max)):
                if abs(d[ax]) < 1e-12:
                    if o[ax] < lo or o[ax] > hi:
                        t0, t1 = 1.0, 0.0
                else:
                    ta, tb = (lo - o[ax]) / d[ax], (hi - o[ax]) / d[ax]
                    if ta > tb:
                        ta, tb = tb, ta
                    t0, t1 = max(t0, ta), min(t1, tb)
            if t0 >= t1:
                continue
            t = t0
            prev = t
            hit = False
            while t <= t1:
                x, y, z = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
                if y <= _pile_height(x, z, xa, hc, top_h, s_left, s_right) and y >= 0:
                    hit = True
                    break
                prev = t
                t += step
            if not hit:
                continue
            a, b = prev, t
            for _ in range(30):
                m = 0.5 * (a + b)
                x, y, z = o[0] + m * d[0], o[1] + m * d[1], o[2] + m * d[2]
                if y <= _pile_height(x, z, xa, hc, top_h, s_left, s_right):
                    b = m
                else:
                    a = m
            x, y, z = o[0] + b * d[0], o[1] + b * d[1], o[2] + b * d[2]
            e = 0.05
            gx = (_pile_height(x + e, z, xa, hc, top_h, s_left, s_right) -
                  _pile_height(x - e, z, xa, hc, top_h, s_left, s_right)) / (2 * e)
            gz = (_pile_height(x, z + e, xa, hc, top_h, s_left, s_right) -
                  _pile_height(x, z - e, xa, hc, top_h, s_left, s_right)) / (2 * e)
            n = math.sqrt(gx * gx + 1.0 + gz * gz)
            nl = (-gx * light[0] + light[1] - gz * light[2]) / n
            lum[i, j] = ambient + (1.0 - ambient) * max(nl, 0.0)
            pts[i, j, 0], pts[i, j, 1], pts[i, j, 2] = x, y, z
    return lum, pts
