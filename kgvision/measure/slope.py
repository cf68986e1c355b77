"""Slope: static friction from the inclination at the onset of sliding, mu = tan(angle)
(paper Eq. 1).

From a video of the tilting plate: per frame, binarize (illumination field from the first
frame), fit robust lines to the plate's lower and upper edges (column-wise sub-pixel edge
points, Theil-Sen + inlier least squares; the stalk on the plate is an outlier of the upper
edge), and locate the stalk as the foreground above the plate's upper edge.  The plate rotates
about its hinge, found as the least-squares intersection of the plate lines of all frames; the
stalk's position along the plate is measured from it.  The onset of sliding is where the
displacement along the plate starts (``onset_fit``): the instant the load exceeds the static
friction (the paper's sliding angle, Eq. 1), off the frame grid; the plate angle is
interpolated there.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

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


P_GRID = np.arange(2.0, 3.001, 0.125)


def _lin_fit(A, y, lo, hi):
    """Least squares of ``A q = y`` with each q within [lo, hi] (few columns: the bounds are
    met by dropping a column held at its bound and refitting, which is exact where at most one
    bound is active, as for the onset models). Returns (rss, q)."""
    q = np.linalg.lstsq(A, y, rcond=None)[0]
    bad = (q < lo) | (q > hi)
    if bad.any():
        fix = np.where(q < lo, lo, hi)
        keep = ~bad
        q = np.where(bad, fix, 0.0)
        if keep.any():
            q[keep] = np.linalg.lstsq(A[:, keep], y - A[:, ~keep] @ q[~keep], rcond=None)[0]
        q = np.clip(q, lo, hi)
    r = A @ q - y
    return float(r @ r), q


def _profile(tw, dw, grid, design, lo, hi):
    """The residual sum of squares profiled over the onset ``grid`` (the other parameters at
    their best for each onset)."""
    out = np.empty(len(grid))
    for k, t0 in enumerate(grid):
        best = math.inf
        for A in design(np.clip(tw - t0, 0.0, None)):
            best = min(best, _lin_fit(A, dw, lo[:A.shape[1]], hi[:A.shape[1]])[0])
        out[k] = best
    return out


def onset_fit(tw, dw, t_first, t_moved, fps: float, noise_px: float, thr_px: float) -> dict:
    """The onset of sliding from the displacement ``dw`` (px along the plate, from a local
    baseline) at times ``tw`` around the start of the slide.

    What the onset is: the instant the load along the plate exceeds the static friction
    (the paper's definition of the sliding angle: mu = tan(angle) at the onset, Eq. 1). From it
    the stalk accelerates as g (sin th - mu_k cos th); on a plate tilting at a constant rate
    the acceleration grows linearly from zero where kinetic friction equals static (the
    displacement as (t - t0)^3) and jumps to a finite value where it is lower ((t - t0)^2 at
    first). Two models of the start:

    * ``power``: d = c0 + A (t - t0)^p, p in [2, 3] (the two Coulomb cases and between; a
      p up to 4, a start smoother than the rigid law's, put the onsets of 30 fps videos of
      the DEM's slides 0.3-0.6 deg early: at a low frame rate the exponent is free to trade
      with the onset);
    * ``accel``: d = c0 + a (t - t0)^2 / 2 + b (t - t0)^3 / 6, a, b >= 0 (a jump of the
      acceleration and its growth).

    Each is profiled over t0 (its other parameters linear, at their best for each t0; c0
    within +-``thr_px``) and the estimate is ``power``'s best. Its u combines

    * the profile-likelihood interval (Delta chi^2 = 3.84, the residual variance or the
      tracking noise where larger; Venzon & Moolgavkar 1988): half its width over 1.96;
    * the onset model's own uncertainty: where the slide starts smoothly the data below the
      tracking noise do not decide between a smooth start and an abrupt later one, and the
      two models' onsets differ (the ``accel`` model takes part of a smooth start as a
      later jump); their difference is taken as the half-width of a rectangular
      distribution (GUM 4.3.7: bounds with nothing more known), u = |dt| / sqrt(3). Where the
      start is abrupt both models find it and the term is small;
    * the start under the noise: the fitted slide needs tau_h to reach twice the tracking
      noise, and a start smoother than either model's (a DEM slide lags the rigid law by
      0.3-0.4 mm over its first 20-30 ms, its contacts giving way one by one) can begin
      anywhere in that time unseen: tau_h / 2 as the half-width of a uniform.
    """
    lo_t, hi_t = float(t_first), float(t_moved)
    coarse = np.arange(lo_t, hi_t + 1e-12, 0.25 / fps)
    if len(coarse) < 2:
        coarse = np.array([lo_t, hi_t])

    def power(tau):
        one = np.ones_like(tau)
        return [np.column_stack([one, tau ** p]) for p in P_GRID]

    def accel(tau):
        return [np.column_stack([np.ones_like(tau), 0.5 * tau ** 2, tau ** 3 / 6.0])]

    lo = np.array([-thr_px, 0.0, 0.0])
    hi = np.array([thr_px, np.inf, np.inf])
    out = {}
    for name, design in (("power", power), ("accel", accel)):
        rss = _profile(tw, dw, coarse, design, lo, hi)
        k = int(np.argmin(rss))
        fine = np.arange(coarse[max(k - 1, 0)], coarse[min(k + 1, len(coarse) - 1)] + 1e-12,
                         0.02 / fps)
        rf = _profile(tw, dw, fine, design, lo, hi)
        kf = int(np.argmin(rf))
        grid = np.concatenate([coarse, fine])
        rs = np.concatenate([rss, rf])
        s2 = max(rf[kf] / max(len(tw) - 4, 1), noise_px ** 2)
        inside = grid[(rs - rf[kf]) / s2 <= 3.84]
        out[name] = (float(fine[kf]), float(inside.min()), float(inside.max()), rf[kf])
    t0, l0, h0, r0 = out["power"]
    tau = np.clip(tw - t0, 0.0, None)
    fits = [_lin_fit(A, dw, lo[:2], hi[:2]) for A in power(tau)]
    kp = int(np.argmin([f[0] for f in fits]))
    p_best, amp = float(P_GRID[kp]), float(fits[kp][1][1])
    u_prof = max(t0 - l0, h0 - t0) / 1.959963984540054
    u_model = abs(out["accel"][0] - t0) / math.sqrt(3.0)
    # the start under the noise: the fitted slide takes tau_h to reach twice the tracking
    # noise, and a start smoother than the model's (contacts giving way one by one) can
    # begin anywhere in that time unseen; half of it as the half-width of a uniform
    tau_h = (2.0 * noise_px / amp) ** (1.0 / p_best) if amp > 0 else (hi_t - lo_t)
    u_hide = 0.5 * float(min(tau_h, hi_t - lo_t)) / math.sqrt(3.0)
    u = max(math.sqrt(u_prof ** 2 + u_model ** 2 + u_hide ** 2), 0.1 / fps)
    return {"t0": t0, "t0_u": u, "p": p_best, "t0_power": t0, "t0_accel": out["accel"][0],
            "u_profile": u_prof, "u_model": u_model, "u_hidden": u_hide}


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

    sig = max(noise, 0.02)
    fit = onset_fit(tw, dw, t[i0], t[im], fps, sig, thr)
    t0, t0_u = fit["t0"], fit["t0_u"]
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
            "onset_power": fit["p"], "onset_t0_models_s": (fit["t0_power"], fit["t0_accel"]),
            "onset_u_parts_s": (fit["u_profile"], fit["u_model"], fit["u_hidden"]),
            "slide_px": disp,
            "fit_window": (int(win[0]), int(win[-1])), "frame_moved": im,
            "lines": [None if p is None else p["bottom"] for p in per],
            "stalk_px": [None if p is None or p["stalk"] is None else p["stalk"][:2]
                         for p in per]},
        angle_deg=angle, angle_deg_u=angle_u, mu=mu, mu_u=mu_u, t_onset_s=t0,
        t_s=t, plate_angle_deg=ang)
