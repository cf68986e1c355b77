"""Slope: static friction from the inclination at the onset of sliding, mu = tan(angle)
(paper Eq. 1).

From a video of the tilting plate: per frame, binarize (illumination field from the first
frame), fit robust lines to the plate's lower and upper edges (column-wise sub-pixel edge
points, Theil-Sen + inlier least squares; the stalk on the plate is an outlier of the upper
edge), and locate the stalk as the foreground above the plate's upper edge.  The plate rotates
about its hinge, found as the least-squares intersection of the plate lines of all frames; the
stalk's position along the plate is measured from it.  The onset of sliding is where the
displacement along the plate starts: a power law d = A (t - t0)^p (p in [1.5, 3.5]: p = 2 for
a finite initial acceleration, 3 when it grows from zero, kinetic = static friction) fitted to
the first part of the slide gives t0 off the frame grid; the plate angle is interpolated there.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import optimize

from kgvision.errors import MeasurementFailure
from kgvision.measure._common import flatten_illumination, robust_line
from kgvision.records import SlopeRecord


def slope_from_angle(angle_deg: float, angle_u_deg: float = 0.05, run_id: str = "",
                     conditions=None, provenance=None) -> SlopeRecord:
    """mu = tan(angle) (paper Eq. 1) from the instrument's reading; u from the instrument."""
    a = math.radians(angle_deg)
    mu = math.tan(a)
    mu_u = math.radians(angle_u_deg) / math.cos(a) ** 2
    return SlopeRecord(run_id=run_id, conditions=dict(conditions or {}),
                       provenance=dict(provenance or {}) | {"method": "instrument"},
                       angle_deg=float(angle_deg), angle_deg_u=angle_u_deg, mu=mu, mu_u=mu_u)


