"""Multi-sphere clump templates: the real solid gives mass, centre of mass and inertia; a
generated set of spheres inside it gives the contact geometry.

Solids (design frame: cylinder axis along x, centred; half-cylinder: axis along x, flat face in
z = 0, material at z >= 0):
    {"type": "sphere", "radius": r}
    {"type": "cylinder", "length": L, "diameter": D}
    {"type": "half_cylinder", "length": L, "diameter": D}
    {"type": "spheres"}   the union of the given spheres (mass properties by voxel integration)

A template is stored in its principal frame: origin at the centre of mass, axes along the
principal axes of inertia (so the body's inertia tensor is diagonal, as the integrator needs).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from kgvision.errors import UserError


@dataclass(frozen=True)
class Template:
    """A rigid body made of spheres. Arrays in the principal frame (m, kg, kg m^2)."""

    name: str
    centers: np.ndarray       # (n, 3) sphere centres, principal body frame
    radii: np.ndarray         # (n,)
    mass_per_density: float   # volume of the real solid [m^3]
    inertia_per_density: np.ndarray   # (3,) principal moments / density [m^5]
    material: str = "stalk"
    ratio: float = 1.0
    solid: dict = field(default_factory=dict)
    design_com: np.ndarray = field(default_factory=lambda: np.zeros(3))   # COM in design frame
    design_axes: np.ndarray = field(default_factory=lambda: np.eye(3))   # columns = principal axes

    @property
    def volume(self) -> float:
        return self.mass_per_density

    def mass(self, density: float) -> float:
        return density * self.mass_per_density

    def inertia(self, density: float) -> np.ndarray:
        return density * self.inertia_per_density

    @property
    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.centers, axis=1) + self.radii))


# --------------------------------------------------------------------------- solids
def _inside(solid: dict, p: np.ndarray, spheres: np.ndarray | None = None) -> np.ndarray:
    t = solid["type"]
    if t == "sphere":
        return np.sum(p * p, axis=1) <= solid["radius"] ** 2
    if t == "cylinder":
        R, L = solid["diameter"] / 2, solid["length"]
        return (np.abs(p[:, 0]) <= L / 2) & (p[:, 1] ** 2 + p[:, 2] ** 2 <= R * R)
    if t == "half_cylinder":
        R, L = solid["diameter"] / 2, solid["length"]
        return (np.abs(p[:, 0]) <= L / 2) & (p[:, 1] ** 2 + p[:, 2] ** 2 <= R * R) & (p[:, 2] >= 0)
    if t == "spheres":
        ins = np.zeros(len(p), bool)
        for x, y, z, r in spheres:
            ins |= np.sum((p - [x, y, z]) ** 2, axis=1) <= r * r
        return ins
    raise UserError(f"unknown solid type '{t}'; known: sphere, cylinder, half_cylinder, spheres")


def _depth_ok(solid: dict, c: np.ndarray, r: float) -> np.ndarray:
    """Centres c whose sphere of radius r lies inside the solid."""
    t = solid["type"]
    if t == "cylinder" or t == "half_cylinder":
        R, L = solid["diameter"] / 2, solid["length"]
        ok = (np.abs(c[:, 0]) <= L / 2 - r + 1e-12) & (np.hypot(c[:, 1], c[:, 2]) <= R - r + 1e-12)
        if t == "half_cylinder":
            ok &= c[:, 2] >= r - 1e-12
        return ok
    if t == "sphere":
        return np.linalg.norm(c, axis=1) <= solid["radius"] - r + 1e-12
    raise UserError(f"cannot generate a filling for solid '{t}'; give 'spheres' explicitly")


def _bbox(solid: dict, spheres=None) -> tuple[np.ndarray, np.ndarray]:
    t = solid["type"]
    if t == "sphere":
        r = solid["radius"]
        return -np.full(3, r), np.full(3, r)
    if t in ("cylinder", "half_cylinder"):
        R, L = solid["diameter"] / 2, solid["length"]
        lo, hi = np.array([-L / 2, -R, -R]), np.array([L / 2, R, R])
        if t == "half_cylinder":
            lo[2] = 0.0
        return lo, hi
    s = np.asarray(spheres, float)
    return (s[:, :3] - s[:, 3:]).min(0), (s[:, :3] + s[:, 3:]).max(0)


def analytic_mass_properties(solid: dict):
    """(volume, COM, inertia tensor / density) in the design frame, or None if not analytic.

    Cylinder: V = pi R^2 L, I_axial = V R^2/2, I_transverse = V (R^2/4 + L^2/12) (any mechanics
    handbook). Half-cylinder (flat face z = 0): V = pi R^2 L / 2, centroid z_c = 4R/(3 pi); about
    the axis line the moments are half the full cylinder's with half the mass, then shifted to the
    centroid with the parallel-axis theorem: I_xx = V (R^2/2 - z_c^2), I_yy = V (R^2/4 + L^2/12
    - z_c^2), I_zz = V (R^2/4 + L^2/12).
    """
    t = solid["type"]
    if t == "sphere":
        r = solid["radius"]
        V = 4.0 / 3.0 * math.pi * r ** 3
        return V, np.zeros(3), np.eye(3) * 0.4 * V * r * r
    if t == "cylinder":
        R, L = solid["diameter"] / 2, solid["length"]
        V = math.pi * R * R * L
        return V, np.zeros(3), np.diag([V * R * R / 2, V * (R * R / 4 + L * L / 12), V * (R * R / 4 + L * L / 12)])
    if t == "half_cylinder":
        R, L = solid["diameter"] / 2, solid["length"]
        V = math.pi * R * R * L / 2
        zc = 4 * R / (3 * math.pi)
        return V, np.array([0.0, 0.0, zc]), np.diag(
            [V * (R * R / 2 - zc * zc), V * (R * R / 4 + L * L / 12 - zc * zc), V * (R * R / 4 + L * L / 12)])
    return None


def voxel_mass_properties(solid: dict, spheres=None, n: int = 120):
    """(volume, COM, inertia tensor / density) by midpoint voxel integration on an n^3 grid."""
    lo, hi = _bbox(solid, spheres)
    h = (hi - lo) / n
    axes = [lo[k] + (np.arange(n) + 0.5) * h[k] for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    p = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    p = p[_inside(solid, p, spheres)]
    dV = float(np.prod(h))
    V = len(p) * dV
    com = p.mean(0)
    q = p - com
    r2 = np.sum(q * q, 1)
    I = (np.eye(3) * r2.sum() - q.T @ q) * dV
    return V, com, I


# --------------------------------------------------------------------------- filling
def generate_filling(solid: dict, radii, coverage: float = 0.95, max_spheres: int = 16,
                     min_gain: float = 0.01, grid: int = 28) -> np.ndarray:
    """Greedy set cover: spheres of the given radii, each inside the solid, chosen one at a time
    to cover the most still-uncovered solid volume (voxels), until ``coverage`` of what the
    spheres can reach is covered or a sphere adds less than ``min_gain`` of the volume.
    Returns (n, 4) [x, y, z, r] in the design frame. Deterministic."""
    lo, hi = _bbox(solid)
    h = (hi - lo) / grid
    axes = [lo[k] + (np.arange(grid) + 0.5) * h[k] for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    vox = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    vox = vox[_inside(solid, vox)]
    cand_c, cand_r = [], []
    for r in sorted(radii, reverse=True):
        step = r / 2
        # a grid centred on the box so that symmetric placements are candidates
        ax = []
        for k in range(3):
            mid, half = (lo[k] + hi[k]) / 2, (hi[k] - lo[k]) / 2
            m = max(int(math.floor((half - r) / step + 1e-9)), 0)
            ax.append(mid + step * np.arange(-m, m + 1))
        C = np.stack([g.ravel() for g in np.meshgrid(*ax, indexing="ij")], 1)
        C = C[_depth_ok(solid, C, r)]
        cand_c.append(C)
        cand_r.append(np.full(len(C), r))
    if not cand_c:
        raise UserError(f"no sphere of radii {list(radii)} fits inside solid {solid}")
    C = np.concatenate(cand_c)
    Rr = np.concatenate(cand_r)
    cover = np.zeros((len(C), len(vox)), bool)
    # squared distances summed coordinate by coordinate: the same sum, (dx^2 + dy^2) + dz^2, as
    # a sum over a 3-long last axis, without the (256, n, 3) temporary (5 times faster)
    vx, vy, vz = (np.ascontiguousarray(vox[:, k]) for k in range(3))
    for a in range(0, len(C), 256):
        b = slice(a, a + 256)
        d2 = (C[b, 0, None] - vx) ** 2 + (C[b, 1, None] - vy) ** 2 + (C[b, 2, None] - vz) ** 2
        cover[b] = d2 <= Rr[b, None] ** 2
    reach = cover.any(0)
    covered = np.zeros(len(vox), bool)
    chosen = []
    # gain = what each candidate would still cover, kept up to date by subtracting the newly
    # covered voxels' columns (integer counts: the same gains, so the same choices, as
    # recounting (cover & ~covered) every round, at a fraction of the cost)
    gain = cover.sum(1)
    while len(chosen) < max_spheres:
        k = int(np.argmax(gain))
        if gain[k] < min_gain * len(vox):
            break
        chosen.append(k)
        new = cover[k] & ~covered
        gain = gain - cover[:, new].sum(1)
        covered |= cover[k]
        if covered.sum() >= coverage * reach.sum():
            break
    return np.column_stack([C[chosen], Rr[chosen]])


# --------------------------------------------------------------------------- templates
def make_template(spec: dict, source: str = "template") -> Template:
    """Build a Template from a JSON-like spec (see kgsim/data/stalk_templates.json)."""
    try:
        name = spec["name"]
        solid = dict(spec["solid"])
    except (KeyError, TypeError):
        raise UserError(f"{source}: each template needs 'name' and 'solid'") from None
    known = {"sphere": ("radius",), "cylinder": ("length", "diameter"), "half_cylinder": ("length", "diameter"),
             "spheres": ()}
    if solid.get("type") not in known:
        raise UserError(f"{source}, template '{name}': unknown solid type '{solid.get('type')}'; "
                        f"known: {sorted(known)}")
    for k in known[solid["type"]]:
        if not isinstance(solid.get(k), (int, float)) or solid[k] <= 0:
            raise UserError(f"{source}, template '{name}': solid needs a positive number '{k}' (metres)")
    if solid["type"] == "spheres" and "spheres" not in spec:
        raise UserError(f"{source}, template '{name}': solid 'spheres' needs a 'spheres' list [[x, y, z, r], ...]")
    if "spheres" in spec:
        sph = np.asarray(spec["spheres"], float).reshape(-1, 4)
    elif solid["type"] == "sphere":
        sph = np.array([[0.0, 0.0, 0.0, solid["radius"]]])
    else:
        if "radii" not in spec:
            raise UserError(f"{source}, template '{name}': give 'radii' (filling) or 'spheres'")
        sph = generate_filling(solid, spec["radii"], **spec.get("fill", {}))
    mp = analytic_mass_properties(solid)
    if mp is None:
        mp = voxel_mass_properties(solid, sph)
    V, com, I = mp
    w, axes = np.linalg.eigh(I)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    centers = (sph[:, :3] - com) @ axes
    return Template(name=name, centers=np.ascontiguousarray(centers), radii=sph[:, 3].copy(),
                    mass_per_density=float(V), inertia_per_density=w, material=spec.get("material", "stalk"),
                    ratio=float(spec.get("ratio", 1.0)), solid=solid, design_com=com, design_axes=axes)


def sphere_template(radius: float, material: str = "stalk", name: str = "sphere") -> Template:
    """The one-sphere case."""
    return make_template({"name": name, "solid": {"type": "sphere", "radius": radius}, "material": material})


def load_templates(path: str | Path | None = None) -> dict[str, Template]:
    """Templates from a JSON file (default: the paper's stalks in kgsim/data/stalk_templates.json)."""
    if path is None:
        txt = resources.files("kgsim").joinpath("data/stalk_templates.json").read_text()
        src = "kgsim/data/stalk_templates.json"
    else:
        try:
            txt = Path(path).read_text()
        except OSError as exc:
            raise UserError(f"{path}: cannot read template file ({exc})") from None
        src = str(path)
    return _parse(txt, src)


@lru_cache(maxsize=8)
def _parse(txt: str, src: str) -> dict[str, Template]:
    try:
        d = json.loads(txt)
    except json.JSONDecodeError as exc:
        raise UserError(f"{src}: not valid JSON ({exc})") from None
    return {t.name: t for t in (make_template(s, src) for s in d.get("templates", []))}


def paper_templates() -> dict[str, Template]:
    return load_templates()
