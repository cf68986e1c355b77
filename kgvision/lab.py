"""Measure a whole lab folder: every run of runs.csv, one record or one failure each.

``measure_lab(lab_dir)`` is the entry point of ``kg measure`` and of the accuracy benchmark.
I/O goes through ``kgvision.io``; the measurements are the pure functions of
``kgvision.measure``. ``truth.csv`` is never opened here.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision import io as kio
from kgvision import measure as M
from kgvision.errors import MeasurementFailure
from kgvision.measure.extras import with_bounce_extras, with_pile_extras
from kgvision.records import RECORD_TYPES, TRUTH_COLUMNS

# conditions that group trials in the paper's tables (the order of
# pipelines.compare.CONDITION_COLUMNS: the condition keys of both are the same strings)
GROUP_BY = {"bounce": ("surface", "release_height_mm"), "slope": ("orientation",),
            "pile": (), "throw": ("rpm",), "roll": ("surface",)}

# a runs.csv column named like a measured value is the operator's instrument reading (slope
# angle_deg read off the plate's protractor): it is kept, renamed, next to the measured value
INSTRUMENT_SUFFIX = "_instrument"
_MEASURED = {q for cols in TRUTH_COLUMNS.values() for q in cols} | \
    {q + "_u" for cols in TRUTH_COLUMNS.values() for q in cols}


def run_conditions(run: kio.Run) -> dict:
    """The run's runs.csv conditions as records carry them: a column that has a measured
    value's name (``angle_deg`` of a slope run) becomes ``<name>_instrument``, so a table has
    one column per name and the measured value keeps its name."""
    return {(k + INSTRUMENT_SUFFIX if k in _MEASURED else k): v
            for k, v in run.conditions().items()}


def condition_key(keys, values) -> str:
    """``surface=steel;release_height_mm=350``: the format of
    ``pipelines.compare.condition_key`` and of the campaign's lab summary; ``all`` if none."""
    return ";".join(f"{k}={_fmt(v)}" for k, v in zip(keys, values)) or "all"


@dataclass
class MeasureResult:
    records: list = field(default_factory=list)
    failures: list = field(default_factory=list)
    details: dict = field(default_factory=dict)     # run_id -> what the overlay draws
    runs: list = field(default_factory=list)

    def table(self) -> pd.DataFrame:
        """One row per measured run (record.to_row()), plus failed runs with their reason."""
        rows = [r.to_row() for r in self.records]
        for f in self.failures:
            run = next((r for r in self.runs if r.run_id == f.run_id), None)
            row = {"run_id": f.run_id, "test": run.test if run else "", "source": "lab"}
            if run:
                row.update(run_conditions(run))
            row["flags"] = "failed"
            row["failure"] = f.message
            rows.append(row)
        df = pd.DataFrame(rows)
        if not df.empty and self.runs:
            order = {r.run_id: i for i, r in enumerate(self.runs)}
            df = df.sort_values("run_id", key=lambda s: s.map(order)).reset_index(drop=True)
            # columns: ids, the manifest's conditions, measured values with uncertainties
            cond = []
            for r in self.runs:
                cond += [k for k in run_conditions(r) if k not in cond]
            vals = []
            for test in ("bounce", "slope", "pile", "throw", "roll"):
                for q in TRUTH_COLUMNS[test]:
                    vals += [c for c in (q, q + "_u") if c not in vals]
            head = list(dict.fromkeys(["run_id", "test", "source"] + cond + vals))
            cols = [c for c in head if c in df.columns]
            tail = [c for c in df.columns if c not in cols and c not in ("flags", "failure")]
            df = df[cols + tail + [c for c in ("flags", "failure") if c in df.columns]]
        return df

    def trajectories(self) -> pd.DataFrame:
        """Long format: run_id, test, point, t_s, x_mm, y_mm, height_mm, orientation_deg,
        plate_angle_deg (what applies to the test; NaN elsewhere)."""
        parts = []
        for r in self.records:
            d = {}
            if r.test == "bounce" and r.t_s is not None:
                d = {"t_s": r.t_s, "height_mm": r.height_mm, "orientation_deg": r.orientation_deg}
                if r.x_mm is not None:
                    d["x_mm"] = r.x_mm
            elif r.test == "throw" and r.x_mm is not None:
                d = {"x_mm": r.x_mm, "y_mm": r.y_mm}
                if r.t_s is not None:
                    d["t_s"] = r.t_s
            elif r.test in ("slope", "roll") and r.t_s is not None:
                d = {"t_s": r.t_s, "plate_angle_deg": r.plate_angle_deg}
            elif r.test == "pile" and r.profile_x is not None:
                d = {"x_px": r.profile_x, "height_px": r.profile_h}
            if not d:
                continue
            n = len(next(iter(d.values())))
            df = pd.DataFrame(d)
            df.insert(0, "point", np.arange(n))
            df.insert(0, "test", r.test)
            df.insert(0, "run_id", r.run_id)
            parts.append(df)
        cols = ["run_id", "test", "point", "t_s", "x_mm", "y_mm", "height_mm",
                "orientation_deg", "plate_angle_deg", "x_px", "height_px"]
        if not parts:
            return pd.DataFrame(columns=cols)
        out = pd.concat(parts, ignore_index=True)
        return out[[c for c in cols if c in out.columns]]

    def summary(self) -> pd.DataFrame:
        """Mean, standard deviation and n of each measured value per test and condition."""
        tab = pd.DataFrame([r.to_row() for r in self.records])
        rows = []
        if tab.empty:
            return pd.DataFrame(columns=["test", "condition", "quantity", "mean", "std", "n"])
        for test, sub in tab.groupby("test", sort=False):
            keys = [k for k in GROUP_BY[test] if k in sub.columns]
            groups = sub.groupby(keys, sort=True, dropna=False) if keys else [((), sub)]
            for key, g in groups:
                key = key if isinstance(key, tuple) else (key,)
                cond = condition_key(keys, key)
                for q in TRUTH_COLUMNS[test] + RECORD_TYPES[test].extras_:
                    if q not in g.columns:
                        continue
                    v = pd.to_numeric(g[q], errors="coerce").dropna()
                    if v.empty:
                        continue
                    rows.append({"test": test, "condition": cond, "quantity": q,
                                 "mean": float(v.mean()),
                                 "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan,
                                 "n": int(len(v))})
        return pd.DataFrame(rows)


