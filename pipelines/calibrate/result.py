"""Calibration results and ``calibration.json``."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from pipelines.paper import PARAMETER_NAMES


@dataclass
class ParamEstimate:
    """One calibrated parameter: ``value``, one standard ``uncertainty``, the 95 % ``interval``
    and whether the data pin it down (False: the value is one of many the data allow)."""

    value: float
    uncertainty: float
    pinned_by_data: bool
    interval: tuple[float, float]
    source: str = ""            # the step (or calibrator) that set it
    # the observable(s) that pinned it (a pinned parameter: the joint calibrator's account
    # from each observable's Fisher information, or the sequential step's lab value); ""
    # where not pinned or not known
    pinned_by: str = ""

    def to_dict(self) -> dict:
        f = lambda v: None if v is None or not math.isfinite(v) else float(v)  # noqa: E731
        return {"value": f(self.value), "uncertainty": f(self.uncertainty),
                "pinned_by_data": bool(self.pinned_by_data),
                "interval": [f(self.interval[0]), f(self.interval[1])], "source": self.source,
                "pinned_by": self.pinned_by}


@dataclass
class CalibrationResult:
    method: str                                  # "sequential" or "joint"
    parameters: dict[str, ParamEstimate]
    n_simulations: int                           # distinct runs the calibration used
    tables: dict = field(default_factory=dict)   # name -> DataFrame (also written as CSV)
    warnings: list[str] = field(default_factory=list)
    confirmation: list[dict] = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    others: dict = field(default_factory=dict)   # e.g. {"joint": CalibrationResult}
    # this session's facts (times, paths, runs simulated or reused, scheduler): written to
    # provenance.json, not calibration.json, which holds only what the inputs determine
    session: dict = field(default_factory=dict)
    simulations: int | None = None               # distinct virtual trials of the whole job
    identifiability: dict | None = None          # the plan before any run (campaign.plan)

    def values(self) -> dict[str, float]:
        return {k: v.value for k, v in self.parameters.items()}

    def to_dict(self) -> dict:
        d = {"method": self.method}
        if self.simulations is not None:
            d["simulations"] = int(self.simulations)
        return d | {"parameters": {n: self.parameters[n].to_dict() for n in PARAMETER_NAMES
                               if n in self.parameters},
                "n_simulations": int(self.n_simulations),
                "warnings": list(self.warnings),
                "confirmation": _jsonable(self.confirmation),
                "provenance": _jsonable(self.provenance)} | (
            {"identifiability": _jsonable(self.identifiability)} if self.identifiability else {})


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_calibration_json(result: CalibrationResult, path) -> Path:
    """Write ``calibration.json``: the six parameters (value, uncertainty, pinned_by_data,
    interval), the warnings, the confirmation runs and the provenance. Nothing in it depends
    on the machine, the time, the folder or the store's state (``result.session`` goes to
    provenance.json), so the same lab and options give the same bytes (docs/campaign.md)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = result.to_dict()
    if result.others:
        d["other_calibrators"] = {k: v.to_dict() for k, v in result.others.items()}
    path.write_text(json.dumps(d, indent=2) + "\n")
    return path


def write_tables(tables: dict, out_dir) -> list[Path]:
    out = []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        p = out_dir / f"{name}.csv"
        df.to_csv(p, index=False)
        out.append(p)
    return out
