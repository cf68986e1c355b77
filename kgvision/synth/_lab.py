"""Run specifications, the lab-folder writer and the default campaign.

A run spec says what one trial is (conditions, and either a given motion/silhouette or the
physical values the default generator turns into one); ``write_lab`` renders every spec into
a lab folder that follows docs/lab_format.md: ``runs.csv``, media, ``truth.csv``. Every
random choice (camera placement, nuisances, texture) comes from a generator seeded by
``(seed, run_id)``, so a run renders the same whatever else is in the list.
"""
from __future__ import annotations

import math
import os
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from ._bounce import BounceCamera, render_bounce
from ._motion import (Motion, PileProfile, SlopeMotion, StalkShape, bounce_motion,
                      bounce_truth, slope_motion, speed_for_range, throw_motion, throw_truth)
from ._pile import PileCamera, render_pile
from ._roll import RollCamera, RollMotion, render_roll_video, roll_motion
from ._slope import SlopeCamera, render_slope_photo, render_slope_video
from ._throw import ThrowCamera, render_throw_frames, render_throw_photo

RUNS_COLUMNS = ("run_id", "test", "media", "surface", "fps", "grid_mm", "release_height_mm",
                "angle_deg", "orientation", "rpm", "mm_per_px", "outlet_x_px", "outlet_y_px",
                "floor_y_px")
TRUTH_COLUMNS = ("run_id", "H0_mm", "H1_mm", "e", "angle_left_deg", "angle_right_deg",
                 "angle_deg", "distance_mm", "launch_speed_mps", "launch_angle_deg", "mu",
                 "roll_onset_deg")
# media kinds: a video container (codec), a frame folder (image extension) or one image
VIDEO_KINDS = {"avi": ("MJPG", ".avi"), "mp4": ("mp4v", ".mp4")}
FRAME_KINDS = {"png": ".png", "jpg": ".jpg"}


@dataclass(frozen=True)
class BounceRun:
    """A bounce trial. ``motion`` given (e.g. from the DEM) is rendered as it is; otherwise
    the default generator drops the stalk from ``H0_mm`` (centroid fall to first contact;
    default: the nominal height) with restitution ``e``."""

    run_id: str
    surface: str = "steel"
    release_height_mm: float = 350.0
    e: float = 0.53
    H0_mm: float | None = None
    shape: StalkShape = StalkShape()
    motion: Motion | None = None
    camera: BounceCamera | None = None       # None: placed at random from the run's seed
    media: str = "avi"                        # avi | mp4 | png | jpg (frame folder)
    fps_in_runs: bool | None = None           # None: only for frame folders (the contract)
    extra: dict = field(default_factory=dict)
    fps: float | None = None                  # override the random camera's frame rate
    width_px: int | None = None               # and its frame width (centred as before)

    test = "bounce"


@dataclass(frozen=True)
class PileRun:
    run_id: str
    angle_left_deg: float = 26.22
    angle_right_deg: float = 26.22
    profile: PileProfile | None = None       # given silhouette, or one from the two angles
    camera: PileCamera | None = None
    extra: dict = field(default_factory=dict)

    test = "pile"


@dataclass(frozen=True)
class ThrowRun:
    """A throw trial: ``motion`` given (points in lab mm, origin at the outlet) or a launch
    reaching ``distance_mm`` at ``launch_angle_deg`` with quadratic drag ``drag_per_m``."""

    run_id: str
    rpm: float = 400.0
    distance_mm: float = 603.24
    launch_angle_deg: float = 12.0
    drag_per_m: float = 0.04
    shape: StalkShape = StalkShape()
    motion: Motion | None = None
    camera: ThrowCamera | None = None
    media: str = "avi"                        # avi | mp4 | png | jpg (frames) | photo
    extra: dict = field(default_factory=dict)

    test = "throw"


@dataclass(frozen=True)
class SlopeRun:
    """A slope trial: ``video=False`` writes the instrument's reading in ``angle_deg`` (and a
    still photo as media), ``video=True`` a video of the tilting plate."""

    run_id: str
    orientation: str = "transverse"
    mu: float = 0.412
    video: bool = False
    shape: StalkShape = StalkShape()
    motion: SlopeMotion | None = None
    camera: SlopeCamera | None = None
    media: str = "avi"
    extra: dict = field(default_factory=dict)

    test = "slope"


