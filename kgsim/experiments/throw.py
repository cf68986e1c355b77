"""Virtual throwing test (paper Figs. 11-12, 14, Table 9) and a flight-only replay.

The bench of the paper is not dimensioned in the text; this one is a plausible build of what it
describes ("the funnel was connected with the throwing room ... a high-speed rotating throwing
plate was installed in the throwing room"): a horizontal throwing plate (a disc with radial
vanes) spins about a vertical axis at ``rpm`` inside a cylindrical steel chamber; a funnel on the
chamber's cover feeds the stalks through a central inlet by gravity; vanes fling them against
the wall and out of a tangential duct. From the duct's exit (the outlet, origin of the lab's
coordinates) the stalks fly freely to the landing level ``drop_mm`` below it. Dimensions are in
``ThrowConfig`` and docs/virtual_tests.md.

Coordinates: sim x is the lab's x (the duct points along +x), sim z is the lab's y (up); the
camera looks along +y. Trajectory points are centroids sampled at ``camera_fps`` from the exit
plane to the landing level, in mm from the outlet.

``fly(launches, ...)`` starts single clumps from given launch states (position, velocity, spin)
in free flight with gravity and whatever body-force effects the engine has switched on (e.g.
air drag), so a measured launch can be replayed through the model cheaply.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kgvision.errors import MeasurementFailure, UserError
from kgvision.records import ThrowRecord

from . import _engine as E
from . import _geometry as geo
from ._params import Params
from ._rot import quat_rotate
from .pile import PAPER_MIX


@dataclass(frozen=True)
class ThrowConfig:
    """Throwing bench (mm, rpm, s). Paper: rpm 400, 500, 600, 700; the rest is chosen."""

    rpm: float = 500.0
    n_stalks: int = 16
    mix: tuple = PAPER_MIX
    chamber_radius_mm: float = 115.0
    chamber_height_mm: float = 60.0
    plate_gap_mm: float = 3.0           # between the throwing plate's rim and the wall
    n_vanes: int = 4
    vane_inner_mm: float = 25.0
    # vane tips stop this far from the wall: more than the largest stalk's diameter (21.2 mm),
    # so no stalk is wedged between a tip and the wall or the duct's edge (at 12 mm one was, at
    # 600 rpm, until its overlap exceeded 0.8 of a sphere radius)
    vane_clearance_mm: float = 25.0
    vane_height_mm: float = 40.0
    inlet_radius_mm: float = 45.0
    funnel_top_diameter_mm: float = 200.0
    funnel_height_mm: float = 100.0
    duct_width_mm: float = 60.0
    duct_length_mm: float = 120.0
    drop_mm: float = 150.0              # landing level below the outlet centre (chosen, see docs)
    camera_fps: float = 240.0
    sample_hz: float = 2000.0
    max_s: float = 2.5
    # while no stalk can touch anything (the first fall into the funnel, the last flights
    # once every stalk is clear of the bench) the steps go through kgsim.freeflight (the
    # engine's step without the contact search, the same numbers); False steps every sample
    # in the engine with a callback (bench/bounce_speed.py compares the two)
    free_flight: bool = True

    def __post_init__(self):
        if not 0 < self.rpm <= 3000:
            raise UserError(f"throw rpm must be in (0, 3000], got {self.rpm}")
        if self.n_stalks < 1:
            raise UserError("throw n_stalks must be at least 1")

    @property
    def outlet(self) -> np.ndarray:
        """Sim position of the outlet (centre of the duct's exit face), m."""
        R = self.chamber_radius_mm / 1000
        return np.array([self.duct_length_mm / 1000, -R + self.duct_width_mm / 2000,
                         self.chamber_height_mm / 2000])


QUICK_N = 8


def chamber_meshes(c: ThrowConfig):
    """(static mesh, rotating mesh) of the bench: wall with the duct's opening, cover with the
    inlet, duct, funnel; throwing plate with vanes."""
    R = c.chamber_radius_mm / 1000
    H = c.chamber_height_mm / 1000
    w = c.duct_width_mm / 1000
    L = c.duct_length_mm / 1000
    # the duct's inner side wall (y = -R + w) meets the circle at angle a_open
    a_open = math.atan2(-(R - w), math.sqrt(R * R - (R - w) ** 2))
    wall = geo.cylinder_arc(R, 0.0, H, a_open, 1.5 * math.pi, n=40)
    cover = geo.annulus(c.inlet_radius_mm / 1000, R, H, n=40)
    x_in = math.sqrt(R * R - (R - w) ** 2)
    duct = geo.merge(
        geo.rectangle((0.0, -R, 0.0), (L, 0, 0), (0, 0, H)),                 # outer side
        geo.rectangle((x_in, -R + w, 0.0), (L - x_in, 0, 0), (0, 0, H)),     # inner side
        geo.rectangle((0.0, -R, 0.0), (L, 0, 0), (0, w, 0)),                 # floor
        geo.rectangle((0.0, -R, H), (L, 0, 0), (0, w, 0)))                   # roof
    floor_ring = geo.annulus(R - c.plate_gap_mm / 1000, R, 0.0, n=40)
    funnel = geo.frustum(c.inlet_radius_mm / 1000, c.funnel_top_diameter_mm / 2000, H,
                         H + c.funnel_height_mm / 1000, n=32)
    static = geo.merge(wall, cover, duct, floor_ring, funnel)
    disc = geo.annulus(0.0, R - c.plate_gap_mm / 1000, 0.0, n=40)
    vanes = []
    r0, r1 = c.vane_inner_mm / 1000, R - c.vane_clearance_mm / 1000
    for k in range(c.n_vanes):
        a = 2 * math.pi * k / c.n_vanes
        u = np.array([math.cos(a), math.sin(a), 0.0])
        vanes.append(geo.rectangle(u * r0, u * (r1 - r0), (0, 0, c.vane_height_mm / 1000)))
    rotor = geo.merge(disc, *vanes)
    return static, rotor


@dataclass(frozen=True)
class LaunchState:
    """A stalk at the outlet: position (mm, lab coordinates: x from the outlet, y up; z across,
    toward the camera negative), velocity (m/s, same axes), spin (rad/s about lab x, y, z),
    orientation (unit quaternion w, x, y, z of the template in sim axes), template name."""

    pos_mm: tuple = (0.0, 0.0, 0.0)
    vel_mps: tuple = (4.0, 0.0, 0.0)
    spin_rad_s: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    template: str = "medium"


def _lab_to_sim(v3):
    """Lab (x, y up, z across) -> sim (x, y across, z up); the camera looks along +sim y, so
    lab z (toward the camera) is -sim y."""
    x, y, z = v3
    return np.array([x, -z, y], float)


def _sim_to_lab_xy(p):
    return p[..., 0], p[..., 2]


def distance_from_points(x_mm, y_mm, t_s, drop_mm, run_id: str = ""):
    """Distance as the lab measures it: ``kgvision.measure.throw.measure_throw`` (the paper's
    quadratic y(x) crossing the landing level; launch speed and angle from its ballistic fit
    with the frame times) applied to points given in mm (a camera of 1 mm per pixel with the
    outlet at pixel (0, 0): the conversion is then exact)."""
    from kgvision.measure.throw import measure_throw
    x = np.asarray(x_mm, float)
    y = np.asarray(y_mm, float)
    pts = np.stack([x, -y], 1)
    return measure_throw(pts, 1.0, (0.0, 0.0), float(drop_mm),
                         t_s=None if t_s is None else np.asarray(t_s, float), run_id=run_id,
                         px_sigma=0.05)


def _record(run_id, cond, prov, tracks, drop_mm):
    """One ThrowRecord from the stalks' tracks (each: t, x_mm, y_mm at the camera's rate).

    Each stalk is measured as the lab measures one filmed stalk (``measure_throw``: quadratic
    y(x) to the landing level, ballistic fit with frame times for the launch). The record is
    the run's median stalk: ``distance_mm``, launch speed and angle are medians over the
    stalks, ``distance_mm_u`` the standard uncertainty of that median; its points are the
    median stalk's. Per-stalk values and one quadratic through the points of all stalks
    (``pooled_fit``: the paper's figures fit the points of a whole picture) are in provenance.
    """
    if not tracks:
        return MeasurementFailure("no stalk left the outlet", run_id, prov)
    per, recs = [], []
    for t, x, y in tracks:
        r = distance_from_points(x, y, t, drop_mm)
        recs.append(r)
        per.append({"distance_mm": r.distance_mm if r else math.nan,
                    "launch_speed_mps": r.launch_speed_mps if r else math.nan,
                    "launch_angle_deg": r.launch_angle_deg if r else math.nan,
                    "n_points": len(x), "flags": list(r.flags) if r else ["failed"]})
    d = np.array([p["distance_mm"] for p in per], float)
    ok = np.isfinite(d)
    prov = prov | {"per_stalk": per, "n_thrown": len(tracks)}
    if not ok.any():
        return MeasurementFailure("no thrown stalk's trajectory could be fitted", run_id, prov)
    X = np.concatenate([tr[1] for tr in tracks])
    Y = np.concatenate([tr[2] for tr in tracks])
    pooled = distance_from_points(X, Y, None, drop_mm, run_id)
    prov["pooled_fit"] = ({"distance_mm": pooled.distance_mm, "poly_coef": pooled.poly_coef}
                          if pooled else {"error": pooled.message})
    dm = float(np.median(d[ok]))
    k = int(np.flatnonzero(ok)[np.argmin(np.abs(d[ok] - dm))])     # the median stalk
    speeds = np.array([p["launch_speed_mps"] for p in per], float)
    angles = np.array([p["launch_angle_deg"] for p in per], float)
    n = int(ok.sum())
    # standard uncertainty of a median: 1.2533 sigma / sqrt(n), sigma from the MAD
    u = 1.2533 * 1.4826 * float(np.median(np.abs(d[ok] - dm))) / math.sqrt(n) if n > 2 \
        else recs[k].distance_mm_u
    t, x, y = tracks[k]
    return ThrowRecord(
        run_id=run_id, source="sim", conditions=cond, provenance=prov | {"median_stalk": k},
        flags=tuple(recs[k].flags), distance_mm=dm, distance_mm_u=u,
        launch_speed_mps=float(np.nanmedian(speeds)),
        launch_speed_mps_u=float(np.nanstd(speeds)),
        launch_angle_deg=float(np.nanmedian(angles)),
        launch_angle_deg_u=float(np.nanstd(angles)),
        poly_coef=tuple(recs[k].poly_coef), x_mm=x, y_mm=y, t_s=t)


def run_throw(config: ThrowConfig = ThrowConfig(), params: Params = Params(), seed: int = 0,
              run_id: str | None = None) -> ThrowRecord | MeasurementFailure:
    """Feed ``n_stalks`` through the spinning bench and record their flights."""
    t_wall = time.perf_counter()
    tpls = [E.template(n) for n, _ in config.mix]
    # the paper's soft stalk (G = 10.45 MPa) hitting steel at 8 m/s overlaps by ~0.45 of a
    # 4.5 mm sphere (Hertz: delta = (15 m* v^2 / (16 E* R*^0.5))^0.4, Johnson, Contact
    # Mechanics, 1985, sec. 11.1): allow up to 0.8 before the health check stops the run
    bench = E.Bench(params, templates=tpls, overlap_limit=0.8)
    static, rotor = chamber_meshes(config)
    bench.mesh(*static)
    omega = 2 * math.pi * config.rpm / 60.0
    bench.mesh(*rotor, rotation=((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), omega))
    H = config.chamber_height_mm / 1000
    r_in = 0.8 * config.funnel_top_diameter_mm / 2000
    bench.fill(region=("cylinder", (0.0, 0.0, H + config.funnel_height_mm / 1000 + 0.02),
                       r_in, 0.15), n=config.n_stalks, mix=config.mix, seed=seed)
    out = config.outlet
    z_land = out[2] - config.drop_mm / 1000
    dt_s = 1.0 / config.sample_hz
    n = bench.n_clumps

    def landed(p):
        # done when every stalk that left the duct is below the landing level and no stalk
        # is left in the bench
        return bool(np.all((p[:, 2] < z_land - 0.03) | (p[:, 0] > out[0] + 2.0)))

    if config.free_flight:
        hist_t, hist_p, hist_q = bench.record(config.max_s, dt_s, np.arange(n), stop=landed)
    else:
        hist_t, hist_p, hist_q = [], [], []

        def sample(b):
            p = b.positions().copy()
            hist_t.append(b.time)
            hist_p.append(p)
            hist_q.append(b.quaternions().copy())
            return landed(p)

        bench.run(config.max_s, every_s=dt_s, callback=sample)
    tracks, dense = _tracks(np.asarray(hist_t), np.stack(hist_p), np.stack(hist_q), out,
                            z_land, config.camera_fps)
    run_id = run_id or f"sim-throw-{config.rpm:g}rpm-s{seed}"
    cond = {"rpm": config.rpm}
    prov = {"seed": seed, "params": params.to_dict(), "config": _cfg(config), "n_stalks": n,
            "n_spheres": int(bench.n_spheres), "sim_time_s": bench.time,
            "drop_mm": config.drop_mm, "engine": E.engine_info(bench),
            "wall_s": time.perf_counter() - t_wall, "dense_tracks": dense}
    return _record(run_id, cond, prov, tracks, config.drop_mm)


def _axis_angle_deg(Q):
    """Angle (deg, counter-clockwise from +x, y up) of the body x axis seen by the camera."""
    return np.array([math.degrees(math.atan2(v[2], v[0]))
                     for v in (quat_rotate(q, [1.0, 0.0, 0.0]) for q in Q)])


def _tracks(t, P, Q, out, z_land, fps, past_m: float = 0.04):
    """Per stalk that left the outlet and reached the landing level: the camera's points
    (t from the exit, x_mm, y_mm in lab coordinates at ``fps``) and the dense motion (t, x, y,
    axis angle at every sample, to ``past_m`` below the landing level) for a renderer."""
    tracks, dense = [], []
    for k in range(P.shape[1]):
        x = P[:, k, 0]
        z = P[:, k, 2]
        outside = np.flatnonzero(x > out[0])
        if outside.size == 0:
            continue
        i0 = int(outside[0])
        below = np.flatnonzero((np.arange(len(t)) > i0) & (z < z_land))
        if below.size == 0:
            continue
        i1 = int(below[0])
        if i1 - i0 < 3:
            continue
        tf = np.arange(t[i0], t[i1], 1.0 / fps)
        if len(tf) < 4:
            tf = np.linspace(t[i0], t[i1], 4)
        xs = (np.interp(tf, t, x) - out[0]) * 1000
        ys = (np.interp(tf, t, z) - out[2]) * 1000
        tracks.append((tf - tf[0], xs, ys))
        deep = np.flatnonzero((np.arange(len(t)) > i0) & (z < z_land - past_m))
        i2 = int(deep[0]) + 1 if deep.size else len(t)
        sl = slice(i0, i2)
        dense.append((t[sl] - t[i0], (x[sl] - out[0]) * 1000, (z[sl] - out[2]) * 1000,
                      _axis_angle_deg(Q[sl, k])))
    return tracks, dense


def fly(launches, params: Params = Params(), drop_mm: float = 150.0, fps: float = 240.0,
        run_id: str = "sim-flight", max_s: float = 3.0,
        conditions: dict | None = None, free_flight: bool = True) -> ThrowRecord | MeasurementFailure:
    """Replay launch states (``LaunchState``) in free flight to the landing level.

    Each stalk flies alone (lanes 1 m apart across the view, so they never touch) under gravity
    and the engine's active body-force effects (``params.effects``). With gravity alone and
    ``free_flight``, the flights are stepped by kgsim.freeflight (the engine's step without
    the contact search: the same numbers); other body forces are stepped in the engine.
    """
    t_wall = time.perf_counter()
    launches = list(launches)
    if not launches:
        raise UserError("fly: give at least one launch state")
    tpls = {ls.template: E.template(ls.template) for ls in launches}
    bench = E.Bench(params, templates=list(tpls.values()), walls=False)
    for i, ls in enumerate(launches):
        p = _lab_to_sim(np.asarray(ls.pos_mm, float) / 1000.0) + [0.0, 1.0 * i, 0.0]
        bench.add_clump(tpls[ls.template], p, np.asarray(ls.quat, float),
                        vel=_lab_to_sim(ls.vel_mps), omega=_lab_to_sim(ls.spin_rad_s))
    z_land = -drop_mm / 1000.0

    def landed(p):
        return bool(np.all(p[:, 2] < z_land - 0.02))

    hist_t, hist_p, _ = bench.record(max_s, min(1.0 / fps, 1e-3), np.arange(bench.n_clumps),
                                     free_flight=free_flight, first=True, stop=landed)
    t = np.asarray(hist_t)
    P = np.stack(hist_p)
    tracks = []
    for k in range(P.shape[1]):
        z = P[:, k, 2]
        below = np.flatnonzero(z < z_land)
        i1 = int(below[0]) + 1 if below.size else len(t)
        tf = np.arange(t[0], t[i1 - 1], 1.0 / fps)
        tracks.append((tf - t[0], np.interp(tf, t, P[:, k, 0]) * 1000,
                       np.interp(tf, t, z) * 1000))
    prov = {"params": params.to_dict(), "mode": "flight", "n_stalks": len(launches),
            "launches": [asdict(ls) for ls in launches], "engine": E.engine_info(bench),
            "drop_mm": drop_mm, "wall_s": time.perf_counter() - t_wall}
    return _record(run_id, dict(conditions or {}), prov, tracks, drop_mm)


def _cfg(c) -> dict:
    d = asdict(c)
    d["mix"] = [list(m) for m in c.mix]
    return d
