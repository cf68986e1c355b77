"""A synthetic lab made by the DEM: the virtual bench tests rendered as lab media.

``write_dem_lab(out_dir, tests, quick, params, seed)`` runs ``kgsim.experiments`` with known
parameters (default: the paper's calibrated set), turns each simulated trial into a motion or a
silhouette, renders it through ``kgvision.synth`` (bounce frames, slope video, throw frames, pile
photo) and writes ``runs.csv``, the media and ``truth.csv`` (the contract's columns) with the
DEM's own values, so ``kg measure`` on the folder can be checked against the model that made it.

Truth is the DEM's record of each trial: bounce ``H0_mm, H1_mm, e`` (centroid heights above the
centroid at first contact, first contact taken as the lab takes it: where the fall and rebound
parabolas of the exact centroid meet, ``kgsim.experiments.bounce.lab_analysis``), slope ``angle_deg, mu`` at the onset of sliding, pile the angles the
kgvision pile code measures on the exact silhouette (the silhouette has no "true" angle other
than that fit), throw ``distance_mm`` where the stalk's centroid path crosses the landing level
and its launch speed and angle at the outlet.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.synth import (BounceMotion, BounceRun, Motion, PileRun, RollMotion, RollRun,
                            SlopeMotion, SlopeRun, StalkShape, ThrowCamera, ThrowRun, write_lab)
from kgvision.synth._lab import RUNS_COLUMNS, TRUTH_COLUMNS

ALL_TESTS = ("bounce", "slope", "pile", "throw", "roll")
# rolling-onset videos per surface of the quick lab (kgsim.experiments.roll: one free stalk
# across the tilting plate, on steel and on stalk rails). On steel the DEM's onset scatters
# 0.005-0.03 deg from one placement to the next, far below the vision's 0.06; on the rails
# 0.48 deg (how the stalk's lobes come to rest on the rails' spheres) against 13.2 deg per unit
# of stalk-stalk rolling friction: twelve trials bring the mean's sd to 0.011 of it
# (pipelines.campaign.plan.pinning_report; a tilt costs the lab a few seconds)
QUICK_ROLL_TRIALS = {"steel": 3, "stalk": 12}
# truth.csv columns beyond the contract's (the observables of docs/lab_format.md, "Observables
# beyond the paper's"): the DEM's values seen by its ideal camera
BOUNCE_TRUTH_EXTRAS = ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2")
# bounce trials per condition of the quick lab. A stalk's rebound depends on its tilt and, on
# the stalk row, on where it lands (0.9 mm off the crest changes H1 by tens of mm): one drop per
# surface cannot pin a restitution, so the quick lab films several (docs/virtual_tests.md)
QUICK_BOUNCE_TRIALS = {"steel": 12, "stalk": 40}
QUICK_SLOPE_TRIALS = 3      # slope videos of the quick lab (placement by hand varies)
# piles of the quick lab, each photographed from every side and its funnel filmed. One pile's
# angle scatters ~2.6 deg from pile to pile in the quick DEM against ~39 deg per unit of
# stalk-stalk rolling friction (pipelines/data/sensitivity_dem_quick.csv): a one-pile lab leaves
# that parameter's sd at 0.042 at any number of virtual trials, six piles bring the
# identifiability plan's floor to ~0.03 (pipelines.campaign.plan.trials_to_pin, docs/campaign.md)
QUICK_PILE_TRIALS = 6
TILT_RANGE_DEG = 35.0       # in-plane release tilts drawn in +/- this (pipelines.lab_bench)


def _conditions(quick: bool):
    bounce = ([("steel", 350.0), ("stalk", 350.0)] if quick else
              [(s, h) for s in ("steel", "stalk") for h in (300.0, 350.0, 400.0)])
    slope = ["transverse"] if quick else ["transverse", "longitudinal", "oblique"]
    throw = [500.0] if quick else [400.0, 500.0, 600.0, 700.0]
    return bounce, slope, throw


def dem_runs(tests=ALL_TESTS, quick: bool = True, params=None, seed: int = 0,
             repeats: int = 1, cache_dir=None, bounce_trials: int | None = None):
    """Simulate the trials; returns ``(runs, truths, records)``: ``kgvision.synth`` run specs
    carrying the DEM motions and silhouettes, the DEM's values per run_id, and the simulation
    records (failures included).

    ``bounce_trials``: bounce drops per condition and repeat (default ``QUICK_BOUNCE_TRIALS``
    when quick, else 1). The lab's own random draws (each drop's release tilt in the camera's
    plane, uniform in +/- 35 deg, and on the stalk row its miss of the aimed-at crest,
    N(0, ``BounceConfig.aim_sd``) diameters: the protocol of ``kgsim.experiments.bounce``) come
    from one generator seeded ``[seed, 99]`` and are passed to the DEM explicitly, so no
    simulation seed of a calibration can replay them."""
    from kgsim import experiments as X
    from kgsim.experiments.bounce import BounceConfig

    params = params or X.Params()
    bounce_c, slope_c, throw_c = _conditions(quick)

    def n_bounce(surf):
        if bounce_trials is not None:
            return int(bounce_trials)
        return int(QUICK_BOUNCE_TRIALS[surf]) if quick else 1

    ns = QUICK_SLOPE_TRIALS if quick else 1
    runs, truths, recs = [], {}, []
    rng = np.random.default_rng([seed, 99])
    for k in range(repeats):
        s = seed * 1000 + k
        if "bounce" in tests:
            for surf, h, j, nb in [(sf, hh, j, n_bounce(sf)) for sf, hh in bounce_c
                                   for j in range(n_bounce(sf))]:
                rid = f"dem_bounce_{surf}_{h:g}_{k * nb + j + 1}"
                # axis in the camera's plane (x-z), random tilt: what the side view draws
                tilt = float(rng.uniform(-TILT_RANGE_DEG, TILT_RANGE_DEG))
                base = BounceConfig(H0_mm=h, surface=surf, orientation=(tilt, 0.0))
                off = float(rng.normal(0.0, base.aim_sd)) if surf == "stalk" else None
                cfg = dataclasses.replace(base, drop_offset=off)
                rec = X.run_bounce(cfg, params, seed=s, run_id=rid)
                recs.append(rec)
                if not rec:
                    continue
                pv = rec.provenance
                motion = bounce_motion_of(rec)
                shape = StalkShape(24.0, pv["diameter_mm"])
                runs.append(BounceRun(run_id=rid, surface=surf, release_height_mm=h,
                                      shape=shape, motion=motion, media="avi"))
                # the extras as the DEM's ideal camera sees them (pipelines.campaign.observables)
                from pipelines.campaign.observables import bounce_extras
                ex = bounce_extras(rec)
                truths[rid] = {"H0_mm": rec.H0_mm, "H1_mm": rec.H1_mm, "e": rec.e} | {
                    k: ex[k] for k in BOUNCE_TRUTH_EXTRAS}
        if "slope" in tests:
            for o, j in [(o, j) for o in slope_c for j in range(ns)]:
                rid = f"dem_slope_{o}_{k * ns + j + 1}"
                # the placement by hand (kgsim.experiments.slope) drawn from a seed of the lab's
                # own, not one a calibration's runs (seeds campaign.seed + r) could take
                s_lab = int(np.random.SeedSequence([seed, k, j, 99]).generate_state(1)[0])
                # slide far enough for the video to show it (the lab's camera sees ~40 mm)
                cfg = dataclasses.replace(X.config_for("slope", {"orientation": o}, quick, params),
                                          stop_slide_mm=40.0)
                rec = X.run_slope(cfg, params, seed=s_lab, run_id=rid)
                recs.append(rec)
                if not rec:
                    continue
                pv = rec.provenance
                t = np.asarray(rec.t_s)
                slide = np.clip(np.asarray(pv["slip_mm"]), 0, None)
                # the instrument's view: before the onset the pair has not moved
                slide = np.where(t < rec.t_onset_s, 0.0, slide)
                motion = SlopeMotion(t, np.asarray(rec.plate_angle_deg), slide,
                                     t_onset_s=rec.t_onset_s)
                runs.append(SlopeRun(run_id=rid, orientation=o, mu=rec.mu, video=True,
                                     motion=motion, shape=StalkShape(24.0, pv["diameter_mm"])))
                truths[rid] = {"angle_deg": rec.angle_deg, "mu": rec.mu}
        for surf, j, nr in [(sf, j, QUICK_ROLL_TRIALS[sf] if quick else 1)
                            for sf in ("steel", "stalk")
                            for j in range(QUICK_ROLL_TRIALS[sf] if quick else 1)
                            if "roll" in tests]:
            rid = f"dem_roll_{surf}_{k * nr + j + 1}"
            s_lab = int(np.random.SeedSequence([seed, k, j, 97 if surf == "steel" else 96])
                        .generate_state(1)[0])
            # roll on for the camera: a quarter turn after the onset shows it in many frames
            cfg = dataclasses.replace(X.config_for("roll", {"surface": surf}, quick, params),
                                      stop_roll_deg=90.0, stop_travel_mm=30.0)
            rec = X.run_roll(cfg, params, seed=s_lab, run_id=rid)
            recs.append(rec)
            if not rec:         # it slid or never rolled: no onset (dem_params.json lists it)
                continue
            pv = rec.provenance
            motion = RollMotion(np.asarray(rec.t_s), np.asarray(rec.plate_angle_deg),
                                np.clip(np.asarray(pv["travel_mm"]), 0, None),
                                np.asarray(pv["turn_deg"]), t_onset_s=rec.t_onset_s)
            runs.append(RollRun(run_id=rid, surface=surf, motion=motion,
                                diameter_mm=float(pv["diameter_mm"])))
            truths[rid] = {"roll_onset_deg": rec.roll_onset_deg}
        npile = QUICK_PILE_TRIALS if quick else 1
        for jp in range(npile if "pile" in tests else 0):
            rid = f"dem_pile_{k * npile + jp + 1}"
            # the first pile on the lab's historical seed; the others on seeds of the lab's
            # own (as the slope's placements), not ones a calibration's runs could take
            s_p = s if jp == 0 else int(np.random.SeedSequence([seed, k, jp, 98])
                                        .generate_state(1)[0])
            rec = X.simulate("pile", {}, params, seed=s_p, quick=quick, run_id=rid,
                             cache_dir=cache_dir)
            recs.append(rec)
            if rec:
                # one photo per view the simulation took (a photographer walking round the
                # pile; the first is the front view): more photos of one pile, no more runs
                for j, prof in enumerate(DemPileProfile.views_of(rec)):
                    rid_j = rid if j == 0 else f"{rid}_view{j + 1}"
                    # pile_id (an extra runs.csv column): these photos show one pile, so the
                    # lab summary counts one pile, not one per photo (pipelines.campaign.lab)
                    cam = _dem_pile_camera(prof)
                    # the photo's scale (mm values of the shape) and, with the front view, the
                    # video of the funnel's outlet (written by write_dem_lab)
                    extra = {"pile_id": rid, "mm_per_px": cam.mm_per_px}
                    if j == 0 and len((rec.provenance or {}).get("funnel_out_fraction", ())):
                        extra["funnel_media"] = f"pile/{rid}_funnel.avi"
                    runs.append(PileRun(run_id=rid_j, profile=prof, camera=cam, extra=extra))
                    from kgvision.measure.extras import PILE_SHAPE, pile_shape
                    shape = pile_shape(prof.x_mm, prof.h_mm, 1.0, cam.mm_per_px)[0]
                    truths[rid_j] = {"angle_left_deg": prof.angle_left_deg,
                                     "angle_right_deg": prof.angle_right_deg,
                                     "angle_deg": 0.5 * (prof.angle_left_deg
                                                         + prof.angle_right_deg)} | {
                        k: shape[k] for k in PILE_SHAPE}
                    if "funnel_media" in extra:
                        truths[rid_j]["funnel_empty_s"] = float(
                            rec.provenance.get("funnel_empty_s", math.nan))
        if "throw" in tests:
            for rpm in throw_c:
                rec = X.simulate("throw", {"rpm": rpm}, params, seed=s, quick=quick,
                                 run_id=f"dem_throw_{rpm:g}_{k + 1}")
                recs.append(rec)
                if not rec:
                    continue
                pv = rec.provenance
                cam = ThrowCamera(drop_mm=pv["drop_mm"])
                # one lab run per thrown stalk (the lab films one stalk per trial)
                for j, tr in enumerate(pv["dense_tracks"]):
                    rid = f"dem_throw_{rpm:g}_{k + 1}_{j + 1}"
                    t, x, y, a = (np.asarray(v) for v in tr)
                    if x.max() > (cam.width_px - cam.outlet_x_px - 20) * cam.mm_per_px:
                        continue                      # leaves the camera's view
                    motion = Motion(t, x, y, a)
                    runs.append(ThrowRun(run_id=rid, rpm=rpm, motion=motion, camera=cam,
                                         shape=StalkShape(24.0, 18.3), media="avi"))
                    truths[rid] = _throw_truth(t, x, y, pv["drop_mm"])
    return runs, truths, recs


@dataclass(frozen=True)
class DemPileProfile:
    """A DEM pile's front-view silhouette as a height profile (what ``render_pile`` draws):
    the top of the projected spheres per column, mm above the plate, and the angles that the
    kgvision pile code measures on exactly this silhouette (the truth of the photo)."""

    x_mm: np.ndarray
    h_mm: np.ndarray
    angle_left_deg: float
    angle_right_deg: float

    def height(self, x_mm):
        return np.interp(np.asarray(x_mm, float), self.x_mm, self.h_mm, left=0.0, right=0.0)

    def straight_span_mm(self):
        # the flanks' fitted band (15-85 % of the height), for protruding-stalk placement
        top = float(self.h_mm.max())
        i = int(np.argmax(self.h_mm))
        xl, hl = self.x_mm[: i + 1], self.h_mm[: i + 1]
        xr, hr = self.x_mm[i:][::-1], self.h_mm[i:][::-1]
        f = lambda xs, hs, q: float(np.interp(q * top, np.maximum.accumulate(hs), xs))
        return ((f(xl, hl, 0.15), f(xl, hl, 0.85)), (f(xr, hr, 0.85), f(xr, hr, 0.15)))

    @classmethod
    def views_of(cls, rec) -> list["DemPileProfile"]:
        """One profile per view of a simulated pile (``provenance["views"]``; the front view
        alone for a record without them)."""
        views = [v for v in (rec.provenance or {}).get("views", []) if "profile_x_mm" in v]
        if not views:
            return [cls.from_record(rec)]
        s = float(rec.provenance.get("mm_per_px", 0.5))
        out = [cls.from_profile(v["profile_x_mm"], v["profile_h_mm"], s,
                                v["angle_left_deg"], v["angle_right_deg"]) for v in views]
        return out

    @classmethod
    def from_record(cls, rec) -> "DemPileProfile":
        """From a simulated ``PileRecord``: its silhouette profile (mm) re-measured as a binary
        photo of the profile itself, so the truth is the angle of what is rendered."""
        return cls.from_profile(rec.profile_x, rec.profile_h,
                                float(rec.provenance.get("mm_per_px", 0.5)),
                                rec.angle_left_deg, rec.angle_right_deg)

    @classmethod
    def from_profile(cls, x, h, s, left_deg, right_deg) -> "DemPileProfile":
        """The profile ``(x, h)`` (mm) with the angles the lab's pile code measures on a photo
        of it at ``s`` mm/px (``kgsim.experiments.pile.silhouette_angles``); the given angles
        where that photo does not measure."""
        from kgsim.experiments.pile import silhouette_angles
        x = np.asarray(x, float)
        h = np.asarray(h, float)
        left, right = silhouette_angles(x, h, s, (left_deg, right_deg))
        return cls(x, h, left, right)


def _write_funnel_videos(out: Path, recs, seed: int) -> None:
    """For each simulated pile, the video of its funnel's outlet (``kgvision.synth._funnel``):
    the stalks leave at the DEM's exit times (its fraction below the outlet over time)."""
    from kgvision.synth._funnel import (FunnelCamera, exit_times, render_funnel_video,
                                        write_video)
    for r in recs:
        if not r or r.test != "pile":
            continue
        fo = np.asarray(r.provenance.get("funnel_out_fraction", ()), float).reshape(-1, 2)
        if not len(fo):
            continue
        rid = r.run_id
        ex = exit_times(fo[:, 0], fo[:, 1], int(r.provenance.get("n_stalks", 0)))
        cam = FunnelCamera()
        rng = np.random.default_rng([seed, zlib_crc(rid), 7])
        (out / "pile").mkdir(parents=True, exist_ok=True)
        write_video(out / "pile" / f"{rid}_funnel.avi", render_funnel_video(ex, cam, rng),
                    cam.fps)


