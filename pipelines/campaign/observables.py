"""Observables beyond the paper's, computed the same way from a lab trial's measured series
(``kg measure``'s trajectories.csv) and from a simulated trial's record.

Names (``EXTRA_OBSERVABLES``, the lab summary's ``observable`` column; docs/lab_format.md):

* bounce: ``rebound_spin_deg_s`` (here), ``release_tilt_deg``, ``rebound_vx_mps``, ``H2_mm``,
  ``e2`` (``kgvision.measure.extras.bounce_extras``: the lab's drops are measured with it
  at ``kg measure``, a simulated drop here through the DEM's ideal camera);
* pile: ``height_mm``, ``base_width_mm``, ``height_ratio``, ``flank_{left,right}_h{25,50,75}_mm``
  (``kgvision.measure.extras.pile_shape`` on the photo's and on each simulated view's
  silhouette), ``funnel_empty_s`` (a lab: ``kgvision.measure.funnel`` on a video of the
  funnel's outlet; the DEM: the time until 95 % of the stalks have left the funnel).

``rebound_spin_deg_s``: the stalk's rate of turn in its rebound flight, the slope of a
least-squares line through its axis angle (unwrapped modulo 180 deg: an axis has no head)
between 10 ms after the first contact and the rebound's apex. A stalk that hits with one end
first leaves spinning; how fast weighs the restitution against the tangential contact
(friction) differently from the rebound height, so it is a second equation per drop.
"""
from __future__ import annotations

import math

import numpy as np

MIN_POINTS = 4


def unwrap_axis(angle_deg) -> np.ndarray:
    """Axis angles (mod 180) unwrapped to a continuous series."""
    a = np.radians(2.0 * np.asarray(angle_deg, float))
    return np.degrees(np.unwrap(a)) / 2.0


def rebound_spin_deg_s(t_s, orientation_deg, t_contact_s, t_apex_s,
                       after_contact_s: float = 0.010) -> float:
    """Rate of turn (deg/s, absolute) in the rebound flight; nan where too few frames."""
    if t_s is None or orientation_deg is None:
        return math.nan
    t = np.asarray(t_s, float)
    a = np.asarray(orientation_deg, float)
    if not (math.isfinite(t_contact_s) and math.isfinite(t_apex_s)) or t_apex_s <= t_contact_s:
        return math.nan
    sel = (t >= t_contact_s + after_contact_s) & (t <= t_apex_s) & np.isfinite(a)
    if sel.sum() < MIN_POINTS:
        return math.nan
    u = unwrap_axis(a[sel])
    slope = np.polyfit(t[sel], u, 1)[0]
    return float(abs(slope))


def spin_from_series(t_s, height_mm, orientation_deg) -> float:
    """``rebound_spin_deg_s`` from a height and axis-angle series alone (what kg measure's
    trajectories.csv holds for a lab drop and a simulated record holds too): the first
    contact and the apex by ``kgvision.measure.extras.contact_apex``."""
    from kgvision.measure.extras import contact_apex
    if t_s is None or height_mm is None or orientation_deg is None:
        return math.nan
    t, h = np.asarray(t_s, float), np.asarray(height_mm, float)
    if len(t) < MIN_POINTS or not np.isfinite(h).any():
        return math.nan
    order = np.argsort(t, kind="stable")
    t, h, a = t[order], h[order], np.asarray(orientation_deg, float)[order]
    ok = np.isfinite(h)
    t, h, a = t[ok], h[ok], a[ok]
    # the first contact and the apex as the lab's extras find them (one function for both)
    ev = contact_apex(t, h)
    if ev is None:
        return math.nan
    i_low, i_apex = ev
    return rebound_spin_deg_s(t, a, float(t[i_low]), float(t[i_apex]))


def extras(rec) -> dict:
    """The extra observables of a simulated record of any test (empty for slope, throw)."""
    test = getattr(rec, "test", "")
    if test == "bounce":
        return bounce_extras(rec)
    if test == "pile":
        return pile_extras(rec)
    return {}