@dataclass(frozen=True)
class RollRun:
    """A rolling-onset trial (docs/lab_format.md, test ``roll``): a video of the tilting plate
    with one marked stalk across it on ``surface`` (steel, or stalk rails). ``motion`` given
    (e.g. from the DEM) is rendered as it is, its truth its ``t_onset_s``'s plate angle;
    otherwise ``roll_motion(onset_deg)``."""

    run_id: str
    surface: str = "steel"
    onset_deg: float = 26.9
    diameter_mm: float = 18.3
    slides: bool = False
    motion: RollMotion | None = None
    camera: RollCamera | None = None
    media: str = "avi"
    extra: dict = field(default_factory=dict)

    test = "roll"


Run = BounceRun | PileRun | ThrowRun | SlopeRun | RollRun


def run_rng(seed: int, run_id: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), zlib.crc32(run_id.encode())])


# --------------------------------------------------------------------------- media writing

def _write_frames(path: Path, frames, kind: str, fps: float, quality: int = 90) -> str:
    """Stream frames to a video file or a frame folder; returns the media path written."""
    if kind in VIDEO_KINDS:
        codec, ext = VIDEO_KINDS[kind]
        fn = path.with_suffix(ext)
        fn.parent.mkdir(parents=True, exist_ok=True)
        writer = None
        for f in frames:
            if writer is None:
                writer = cv2.VideoWriter(str(fn), cv2.VideoWriter_fourcc(*codec), float(fps),
                                         (f.shape[1], f.shape[0]))
                if not writer.isOpened():
                    raise RuntimeError(f"OpenCV cannot write {codec} video {fn}")
            writer.write(f)
        writer.release()
        return fn
    if kind in FRAME_KINDS:
        path.mkdir(parents=True, exist_ok=True)
        ext = FRAME_KINDS[kind]
        params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ext == ".jpg" else []
        for i, f in enumerate(frames):
            # no zero padding: readers must sort naturally (frame_2 before frame_10)
            cv2.imwrite(str(path / f"frame_{i}{ext}"), f, params)
        return path
    raise ValueError(f"unknown media kind {kind!r}")


def _random_bounce_camera(rng, small: bool = False) -> BounceCamera:
    return BounceCamera(
        mm_per_px=float(rng.uniform(0.76, 0.84)),
        plate_row_px=float(rng.uniform(535, 555)),
        x_center_px=float(rng.uniform(170, 230)),
        grid_mm=10.0,
        grid_rotation_deg=float(rng.choice([-1, 1]) * rng.uniform(0, 3)),
        exposure_s=float(rng.uniform(1 / 4000, 1 / 1500)),
        frame_phase_s=float(rng.uniform(0, 1 / 400)),
        noise_sigma=float(rng.uniform(0.008, 0.016)),
        light_strength=float(rng.uniform(0.15, 0.35)),
    )


def _render_bounce(run: BounceRun, out: Path, rng):
    shape = run.shape
    cam = run.camera or _random_bounce_camera(rng)
    if run.fps is not None:
        cam = replace(cam, fps=float(run.fps))
    if run.width_px is not None:
        cam = replace(cam, width_px=int(run.width_px),
                      x_center_px=cam.x_center_px - (cam.width_px - run.width_px) / 2)
    if run.motion is not None:
        motion = run.motion
    else:
        H0 = run.H0_mm if run.H0_mm is not None else run.release_height_mm
        motion = bounce_motion(
            H0, run.e, shape, angle0_deg=float(rng.uniform(-30, 30)),
            spin0_dps=float(rng.normal(0, 40)), spin1_dps=float(rng.normal(0, 400)),
            vx1_mps=float(rng.normal(0, 0.08)), pre_s=float(rng.uniform(0.02, 0.05)),
            x0_mm=float(rng.normal(0, 15)))
    truth = bounce_truth(motion)
    if math.isfinite(motion.t_contact_s):
        # the observables beyond the paper's, of the exact motion seen by the ideal camera
        from kgvision.measure.extras import BOUNCE_EXTRAS, ideal_camera_extras
        y_c = float(np.interp(motion.t_contact_s, motion.t_s, motion.y_mm))
        ex = ideal_camera_extras(motion.t_s, motion.y_mm - y_c, motion.x_mm, motion.angle_deg)
        truth |= {k: ex[k] for k in BOUNCE_EXTRAS}
    rel = Path("bounce") / run.run_id
    frames = render_bounce(motion, shape, cam, run.surface, rng,
                           jpeg=run.media == "jpg" or run.media == "png")
    media = _write_frames(out / rel, frames, run.media, cam.fps)
    give_fps = run.fps_in_runs if run.fps_in_runs is not None else run.media in FRAME_KINDS
    row = {"surface": run.surface, "fps": cam.fps if give_fps else "",
           "grid_mm": cam.grid_mm, "release_height_mm": run.release_height_mm}
    return media, row, truth


