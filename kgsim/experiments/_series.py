"""Measurement bridges: from simulated motions to the quantities the lab measures.

Pure functions on arrays. Each applies the lab's definition (``docs/lab_format.md``) to a
simulated series, so a virtual trial and a measured one mean the same thing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from kgvision.errors import MeasurementFailure


@dataclass(frozen=True)
class BounceHeights:
    """Heights of one bounce, as the lab defines them (mm above the centroid at first contact)."""

    H0_mm: float
    H1_mm: float
    e: float
    t_contact_s: float
    t_apex_s: float
    height_mm: np.ndarray       # centroid height above its first-contact position, per sample


def bounce_heights(t_s, z_m, gap_m) -> BounceHeights | MeasurementFailure:
    """Bounce heights above the centroid at FIRST TOUCH (the smallest clearance reaching zero).

    Not the contract's definition: the lab and the DEM's records both take first contact where
    the fall and rebound parabolas meet (``kgsim.experiments.bounce.lab_analysis``,
    docs/lab_format.md); these heights are kept in a record's provenance (``first_touch``).

    Parameters
    ----------
    t_s : (T,) ndarray
        Sample times in s, from release (the first sample is the release, at rest).
    z_m : (T,) ndarray
        Height of the stalk's centre of mass in m (any fixed origin).
    gap_m : (T,) ndarray
        Smallest clearance between the stalk and the surface it falls on, in m; <= 0 in contact.

    Notes
    -----
    First contact is where ``gap`` first reaches 0, interpolated linearly between samples, and
    the centroid height there is the origin of heights: ``H0`` is the fall from release to that
    point and ``H1`` the highest point after the first bounce: the maximum between first
    contact and the moment the centroid, having risen, comes back down to the contact height
    (or the end of the series). ``e = sqrt(H1 / H0)`` is the paper's Eq. 3
    (from v = sqrt(2 g H) for the fall and the rise).
    """
    t = np.asarray(t_s, float)
    z = np.asarray(z_m, float)
    gap = np.asarray(gap_m, float)
    if not (t.shape == z.shape == gap.shape) or t.ndim != 1 or t.size < 3:
        return MeasurementFailure("bounce series: t, z and gap must be 1-D arrays of one length")
    hit = np.flatnonzero(gap <= 0.0)
    if hit.size == 0:
        return MeasurementFailure("the stalk never touched the surface")
    i = int(hit[0])
    if i == 0:
        return MeasurementFailure("the stalk touches the surface at release")
    # linear interpolation of the gap's zero crossing between samples i-1 and i
    w = gap[i - 1] / (gap[i - 1] - gap[i])
    t_c = t[i - 1] + w * (t[i] - t[i - 1])
    z_c = z[i - 1] + w * (z[i] - z[i - 1])
    h = (z - z_c) * 1e3
    H0 = float(h[0])
    after = np.arange(t.size) >= i
    # the apex: the centroid must have risen above its contact height, then fallen back to it
    above = after & (h > 0)
    if not above.any():
        return MeasurementFailure("the stalk did not rise above its first-contact height "
                                  "after the first contact")
    j0 = int(np.flatnonzero(above)[0])
    back = np.flatnonzero((np.arange(t.size) > j0) & (h <= 0))
    j1 = int(back[0]) if back.size else t.size
    k = j0 + int(np.argmax(h[j0:j1]))
    H1 = float(h[k])
    t_apex = float(t[k])
    if 0 < k < t.size - 1:
        # parabola through the three samples at the top (sub-sample apex)
        y0, y1, y2 = h[k - 1], h[k], h[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            d = 0.5 * (y0 - y2) / den
            H1 = float(y1 - 0.25 * (y0 - y2) * d)
            t_apex = float(t[k] + d * 0.5 * (t[k + 1] - t[k - 1]))
    if H0 <= 0:
        return MeasurementFailure("release is not above first contact")
    return BounceHeights(H0_mm=H0, H1_mm=H1, e=math.sqrt(max(H1, 0.0) / H0),
                         t_contact_s=float(t_c), t_apex_s=t_apex, height_mm=h)


def onset_of_sliding(t_s, angle_deg, slip_mm, threshold_mm: float = 0.5,
                     fit_mm: tuple = (0.01, 2.0)):
    """Plate angle at the onset of sliding.

    On a plane tilting at a constant rate past the friction angle, Coulomb sliding starts from
    rest with an acceleration growing linearly in time (a = g (sin a - mu cos a) ~ g rate
    (t - t0)), so the slip grows as (t - t0)^3 and ``slip^(1/3)`` is a straight line in t that
    crosses zero at the onset t0. The line is fitted to the samples with slip in ``fit_mm``
    (after the slip first exceeds ``threshold_mm``, so creep of the tangential springs before
    sliding is not mistaken for it); the angle is interpolated at t0. A threshold-only onset
    (the lab's "they begin to slide") lags by the time the slip needs to reach the threshold.

    Returns ``(t_onset_s, angle_deg)`` or a ``MeasurementFailure``.
    """
    t = np.asarray(t_s, float)
    a = np.asarray(angle_deg, float)
    s = np.asarray(slip_mm, float)
    k = np.flatnonzero(s >= threshold_mm)
    if k.size == 0:
        return MeasurementFailure(f"no sliding: the slip stayed under {threshold_mm} mm up to "
                                  f"{a[-1]:.2f} deg")
    i = int(k[0])
    if i == 0:
        return MeasurementFailure("the stalks slid from the start")
    # the sliding episode: back from the threshold crossing while the slip keeps decreasing,
    # forward while under fit_mm[1]
    j0 = i
    while j0 > 0 and s[j0 - 1] < s[j0] and s[j0 - 1] > fit_mm[0]:
        j0 -= 1
    j1 = i
    while j1 + 1 < len(s) and s[j1 + 1] <= fit_mm[1]:
        j1 += 1
    sel = np.arange(j0, j1 + 1)
    sel = sel[s[sel] > fit_mm[0]]
    if len(sel) >= 3:
        c = np.polyfit(t[sel], np.cbrt(s[sel]), 1)
        if c[0] > 0:
            t0 = -c[1] / c[0]
            if t[0] <= t0 <= t[i]:
                return float(t0), float(np.interp(t0, t, a))
    w = (threshold_mm - s[i - 1]) / (s[i] - s[i - 1])
    return float(t[i - 1] + w * (t[i] - t[i - 1])), float(a[i - 1] + w * (a[i] - a[i - 1]))


def disc_mask(xc_mm, zc_mm, r_mm, *, mm_per_px: float, x0_mm: float, z0_mm: float,
              width_px: int, height_px: int) -> np.ndarray:
    """Binary front view of spheres: the union of their projected discs.

    Parameters
    ----------
    xc_mm, zc_mm, r_mm : (N,) ndarray
        Projected centres (horizontal, vertical; mm) and radii (mm).
    x0_mm, z0_mm : float
        Physical position of the image's left edge and bottom edge (the plate level).
    Returns
    -------
    (height_px, width_px) bool ndarray, row 0 at the top (image y down), a pixel set when its
    centre lies inside a disc.
    """
    mask = np.zeros((height_px, width_px), bool)
    xc = (np.asarray(xc_mm, float) - x0_mm) / mm_per_px - 0.5      # column of the centre
    yc = (height_px - 0.5) - (np.asarray(zc_mm, float) - z0_mm) / mm_per_px  # row (y down)
    rr = np.asarray(r_mm, float) / mm_per_px
    _paint_discs(mask, xc, yc, rr)
    return mask


@njit(cache=True)
def _paint_discs(mask, xc, yc, rr):
    # a pixel (row y, column x) is set when (x - cx)^2 + (y - cy)^2 <= r^2, tested over each
    # disc's bounding box; the per-disc numpy form (np.ogrid) cost ~25 us a disc, 16 photos of
    # 2,864 discs a pile. Same arithmetic, so the same mask.
    h, w = mask.shape
    for k in range(xc.shape[0]):
        cx, cy, r = xc[k], yc[k], rr[k]
        c0 = max(int(math.floor(cx - r)), 0)
        c1 = min(int(math.ceil(cx + r)) + 1, w)
        r0 = max(int(math.floor(cy - r)), 0)
        r1 = min(int(math.ceil(cy + r)) + 1, h)
        r2 = r * r
        for y in range(r0, r1):
            dy = y - cy
            dy2 = dy * dy
            for x in range(c0, c1):
                dx = x - cx
                if dx * dx + dy2 <= r2:
                    mask[y, x] = True
