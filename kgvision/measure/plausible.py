"""Plausibility gate: a value that physics rules out is never written as a measurement.

A flag beside an impossible number still puts the number into the tables (a mean, a
calibration target). So a record whose values no real trial can have becomes a
``MeasurementFailure`` whose message names what was seen; the record travels in the
failure's ``details["record"]`` so that the overlay can draw it with the reason. The
other runs of the folder are measured as before (``kgvision.lab.measure_run``).

Limits and their reasons:

* bounce: ``e <= 1`` (a passive contact adds no energy: the rebound cannot rise higher
  than the fall, Goldsmith, Impact, 1960, ch. 1); the free fall's curvature against g is
  checked where the scale is measured (``kgvision.measure.bounce.analyse_run``);
* pile: each flank and the mean within 5-70 deg. A heap of rigid grains stands at its
  angle of repose, 20-50 deg for granular matter (Al-Hashemi & Al-Amoudi 2018, Powder
  Technol. 330:397: 15-60 deg over the materials reviewed); 5 and 70 leave room for stalk
  interlocking and flat heaps; a flank at 90 deg is an edge of the image or of a photo cut
  short, not a slope of stalks;
* throw: the landing point lies ahead of the outlet in the direction of travel, and the
  ballistic fit's g within 10 % (the tolerance stated for throws:
  ``kgvision.measure.throw``);
* slope: an onset angle strictly between 0 and 90 deg (mu = tan(angle) finite, positive);
* roll: an onset angle strictly between 0 and 90 deg (a stalk on a level plate has no
  reason to roll; past 90 deg it hangs).
"""
from __future__ import annotations

import math

from kgvision.errors import MeasurementFailure

G_MPS2 = 9.80665
PILE_RANGE_DEG = (5.0, 70.0)
THROW_G_TOL = 0.10


def _fail(rec, message: str) -> MeasurementFailure:
    return MeasurementFailure(message, rec.run_id, {"record": rec})


def gate(rec):
    """The record itself, or a failure naming the value physics rules out."""
    if not rec:
        return rec
    test = getattr(rec, "test", "")
    if test == "bounce":
        if math.isfinite(rec.e) and rec.e > 1.0:
            return _fail(rec, f"physically impossible bounce: e = {rec.e:.3f} > 1, the "
                              f"rebound (H1 = {rec.H1_mm:.1f} mm) higher than the fall "
                              f"(H0 = {rec.H0_mm:.1f} mm); the track is not one free "
                              "flight of the object (see the overlay)")
    elif test == "pile":
        lo, hi = PILE_RANGE_DEG
        for name, v in (("left flank", rec.angle_left_deg),
                        ("right flank", rec.angle_right_deg), ("mean", rec.angle_deg)):
            if math.isfinite(v) and not lo <= v <= hi:
                return _fail(rec, f"implausible pile: {name} at {v:.1f} deg (left "
                                  f"{rec.angle_left_deg:.1f}, right "
                                  f"{rec.angle_right_deg:.1f} deg), outside the {lo:g}-"
                                  f"{hi:g} deg a pile of stalks stands at (an image edge, "
                                  "a photo cut short or the plate taken for the pile; "
                                  "see the overlay)")
    elif test == "throw":
        x_land = rec.provenance.get("x_landing_mm", math.nan)
        xs = rec.x_mm
        if xs is not None and len(xs) >= 2 and math.isfinite(x_land):
            direction = 1.0 if xs[-1] >= xs[0] else -1.0
            if x_land * direction <= 0:
                return _fail(rec, f"implausible throw: the fitted path lands "
                                  f"{abs(x_land):.0f} mm behind the outlet (against the "
                                  "direction of travel); check outlet_x_px, outlet_y_px, "
                                  "floor_y_px")
        g = rec.provenance.get("g_fit_mps2", math.nan)
        if math.isfinite(g) and abs(g / G_MPS2 - 1) > THROW_G_TOL:
            return _fail(rec, f"gravity rules the throw out: the path's curvature gives "
                              f"g = {g:.2f} m/s2 at the given mm_per_px and fps, "
                              f"{100 * (g / G_MPS2 - 1):+.0f} % off 9.81 (tolerance "
                              f"{100 * THROW_G_TOL:.0f} %): mm_per_px or fps is wrong, or "
                              "the path is not the object's")
    elif test == "slope":
        a = rec.angle_deg
        if math.isfinite(a) and not 0.0 < a < 90.0:
            return _fail(rec, f"implausible slope onset at {a:.2f} deg (must lie between "
                              "0 and 90 deg)")
    elif test == "roll":
        a = rec.roll_onset_deg
        if math.isfinite(a) and not 0.0 < a < 90.0:
            return _fail(rec, f"implausible rolling onset at {a:.2f} deg (must lie between "
                              "0 and 90 deg)")
    return rec
