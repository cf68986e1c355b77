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
from kgvision.measure._common import difference_mask, envelope_line, object_mask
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


def _angle_u(x, y, inl, b, se_b, rng_seed=0, n_boot=200):
    """Uncertainty of a flank's slope: the larger of the regression standard error and a
    moving-block bootstrap (Kuensch 1989), which keeps the along-flank correlation of the
    surface's bumps that the plain standard error ignores."""
    xi, yi = x[inl], y[inl]
    n = len(xi)
    se_boot = 0.0
    if n >= 20:
        rng = np.random.default_rng(rng_seed)
        blk = max(n // 10, 2)
        starts = np.arange(n - blk + 1)
        bs = []
        for _ in range(n_boot):
            idx = np.concatenate([np.arange(s0, s0 + blk)
                                  for s0 in rng.choice(starts, n // blk + 1)])[:n]
            xx, yy = xi[idx], yi[idx]
            if np.ptp(xx) <= 0:
                continue
            bs.append(np.polyfit(xx, yy, 1)[0])
        if len(bs) > 10:
            se_boot = float(np.std(bs, ddof=1))
    return max(se_b if math.isfinite(se_b) else 0.0, se_boot)


def _line_result(x, y, clean, outward_sign, swap):
    """Envelope line through edge points (x the fit's abscissa); returns the flank tuple
    (angle_deg, u_deg, segment, inliers, points, slopes_outward)."""
    if clean.sum() < 10:
        clean = np.ones_like(clean)
    a, b, se_b, inl_c = envelope_line(x[clean], outward_sign * y[clean])
    a, b = outward_sign * a, outward_sign * b
    inl = np.zeros(len(x), bool)
    inl[np.flatnonzero(clean)[inl_c]] = True
    if not math.isfinite(b) or inl.sum() < 5:
        return None
    u_b = _angle_u(x, y, inl, b, se_b)
    if swap:     # fitted col = a + b row: the angle to the horizontal is atan(1/|b|)
        ang = math.degrees(math.atan2(1.0, abs(b)))
    else:        # fitted row = a + b col
        ang = math.degrees(math.atan(abs(b)))
    u = math.degrees(u_b / (1 + b * b))
    lo, hi = float(x[inl].min()), float(x[inl].max())
    seg = ((a + b * lo, lo), (a + b * hi, hi)) if swap else ((lo, a + b * lo), (hi, a + b * hi))
    pts = np.column_stack([y, x]) if swap else np.column_stack([x, y])
    return ang, u, seg, inl, pts, b


def _fit_flank_columns(c, thr, cols, top_raw, top_open, h_open, apex, side, band, height,
                       clean_px):
    hh = h_open[cols]
    sel = (hh >= band[0] * height) & (hh <= band[1] * height)
    sel &= (cols < apex) if side == "left" else (cols > apex)
    cc = cols[sel]
    if len(cc) < 10:
        return None
    tr = top_raw[cc]
    # sub-pixel: where the contrast crosses thr between the pixel above and the edge pixel
    above = np.clip(tr - 1, 0, c.shape[0] - 1)
    ci, co = c[np.minimum(tr, c.shape[0] - 1), cc], c[above, cc]
    fr = np.where(ci > co, (ci - thr) / np.maximum(ci - co, 1e-6), 0.0)
    y = tr - np.clip(fr, 0, 1)
    clean = np.abs(top_raw[cc] - top_open[cc]) <= clean_px
    res = _line_result(cc.astype(float), y, clean, -1.0, swap=False)
    if res is None:
        return None
    ang, u, seg, inl, pts, b = res
    ok = (b < 0) if side == "left" else (b > 0)   # rows shrink toward the apex
    return ang, u, seg, inl, pts, ok


def _fit_flank_rows(c, thr, left0, right0, left, right, r0, r1, rows_any, side, clean_px):
    rows = np.arange(r0, r1 + 1)
    rows = rows[rows_any[rows]]
    if len(rows) < 10:
        return None
    if side == "left":
        xs = _edge_subpixel(c, rows, left0[rows], thr, 1)
        clean = np.abs(left0[rows] - left[rows]) <= clean_px
        sgn = -1.0
    else:
        xs = _edge_subpixel(c, rows, right0[rows], thr, -1)
        clean = np.abs(right0[rows] - right[rows]) <= clean_px
        sgn = 1.0
    res = _line_result(rows.astype(float), xs, clean, sgn, swap=True)
    if res is None:
        return None
    ang, u, seg, inl, pts, b = res
    ok = (b < 0) if side == "left" else (b > 0)
    return ang, u, seg, inl, pts, ok


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill holes (pale cut faces inside the pile) by flood-filling the outside."""
    m = mask.astype(np.uint8)
    pad = np.pad(m, 1)
    ff = pad.copy()
    cv2.floodFill(ff, None, (0, 0), 1)
    holes = (ff == 0)[1:-1, 1:-1]
    return mask | holes


def measure_pile(image: np.ndarray, run_id: str = "", conditions: dict | None = None,
                 provenance: dict | None = None, band=(0.15, 0.85),
                 polarity: int | None = None, open_px: int | None = None,
                 open_frac: float = 0.15, clean_px: int = 10 ** 6) -> PileRecord | MeasurementFailure:
    """Angle of repose (left, right, mean with 95 % CI) from one photo of the pile.

    ``image`` (M, N) grey or (M, N, 3) BGR; colour helps (pale cut faces differ from a grey
    wall in colour more than in brightness). ``polarity`` +1/-1 forces a bright/dark pile on a
    grey image; None takes any difference from the background.
    """
    h, w = image.shape[:2]
    if polarity is None:
        mask, c, thr = difference_mask(image)
    else:
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        mask, c, thr = object_mask(gray, polarity)
    # the plate: a band of rows across (nearly) the whole width at the bottom
    frac = mask.mean(axis=1)
    base = h
    full = np.flatnonzero(frac > 0.8)
    full = full[full > h // 3]
    if len(full):
        r_bot = int(full[-1])
        r_top = r_bot
        while r_top - 1 > h // 3 and frac[r_top - 1] > 0.8:
            r_top -= 1
        # the plate is a band of constant width; the pile above it widens row by row: the
        # base is where the width stops changing
        base = r_top
        for r in range(r_top, r_bot - 1):
            if all(abs(frac[k + 1] - frac[k]) < 0.004 for k in range(r, min(r + 3, r_bot))):
                base = r
                break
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
    pile = _fill_holes(pile)
    top0 = int(np.flatnonzero(pile.any(axis=1))[0])
    # protruding stalk ends are thin bars stuck to the flanks: a morphological opening with a
    # disc wider than a stalk removes them and keeps the flank lines (a half-plane is open;
    # Serra, Image Analysis and Mathematical Morphology, 1982); rows where it changed the edge
    # are left out of the fit
    r_open = open_px if open_px is not None else max(3, int(round(open_frac * (base - top0))))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1, 2 * r_open + 1))
    padded = np.pad(pile.astype(np.uint8), ((0, r_open + 1), (0, 0)), mode="edge")
    opened = cv2.morphologyEx(padded, cv2.MORPH_OPEN, disc)[:h].astype(bool)
    rows_any = opened.any(axis=1)
    left = np.where(rows_any, opened.argmax(axis=1), -1)
    right = np.where(rows_any, w - 1 - opened[:, ::-1].argmax(axis=1), -1)
    raw_any = pile.any(axis=1)
    left0 = np.where(raw_any, pile.argmax(axis=1), -1)
    right0 = np.where(raw_any, w - 1 - pile[:, ::-1].argmax(axis=1), -1)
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
    # edge points: per column (top edge) for flanks under 45 deg, where a column crosses the
    # flank once and a protrusion spans few columns; per row for steeper flanks
    cols = np.flatnonzero(opened.any(axis=0))
    top_open = opened.argmax(axis=0)
    top_raw = np.where(pile.any(axis=0), pile.argmax(axis=0), h)
    h_open = np.where(opened.any(axis=0), base - top_open, 0)
    apex = float(np.median(np.flatnonzero(h_open >= h_open.max() - 2)))
    out = {}
    for side in ("left", "right"):
        res = _fit_flank_columns(c, thr, cols, top_raw, top_open, h_open, apex, side,
                                 band, height, clean_px)
        if res is None or res[0] > 45.0:
            rres = _fit_flank_rows(c, thr, left0, right0, left, right, r0, r1, rows_any,
                                   side, clean_px)
            if rres is not None and (res is None or rres[0] > 45.0):
                res = rres
        if res is None:
            return MeasurementFailure(f"{side} flank: too few edge points to fit a line",
                                      run_id)
        out[side] = res
    flags = []
    if not (out["left"][5] and out["right"][5]):
        return MeasurementFailure("flanks do not slope outward: not a pile silhouette", run_id)
    for side in ("left", "right"):
        if out[side][3].mean() < 0.5:
            flags.append(f"{side}_flank_outliers")
    aL, uL = out["left"][:2]
    aR, uR = out["right"][:2]
    ang = 0.5 * (aL + aR)
    u = 0.5 * math.hypot(uL, uR)
    if abs(aL - aR) > 5:
        flags.append("asymmetric_pile")
    # per-column profile: pile height (px) above the plate (protrusions removed)
    cols_any = opened.any(axis=0)
    px = np.flatnonzero(cols_any)
    ptop = opened.argmax(axis=0)[px]
    prof_h = (base - ptop).astype(float)
    return PileRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {
            "base_row": base, "top_row": top, "rows_fit": (r0, r1),
            "left_line": out["left"][2], "right_line": out["right"][2],
            "inlier_frac": (float(out["left"][3].mean()), float(out["right"][3].mean())),
            "open_px": r_open, "apex_col": apex,
            "edge_left": out["left"][4], "edge_right": out["right"][4],
            "inliers_left": out["left"][3], "inliers_right": out["right"][3]},
        angle_left_deg=aL, angle_left_deg_u=uL, angle_right_deg=aR, angle_right_deg_u=uR,
        angle_deg=ang, angle_deg_u=u, angle_ci95_deg=(ang - 1.96 * u, ang + 1.96 * u),
        profile_x=px.astype(float), profile_h=prof_h)
