"""Virtual impact-bounce test (paper Figs. 4-5, Eq. 3, Tables 3-4).

A stalk (a multi-sphere template) is released from rest with its lowest point ``H0_mm`` above
a steel plate (``surface="steel"``) or above a row of fixed stalks laid side by side
(``surface="stalk"``, the paper's "stalk row which was neatly strung together"), in a given or
random orientation. The centroid's height-time series gives ``H0_mm``, ``H1_mm`` and
``e = sqrt(H1/H0)`` with the lab's one definition (``docs/lab_format.md``, Conventions): the
lab's own bounce analysis (``kgvision.measure.bounce.analyse_track``) applied to the exact
centroid seen by an ideal camera, i.e. first contact where the free-fall and rebound parabolas
of the centroid meet. The first touch (the smallest clearance reaching zero) is kept in the
provenance under ``first_touch`` for comparison.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kgvision.errors import MeasurementFailure, UserError
from kgvision.records import BounceRecord

from . import _engine as E
from ._params import Params
from ._rot import quat_axis_angle, quat_mul, quat_rotate
from ._series import bounce_heights

SURFACES = ("steel", "stalk")


@dataclass(frozen=True)
class BounceConfig:
    """Geometry and run settings (SI inside, mm at the edges as named).

    ``orientation``: ``"random"`` (uniform on the rotation group, seeded), ``"level"`` (axis
    horizontal within N(0, 5 deg), random direction and roll: a stalk let go from tweezers),
    ``"horizontal"`` (axis level along x, the camera's plane, no roll), ``"vertical"``, or
    ``(tilt_deg, yaw_deg)``: the
    axis tilted ``tilt_deg`` from the horizontal, turned ``yaw_deg`` about the vertical.
    Paper values: H0 = 350 mm for the sweeps, 300/350/400 mm on the bench; the template is not
    named, the medium stalk (18.3 mm, the commonest class) is the default. Plate and row sizes
    are not given: a 300 mm plate and a row of 9 medium stalks are used.
    """

    H0_mm: float = 350.0
    surface: str = "steel"
    template: str = "medium"
    orientation: object = "random"
    row_count: int = 9
    row_template: str = "medium"
    # drop point over the row, in row-stalk diameters from the middle stalk's crest (along x,
    # across the row). None: the protocol of docs/virtual_tests.md, the operator aims the
    # tweezers at the crest and misses by N(0, aim_sd) diameters, drawn from the run's seed
    drop_offset: float | None = None
    aim_sd: float = 0.05                # 0.9 mm for the medium row stalk (18.3 mm)
    after_contact_s: float = 0.40       # long enough for an apex up to 0.78 m (t = sqrt(2h/g))
    sample_hz: float = 5000.0
    camera_fps: float = 1000.0          # ideal camera for the lab analysis (Phantom v9.1 class)
    # time step as a fraction of the Rayleigh time. The velocity-Verlet step loses restitution
    # when an impact spans few steps: a 4.5 mm sphere on steel at 2.6 m/s achieves e = 0.647
    # for 0.656 at the engine's 0.15, 0.6562 at 0.05; for e = 0.523, H1 is 1.6 % low at 0.05
    # and 0.5 % at 0.02 (docs/virtual_tests.md). One body: the small step is cheap.
    dt_fraction: float = 0.02
    # contact-free stretches (the fall, the flight after each rebound) stepped by
    # kgsim.freeflight: the engine's own step without the contact search, the same numbers
    # (docs/virtual_tests.md, "How a drop is stepped"); False steps every sample in the engine
    # with a callback (the reference bench/bounce_speed.py compares with)
    free_flight: bool = True
    # the fixed row as "one" body of all its stalks' spheres, or one body "per_stalk". A fixed
    # body is a wall to its contacts (infinite mass, at rest), so the contacts are the same
    # and the spheres in the same places (_row_template); one body leaves the row's own
    # touching neighbours out of the contact search (pairs within a body are never
    # contacts), which were most of the pairs it tests each step
    row_body: str = "one"

    def __post_init__(self):
        if self.row_body not in ("one", "per_stalk"):
            raise UserError(f"bounce row_body {self.row_body!r}: expected 'one' or 'per_stalk'")
        if self.surface not in SURFACES:
            raise UserError(f"bounce surface {self.surface!r}: expected one of {SURFACES}")
        if not self.H0_mm > 0:
            raise UserError(f"bounce H0_mm must be > 0, got {self.H0_mm}")


def orientation_quat(orientation, rng) -> np.ndarray:
    """Unit quaternion (w, x, y, z) taking the template's frame (long axis x) to the world."""
    if isinstance(orientation, str):
        if orientation == "random":
            # uniform random rotation (Shoemake 1992, Graphics Gems III, "Uniform random
            # rotations")
            u1, u2, u3 = rng.random(3)
            a, b = math.sqrt(1 - u1), math.sqrt(u1)
            q = np.array([b * math.cos(2 * math.pi * u3), a * math.sin(2 * math.pi * u2),
                          a * math.cos(2 * math.pi * u2), b * math.sin(2 * math.pi * u3)])
            return q / np.linalg.norm(q)
        if orientation == "horizontal":
            return np.array([1.0, 0.0, 0.0, 0.0])
        if orientation == "level":
            # held level in tweezers and let go: axis horizontal within the hand's few degrees
            # (N(0, 5 deg) tilt), any direction, any roll about the axis
            roll = quat_axis_angle((1, 0, 0), rng.uniform(0, 2 * math.pi))
            tilt = quat_axis_angle((0, 1, 0), math.radians(rng.normal(0, 5.0)))
            yaw = quat_axis_angle((0, 0, 1), rng.uniform(0, 2 * math.pi))
            return quat_mul(yaw, quat_mul(tilt, roll))
        if orientation == "vertical":
            return quat_axis_angle((0, 1, 0), -math.pi / 2)
        raise UserError(f"bounce orientation {orientation!r}: expected 'random', 'level', "
                        "'horizontal', 'vertical' or (tilt_deg, yaw_deg)")
    tilt, yaw = (float(v) for v in orientation)
    return quat_mul(quat_axis_angle((0, 0, 1), math.radians(yaw)),
                    quat_axis_angle((0, 1, 0), -math.radians(tilt)))


def run_bounce(config: BounceConfig = BounceConfig(), params: Params = Params(), seed: int = 0,
               run_id: str | None = None, template=None) -> BounceRecord | MeasurementFailure:
    """Drop one stalk and measure its first bounce as the lab does.

    ``template`` overrides ``config.template`` with a ``kgsim.shapes.Template`` (e.g. the
    one-sphere case ``kgsim.shapes.sphere_template(0.005)``).
    Returns a ``BounceRecord`` (``source="sim"``) or a ``MeasurementFailure``.
    """
    t_wall = time.perf_counter()
    rng = np.random.default_rng(seed)
    tpl = template if template is not None else E.template(config.template)
    q = orientation_quat(config.orientation, rng)
    body = quat_rotate(q, tpl.centers)
    lowest = float(np.min(body[:, 2] - tpl.radii))
    bench = E.Bench(params, templates=[tpl], dt_fraction=config.dt_fraction)
    if config.surface == "steel":
        bench.plate(centre=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), half_size=(0.15, 0.15))
        surface_top = 0.0
        surf_c = surf_r = None
    else:
        rt = E.template(config.row_template)
        bench.add_template(rt)
        D = 2.0 * float(np.max(np.hypot(rt.centers[:, 1], rt.centers[:, 2]) + rt.radii))
        # row: stalks side by side across x, axes along y, resting on the plate
        rq = quat_axis_angle((0, 0, 1), math.pi / 2)
        rbody = quat_rotate(rq, rt.centers)
        z_row = -float(np.min(rbody[:, 2] - rt.radii))
        xs = (np.arange(config.row_count) - (config.row_count - 1) / 2) * D
        bench.plate(centre=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), half_size=(0.3, 0.15))
        surf_c, surf_r = [], []
        if config.row_body == "one":
            bench.add_clump(_row_template(params, rt, xs, z_row, rq), (0.0, 0.0, 0.0), fixed=True)
        for x in xs:
            if config.row_body != "one":
                bench.add_clump(rt, (x, 0.0, z_row), rq, fixed=True)
            surf_c.append(rbody + [x, 0.0, z_row])
            surf_r.append(rt.radii)
        surf_c = np.concatenate(surf_c)
        surf_r = np.concatenate(surf_r)
        surface_top = float(np.max(surf_c[:, 2] + surf_r))
    if config.surface == "steel":
        x0 = 0.0
        off = None
    else:
        # drop point: aimed at the middle stalk's crest (the protocol, see BounceConfig)
        off = (float(config.drop_offset) if config.drop_offset is not None
               else float(rng.normal(0.0, config.aim_sd)))
        x0 = off * D
    z0 = surface_top + config.H0_mm / 1000.0 - lowest
    k = bench.add_clump(tpl, (x0, 0.0, z0), q)
    T_fall = math.sqrt(2 * config.H0_mm / 1000.0 / 9.81)
    duration = T_fall + config.after_contact_s
    dt_s = 1.0 / config.sample_hz
    if config.free_flight:
        t, P, Q = bench.record(duration, dt_s, [k])
        t, z, xs_, gaps, angs = _sample_series(t, P[:, 0], Q[:, 0], tpl, surface_top, surf_c,
                                               surf_r)
    else:
        t, z, xs_, gaps, angs = _run_with_callback(bench, k, duration, dt_s, tpl, surface_top,
                                                   surf_c, surf_r)
    h = bounce_heights(t, z, gaps)
    run_id = run_id or f"sim-bounce-{config.surface}-{config.H0_mm:g}-s{seed}"
    cond = {"surface": config.surface, "release_height_mm": config.H0_mm}
    prov = {"seed": seed, "params": params.to_dict(), "config": _cfg_dict(config),
            "template": tpl.name, "n_spheres": int(len(tpl.radii)),
            "orientation_quat": q.tolist(), "drop_offset": off,
            "engine": E.engine_info(bench), "wall_s": time.perf_counter() - t_wall}
    if not h:
        # the series with the failure, so a sweep can re-analyse it with a later definition
        return MeasurementFailure(h.message, run_id, prov | _series(t, xs_, z, angs,
                                                                     surface_top))
    # the first touch: kept for comparison, not the record's definition
    prov["first_touch"] = {"H0_mm": h.H0_mm, "H1_mm": h.H1_mm, "e": h.e,
                           "t_contact_s": h.t_contact_s, "t_apex_s": h.t_apex_s}
    lab = lab_analysis(t, np.asarray(xs_), z, np.asarray(angs), h, config.camera_fps)
    prov["lab_analysis"] = lab
    # the motion for a renderer: centroid in mm above the surface's top, the axis angle
    prov["x_mm"] = np.asarray(xs_) * 1000.0
    prov["z_mm"] = (z - surface_top) * 1000.0
    prov["diameter_mm"] = 2000.0 * float(np.max(np.hypot(tpl.centers[:, 1], tpl.centers[:, 2])
                                                + tpl.radii))
    if "error" in lab:
        # the lab could not measure this bounce either (e.g. a rebound under 1.5 mm)
        return MeasurementFailure(f"lab bounce analysis of the exact centroid: {lab['error']}",
                                  run_id, prov | _series(t, xs_, z, angs, surface_top))
    return BounceRecord(
        run_id=run_id, source="sim", conditions=cond, provenance=prov, flags=lab["flags"],
        H0_mm=lab["H0_mm"], H0_mm_u=0.0, H1_mm=lab["H1_mm"], H1_mm_u=0.0, e=lab["e"], e_u=0.0,
        t_release_s=lab["t_release_s"], t_contact_s=lab["t_contact_s"],
        t_apex_s=lab["t_apex_s"], t_s=t, height_mm=(z * 1000.0 - lab["z_contact_mm"]),
        orientation_deg=np.asarray(angs))


