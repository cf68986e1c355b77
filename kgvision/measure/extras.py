"""Observables beyond the paper's, from a measured trial's series: one function for a lab
trial (its tracked series) and a simulated one (the DEM's exact series seen by the ideal
camera, ``pipelines.campaign.observables``), so both sides measure the same thing.

Bounce (from the centroid's height ``h`` (mm above the first contact), its horizontal
position ``x`` (mm, the camera's plane) and the axis angle ``a`` (deg) per frame time ``t``):

* ``release_tilt_deg``: the stalk's axis angle to the horizontal in the fall, folded to
  0-90 deg (an axis has no head; a mirror image bounces alike). A stalk released at rest falls
  without turning, so its angle over the fall (frames above half the release height, before the
  first contact) is its tilt at the impact; the median resists a frame where the silhouette
  merged with the background (the same frames as ``pipelines.lab_bench.release_tilts``);
* ``rebound_vx_mps``: the centroid's horizontal speed in the rebound flight (absolute, m/s),
  the slope of a least-squares line through ``x(t)`` from 10 ms after the first contact to the
  apex (no horizontal force acts in free flight; drag over 0.2 s is below 1 %). A tilted stalk
  hits with one end: the tangential impulse (friction, restitution of the end) throws it
  sideways, so its speed weighs the contact's tangential part against the normal one;
* ``H2_mm``, ``e2``: the second bounce. The track from the first apex on is the track of a
  stalk released at rest at that apex (its vertical speed is zero there), so the lab's bounce
  analysis (``kgvision.measure.bounce.analyse_track``) applied to it from the apex on gives
  the fall ``H1'`` from the first apex to the second contact, the rebound ``H2_mm`` from
  the second contact to the second apex and ``e2 = sqrt(H2 / H1')`` with the same parabola
  construction, thresholds and flags as the first bounce. A second bounce whose analysis
  marks it not measurable (``no_free_rebound``, ``long_contact``) or that is not in the
  recording has no value (NaN) and its reason.

Physics bounds (a value they rule out is not a measurement: NaN with the reason in
``reasons``): ``e2 <= 1``: the second impact cannot return more height than the fall from
the apex plus what the stalk's spin holds; for a 24 x 18 mm stalk at 1000 deg/s the spin's
energy, ``I w^2 / 2`` with ``I = m (L^2/12 + r^2/4)`` (a solid cylinder), is the energy of
a 1 mm fall, within the e2 uncertainty of a 50 mm fall, so e2 > 1 is the track of another
event (the other end of a tumbling stalk, a bounce off the row's neighbour) not a rebound.
"""
from __future__ import annotations

import math

import numpy as np

MIN_POINTS = 4
RISE_MM, RISE_S = 2.0, 0.03     # a rebound rises 2 mm within 30 ms of the contact
AFTER_CONTACT_S = 0.010         # the rebound flight is taken from 10 ms after the contact

BOUNCE_EXTRAS = ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2")