def _fmt(v):
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def _fps(run: kio.Run, info: kio.MediaInfo) -> float:
    """The frame rate: runs.csv's ``fps``, else the video container's (NaN if neither)."""
    fps = run.num("fps")
    return fps if math.isfinite(fps) else info.fps


def _bounce(run: kio.Run, info: kio.MediaInfo, details: dict):
    fps = _fps(run, info)
    if not math.isfinite(fps):
        return MeasurementFailure("no frame rate: fps blank and the video container has none "
                                  "(runs.csv column 'fps')", run.run_id)
    samples, idx = kio.sample_frames(run.media, n=15, return_index=True)
    bg = M.background_model(samples)
    # a stalk held or lying still for most of the recording would sit in a median background:
    # sample again where the scene moves (a long recording's active part)
    a, b = M.motion_window(samples, bg.threshold)
    # only the fall and the first rebound: afterwards the stalk stays near the plate (small
    # bounces, then at rest) and would dominate a median there. Their duration is physics:
    # sqrt(2 H / g) down, at most 2 e sqrt(2 H / g) up and down again (e < 0.8).
    h_nom = run.num("release_height_mm")
    h_nom = h_nom if math.isfinite(h_nom) and h_nom > 0 else 500.0
    span = int(math.ceil(2.6 * math.sqrt(2 * h_nom / 9810.0) * fps)) + 10
    stop = min(int(idx[b]) + 1, int(idx[a]) + span)
    if (a > 0 or stop < int(idx[-1]) + 1) and stop - idx[a] > 20:
        samples, idx = kio.sample_frames(run.media, n=21, start=int(idx[a]), stop=stop,
                                         return_index=True)
        bg = M.background_model(samples)
    # the scale: mm_per_px, a scale bar, or the coordinate paper behind the object (from
    # the background); none: gravity at the frame rate gives it (kgvision.measure.scale)
    sc = M.resolve_scale(run.num, bg.image)
    if sc is not None and not sc:
        return MeasurementFailure(f"pixel scale: {sc.message}", run.run_id)
    s_known = sc.mm_per_px if sc is not None else math.nan
    track = M.track_objects(kio.iter_frames(run.media), bg, fps, s_known)
    # an object that stays near one place in most samples is in the median: track again
    # against the background without it (kgvision.measure.bounce.clean_background)
    bg2 = M.clean_background(samples, idx, track, bg)
    if bg2 is not None:
        bg = bg2
        track = M.track_objects(kio.iter_frames(run.media), bg, fps, s_known)
    details["background"] = bg.image
    details["track"] = track.arrays()
    details["rejected"] = track.rejected
    prov = {"media": str(run.media), "fps": fps}
    if sc is not None and sc.grid is not None:
        prov |= {"grid_pitch_px": sc.grid.pitch_px, "grid_rotation_deg": sc.grid.rotation_deg}
        # the paper read as a ruler down the object's column: the rows are rectified to the
        # grid's pitch before the fit, so lens distortion and a pitched camera do not bend
        # the parabolas (kgvision.measure.scale.row_ruler)
        tx, ty, _ang, tf, _tb = track.arrays()
        ruler = M.row_ruler(bg.image, float(np.nanmedian(tx[tf])) if tf.any() else math.nan,
                            sc.grid.pitch_px)
        if ruler is not None:
            track = dataclasses.replace(track, y=list(ruler.rectify(ty)))
            details["ruler"] = ruler
            prov |= {"grid_ruler_rows": ruler.rows}
    rec = M.analyse_run(track, fps, sc, run.run_id, run_conditions(run), prov)
    ruler = details.get("ruler")
    if rec and ruler is not None:
        # the events' rows back in the image's rows (the overlay draws them there)
        pv = rec.provenance
        rec = rec.replace(provenance=pv | {
            k: float(ruler.unrectify(pv[k])) for k in ("y_contact_px", "y_release_px",
                                                       "y_apex_px") if k in pv})
    # tilt, horizontal rebound speed, second bounce (kgvision.measure.extras)
    return with_bounce_extras(rec)