def _row_template(params, rt, xs, z_row, rq):
    """The fixed row as one template placed at the origin unrotated: the sphere centres the
    engine gives the row's stalks added one by one (read back from a scene built so, so they
    are the same numbers), their radii; mass and inertia those of the stalks together (a fixed
    body's are never used)."""
    from kgsim.shapes import Template
    sc = E.Bench(params, templates=[rt]).scene
    for x in xs:
        sc.add_body(rt, (x, 0.0, z_row), tuple(rq), fixed=True)
    n = len(xs)
    return Template(name=f"row_of_{n}_{rt.name}", centers=sc.sphere_positions.copy(),
                    radii=np.tile(rt.radii, n), mass_per_density=n * rt.mass_per_density,
                    inertia_per_density=n * np.asarray(rt.inertia_per_density, float),
                    material=rt.material, solid={"row_of": rt.name, "count": n})


def _run_with_callback(bench, k, duration, dt_s, tpl, surface_top, surf_c, surf_r):
    """The drop stepped in the engine throughout, a Python callback reading each sample."""
    ts, zs, xs_, gaps, angs = [], [], [], [], []

    def sample(b):
        p = b.position(k)
        sp = b.sphere_positions(k)
        if surf_c is None:
            gap = float(np.min(sp[:, 2] - tpl.radii)) - surface_top
        else:
            d = np.linalg.norm(sp[:, None, :] - surf_c[None, :, :], axis=2)
            gap = float(np.min(d - tpl.radii[:, None] - surf_r[None, :]))
        ax = quat_rotate(b.quaternion(k), [1.0, 0.0, 0.0])
        ts.append(b.time)
        zs.append(p[2])
        xs_.append(p[0])
        gaps.append(gap)
        angs.append(math.degrees(math.atan2(ax[2], ax[0])))

    bench.run(duration, every_s=dt_s, callback=sample)
    return np.asarray(ts), np.asarray(zs), np.asarray(xs_), np.asarray(gaps), np.asarray(angs)


