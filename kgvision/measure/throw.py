"""Throw: stalk trajectory from frames or one multi-exposure photo; distance to the landing level.

* frames: background subtraction (median of the frames), the largest moving blob per frame,
  linked into one trajectory by nearest neighbour to the constant-velocity prediction
  (the predict-then-associate step of Crocker & Grier 1996 / trackpy's linking);
* one photo: the stalk images are the connected components of the flattened, binarized photo,
  ordered along the path (by x, the direction of travel).

Points go to lab coordinates (mm, y up, origin at the outlet). The paper's trajectory model is a
quadratic polynomial y(x); the distance is where it crosses the landing level. With frame times a
ballistic least-squares fit x = x0 + vx t, y = y0 + vy t - g t^2 / 2 (scipy.optimize.least_squares)
checks g (scale and frame rate); the launch speed and angle at the outlet (where the path
passes x = 0) come from polynomials in time, which also follow the slowing by air drag.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import optimize

from kgvision.errors import MeasurementFailure
from kgvision.measure._common import object_mask
from kgvision.records import ThrowRecord

G_MPS2 = 9.80665
# Type B terms of a throw's length measurements (GUM, JCGM 100:2008, sec. 4.3): the outlet and
# floor lines are marked by hand on a frame to +-0.5 px (a uniform error, sd 0.5/sqrt(3) px,
# GUM 4.3.7), and the stated throw scale comes from a ruler across the view read to about a
# millimetre in a metre. Each is common to all throws of a folder (one set of lines, one scale).
LINE_U_PX = 0.5 / math.sqrt(3)
SCALE_U_REL = 1.0e-3


def _blobs(mask: np.ndarray, weight: np.ndarray, min_area: int):
    n, lab, st, cen = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    out = []
    for k in range(1, n):
        if st[k, cv2.CC_STAT_AREA] < min_area:
            continue
        x0, y0, w, h = st[k, :4]
        sub = (lab[y0:y0 + h, x0:x0 + w] == k) * weight[y0:y0 + h, x0:x0 + w]
        m = cv2.moments(sub.astype(np.float32))
        if m["m00"] <= 0:
            continue
        out.append((x0 + m["m10"] / m["m00"], y0 + m["m01"] / m["m00"],
                    float(st[k, cv2.CC_STAT_AREA]), (int(x0), int(y0), int(w), int(h))))
    return out


def detect_in_frames(frames, background: np.ndarray, threshold: float, min_area: int = 10):
    """Per frame: every blob (x, y, area, bbox) differing from the background (streamed)."""
    kernel = np.ones((3, 3), np.uint8)
    for f in frames:
        d = cv2.absdiff(f, background)
        m = cv2.morphologyEx((d > threshold).astype(np.uint8), cv2.MORPH_OPEN, kernel)
        yield _blobs(m, d.astype(np.float32), min_area)


def link(detections, max_jump: float = 80.0):
    """Link per-frame blobs into one trajectory: (frame, x, y) for the stalk.

    The first frame with a blob starts the track (largest blob); afterwards the blob nearest to
    the constant-velocity prediction within ``max_jump`` px is taken.
    """
    pts = []
    vel = None
    for i, blobs in enumerate(detections):
        if not blobs:
            continue
        if not pts:
            b = max(blobs, key=lambda b: b[2])
            pts.append((i, b[0], b[1]))
            continue
        fi, xi, yi = pts[-1]
        gap = i - fi
        px, py = (xi + vel[0] * gap, yi + vel[1] * gap) if vel is not None else (xi, yi)
        d = [math.hypot(b[0] - px, b[1] - py) for b in blobs]
        j = int(np.argmin(d))
        lim = max_jump * gap if vel is None else max_jump
        if d[j] > lim:
            continue
        b = blobs[j]
        vel = ((b[0] - xi) / gap, (b[1] - yi) / gap)
        pts.append((i, b[0], b[1]))
    return np.array(pts, float).reshape(-1, 3)


def choose_path(detections, fps: float = math.nan, mm_per_px: float = math.nan,
                shape=(0, 0)):
    """The thrown object's path among every moving blob, chosen by its physics
    (``kgvision.measure._tracks``: free flight, a parabola of gravity's curvature at the
    known scale and frame rate), not the largest blob (the thrower's hand is larger).
    Returns (points (frame, x, y), rejected [(positions, reason)])."""
    from kgvision.measure import _tracks as T
    per_frame = []
    for i, blobs in enumerate(detections):
        bl = [T.Blob(i, b[0], b[1], b[2], float(math.hypot(b[3][2], b[3][3])), math.nan,
                     False, 0.0) for b in blobs]
        if bl:
            per_frame.append(bl)
    tracks = T.link(per_frame, shape=shape)
    best, rejected = T.choose_track(tracks, fps, mm_per_px, min_samples=4)
    rej = [([(b.x, b.y) for b in c.blobs], c.reason) for c in rejected if len(c.blobs) >= 3]
    if best is None:
        return np.zeros((0, 3)), rej
    return np.array([(b.frame, b.x, b.y) for b in best.blobs], float), rej


def detect_in_photo(image: np.ndarray, min_area: int = 10,
                    exclude_below_px: float | None = None):
    """Stalk images in one multi-exposure photo: (x, y) px ordered along the path."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    mask, c, _thr = object_mask(gray)
    blobs = _blobs(mask, np.clip(c, 0, None), min_area)
    if exclude_below_px is not None:
        blobs = [b for b in blobs if b[1] < exclude_below_px]
    if not blobs:
        return np.zeros((0, 2))
    # thin straight structures (the landing level's rim, edges of the bench) are not stalks
    blobs = [b for b in blobs if min(b[3][2], b[3][3]) > 3 and
             max(b[3][2], b[3][3]) < 8 * min(b[3][2], b[3][3])]
    if not blobs:
        return np.zeros((0, 2))
    areas = np.array([b[2] for b in blobs])
    med = np.median(areas)
    # stalk images have similar areas; the chamber, floor or merged clutter are far larger
    keep = [b for b, a in zip(blobs, areas) if 0.3 * med <= a <= 3.0 * med]
    keep.sort(key=lambda b: b[0])
    return np.array([(b[0], b[1]) for b in keep], float).reshape(-1, 2)


def _ballistic(p, t):
    x0, y0, vx, vy, g = p
    return x0 + vx * t, y0 + vy * t - 0.5 * g * t * t


def _distance_type_b(coef, xd: float, dist: float, s: float) -> float:
    """Variance (mm^2) of the distance from the lines and the scale: the outlet line moves it
    one for one, the floor line by its error over the path's slope |dy/dx| at the landing,
    the scale in proportion (every length scales with it)."""
    slope = abs(2 * coef[0] * xd + coef[1])
    line = LINE_U_PX * s
    return line ** 2 * (1.0 + 1.0 / max(slope, 0.2) ** 2) + (SCALE_U_REL * dist) ** 2


def _lack_of_fit2(x, y, y_floor, xd, var2, s2) -> float:
    """The quadratic's model error at the landing, estimated from the track: a flight with air
    forces is no parabola, and the quadratic's crossing is then off by more than its noise.
    The cubic's crossing ``x3`` is the next admissible model's; under the quadratic the
    difference has variance ``var3 - var2`` (nested fits, Hausman 1978, Econometrica 46, 1251,
    lemma 2.1), so ``(x3 - x2)^2 - (var3 - var2)`` is a moment estimate of the squared bias
    (the additive discrepancy of Kennedy & O'Hagan 2001 at one point), floored at zero."""
    if len(x) < 8:
        return 0.0
    c3, cov3 = np.polyfit(x, y, 3, cov="unscaled")
    c3 = c3.copy()
    c3[-1] -= y_floor
    roots = np.roots(c3)
    roots = roots[np.isreal(roots)].real
    # the cubic's crossing near the quadratic's (a cubic has up to three)
    if len(roots) == 0:
        return 0.0
    x3 = float(roots[np.argmin(np.abs(roots - xd))])
    d = np.polyval(np.polyder(c3), x3)
    if abs(d) < 1e-9 or abs(x3 - xd) > 0.2 * max(abs(xd), 1.0):
        return 0.0
    # the crossing's variance under the cubic: its value's variance at x3 over the slope^2
    v = np.vander([x3], 4)[0]
    var3 = float(v @ cov3 @ v) * s2 / d ** 2
    return max((x3 - xd) ** 2 - max(var3 - var2, 0.0), 0.0)


def measure_throw(points_px: np.ndarray, mm_per_px: float, outlet_px: tuple[float, float],
                  floor_y_px: float, t_s: np.ndarray | None = None, run_id: str = "",
                  conditions: dict | None = None, provenance: dict | None = None,
                  px_sigma: float = 0.5) -> ThrowRecord | MeasurementFailure:
    """Distance (mm) from the outlet to where the quadratic fit y(x) crosses the landing level;
    with frame times also launch speed (m/s) and angle (deg) from a ballistic fit."""
    pts = np.asarray(points_px, float)
    if t_s is not None:
        t_s = np.asarray(t_s, float)
    # below the landing level only points that continue the flight (the stalk may land)
    above = pts[:, 1] <= floor_y_px if len(pts) else np.zeros(0, bool)
    if above.sum() >= 4 and (~above).any():
        cf = np.polyfit(pts[above, 0], pts[above, 1], 2)
        r = pts[:, 1] - np.polyval(cf, pts[:, 0])
        sd = max(float(np.std(r[above])), 0.5)
        keep = above | (np.abs(r) < 4 * sd + 1.0)
        # only the first run below the level counts (after landing nothing is in flight)
        below_idx = np.flatnonzero(~above)
        first_bad = below_idx[~keep[below_idx]]
        if len(first_bad):
            keep[first_bad[0]:] &= above[first_bad[0]:]
        pts = pts[keep]
        if t_s is not None:
            t_s = t_s[keep]
    if len(pts) < 4:
        return MeasurementFailure(f"only {len(pts)} stalk positions found (need 4 to fit the "
                                  "trajectory)", run_id)
    s = mm_per_px
    x = (pts[:, 0] - outlet_px[0]) * s
    y = (outlet_px[1] - pts[:, 1]) * s
    y_floor = (outlet_px[1] - floor_y_px) * s
    direction = 1.0 if x[-1] >= x[0] else -1.0
    coef, cov = np.polyfit(x, y, 2, cov="unscaled") if len(x) > 3 else (None, None)
    r = y - np.polyval(coef, x)
    dof = max(len(x) - 3, 1)
    s2 = max(float(r @ r) / dof, (px_sigma * s) ** 2)
    cov = cov * s2

    def crossing(c):
        c2 = np.array(c, float).copy()
        c2[-1] -= y_floor
        roots = np.roots(c2)
        roots = roots[np.isreal(roots)].real
        roots = roots[roots * direction > 0] if np.any(roots * direction > 0) else roots
        if len(roots) == 0:
            return math.nan
        # the crossing on the way down: beyond the last points in the direction of travel
        return float(roots[np.argmax(roots * direction)])

    xd = crossing(coef)
    if not math.isfinite(xd):
        return MeasurementFailure("fitted trajectory never reaches the landing level", run_id)
    J = np.zeros(3)
    for k in range(3):
        dc = np.zeros(3)
        dc[k] = 1e-7 * max(abs(coef[k]), 1e-9)
        J[k] = (crossing(coef + dc) - crossing(coef - dc)) / (2 * dc[k])
    dist = abs(xd)
    var_fit = max(J @ cov @ J, 0.0)
    dist_u = math.sqrt(var_fit + _distance_type_b(coef, xd, dist, s) +
                       _lack_of_fit2(x, y, y_floor, xd, var_fit, s2))
    flags = []
    if coef[0] >= 0:
        flags.append("trajectory_not_falling")
    extrap = (dist - np.max(np.abs(x))) / max(dist, 1e-9)
    if extrap > 0.2:
        flags.append("long_extrapolation_to_floor")
    speed = speed_u = angle = angle_u = math.nan
    t = None
    if t_s is not None and len(t_s) == len(pts):
        t = np.asarray(t_s, float)
        t = t - t[0]
        xm, ym = x / 1000.0, y / 1000.0           # m
        A = np.stack([np.ones_like(t), t], 1)
        vx0 = np.linalg.lstsq(A, xm, rcond=None)[0]
        p0 = [vx0[0], ym[0], vx0[1], 0.0, G_MPS2]

        def res(p):
            xx, yy = _ballistic(p, t)
            return np.concatenate([xx - xm, yy - ym])

        sol = optimize.least_squares(res, p0, x_scale="jac")
        p = sol.x

        # launch velocity: air drag slows a light stalk along its path, so a drag-free fit
        # gives the mean speed, not the launch speed. Low-order polynomials in time (cubic with
        # enough points) differentiated where the path passes the outlet capture the slowing.
        deg = 2
        if len(t) >= 10:
            # cubic only where it fits significantly better (partial F test, alpha 1 %)
            from scipy import stats as _st
            rss = {d: sum(float(np.sum((v - np.polyval(np.polyfit(t, v, d), t)) ** 2))
                          for v in (xm, ym)) for d in (2, 3)}
            dof = 2 * (len(t) - 4)
            F = (rss[2] - rss[3]) / 2 / max(rss[3] / dof, 1e-30)
            if _st.f.sf(F, 2, dof) < 0.01:
                deg = 3
        cx_, covx = np.polyfit(t, xm, deg, cov=True)
        cy_, covy = np.polyfit(t, ym, deg, cov=True)
        rx = np.roots(cx_)
        rx = rx[np.isreal(rx)].real
        t0 = float(rx[np.argmin(np.abs(rx - t[0]))]) if len(rx) else 0.0
        if abs(t0 - t[0]) > 0.5 * (t[-1] - t[0]):
            t0 = -p[0] / p[2] if p[2] != 0 else 0.0
        dx, dy = np.polyder(cx_), np.polyder(cy_)
        vx0, vy0 = np.polyval(dx, t0), np.polyval(dy, t0)
        speed = float(math.hypot(vx0, vy0))
        angle = float(math.degrees(math.atan2(vy0, abs(vx0))))
        # delta method on the derivative's coefficients (t0 held fixed)
        gx = np.array([(deg - k) * t0 ** (deg - k - 1) if k < deg else 0.0
                       for k in range(deg + 1)])
        var_vx = float(gx @ covx @ gx)
        var_vy = float(gx @ covy @ gx)
        sp2 = max(speed ** 2, 1e-12)
        speed_u = math.sqrt(max((vx0 ** 2 * var_vx + vy0 ** 2 * var_vy) / sp2, 0.0))
        angle_u = math.degrees(math.sqrt(max((vy0 ** 2 * var_vx + vx0 ** 2 * var_vy)
                                             / sp2 ** 2, 0.0)))
        if abs(p[4] / G_MPS2 - 1) > 0.1:
            flags.append("gravity_mismatch")
        provenance = dict(provenance or {}) | {"g_fit_mps2": float(p[4])}
    return ThrowRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {"n_points": len(pts), "points_px": pts.tolist(),
                                             "x_landing_mm": xd, "y_floor_mm": y_floor},
        distance_mm=dist, distance_mm_u=dist_u, launch_speed_mps=speed,
        launch_speed_mps_u=speed_u, launch_angle_deg=angle, launch_angle_deg_u=angle_u,
        poly_coef=tuple(float(c) for c in coef), x_mm=x, y_mm=y,
        t_s=t + (t_s[0] if t is not None else 0) if t is not None else None)
