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
    """Plate angle at the onset of sliding: the instant the static friction is exceeded.

    The paper defines the friction angle as the inclination at which the stalks begin to
    slide, mu = tan(angle) (Eq. 1), the static friction being "the maximum static friction
    force" over the normal force: the onset is the instant the tangential load first exceeds
    the friction the contacts can hold. Up to that instant the slip is the elastic creep of
    the tangential springs (smooth, sub-micrometre, growing with the load); from it the
    pair accelerates. So the onset is where the slip leaves its creep trend, read on the
    record's own series:

    1. a first estimate from the slide (Coulomb sliding from rest on a plane tilting at a
       constant rate: a = g (sin a - mu cos a) grows linearly, the slip as (t - t0)^3, so
       ``slip^(1/3)`` is a line in t; fitted to the samples with slip in ``fit_mm`` after the
       slip first exceeds ``threshold_mm``, so creep is not mistaken for sliding). A DEM slide
       starts more smoothly than the rigid law (its contacts give way over some 20-30 ms),
       so this line crosses zero some 25 ms after the load exceeds the friction;
    2. the creep's rate: the median slip rate between two and one slide times (threshold
       crossing minus the first estimate) before the first estimate;
    3. the onset: the slip rate's excess over the creep's, followed back from the first
       estimate to where it last was under ``eps`` (5e-3 mm/s, or three times the creep's
       largest excess where that is larger), and its growth from there (a power law
       A (t - t0)^p fitted to the samples with excess from ``eps`` to ``30 eps``) extrapolated
       to zero. On kgsim's quick slopes the angle lands 0.015-0.025 deg under atan(mu_s)
       (one sample of the 200 Hz series is 0.015 deg at 3 deg/s), where the rule of step 1
       read 0.075 deg over it.

    Where the series allows none of this (too short a creep, no clean departure), the first
    estimate is returned; without a slide of the cube-root law, the threshold crossing.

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
                t1 = _departure(t, s, t0, t[i] - t0)
                t_on = t0 if t1 is None else t1
                return float(t_on), float(np.interp(t_on, t, a))
    w = (threshold_mm - s[i - 1]) / (s[i] - s[i - 1])
    return float(t[i - 1] + w * (t[i] - t[i - 1])), float(a[i - 1] + w * (a[i] - a[i - 1]))


def _departure(t, s, t_first, slide_s, eps_min_mm_s: float = 5e-3):
    """Where the slip leaves its creep (``onset_of_sliding`` steps 2-3), on the slip's rate:
    the creep's rate is under 1e-3 mm/s and changes in small steps as single contacts give
    way (so a displacement trend fitted over a window bends), the slide's grows from zero
    at the onset. None where the series does not show it cleanly."""
    from scipy.optimize import least_squares

    tm = 0.5 * (t[1:] + t[:-1])
    v = np.diff(s) / np.diff(t)
    cw = (tm >= t_first - 2.0 * slide_s) & (tm <= t_first - slide_s)
    if cw.sum() < 5:
        return None
    vc = float(np.median(v[cw]))
    xv = v - vc
    eps = max(eps_min_mm_s, 3.0 * float(np.max(np.abs(xv[cw]))))
    j = int(np.searchsorted(tm, t_first))
    j = min(max(j, 1), len(tm) - 1)
    if xv[j] <= eps:
        # the rate is still under eps at the first estimate: forward to where it is not
        up = np.flatnonzero((np.arange(len(tm)) > j) & (xv > eps))
        if up.size == 0:
            return None
        j = int(up[0])
    while j > 0 and xv[j - 1] > eps:
        j -= 1
    if j == 0 or tm[j] < t_first - slide_s:
        return None
    te = tm[j - 1] + (eps - xv[j - 1]) / (xv[j] - xv[j - 1]) * (tm[j] - tm[j - 1])
    # the rate's growth from eps to 30 eps (a power of the time since the onset: 1 for a
    # jump of the acceleration, 2 for the rigid law's linear growth), extrapolated to zero
    g = np.arange(j, len(tm))
    g = g[(xv[g] >= eps) & (xv[g] <= 30.0 * eps)]
    g = g[g - j == np.arange(len(g))]            # the run of samples right after j
    if len(g) >= 4:
        dt = float(np.median(np.diff(t)))

        def res(q):
            return q[0] + q[1] * np.log(np.maximum(tm[g] - q[2], 1e-12)) - np.log(xv[g])
        sol = least_squares(res, [math.log(eps / dt), 1.5, te - 0.5 * dt],
                            bounds=([-np.inf, 0.5, te - 10 * dt], [np.inf, 4.0, te]))
        if sol.success:
            return float(sol.x[2])
    return float(te)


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