def bounce_extras(rec) -> dict:
    """The extra observables of a simulated bounce record (``EXTRA_OBSERVABLES["bounce"]``):
    ``rebound_spin_deg_s`` from its exact series, ``release_tilt_deg``, ``rebound_vx_mps``,
    ``H2_mm`` and ``e2`` by ``kgvision.measure.extras.bounce_extras`` (the function a lab
    drop is measured with) on the series seen by the ideal camera."""
    from kgvision.measure.extras import BOUNCE_EXTRAS, ideal_camera_extras
    out = {"rebound_spin_deg_s": spin_from_series(getattr(rec, "t_s", None),
                                                  getattr(rec, "height_mm", None),
                                                  getattr(rec, "orientation_deg", None))}
    t, h = getattr(rec, "t_s", None), getattr(rec, "height_mm", None)
    if t is None or h is None or len(t) < MIN_POINTS:
        out.update({k: math.nan for k in BOUNCE_EXTRAS})
        return out
    pv = getattr(rec, "provenance", None) or {}
    ex = ideal_camera_extras(t, h, pv.get("x_mm"), getattr(rec, "orientation_deg", None))
    out.update({k: ex[k] for k in BOUNCE_EXTRAS})
    return out


def pile_extras(rec) -> dict:
    """The shape of a simulated pile (``kgvision.measure.extras.pile_shape``, the function a
    lab photo is measured with) on each view's silhouette (mm), averaged over the views as a
    lab's summary averages its photos of one pile (``pile_id``), and ``funnel_empty_s`` (the
    time until 95 % of the stalks have left the funnel, ``kgsim.experiments.pile``)."""
    from kgvision.measure.extras import PILE_SHAPE, pile_shape
    pv = getattr(rec, "provenance", None) or {}
    s = float(pv.get("mm_per_px", 0.5))
    views = [(v["profile_x_mm"], v["profile_h_mm"]) for v in pv.get("views", [])
             if "profile_x_mm" in v] or [(rec.profile_x, rec.profile_h)]
    per = [pile_shape(x, h, 1.0, s)[0] for x, h in views]
    out = {k: float(np.nanmean([p[k] for p in per])) if any(math.isfinite(p[k]) for p in per)
           else math.nan for k in PILE_SHAPE}
    out["funnel_empty_s"] = float(pv.get("funnel_empty_s", math.nan))
    return out


def add_lab_extras(measurements, trajectories):
    """``measurements`` with the extra observables of each lab bounce computed from its
    series in ``trajectories`` (kg measure's trajectories.csv); unchanged without them."""
    if trajectories is None or measurements is None or "run_id" not in measurements.columns:
        return measurements
    need = {"run_id", "t_s", "height_mm", "orientation_deg"}
    if not need <= set(trajectories.columns):
        return measurements
    m = measurements.copy()
    spins = []
    groups = {k: g for k, g in trajectories.groupby("run_id", sort=False)}
    for rid, test in zip(m["run_id"], m["test"]):
        g = groups.get(rid)
        spins.append(spin_from_series(g["t_s"].to_numpy(float), g["height_mm"].to_numpy(float),
                                      g["orientation_deg"].to_numpy(float))
                     if test == "bounce" and g is not None else math.nan)
    m["rebound_spin_deg_s"] = spins
    # measurements.csv of an older kg measure lacks the extras kgvision now measures: from
    # the series where trajectories.csv has them (no scale there: the heights' 0.5 mm floor)
    from kgvision.measure.extras import BOUNCE_EXTRAS, bounce_extras as series_extras
    miss = [k for k in BOUNCE_EXTRAS if k not in m.columns]
    if miss:
        cols = {k: [] for k in miss}
        for rid, test in zip(m["run_id"], m["test"]):
            g = groups.get(rid)
            ex = {}
            if test == "bounce" and g is not None:
                g = g.sort_values("t_s")
                x = g["x_mm"].to_numpy(float) if "x_mm" in g.columns else None
                ex = series_extras(g["t_s"].to_numpy(float), g["height_mm"].to_numpy(float), x,
                                   g["orientation_deg"].to_numpy(float), 0.5)
            for k in miss:
                cols[k].append(ex.get(k, math.nan))
        for k in miss:
            m[k] = cols[k]
    return m
