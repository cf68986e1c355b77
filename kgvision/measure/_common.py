"""Helpers shared by the measurements: illumination flattening, robust line fits."""
from __future__ import annotations

import math

import cv2
import numpy as np


def _lsq(A: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Least-squares coefficients of z on the columns of A. The basis here is a few low-order
    monomials of coordinates in [-0.5, 0.5] (condition number ~1e2), so the normal equations
    A^T A c = A^T z give lstsq's solution to ~1e-12 relative at a small part of its SVD's
    time (a pile photo is flattened four times per view); a basis the kept pixels leave
    (nearly) singular falls back to lstsq's minimum-norm solution."""
    M = A.T @ A
    if len(A) >= 4 * A.shape[1] and np.linalg.cond(M) < 1e10:
        return np.linalg.solve(M, A.T @ z)
    return np.linalg.lstsq(A, z, rcond=None)[0]


def nanmedian_axis0(a: np.ndarray) -> np.ndarray:
    """``np.nanmedian(a, axis=0)`` of a float array, the same values bit for bit, several
    times faster for the short first axis of a stack of samples. For fewer than 600 values
    along the axis numpy takes the median of a masked array (its ``_nanmedian_small``): the
    values sorted, the NaNs last, and the mean of the two middle valid values, ``(lo + hi) /
    2`` in the array's dtype (the middle one twice for an odd count). That is done here on a
    sort along the last axis of a contiguous copy instead of numpy.ma's; a pixel without a
    valid value is NaN (numpy warns there: callers that keep such pixels catch it)."""
    a = np.asarray(a)
    if a.ndim < 1 or a.shape[0] >= 600 or a.dtype.kind != "f" or a.shape[0] == 0:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(a, axis=0)
    s = np.sort(np.moveaxis(a, 0, -1), axis=-1)          # NaNs sort last
    k = a.shape[0] - np.count_nonzero(np.isnan(s), axis=-1)
    h = k // 2
    lo = np.take_along_axis(s, np.maximum(np.where(k % 2 == 1, h, h - 1), 0)[..., None],
                            -1)[..., 0]
    hi = np.take_along_axis(s, np.minimum(h, a.shape[0] - 1)[..., None], -1)[..., 0]
    m = np.true_divide(lo + hi, 2.0, dtype=s.dtype)
    m[k == 0] = np.nan
    return m


def flatten_illumination(gray: np.ndarray, order: int = 2, step: int = 8,
                         iters: int = 4) -> tuple[np.ndarray, float]:
    """Divide out a smooth illumination field; returns (relative contrast image, noise).

    The field is a low-order 2-D polynomial fitted to the background pixels by iterative
    outlier rejection (objects are excluded once they leave the 3-sigma band), the classic
    flat-field correction of uneven lighting (Russ, The Image Processing Handbook, ch. 4).
    Output: ``gray / field - 1`` (0 on the background, signed on objects).
    """
    g = gray.astype(np.float32)
    h, w = g.shape
    small = g[::step, ::step]
    yy, xx = np.mgrid[0:h:step, 0:w:step]
    u, v = xx.ravel() / w - 0.5, yy.ravel() / h - 0.5
    cols = [u ** i * v ** j for i in range(order + 1) for j in range(order + 1 - i)]
    A = np.stack(cols, axis=1)
    z = small.ravel().astype(np.float64)
    # start from the image's top band and sides (background in every bench view), then let
    # every pixel within 3 sigma of the field join
    sy, sx = yy.ravel(), xx.ravel()
    keep = (sy < 0.2 * h) | (((sx < 0.1 * w) | (sx > 0.9 * w)) & (sy < 0.7 * h))
    # the sides count only where they look like the top band: in a photo taken from above a
    # plate or table the lower sides are the plate's top, its front face and a dark table,
    # which would bend the field down into them (and make them background)
    top = z[sy < 0.2 * h]
    if len(top) >= 8:
        m_top = float(np.median(top))
        s_top = 1.4826 * float(np.median(np.abs(top - m_top))) + 1e-6
        keep &= (sy < 0.2 * h) | (np.abs(z - m_top) < max(6 * s_top, 0.15 * abs(m_top)))
    for _ in range(iters):
        coef = _lsq(A[keep], z[keep])
        r = z - A @ coef
        s = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep]))) + 1e-6
        new = np.abs(r - np.median(r[keep])) < 3 * s
        if new.sum() < 0.05 * len(z):
            break
        keep = new
    yyf, xxf = np.mgrid[0:h, 0:w].astype(np.float32)
    uf, vf = xxf / w - 0.5, yyf / h - 0.5
    field = np.zeros((h, w), np.float32)
    k = 0
    for i in range(order + 1):
        for j in range(order + 1 - i):
            field += np.float32(coef[k]) * uf ** i * vf ** j
            k += 1
    # a low-order field extrapolated far below its background can fall toward zero; no lamp
    # lights a bench at a tenth of its background, so the field stops there
    field = np.maximum(field, max(1.0, 0.1 * float(np.median(z[keep]))))
    rel = g / field - 1.0
    noise = float(1.4826 * np.median(np.abs(rel[::step, ::step].ravel()[keep])))
    return rel, noise


