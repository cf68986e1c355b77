"""Walls: infinite planes, finite rectangular plates, triangle meshes (funnel, box/chamber),
each with a material and a kinematic motion (translation, rotation at an rpm, tilting)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kgvision.errors import UserError


def _unit(v, what: str) -> np.ndarray:
    v = np.asarray(v, float).reshape(3)
    n = np.linalg.norm(v)
    if not np.isfinite(n) or n == 0:
        raise UserError(f"{what}: need a non-zero 3-vector, got {v}")
    return v / n


@dataclass(frozen=True)
class Motion:
    """Rigid motion of a wall: rotation about the axis through ``point`` along ``axis`` at
    ``omega`` rad/s plus a translation at ``velocity``, both active for t0 <= t < t1."""

    point: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (0.0, 0.0, 1.0)
    omega: float = 0.0
    velocity: tuple = (0.0, 0.0, 0.0)
    t0: float = 0.0
    t1: float = math.inf

    @staticmethod
    def rotation(point, axis, rpm: float, t0: float = 0.0, t1: float = math.inf) -> "Motion":
        """Spin at ``rpm`` revolutions per minute (omega = 2 pi rpm / 60), right-handed about axis."""
        return Motion(tuple(point), tuple(_unit(axis, "rotation axis")), 2 * math.pi * rpm / 60.0,
                      (0.0, 0.0, 0.0), t0, t1)

    @staticmethod
    def tilt(point, axis, rate_deg_s: float, max_angle_deg: float = 90.0, t0: float = 0.0) -> "Motion":
        """Tilt about a (horizontal) axis at ``rate_deg_s`` until ``max_angle_deg`` is reached."""
        if rate_deg_s == 0:
            raise UserError("tilt rate must be non-zero")
        om = math.radians(rate_deg_s)
        return Motion(tuple(point), tuple(_unit(axis, "tilt axis")), om, (0.0, 0.0, 0.0), t0,
                      t0 + abs(math.radians(max_angle_deg) / om))

    @staticmethod
    def translation(velocity, t0: float = 0.0, t1: float = math.inf) -> "Motion":
        return Motion((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0, tuple(velocity), t0, t1)

    def row(self) -> np.ndarray:
        return np.array([*self.point, *_unit(self.axis, "motion axis"), self.omega, *self.velocity,
                         self.t0, self.t1], float)


STATIC = Motion()


@dataclass
class Plane:
    """Infinite plane through ``point``; particles live on the side ``normal`` points to."""

    point: tuple
    normal: tuple
    material: str = "steel"
    motion: Motion = STATIC
    name: str = "plane"


@dataclass
class Plate:
    """Finite rectangle: centre, half-edge vectors ``u`` and ``v`` (two-sided)."""

    center: tuple
    u: tuple
    v: tuple
    material: str = "steel"
    motion: Motion = STATIC
    name: str = "plate"


@dataclass
class Mesh:
    """Triangle mesh (two-sided triangles): vertices (n, 3) [m], triangles (m, 3) indices."""

    vertices: np.ndarray
    triangles: np.ndarray
    material: str = "steel"
    motion: Motion = STATIC
    name: str = "mesh"

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, float).reshape(-1, 3)
        self.triangles = np.asarray(self.triangles, np.int64).reshape(-1, 3)
        if len(self.triangles) and (self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)):
            raise UserError(f"mesh '{self.name}': triangle index out of range 0..{len(self.vertices) - 1}")


def funnel(z_outlet: float, r_outlet: float, r_top: float, height: float, n: int = 32,
           center=(0.0, 0.0), material: str = "steel", name: str = "funnel") -> Mesh:
    """Cone frustum (open at both ends) with its outlet circle of radius r_outlet at height
    z_outlet and its rim of radius r_top at z_outlet + height."""
    if not (0 < r_outlet < r_top and height > 0 and n >= 3):
        raise UserError("funnel: need 0 < r_outlet < r_top, height > 0, n >= 3")
    a = 2 * np.pi * np.arange(n) / n
    cx, cy = center
    lo = np.column_stack([cx + r_outlet * np.cos(a), cy + r_outlet * np.sin(a), np.full(n, z_outlet)])
    hi = np.column_stack([cx + r_top * np.cos(a), cy + r_top * np.sin(a), np.full(n, z_outlet + height)])
    tris = []
    for k in range(n):
        k2 = (k + 1) % n
        tris += [[k, k2, n + k], [k2, n + k2, n + k]]
    return Mesh(np.vstack([lo, hi]), np.array(tris), material, STATIC, name)


def box_mesh(lo, hi, open_top: bool = True, material: str = "steel", name: str = "box") -> Mesh:
    """Axis-aligned box (chamber) as a triangle mesh, optionally without its top face."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])])
    quads = [[0, 1, 3, 2], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    if not open_top:
        quads.append([4, 5, 7, 6])
    tris = [t for a, b, c, d in quads for t in ([a, b, c], [a, c, d])]
    return Mesh(v, np.array(tris), material, STATIC, name)


def box_planes(lo, hi, open_top: bool = True, material: str = "steel") -> list[Plane]:
    """Axis-aligned box of infinite planes (floor, four sides, optional lid) facing inwards."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ps = [Plane(tuple(lo), (0, 0, 1), material, name="floor"),
          Plane(tuple(lo), (1, 0, 0), material, name="x-"), Plane(tuple(hi), (-1, 0, 0), material, name="x+"),
          Plane(tuple(lo), (0, 1, 0), material, name="y-"), Plane(tuple(hi), (0, -1, 0), material, name="y+")]
    if not open_top:
        ps.append(Plane(tuple(hi), (0, 0, -1), material, name="lid"))
    return ps


def wall_triangles(wall) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of a wall for output; a plane is drawn as a 1 m square."""
    if isinstance(wall, Mesh):
        return wall.vertices, wall.triangles
    if isinstance(wall, Plate):
        c, u, v = (np.asarray(x, float) for x in (wall.center, wall.u, wall.v))
    else:
        c = np.asarray(wall.point, float)
        n = _unit(wall.normal, "plane normal")
        t = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        u = 0.5 * t / np.linalg.norm(t)
        v = np.cross(n, u)
    verts = np.array([c - u - v, c + u - v, c + u + v, c - u + v])
    return verts, np.array([[0, 1, 2], [0, 2, 3]])