def _render_pile(run: PileRun, out: Path, rng):
    profile = run.profile or PileProfile(
        angle_left_deg=run.angle_left_deg, angle_right_deg=run.angle_right_deg,
        height_mm=float(rng.uniform(68, 80)), top_radius_mm=float(rng.uniform(20, 40)),
        toe_mm=float(rng.uniform(8, 16)), x_apex_mm=float(rng.normal(0, 8)),
        seed=int(rng.integers(1 << 30)))
    cam = run.camera
    if cam is None:
        # frame the pile: its foot (height > 2 mm) spans 75-85 % of the plate, the plate
        # 85-92 % of the photo width, as a photographer would
        xs = np.linspace(-1000, 1000, 20001)
        foot = xs[profile.height(xs) > 2.0]
        half = max(abs(foot[0]), abs(foot[-1]))
        plate_half = half / rng.uniform(0.75, 0.85)
        width = 900
        mpp = 2 * plate_half / (width * rng.uniform(0.85, 0.92))
        cam = PileCamera(width_px=width, mm_per_px=float(mpp),
                         plate_halfwidth_mm=float(plate_half),
                         x_center_px=float(width / 2 + rng.normal(0, 5)),
                         light_strength=float(rng.uniform(0.2, 0.4)),
                         n_protruding=int(rng.integers(3, 7)),
                         plate_row_px=float(rng.uniform(370, 390)))
    img = render_pile(profile, cam, rng)
    fn = out / "pile" / f"{run.run_id}.jpg"
    fn.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(fn), img, [cv2.IMWRITE_JPEG_QUALITY, 92])
    truth = {"angle_left_deg": profile.angle_left_deg, "angle_right_deg": profile.angle_right_deg,
             "angle_deg": 0.5 * (profile.angle_left_deg + profile.angle_right_deg)}
    # the photo states its scale (runs.csv mm_per_px): the shape's truth is the exact
    # profile's, read at the photo's pixel columns (kgvision.measure.extras.pile_shape)
    from kgvision.measure.extras import PILE_SHAPE, pile_shape
    xs = (np.arange(cam.width_px) - cam.x_center_px) * cam.mm_per_px
    hs = profile.height(xs)
    on = hs > 0
    shape = pile_shape(xs[on], hs[on], 1.0, cam.mm_per_px)[0]
    truth |= {k: shape[k] for k in PILE_SHAPE}
    return fn, {"mm_per_px": cam.mm_per_px}, truth


def _render_throw(run: ThrowRun, out: Path, rng):
    cam = run.camera or ThrowCamera(outlet_y_px=float(rng.uniform(160, 180)),
                                    outlet_x_px=float(rng.uniform(55, 70)),
                                    light_strength=float(rng.uniform(0.2, 0.4)))
    if run.motion is not None:
        motion = run.motion
    else:
        v = speed_for_range(run.distance_mm, run.launch_angle_deg, cam.drop_mm, run.drag_per_m)
        motion = throw_motion(v, run.launch_angle_deg, drag_per_m=run.drag_per_m,
                              floor_mm=-cam.drop_mm, spin_dps=float(rng.normal(0, 900)),
                              angle0_deg=float(rng.uniform(0, 180)))
    truth = throw_truth(motion, -cam.drop_mm)
    rel = Path("throw") / run.run_id
    row = {"rpm": run.rpm, "mm_per_px": cam.mm_per_px, "outlet_x_px": cam.outlet_x_px,
           "outlet_y_px": cam.outlet_y_px, "floor_y_px": cam.floor_y_px}
    if run.media == "photo":
        fn = (out / rel).with_suffix(".jpg")
        fn.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(fn), render_throw_photo(motion, run.shape, cam, rng),
                    [cv2.IMWRITE_JPEG_QUALITY, 92])
        row["fps"] = ""
        # a photo has no frame times: only the distance is knowable from it
        truth = {"distance_mm": truth["distance_mm"]}
        return fn, row, truth
    t0 = float(rng.uniform(0, 1 / cam.fps))
    frames = render_throw_frames(motion, run.shape, cam, rng,
                                 jpeg=run.media in FRAME_KINDS, t0_s=t0)
    media = _write_frames(out / rel, frames, run.media, cam.fps)
    row["fps"] = cam.fps
    return media, row, truth


