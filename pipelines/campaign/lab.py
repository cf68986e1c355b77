"""The lab side of a campaign: a summary table of measured means per test and condition.

Columns: ``test``, ``observable`` (a measured value's name: ``angle_deg``, ``H1_mm``, ...),
``condition`` (``key=value`` pairs separated by ``;``, empty when the test has none, e.g.
``surface=steel;release_height_mm=350``), ``mean``, ``std`` (repeat scatter), ``n`` (repeats)
and optionally ``u_instr`` (one standard uncertainty of the instrument/vision: pixels, scale,
frame rate). The uncertainty of the lab mean is ``sqrt(std^2/n + u_instr^2)`` (GUM, JCGM
100:2008, 4.2 and 5.1: type A of the mean combined with type B in quadrature).

Pile photos: by the contract each pile row is a trial, a pile of its own. A lab that
photographs one pile several times (from several sides) says so with an extra runs.csv column
``pile_id``: the photos of a pile are averaged first, and ``n`` counts piles. With one pile
only, the photos' scatter is all the table has; ``n_piles = 1`` then says that the pile-to-pile
scatter is missing from ``u`` (the stacking step adds the simulation's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from kgvision.errors import UserError

REQUIRED = ("test", "observable", "condition", "mean", "std", "n")
# observables beyond the records' measured values, computed from the trials' series by
# pipelines.campaign.observables on both sides (lab: trajectories.csv; simulation: the record)
EXTRA_OBSERVABLES = {
    "bounce": ("rebound_spin_deg_s", "release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2"),
    "pile": ("height_mm", "base_width_mm", "height_ratio", "flank_left_h25_mm",
             "flank_left_h50_mm", "flank_left_h75_mm", "flank_right_h25_mm",
             "flank_right_h50_mm", "flank_right_h75_mm", "funnel_empty_s"),
}



def _value(v: str):
    v = v.strip()
    try:
        f = float(v)
    except ValueError:
        return v
    return int(f) if f == int(f) else f


def parse_condition(text, where: str = "condition") -> dict:
    if text is None or (isinstance(text, float) and math.isnan(text)):
        return {}
    out = {}
    for part in str(text).split(";"):
        if not part.strip():
            continue
        if "=" not in part:
            raise UserError(f"{where}: expected key=value pairs separated by ';', got {part!r}")
        k, v = part.split("=", 1)
        out[k.strip()] = _value(v)
    return out


def format_condition(cond: dict) -> str:
    return ";".join(f"{k}={cond[k]:g}" if isinstance(cond[k], float) else f"{k}={cond[k]}"
                    for k in sorted(cond))


def _same(a: dict, b: dict) -> bool:
    if set(a) != set(b):
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if not math.isclose(float(x), float(y), rel_tol=1e-9, abs_tol=1e-12):
                return False
        elif str(x) != str(y):
            return False
    return True


@dataclass(frozen=True)
class LabValue:
    test: str
    observable: str
    conditions: dict
    mean: float
    std: float
    n: int
    u_instr: float = 0.0
    # piles behind a pile value when fewer than its n (photos of one pile): 0 = every trial
    # its own pile, as the contract has it
    n_piles: int = 0

    @property
    def u(self) -> float:
        """Standard uncertainty of the lab mean."""
        return math.sqrt(self.std ** 2 / max(self.n, 1) + self.u_instr ** 2)


class LabSummary:
    """Measured means by (test, observable, conditions)."""

    def __init__(self, values: list[LabValue], source: str = "lab summary"):
        self.values = values
        self.source = source

    @classmethod
    def from_frame(cls, df: pd.DataFrame, source: str = "lab summary") -> "LabSummary":
        missing = [c for c in REQUIRED if c not in df.columns]
        if missing:
            raise UserError(f"{source}: missing column(s) {', '.join(missing)}; expected "
                            f"{', '.join(REQUIRED)} (and optionally u_instr)")
        vals = []
        for i, row in enumerate(df.to_dict("records"), start=1):
            where = f"{source}, row {i}"
            nums = {}
            opt = tuple(c for c in ("u_instr", "n_piles") if c in df.columns)
            for c in ("mean", "std", "n") + opt:
                v = row.get(c)
                try:
                    v = float(v) if v is not None and str(v).strip() != "" else (
                        0.0 if c in ("std", "u_instr", "n_piles") else math.nan)
                except ValueError:
                    raise UserError(f"{where}, column '{c}': expected a number, got {v!r}")
                if c == "mean" and not math.isfinite(v):
                    raise UserError(f"{where}, column 'mean': expected a finite number")
                if c in ("std", "u_instr") and (not math.isfinite(v) or v < 0):
                    v = 0.0 if not math.isfinite(v) else v
                    if v < 0:
                        raise UserError(f"{where}, column '{c}': must not be negative")
                if c == "n" and (not math.isfinite(v) or v < 1):
                    raise UserError(f"{where}, column 'n': expected a count >= 1, got {v!r}")
                if c == "n_piles" and (not math.isfinite(v) or v < 0 or v != int(v)):
                    raise UserError(f"{where}, column 'n_piles': expected a count >= 0 (0: "
                                    f"every trial its own pile), got {row.get(c)!r}")
                nums[c] = v
            vals.append(LabValue(str(row["test"]).strip(), str(row["observable"]).strip(),
                                 parse_condition(row["condition"], f"{where}, column 'condition'"),
                                 nums["mean"], nums["std"], int(nums["n"]),
                                 nums.get("u_instr", 0.0), int(nums.get("n_piles", 0))))
        return cls(vals, source)

    @classmethod
    def read_csv(cls, path) -> "LabSummary":
        path = Path(path)
        if not path.is_file():
            raise UserError(f"{path}: lab summary not found")
        return cls.from_frame(pd.read_csv(path, dtype={"condition": str},
                                          keep_default_na=False), str(path))

    @classmethod
    def coerce(cls, obj) -> "LabSummary":
        if isinstance(obj, LabSummary):
            return obj
        if isinstance(obj, pd.DataFrame):
            return cls.from_frame(obj)
        if isinstance(obj, (str, Path)):
            return cls.read_csv(obj)
        raise TypeError("lab summary: expected a DataFrame, a CSV path or LabSummary")

    def find(self, test: str, observable: str, conditions: dict | None = None,
             required: bool = True) -> LabValue | None:
        for v in self.values:
            if v.test == test and v.observable == observable and _same(v.conditions,
                                                                       conditions or {}):
                return v
        if required:
            have = sorted({f"{v.test}/{v.observable} [{format_condition(v.conditions)}]"
                           for v in self.values if v.test == test})
            raise UserError(f"{self.source}: no measurement of {test}/{observable} at "
                            f"[{format_condition(conditions or {})}]; the table has: "
                            f"{'; '.join(have) or 'nothing for this test'}")
        return None

    def to_frame(self) -> pd.DataFrame:
        return pd.DataFrame([{"test": v.test, "observable": v.observable,
                              "condition": format_condition(v.conditions), "mean": v.mean,
                              "std": v.std, "n": v.n, "u_instr": v.u_instr,
                              "n_piles": v.n_piles}
                             for v in self.values])


# condition columns of runs.csv that define a lab target, per test (docs/lab_format.md);
# slope orientations are pooled, as the paper averages its three orientations (22.40 deg)
GROUP_BY = {"bounce": ("surface", "release_height_mm"), "slope": (), "pile": (),
            "throw": ("rpm",), "roll": ("surface",)}
# the throw: what its launch shows (speed and angle at the outlet, set by the stalk's contacts
# with the plate and the chamber) is calibration data per plate speed; the distance, where
# the flight adds the air's drag, is held back to verify the calibrated model (the paper's
# verification test): ``split_for_verification``
THROW_CALIBRATION = ("launch_speed_mps", "launch_angle_deg")
THROW_VERIFICATION = ("distance_mm",)
# a lab summary with the slope's three placements (transverse, longitudinal, oblique) as
# separate targets: ``summarize_measurements(df, group_by=GROUP_BY_PLACEMENTS)``
GROUP_BY_PLACEMENTS = dict(GROUP_BY, slope=("orientation",))


def _pile_ids(g: pd.DataFrame) -> pd.Series | None:
    """The pile each photo shows: runs.csv's optional ``pile_id`` (blank: a pile of its own,
    named by its run_id), or None when the column is absent."""
    if "pile_id" not in g.columns:
        return None
    pid = g["pile_id"].astype(str).str.strip()
    blank = pid.isin(("", "nan", "None"))
    return pid.where(~blank, "run:" + g["run_id"].astype(str))


def summarize_measurements(df: pd.DataFrame, group_by: dict | None = None,
                           source: str = "measurements") -> LabSummary:
    """Lab summary from ``measurements.csv`` rows (one per trial, ``kgvision.records`` rows).

    Each (test, conditions) group gives one target per measured value column (``truth.csv``
    names): ``mean``, ``std`` (ddof 1), ``n`` and ``u_instr = sqrt(mean(u_i^2) / n)`` from the
    trials' ``<value>_u`` (vision uncertainty, independent per trial; a shared systematic part
    such as one scale error for the whole set does not average and belongs in ``u_instr``
    directly). Trials with a missing value (a failed measurement) are left out.
    """
    from kgvision.records import TRUTH_COLUMNS
    group_by = dict(GROUP_BY if group_by is None else group_by)
    if "test" not in df.columns:
        raise UserError(f"{source}: missing column 'test'")
    rows = []
    for test, cols in group_by.items():
        sub = df[df["test"] == test]
        if sub.empty:
            continue
        miss = [c for c in cols if c not in sub.columns]
        if miss:
            raise UserError(f"{source}: {test} rows lack condition column(s) {', '.join(miss)}")
        groups = sub.groupby(list(cols), dropna=False) if cols else [((), sub)]
        for key, g in groups:
            key = key if isinstance(key, tuple) else (key,)
            cond = {c: _value(str(v)) for c, v in zip(cols, key)}
            for obs in tuple(TRUTH_COLUMNS[test]) + EXTRA_OBSERVABLES.get(test, ()):
                if obs not in g.columns:
                    continue
                y = pd.to_numeric(g[obs], errors="coerce")
                ok = y.notna()
                if ok.sum() == 0:
                    continue
                u = pd.to_numeric(g.get(obs + "_u", pd.Series(0.0, index=g.index)),
                                  errors="coerce").fillna(0.0)[ok]
                n = int(ok.sum())
                u_i = float(math.sqrt((u ** 2).mean() / n))
                piles = _pile_ids(g) if test == "pile" else None
                if piles is not None and piles[ok].nunique() < n:
                    piles = piles[ok]
                    per = y[ok].groupby(piles).mean()
                    if len(per) >= 2:      # photos averaged per pile, then over the piles
                        rows.append(LabValue(test, obs, cond, float(per.mean()),
                                             float(per.std(ddof=1)), len(per), u_i))
                        continue
                    # one pile: only its photos' scatter is known
                    rows.append(LabValue(test, obs, cond, float(y[ok].mean()),
                                         float(y[ok].std(ddof=1)), n, u_i, n_piles=1))
                    continue
                rows.append(LabValue(test, obs, cond, float(y[ok].mean()),
                                     float(y[ok].std(ddof=1)) if n > 1 else 0.0, n, u_i))
    if not rows:
        raise UserError(f"{source}: no measured values of the tests {', '.join(group_by)}")
    return LabSummary(rows, source)


def split_for_verification(summary: LabSummary) -> tuple[LabSummary, LabSummary]:
    """``(calibration, verification)``: the lab summary without, and with only, the values held
    back for verification (``THROW_VERIFICATION`` of the throw, at every plate speed)."""
    held = [v for v in summary.values if v.test == "throw" and v.observable in THROW_VERIFICATION]
    keep = [v for v in summary.values if not any(v is h for h in held)]
    return (LabSummary(keep, summary.source + " (calibration)"),
            LabSummary(held, summary.source + " (verification)"))
