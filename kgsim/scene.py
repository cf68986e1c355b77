"""The plain Python API of kgsim: build a Scene, run it, read arrays.

    from kgsim import Scene, paper_materials, paper_templates, sphere_template
    from kgsim.geometry import Plane
    sc = Scene(paper_materials())
    sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
    sc.add_body(sphere_template(0.0045), position=(0, 0, 0.1))
    sc.run(0.5)
    print(sc.time, sc.positions)
"""
from __future__ import annotations

import math
import warnings
from dataclasses import asdict

import numpy as np

from kgvision.errors import UserError
from kgsim.contact.damping import beta_edem
from kgsim.contact.normal import effective_moduli
from kgsim.effects import EFFECTS, get as get_effect
from kgsim.engine import kernels as K
from kgsim.engine.codegen import step_function
from kgsim.geometry import STATIC, Mesh, Motion, Plane, Plate, _unit
from kgsim.materials import ROLLING_MODELS, MaterialSet, paper_materials
from kgsim.shapes import Template

# argument order of run_steps after (nsteps, EP, ip, gp, info)
ARGS = ["b_pos", "b_q", "b_vel", "b_L", "b_omega", "b_mass", "b_inertia", "b_force", "b_torque", "b_flags",
        "s_body", "s_off", "s_rad", "s_mat", "s_pos", "s_vel", "s_pos0",
        "nl_start", "nl_j", "nl_h", "o_start", "o_j", "o_h", "cell_head", "cell_next",
        "w_kin", "w_mat", "pl_ref", "pl_cur", "pl_wall", "sp_h", "pl_mask",
        "fa_type", "fa_ref", "fa_cur", "fa_build", "fa_wall", "wl_start", "wl_f", "wl_h",
        "ow_start", "ow_f", "ow_h", "scr", "pp", "cbuf"]
FAR = 1e300   # "position at the last build" of a new sphere/facet: forces a rebuild
ERR_TEXT = {K.ERR_NAN: "a non-finite position, velocity or angular momentum",
            K.ERR_OVERLAP: "overlap above the allowed fraction of the sphere radius (ratio {v:.3g})",
            K.ERR_SPEED: "speed {v:.4g} m/s above the limit (energy blow-up)",
            K.ERR_ENERGY: "kinetic energy blow-up (total {v:.4g} J above ke_limit; this body has the most)"}


class Recorder:
    """A callback that keeps copies of scene arrays: ``rec = Recorder("positions", "velocities")``,
    ``scene.run(1.0, rec, every=100)``, then ``rec.times`` (n,) and ``rec["positions"]`` (n, nb, 3).
    Any Scene attribute or zero-argument method name can be recorded (e.g. "kinetic_energy")."""

    def __init__(self, *fields: str):
        self.fields = fields or ("positions", "velocities", "orientations", "angular_velocities")
        self.times: list[float] = []
        self.data: dict[str, list] = {f: [] for f in self.fields}

    def __call__(self, scene) -> None:
        self.times.append(scene.time)
        for f in self.fields:
            v = getattr(scene, f)
            v = v() if callable(v) else v
            self.data[f].append(np.array(v, copy=True))

    def __getitem__(self, field: str) -> np.ndarray:
        return np.array(self.data[field])


class SimulationError(RuntimeError):
    """A health check failed: ``step`` and ``body`` name where."""

    def __init__(self, message: str, step: int, body: int, kind: int):
        super().__init__(message)
        self.step, self.body, self.kind = step, body, kind


def rayleigh_time(radius: float, density: float, shear_modulus: float, poisson: float) -> float:
    # Rayleigh time step T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) (EDEM; Li et al. 2005)
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