class PlateTracker:
    """Per-frame plate lines and stalk centroid."""

    def __init__(self, first_frame: np.ndarray):
        rel, noise = flatten_illumination(first_frame)
        g = first_frame.astype(np.float32)
        self.field = g / (rel + 1.0)
        lo, hi = np.percentile(rel, [1, 99])
        self.polarity = 1 if hi > -lo else -1
        c = rel * self.polarity
        c8 = np.clip(c / max(float(c.max()), 1e-6) * 255, 0, 255).astype(np.uint8)
        t, _ = cv2.threshold(c8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        # well below Otsu's split (plate vs wall): a stalk of lower contrast stays whole
        self.thr = max(0.4 * t / 255 * float(c.max()), 5 * noise)
        # a bench or floor under the plate spans the whole width: cut it off (the plate,
        # shorter than the view, never does)
        frac = (c > self.thr).mean(axis=1)
        h = len(frac)
        full = np.flatnonzero(frac > 0.97)
        full = full[full > h // 3]
        self.cut = h
        if len(full):
            r = int(full[-1])
            while r - 1 > h // 3 and frac[r - 1] > 0.97:
                r -= 1
            self.cut = max(r - 1, 0)

    def contrast(self, frame):
        return (frame.astype(np.float32) / self.field - 1.0) * self.polarity

    def measure(self, frame: np.ndarray):
        c = self.contrast(frame)
        mask = (c > self.thr).astype(np.uint8)
        mask[self.cut:] = 0
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, lab, st, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n < 2:
            return None
        k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
        obj = lab == k
        cols = np.flatnonzero(obj.any(axis=0))
        x0, x1 = cols[0], cols[-1]
        span = x1 - x0
        sel = cols[(cols > x0 + 0.08 * span) & (cols < x1 - 0.08 * span)]
        if len(sel) < 20:
            return None
        sub = obj[:, sel]
        h = obj.shape[0]
        top = sub.argmax(axis=0)
        bot = h - 1 - sub[::-1].argmax(axis=0)
        # sub-pixel crossings of the threshold between the outside pixel and the edge pixel
        def sp(rows, step):
            out = np.clip(rows - step, 0, h - 1)
            ci, co = c[rows, sel], c[out, sel]
            fr = np.where(ci > co, (ci - self.thr) / np.maximum(ci - co, 1e-6), 0.0)
            return rows - step * np.clip(fr, 0, 1)
        yt, yb = sp(top, 1), sp(bot, -1)
        xs = sel.astype(float)
        ab, bb, _, inb = robust_line(xs, yb)
        at, bt, _, int_ = robust_line(xs, yt)
        # the stalk: foreground clearly above the plate's upper edge line
        yy, xx = np.nonzero(obj)
        above = yy < (at + bt * xx) - 2.5
        stalk = None
        if above.sum() >= 8:
            stalk = (float(xx[above].mean()), float(yy[above].mean()), int(above.sum()))
        return dict(bottom=(ab, bb), top=(at, bt), stalk=stalk, x_span=(int(x0), int(x1)))


def _pivot(lines):
    """Pivot of a plate rotating rigidly: its surface line n.x = d keeps a constant distance h
    from the pivot P, so n_i.P + h = d_i for every frame: linear least squares in (P, h)."""
    rows, d = [], []
    for a, b in lines:
        k = 1.0 / math.hypot(1.0, b)
        rows.append([-b * k, k, 1.0])
        d.append(a * k)
    p, *_ = np.linalg.lstsq(np.array(rows), np.array(d), rcond=None)
    return p[:2]


def plate_angle_series(per, fps: float, run_id: str = ""):
    """Times (s), the plate's angle (deg, rising positive; NaN where the plate was not
    found), the found-frames mask and the sign that made the angle rising-positive, from
    ``PlateTracker.measure`` results (None where not found); a failure when fewer than 5
    frames show the plate."""
    n = len(per)
    ok = np.array([p is not None for p in per])
    if ok.sum() < 5:
        return MeasurementFailure("tilting plate not found in the frames", run_id)
    t = np.arange(n) / fps
    # the upper edge is the sliding surface; its angle (y down: rising to the right = -slope)
    ang = np.full(n, np.nan)
    for i, p in enumerate(per):
        if p is not None:
            ang[i] = math.degrees(math.atan(-p["bottom"][1]))
    sign = 1.0 if np.nanmedian(ang[-max(n // 4, 1):]) >= 0 else -1.0
    return t, ang * sign, ok, sign


def measure_slope_video(frames, fps: float, run_id: str = "", conditions=None,
                        provenance=None, threshold_px: float = 2.0
                        ) -> SlopeRecord | MeasurementFailure:
    """Plate angle per frame and the angle at the onset of sliding from a tilting-plate video."""
    tracker = None
    per = []
    for f in frames:
        if tracker is None:
            tracker = PlateTracker(f)
        per.append(tracker.measure(f))
    if tracker is None:
        return MeasurementFailure("video has no frames", run_id)
    series = plate_angle_series(per, fps, run_id)
    if isinstance(series, MeasurementFailure):
        return series
    t, ang, ok, sign = series
    n = len(per)
    has = np.array([p is not None and p["stalk"] is not None for p in per])
    if has.sum() < 5:
        return MeasurementFailure("no stalk found on the plate", run_id)
    lines = [p["top"] for p in per if p is not None]
    angs = ang[ok]
    if np.nanmax(angs) - np.nanmin(angs) > 2.0:
        hinge = _pivot(lines)
    else:
        hinge = None
    pos = np.full(n, np.nan)
    first_ok = int(np.flatnonzero(ok)[0])
    for i, p in enumerate(per):
        if p is None or p["stalk"] is None:
            continue
        a, b = p["top"]
        u = np.array([1.0, b]) / math.hypot(1.0, b)
        if hinge is None:
            ref = np.array([per[first_ok]["x_span"][0], 0.0])
        else:
            ref = hinge
        pos[i] = (np.array(p["stalk"][:2]) - ref) @ u
    first = np.flatnonzero(np.isfinite(pos))
    i0 = first[0]
    base = np.nanmedian(pos[first[:5]])
    noise = np.nanstd(pos[first[:10]]) if len(first) >= 10 else 0.2
    disp = np.abs(pos - base)
    thr = max(threshold_px, 5 * noise)
    moved = np.flatnonzero(np.nan_to_num(disp, nan=0.0) > thr)
    if len(moved) == 0:
        return MeasurementFailure(f"stalk never slides (moves at most {np.nanmax(disp):.1f} px "
                                  "along the plate)", run_id)
    im = int(moved[0])
    if im - i0 < 3:
        return MeasurementFailure("stalk is already sliding in the first frames", run_id)
    # start of the slide: the along-plate acceleration g (sin th - mu_k cos th) is, over a short
    # window, alpha + beta (t - t0) with alpha, beta >= 0 (alpha = 0 when mu_k = mu_s), so
    # d = alpha tau^2 / 2 + beta tau^3 / 6 with tau = max(t - t0, 0)
    # the stalk's measured position creeps slowly with the plate angle (pixel sampling of its
    # outline), so the displacement is taken from a local baseline c0 fitted with the slide
    lo = max(i0, im - 20)
    pre = [i for i in range(lo, max(im - 2, lo + 1)) if np.isfinite(pos[i])]
    base_loc = float(np.median(pos[pre])) if pre else base
    direction = 1.0 if pos[im] - base_loc >= 0 else -1.0
    sdisp = (pos - base_loc) * direction
    win = [i for i in range(lo, min(n, im + 40))
           if np.isfinite(sdisp[i]) and sdisp[i] < 20 * thr]
    tw, dw = t[win], sdisp[win]

    def model(q, tt):
        al, be, t0_, c0 = q
        tau = np.clip(tt - t0_, 0, None)
        return c0 + 0.5 * al * tau ** 2 + be * tau ** 3 / 6.0

    t_guess = t[im] - 2.0 / fps
    a_guess = 2 * thr / (2.0 / fps) ** 2
    best = None
    for tg in (t_guess, t[im] - 5.0 / fps, t[im] - 0.5 / fps):
        tg = min(max(tg, t[i0]), t[im])
        sol_ = optimize.least_squares(
            lambda q: model(q, tw) - dw, [a_guess, 0.0, tg, 0.0],
            bounds=([0, 0, t[i0], -thr], [np.inf, np.inf, t[im], thr]),
            x_scale=[a_guess, a_guess * fps, 1.0 / fps, thr])
        if best is None or sol_.cost < best.cost:
            best = sol_
    sol = best
    t0 = float(sol.x[2])
    try:
        covq = np.linalg.inv(sol.jac.T @ sol.jac) * max(float(sol.fun @ sol.fun) /
                                                         max(len(tw) - 4, 1), noise ** 2)
        t0_u = math.sqrt(max(covq[2, 2], 0.0))
    except np.linalg.LinAlgError:
        t0_u = 1.0 / fps
    if not math.isfinite(t0_u) or t0_u > 5.0 / fps:
        t0_u = 5.0 / fps    # degenerate covariance (a bound active): a conservative frame count
    t0_u = max(t0_u, 0.1 / fps)
    # plate angle at t0: local linear fit of angle vs time (the plate tilts smoothly)
    near = np.flatnonzero(ok & (np.abs(t - t0) <= 10.0 / fps))
    if len(near) < 3:
        return MeasurementFailure("plate not seen around the onset of sliding", run_id)
    cf = np.polyfit(t[near], ang[near], 1)
    angle = float(np.polyval(cf, t0))
    rate = cf[0]
    res = ang[near] - np.polyval(cf, t[near])
    u_fit = float(np.std(res, ddof=1) / math.sqrt(len(near))) if len(near) > 2 else 0.0
    angle_u = math.hypot(abs(rate) * t0_u, u_fit)
    a = math.radians(angle)
    mu = math.tan(a)
    mu_u = math.radians(angle_u) / math.cos(a) ** 2
    flags = []
    if not (t[i0] < t0 < t[im]):
        flags.append("onset_fit_at_bound")
    return SlopeRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {
            "method": "video", "hinge_px": None if hinge is None else tuple(map(float, hinge)),
            "onset_accel": (float(sol.x[0]), float(sol.x[1])), "slide_px": disp,
            "fit_window": (int(win[0]), int(win[-1])), "frame_moved": im,
            "lines": [None if p is None else p["bottom"] for p in per],
            "stalk_px": [None if p is None or p["stalk"] is None else p["stalk"][:2]
                         for p in per]},
        angle_deg=angle, angle_deg_u=angle_u, mu=mu, mu_u=mu_u, t_onset_s=t0,
        t_s=t, plate_angle_deg=ang)
