"""Triangle meshes of the benches (numpy only: vertices (V, 3) in m, triangles (T, 3) int).

Each builder returns ``(vertices, triangles)`` for the engine's mesh walls. Normals do not matter
for contact (a sphere touches a triangle from either side), so the winding is not fixed.
"""
from __future__ import annotations

import math

import numpy as np


def frustum(r_bottom, r_top, z_bottom, z_top, n=32, centre=(0.0, 0.0)):
    """Open cone frustum about a vertical axis through ``centre`` (x, y): a funnel's wall."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    cx, cy = centre
    lo = np.stack([cx + r_bottom * np.cos(a), cy + r_bottom * np.sin(a), np.full(n, z_bottom)], 1)
    hi = np.stack([cx + r_top * np.cos(a), cy + r_top * np.sin(a), np.full(n, z_top)], 1)
    V = np.concatenate([lo, hi])
    i = np.arange(n)
    j = (i + 1) % n
    T = np.concatenate([np.stack([i, j, n + i], 1), np.stack([j, n + j, n + i], 1)])
    return V, T.astype(np.int64)


def cylinder_arc(radius, z0, z1, a0, a1, n=24, centre=(0.0, 0.0)):
    """Part of a vertical cylinder wall between polar angles ``a0 < a1`` (rad, from +x toward +y)."""
    a = np.linspace(a0, a1, n + 1)
    cx, cy = centre
    lo = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a), np.full(n + 1, z0)], 1)
    hi = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a), np.full(n + 1, z1)], 1)
    V = np.concatenate([lo, hi])
    i = np.arange(n)
    m = n + 1
    T = np.concatenate([np.stack([i, i + 1, m + i], 1), np.stack([i + 1, m + i + 1, m + i], 1)])
    return V, T.astype(np.int64)


def annulus(r_in, r_out, z, n=32, centre=(0.0, 0.0)):
    """Flat ring at height ``z`` (``r_in = 0`` gives a disc)."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    cx, cy = centre
    outer = np.stack([cx + r_out * np.cos(a), cy + r_out * np.sin(a), np.full(n, z)], 1)
    i = np.arange(n)
    j = (i + 1) % n
    if r_in <= 0:
        V = np.concatenate([outer, [[cx, cy, z]]])
        T = np.stack([i, j, np.full(n, n)], 1)
    else:
        inner = np.stack([cx + r_in * np.cos(a), cy + r_in * np.sin(a), np.full(n, z)], 1)
        V = np.concatenate([outer, inner])
        T = np.concatenate([np.stack([i, j, n + i], 1), np.stack([j, n + j, n + i], 1)])
    return V, T.astype(np.int64)


def rectangle(p0, u, v):
    """The rectangle ``p0 + s u + t v``, s, t in [0, 1] (two triangles)."""
    p0, u, v = (np.asarray(w, float) for w in (p0, u, v))
    V = np.stack([p0, p0 + u, p0 + u + v, p0 + v])
    return V, np.array([[0, 1, 2], [0, 2, 3]], np.int64)


def merge(*meshes):
    """One mesh from several (vertex indices shifted)."""
    Vs, Ts, off = [], [], 0
    for V, T in meshes:
        Vs.append(V)
        Ts.append(T + off)
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Ts)
