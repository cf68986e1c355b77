"""Measurement records: one type per bench test, shared by lab media and simulation.

``kgvision`` (lab media) and ``kgsim`` (virtual bench tests) both return these, so a measured
and a simulated trial are the same kind of object and every comparison is like for like.
Units are in the field names (mm, deg, s, m/s); definitions follow ``docs/lab_format.md``:

* bounce: heights of the centroid above its position at first contact; ``e = sqrt(H1/H0)``
  (paper Eq. 3);
* pile: angle to the horizontal of a straight line fitted to each flank's edge points;
* throw: horizontal distance from the outlet to where the fitted trajectory crosses the
  landing level;
* slope: ``mu = tan(angle)`` (paper Eq. 1);
* roll: the plate angle at which one free stalk laid across the tilting plate starts to roll
  (kgcal's rolling-onset test on the slope bench, docs/lab_format.md).

``to_row()`` gives the flat dict written to ``measurements.csv``: ``run_id``, ``test``,
``source``, the conditions, the measured values under the column names of ``truth.csv``,
their uncertainties as ``<name>_u`` (one standard uncertainty), and ``flags``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

TESTS = ("bounce", "slope", "pile", "throw", "roll")


@dataclass(frozen=True)
class _Record:
    run_id: str
    source: str = "lab"                     # "lab" or "sim"
    conditions: dict = field(default_factory=dict)   # runs.csv conditions (surface, rpm, ...)
    flags: tuple = ()                       # quality flags, short snake_case strings
    provenance: dict = field(default_factory=dict)   # media file, frame range, seed, params...

    test: ClassVar[str] = ""
    values_: ClassVar[tuple] = ()           # names of the measured values (truth.csv columns)
    # observables beyond the contract's values, each with its ``_u`` (docs/lab_format.md,
    # "Observables beyond the paper's"); NaN where the trial does not show them
    extras_: ClassVar[tuple] = ()

    def values(self) -> dict:
        return {k: getattr(self, k) for k in self.values_}

    def to_row(self) -> dict[str, Any]:
        row: dict[str, Any] = {"run_id": self.run_id, "test": self.test, "source": self.source}
        row.update(self.conditions)
        for k in self.values_:
            row[k] = _clean(getattr(self, k))
            u = getattr(self, k + "_u", None)
            if u is not None or hasattr(self, k + "_u"):
                row[k + "_u"] = _clean(u)
        for k in self.extras_:
            row[k] = _clean(getattr(self, k))
            row[k + "_u"] = _clean(getattr(self, k + "_u", None))
        why = (self.provenance or {}).get("extras_reasons") if self.extras_ else None
        if why:
            # why an extra observable has no value, "name: reason" joined by " | "
            row["extras_reasons"] = " | ".join(f"{k}: {v}" for k, v in why.items())
        row["flags"] = ";".join(self.flags)
        return row

    def replace(self, **kw) -> "_Record":
        return dataclasses.replace(self, **kw)


def _clean(v):
    if v is None:
        return float("nan")
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


@dataclass(frozen=True)
class BounceRecord(_Record):
    H0_mm: float = math.nan
    H0_mm_u: float = math.nan
    H1_mm: float = math.nan
    H1_mm_u: float = math.nan
    e: float = math.nan
    e_u: float = math.nan
    mm_per_px: float = math.nan
    mm_per_px_u: float = math.nan
    t_release_s: float = math.nan
    t_contact_s: float = math.nan
    t_apex_s: float = math.nan
    # beyond the paper (kgvision.measure.extras): the axis' tilt in the fall (0-90 deg), the
    # rebound's horizontal speed, the second bounce (H2 above the second contact, e2)
    release_tilt_deg: float = math.nan
    release_tilt_deg_u: float = math.nan
    rebound_vx_mps: float = math.nan
    rebound_vx_mps_u: float = math.nan
    H2_mm: float = math.nan
    H2_mm_u: float = math.nan
    e2: float = math.nan
    e2_u: float = math.nan
    # height-time series of the centroid (mm above first-contact position) and orientation
    t_s: np.ndarray | None = field(default=None, repr=False, compare=False)
    height_mm: np.ndarray | None = field(default=None, repr=False, compare=False)
    orientation_deg: np.ndarray | None = field(default=None, repr=False, compare=False)
    # horizontal centroid position in the camera's plane (mm, x to the right)
    x_mm: np.ndarray | None = field(default=None, repr=False, compare=False)

    test: ClassVar[str] = "bounce"
    values_: ClassVar[tuple] = ("H0_mm", "H1_mm", "e")
    extras_: ClassVar[tuple] = ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2")


@dataclass(frozen=True)
class SlopeRecord(_Record):
    angle_deg: float = math.nan
    angle_deg_u: float = math.nan
    mu: float = math.nan
    mu_u: float = math.nan
    t_onset_s: float = math.nan
    # plate angle per frame (video media only)
    t_s: np.ndarray | None = field(default=None, repr=False, compare=False)
    plate_angle_deg: np.ndarray | None = field(default=None, repr=False, compare=False)

    test: ClassVar[str] = "slope"
    values_: ClassVar[tuple] = ("angle_deg", "mu")


@dataclass(frozen=True)
class PileRecord(_Record):
    angle_left_deg: float = math.nan
    angle_left_deg_u: float = math.nan
    angle_right_deg: float = math.nan
    angle_right_deg_u: float = math.nan
    angle_deg: float = math.nan
    angle_deg_u: float = math.nan
    angle_ci95_deg: tuple = (math.nan, math.nan)
    # silhouette profile: pile height (px or mm) per column, for whole-profile comparisons
    profile_x: np.ndarray | None = field(default=None, repr=False, compare=False)
    profile_h: np.ndarray | None = field(default=None, repr=False, compare=False)
    # beyond the paper (kgvision.measure.extras.pile_shape; mm values need the photo's
    # mm_per_px): height, base width, height ratio, both flanks' profile; the funnel's
    # emptying time from a video of its outlet (kgvision.measure.funnel)
    height_mm: float = math.nan
    height_mm_u: float = math.nan
    base_width_mm: float = math.nan
    base_width_mm_u: float = math.nan
    height_ratio: float = math.nan
    height_ratio_u: float = math.nan
    flank_left_h25_mm: float = math.nan
    flank_left_h25_mm_u: float = math.nan
    flank_left_h50_mm: float = math.nan
    flank_left_h50_mm_u: float = math.nan
    flank_left_h75_mm: float = math.nan
    flank_left_h75_mm_u: float = math.nan
    flank_right_h25_mm: float = math.nan
    flank_right_h25_mm_u: float = math.nan
    flank_right_h50_mm: float = math.nan
    flank_right_h50_mm_u: float = math.nan
    flank_right_h75_mm: float = math.nan
    flank_right_h75_mm_u: float = math.nan
    funnel_empty_s: float = math.nan
    funnel_empty_s_u: float = math.nan

    test: ClassVar[str] = "pile"
    values_: ClassVar[tuple] = ("angle_left_deg", "angle_right_deg", "angle_deg")
    extras_: ClassVar[tuple] = ("height_mm", "base_width_mm", "height_ratio",
                                "flank_left_h25_mm", "flank_left_h50_mm", "flank_left_h75_mm",
                                "flank_right_h25_mm", "flank_right_h50_mm",
                                "flank_right_h75_mm", "funnel_empty_s")


@dataclass(frozen=True)
class ThrowRecord(_Record):
    distance_mm: float = math.nan
    distance_mm_u: float = math.nan
    launch_speed_mps: float = math.nan
    launch_speed_mps_u: float = math.nan
    launch_angle_deg: float = math.nan
    launch_angle_deg_u: float = math.nan
    poly_coef: tuple = ()                   # paper's polynomial y(x), highest power first (mm)
    # trajectory points in lab coordinates (mm, y up, origin at the outlet) and times (s)
    x_mm: np.ndarray | None = field(default=None, repr=False, compare=False)
    y_mm: np.ndarray | None = field(default=None, repr=False, compare=False)
    t_s: np.ndarray | None = field(default=None, repr=False, compare=False)

    test: ClassVar[str] = "throw"
    values_: ClassVar[tuple] = ("distance_mm", "launch_speed_mps", "launch_angle_deg")


@dataclass(frozen=True)
class RollRecord(_Record):
    """Rolling onset: the plate angle where the free stalk's turn about its own axis passes the
    threshold (docs/lab_format.md, "roll"); ``surface`` steel or stalk (rails)."""

    roll_onset_deg: float = math.nan
    roll_onset_deg_u: float = math.nan
    t_onset_s: float = math.nan
    # plate angle per sample (video or simulation)
    t_s: np.ndarray | None = field(default=None, repr=False, compare=False)
    plate_angle_deg: np.ndarray | None = field(default=None, repr=False, compare=False)

    test: ClassVar[str] = "roll"
    values_: ClassVar[tuple] = ("roll_onset_deg",)


RECORD_TYPES = {"bounce": BounceRecord, "slope": SlopeRecord, "pile": PileRecord,
                "throw": ThrowRecord, "roll": RollRecord}

# truth.csv columns of the contract, per test
TRUTH_COLUMNS = {
    "bounce": ("H0_mm", "H1_mm", "e"),
    "slope": ("angle_deg", "mu"),
    "pile": ("angle_left_deg", "angle_right_deg", "angle_deg"),
    "throw": ("distance_mm", "launch_speed_mps", "launch_angle_deg"),
    "roll": ("roll_onset_deg",),
}
