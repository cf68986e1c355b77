"""Pile: angle of repose from a front-view photo of the pile on its plate.

Binarize after flattening the illumination (robust to uneven light), keep the pile's
silhouette above the plate, take each row's outermost edge (sub-pixel, by interpolating the
contrast's threshold crossing) as the left and right flank, drop the rounded top and the toe
(keep 15-85 % of the height), and fit a robust straight line to each flank (Theil-Sen then
least squares on inliers, so protruding stalk ends do not pull it). The angle of each flank to
the horizontal is the paper's angle of repose; ``angle_deg`` is their mean.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from kgvision.errors import MeasurementFailure
from kgvision.measure._common import object_mask, robust_line
from kgvision.records import PileRecord


def _edge_subpixel(c: np.ndarray, rows: np.ndarray, cols: np.ndarray, thr: float,
                   step: int) -> np.ndarray:
    """Sub-pixel column where the contrast crosses ``thr`` between col-step (outside) and col."""
    out = cols - step
    ok = (out >= 0) & (out < c.shape[1])
    outc = np.clip(out, 0, c.shape[1] - 1)
    c_in = c[rows, cols]
    c_out = c[rows, outc]
    frac = np.where(ok & (c_in > c_out), (c_in - thr) / np.maximum(c_in - c_out, 1e-6), 0.0)
    return cols - step * np.clip(frac, 0.0, 1.0)


def measure_pile(image: np.ndarray, run_id: str = "", conditions: dict | None = None,
                 provenance: dict | None = None, band=(0.15, 0.85),
                 polarity: int | None = None) -> PileRecord | MeasurementFailure:
    """Angle of repose (left, right, mean with 95 % CI) from one photo (M, N) of the pile."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = gray.shape
    mask, c, thr = object_mask(gray, polarity)
    # the plate: a band of rows across (nearly) the whole width at the bottom
    frac = mask.mean(axis=1)
    base = h
    full = np.flatnonzero(frac > 0.8)
    full = full[full > h // 3]
    if len(full):
        r = int(full[-1])                     # the lowest band's top row
        while r - 1 > h // 3 and frac[r - 1] > 0.8:
            r -= 1
        base = r
    m = mask.copy()
    m[base:] = False
    n, lab, st, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
    if n < 2:
        return MeasurementFailure("no pile found in the photo", run_id)
    k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
    if st[k, cv2.CC_STAT_AREA] < 0.01 * h * w:
        return MeasurementFailure("no pile found: largest object covers under 1 % of the photo",
                                  run_id)
    pile = lab == k
    if base == h:  # no plate band: the pile's own lowest row is the base
        base = int(st[k, cv2.CC_STAT_TOP] + st[k, cv2.CC_STAT_HEIGHT])
    rows_any = pile.any(axis=1)
    left = np.where(rows_any, pile.argmax(axis=1), -1)
    right = np.where(rows_any, w - 1 - pile[:, ::-1].argmax(axis=1), -1)
    width = np.where(rows_any, right - left + 1, 0)
    wbase = float(np.median(width[max(base - 5, 0):base])) if base > 5 else float(width.max())
    tall = np.flatnonzero(width > 0.05 * max(wbase, 1))
    if len(tall) == 0:
        return MeasurementFailure("pile silhouette not found above the plate", run_id)
    top = int(tall[0])
    height = base - top
    if height < 20:
        return MeasurementFailure(f"pile only {height} px tall: too small to fit flanks", run_id)
    r0 = int(round(base - band[1] * height))
    r1 = int(round(base - band[0] * height))
    rows = np.arange(r0, r1 + 1)
    rows = rows[rows_any[rows]]
    if len(rows) < 10:
        return MeasurementFailure("too few flank rows to fit", run_id)
    ys = rows.astype(float)
    xl = _edge_subpixel(c, rows, left[rows], thr, 1)
    xr = _edge_subpixel(c, rows, right[rows], thr, -1)
    out = {}
    for side, xs in (("left", xl), ("right", xr)):
        a, b, se_b, inl = robust_line(ys, xs)       # x = a + b y (image rows)
        if not math.isfinite(b) or inl.sum() < 5:
            return MeasurementFailure(f"{side} flank: no line fits its edge points", run_id)
        ang = math.degrees(math.atan2(1.0, abs(b)))
        # d(angle)/d(b) = 1/(1+b^2) rad: regression standard error propagated
        u = math.degrees(se_b / (1 + b * b)) if math.isfinite(se_b) else math.nan
        sign_ok = (b < 0) if side == "left" else (b > 0)
        out[side] = (ang, u, a, b, inl, xs, sign_ok)
    flags = []
    if not (out["left"][6] and out["right"][6]):
        return MeasurementFailure("flanks do not slope outward: not a pile silhouette", run_id)
    for side in ("left", "right"):
        if out[side][4].mean() < 0.7:
            flags.append(f"{side}_flank_outliers")
    aL, uL = out["left"][:2]
    aR, uR = out["right"][:2]
    ang = 0.5 * (aL + aR)
    u = 0.5 * math.hypot(uL, uR)
    if abs(aL - aR) > 5:
        flags.append("asymmetric_pile")
    # per-column profile: pile height (px) above the plate
    cols_any = pile.any(axis=0)
    px = np.flatnonzero(cols_any)
    ptop = pile.argmax(axis=0)[px]
    prof_h = (base - ptop).astype(float)
    return PileRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {
            "base_row": base, "top_row": top, "rows_fit": (r0, r1),
            "left_line": (out["left"][2], out["left"][3]),
            "right_line": (out["right"][2], out["right"][3]),
            "inlier_frac": (float(out["left"][4].mean()), float(out["right"][4].mean()))},
        angle_left_deg=aL, angle_left_deg_u=uL, angle_right_deg=aR, angle_right_deg_u=uR,
        angle_deg=ang, angle_deg_u=u, angle_ci95_deg=(ang - 1.96 * u, ang + 1.96 * u),
        profile_x=px.astype(float), profile_h=prof_h)
