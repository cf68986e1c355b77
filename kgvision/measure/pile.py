"""Pile: angle of repose from a front-view photo of the pile on its plate.

Binarize after flattening the illumination (robust to uneven light), keep the pile's
silhouette above the plate, open it with a disc of 15 % of its height (stalk ends that stick
out go; the pile is continued under the plate so the toe keeps its corner), fill every column
below its top edge (a photo sees neither under an overhang nor through a gap), and take in
every row between 15 % and 85 % of the height the outermost edge on each side (sub-pixel, by
interpolating the contrast's threshold crossing). Each flank's line is a quantile regression
of those edges on the row with a quarter of them inside it, its check loss rounded over half a
pixel (smooth and convex: the line moves continuously with the silhouette; what sticks out of
a pile sticks out only outward). The angle of each flank to the horizontal is the paper's
angle of repose; ``angle_deg`` is their mean. docs/lab_format.md ("Pile angle") is the
definition; docs/pile_measurement.md why it replaced a RANSAC envelope line.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from kgvision.errors import MeasurementFailure
from kgvision.measure._common import difference_mask, object_mask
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


def _angle_u(x, y, w, se_b, rng_seed=0, n_boot=200):
    """Uncertainty of a flank's slope: the larger of the regression standard error and a
    moving-block bootstrap (Kuensch 1989) of the weighted fit (the M-estimator's final
    weights ``w``), which keeps the along-flank correlation of the surface's bumps that the
    plain standard error ignores."""
    xi, yi, wi = x, y, np.sqrt(np.maximum(w, 1e-6))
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
            bs.append(np.polyfit(xx, yy, 1, w=wi[idx])[0])
        if len(bs) > 10:
            se_boot = float(np.std(bs, ddof=1))
    return max(se_b if math.isfinite(se_b) else 0.0, se_boot)


INNER_QUANTILE = 0.25
CHECK_DELTA_PX = 0.5


def _quantile_line(z: np.ndarray, x: np.ndarray, inward: int, tau: float, delta: float = 0.5):
    """The flank's line as a quantile regression of the outermost edge on the row (Koenker &
    Bassett 1978, Econometrica 46:33): the line with a fraction ``tau`` of the rows' edges
    inward of it. Stalk ends and stalks lying against the flank stick out of a pile only
    outward, so a low quantile follows the surface under them (a continuous version of an
    inner envelope). The check loss is rounded over ``delta`` px (Huber's corner; Chen 2007,
    J. Comput. Graph. Statist. 16:136), which makes it smooth and convex: one minimum that
    moves continuously with the silhouette (an exact LP solution jumps between vertices of
    tied pixel edges). ``inward``: +1 where larger x is inside the pile (left flank), -1 right.
    Returns (a, b, se_b, weights: 1 for edges within 2.5 robust sigmas of the line, else 0)."""
    from scipy.optimize import minimize
    zc = z - z.mean()                       # centred: a well-conditioned 2-parameter problem
    o = -inward * x                         # outward coordinate: larger = further out
    d = float(delta)

    def loss(p):
        r = o - (p[0] + p[1] * zc)          # > 0: outward of the line
        wq = np.where(r > 0, tau, 1.0 - tau)
        ar = np.abs(r)
        f = np.where(ar <= d, 0.5 * r * r / d, ar - 0.5 * d) * wq
        g = np.where(ar <= d, r / d, np.sign(r)) * wq
        return float(f.sum()), -np.array([g.sum(), (g * zc).sum()])
    b0, a0 = np.polyfit(zc, o, 1)
    res = minimize(loss, np.array([a0, b0]), jac=True, method="BFGS",
                   options={"gtol": 1e-9, "maxiter": 500})
    a_o, b_o = res.x
    a, b = -inward * (a_o - b_o * z.mean()), -inward * b_o
    r = x - (a + b * z)
    s = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 0.5)
    wts = (np.abs(r - np.median(r)) <= 2.5 * s).astype(float)
    # standard error of a quantile-regression slope, iid form: sqrt(tau (1 - tau)) / f(0)
    # over sqrt(sum (z - zbar)^2), the density at the quantile from the residuals' spread
    # (Koenker 2005, Quantile Regression, sec. 3.2; a normal density of scale s)
    f0 = math.exp(-0.5 * 0.6745 ** 2) / (math.sqrt(2 * math.pi) * s) if tau != 0.5 else \
        1.0 / (math.sqrt(2 * math.pi) * s)
    se = math.sqrt(tau * (1 - tau)) / f0 / math.sqrt(max(float(np.sum(zc * zc)), 1e-9))
    return a, b, se, wts


def _flank_line(z, x, inward, line: str):
    """``line`` "quantile" (the definition) or "ols" (plain least squares, for comparison)."""
    if line == "ols":
        b, a = np.polyfit(z, x, 1)
        return float(a), float(b), math.nan, np.ones(len(z))
    if line != "quantile":
        raise ValueError(f"line: expected 'quantile' or 'ols', got {line!r}")
    return _quantile_line(z, x, inward, INNER_QUANTILE, CHECK_DELTA_PX)


def _fit_flank(c, thr, rows, edge, side, line="quantile", n_boot=200):
    """The flank of one side: the outermost edge of the silhouette in every row of the band
    (sub-pixel where the contrast allows), a line col = a + b row through them
    (``_flank_line``).
    Returns (angle_deg, u_deg, segment, inliers, points, slopes_outward) or None."""
    if len(rows) < 10:
        return None
    step = 1 if side == "left" else -1
    xs = _edge_subpixel(c, rows, edge[rows], thr, step)
    z = rows.astype(float)
    a, b, se_b, wts = _flank_line(z, xs, 1 if side == "left" else -1, line)
    if not math.isfinite(b):
        return None
    inl = wts >= 0.5
    u_b = _angle_u(z, xs, wts, se_b, n_boot=n_boot)
    ang = math.degrees(math.atan2(1.0, abs(b)))       # col = a + b row: atan(1/|b|)
    u = math.degrees(u_b / (1 + b * b))
    lo, hi = float(z.min()), float(z.max())
    seg = ((a + b * lo, lo), (a + b * hi, hi))
    ok = (b < 0) if side == "left" else (b > 0)       # the edge moves outward downward
    return ang, u, seg, inl, np.column_stack([xs, z]), ok


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill holes (pale cut faces inside the pile) by flood-filling the outside."""
    m = mask.astype(np.uint8)
    pad = np.pad(m, 1)
    ff = pad.copy()
    cv2.floodFill(ff, None, (0, 0), 1)
    holes = (ff == 0)[1:-1, 1:-1]
    return mask | holes