def _render_slope(run: SlopeRun, out: Path, rng):
    cam = run.camera or SlopeCamera(hinge_x_px=float(rng.uniform(430, 450)),
                                    hinge_y_px=float(rng.uniform(262, 278)),
                                    light_strength=float(rng.uniform(0.2, 0.4)))
    angle = math.degrees(math.atan(run.mu))
    truth = {"angle_deg": angle, "mu": run.mu}
    rel = Path("slope") / run.run_id
    if not run.video:
        fn = (out / rel).with_suffix(".jpg")
        fn.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(fn), render_slope_photo(angle, run.shape, run.orientation, cam, rng))
        # the digital instrument reads to 0.01 deg
        return fn, {"orientation": run.orientation, "angle_deg": round(angle, 2)}, truth
    motion = run.motion or slope_motion(run.mu, rate_dps=float(rng.uniform(1.8, 2.2)),
                                        pre_s=float(rng.uniform(0.3, 0.7)))
    if run.motion is not None:
        # a given motion's truth is its own onset: the generator's exact time, or else the
        # last sample before the pair moves
        if math.isfinite(motion.t_onset_s):
            a_on = float(np.interp(motion.t_onset_s, motion.t_s, motion.plate_angle_deg))
        else:
            i = int(np.argmax(np.asarray(motion.slide_mm) > 0))
            a_on = float(motion.plate_angle_deg[max(i - 1, 0)])
        truth = {"angle_deg": a_on, "mu": float(math.tan(math.radians(a_on)))}
    frames = render_slope_video(motion, run.shape, run.orientation, cam, rng)
    media = _write_frames(out / rel, frames, run.media, cam.fps)
    return media, {"orientation": run.orientation, "angle_deg": "",
                   "fps": cam.fps if run.media in FRAME_KINDS else ""}, truth


def _render_roll(run: RollRun, out: Path, rng):
    cam = run.camera or RollCamera(hinge_x_px=float(rng.uniform(680, 700)),
                                   hinge_y_px=float(rng.uniform(375, 390)),
                                   light_strength=float(rng.uniform(0.2, 0.4)))
    motion = run.motion or roll_motion(run.onset_deg, rate_dps=float(rng.uniform(1.8, 2.2)),
                                       start_deg=max(run.onset_deg - 6.0, 0.0),
                                       pre_s=float(rng.uniform(0.3, 0.6)),
                                       diameter_mm=run.diameter_mm, slides=run.slides)
    # a stalk that slides has no rolling onset: its truth is blank (the run must fail)
    truth = {"roll_onset_deg": math.nan if run.slides else
             float(np.interp(motion.t_onset_s, motion.t_s, motion.plate_angle_deg))}
    frames = render_roll_video(motion, run.surface, run.diameter_mm, cam, rng)
    media = _write_frames(out / "roll" / run.run_id, frames, run.media, cam.fps)
    return media, {"surface": run.surface,
                   "fps": cam.fps if run.media in FRAME_KINDS else ""}, truth


_RENDERERS = {"bounce": _render_bounce, "pile": _render_pile, "throw": _render_throw,
              "slope": _render_slope, "roll": _render_roll}


def render_run(run: Run, out_dir, seed: int):
    """Render one run into ``out_dir``; returns (runs.csv row, truth row)."""
    out = Path(out_dir)
    rng = run_rng(seed, run.run_id)
    media, row, truth = _RENDERERS[run.test](run, out, rng)
    full = {"run_id": run.run_id, "test": run.test,
            "media": Path(os.path.relpath(media, out)).as_posix()}
    full.update(row)
    full.update(run.extra)
    return full, {"run_id": run.run_id, **truth}