def zlib_crc(text: str) -> int:
    import zlib
    return zlib.crc32(text.encode())


def _dem_pile_camera(prof: "DemPileProfile"):
    """A pile camera that frames the whole DEM silhouette (stalks roll out to +-200 mm, wider
    than the default frame, which would cut the toe off) and adds no protruding stalk ends of
    its own (the DEM's silhouette has its real ones)."""
    from kgvision.synth import PileCamera
    c = PileCamera()
    half = max(c.plate_halfwidth_mm, float(np.max(np.abs(prof.x_mm))) + 20.0)
    width = int(np.ceil(2 * (half + 15.0) / c.mm_per_px))
    return PileCamera(width_px=width, x_center_px=width / 2.0, plate_halfwidth_mm=half,
                      n_protruding=0)


def bounce_motion_of(rec) -> BounceMotion:
    """The motion a camera films of a simulated bounce (``BounceRecord`` with the centroid
    path in its provenance), padded with 30 ms at rest before the release: the camera runs
    before the drop."""
    pv = rec.provenance
    motion = BounceMotion(np.asarray(rec.t_s), np.asarray(pv["x_mm"]), np.asarray(pv["z_mm"]),
                          np.asarray(rec.orientation_deg), t_release_s=0.0,
                          t_contact_s=rec.t_contact_s, t_apex_s=rec.t_apex_s)
    return _pad_before(motion, 0.03)