def _coverage(c_edge, c_out, c_in):
    """The fraction of an edge pixel the object covers, from its contrast between the
    outside's and the inside's (the render's and a lens' anti-aliasing are linear in the
    coverage)."""
    d = c_in - c_out
    return np.where(d > 1e-6, np.clip((c_edge - c_out) / np.maximum(d, 1e-6), 0.0, 1.0), 0.5)


def _surface_row(c, mask, base, pile_cols):
    """The plate's top surface as a row (pixel centres at whole rows): the upper boundary of
    its first row, ``base - 0.5``. Not read sub-pixel from the contrast: the plate's top face
    is seen nearly edge-on as a strip brighter than its front (a highlight), so the first
    row's contrast does not say how much of it the plate covers; the surface is anywhere in
    that row (``SURFACE_U_PX``, a uniform over one pixel)."""
    return float(base) - 0.5


SURFACE_U_PX = 1.0 / math.sqrt(12.0)
TOP_U_PX = 0.25          # the top's covered fraction read from one pixel's contrast


def _top_rows(c, thr, top, cols, reach: int = 3):
    """Each column's top edge as a sub-pixel row: the silhouette's first row over the
    contrast threshold ``thr`` (up to ``reach`` rows above the opened profile's ``top``: the
    openings, the mask's 3 x 3 and the profile's disc, shave a narrow peak by a row or
    two), less the row's covered fraction (``_coverage``: the
    contrast between the row above, outside, and the median of the two below, inside) plus
    half a pixel. Where that fails (the photo's first rows), ``top - 0.5``."""
    h = c.shape[0]
    top = np.asarray(top, int).copy()
    out = top.astype(float) - 0.5
    cols = np.asarray(cols, int)
    for _ in range(reach):
        up = (top >= 2) & (c[np.maximum(top - 1, 0), cols] > thr)
        if not up.any():
            break
        top = np.where(up, top - 1, top)
    ok = (top >= 1) & (top + 2 < h)
    if not ok.any():
        return out
    t, k = top[ok], cols[ok]
    c_in = np.median(np.stack([c[t + 1, k], c[t + 2, k]]), axis=0)
    cov = _coverage(c[t, k], c[t - 1, k], c_in)
    out[ok] = t + 0.5 - cov
    return out


