"""Virtual stacking test (paper Figs. 9-10, Tables 5-7).

A Q235 funnel (a cone frustum mesh) whose lower end face is 75 mm above a steel plate (paper) is
filled by the factory with the paper's 6:15:3:7 mix of small, medium, large and half-cylinder
stalks while a gate closes its outlet. The filled funnel is cached (it is the same for every run
of a design with one shape mix and seed). The gate is removed, the stalks run out onto the
plate, and the run ends when the pile is at rest (kinetic energy per stalk under a threshold for
a hold time). The pile's front view (all spheres projected onto the x-z plane, below the funnel)
is turned into a photo at a known scale and measured by ``kgvision.measure.pile.measure_pile``,
the code that measures the lab's photos: left, right and mean angle.

Funnel dimensions are not in the paper; a funnel of 240 mm top diameter, 100 mm outlet and
150 mm height is used (outlet about 4 stalk lengths, so it does not bridge), see
docs/virtual_tests.md.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from kgvision.errors import MeasurementFailure, UserError
from kgvision.records import PileRecord

from . import _cache
from . import _engine as E
from . import _geometry as geo
from ._params import Params
from ._series import disc_mask

PAPER_MIX = (("small", 6), ("medium", 15), ("large", 3), ("semi", 7))
FILL_VERSION = 2          # bump when the filling procedure changes (invalidates the cache)


@dataclass(frozen=True)
class PileConfig:
    """Stacking-test geometry and run settings (mm, s; SI inside).

    ``n_stalks``: the paper does not give it; 200 stalks at paper scale (a pile whose apex
    nearly reaches the funnel's outlet), the same in quick mode (``QUICK``).
    Rest: mean kinetic energy (translational + rotational) per stalk under ``rest_ke_J`` for
    ``rest_hold_s``; ``max_s`` ends a run that never comes to rest (flagged ``not_at_rest``).
    """

    n_stalks: int = 200
    mix: tuple = PAPER_MIX
    funnel_top_diameter_mm: float = 240.0
    funnel_outlet_diameter_mm: float = 100.0
    funnel_height_mm: float = 150.0
    outlet_above_plate_mm: float = 75.0
    plate_half_mm: float = 300.0
    fill_settle_s: float = 0.5
    rest_ke_J: float = 2e-7
    rest_hold_s: float = 0.1
    check_s: float = 0.2
    max_s: float = 6.0
    mm_per_px: float = 0.5
    sample_s: float = 0.02
    # photos from this many directions around the pile (0, 180/views, ... deg), each measured;
    # the record holds their mean (the lab takes one front view per pile; a virtual pile can be
    # photographed from all sides for free, which cuts the scatter of a lumpy pile's flanks)
    views: int = 8
    # quick-mode levers (defaults = the paper's bench; see docs/virtual_tests.md, Stacking):
    # base_radius_mm > 0 stands the pile on a steel disc of that radius (a fixed-base cone,
    # ISO 4324; Al-Hashemi & Al-Amoudi 2018, Powder Technol. 330:397): what rolls off its edge
    # falls onto a catch floor catch_depth_mm below and is not part of the pile
    base_radius_mm: float = 0.0
    catch_depth_mm: float = 60.0
    # the stalk's shear modulus times stiffness_scale: a softer particle lengthens the Rayleigh
    # step as 1/sqrt(G) (Lommen et al. 2014, Particuology 12:107: bulk flow and repose angle
    # insensitive to G over orders of magnitude, as long as overlaps stay small)
    stiffness_scale: float = 1.0
    dt_fraction: float = 0.15
    # Verlet skin (mm; 0 = the engine's half smallest radius): at 1.1 mm the neighbour lists
    # are rebuilt every ~15 steps of a discharging funnel and the rebuilds dominate the run;
    # a wider skin changes no force, only how often the lists are rebuilt
    skin_mm: float = 0.0
    # lifting funnel (tried for quick mode, not used: see docs): the filled funnel starts with its outlet lift_from_mm above
    # the plate and rises at lift_speed_mm_s to outlet_above_plate_mm; the stalks flow out
    # under it onto the growing pile instead of falling 75 mm (0 = the paper's fixed funnel)
    lift_speed_mm_s: float = 0.0
    lift_from_mm: float = 0.0

    def __post_init__(self):
        if self.n_stalks < 5:
            raise UserError(f"pile n_stalks must be at least 5, got {self.n_stalks}")
        if self.funnel_outlet_diameter_mm >= self.funnel_top_diameter_mm:
            raise UserError("pile funnel: outlet diameter must be smaller than the top diameter")
        if not 0.0 < self.stiffness_scale <= 1.0:
            raise UserError(f"pile stiffness_scale must lie in (0, 1], got {self.stiffness_scale}")
        if self.lift_speed_mm_s < 0 or (self.lifting and not
                                        0 <= self.lift_from_mm < self.outlet_above_plate_mm):
            raise UserError(f"pile lift: lift_from_mm must lie in [0, outlet_above_plate_mm = "
                            f"{self.outlet_above_plate_mm}) and the speed be >= 0, got "
                            f"{self.lift_from_mm} mm at {self.lift_speed_mm_s} mm/s")
        if self.base_radius_mm < 0 or (self.base_radius_mm
                                       and self.base_radius_mm <= self.funnel_outlet_diameter_mm / 2):
            raise UserError(f"pile base_radius_mm must be 0 (flat plate) or wider than the "
                            f"outlet's radius, got {self.base_radius_mm}")

    @property
    def outlet_z(self) -> float:
        return self.outlet_above_plate_mm / 1000.0

    @property
    def lifting(self) -> bool:
        return self.lift_speed_mm_s > 0

    @property
    def start_outlet_z(self) -> float:
        """Outlet height at release (and while filling)."""
        return (self.lift_from_mm if self.lifting else self.outlet_above_plate_mm) / 1000.0

    @property
    def lift_end_s(self) -> float:
        if not self.lifting:
            return 0.0
        return (self.outlet_above_plate_mm - self.lift_from_mm) / self.lift_speed_mm_s


# quick mode (docs/virtual_tests.md, Stacking): the paper's bench and 200 stalks, with a step of
# 0.25 instead of 0.15 Rayleigh times, a 3 mm Verlet skin, 0.35 s of settling in the funnel
# and 16 photos; 17-22 s a run on one core of the quiet machine (docs/virtual_tests.md)
QUICK = PileConfig(fill_settle_s=0.35, max_s=3.0, dt_fraction=0.25, skin_mm=3.0, views=16)


def funnel_mesh(c: PileConfig, z_outlet: float | None = None):
    z = c.outlet_z if z_outlet is None else z_outlet
    return geo.frustum(c.funnel_outlet_diameter_mm / 2000.0, c.funnel_top_diameter_mm / 2000.0,
                       z, z + c.funnel_height_mm / 1000.0, n=36)


def _fill_key(c: PileConfig, seed: int, fill_params: Params) -> dict:
    """Everything the filled funnel depends on: every config field the filling reads (the
    walls, the time step, the Verlet skin: a different skin rebuilds the neighbour lists at
    other steps, which reorders the force sums and, the filling being chaotic, changes the
    state), the seed, the filling's parameters, the templates' geometry and the engine's
    source (``_engine.engine_version``)."""
    return {"what": "pile-fill", "version": FILL_VERSION, "n": c.n_stalks,
            "mix": [list(m) for m in c.mix],
            "funnel": [c.funnel_top_diameter_mm, c.funnel_outlet_diameter_mm,
                       c.funnel_height_mm, c.outlet_above_plate_mm],
            "settle": c.fill_settle_s, "seed": seed, "params": fill_params.to_dict(),
            "templates": E.templates_signature([m[0] for m in c.mix]),
            "engine": E.engine_version(), "stiffness_scale": c.stiffness_scale,
            "dt_fraction": c.dt_fraction, "skin_mm": c.skin_mm,
            "plate_half_mm": c.plate_half_mm, "base_radius_mm": c.base_radius_mm,
            "catch_depth_mm": c.catch_depth_mm, "fill_outlet_mm": c.start_outlet_z * 1000.0}


def filled_funnel(c: PileConfig, seed: int, fill_params: Params = Params(), cache_dir=None,
                  use_cache: bool = True) -> tuple[dict, bool, float]:
    """The funnel filled with ``c.n_stalks`` stalks of the mix, settled on the closed gate.

    Returns ``(state, from_cache, seconds)``; ``state`` holds the clumps' template names,
    positions and quaternions (velocities are zeroed on release). Filling uses ``fill_params``
    (not the run's), so one filled funnel serves every run of a design.
    """
    key = _cache.key_of(_fill_key(c, seed, fill_params))
    if use_cache:
        hit = _cache.load("pile-fill", key, cache_dir)
        if hit is not None:
            return hit, True, 0.0
    t0 = time.perf_counter()
    bench = _bench(c, fill_params, gate=True)
    r_top = c.funnel_top_diameter_mm / 2000.0
    z_top = c.start_outlet_z + c.funnel_height_mm / 1000.0
    # insertion: a column above the funnel's mouth, tall enough for the count at a loose
    # packing of 0.09 (the factory keeps bounding spheres apart, so random insertion packs
    # stalks to ~0.15 at best)
    vol = sum(E.template(n).volume * w for n, w in c.mix) / sum(w for _, w in c.mix)
    r_ins = 0.85 * r_top
    height = max(0.1, c.n_stalks * vol / 0.09 / (2 * r_ins * r_ins))
    bench.fill(region=("cylinder", (0.0, 0.0, z_top + 0.02), r_ins, height),
               n=c.n_stalks, mix=c.mix, seed=seed)
    # fall into the funnel and settle on the gate (time to fall the column, then settle)
    t_fall = math.sqrt(2 * (height + c.funnel_height_mm / 1000) / 9.81)
    bench.run(t_fall + c.fill_settle_s)
    st = bench.clump_state()
    state = {"names": np.array(st["names"]), "pos": st["pos"], "quat": st["quat"]}
    sec = time.perf_counter() - t0
    if use_cache:
        _cache.store("pile-fill", key, state, cache_dir)
    return state, False, sec


def _bench(c: PileConfig, params: Params, gate: bool):
    tpls = [E.template(n) for n, _ in c.mix]
    bench = E.Bench(params, templates=tpls, dt_fraction=c.dt_fraction,
                    overlap_limit=0.5 if c.stiffness_scale == 1.0 else 0.7,
                    skin=c.skin_mm / 1000.0 if c.skin_mm > 0 else None)
    if c.stiffness_scale != 1.0:
        mats = bench.scene.materials
        st = mats.materials["stalk"]
        mats.add(dataclasses.replace(st, shear_modulus=st.shear_modulus * c.stiffness_scale))
    h = c.plate_half_mm / 1000.0
    if c.base_radius_mm > 0:
        Vb, Tb = geo.annulus(0.0, c.base_radius_mm / 1000.0, 0.0, n=48)
        bench.mesh(Vb, Tb)
        bench.plate(centre=(0.0, 0.0, -c.catch_depth_mm / 1000.0), normal=(0.0, 0.0, 1.0),
                    half_size=(h, h))
    else:
        bench.plate(centre=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), half_size=(h, h))
        if c.catch_depth_mm > 0:
            # stalks that roll off the plate's edge land here instead of falling for ever
            # (which keeps the kinetic energy up and stretches the neighbour grid)
            bench.plate(centre=(0.0, 0.0, -c.catch_depth_mm / 1000.0), normal=(0.0, 0.0, 1.0),
                        half_size=(2 * h, 2 * h))
    V, T = funnel_mesh(c, c.start_outlet_z)
    if c.lifting and not gate:
        from kgsim.geometry import Mesh, Motion
        bench.scene.add_wall(Mesh(V, T, "steel", Motion.translation(
            (0.0, 0.0, c.lift_speed_mm_s / 1000.0), 0.0, c.lift_end_s)))
    else:
        bench.mesh(V, T)
    if gate:
        Vg, Tg = geo.annulus(0.0, c.funnel_outlet_diameter_mm / 2000.0 + 0.01, c.start_outlet_z,
                             n=24)
        bench.gate = bench.mesh(Vg, Tg)
    return bench


def pile_photo(centres, radii, c: PileConfig, azimuth_deg: float = 0.0):
    """Front view of the pile as a grey photo at ``c.mm_per_px``: spheres projected onto the
    x-z plane below the funnel's outlet (the camera's frame ends there), dark on a light wall,
    standing on a dark 10 mm plate band. ``azimuth_deg`` turns the camera about the vertical
    axis through the funnel. Returns (image uint8 (M, N), mask bool, x0_mm)."""
    s = c.mm_per_px
    if azimuth_deg:
        a = math.radians(azimuth_deg)
        centres = centres.copy()
        centres[:, 0] = centres[:, 0] * math.cos(a) + centres[:, 1] * math.sin(a)
    keep = centres[:, 2] < c.outlet_z
    band_mm = 10.0
    w = int(round(2 * c.plate_half_mm / s))
    hgt = int(round((c.outlet_above_plate_mm + 20.0 + band_mm) / s))
    x0 = -c.plate_half_mm
    mask = disc_mask(centres[keep, 0] * 1000, centres[keep, 2] * 1000, radii[keep] * 1000,
                     mm_per_px=s, x0_mm=x0, z0_mm=-band_mm, width_px=w, height_px=hgt)
    img = np.full(mask.shape, 205, np.uint8)
    img[mask] = 55
    band = int(round(band_mm / s))
    img[-band:] = 70                        # the plate's front face
    return img, mask, x0


def run_pile(config: PileConfig = PileConfig(), params: Params = Params(), seed: int = 0,
             run_id: str | None = None, cache_dir=None, use_cache: bool = True,
             fill_params: Params = Params()) -> PileRecord | MeasurementFailure:
    """Release the (cached) filled funnel, run until the pile is at rest, measure its angle."""
    t_wall = time.perf_counter()
    state, cached, fill_s = filled_funnel(config, seed, fill_params, cache_dir, use_cache)
    bench = _bench(config, params, gate=False)
    names = [str(n) for n in state["names"]]
    bench.add_clumps(names, state["pos"], state["quat"])
    n = len(names)
    ke_hist, t_hist = [], []
    hold = {"t": None}

    empty = {"t": None}

    out_hist = []           # fraction of the stalks below the outlet per sample (funnel video)

    def sample(b):
        ke = _ke_per_stalk(b, config)
        if not out_hist or out_hist[-1][1] < 1.0:
            z_out = config.start_outlet_z + config.lift_speed_mm_s / 1000.0 * min(
                b.time, config.lift_end_s)
            frac = float(np.mean(b.scene.positions[:, 2] < z_out))
            out_hist.append((b.time, frac))
            if empty["t"] is None and frac >= 0.95:
                empty["t"] = b.time
        ke_hist.append(ke)
        t_hist.append(b.time)
        # at rest: everything out of the funnel's reach is still (the run starts at rest in
        # the funnel, so wait for the outflow to start: t > 0.2 s)
        if b.time > max(0.2, config.lift_end_s) and ke < config.rest_ke_J:
            if hold["t"] is None:
                hold["t"] = b.time
            return b.time - hold["t"] >= config.rest_hold_s
        hold["t"] = None
        return False

    t_run0 = time.perf_counter()
    bench.run(config.max_s, every_s=config.sample_s, callback=sample)
    at_rest = hold["t"] is not None and bench.time - hold["t"] >= config.rest_hold_s - 1e-9
    centres, radii = bench.sphere_arrays()
    img, mask, x0 = pile_photo(centres, radii, config)
    # settling check: keep running and see whether the pile still moves (constant-torque
    # rolling friction can leave stalks rocking)
    ke_end = ke_hist[-1] if ke_hist else math.nan
    drift = math.nan
    if config.check_s > 0:
        p_before = bench.clump_state()["pos"].copy()
        on = _on_pile(p_before, config)
        bench.run(config.check_s, every_s=config.sample_s, callback=lambda b: (
            ke_hist.append(_ke_per_stalk(b, config)), t_hist.append(b.time), False)[-1])
        moved = np.linalg.norm(bench.clump_state()["pos"] - p_before, axis=1)[on]
        drift = float(np.max(moved)) if len(moved) else math.nan
    run_s = time.perf_counter() - t_run0
    from kgvision.measure.pile import measure_pile
    run_id = run_id or f"sim-pile-{params.rolling_model}-s{seed}"
    pos_end = bench.clump_state()["pos"]
    n_below = int(np.sum((pos_end[:, 2] < config.outlet_z) & _on_pile(pos_end, config)))
    n_in_funnel = int(np.sum(pos_end[:, 2] >= config.outlet_z))
    prov = {"seed": seed, "params": params.to_dict(), "config": _cfg(config),
            "n_stalks": n, "n_spheres": int(len(radii)), "n_on_plate": n_below,
            "n_in_funnel": n_in_funnel, "n_fell_off": n - n_below - n_in_funnel,
            "fill_cached": cached, "fill_s": fill_s, "run_s": run_s,
            "sim_time_s": bench.time, "at_rest": at_rest,
            "ke_per_stalk_J": (np.asarray(t_hist), np.asarray(ke_hist)),
            "ke_end_J": ke_end,
            "funnel_empty_s": empty["t"] if empty["t"] is not None else math.nan, "drift_after_rest_mm": drift * 1000.0,
            "funnel_out_fraction": np.asarray(out_hist, float).reshape(-1, 2),
            "mm_per_px": config.mm_per_px, "engine": E.engine_info(bench),
            "n_rebuilds": bench.scene.n_rebuilds,
            "wall_s": time.perf_counter() - t_wall}
    # every view measured by the lab's pile code; the record is built on the first view that
    # measures (the front view unless a protruding stalk or a skirt of rolled stalks defeats
    # the flank fit there), the angles on all that measure
    views = []
    for k in range(max(config.views, 1)):
        az = 180.0 * k / max(config.views, 1)
        im_k = img if k == 0 else pile_photo(centres, radii, config, az)[0]
        r_k = measure_pile(im_k, run_id=run_id, conditions={}, provenance=prov, polarity=-1)
        views.append((az, r_k, im_k))
    good = [(az, r, im) for az, r, im in views if r]
    n_failed_views = len(views) - len(good)
    # with the quantile flank fit every view of the quick piles measured (96 of 96 views of six
    # piles, docs/pile_measurement.md); should a view still fail, a quarter of them, at least
    # one, is enough to report
    if len(good) < max(1, len(views) // 4):
        why = views[0][1].message if not views[0][1] else "most views failed"
        return MeasurementFailure(f"{why} ({n_failed_views} of {len(views)} views failed)",
                                  run_id, prov | {"image": img})
    az0, rec, img0 = good[0]
    flags = tuple(rec.flags) + (() if at_rest else ("not_at_rest",))
    if n_in_funnel > 0.1 * n:
        flags += ("funnel_jammed",)
    if n_failed_views:
        flags += (f"views_failed_{n_failed_views}",)

    def mm(r):
        return ((np.asarray(r.profile_x) + 0.5) * config.mm_per_px + x0,
                np.asarray(r.profile_h) * config.mm_per_px)
    per_view = [(az, r.angle_left_deg, r.angle_right_deg) for az, r, _ in good]
    profiles = [mm(r) for _, r, _ in good]
    pv = np.array(per_view)
    # medians over the views: a lumpy pile of a few hundred stalks gives the odd flank fitted to
    # its toe or to a stalk standing out (a few degrees, or 60); the median ignores those
    aL, aR = float(np.median(pv[:, 1])), float(np.median(pv[:, 2]))
    both = np.concatenate([pv[:, 1], pv[:, 2]])
    # standard uncertainty of a median: 1.2533 sigma / sqrt(n) (normal approximation), sigma
    # from the MAD
    sig = 1.4826 * float(np.median(np.abs(both - np.median(both))))
    u = 1.2533 * sig / math.sqrt(len(both)) if len(both) > 2 else rec.angle_deg_u
    prov = dict(rec.provenance)
    prov["image"] = img0
    prov["front_view_azimuth_deg"] = az0
    prov["final_state"] = {"centres": centres, "radii": radii}
    prov["profile_units"] = "mm"      # profile_x from the pile axis' frame origin, h above the plate
    # every view's silhouette (mm), so a synthetic lab can photograph the pile from each side
    prov["views"] = [{"azimuth_deg": a, "angle_left_deg": l, "angle_right_deg": r,
                      "profile_x_mm": px, "profile_h_mm": ph}
                     for (a, l, r), (px, ph) in zip(per_view, profiles)]
    # the estimator of a lab that photographs piles once each: the mean over views of each
    # photo's flank mean (what a lab's mean over its photos estimates), each photo being the
    # view's silhouette as a lab photo shows it (filled below its top edge, as
    # kgvision.synth renders a DEM lab's pile photo; the disc image has see-through gaps and
    # overhangs that moved the flank fit by +-5 deg per view and 2.7 deg on the mean)
    photo = [silhouette_angles(px, ph, config.mm_per_px, (l, r))
             for (a, l, r), (px, ph) in zip(per_view, profiles)]
    prov["photo_angles_deg"] = photo
    prov["angle_views_mean_deg"] = float(np.mean([0.5 * (l_ + r_) for l_, r_ in photo]))
    prov["angle_views_mean_disc_deg"] = float(np.mean(0.5 * (pv[:, 1] + pv[:, 2])))
    prov["front_view"] = {"angle_left_deg": rec.angle_left_deg,
                          "angle_right_deg": rec.angle_right_deg, "angle_deg": rec.angle_deg}
    ang = float(np.median(both)) if len(pv) > 1 else 0.5 * (aL + aR)
    x_mm, h_mm = profiles[0]
    return rec.replace(source="sim", flags=flags, provenance=prov,
                       angle_left_deg=aL, angle_right_deg=aR, angle_deg=ang, angle_deg_u=u,
                       angle_left_deg_u=u * math.sqrt(2) if len(pv) > 1 else rec.angle_left_deg_u,
                       angle_right_deg_u=u * math.sqrt(2) if len(pv) > 1 else rec.angle_right_deg_u,
                       angle_ci95_deg=(ang - 1.96 * u, ang + 1.96 * u),
                       profile_x=x_mm, profile_h=h_mm)


def silhouette_angles(x_mm, h_mm, mm_per_px: float, fallback=(math.nan, math.nan)):
    """``(left, right)`` flank angles (deg) that the lab's pile code
    (``kgvision.measure.pile.measure_pile``) measures on a photo of the height profile
    ``h_mm(x_mm)`` filled below its top edge, dark on a light board over a plate band, at
    ``mm_per_px``: the truth of a rendered pile photo (``pipelines.render_lab``); ``fallback``
    (as floats) where that photo does not measure."""
    from kgvision.measure.pile import measure_pile
    x = np.asarray(x_mm, float)
    h = np.asarray(h_mm, float)
    s = mm_per_px
    xs = np.arange(x.min() - 40, x.max() + 40, s)
    hh = np.interp(xs, x, h, left=0.0, right=0.0)
    H = int((hh.max() + 30) / s)
    band = int(10 / s)
    rows = np.arange(H)[:, None]
    img = np.full((H + band, len(xs)), 205, np.uint8)
    img[:H][(H - 0.5 - rows) * s < hh[None, :]] = 55
    img[H:] = 70
    m = measure_pile(img, polarity=-1)
    if not m:
        return float(fallback[0]), float(fallback[1])
    return float(m.angle_left_deg), float(m.angle_right_deg)


def _on_pile(pos, c: PileConfig) -> np.ndarray:
    """Bodies on the plate or in the funnel (not those fallen off a fixed base)."""
    return pos[:, 2] > -0.5 * c.catch_depth_mm / 1000.0


def _ke_per_stalk(b, c: PileConfig) -> float:
    """Mean kinetic energy (translation + rotation, 1/2 m v^2 + 1/2 omega.L) per stalk on the
    pile or in the funnel; stalks fallen off a fixed base bounce on the catch floor unseen."""
    sc = b.scene
    on = _on_pile(sc.positions, c)
    if not on.any():
        return 0.0
    ke = 0.5 * sc.masses[on] * np.sum(sc.velocities[on] ** 2, axis=1) \
        + 0.5 * np.sum(sc.angular_velocities[on] * sc.angular_momenta[on], axis=1)
    return float(np.sum(ke) / on.sum())


def _cfg(c) -> dict:
    d = asdict(c)
    d["mix"] = [list(m) for m in c.mix]
    return d