def _pad_before(m: BounceMotion, pad_s: float) -> BounceMotion:
    tp = np.arange(0.0, pad_s, 1e-3)
    return BounceMotion(np.concatenate([tp, m.t_s + pad_s]),
                        np.concatenate([np.full(len(tp), m.x_mm[0]), m.x_mm]),
                        np.concatenate([np.full(len(tp), m.y_mm[0]), m.y_mm]),
                        np.concatenate([np.full(len(tp), m.angle_deg[0]), m.angle_deg]),
                        t_release_s=pad_s, t_contact_s=m.t_contact_s + pad_s,
                        t_apex_s=m.t_apex_s + pad_s)


def landing_crossing(x, y, drop_mm) -> float:
    """x (mm) where the path first crosses the landing level ``-drop_mm`` (linear between
    samples), NaN if it never does."""
    yy = y + drop_mm
    i = np.flatnonzero((yy[:-1] > 0) & (yy[1:] <= 0))
    if not len(i):
        return math.nan
    i = int(i[0])
    f = yy[i] / (yy[i] - yy[i + 1])
    return float(x[i] + f * (x[i + 1] - x[i]))


def _throw_truth(t, x, y, drop_mm) -> dict:
    """The centroid path's crossing of the landing level (linear between dense samples) and
    the velocity at the outlet (first samples, quadratic in time)."""
    d = landing_crossing(x, y, drop_mm)
    n = min(len(t), 8)
    vx = np.polyfit(t[:n] - t[0], x[:n], 2)[1] / 1000
    vy = np.polyfit(t[:n] - t[0], y[:n], 2)[1] / 1000
    return {"distance_mm": d, "launch_speed_mps": float(math.hypot(vx, vy)),
            "launch_angle_deg": float(math.degrees(math.atan2(vy, vx)))}