def contact_apex(t, h):
    """Indices ``(i_low, i_apex)`` into the time-sorted, finite series: the first contact
    (the first minimum after the release followed by a rise of at least ``RISE_MM`` within
    ``RISE_S``: a rebound) and the apex (the highest point before the stalk is back at that
    height, the second contact); ``None`` where the series shows no bounce."""
    t, h = np.asarray(t, float), np.asarray(h, float)
    if len(h) < MIN_POINTS:
        return None
    i0 = int(np.argmax(h[: max(1, len(h) // 2)]))
    i_low = None
    for i in range(i0, len(h)):
        w = (t > t[i]) & (t <= t[i] + RISE_S)
        if w.any() and h[i] <= h[i:][: max(1, w.sum())].min() and h[w].max() > h[i] + RISE_MM:
            i_low = i
            break
    if i_low is None:
        return None
    back = np.flatnonzero((t > t[i_low] + RISE_S) & (h <= h[i_low] + 0.5))
    j = int(back[0]) if len(back) else len(h)
    return i_low, i_low + int(np.argmax(h[i_low:j]))


def release_tilt(t, h, a, i_low):
    """``(tilt_deg, u)``: the axis angle over the fall folded to 0-90 deg (its median over
    the fall's frames above half the release height) and its standard uncertainty (the
    median's, 1.2533 MAD-sigma / sqrt(n), at least 0.1 deg: the axis of a silhouette)."""
    h, a = np.asarray(h, float), np.asarray(a, float)
    sel = (np.arange(len(h)) < i_low) & np.isfinite(a) & (h > 0.5 * np.nanmax(h[:i_low + 1]))
    if sel.sum() < 3:
        return math.nan, math.nan
    ang = np.abs((a[sel] + 90.0) % 180.0 - 90.0)
    med = float(np.median(ang))
    sig = 1.4826 * float(np.median(np.abs(ang - med)))
    return med, max(1.2533 * sig / math.sqrt(len(ang)), 0.1)


def rebound_vx(t, x, t_contact, t_apex):
    """``(|vx| m/s, u)``: the slope of a line through ``x(t)`` (mm) in the rebound flight and
    its standard error (the scale's own uncertainty is added by the caller)."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    sel = (t >= t_contact + AFTER_CONTACT_S) & (t <= t_apex) & np.isfinite(x)
    if sel.sum() < MIN_POINTS:
        return math.nan, math.nan
    tt, xx = t[sel], x[sel]
    A = np.column_stack([tt - tt.mean(), np.ones(len(tt))])
    c, res, *_ = np.linalg.lstsq(A, xx, rcond=None)
    dof = max(len(tt) - 2, 1)
    s2 = float(np.sum((xx - A @ c) ** 2)) / dof
    se = math.sqrt(s2 / max(float(np.sum((tt - tt.mean()) ** 2)), 1e-12))
    return abs(float(c[0])) / 1000.0, se / 1000.0


def second_bounce(t, h, i_apex, mm_per_px: float, fps: float):
    """The second bounce by the lab's analysis of the track from the first apex on.
    Returns ``(H1p_mm, H2_mm, H2_mm_u, e2, e2_u, reason)``; NaNs and the reason (a string)
    where it is not measured."""
    from kgvision.measure.bounce import NOT_MEASURABLE_FLAGS, Detection, Track, analyse_track
    nan6 = (math.nan,) * 5
    t, h = np.asarray(t, float), np.asarray(h, float)
    i0 = max(int(i_apex) - 2, 0)
    if len(h) - i0 < 20:
        return nan6 + ("second bounce not in the recording",)
    tr = Track()
    row0 = 1000.0
    for hi in h[i0:]:
        ok = bool(np.isfinite(hi))
        tr.add(Detection(ok, 500.0 if ok else math.nan,
                         row0 - hi / mm_per_px if ok else math.nan, 100.0 if ok else 0.0,
                         0.0, 48.0, False))
    rec = analyse_track(tr, fps, mm_per_px)
    if not rec:
        return nan6 + (f"second bounce: {rec.message}",)
    bad = [f for f in rec.flags if f in NOT_MEASURABLE_FLAGS]
    if bad:
        return nan6 + (f"second bounce not measurable ({', '.join(bad)})",)
    if "release_not_seen" in rec.flags:
        return nan6 + ("second bounce: the first apex is not in the recording",)
    e2 = float(rec.e)
    if e2 > 1.0:
        return nan6 + (f"physically impossible second bounce: e2 = {e2:.3f} > 1 (rebound "
                       f"{rec.H1_mm:.1f} mm after a fall of {rec.H0_mm:.1f} mm from the "
                       "first apex): not the rebound of the second impact",)
    if not (rec.H1_mm > 0 and rec.H0_mm > 0):
        return nan6 + ("second bounce: heights not positive",)
    return (float(rec.H0_mm), float(rec.H1_mm), float(rec.H1_mm_u), e2, float(rec.e_u), "")


def bounce_extras(t_s, height_mm, x_mm, orientation_deg, mm_per_px: float,
                  mm_per_px_u: float = 0.0) -> dict:
    """``release_tilt_deg``, ``rebound_vx_mps``, ``H2_mm``, ``e2`` with their ``_u`` (one
    standard uncertainty) and ``reasons`` (observable -> why it has no value) from a bounce's
    series on a common frame clock ``t_s`` (NaN heights where the stalk is not seen whole).
    ``mm_per_px``: the scale the heights were measured at (the analysis' noise floor in px)."""
    out = {k: math.nan for k in BOUNCE_EXTRAS}
    out.update({k + "_u": math.nan for k in BOUNCE_EXTRAS})
    reasons = {}
    out["reasons"] = reasons
    if t_s is None or height_mm is None:
        reasons.update({k: "no series" for k in BOUNCE_EXTRAS})
        return out
    t = np.asarray(t_s, float)
    h = np.asarray(height_mm, float)
    x = np.asarray(x_mm, float) if x_mm is not None else np.full(len(t), math.nan)
    a = (np.asarray(orientation_deg, float) if orientation_deg is not None
         else np.full(len(t), math.nan))
    order = np.argsort(t, kind="stable")
    t, h, x, a = t[order], h[order], x[order], a[order]
    ok = np.isfinite(h)
    tf, hf, xf, af = t[ok], h[ok], x[ok], a[ok]
    ev = contact_apex(tf, hf)
    if ev is None:
        reasons.update({k: "no bounce in the series" for k in BOUNCE_EXTRAS})
        return out
    i_low, i_apex = ev
    out["release_tilt_deg"], out["release_tilt_deg_u"] = release_tilt(tf, hf, af, i_low)
    if not math.isfinite(out["release_tilt_deg"]):
        reasons["release_tilt_deg"] = "fewer than 3 frames of the fall with an axis angle"
    vx, vx_u = rebound_vx(tf, xf, float(tf[i_low]), float(tf[i_apex]))
    rel = mm_per_px_u / mm_per_px if mm_per_px > 0 and math.isfinite(mm_per_px_u) else 0.0
    out["rebound_vx_mps"], out["rebound_vx_mps_u"] = vx, math.hypot(vx_u, vx * rel)
    if not math.isfinite(vx):
        reasons["rebound_vx_mps"] = "fewer than 4 frames of the rebound with a position"
    # the second bounce on the full clock (NaN where not seen), from the first apex's frame
    fps = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else math.nan
    j_apex = int(np.flatnonzero(ok)[i_apex])
    _h1p, H2, H2_u, e2, e2_u, why = second_bounce(t, h, j_apex, mm_per_px, fps)
    out["H2_mm"], out["e2"], out["e2_u"] = H2, e2, e2_u
    out["H2_mm_u"] = math.hypot(H2_u, H2 * rel) if math.isfinite(H2) else math.nan
    if why:
        reasons["H2_mm"] = reasons["e2"] = why
    return out


def with_bounce_extras(rec):
    """A measured bounce record with its extra observables (``bounce_extras`` on its own
    series, at its scale); the reasons for those without a value in
    ``provenance["extras_reasons"]``. A failure passes through."""
    if not rec or getattr(rec, "test", "") != "bounce" or rec.t_s is None:
        return rec
    ex = bounce_extras(rec.t_s, rec.height_mm, rec.x_mm, rec.orientation_deg, rec.mm_per_px,
                       rec.mm_per_px_u if math.isfinite(rec.mm_per_px_u) else 0.0)
    kw = {k: ex[k] for k in BOUNCE_EXTRAS} | {k + "_u": ex[k + "_u"] for k in BOUNCE_EXTRAS}
    return rec.replace(**kw, provenance=dict(rec.provenance) | {
        "extras_reasons": dict(ex["reasons"])})


# ---------------------------------------------------------------------------------------
# Pile: the silhouette's shape beyond its flank angles

FLANK_LEVELS = (25, 50, 75)            # % of the pile's height
BASE_LEVEL = 0.10                      # the base width is taken at 10 % of the height
PILE_SHAPE = ("height_mm", "base_width_mm", "height_ratio") + tuple(
    f"flank_{side}_h{q}_mm" for side in ("left", "right") for q in FLANK_LEVELS)
PILE_EXTRAS = PILE_SHAPE + ("funnel_empty_s",)


def _span(x, h, level):
    """Outermost columns (left, right) where the silhouette reaches ``level``."""
    i = np.flatnonzero(h >= level)
    return (float(x[i[0]]), float(x[i[-1]])) if len(i) else (math.nan, math.nan)


def pile_shape(x, h, unit_mm: float = math.nan, pixel_mm: float = math.nan,
               scale_u_rel: float = 0.0):
    """The pile's shape from its silhouette's height profile ``h(x)`` (the profile
    ``measure_pile`` leaves: the opened silhouette filled below its top edge, one value per
    pixel column; x and h in units of ``unit_mm`` mm, columns ``pixel_mm`` mm wide):

    * ``height_mm``: the silhouette's highest point above the plate;
    * ``base_width_mm``: its width where it stands ``BASE_LEVEL`` (10 %) of the height above
      the plate (above the loose stalks at the toe, one stalk thick);
    * ``height_ratio``: height over the half width at 15 % of the height (scale-free:
      ``pipelines.campaign.stacking.height_ratio``, the same numbers);
    * the flank profile, both sides: ``flank_{left,right}_h{25,50,75}_mm``, the horizontal
      distance from the pile's axis (the middle of the base width) to the outermost edge of
      the silhouette at 25, 50 and 75 % of the height.

    The mm values need the scale (``unit_mm``; NaN without it), the ratio does not. Returns
    ``(values, uncertainties, reason)``: uncertainties are the pixel's (each edge and the top
    and base rows read to +-0.5 px, uniform: ``pixel_mm / sqrt(12)`` each) combined with the
    scale's relative uncertainty; ``reason`` is non-empty where physics rules the silhouette
    out (a height or width not above zero)."""
    vals = {k: math.nan for k in PILE_SHAPE}
    us = {k: math.nan for k in PILE_SHAPE}
    if x is None or h is None or len(h) < 3:
        return vals, us, "no silhouette profile"
    x, h = np.asarray(x, float), np.asarray(h, float)
    top = float(np.max(h))
    if not top > 0:
        return vals, us, f"physically impossible pile: height {top:g} <= 0"
    q = 1.0 / math.sqrt(12.0)
    xl, xr = _span(x, h, BASE_LEVEL * top)
    axis = 0.5 * (xl + xr)
    a15 = _span(x, h, 0.15 * top)
    half15 = 0.5 * (a15[1] - a15[0]) if math.isfinite(a15[0]) else math.nan
    vals["height_ratio"] = top / half15 if half15 > 0 else math.nan
    if math.isfinite(pixel_mm) and math.isfinite(unit_mm) and half15 > 0:
        # top and base rows; two edges of the half width (in units of the profile)
        u_top, u_half = math.sqrt(2) * q * pixel_mm / unit_mm, q * pixel_mm / unit_mm
        vals_r = vals["height_ratio"]
        us["height_ratio"] = vals_r * math.hypot(u_top / top, u_half / half15)
    if not (math.isfinite(unit_mm) and unit_mm > 0):
        return vals, us, ""
    px = pixel_mm if math.isfinite(pixel_mm) else unit_mm
    vals["height_mm"] = top * unit_mm
    vals["base_width_mm"] = (xr - xl) * unit_mm + px
    if not vals["base_width_mm"] > 0:
        return ({k: math.nan for k in PILE_SHAPE}, us,
                f"physically impossible pile: base width {vals['base_width_mm']:g} mm <= 0")
    us["height_mm"] = math.hypot(math.sqrt(2) * q * px, vals["height_mm"] * scale_u_rel)
    us["base_width_mm"] = math.hypot(math.sqrt(2) * q * px, vals["base_width_mm"] * scale_u_rel)
    for lv in FLANK_LEVELS:
        l_, r_ = _span(x, h, lv / 100.0 * top)
        for side, d in (("left", axis - l_), ("right", r_ - axis)):
            k = f"flank_{side}_h{lv}_mm"
            # the outermost column's outer half: an edge is a pixel's boundary
            vals[k] = d * unit_mm + 0.5 * px
            # the edge, the axis (two base edges, halved) and the scale
            us[k] = math.hypot(q * px * math.sqrt(1.5), vals[k] * scale_u_rel)
    return vals, us, ""


def with_pile_extras(rec, mm_per_px: float = math.nan, mm_per_px_u: float = 0.0,
                     funnel=None):
    """A measured pile record with its shape (``pile_shape`` of its px profile at the
    photo's ``mm_per_px``; the mm values NaN without one) and, where ``funnel`` (a
    ``(seconds, u)`` pair from ``kgvision.measure.funnel``) is given, ``funnel_empty_s``.
    A silhouette physics rules out is a failure with its reason."""
    from kgvision.errors import MeasurementFailure
    if not rec or getattr(rec, "test", "") != "pile":
        return rec
    s = float(mm_per_px)
    rel = (mm_per_px_u / s) if math.isfinite(s) and s > 0 and math.isfinite(mm_per_px_u) else 0.0
    vals, us, why = pile_shape(rec.profile_x, rec.profile_h, s, s, rel)
    if why.startswith("physically impossible"):
        return MeasurementFailure(why, rec.run_id, {"record": rec})
    kw = dict(vals) | {k + "_u": v for k, v in us.items()}
    if funnel is not None:
        kw["funnel_empty_s"], kw["funnel_empty_s_u"] = (float(funnel[0]), float(funnel[1]))
    return rec.replace(**kw)