def _pile(run, info, details):
    img = kio.read_image(run.media, gray=False)
    details["image"] = img
    rec = M.measure_pile(img, run.run_id, run_conditions(run), {"media": str(run.media)})
    # the shape beyond the angles (mm where runs.csv gives the photo's mm_per_px), and the
    # funnel's emptying time where a video of its outlet is given (funnel_media)
    funnel, why = _funnel(run)
    rec = with_pile_extras(rec, run.num("mm_per_px"), funnel=funnel)
    if rec and why:
        rec = rec.replace(flags=rec.flags + ("funnel_not_measured",),
                          provenance=rec.provenance | {"extras_reasons": dict(
                              rec.provenance.get("extras_reasons") or {}) | {"funnel_empty_s": why}})
    return rec


def _funnel(run: kio.Run):
    """``((seconds, u), "")`` from the pile run's funnel video, ``(None, reason)`` where it
    does not measure, ``(None, "")`` without one."""
    fm = str(run.values.get("funnel_media", "") or "")
    if not fm:
        return None, ""
    path = run.media.parent.joinpath(Path(*[".."] * (len(Path(run.values["media"]).parts) - 1)),
                                     fm).resolve()
    fps = run.num("funnel_fps")
    if not math.isfinite(fps):
        _msg, info = kio.probe_media(path)
        fps = info.fps if info is not None else math.nan
    res = M.measure_funnel(kio.iter_frames(path), fps, run.run_id)
    if not res:
        return None, f"{fm}: {res.message}"
    return (res[0], res[1]), ""