def measure_pile(image: np.ndarray, run_id: str = "", conditions: dict | None = None,
                 provenance: dict | None = None, band=(0.15, 0.85),
                 polarity: int | None = None, open_px: int | None = None,
                 open_frac: float = 0.15, line: str = "quantile", n_boot: int = 200
                 ) -> PileRecord | MeasurementFailure:
    """Angle of repose (left, right, mean with 95 % CI) from one photo of the pile.

    ``image`` (M, N) grey or (M, N, 3) BGR; colour helps (pale cut faces differ from a grey
    wall in colour more than in brightness). ``polarity`` +1/-1 forces a bright/dark pile on a
    grey image; None takes any difference from the background. ``line`` "ols" swaps the
    flanks' quantile line for plain least squares (to see what the definition protects from).
    ``n_boot``: bootstrap resamples of each flank's slope uncertainty (0: the regression's
    standard error only; the angles do not depend on it, and a caller that needs only the
    angles saves most of the measurement's time).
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
    # disc wider than a stalk end removes them and keeps the flank lines (a half-plane is
    # open; Serra, Image Analysis and Mathematical Morphology, 1982)
    r_open = open_px if open_px is not None else max(3, int(round(open_frac * (base - top0))))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r_open + 1, 2 * r_open + 1))
    # the pile goes on below the plate's top (every column it covers in its lowest r_open
    # rows: a DEM pile's discs touch the plate at points, not along a line), so the disc keeps
    # the toe's acute corner instead of rounding it off the flank
    ext = np.zeros((base + r_open + 2, w), np.uint8)
    ext[:base] = pile[:base]
    ext[base:] = pile[max(base - r_open, 0):base].any(axis=0)
    opened = np.zeros((h, w), bool)
    opened[:base] = cv2.morphologyEx(ext, cv2.MORPH_OPEN, disc)[:base].astype(bool)
    # the opening can cut a stalk lying at the toe off the pile: keep the largest piece
    n_o, lab_o, st_o, _ = cv2.connectedComponentsWithStats(opened.astype(np.uint8), connectivity=8)
    if n_o < 2:
        return MeasurementFailure("pile silhouette not found above the plate", run_id)
    opened = lab_o == 1 + int(np.argmax(st_o[1:, cv2.CC_STAT_AREA]))
    # the silhouette as a height profile: each column filled from its top edge down to the
    # plate (a photo cannot see under an overhang or through a gap, and a DEM pile's
    # projection is rendered the same way), so a lab photo and a DEM silhouette of the same
    # pile give the same profile
    cols_any = opened.any(axis=0)
    top_col = np.where(cols_any, opened.argmax(axis=0), base)
    filled = (np.arange(h)[:, None] >= top_col[None, :]) & cols_any[None, :]
    filled[base:] = False
    rows_any = filled.any(axis=1)
    left = np.where(rows_any, filled.argmax(axis=1), -1)
    right = np.where(rows_any, w - 1 - filled[:, ::-1].argmax(axis=1), -1)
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
    # each flank: the outermost edge of every row of the band (rows, not columns: a stalk
    # lying on the plate beside the pile or a flat shoulder weighs by its height, not by its
    # length), a Huber line through them
    out = {}
    for side in ("left", "right"):
        res = _fit_flank(c, thr, rows, left if side == "left" else right, side, line, n_boot)
        if res is None:
            return MeasurementFailure(f"{side} flank: too few edge points to fit a line",
                                      run_id)
        out[side] = res
    apex = float(np.median(np.flatnonzero(cols_any & (top_col <= top + 2))))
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
    # per-column profile: pile height (px) above the plate (protrusions removed), both ends
    # sub-pixel (``_surface_row``, ``_top_rows``): whole rows read the height to a pixel,
    # and the mask's threshold sits below half the pile's contrast, so the row count was not
    # the height (0.2-0.3 mm low on DEM piles photographed at 0.30 and 0.65 mm/px)
    px = np.flatnonzero(cols_any)
    base_sp = _surface_row(c, mask, base, px)
    prof_h = base_sp - _top_rows(c, thr, top_col[px], px)
    return PileRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {
            "base_row": base, "base_row_subpx": base_sp, "top_row": top, "rows_fit": (r0, r1),
            "left_line": out["left"][2], "right_line": out["right"][2],
            "inlier_frac": (float(out["left"][3].mean()), float(out["right"][3].mean())),
            "open_px": r_open, "apex_col": apex,
            "edge_left": out["left"][4], "edge_right": out["right"][4],
            "inliers_left": out["left"][3], "inliers_right": out["right"][3]},
        angle_left_deg=aL, angle_left_deg_u=uL, angle_right_deg=aR, angle_right_deg_u=uR,
        angle_deg=ang, angle_deg_u=u, angle_ci95_deg=(ang - 1.96 * u, ang + 1.96 * u),
        profile_x=px.astype(float), profile_h=prof_h)
