"""Observables beyond the paper's, computed the same way from a lab trial's measured series
(``kg measure``'s trajectories.csv) and from a simulated trial's record.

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
RISE_MM, RISE_S = 2.0, 0.03     # a rebound rises 2 mm within 30 ms of the contact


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
    contact at the lowest point, the apex at the highest point after it."""
    if t_s is None or height_mm is None or orientation_deg is None:
        return math.nan
    t, h = np.asarray(t_s, float), np.asarray(height_mm, float)
    if len(t) < MIN_POINTS or not np.isfinite(h).any():
        return math.nan
    order = np.argsort(t, kind="stable")
    t, h, a = t[order], h[order], np.asarray(orientation_deg, float)[order]
    ok = np.isfinite(h)
    t, h, a = t[ok], h[ok], a[ok]
    # the first contact: the first minimum after the release followed by a rise of at least
    # RISE_MM within RISE_S (a rebound); the apex: the highest point before the stalk is back
    # at that height (the second contact)
    i0 = int(np.argmax(h[: max(1, len(h) // 2)]))
    for i in range(i0, len(h)):
        w = (t > t[i]) & (t <= t[i] + RISE_S)
        if w.any() and h[i] <= h[i:][: max(1, w.sum())].min() and h[w].max() > h[i] + RISE_MM:
            i_low = i
            break
    else:
        return math.nan
    back = np.flatnonzero((t > t[i_low] + RISE_S) & (h <= h[i_low] + 0.5))
    j = int(back[0]) if len(back) else len(h)
    i_apex = i_low + int(np.argmax(h[i_low:j]))
    return rebound_spin_deg_s(t, a, float(t[i_low]), float(t[i_apex]))


def bounce_extras(rec) -> dict:
    """The extra observables of a bounce record (simulated or measured)."""
    return {"rebound_spin_deg_s": spin_from_series(getattr(rec, "t_s", None),
                                                   getattr(rec, "height_mm", None),
                                                   getattr(rec, "orientation_deg", None))}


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
    return m
