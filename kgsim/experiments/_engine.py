"""The one place where the virtual bench tests touch the DEM engine (``kgsim.Scene``).

``Bench`` is a thin wrapper: materials from ``Params``, walls from arrays, bodies, a run loop
with a sampling callback that may stop the run, and the arrays the measurements read.
"""
from __future__ import annotations

import hashlib
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from kgsim.factory import Factory
from kgsim.geometry import Mesh, Motion, Plate
from kgsim.materials import paper_materials
from kgsim.scene import Scene
from kgsim.shapes import paper_templates

from ._params import PARAMETER_NAMES, Params


@lru_cache(maxsize=1)
def _templates():
    return paper_templates()


def template(name: str):
    """A paper stalk template by name (small, medium, large, semi)."""
    from kgvision.errors import UserError
    t = _templates()
    if name not in t:
        raise UserError(f"unknown stalk template '{name}'; known: {', '.join(t)}")
    return t[name]


def templates_signature(names) -> str:
    """Hash of the templates' geometry (a changed filling invalidates cached scenes)."""
    h = hashlib.sha256()
    for n in names:
        t = template(n)
        h.update(np.ascontiguousarray(t.centers).tobytes())
        h.update(np.ascontiguousarray(t.radii).tobytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def engine_version() -> str:
    """The engine's version for cache keys: kgsim's version plus the sha256 of every source
    and data file of the package (relative path and bytes, in sorted order), so an edit of
    any kernel, contact law, template or bench invalidates the cached fillings and the
    campaign's stored runs (a hand-kept version string is not bumped for every change, and a
    stale cache then gives another answer than a fresh machine)."""
    import kgsim
    root = Path(kgsim.__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*")):
        if not f.is_file() or "__pycache__" in f.parts or f.suffix in (".pyc", ".nbi", ".nbc"):
            continue
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return f"{getattr(kgsim, '__version__', '0')}+src.{h.hexdigest()[:16]}"


def materials_for(params: Params):
    return paper_materials(rolling=params.rolling_model,
                           **{k: getattr(params, k) for k in PARAMETER_NAMES})


def engine_info(bench: "Bench") -> dict:
    sc = bench.scene
    return {"dt_s": sc.dt, "steps": sc.step, "free_flight_steps": sc.n_free_steps,
            "n_bodies": sc.n_bodies, "n_spheres": sc.n_spheres,
            "rolling": sc.materials.rolling, "effects": sorted(sc.effects)}


class Bench:
    """A scene for one virtual test.

    Parameters
    ----------
    params : Params
    templates : list of Template (registered up front, so sphere radii are known for dt)
    walls : bool, unused marker for a wall-free (flight) scene
    dt_fraction : fraction of the Rayleigh time of the smallest sphere (engine default 0.15)
    """

    def __init__(self, params: Params, templates=(), walls: bool = True,
                 dt_fraction: float = 0.15, **scene_kw):
        self.params = params
        self.scene = Scene(materials_for(params), dt_fraction=dt_fraction, **scene_kw)
        for name, values in params.effect_settings():
            self.scene.set_effect(name, **values)
        for t in templates:
            self.scene.add_template(t)
        self.gate = None
        self._tilt = {}

    # ------------------------------------------------------------- building
    def add_template(self, t):
        return self.scene.add_template(t)

    def plate(self, centre, normal, half_size, material="steel", motion=None) -> int:
        """Finite plate (rectangle) centred at ``centre`` with the given normal (x/y aligned)."""
        n = np.asarray(normal, float)
        n = n / np.linalg.norm(n)
        a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
        u = np.cross(n, np.cross(a, n))
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        hu, hv = half_size
        return self.scene.add_wall(Plate(tuple(centre), tuple(u * hu), tuple(v * hv), material,
                                         motion or Motion()))

    def tilting_plate(self, hinge_point, hinge_axis, length, width, angle0, rate, t_start,
                      material="steel") -> int:
        """A plate hinged along ``hinge_axis`` (x) through ``hinge_point``, extending ``length``
        along +y from the hinge at angle ``angle0`` (rad) and tilting up at ``rate`` rad/s from
        ``t_start``."""
        c = np.array([0.0, length / 2, 0.0])
        ca, sa = math.cos(angle0), math.sin(angle0)
        rot = lambda v: np.array([v[0], ca * v[1] - sa * v[2], sa * v[1] + ca * v[2]])
        centre = np.asarray(hinge_point, float) + rot(c)
        u = rot(np.array([width / 2, 0.0, 0.0]))
        v = rot(np.array([0.0, length / 2, 0.0]))
        mot = Motion(tuple(hinge_point), tuple(hinge_axis), rate, (0.0, 0.0, 0.0), t_start, math.inf)
        w = self.scene.add_wall(Plate(tuple(centre), tuple(u), tuple(v), material, mot))
        self._tilt[w] = (angle0, rate, t_start)
        return w

    def wall_angle(self, w) -> float:
        a0, rate, t0 = self._tilt[w]
        return a0 + rate * max(self.scene.time - t0, 0.0)

    def mesh(self, V, T, material="steel", rotation=None) -> int:
        """Triangle mesh; ``rotation=(point, axis, omega)`` spins it (rad/s) from t = 0."""
        mot = Motion()
        if rotation is not None:
            p, ax, om = rotation
            mot = Motion(tuple(p), tuple(ax), float(om), (0.0, 0.0, 0.0), 0.0, math.inf)
        return self.scene.add_wall(Mesh(V, T, material, mot))

    def add_clump(self, tpl, pos, quat=(1.0, 0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0),
                  omega=(0.0, 0.0, 0.0), fixed=False) -> int:
        return self.scene.add_body(tpl, tuple(np.asarray(pos, float)), tuple(np.asarray(quat, float)),
                                   tuple(np.asarray(vel, float)), tuple(np.asarray(omega, float)),
                                   fixed)

    def add_clumps(self, names, pos, quat):
        return self.scene.add_bodies([template(n) for n in names], pos, quat)

    def fill(self, region, n, mix, seed):
        """Insert ``n`` bodies of the ``mix`` ((name, ratio), ...) in ``region``:
        ``("cylinder", (x, y, z_bottom), radius, height)`` (the inscribed square prism) or
        ``("box", lo, hi)``; random orientations, no overlap, seeded (``kgsim.factory``)."""
        if region[0] == "cylinder":
            _, (x, y, z), r, h = region
            s = r / math.sqrt(2)
            lo, hi = (x - s, y - s, z), (x + s, y + s, z + h)
        else:
            _, lo, hi = region
        f = Factory([template(m) for m, _ in mix], lo, hi, [w for _, w in mix], seed=seed)
        return f.insert(self.scene, n)

    # ------------------------------------------------------------- running
    def run(self, duration, every_s=None, callback=None, first=False):
        """Advance ``duration`` seconds from now; ``callback(bench)`` every ``every_s`` (and at
        the start if ``first``) may return True to stop early."""
        sc = self.scene
        t_end = sc.time + duration
        if callback is None or every_s is None:
            sc.run(t_end)
            return
        k = max(1, int(round(every_s / sc.dt)))
        if first and callback(self):
            return
        while sc.time < t_end - 0.5 * sc.dt:
            n = min(k, int(math.ceil(t_end / sc.dt - 1e-9)) - sc.step)
            if n <= 0:
                break
            sc.run_steps(n)
            if callback(self):
                return

    def sample_steps(self, duration, every_s) -> np.ndarray:
        """The steps after which ``run(duration, every_s, callback)`` calls its callback (every
        ``every_s`` rounded to whole steps, the last at the end), from the current step."""
        sc = self.scene
        dt = sc.dt
        t_end = sc.time + duration
        k = max(1, int(round(every_s / dt)))
        last = int(math.ceil(t_end / dt - 1e-9))
        out = []
        s = sc.step
        while s * dt < t_end - 0.5 * dt:
            n = min(k, last - s)
            if n <= 0:
                break
            s += n
            out.append(s)
        return np.asarray(out, np.int64)

    def record(self, duration, every_s, bodies, free_flight=True, first=False, stop=None):
        """``run(duration, every_s, callback, first)`` recording the centres and orientations
        of ``bodies`` where ``run`` would call its callback: ``(t (n,), positions (n, nb, 3),
        quaternions (n, nb, 4))``; ``stop(positions (nb, 3))`` returning True ends the run at
        that sample, as the callback's True does. ``free_flight``: contact-free stretches go
        through kgsim.freeflight (``Scene.run_sampled``: the engine's step without the
        contact search, the same numbers)."""
        sc = self.scene
        bodies = np.asarray(bodies, np.int64)
        if first:
            sc._prepare()
            t0, P0, Q0 = sc.time, sc.positions[bodies].copy(), sc.orientations[bodies].copy()
            if stop is not None and stop(P0):
                return np.array([t0]), P0[None], Q0[None]
        steps = self.sample_steps(duration, every_s)
        P, Q = sc.run_sampled(steps, bodies, free_flight=free_flight, stop=stop)
        t = steps[:len(P)] * sc.dt
        if first:
            return np.concatenate([[t0], t]), np.concatenate([P0[None], P]), np.concatenate([Q0[None], Q])
        return t, P, Q

    # ------------------------------------------------------------- reading
    time = property(lambda self: self.scene.time)
    n_clumps = property(lambda self: self.scene.n_bodies)
    n_spheres = property(lambda self: self.scene.n_spheres)

    def position(self, k) -> np.ndarray:
        return self.scene.positions[k].copy()

    def quaternion(self, k) -> np.ndarray:
        return self.scene.orientations[k].copy()

    def positions(self) -> np.ndarray:
        return self.scene.positions

    def quaternions(self) -> np.ndarray:
        return self.scene.orientations

    def sphere_positions(self, k) -> np.ndarray:
        sc = self.scene
        # body k's sphere indices, kept while the sphere array is the same (add_bodies
        # replaces it): a callback reading them every sample need not mask all spheres
        sb = sc.sphere_body
        memo = self.__dict__.setdefault("_sphere_index", {})
        hit = memo.get(k)
        if hit is None or hit[0] is not sb:
            hit = memo[k] = (sb, np.flatnonzero(sb == k))
        return sc.sphere_positions[hit[1]]

    def sphere_arrays(self):
        return self.scene.sphere_positions.copy(), self.scene.sphere_radii.copy()

    def kinetic_energy(self) -> float:
        return self.scene.kinetic_energy()

    def clump_state(self) -> dict:
        sc = self.scene
        return {"names": sc.body_templates(), "pos": sc.positions.copy(),
                "quat": sc.orientations.copy()}
