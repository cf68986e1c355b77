"""Rolling onset: the plate angle at which one free stalk laid across the tilting plate starts
to roll (docs/lab_format.md, test ``roll``).

From a side video of the tilting plate, seen along the stalk's axis, with a dark radial line
drawn on the stalk's end face: per frame the plate's edge lines and the stalk above the upper
edge (``kgvision.measure.slope.PlateTracker``, the slope test's tracker), the stalk's centre
(centroid of its pixels above the plate line) and the mark's direction (centroid of the dark
pixels within 0.7 of the end face's radius, seen from the centre). The turn is the mark's
unwrapped angle less the plate's (a stalk at rest turns with the plate), from its median
over the first frames; the onset is where the turn first
passes ``threshold_deg`` (3 deg, the DEM's ``kgsim.experiments.roll.RollConfig``) and stays
past it, linearly interpolated between the two frames, and the plate angle (a local linear fit
of the per-frame angle in time) there. The DEM's onset has the same definition on its exact
turn.

A stalk that travels down the plate by more than its arc of ``threshold_deg`` and 2 px while
turning less than half of what rolling would turn it (turn = travel / R) slid: a failure with
that reason (its static friction gave way first). One that never turns nor moves is a failure
too. Uncertainty: the mark angle's noise (the first frames' sd) over the turn rate at the
crossing, and the interpolation's half frame, times the tilt rate, with the angle fit's.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from kgvision.errors import MeasurementFailure
from kgvision.records import RollRecord

from .slope import PlateTracker, _pivot, plate_angle_series

THRESHOLD_DEG = 3.0


def _mark_angle(frame_gray, tracker: PlateTracker, m: dict):
    """(turn angle of the mark in deg, centre x, y, radius px) or None."""
    at, bt = m["top"]
    c = tracker.contrast(frame_gray)
    obj = c > tracker.thr
    yy, xx = np.nonzero(obj)
    above = yy < (at + bt * xx) - 2.5
    if above.sum() < 30:
        return None
    # the end face is a pale pith in a rind ring (the pith may not stand out from the wall):
    # the stalk is the largest blob above the plate line with its holes filled; its centre
    # the filled blob's centroid (the cap cut off at the plate line moves with the stalk, so
    # it shifts the centre by the same amount in every frame until the stalk moves)
    h, w_ = frame_gray.shape[:2]
    mask = np.zeros((h, w_), np.uint8)
    mask[yy[above], xx[above]] = 1
    cnts, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cnts:
        return None
    cnt = max(cnts, key=cv2.contourArea)
    filled = np.zeros_like(mask)
    cv2.drawContours(filled, [cnt], -1, 1, thickness=-1)
    # the centre and radius: a least-squares circle (Kasa 1976, IEEE Trans. Instrum. Meas.
    # 25:8) through the blob's outline where it is clear of the plate line (a centroid would
    # move with the pixels the line's staircase cuts off as the plate turns)
    # the outline: the convex hull of the blob (the pith may fall below the threshold, and a
    # ring cut open at the plate line would give its inner edge to the outline too)
    pts = cv2.convexHull(cnt)[:, 0, :].astype(float)
    clear = pts[:, 1] < (at + bt * pts[:, 0]) - 6.0
    if clear.sum() < 8:
        return None
    px, py = pts[clear, 0], pts[clear, 1]
    A = np.column_stack([px, py, np.ones_like(px)])
    sol, *_ = np.linalg.lstsq(A, -(px ** 2 + py ** 2), rcond=None)
    cx, cy = -sol[0] / 2, -sol[1] / 2
    r2 = cx ** 2 + cy ** 2 - sol[2]
    if not r2 > 25:
        return None
    r_px = math.sqrt(r2)
    y0, y1 = max(int(cy - r_px), 0), min(int(cy + r_px) + 2, h)
    x0, x1 = max(int(cx - r_px), 0), min(int(cx + r_px) + 2, w_)
    ys, xs = (g.ravel() for g in np.mgrid[y0:y1, x0:x1])
    ratio = frame_gray[ys, xs].astype(np.float32) / tracker.field[ys, xs]
    inner = np.hypot(xs - cx, ys - cy) < 0.7 * r_px
    if inner.sum() < 10:
        return None
    med = float(np.median(ratio[inner]))
    # weights linear in the mark's coverage of a pixel (its darkness below the pith's), so
    # that the thin line's centroid does not jump with its sub-pixel position
    w = np.clip(0.6 * med - ratio, 0.0, None) * inner
    if w.sum() < 3:
        return None
    mx, my = float((xs * w).sum() / w.sum()), float((ys * w).sum() / w.sum())
    if math.hypot(mx - cx, my - cy) < 0.1 * r_px:
        return None
    return math.degrees(math.atan2(my - cy, mx - cx)), cx, cy, r_px


def measure_roll_video(frames, fps: float, run_id: str = "", conditions=None,
                       provenance=None, threshold_deg: float = THRESHOLD_DEG
                       ) -> RollRecord | MeasurementFailure:
    """Plate angle per frame and the angle at the onset of rolling from a tilting-plate video
    of a marked stalk (see the module docstring)."""
    tracker = None
    per, marks = [], []
    for f in frames:
        g = f if f.ndim == 2 else f.mean(axis=2).astype(np.float32)
        if tracker is None:
            tracker = PlateTracker(g)
        m = tracker.measure(g)
        per.append(m)
        marks.append(None if m is None else _mark_angle(g, tracker, m))
    if tracker is None:
        return MeasurementFailure("video has no frames", run_id)
    series = plate_angle_series(per, fps, run_id)
    if isinstance(series, MeasurementFailure):
        return series
    t, ang, ok, sign = series
    n = len(per)
    has = np.array([mk is not None for mk in marks])
    if has.sum() < 10:
        return MeasurementFailure("no marked stalk found on the plate (the end face's radial "
                                  "line is needed to see it turn)", run_id)
    phi = np.full(n, np.nan)
    phi[has] = np.degrees(np.unwrap(np.radians([mk[0] for mk in marks if mk is not None])))
    # the turn relative to the plate: a stalk at rest on it turns with it in the image. A
    # plate rising to the left (its line's raw angle negative: sign -1) turns it clockwise
    # on screen, the image angle's sense (y down); one rising to the right, the other way
    rel = phi + sign * ang
    first = np.flatnonzero(has & np.isfinite(rel))
    base = float(np.median(rel[first[:5]]))
    noise = float(np.std(rel[first[:10]], ddof=1)) if len(first) >= 10 else 1.0
    turn = rel - base
    # a running median of three frames: a frame whose mark the plate line's pixels disturb
    # (a spike of a few degrees) is not a turn; on a monotonic turn it changes nothing
    tm = turn.copy()
    fin = np.flatnonzero(np.isfinite(turn))
    if len(fin) >= 3:
        v = turn[fin]
        tm[fin[1:-1]] = np.median(np.stack([v[:-2], v[1:-1], v[2:]]), axis=0)
    turn = tm
    r_px = float(np.median([mk[3] for mk in marks if mk is not None]))
    # travel down the plate: the centre's position along the plate's top line from the hinge
    lines = [p["top"] for p in per if p is not None]
    angs = ang[ok]
    hinge = _pivot(lines) if np.nanmax(angs) - np.nanmin(angs) > 2.0 else None
    pos = np.full(n, np.nan)
    for i, (p, mk) in enumerate(zip(per, marks)):
        if p is None or mk is None:
            continue
        a, b = p["top"]
        u = np.array([1.0, b]) / math.hypot(1.0, b)
        ref = hinge if hinge is not None else np.array([per[first[0]]["x_span"][0], 0.0])
        pos[i] = (np.array(mk[1:3]) - ref) @ u
    pos0 = float(np.nanmedian(pos[first[:5]]))
    travel = np.abs(pos - pos0)
    thr_turn = max(threshold_deg, 5 * noise)
    thr_px = max(math.radians(threshold_deg) * r_px, 2.0)
    past = has & (np.abs(np.nan_to_num(turn)) > thr_turn)
    # past the threshold and staying past it (two more frames): not one noisy frame
    stay = past & np.concatenate([past[1:], [True]]) & np.concatenate([past[2:], [True, True]])
    moved = np.flatnonzero(np.nan_to_num(travel) > thr_px)
    i_turn = int(np.flatnonzero(stay)[0]) if stay.any() else n
    i_move = int(moved[0]) if len(moved) else n
    prov = dict(provenance or {}) | {"method": "video", "turn_deg": turn, "travel_px": travel,
                                     "radius_px": r_px, "mark_noise_deg": noise,
                                     "hinge_px": None if hinge is None else tuple(map(float, hinge))}
    if i_turn == n and i_move == n:
        return MeasurementFailure(f"the stalk never rolls (turns at most "
                                  f"{np.nanmax(np.abs(turn)):.1f} deg, moves at most "
                                  f"{np.nanmax(travel):.1f} px along the plate)", run_id, prov)
    last = int(np.flatnonzero(has)[-1])
    roll_px = math.radians(abs(turn[last])) * r_px
    if i_move < i_turn and roll_px < 0.5 * travel[last]:
        return MeasurementFailure(
            f"the stalk slides instead of rolling at {ang[i_move]:.2f} deg (it moves "
            f"{travel[last]:.1f} px down the plate and turns {abs(turn[last]):.1f} deg; rolling "
            f"would turn it {math.degrees(travel[last] / r_px):.0f} deg): its static friction "
            "gives way first", run_id, prov)
    i = i_turn
    if i == n:
        return MeasurementFailure("the stalk moves but its mark does not turn past "
                                  f"{thr_turn:.1f} deg", run_id, prov)
    prev = [j for j in range(i - 1, -1, -1) if has[j]]
    if not prev or i - first[0] < 3:
        return MeasurementFailure("the stalk is already rolling in the first frames", run_id, prov)
    j = prev[0]
    # the mark's noise over all the frames before the onset (the plate moves in them, and the
    # pixel grid's phase with it): its robust sd
    pre = turn[first[(first < j - 1)]]
    if len(pre) >= 5:
        noise = max(noise, float(1.4826 * np.median(np.abs(pre - np.median(pre)))))
        prov["mark_noise_deg"] = noise
    a0, a1 = abs(turn[j]), abs(turn[i])
    w = (thr_turn - a0) / (a1 - a0) if a1 > a0 else 1.0
    t_on = float(t[j] + w * (t[i] - t[j]))
    near = np.flatnonzero(ok & (np.abs(t - t_on) <= 10.0 / fps))
    if len(near) < 3:
        return MeasurementFailure("plate not seen around the onset of rolling", run_id, prov)
    cf = np.polyfit(t[near], ang[near], 1)
    angle = float(np.polyval(cf, t_on))
    rate = abs(float(cf[0]))
    res = ang[near] - np.polyval(cf, t[near])
    u_fit = float(np.std(res, ddof=1) / math.sqrt(len(near)))
    turn_rate = max((a1 - a0) / max(t[i] - t[j], 1e-9), 1e-9)
    u_t = math.hypot(noise / turn_rate, 0.5 * (t[i] - t[j]) / math.sqrt(3))
    return RollRecord(run_id=run_id, conditions=dict(conditions or {}), provenance=prov,
                      roll_onset_deg=angle, roll_onset_deg_u=math.hypot(rate * u_t, u_fit),
                      t_onset_s=t_on, t_s=t, plate_angle_deg=ang)