def write_lab(out_dir, runs: list, seed: int = 0, progress: bool = False) -> pd.DataFrame:
    """Render ``runs`` into the lab folder ``out_dir``: ``runs.csv``, media under
    ``<test>/``, ``truth.csv``. Returns the truth table."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        raise ValueError("run_id values must be unique")
    it = runs
    if progress:
        from tqdm import tqdm
        it = tqdm(runs, desc="synth", unit="run")
    rows, truths = [], []
    for run in it:
        row, truth = render_run(run, out, seed)
        rows.append(row)
        truths.append(truth)
    runs_df = pd.DataFrame(rows)
    cols = [c for c in RUNS_COLUMNS if c in runs_df.columns] + \
        [c for c in runs_df.columns if c not in RUNS_COLUMNS]
    runs_df = runs_df[cols]
    runs_df.to_csv(out / "runs.csv", index=False)
    truth_df = pd.DataFrame(truths)
    truth_df = truth_df[[c for c in TRUTH_COLUMNS if c in truth_df.columns]
                        + [c for c in truth_df.columns if c not in TRUTH_COLUMNS]]
    truth_df.to_csv(out / "truth.csv", index=False, float_format="%.6f")
    return truth_df


# -------------------------------------------------------------------------- the campaign

# the paper's bench values (pipelines/data/paper_tables.json, Tables 3-4, 9; Sec. slope)
PAPER_BOUNCE_E = {"steel": {300: 0.529, 350: 0.534, 400: 0.531},
                  "stalk": {300: 0.459, 350: 0.468, 400: 0.462}}
PAPER_SLOPE_DEG = {"transverse": 22.42, "longitudinal": 22.38, "oblique": 22.41}
PAPER_PILE_DEG = 26.22
PAPER_THROW_MM = {400: 603.24, 500: 664.7, 600: 1324.21, 700: 1381.75}
# diameter classes and their count ratio 2:5:1 (paper, stalk geometry)
_DIAM_CLASSES = ((14, 17), (17, 20), (20, 23))
_DIAM_P = np.array([2, 5, 1]) / 8


def random_shape(rng) -> StalkShape:
    lo, hi = _DIAM_CLASSES[rng.choice(3, p=_DIAM_P)]
    return StalkShape(24.0, float(np.clip(rng.uniform(lo, hi), 15, 21)))


def default_campaign(tests=("bounce", "pile", "throw", "slope"), runs_per_condition: int = 3,
                     seed: int = 0, small: bool = False) -> list:
    """Run specs for the paper's conditions, with trial-to-trial scatter of the true values
    of the order the paper reports. ``small`` gives the few-runs set of ``sample_media``
    (compressed videos, a throw frame folder and photo, one slope video)."""
    rng = np.random.default_rng([int(seed), 7])
    runs = []
    K = runs_per_condition
    if "bounce" in tests:
        conds = ([("steel", 300), ("steel", 400), ("stalk", 350)] if small else
                 [(s, h) for s in ("steel", "stalk") for h in (300, 350, 400)])
        for s, h in conds:
            for k in range(1 if small else K):
                runs.append(BounceRun(
                    run_id=f"bounce_{s}_{h}_{k + 1}", surface=s, release_height_mm=h,
                    H0_mm=float(h + rng.normal(0, 3)),
                    e=float(PAPER_BOUNCE_E[s][h] + rng.normal(0, 0.012)),
                    shape=random_shape(rng), media="mp4" if small else "avi",
                    fps=300.0 if small else None, width_px=320 if small else None))
    if "slope" in tests:
        for o, a in PAPER_SLOPE_DEG.items():
            for k in range(1 if small else K):
                ang = a + rng.normal(0, 0.4)
                video = (k == 0 and o == "transverse") if small else (k % 3 == 0)
                runs.append(SlopeRun(
                    run_id=f"slope_{o}_{k + 1}", orientation=o,
                    mu=float(math.tan(math.radians(ang))), video=video, shape=random_shape(rng),
                    media="mp4" if small else "avi"))
    if "pile" in tests:
        for k in range(2 if small else K):
            runs.append(PileRun(run_id=f"pile_{k + 1}",
                                angle_left_deg=float(PAPER_PILE_DEG + rng.normal(0, 1.0)),
                                angle_right_deg=float(PAPER_PILE_DEG + rng.normal(0, 1.0))))
    if "throw" in tests:
        kinds_small = {400: "jpg", 500: "mp4", 600: "photo", 700: "mp4"}
        for rpm, d in PAPER_THROW_MM.items():
            for k in range(1 if small else K):
                media = kinds_small[rpm] if small else ("photo" if k % 3 == 1 else "avi")
                runs.append(ThrowRun(
                    run_id=f"throw_{rpm}_{k + 1}", rpm=rpm,
                    distance_mm=float(d * (1 + rng.normal(0, 0.03))),
                    launch_angle_deg=float(rng.uniform(6, 18)), shape=random_shape(rng),
                    media=media))
    return runs