def _throw(run, info, details):
    s = run.num("mm_per_px")
    outlet = (run.num("outlet_x_px"), run.num("outlet_y_px"))
    floor = run.num("floor_y_px")
    prov = {"media": str(run.media)}
    if info.kind == "image":
        img = kio.read_image(run.media, gray=False)
        details["image"] = img
        pts = M.detect_in_photo(img)
        return M.measure_throw(pts, s, outlet, floor, None, run.run_id, run_conditions(run), prov)
    fps = run.num("fps")
    if not math.isfinite(fps):
        fps = info.fps
    if not math.isfinite(fps):
        return MeasurementFailure("no frame rate for the throw frames (runs.csv column 'fps')",
                                  run.run_id)
    samples = kio.sample_frames(run.media, n=31)
    # the throw detector was tuned with 6 x 1.48 sigma (an earlier MAD factor counted twice)
    bg = M.background_model(samples, k_sigma=8.9, min_threshold=15.0)
    details["image"] = bg.image
    dets = M.detect_in_frames(kio.iter_frames(run.media), bg.image, bg.threshold)
    tr, details["rejected"] = M.choose_path(dets, fps, s, bg.image.shape[:2])
    return M.measure_throw(tr[:, 1:], s, outlet, floor, tr[:, 0] / fps, run.run_id,
                           run_conditions(run), prov | {"fps": fps})


def _slope(run, info, details):
    ang = run.num("angle_deg")
    if math.isfinite(ang):
        return M.slope_from_angle(ang, run_id=run.run_id, conditions=run_conditions(run),
                                  provenance={"media": str(run.media)})
    fps = _fps(run, info)
    if not math.isfinite(fps):
        return MeasurementFailure("no frame rate for the tilting-plate video "
                                  "(runs.csv column 'fps')", run.run_id)
    rec = M.measure_slope_video(kio.iter_frames(run.media), fps, run.run_id, run_conditions(run),
                                {"media": str(run.media), "fps": fps})
    k = int(round(rec.t_onset_s * fps)) if rec else 0
    frames = list(kio.iter_frames(run.media, gray=False, start=k, stop=k + 1))
    details["image"] = frames[0] if frames else kio.read_image(run.media, gray=False)
    return rec


def _roll(run, info, details):
    fps = _fps(run, info)
    if not math.isfinite(fps):
        return MeasurementFailure("no frame rate for the tilting-plate video "
                                  "(runs.csv column 'fps')", run.run_id)
    rec = M.measure_roll_video(kio.iter_frames(run.media), fps, run.run_id,
                               run_conditions(run), {"media": str(run.media), "fps": fps})
    k = int(round(rec.t_onset_s * fps)) if rec else 0
    frames = list(kio.iter_frames(run.media, gray=False, start=k, stop=k + 1))
    details["image"] = frames[0] if frames else None
    return rec


_MEASURE = {"bounce": _bounce, "pile": _pile, "throw": _throw, "slope": _slope, "roll": _roll}


def measure_run(run: kio.Run, keep_details: bool = False):
    """Measure one run; returns (record or MeasurementFailure, details for the overlay)."""
    details: dict = {}
    try:
        info = kio.media_info(run.media)
        rec = _MEASURE[run.test](run, info, details)
    except kio.MediaError as exc:      # a frame that fails to decode part-way: this run only
        rec = MeasurementFailure(f"media cannot be read: {exc}", run.run_id)
    except (ValueError, np.linalg.LinAlgError) as exc:   # a degenerate fit: this run only
        rec = MeasurementFailure(f"measurement failed: {exc}", run.run_id)
    # a value physics rules out is a failure with its reason, never a measurement
    rec = M.gate(rec)
    if not rec and rec.run_id is None:
        rec = MeasurementFailure(rec.message, run.run_id, rec.details)
    return rec, (details if keep_details else {})


def measure_lab(lab_dir: str | os.PathLike, progress: bool = False,
                keep_details: bool = False, on_run=None, workers: int = 1,
                pool=None) -> MeasureResult:
    """Measure every run of a lab folder (runs.csv + media, docs/lab_format.md).

    Raises UserError (listing every problem) if the folder does not pass ``check_lab``.
    A run that cannot be measured is in ``.failures`` with its reason; the others are still
    measured. ``on_run(run, record_or_failure, details)`` is called after each run (the CLI
    draws overlays there, so details need not be kept for all runs).

    ``workers`` > 1 measures that many runs at once in worker processes (each run is measured
    alone, so the records are the same, in the same order); ``on_run`` then runs in the
    worker, and must be picklable (a module-level function, or a ``functools.partial`` of
    one). ``keep_details`` measures in this process (the details hold frames). ``pool``: a
    ``concurrent.futures`` process pool of ``workers`` processes to measure in instead of
    one started here (its caller's, kept open: ``kg demo`` hands the same processes on to
    its campaign).
    """
    runs = kio.read_manifest(Path(lab_dir))
    res = MeasureResult(runs=runs)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(runs), desc="measure", unit="run")
    if workers > 1 and len(runs) > 1 and not keep_details:
        recs = _measure_in_workers(runs, min(int(workers), len(runs)), on_run, bar, pool)
        for rec in recs:
            (res.records if rec else res.failures).append(rec)
    else:
        for run in runs:
            rec, det = measure_run(run, keep_details or on_run is not None)
            if rec:
                res.records.append(rec)
            else:
                res.failures.append(rec)
            if on_run is not None:
                on_run(run, rec, det)
            if keep_details:
                res.details[run.run_id] = det
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return res