class Scene:
    """A DEM scene: materials, templates of rigid bodies, walls, effects, and the state.

    Parameters
    ----------
    materials : MaterialSet (default: the paper's stalk/steel set, CDT rolling friction)
    dt : time step [s]; None = ``dt_fraction`` of the Rayleigh time of the smallest sphere
    dt_fraction : default 0.15; a step above 0.25 T_R warns, above 0.4 T_R is refused unless
        ``allow_unsafe_dt``
    skin : Verlet skin [m]; None = half the smallest sphere radius
    overlap_limit : health check, largest overlap / radius (default 0.5; soft stalk overlaps reach 0.3 at 2 m/s)
    vmax : health check, largest body speed [m/s] (default 100)
    ke_limit : health check, largest total translational kinetic energy [J] (None: off)
    threads : numba threads for the force loop, the drift and the sphere placement (1: serial;
        >1: prange over sphere and body chunks; the contacts are summed into the bodies in the
        serial order, so the result is the serial one bit for bit, for any thread count)
    gravity : (gx, gy, gz) m/s^2 for the built-in gravity effect; None switches it off
    """

    WARN_FRACTION = 0.25
    MAX_FRACTION = 0.4

    def __init__(self, materials: MaterialSet | None = None, dt: float | None = None,
                 dt_fraction: float = 0.15, skin: float | None = None, overlap_limit: float = 0.5,
                 vmax: float = 100.0, gravity=(0.0, 0.0, -9.81), allow_unsafe_dt: bool = False,
                 ke_limit: float | None = None, threads: int = 1):
        self.materials = materials if materials is not None else paper_materials()
        self.materials.check()
        self.dt_user, self.dt_fraction, self.skin_user = dt, dt_fraction, skin
        self.overlap_limit, self.vmax, self.allow_unsafe_dt = overlap_limit, vmax, allow_unsafe_dt
        self.ke_limit = ke_limit
        self.threads = int(threads)
        self.templates: list[Template] = []
        self.walls: list = []
        self.effects: dict[str, list[float]] = {}
        if gravity is not None:
            self.set_effect("gravity", gx=gravity[0], gy=gravity[1], gz=gravity[2])
        self._run = None
        self._run_key = None
        self._prep_key = None       # _prepare's memo (_prepare_key)
        self.n_free_steps = 0       # steps done by kgsim.freeflight (run_sampled), of self.step
        H = K.H
        z3 = np.zeros((0, 3))
        self.a = {
            "b_pos": z3.copy(), "b_q": np.zeros((0, 4)), "b_vel": z3.copy(), "b_L": z3.copy(),
            "b_omega": z3.copy(), "b_mass": np.zeros(0), "b_inertia": z3.copy(), "b_force": z3.copy(),
            "b_torque": z3.copy(), "b_flags": np.zeros(0, np.int64), "b_template": np.zeros(0, np.int64),
            "s_body": np.zeros(0, np.int64), "s_off": z3.copy(), "s_rad": np.zeros(0),
            "s_mat": np.zeros(0, np.int64), "s_pos": z3.copy(), "s_vel": z3.copy(), "s_pos0": z3.copy(),
            "nl_start": np.zeros(1, np.int64), "nl_j": np.zeros(64, np.int64), "nl_h": np.zeros((64, H)),
            "o_start": np.zeros(1, np.int64), "o_j": np.zeros(64, np.int64), "o_h": np.zeros((64, H)),
            "cell_head": np.zeros(64, np.int64), "cell_next": np.zeros(0, np.int64),
            "w_kin": np.zeros((0, 12)), "w_mat": np.zeros(0, np.int64),
            "pl_ref": np.zeros((0, 6)), "pl_cur": np.zeros((0, 6)), "pl_wall": np.zeros(0, np.int64),
            "sp_h": np.zeros((0, 0, H)), "pl_mask": np.zeros(0, np.int64),
            "fa_type": np.zeros(0, np.int64), "fa_ref": np.zeros((0, 12)), "fa_cur": np.zeros((0, 12)),
            "fa_build": np.zeros((0, 12)), "fa_wall": np.zeros(0, np.int64),
            "wl_start": np.zeros(1, np.int64), "wl_f": np.zeros(64, np.int64), "wl_h": np.zeros((64, H)),
            "ow_start": np.zeros(1, np.int64), "ow_f": np.zeros(64, np.int64), "ow_h": np.zeros((64, H)),
            "scr": np.zeros((1, 1, 5)), "pp": np.zeros((1, 1, 7)),
            "cbuf": np.zeros((1, 10)),
            "ip": np.zeros(8, np.int64), "gp": np.zeros(8), "info": np.zeros(4), "EP": np.zeros(1),
        }
        self.a["gp"][K.GP_VMAX] = vmax

    # ------------------------------------------------------------------ building
    def add_template(self, t: Template) -> int:
        for k, have in enumerate(self.templates):
            if have is t:
                return k
        self.materials.index(t.material)
        self.templates.append(t)
        return len(self.templates) - 1

    def add_body(self, template: Template, position, orientation=(1.0, 0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                 omega=(0.0, 0.0, 0.0), fixed: bool = False) -> int:
        """Add one rigid body; returns its index. orientation = quaternion (w, x, y, z)."""
        return int(self.add_bodies(template, [position], [orientation], [velocity], [omega], fixed)[0])

    def add_bodies(self, template, positions, orientations=None, velocities=None, omegas=None,
                   fixed: bool = False) -> np.ndarray:
        """Add bodies of one template (or a list of templates, one per body); returns indices."""
        P = np.asarray(positions, float).reshape(-1, 3)
        n = len(P)
        tl = template if isinstance(template, (list, tuple)) else [template] * n
        if len(tl) != n:
            raise UserError(f"add_bodies: {len(tl)} templates for {n} positions")
        Q = np.tile([1.0, 0, 0, 0], (n, 1)) if orientations is None else np.asarray(orientations, float).reshape(-1, 4)
        Q = Q / np.linalg.norm(Q, axis=1, keepdims=True)
        V = np.zeros((n, 3)) if velocities is None else np.broadcast_to(np.asarray(velocities, float), (n, 3))
        W = np.zeros((n, 3)) if omegas is None else np.broadcast_to(np.asarray(omegas, float), (n, 3))
        if not (np.isfinite(P).all() and np.isfinite(Q).all() and np.isfinite(V).all() and np.isfinite(W).all()):
            raise UserError("add_bodies: positions, orientations, velocities and omegas must be finite")
        a = self.a
        nb0, ns0 = len(a["b_mass"]), len(a["s_rad"])
        mass, inertia, tid, sb, so, sr, sm = [], [], [], [], [], [], []
        for k, t in enumerate(tl):
            ti = self.add_template(t)
            mat = self.materials.materials[t.material]
            tid.append(ti)
            mass.append(t.mass(mat.density))
            inertia.append(t.inertia(mat.density))
            m = self.materials.index(t.material)
            for c, r in zip(t.centers, t.radii):
                sb.append(nb0 + k)
                so.append(c)
                sr.append(r)
                sm.append(m)
        mass, inertia = np.array(mass), np.array(inertia).reshape(-1, 3)
        # world angular momentum L = R I R^T omega
        L = np.empty((n, 3))
        for k in range(n):
            b = K.qrot_inv(*Q[k], *W[k])
            L[k] = K.qrot(*Q[k], *(np.array(b) * inertia[k]))
        nsn = len(sr)
        cat = lambda key, x: np.concatenate([a[key], np.asarray(x, a[key].dtype).reshape((-1,) + a[key].shape[1:])])
        for key, x in [("b_pos", P), ("b_q", Q), ("b_vel", V), ("b_L", L), ("b_omega", W), ("b_mass", mass),
                       ("b_inertia", inertia), ("b_force", np.zeros((n, 3))), ("b_torque", np.zeros((n, 3))),
                       ("b_flags", np.full(n, 1 if fixed else 0)), ("b_template", tid),
                       ("s_body", sb), ("s_off", so), ("s_rad", sr), ("s_mat", sm),
                       ("s_pos", np.zeros((nsn, 3))), ("s_vel", np.zeros((nsn, 3))),
                       ("s_pos0", np.full((nsn, 3), FAR)), ("cell_next", np.zeros(nsn))]:
            a[key] = cat(key, x)
        for key in ("nl_start", "o_start", "wl_start", "ow_start"):
            a[key] = np.concatenate([a[key], np.full(nsn, a[key][-1])])
        a["sp_h"] = np.concatenate([a["sp_h"], np.zeros((nsn,) + a["sp_h"].shape[1:])])
        a["pl_mask"] = np.concatenate([a["pl_mask"], np.full(nsn, -1, np.int64)])   # all planes until a rebuild
        if fixed:
            a["b_vel"][nb0:] = 0.0
            a["b_L"][nb0:] = 0.0
            a["b_omega"][nb0:] = 0.0
        self._place_spheres(ns0)
        a["ip"][K.IP_INIT] = 0 if a["ip"][K.IP_STEP] == 0 else a["ip"][K.IP_INIT]
        self._forces_stale = True
        return np.arange(nb0, nb0 + n)

    def _place_spheres(self, ns0: int = 0) -> None:
        a = self.a
        K.update_spheres(len(a["s_rad"]), a["s_body"], a["s_off"], a["s_pos"], a["s_vel"], a["b_pos"], a["b_q"],
                         a["b_vel"], a["b_omega"])

    def add_wall(self, wall) -> int:
        """Add a Plane, Plate or Mesh; returns the wall index."""
        a = self.a
        w = len(self.walls)
        mat = self.materials.index(wall.material)
        motion = wall.motion if wall.motion is not None else STATIC
        a["w_kin"] = np.vstack([a["w_kin"], motion.row()])
        a["w_mat"] = np.append(a["w_mat"], mat)
        if isinstance(wall, Plane):
            n = _unit(wall.normal, f"plane '{wall.name}' normal")
            row = np.concatenate([np.asarray(wall.point, float), n])
            a["pl_ref"] = np.vstack([a["pl_ref"], row])
            a["pl_cur"] = np.vstack([a["pl_cur"], row])
            a["pl_wall"] = np.append(a["pl_wall"], w)
            sp = np.zeros((len(a["s_rad"]), a["pl_ref"].shape[0], K.H))
            sp[:, :a["sp_h"].shape[1]] = a["sp_h"]
            a["sp_h"] = sp
            a["pl_mask"][:] = -1     # the new plane is a candidate of every sphere until a rebuild
        elif isinstance(wall, (Plate, Mesh)):
            if isinstance(wall, Plate):
                c, u, v = (np.asarray(x, float) for x in (wall.center, wall.u, wall.v))
                nrm = np.cross(u, v)
                if np.linalg.norm(nrm) == 0:
                    raise UserError(f"plate '{wall.name}': u and v must not be parallel")
                rows = [np.concatenate([c, u, v, nrm / np.linalg.norm(nrm)])]
                types = [1]
            else:
                V, T = wall.vertices, wall.triangles
                rows, types = [], []
                for t in T:
                    p0, p1, p2 = V[t[0]], V[t[1]], V[t[2]]
                    nrm = np.cross(p1 - p0, p2 - p0)
                    if np.linalg.norm(nrm) == 0:
                        raise UserError(f"mesh '{wall.name}': degenerate triangle {t.tolist()}")
                    rows.append(np.concatenate([p0, p1, p2, nrm / np.linalg.norm(nrm)]))
                    types.append(0)
            rows = np.array(rows)
            a["fa_type"] = np.append(a["fa_type"], types)
            a["fa_ref"] = np.vstack([a["fa_ref"], rows])
            a["fa_cur"] = np.vstack([a["fa_cur"], rows])
            a["fa_build"] = np.vstack([a["fa_build"], np.full_like(rows, FAR)])
            a["fa_wall"] = np.append(a["fa_wall"], np.full(len(rows), w))
            a["scr"] = np.zeros((a["scr"].shape[0], max(len(a["fa_type"]), 1), 5))
        else:
            raise UserError(f"add_wall: expected Plane, Plate or Mesh, got {type(wall).__name__}")
        self.walls.append(wall)
        self._forces_stale = True
        return w

    def set_effect(self, name: str, **params) -> None:
        """Switch an effect on (or change its parameters); see kgsim.effects.EFFECTS."""
        self.effects[name] = get_effect(name).check_values(params)
        self._forces_stale = True

    def remove_effect(self, name: str) -> None:
        self.effects.pop(name, None)
        self._forces_stale = True

    # ------------------------------------------------------------------ preparation
    def rayleigh_time(self) -> float:
        """Rayleigh time of the smallest sphere (over materials)."""
        a = self.a
        if len(a["s_rad"]) == 0:
            raise UserError("the scene has no particles")
        best = math.inf
        mats = list(self.materials.materials.values())
        for m in np.unique(a["s_mat"]):
            r = a["s_rad"][a["s_mat"] == m].min()
            mt = mats[m]
            best = min(best, rayleigh_time(r, mt.density, mt.shear_modulus, mt.poisson))
        return best

    def _prepare_key(self) -> tuple:
        """Everything ``_prepare_setup`` computes from, so it is redone only when one of them
        changed: the sphere radii and materials (by identity: ``add_bodies`` replaces the
        arrays; the key holds them, so an id is not reused), the materials and the effects
        (by value: a ``MaterialSet`` or an effect's value list can be changed in place), the
        settings, and what the set-up wrote (the global parameters but the time, the rolling
        model, the pair table and the effect parameters by identity), so a write from outside
        is seen as well. Walls are not in it: the set-up does not read them (a wall's
        material enters through the pair table, its motion through the step loop). Nor is
        the step count: once the run has begun the set-up keeps the time step it wrote, which
        an unchanged key still holds."""
        a = self.a
        m = self.materials
        gp, ip = a["gp"], a["ip"]
        g = gp.tolist()
        g[K.GP_TIME] = 0.0          # the step loop writes it
        objs = (a, a["s_rad"], a["s_mat"], a["pp"], a["EP"], gp, ip, m)
        return (tuple(map(id, objs)), objs, self.dt_user, self.dt_fraction, self.skin_user,
                self.overlap_limit, self.vmax, self.ke_limit, self.allow_unsafe_dt,
                self.threads, tuple(m.materials.items()), tuple(m.pairs.items()), m.rolling,
                m.damping_map, m.rolling_damping,
                tuple((n, tuple(v)) for n, v in self.effects.items()),
                int(ip[K.IP_ROLL]), tuple(g))

    def _prepare(self) -> None:
        a = self.a
        if len(a.get("pl_mask", ())) != len(a["s_rad"]):
            # a checkpoint written before the plane candidates: every plane is one until the
            # next rebuild (the earlier engine's behaviour)
            a["pl_mask"] = np.full(len(a["s_rad"]), -1, np.int64)
        # the set-up below is a function of _prepare_key alone: done again only when that
        # changed (a run of many short run_steps calls, e.g. a callback every few steps,
        # would otherwise redo it on every call); the same numbers either way
        if self.threads > 1:
            # numba's thread count is global to the process: set on every call (another scene
            # may have changed it)
            from kgsim.fastpath._threads import select_layer, set_threads
            select_layer()
            set_threads(self.threads)
        old = getattr(self, "_prep_key", None)
        # the ids first (a tuple of ints), the objects themselves are only held
        if old is None or old[0] != (key := self._prepare_key())[0] or old[2:] != key[2:]:
            self._prepare_setup()
            self._prep_key = self._prepare_key()
        nch = max(self.threads, 1)
        if "cbuf" not in a:     # a checkpoint from before the threaded loop's contact buffer
            a["cbuf"] = np.zeros((1, 10))
        if a["scr"].shape[0] != nch:
            a["scr"] = np.zeros((nch,) + a["scr"].shape[1:])
        ns = len(a["s_rad"])
        for key_, cap in (("nl_j", max(64, 8 * ns)), ("wl_f", max(64, 2 * ns))):
            if len(a[key_]) < cap:
                self._grow(key_, cap)
        if len(a["cell_head"]) < 2 * ns + 64:
            a["cell_head"] = np.zeros(2 * ns + 64, np.int64)

    def _prepare_setup(self) -> None:
        """The time step (checked against the Rayleigh time), the global parameters, the pair
        table, the effect parameters and the compiled step function."""
        a = self.a
        tr = self.rayleigh_time()
        dt = self.dt_user if self.dt_user is not None else self.dt_fraction * tr
        if a["ip"][K.IP_STEP] > 0 and a["gp"][K.GP_DT] != 0.0:
            # mid-run (e.g. smaller bodies inserted): keep the step so time = step * dt holds,
            # but check it against the new smallest sphere
            dt = float(a["gp"][K.GP_DT])
        frac = dt / tr
        if frac > self.MAX_FRACTION and not self.allow_unsafe_dt:
            raise UserError(f"time step {dt:.3g} s is {100 * frac:.0f} % of the Rayleigh time {tr:.3g} s of the "
                            f"smallest sphere (limit {100 * self.MAX_FRACTION:.0f} %); choose dt <= "
                            f"{self.MAX_FRACTION * tr:.3g} s or pass allow_unsafe_dt=True")
        if frac > self.WARN_FRACTION:
            warnings.warn(f"kgsim: time step {dt:.3g} s is {100 * frac:.0f} % of the Rayleigh time {tr:.3g} s",
                          stacklevel=4)
        gp = a["gp"]
        gp[K.GP_DT] = dt
        gp[K.GP_SKIN] = self.skin_user if self.skin_user is not None else 0.5 * a["s_rad"].min()
        gp[K.GP_OVERLAP] = self.overlap_limit
        gp[K.GP_VMAX] = self.vmax
        gp[K.GP_KEMAX] = self.ke_limit or 0.0
        gp[K.GP_ETAR] = self.materials.rolling_damping
        a["ip"][K.IP_ROLL] = ROLLING_MODELS[self.materials.rolling]
        # pair table: E*, G*, beta, mu, mu_r, e, sqrt(4 G*/E*) (the ratio of tangential to normal
        # damping, kgsim.contact.hertz_mindlin; IEEE sqrt, the value the kernel would compute)
        mats = list(self.materials.materials.values())
        nm = len(mats)
        pp = np.zeros((nm, nm, 7))
        for i, mi in enumerate(mats):
            for j, mj in enumerate(mats):
                it = self.materials.pair(mi.name, mj.name)
                Es, Gs = effective_moduli(mi.youngs_modulus, mi.poisson, mi.shear_modulus,
                                          mj.youngs_modulus, mj.poisson, mj.shear_modulus)
                pp[i, j] = [Es, Gs, beta_edem(it.restitution), it.friction, it.rolling_friction, it.restitution,
                            math.sqrt(4.0 * Gs / Es)]
        a["pp"] = pp
        names = sorted(self.effects, key=lambda n: list(EFFECTS).index(n))
        a["EP"] = np.array([v for n in names for v in self.effects[n]] or [0.0])
        key = (tuple(names), self.threads > 1)
        if self._run_key != key:
            self._run = step_function([EFFECTS[n] for n in names], self.threads)
            self._run_key = key

    def _grow(self, which: str, need: int) -> None:
        a = self.a
        cap = max(int(need * 1.5) + 64, 2 * len(a[which]))
        if which == "nl_j":
            keys = ("nl_j", "nl_h", "o_j", "o_h")
        else:
            keys = ("wl_f", "wl_h", "ow_f", "ow_h")
        for k in keys:
            old = a[k]
            new = np.zeros((cap,) + old.shape[1:], old.dtype)
            new[:len(old)] = old
            a[k] = new

    # ------------------------------------------------------------------ running
    def _advance(self, nsteps: int) -> None:
        a = self.a
        done_total = 0
        while done_total < nsteps:
            if self.threads > 1:
                # the threaded force loop's contact rows: pairs, sphere x plane, facet candidates
                need = len(a["nl_j"]) + len(a["s_rad"]) * len(a["pl_cur"]) + len(a["wl_f"])
                if len(a["cbuf"]) < need:
                    a["cbuf"] = np.zeros((need, 10))
            st, done = self._run(nsteps - done_total, a["EP"], a["ip"], a["gp"], a["info"], *[a[k] for k in ARGS])
            done_total += done
            if st == K.ST_GROW_PAIRS:
                self._grow("nl_j", int(a["ip"][K.IP_NPAIRS]))
            elif st == K.ST_GROW_WALL:
                self._grow("wl_f", int(a["ip"][K.IP_NWCAND]))
            elif st == K.ST_HEALTH:
                self._raise_health()
        # sphere velocities (output only; the step loop places the centres alone)
        self._place_spheres()

    def _raise_health(self):
        info = self.a["info"]
        code, step, body, v = int(info[0]), int(info[1]), int(info[2]), float(info[3])
        t = self.templates[self.a["b_template"][body]].name if len(self.a["b_template"]) > body else "?"
        pos = self.a["b_pos"][body]
        msg = (f"kgsim health check failed at step {step} (t = {step * self.a['gp'][K.GP_DT]:.6g} s), body {body} "
               f"(template '{t}', at {np.array2string(pos, precision=4)} m): " + ERR_TEXT[code].format(v=v))
        raise SimulationError(msg, step, body, code)

    @property
    def dt(self) -> float:
        if self.a["gp"][K.GP_DT] == 0.0:
            self._prepare()
        return float(self.a["gp"][K.GP_DT])

    def run_steps(self, nsteps: int, callback=None, every: int | None = None) -> None:
        """Advance ``nsteps`` steps; ``callback(scene)`` after every ``every`` steps."""
        self._prepare()
        if callback is None or not every:
            self._advance(int(nsteps))
            return
        left = int(nsteps)
        while left > 0:
            k = min(int(every), left)
            self._advance(k)
            left -= k
            callback(self)

    def run(self, t_end: float, callback=None, every: int | None = None) -> None:
        """Run until the scene time reaches ``t_end`` [s] (absolute time)."""
        self._prepare()
        n = int(math.ceil(t_end / self.dt - 1e-9)) - self.step
        if n > 0:
            self.run_steps(n, callback, every)

    def run_until_rest(self, ke_threshold: float, t_max: float, check_every: float = 0.01,
                       callback=None) -> bool:
        """Run until the kinetic energy [J] falls below ``ke_threshold`` (checked every
        ``check_every`` s) or the time reaches ``t_max``; True if it came to rest."""
        self._prepare()
        k = max(1, int(round(check_every / self.dt)))
        while self.time < t_max - 0.5 * self.dt:
            n = min(k, int(math.ceil(t_max / self.dt - 1e-9)) - self.step)
            self._advance(n)
            if callback is not None:
                callback(self)
            if self.kinetic_energy() < ke_threshold:
                return True
        return False

    def run_sampled(self, sample_steps, bodies, free_flight: bool = True, stop=None):
        """Advance to the last of ``sample_steps`` (absolute step indices, increasing, after
        the current step), recording the centres and orientations of ``bodies`` after each.

        Returns ``(positions (n, nb, 3), orientations (n, nb, 4))``. ``stop(positions of
        bodies at a sample)`` may return True to end the run at that sample (n is then its
        index + 1), as a ``run_steps`` callback may. With ``free_flight``, stretches where
        ``free_flight_steps`` proves that no free body can touch anything go through
        ``kgsim.freeflight.flight_steps``: the engine's step without the contact search, so
        the same numbers bit for bit; all other steps run in the engine. Without it, the
        engine steps from sample to sample (what ``run_steps`` with a callback does).
        """
        from kgsim import freeflight as FF
        self._prepare()
        a = self.a
        steps = np.asarray(sample_steps, np.int64).reshape(-1)
        if steps.size and (steps[0] <= self.step or np.any(np.diff(steps) <= 0)):
            raise UserError("run_sampled: sample steps must increase and lie after the current step")
        bodies = np.asarray(bodies, np.int64).reshape(-1)
        P = np.empty((steps.size, bodies.size, 3))
        Q = np.empty((steps.size, bodies.size, 4))
        col = np.full(self.n_bodies, -1, np.int64)
        col[bodies] = np.arange(bodies.size)
        g = self._flight_gravity() if free_flight else None
        state = ("b_pos", "b_q", "b_vel", "b_L", "b_omega", "b_force", "b_torque")
        # what a clearance test costs against a sample stepped in the engine, by operation
        # counts (not by a clock, so which steps fly does not depend on the machine's load): a
        # sphere-facet or sphere-sphere distance ~1/7 of an engine sphere-step. A stretch is
        # flown when it saves several tests' worth of engine steps; after a failed test the
        # next waits 1, 2, 4, ... samples, up to `cap`.
        k = int(np.median(np.diff(np.concatenate([[self.step], steps])))) if steps.size else 1
        nsf = int(np.sum(((a["b_flags"] & 1) == 0)[a["s_body"]]))
        ratio = nsf * (len(a["fa_type"]) + len(a["pl_cur"]) + self.n_spheres) / (7.0 * k * max(self.n_spheres, 1))
        n_min = max(k, int(math.ceil(4.0 * ratio * k)))
        cap = max(8, int(math.ceil(16.0 * ratio)))
        ptr, wait, backoff = 0, 0, 1
        while ptr < steps.size:
            if g is not None and a["ip"][K.IP_INIT] == 0 and steps[ptr] - self.step > 1:
                self._advance(1)        # the engine's set-up step: walls placed, first forces
            if g is not None and wait == 0 and a["ip"][K.IP_INIT] == 1 and a["ip"][K.IP_PHASE] == 0:
                n = self.free_flight_steps(int(steps[-1]) - self.step)
                if n >= min(n_min, int(steps[-1]) - self.step):
                    step0, ptr0 = self.step, ptr
                    keep = {k: a[k].copy() for k in state} if stop is not None else None
                    args = (a["b_pos"], a["b_q"], a["b_vel"], a["b_L"], a["b_omega"], a["b_mass"],
                            a["b_inertia"], a["b_force"], a["b_torque"], a["b_flags"])
                    done, ptr = FF.flight_steps(n, a["gp"][K.GP_DT], g[0], g[1], g[2], step0, steps, ptr,
                                                col, P, Q, *args)
                    if done > 0:
                        hit = next((r for r in range(ptr0, ptr) if stop(P[r])), None) if stop else None
                        if hit is not None:
                            # stopped at a sample inside the stretch: the same stretch again, to
                            # that sample (deterministic: the same numbers)
                            for k in state:
                                a[k][...] = keep[k]
                            done, ptr = FF.flight_steps(int(steps[hit]) - step0, a["gp"][K.GP_DT], g[0], g[1],
                                                        g[2], step0, steps, ptr0, col, P, Q, *args)
                        a["ip"][K.IP_STEP] += done
                        a["gp"][K.GP_TIME] = a["ip"][K.IP_STEP] * a["gp"][K.GP_DT]
                        self.n_free_steps += done
                        self._place_spheres()
                        if hit is not None:
                            return P[:hit + 1], Q[:hit + 1]
                        backoff = 1
                        continue
                # in reach of something: engine steps, the next test after `wait` samples
                wait, backoff = backoff, min(2 * backoff, cap)
            self._advance(int(steps[ptr]) - self.step)
            P[ptr] = a["b_pos"][bodies]
            Q[ptr] = a["b_q"][bodies]
            ptr += 1
            wait = max(wait - 1, 0)
            if stop is not None and stop(P[ptr - 1]):
                return P[:ptr], Q[:ptr]
        return P, Q

    def _flight_gravity(self):
        """(gx, gy, gz) when free flight may be used (no body force but gravity), else None."""
        for name in self.effects:
            if name != "gravity" and EFFECTS[name].kind == "body":
                return None
        return tuple(self.effects.get("gravity", (0.0, 0.0, 0.0)))

    def free_flight_steps(self, limit: int) -> int:
        """How many of the next ``limit`` steps no free body can touch a wall or another body
        (a conservative bound, kgsim.freeflight), keeping a clearance of at least half the
        skin; 0 while any is within the skin of something, or a plane moves."""
        from kgsim import freeflight as FF
        a = self.a
        free = (a["b_flags"] & 1) == 0
        if limit <= 0 or not free.any() or self._flight_gravity() is None or self.ke_limit:
            return 0
        t = self.time
        kin = a["w_kin"]
        moving = ((kin[:, 6] != 0.0) | np.any(kin[:, 7:10] != 0.0, axis=1)) & (t < kin[:, 11])
        if moving.any():
            if np.any(moving[a["pl_wall"]]):
                return 0
            K.update_walls(t, kin, a["pl_ref"], a["pl_cur"], a["pl_wall"], a["fa_type"], a["fa_ref"], a["fa_cur"],
                           a["fa_wall"], True)
        sb = a["s_body"]
        c = FF.clearance(free[sb], a["s_pos"], a["s_rad"], sb, a["pl_cur"], a["fa_type"], a["fa_cur"])
        skin = float(a["gp"][K.GP_SKIN])
        if not c > skin:
            return 0
        # the bound of each free body, the worst of them (kgsim.freeflight's note)
        speed = float(np.sqrt(np.max(np.sum(a["b_vel"][free] ** 2, axis=1))))
        rho = np.zeros(len(free))
        np.maximum.at(rho, sb, np.linalg.norm(a["s_off"], axis=1))
        Lm = np.linalg.norm(a["b_L"], axis=1) / np.min(a["b_inertia"], axis=1)
        rot = float(np.max(math.sqrt(3.0) * Lm[free] * rho[free]))
        gn = float(np.linalg.norm(self._flight_gravity()))
        k = 2.0 if free.sum() > 1 else 1.0
        vw = 0.0
        if moving.any():
            f = a["fa_cur"]
            for w in np.flatnonzero(moving):
                sel = a["fa_wall"] == w
                if not sel.any():
                    continue
                p0 = kin[w, 0:3]
                tri = a["fa_type"][sel] == 0
                ff = f[sel]
                r_tri = np.max(np.linalg.norm(ff[tri][:, [[0, 1, 2], [3, 4, 5], [6, 7, 8]]] - p0, axis=2),
                               initial=0.0)
                r_rect = np.max(np.linalg.norm(ff[~tri][:, 0:3] - p0, axis=1) + np.linalg.norm(ff[~tri][:, 3:6], axis=1)
                                + np.linalg.norm(ff[~tri][:, 6:9], axis=1), initial=0.0)
                vw = max(vw, float(np.linalg.norm(kin[w, 7:10]) + abs(kin[w, 6]) * max(r_tri, r_rect)))
        T = FF.safe_time(c - 0.5 * skin, k * speed + vw, k * gn, k * rot)
        if gn > 0.0:
            # the speed stays under the health check's limit (flight_steps does not check it)
            T = min(T, max(0.0, 0.99 * self.vmax - speed) / gn)
        return int(min(limit, math.floor(T / self.dt))) if math.isfinite(T) else int(limit)

    # ------------------------------------------------------------------ reading
    time = property(lambda self: float(self.a["ip"][K.IP_STEP] * self.a["gp"][K.GP_DT]))
    step = property(lambda self: int(self.a["ip"][K.IP_STEP]))
    n_bodies = property(lambda self: len(self.a["b_mass"]))
    n_spheres = property(lambda self: len(self.a["s_rad"]))
    positions = property(lambda self: self.a["b_pos"], doc="(nb, 3) centres of mass [m] (a view: do not write)")
    velocities = property(lambda self: self.a["b_vel"], doc="(nb, 3) [m/s]")
    orientations = property(lambda self: self.a["b_q"], doc="(nb, 4) quaternions (w, x, y, z), body to world")
    angular_velocities = property(lambda self: self.a["b_omega"], doc="(nb, 3) world frame [rad/s]")
    angular_momenta = property(lambda self: self.a["b_L"], doc="(nb, 3) world frame [kg m^2/s]")
    masses = property(lambda self: self.a["b_mass"])
    forces = property(lambda self: self.a["b_force"], doc="(nb, 3) total force of the last step [N]")
    sphere_positions = property(lambda self: self.a["s_pos"])
    sphere_radii = property(lambda self: self.a["s_rad"])
    sphere_body = property(lambda self: self.a["s_body"])
    n_rebuilds = property(lambda self: int(self.a["ip"][K.IP_NREBUILD]))

    def body_templates(self) -> list[str]:
        return [self.templates[t].name for t in self.a["b_template"]]

    def set_velocity(self, body: int, velocity=None, omega=None) -> None:
        a = self.a
        if velocity is not None:
            a["b_vel"][body] = velocity
        if omega is not None:
            q = a["b_q"][body]
            b = np.array(K.qrot_inv(*q, *omega)) * a["b_inertia"][body]
            a["b_L"][body] = K.qrot(*q, *b)
            a["b_omega"][body] = omega
        self._place_spheres()

    def kinetic_energy(self, rotation: bool = True) -> float:
        """Kinetic energy [J] of the free bodies; ``rotation=False`` gives the translational part
        only (what LIGGGHTS/LAMMPS thermo ``ke`` reports)."""
        a = self.a
        if not rotation:
            free = (a["b_flags"] & 1) == 0
            return float(0.5 * np.sum(a["b_mass"][free] * np.sum(a["b_vel"][free] ** 2, axis=1)))
        return float(K.kinetic_energy(len(a["b_mass"]), a["b_vel"], a["b_L"], a["b_omega"], a["b_mass"], a["b_flags"]))

    def potential_energy(self) -> float:
        """Gravitational potential energy -sum m g.x of free bodies (0 without gravity)."""
        if "gravity" not in self.effects:
            return 0.0
        g = np.array(self.effects["gravity"])
        free = (self.a["b_flags"] & 1) == 0
        return float(-np.sum(self.a["b_mass"][free] * (self.a["b_pos"][free] @ g)))

    def elastic_energy(self) -> float:
        a = self.a
        if a["gp"][K.GP_DT] == 0.0:
            self._prepare()
        return float(K.elastic_energy(len(a["s_rad"]), a["s_pos"], a["s_rad"], a["s_mat"], a["nl_start"], a["nl_j"],
                                      a["pp"], a["pl_cur"], a["pl_wall"], a["w_mat"], a["fa_type"], a["fa_cur"],
                                      a["fa_wall"], a["wl_start"], a["wl_f"]))

    def total_energy(self) -> float:
        return self.kinetic_energy() + self.potential_energy() + self.elastic_energy()

    def n_contacts(self) -> int:
        """Sphere-sphere contacts (overlapping pairs of different bodies) now."""
        a = self.a
        st = a["nl_start"]
        n = int(st[-1])
        if n == 0:
            return 0
        i = np.repeat(np.arange(len(st) - 1), np.diff(st))
        j = a["nl_j"][:n]
        d = np.linalg.norm(a["s_pos"][j] - a["s_pos"][i], axis=1)
        return int(np.sum(d < a["s_rad"][i] + a["s_rad"][j]))

    # ------------------------------------------------------------------ output
    def write_vtk(self, path, walls_path=None) -> None:
        from kgsim.io.vtk import write_scene_vtk
        write_scene_vtk(self, path, walls_path)

    def save_checkpoint(self, path) -> None:
        from kgsim.io.checkpoint import save
        save(self, path)

    @classmethod
    def load_checkpoint(cls, path) -> "Scene":
        from kgsim.io.checkpoint import read
        meta, arrays = read(path)
        s = meta["settings"]
        sc = cls(MaterialSet.from_dict(meta["materials"]), dt=s["dt"], dt_fraction=s["dt_fraction"], skin=s["skin"],
                 overlap_limit=s["overlap_limit"], vmax=s["vmax"], gravity=None, allow_unsafe_dt=s["allow_unsafe_dt"],
                 ke_limit=s.get("ke_limit"), threads=s.get("threads", 1))
        sc.effects = {k: list(v) for k, v in meta["effects"].items()}
        sc.templates = [Template(name=t["name"], centers=np.array(t["centers"]).reshape(-1, 3), radii=np.array(t["radii"]),
                                 mass_per_density=t["volume"], inertia_per_density=np.array(t["inertia"]),
                                 material=t["material"], ratio=t["ratio"], solid=t["solid"]) for t in meta["templates"]]
        sc.walls = [wall_from_dict(w) for w in meta["walls"]]
        sc.a = arrays
        return sc

    def meta(self) -> dict:
        return {"materials": self.materials.to_dict(), "effects": self.effects,
                "settings": {"dt": self.dt_user, "dt_fraction": self.dt_fraction, "skin": self.skin_user,
                             "overlap_limit": self.overlap_limit, "vmax": self.vmax,
                             "allow_unsafe_dt": self.allow_unsafe_dt, "ke_limit": self.ke_limit,
                             "threads": self.threads},
                "templates": [{"name": t.name, "centers": t.centers.tolist(), "radii": t.radii.tolist(),
                               "volume": t.mass_per_density, "inertia": t.inertia_per_density.tolist(),
                               "material": t.material, "ratio": t.ratio, "solid": t.solid} for t in self.templates],
                "walls": [_wall_dict(w) for w in self.walls]}


def _wall_dict(w) -> dict:
    d = {"type": type(w).__name__}
    for k, v in (asdict(w) if not isinstance(w, Mesh) else
                 {"vertices": w.vertices, "triangles": w.triangles, "material": w.material,
                  "motion": asdict(w.motion), "name": w.name}).items():
        d[k] = np.asarray(v).tolist() if isinstance(v, np.ndarray) else v
    return d


def wall_from_dict(d: dict):
    d = dict(d)
    t = d.pop("type")
    m = d.pop("motion")
    motion = Motion(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in m.items()})
    cls = {"Plane": Plane, "Plate": Plate, "Mesh": Mesh}[t]
    return cls(**d, motion=motion)