def write_dem_lab(out_dir, tests=ALL_TESTS, quick: bool = True, params=None, seed: int = 0,
                  repeats: int = 1, cache_dir=None,
                  bounce_trials: int | None = None) -> pd.DataFrame:
    """Simulate, render and write a lab folder; returns the truth table (DEM values).

    Parameters
    ----------
    out_dir : path
        Folder to write (``runs.csv``, ``<test>/`` media, ``truth.csv``).
    tests : iterable of {"bounce", "slope", "pile", "throw"}
    quick : bool
        Quick sizes (a few runs; seconds to a minute each) or the paper's conditions.
    params : kgsim.experiments.Params, dict, path or None
        Contact parameters (None: the paper's calibrated set); a path is a JSON file.
    seed : int
    bounce_trials : int or None
        Bounce drops per condition (default: ``QUICK_BOUNCE_TRIALS`` when quick, else 1 per
        repeat).
    """
    from kgsim.experiments import Params

    if params is None:
        params = Params()
    elif isinstance(params, (str, Path)):
        params = Params.from_file(params)
    elif isinstance(params, dict):
        params = Params.from_dict(params)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs, truths, recs = dem_runs(tuple(tests), quick, params, seed, repeats, cache_dir,
                                  bounce_trials)
    rows = []
    if runs:
        write_lab(out, runs, seed=seed)
        rows = pd.read_csv(out / "runs.csv", dtype=str, keep_default_na=False).to_dict("records")
    runs_df = pd.DataFrame(rows).fillna("")
    cols = [c for c in RUNS_COLUMNS if c in runs_df.columns] + \
        [c for c in runs_df.columns if c not in RUNS_COLUMNS]
    runs_df[cols].to_csv(out / "runs.csv", index=False)
    truth = pd.DataFrame([{"run_id": r, **v} for r, v in truths.items()])
    truth = truth[[c for c in TRUTH_COLUMNS if c in truth.columns]
                  + [c for c in truth.columns if c not in TRUTH_COLUMNS]]
    _write_funnel_videos(out, recs, seed)
    truth.to_csv(out / "truth.csv", index=False, float_format="%.6f")
    meta = {"params": params.to_dict(), "seed": seed, "quick": quick, "tests": list(tests),
            "bounce_protocol": {"tilt_deg": f"uniform(-{TILT_RANGE_DEG:g}, {TILT_RANGE_DEG:g})",
                                "stalk_row_drop_offset": "N(0, BounceConfig.aim_sd) diameters",
                                "trials": [{"run_id": r.run_id,
                                            "tilt_deg": r.provenance["config"]["orientation"][0],
                                            "drop_offset": r.provenance.get("drop_offset")}
                                           for r in recs if r and r.test == "bounce"]},
            "failures": [str(r) for r in recs if not r]}
    import json
    (out / "dem_params.json").write_text(json.dumps(meta, indent=2))
    return truth
