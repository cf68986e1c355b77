"""Funnel: the time the stacking test's funnel takes to empty, from a video of its outlet.

The camera films the space just below the funnel's outlet (the first ~20 mm of the stream),
from before the gate opens until the stream has stopped. Every pixel that differs from the
empty view (the median of the first frames, before the gate opens) is stream; its
count per frame, the stream's silhouette area, is proportional to the mass in view, and
stalks cross the view at nearly one speed (they leave the outlet from near rest), so the
area's running integral is proportional to the mass that has left the funnel. The funnel's
emptying time ``funnel_empty_s`` is the time from the first frame that shows the stream
(area over 2 % of its peak) to the frame where the integral reaches 95 % of its total, less
half a stalk's dwell in the view (``funnel_time``): the DEM's definition (the time until 95 %
of the stalks have left the funnel, ``kgsim.experiments.pile``) seen by a camera. Its
uncertainty: the two frames' timing (each uniform over one frame interval, 1/(fps sqrt 12))
and the dwell correction's, in quadrature.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from kgvision.errors import MeasurementFailure

START_FRACTION = 0.02
EMPTY_FRACTION = 0.95


def stream_area(frames, n_ref: int = 5, top_frac: float = 0.15):
    """``(area, top)``: pixels per frame that differ from the empty view (the median of the
    first ``n_ref`` frames, before the gate opens; grey difference
    over 5 noise sigmas, at least 20 levels), in the whole view and in its top rows
    (``top_frac`` of the height: just below the outlet)."""
    gray = [f if f.ndim == 2 else cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames]
    if len(gray) < 2 * n_ref + 3:
        raise ValueError(f"{len(gray)} frames: too few for a funnel video "
                         f"(at least {2 * n_ref + 3})")
    stack = np.asarray(gray, np.float32)
    ref = np.median(stack[:n_ref], axis=0)         # before the gate opens: nothing flows
    noise = 1.4826 * float(np.median(np.abs(stack[0] - ref)))
    thr = max(20.0, 5.0 * noise)
    on = np.abs(stack - ref[None]) > thr
    k = max(1, int(round(top_frac * on.shape[1])))
    return (on.reshape(len(stack), -1).sum(axis=1).astype(float),
            on[:, :k].reshape(len(stack), -1).sum(axis=1).astype(float))


def funnel_time(area: np.ndarray, fps: float, run_id: str = "", top=None):
    """``(funnel_empty_s, u, details)`` from the stream's area per frame (and in the view's
    top rows, ``top``), or a ``MeasurementFailure`` naming what the video shows instead.

    The area's running integral lags the stalks' exits by half a stalk's dwell in the view
    (each stalk adds area for one dwell after its exit). What the video shows of the dwell
    is the time the last stalk's tail takes from the top rows to the bottom of the view
    (``top`` given); for a stalk falling from near rest through a view two to three stalk
    lengths tall that is 0.4-0.5 of its dwell (free fall, ``y = v0 t + g t^2 / 2``), so it is
    taken off the 95 % point as the lag, with all of it over sqrt(3) as the correction's
    uncertainty (a uniform spread over +-the correction: the ratio depends on the view's
    height and the exit speed, which the video does not give); docs/vision.md gives the error measured on
    synthetic videos of known exit times."""
    a = np.asarray(area, float)
    if not (math.isfinite(fps) and fps > 0):
        return MeasurementFailure(f"funnel video: frame rate {fps!r} is not a positive number",
                                  run_id)
    peak = float(a.max()) if len(a) else 0.0
    if peak <= 0:
        return MeasurementFailure("funnel video: no stream seen (no frame differs from the "
                                  "empty view)", run_id)
    on = np.flatnonzero(a > START_FRACTION * peak)
    i0 = int(on[0])
    if i0 == 0:
        return MeasurementFailure("funnel video: the stream is already flowing in the first "
                                  "frame (start the recording before the gate opens)", run_id)
    if a[-3:].max() > START_FRACTION * peak:
        return MeasurementFailure("funnel video: the stream still flows in the last frames "
                                  "(the recording ends before the funnel is empty)", run_id)
    c = np.cumsum(a)
    i95 = int(np.searchsorted(c, EMPTY_FRACTION * c[-1]))
    dwell_s = 0.0
    if top is not None:
        tp = np.asarray(top, float)
        seen = np.flatnonzero(tp > 0)
        last_any = int(np.flatnonzero(a > 0)[-1])
        if len(seen):
            dwell_s = max(last_any - int(seen[-1]), 0) / fps
    t = (i95 - i0) / fps - dwell_s
    if not t > 0:
        return MeasurementFailure(f"funnel video: emptying time {t:g} s is not positive", run_id)
    u = math.hypot(math.sqrt(2.0 / 12.0) / fps, dwell_s / math.sqrt(3.0))
    return t, u, {"frame_start": i0, "frame_95": i95, "fps": fps, "dwell_s": dwell_s}


def measure_funnel(frames, fps: float, run_id: str = ""):
    """``funnel_time`` of a video's frames (an iterable of grey or BGR arrays)."""
    frames = list(frames)
    try:
        area, top = stream_area(frames)
    except ValueError as exc:
        return MeasurementFailure(f"funnel video: {exc}", run_id)
    return funnel_time(area, fps, run_id, top)