def difference_mask(image: np.ndarray, k_noise: float = 6.0, otsu_frac: float = 0.5):
    """Foreground mask of anything that differs from the (flat-fielded) background, in any
    colour channel: pale or coloured parts of an object count as well as dark ones.

    Each channel is flattened (``flatten_illumination``); the contrast is the largest absolute
    relative deviation over the channels. The threshold is a fraction of Otsu's split of that
    contrast (Otsu 1979), never below ``k_noise`` noise sigmas.
    Returns (mask bool, contrast, threshold).
    """
    chans = [image] if image.ndim == 2 else [image[..., i] for i in range(image.shape[2])]
    c = None
    noise = 0.0
    for ch in chans:
        rel, nz = flatten_illumination(ch)
        a = np.abs(rel)
        c = a if c is None else np.maximum(c, a)
        noise = max(noise, nz)
    cmax = max(float(c.max()), 1e-6)
    c8 = np.clip(c / cmax * 255, 0, 255).astype(np.uint8)
    t, _ = cv2.threshold(c8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    thr = max(otsu_frac * t / 255 * cmax, k_noise * noise)
    mask = c > thr
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN,
                            np.ones((3, 3), np.uint8)).astype(bool)
    return mask, c, thr


def object_mask(gray: np.ndarray, polarity: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Foreground mask robust to uneven lighting: flatten, then Otsu on the signed contrast.

    ``polarity`` +1 for objects brighter than the background, -1 darker, None to decide from
    the image (the sign of the larger tail of the contrast).
    Returns (mask bool, contrast image with the object positive, threshold on the contrast).
    """
    rel, noise = flatten_illumination(gray)
    if polarity is None:
        lo, hi = np.percentile(rel, [2, 98])
        polarity = 1 if hi > -lo else -1
    c = rel * polarity
    c8 = np.clip(c / max(float(c.max()), 1e-6) * 255, 0, 255).astype(np.uint8)
    t, _ = cv2.threshold(c8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    thr = max(t / 255 * float(c.max()), 4 * noise)
    mask = c > thr
    mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN,
                            np.ones((3, 3), np.uint8)).astype(bool)
    return mask, c, thr


def robust_line(x: np.ndarray, y: np.ndarray, k: float = 2.5):
    """Robust straight line y = a + b x: Theil-Sen start (breakdown 29 %, Sen 1968), then
    least squares on the points within k robust sigmas (MAD) of it.

    Returns (a, b, se_b, inlier mask).
    """
    # scipy.stats is imported here, not at module level: it costs ~0.8 s of CPU to import and
    # most users of this module (the pile photo) never call this function
    from scipy import stats
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    sub = slice(None, None, max(len(x) // 150, 1))   # Theil-Sen is O(n^2): a start only
    b, a, _, _ = stats.theilslopes(y[sub], x[sub])
    inl = np.ones(len(x), bool)
    se = math.nan
    for _ in range(3):
        r = y - (a + b * x)
        med = np.median(r[inl])
        s = 1.4826 * np.median(np.abs(r[inl] - med)) + 1e-9
        new = np.abs(r - med) < k * max(s, 0.1)
        if new.sum() < 3:
            break
        inl = new
        res = stats.linregress(x[inl], y[inl])
        a, b, se = res.intercept, res.slope, res.stderr
    return a, b, se, inl
