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
RISE_MM, RISE_S = 2.0, 0.03     # a rise of 2 mm within 30 ms (and 2.5 frames): a rebound
AFTER_CONTACT_S = 0.010         # the rebound flight is taken from 10 ms after the contact
CENTROID_BIAS_PX = 0.04         # as kgvision.measure.bounce.analyse_track
WANDER_FACTOR = 4.0             # as analyse_track's wander_factor
OFF_PLATE_MM = 20.0             # below the first contact by more: the stalk left the plate

# the silhouette axis' bias per drop: 0.64 deg rms over the drops of a DEM-made lab
# (docs/vision.md, "Observables beyond the paper's")
TILT_U_DEG = 0.7
BOUNCE_EXTRAS = ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2")


def rise_window_s(t) -> float:
    """The time within which a rebound must rise ``RISE_MM`` after the contact: ``RISE_S``
    (30 ms, a stalk's rebound at high speed) and at least 2.5 frame intervals of the series,
    so that at a low frame rate (a phone's 30 fps: 33 ms between frames) two frames after
    the contact are in it; with a fixed 30 ms no frame after the contact was, and a 30 fps
    drop showed "no bounce"."""
    t = np.asarray(t, float)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return max(RISE_S, 2.5 * dt) if math.isfinite(dt) else RISE_S


