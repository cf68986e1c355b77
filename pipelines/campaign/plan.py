"""The identifiability plan of a campaign against one lab, before any run.

Which parameters each observable the lab measured pins, what they pin together, and the
smallest set of the benches' observables that pins all six, from the quick DEM's measured
sensitivities (``pipelines/data/sensitivity_dem_quick.csv``, made by
``bench/sensitivity_prior.py``; the method: ``pipelines.identifiability.plan_identifiability``).

The uncertainty of a lab observable is its mean's (``LabValue.u``) combined with the model
mean's at as many simulated trials as the lab has (the table's trial scatter / sqrt(n)); an
observable the lab did not measure is planned at ``n_trials`` trials with the scatter of the
table and the vision's (``VISION_SD``, from the measured-back accuracy of docs/status.md and
docs/virtual_tests.md).
"""
from __future__ import annotations

import math
from importlib import resources

import pandas as pd

from pipelines.identifiability import PlannedObservable, plan_identifiability

from .lab import format_condition, parse_condition

TABLE = "data/sensitivity_dem_quick.csv"
# one trial's vision uncertainty per observable (docs/status.md, vision accuracy: slope angle
# 0.014 deg worst; a pile photo's angle 0.89 deg worst; a bounce apex ~1-2 mm at 0.5 mm/px;
# a throw's landing point ~10 mm; launch speed/angle from the first frames)
VISION_SD = {"angle_deg": 0.05, "H1_mm": 2.0, "rebound_spin_deg_s": 30.0,
             "distance_mm": 10.0, "launch_speed_mps": 0.05, "launch_angle_deg": 1.0,
             "funnel_empty_s": 1 / 240, "height_ratio": 0.01}
IGNORED_KEYS = ("release_height_mm",)      # the sensitivity scales with it (H1 ~ H0)


def sensitivity_table() -> pd.DataFrame:
    with resources.files("pipelines").joinpath(TABLE).open() as f:
        return pd.read_csv(f, keep_default_na=False)


def _groups(table: pd.DataFrame) -> list[dict]:
    out = []
    for (test, cond, obs), g in table.groupby(["test", "condition", "observable"], sort=True):
        out.append({"test": test, "condition": cond, "observable": obs,
                    "cond": parse_condition(cond), "noise": float(g["noise_sd"].iloc[0]),
                    "gradient": {p: float(v) for p, v in zip(g["parameter"], g["per_unit"])},
                    "source": str(g["source"].iloc[0])})
    return out


def _match(groups, test, obs, cond: dict):
    cand = [g for g in groups if g["test"] == test and g["observable"] == obs]
    for g in cand:
        if all(str(cond.get(k)) == str(v) for k, v in g["cond"].items()
               if k not in IGNORED_KEYS and k in cond):
            return g
    return None


def plan_for_lab(lab, bounds: dict, *, n_trials: int = 3, halfwidth: float = 0.03,
                 table: pd.DataFrame | None = None):
    """``IdentifiabilityPlan`` of the lab's observables and of every other observable the
    benches give (see the module docstring)."""
    groups = _groups(sensitivity_table() if table is None else table)
    planned, used = [], set()
    for v in lab.values:
        g = _match(groups, v.test, v.observable, v.conditions)
        if g is None:
            continue
        used.add(id(g))
        scale = 1.0
        if "release_height_mm" in v.conditions and "release_height_mm" in g["cond"]:
            scale = float(v.conditions["release_height_mm"]) / float(g["cond"]["release_height_mm"])
        grad = {p: d * scale for p, d in g["gradient"].items() if p in bounds}
        sd = math.sqrt(max(v.u, 0.0) ** 2 + (g["noise"] * scale) ** 2 / max(v.n, 1))
        if not sd > 0:
            sd = VISION_SD.get(v.observable, 1e-6)
        planned.append(PlannedObservable(v.test, format_condition(v.conditions), v.observable,
                                         grad, sd, True, g["source"]))
    for g in groups:
        if id(g) in used:
            continue
        sd = math.sqrt((g["noise"] ** 2 + VISION_SD.get(g["observable"], 0.0) ** 2) / n_trials)
        planned.append(PlannedObservable(g["test"], g["condition"], g["observable"],
                                         {p: d for p, d in g["gradient"].items() if p in bounds},
                                         sd, False, g["source"]))
    return plan_identifiability(planned, bounds, halfwidth=halfwidth,
                                source=f"pipelines/{TABLE} (quick DEM; "
                                       f"bench/sensitivity_prior.py)")