def _sample_series(t, pos, q, tpl, surface_top, surf_c, surf_r):
    """The series ``_run_with_callback``'s callback forms, from recorded centres ``pos``
    (n, 3) and orientations ``q`` (n, 4), with the same arithmetic: sphere centres as the
    engine places them, the gap's norm as numpy.linalg.norm forms it, the axis angle from
    the rotation matrix's first column (quat_rotate of (1, 0, 0))."""
    from kgsim.freeflight import gap_to_spheres, sphere_series
    sp = sphere_series(pos, q, np.ascontiguousarray(tpl.centers, float))
    if surf_c is None:
        gaps = np.min(sp[:, :, 2] - tpl.radii, axis=1) - surface_top
    else:
        gaps = gap_to_spheres(sp, np.asarray(tpl.radii, float), surf_c, surf_r)
    w, x, y, zq = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    a0 = 1 - 2 * (y * y + zq * zq)
    a2 = 2 * (x * zq - w * y)
    angs = np.array([math.degrees(math.atan2(u, v)) for u, v in zip(a2.tolist(), a0.tolist())])
    return np.asarray(t, float), pos[:, 2].copy(), pos[:, 0].copy(), gaps, angs


def lab_analysis(t, x_m, z_m, ang_deg, h=None, fps: float = 1000.0,
                 mm_per_px: float = 0.5) -> dict:
    """The bounce's ``H0_mm``, ``H1_mm``, ``e`` as the lab defines them: the lab's analysis
    (``kgvision.measure.bounce.analyse_track``) of the exact centroid sampled by an ideal
    camera at ``fps`` (a scale of ``mm_per_px``, no pixel noise). It fits one free-flight
    parabola with common curvature to the fall and one to the rebound; first contact is where
    they meet, release the fall parabola's vertex, the apex the rebound's. For a stalk that
    hits with one end and keeps falling while it turns, this contact lies below the first
    touch (``bounce_heights``) by 0.5-8 mm; it is what a camera can measure without knowing
    the surface's row in the image, so it is the one definition for lab and simulation.

    Returns a dict with ``H0_mm, H1_mm, e, t_release_s, t_contact_s, t_apex_s`` (s from the
    series' t = 0), ``z_contact_mm`` (the centroid at first contact, in the series' z, mm),
    ``fps``, ``mm_per_px``, ``flags`` (the analysis' own: ``no_free_rebound`` where the apex
    is not the free rebound of the first contact, ``long_contact`` where the stalk stayed on
    the surface between the fall and the rebound, ``gravity_mismatch``: the lab flags such a
    trial alike, docs/lab_format.md), ``flight_fraction`` and ``contact_seen_s`` (the
    quantities behind the first two); or ``{"error": message}`` where the analysis fails. ``h`` (the
    first-touch heights) is not used; kept for callers of the old signature."""
    from kgvision.measure.bounce import Detection, Track, analyse_track
    tf = np.arange(0.0, t[-1], 1.0 / fps)
    x = np.interp(tf, t, x_m) * 1000.0
    z = np.interp(tf, t, z_m) * 1000.0
    a = np.interp(tf, t, ang_deg)
    tr = Track()
    z_ref = z.min() - 50.0
    row0 = 1000.0
    for xi, zi, ai in zip(x, z, a):
        tr.add(Detection(True, 500.0 + xi / mm_per_px, row0 - (zi - z_ref) / mm_per_px,
                         100.0, ai, 48.0, False))
    rec = analyse_track(tr, fps, mm_per_px)
    if not rec:
        return {"error": rec.message, "fps": fps, "mm_per_px": mm_per_px}
    y_c = float(rec.provenance["y_contact_px"])
    return {"H0_mm": float(rec.H0_mm), "H1_mm": float(rec.H1_mm), "e": float(rec.e),
            "t_release_s": float(rec.t_release_s), "t_contact_s": float(rec.t_contact_s),
            "t_apex_s": float(rec.t_apex_s),
            "z_contact_mm": z_ref + (row0 - y_c) * mm_per_px, "fps": fps,
            "mm_per_px": mm_per_px, "flags": tuple(rec.flags),
            "flight_fraction": float(rec.provenance["flight_fraction"]),
            "contact_seen_s": float(rec.provenance["contact_seen_s"])}


def _series(t, x_m, z_m, ang_deg, surface_top) -> dict:
    return {"t_s": np.asarray(t), "x_mm": np.asarray(x_m) * 1000.0,
            "z_mm": (np.asarray(z_m) - surface_top) * 1000.0,
            "orientation_deg": np.asarray(ang_deg)}


def _cfg_dict(c) -> dict:
    d = asdict(c)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