def contact_apex(t, h):
    """Indices ``(i_low, i_apex)`` into the time-sorted, finite series: the first contact
    (the first minimum after the release followed by a rise of at least ``RISE_MM`` within
    ``rise_window_s(t)``: a rebound) and the apex (the highest point before the stalk is
    back at that height, the second contact); ``None`` where the series shows no bounce."""
    t, h = np.asarray(t, float), np.asarray(h, float)
    if len(h) < MIN_POINTS:
        return None
    rise_s = rise_window_s(t)
    i0 = int(np.argmax(h[: max(1, len(h) // 2)]))
    i_low = None
    for i in range(i0, len(h)):
        w = (t > t[i]) & (t <= t[i] + rise_s)
        if w.any() and h[i] <= h[i:][: max(1, w.sum())].min() and h[w].max() > h[i] + RISE_MM:
            i_low = i
            break
    if i_low is None:
        return None
    back = np.flatnonzero((t > t[i_low] + rise_s) & (h <= h[i_low] + 0.5))
    j = int(back[0]) if len(back) else len(h)
    return i_low, i_low + int(np.argmax(h[i_low:j]))


def release_tilt(t, h, a, i_low):
    """``(tilt_deg, u)``: the axis angle over the fall folded to 0-90 deg (its median over
    the fall's frames above half the release height) and its standard uncertainty: the
    median's (1.2533 MAD-sigma / sqrt(n)) and, in quadrature, a type-B ``TILT_U_DEG`` for the
    silhouette's axis lying off the stalk's by an amount that stays through the fall (its
    shading, the coordinate paper's lines across it), which no frame-to-frame scatter shows."""
    h, a = np.asarray(h, float), np.asarray(a, float)
    sel = (np.arange(len(h)) < i_low) & np.isfinite(a) & (h > 0.5 * np.nanmax(h[:i_low + 1]))
    if sel.sum() < 3:
        return math.nan, math.nan
    ang = np.abs((a[sel] + 90.0) % 180.0 - 90.0)
    med = float(np.median(ang))
    sig = 1.4826 * float(np.median(np.abs(ang - med)))
    return med, math.hypot(1.2533 * sig / math.sqrt(len(ang)), TILT_U_DEG)


def fall_drift(t, h, x, i_low):
    """``(k, se)``: the slope of x (mm) against the height h (mm) over the free fall (the
    frames before the first contact, below 95 % and above 5 % of the release height), a
    least-squares line with its standard error; ``(0, 0)`` with fewer than MIN_POINTS frames
    or no height span."""
    t, h, x = (np.asarray(v, float) for v in (t, h, x))
    top = float(np.nanmax(h[:i_low + 1])) if i_low >= 0 else math.nan
    sel = (np.arange(len(h)) < i_low) & np.isfinite(x) & np.isfinite(h)
    if not math.isfinite(top) or top <= 0:
        return 0.0, 0.0
    sel &= (h < 0.95 * top) & (h > 0.05 * top)
    if sel.sum() < MIN_POINTS:
        return 0.0, 0.0
    hh, xx = h[sel], x[sel]
    sxx = float(np.sum((hh - hh.mean()) ** 2))
    if sxx <= 0:
        return 0.0, 0.0
    k = float(np.sum((hh - hh.mean()) * (xx - xx.mean())) / sxx)
    res = xx - xx.mean() - k * (hh - hh.mean())
    s2 = float(np.sum(res ** 2)) / max(len(hh) - 2, 1)
    return k, math.sqrt(s2 / sxx)


def rebound_vx(t, x, t_contact, t_apex):
    """``(|vx| m/s, u)``: the slope of a line through ``x(t)`` (mm) in the rebound flight and
    its standard error (the scale's and the centroid bias' are added by the caller)."""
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
    after = h[i0:]
    if np.isfinite(after).any() and np.nanmin(after) < -OFF_PLATE_MM:
        # below the first contact's level by more than any tilt explains (a 24 mm stalk's
        # centroid rises and falls by half its length with the tilt): off the plate
        return nan6 + (f"the stalk falls {-np.nanmin(after):.0f} mm below the first contact's "
                       "level after its apex: it left the plate before a second contact",)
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
                  mm_per_px_u: float = 0.0, centroid_offset_px: float = CENTROID_BIAS_PX) -> dict:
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
    # the image's vertical against gravity: a drop released from rest falls along gravity, so
    # the fall's drift across the rows per mm of height (k) is the camera's roll (or the
    # grid's turn) seen in the track. In the rebound that roll turns the vertical rise into an
    # apparent horizontal speed k dh/dt (0.8 deg of roll and a 0.8 m/s rise: 11 mm/s), so the
    # rebound's x is taken less k h, and k's standard error enters the u through the rise
    k, k_se = fall_drift(tf, hf, xf, i_low)
    vx, vx_u = rebound_vx(tf, xf - k * hf, float(tf[i_low]), float(tf[i_apex]))
    # the line's standard error from its own residuals has n - 2 degrees of freedom: at a
    # phone's 30 fps four to seven rebound frames, two to five, and an sd from so few is
    # often far below the noise (its chi-square spread). The same centroid noise shows in
    # every frame of the track: its third differences (zero for free flight, 20 sigma^2 for
    # white noise; robust sd, the contact's kink left out by the median) estimate it with
    # many degrees of freedom, and the larger of the two standard errors is taken
    sel = (tf >= float(tf[i_low]) + AFTER_CONTACT_S) & (tf <= float(tf[i_apex])) & np.isfinite(xf)
    xx = xf[np.isfinite(xf)]
    if math.isfinite(vx) and len(xx) >= 8:
        d3 = np.diff(xx, 3)
        sig = 1.4826 * float(np.median(np.abs(d3 - np.median(d3)))) / math.sqrt(20.0)
        sxx = float(np.sum((tf[sel] - tf[sel].mean()) ** 2))
        if sxx > 0:
            vx_u = max(vx_u, sig / math.sqrt(sxx) / 1000.0)
    rise = (float(hf[i_apex] - hf[i_low]) / float(tf[i_apex] - tf[i_low]) / 1000.0
            if tf[i_apex] > tf[i_low] else 0.0)
    vx_u = math.hypot(vx_u, k_se * rise)
    rel = mm_per_px_u / mm_per_px if mm_per_px > 0 and math.isfinite(mm_per_px_u) else 0.0
    # type B: the silhouette's centroid off the stalk's by up to CENTROID_BIAS_PX, an amount
    # that turns with the stalk (kgvision.measure.bounce.analyse_track's centroid_bias_px):
    # two independent offsets at the ends of the flight's span
    span = float(tf[i_apex] - tf[i_low]) - AFTER_CONTACT_S
    u_bias = (math.sqrt(2) * centroid_offset_px * mm_per_px / span / 1000.0
              if span > 0 and math.isfinite(mm_per_px) else 0.0)
    out["rebound_vx_mps"] = vx
    out["rebound_vx_mps_u"] = math.sqrt(vx_u ** 2 + u_bias ** 2 + (vx * rel) ** 2)
    if not math.isfinite(vx):
        reasons["rebound_vx_mps"] = "fewer than 4 frames of the rebound with a position"
    # the second bounce on the full clock (NaN where not seen), from the first apex's frame
    fps = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else math.nan
    j_apex = int(np.flatnonzero(ok)[i_apex])
    h1p, H2, H2_u, e2, e2_u, why = second_bounce(t, h, j_apex, mm_per_px, fps)
    out["H2_mm"], out["e2"], out["e2_u"] = H2, e2, e2_u
    # the second bounce's fall (first apex to second contact): its e2 = sqrt(H2 / H1p), and a
    # comparison propagates the second contact's height through both (as the first's)
    out["H1p_mm"] = h1p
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
    # the centroid's offset as the bounce's own u sizes it from the run's wander in the
    # rebound (analyse_track: hypot(centroid_bias_px, wander_factor * wander)), the same
    # silhouette across the rows as along them
    wander = (rec.provenance or {}).get("centroid_wander_px") or (0.0, 0.0)
    off = math.hypot(CENTROID_BIAS_PX, WANDER_FACTOR * float(wander[-1]))
    ex = bounce_extras(rec.t_s, rec.height_mm, rec.x_mm, rec.orientation_deg, rec.mm_per_px,
                       rec.mm_per_px_u if math.isfinite(rec.mm_per_px_u) else 0.0, off)
    withheld = (rec.provenance or {}).get("axis_withheld")
    if withheld:
        # the analysis withheld the axis (kgvision.measure.bounce.ROUND_ELONGATION): say why
        ex["reasons"]["release_tilt_deg"] = withheld
    kw = {k: ex[k] for k in BOUNCE_EXTRAS} | {k + "_u": ex[k + "_u"] for k in BOUNCE_EXTRAS}
    return rec.replace(**kw, provenance=dict(rec.provenance) | {
        "extras_reasons": dict(ex["reasons"]), "second_fall_mm": ex.get("H1p_mm", math.nan)})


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


EDGE_BAND = 0.125       # rows within +-12.5 % of the height around a level
# rows either side of a level whose edges bound it, in units of the level's own u (the
# height's, HEIGHT_U_PX): the level is read to that, so the edge can lie on any row the level
# may be on, ~1.2 px. (Three rows either side made the flanks' u four to eight times their
# errors on DEM piles photographed by two cameras: a flank's bumps were counted as if the
# level could move three rows.)
TERRACE_PX = 3.0
EDGE_QUANTILE = 0.10    # an inner quantile: what sticks out of a pile sticks out only outward
# the height's reading, px: the plate's surface anywhere in its first row (uniform,
# kgvision.measure.pile.SURFACE_U_PX) and the top's sub-pixel row from one pixel's contrast
# (0.25 px: its spread about the rendered top over the 30 columns about the peak of twelve
# DEM-pile photos at 0.30 and 0.65 mm/px, 0.06-0.34 px), in quadrature
HEIGHT_U_PX = math.hypot(1.0 / math.sqrt(12.0), 0.25)


def _edge(x, h, level, top, side: str, px_units: float):
    """``(edge, u)``: where the flank ``side`` crosses ``level``, in the profile's units.

    The outermost edge of the silhouette in every pixel row within ``EDGE_BAND`` of the
    height around the level (the outer boundary of the outermost column that reaches the
    row), and through them the quantile line with a tenth of the edges inward of it
    (``kgvision.measure.pile._quantile_line``, the flank fit's; Koenker & Bassett 1978),
    evaluated at the level: a stalk end that sticks out of the flank moves it little, where
    the outermost edge of the level's own row would jump by the stalk's length. ``u``: the
    line's standard error at the level (iid form, Koenker 2005 sec. 3.2; the residuals'
    spread, never below a whole-column edge's 1/sqrt(12) px, carries the edges' reading),
    the level's own uncertainty (the height's, ``HEIGHT_U_PX``) carried along the flank by its
    run over rise, and where a terrace crosses the level (the rows within ``TERRACE_PX`` level u of it
    end far apart about the line: a layer of stalks, a shoulder) the range of those edges
    about the line as a uniform spread, in quadrature. (It held half a pixel for the edge's
    reading beside the standard error, and 0.7 px for the level, while the top was read to
    whole rows: on DEM piles photographed by two cameras the flanks' and base's u were two to
    four times their errors.)"""
    from kgvision.measure.pile import _quantile_line
    z = np.arange(max(level - EDGE_BAND * top, 0.5 * px_units),
                  min(level + EDGE_BAND * top, top) + 1e-9, px_units)
    left = side == "left"
    e = []
    for zi in z:
        i = np.flatnonzero(h >= zi)
        e.append(x[i[0]] - 0.5 * px_units if left else x[i[-1]] + 0.5 * px_units)
    e = np.asarray(e, float)
    if len(z) < 4:
        return (float(e[len(e) // 2]) if len(e) else math.nan), px_units
    zs, es = z / px_units, e / px_units           # in pixels: the loss is rounded over 0.5 px
    a, b, _se_b, _w = _quantile_line(zs, es, 1 if left else -1, EDGE_QUANTILE, 0.5)
    lv = level / px_units
    r = es - (a + b * zs)
    sig = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), 1.0 / math.sqrt(12.0))
    from scipy.stats import norm
    zq = float(norm.ppf(1.0 - EDGE_QUANTILE))      # the normal quantile of the line's tau
    f0 = math.exp(-0.5 * zq * zq) / (math.sqrt(2 * math.pi) * sig)
    zc = zs - zs.mean()
    se = math.sqrt(EDGE_QUANTILE * (1 - EDGE_QUANTILE)) / f0 * math.sqrt(
        1.0 / len(zs) + (lv - zs.mean()) ** 2 / max(float(zc @ zc), 1e-9))
    # a terrace at the level (a layer of stalks, a shoulder): the rows within TERRACE_PX
    # of it end far apart about the line, and the level's edge is anywhere between (uniform
    # over their range)
    near = np.abs(zs - lv) <= TERRACE_PX * HEIGHT_U_PX
    spread = float(np.ptp(r[near])) if near.sum() > 1 else 0.0     # about the line
    u = math.sqrt(se * se + (HEIGHT_U_PX * b) ** 2 + spread ** 2 / 12.0)
    return float((a + b * lv) * px_units), u * px_units


def pile_shape(x, h, unit_mm: float = math.nan, pixel_mm: float = math.nan,
               scale_u_rel: float = 0.0):
    """The pile's shape from its silhouette's height profile ``h(x)`` (the profile
    ``measure_pile`` leaves: the opened silhouette filled below its top edge, one value per
    pixel column; x and h in units of ``unit_mm`` mm, columns ``pixel_mm`` mm wide):

    * ``height_mm``: the silhouette's highest point above the plate;
    * ``base_width_mm``: its width where it stands ``BASE_LEVEL`` (10 %) of the height above
      the plate (above the loose stalks at the toe, one stalk thick);
    * ``height_ratio``: height over the half width at 15 % of the height (scale-free);
    * the flank profile, both sides: ``flank_{left,right}_h{25,50,75}_mm``, the horizontal
      distance from the pile's axis (the middle of the base width) to the flank at 25, 50
      and 75 % of the height.

    Each width and distance is between flank edges at a level (``_edge``: a local quantile
    line through the rows' outermost edges, robust to stalk ends sticking out).

    The mm values need the scale (``unit_mm``; NaN without it), the ratio does not. Returns
    ``(values, uncertainties, reason)``: uncertainties are the reading's (the height's
    ``HEIGHT_U_PX``, each edge's ``_edge`` u) combined with the scale's relative uncertainty; ``reason`` is non-empty where physics rules the silhouette
    out (a height or width not above zero)."""
    vals = {k: math.nan for k in PILE_SHAPE}
    us = {k: math.nan for k in PILE_SHAPE}
    if x is None or h is None or len(h) < 3:
        return vals, us, "no silhouette profile"
    x, h = np.asarray(x, float), np.asarray(h, float)
    top = float(np.max(h))
    if not top > 0:
        return vals, us, f"physically impossible pile: height {top:g} <= 0"
    # a pixel in the profile's units (the profile's own column spacing without a scale)
    pxu = (pixel_mm / unit_mm if math.isfinite(pixel_mm) and math.isfinite(unit_mm)
           else float(np.median(np.diff(np.sort(x)))) if len(x) > 1 else 1.0)
    (xl, ul), (xr, ur) = (_edge(x, h, BASE_LEVEL * top, top, sd, pxu) for sd in ("left", "right"))
    axis = 0.5 * (xl + xr)
    (l15, u15l), (r15, u15r) = (_edge(x, h, 0.15 * top, top, sd, pxu) for sd in ("left", "right"))
    half15 = 0.5 * (r15 - l15)
    vals["height_ratio"] = top / half15 if half15 > 0 else math.nan
    if half15 > 0:
        # the top and base rows; the half width's two edges
        us["height_ratio"] = vals["height_ratio"] * math.hypot(
            HEIGHT_U_PX * pxu / top, 0.5 * math.hypot(u15l, u15r) / half15)
    if not (math.isfinite(unit_mm) and unit_mm > 0):
        return vals, us, ""
    px = pxu * unit_mm
    vals["height_mm"] = top * unit_mm
    vals["base_width_mm"] = (xr - xl) * unit_mm
    if not vals["base_width_mm"] > 0:
        return ({k: math.nan for k in PILE_SHAPE}, us,
                f"physically impossible pile: base width {vals['base_width_mm']:g} mm <= 0")
    us["height_mm"] = math.hypot(HEIGHT_U_PX * px, vals["height_mm"] * scale_u_rel)
    us["base_width_mm"] = math.hypot(math.hypot(ul, ur) * unit_mm,
                                     vals["base_width_mm"] * scale_u_rel)
    u_axis = 0.5 * math.hypot(ul, ur)
    for lv in FLANK_LEVELS:
        for side in ("left", "right"):
            ed, ue = _edge(x, h, lv / 100.0 * top, top, side, pxu)
            k = f"flank_{side}_h{lv}_mm"
            vals[k] = (axis - ed if side == "left" else ed - axis) * unit_mm
            # the edge, the axis (half the two base edges') and the scale
            us[k] = math.hypot(math.hypot(ue, u_axis) * unit_mm, vals[k] * scale_u_rel)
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
    # why a value is missing, for the report's "commonest reason" column: a user who sees
    # "0 of 16 measured" should learn which runs.csv column would give it
    reasons = {k: why for k, v in vals.items() if not math.isfinite(v) and why}
    if not (math.isfinite(s) and s > 0):
        reasons |= {k: "no mm_per_px for this photo in runs.csv (the shape in mm needs its scale)"
                    for k, v in vals.items() if k.endswith("_mm") and not math.isfinite(v)}
    if funnel is not None:
        kw["funnel_empty_s"], kw["funnel_empty_s_u"] = (float(funnel[0]), float(funnel[1]))
    else:
        reasons["funnel_empty_s"] = "no funnel_media (a video of the funnel's outlet) in runs.csv"
    pv = dict(rec.provenance or {})
    pv["extras_reasons"] = dict(pv.get("extras_reasons") or {}) | reasons
    return rec.replace(**kw, provenance=pv)


# the ideal camera through which exact series (the DEM's, a generator's) are read: the one of
# kgsim.experiments.bounce.lab_analysis (1000 fps, 0.5 mm/px, no pixel noise)
IDEAL_FPS, IDEAL_MM_PER_PX = 1000.0, 0.5


def ideal_camera_extras(t_s, height_mm, x_mm=None, orientation_deg=None) -> dict:
    """``bounce_extras`` of an exact, densely sampled series (heights above the first
    contact) seen by the ideal camera: sampled at ``IDEAL_FPS`` (linear between samples; the
    axis angle unwrapped first, modulo 180 deg)."""
    t = np.asarray(t_s, float)
    tf = np.arange(t[0], t[-1], 1.0 / IDEAL_FPS)
    x = np.interp(tf, t, np.asarray(x_mm, float)) if x_mm is not None else None
    a = None
    if orientation_deg is not None:
        u = np.degrees(np.unwrap(np.radians(2.0 * np.asarray(orientation_deg, float)))) / 2.0
        a = np.interp(tf, t, u)
    return bounce_extras(tf, np.interp(tf, t, np.asarray(height_mm, float)), x, a,
                         IDEAL_MM_PER_PX)