def _measure_task(run: kio.Run, on_run):
    """Worker side of ``measure_lab(workers > 1)``: one run's record or failure (the details,
    frames, stay in the worker, where ``on_run`` gets them)."""
    rec, det = measure_run(run, on_run is not None)
    if on_run is not None:
        on_run(run, rec, det)
    return rec


def _measure_in_workers(runs: list, workers: int, on_run, bar, pool=None) -> list:
    """The records of ``runs`` in their order, measured ``workers`` at a time in "spawn"
    processes (safe beside the OpenCV and OpenMP threads of this one). The largest media
    go first, so a long video does not start last while the other workers idle."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    def size(run):
        try:
            m = Path(run.media)
            return sum(f.stat().st_size for f in m.rglob("*")) if m.is_dir() else \
                m.stat().st_size
        except OSError:
            return 0

    order = sorted(range(len(runs)), key=lambda i: -size(runs[i]))
    out: list = [None] * len(runs)
    own = pool is None
    if own:
        pool = ProcessPoolExecutor(max_workers=workers,
                                   mp_context=multiprocessing.get_context("spawn"))
    try:
        futs = {pool.submit(_measure_task, runs[i], on_run): i for i in order}
        for fut in as_completed(futs):
            out[futs[fut]] = fut.result()
            if bar is not None:
                bar.update(1)
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    return out


def _draw_overlay(out_dir: Path, run, rec, details) -> None:
    """``write_measurements``' overlay of one run (module level: it runs in the workers)."""
    from kgvision.overlay import write_overlay
    write_overlay(Path(out_dir) / "overlays" / f"{run.run_id}.png", run, rec, details)


def write_measurements(lab_dir: str | os.PathLike, out_dir: str | os.PathLike, *,
                       overlays: bool = True, progress: bool = False,
                       workers: int = 1, pool=None) -> MeasureResult:
    """Measure a lab folder (``measure_lab``; ``workers`` runs at once) and write what
    ``kg measure`` writes into ``out_dir`` (created): ``measurements.csv``,
    ``trajectories.csv``, ``summary.csv``, ``failures.csv`` and, with ``overlays``,
    ``overlays/<run_id>.png`` (what was detected, drawn on the media). Returns the result;
    its ``.failures`` are the runs that could not be measured. ``pool``: as
    ``measure_lab``'s."""
    import functools
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    draw = functools.partial(_draw_overlay, out) if overlays else None
    res = measure_lab(lab_dir, progress=progress, on_run=draw, workers=workers, pool=pool)
    res.table().to_csv(out / "measurements.csv", index=False)
    res.trajectories().to_csv(out / "trajectories.csv", index=False)
    res.summary().to_csv(out / "summary.csv", index=False)
    fails = pd.DataFrame([{"run_id": f.run_id, "message": f.message} for f in res.failures],
                         columns=["run_id", "message"])
    fails.to_csv(out / "failures.csv", index=False)
    return res


def print_measured(res: MeasureResult, out_dir) -> int:
    """Print how many runs were measured into ``out_dir`` and, on stderr, each failed run with
    its reason; returns ``kg measure``'s exit status (0 all measured, 1 some failed)."""
    import sys
    n = len(res.records) + len(res.failures)
    print(f"measured {len(res.records)} of {n} runs -> {out_dir}/measurements.csv")
    if res.failures:
        print(f"{len(res.failures)} run(s) could not be measured (see {out_dir}/failures.csv):",
              file=sys.stderr)
        for f in res.failures:
            print(f"  {f.run_id}: {f.message}", file=sys.stderr)
        return 1
    return 0
