"""The calibrated parameter set that the exporters write and the importers read.

``calibration.json`` (written by ``kg calibrate`` / ``kg demo``,
``pipelines.calibrate.result.write_calibration_json``) holds the six contact parameters as
``{"parameters": {name: {"value", "uncertainty", "pinned_by_data", "interval", "source"}}}``;
``kg calibrate --effect`` adds ``"effects"``. The rolling-friction model is the one the
campaign's simulator used: kgsim's ``Params.rolling_model`` (default ``"cdt"``), named in the
provenance's simulator tag (``...:rolling=cdt:...``) or in a top-level ``"rolling_model"``.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from kgvision.errors import UserError

from pipelines.paper import PARAMETER_NAMES

ROLLING_MODELS = ("cdt", "epsd", "none")     # kgsim.experiments._params.ROLLING_MODELS
RESTITUTIONS = ("stalk_steel_cr", "stalk_stalk_cr")

# what each parameter is, in words (for the headers of the exported files)
DESCRIPTION = {
    "stalk_steel_csf": "coefficient of static friction, stalk-steel",
    "stalk_steel_cr": "coefficient of restitution, stalk-steel",
    "stalk_stalk_cr": "coefficient of restitution, stalk-stalk",
    "stalk_stalk_csf": "coefficient of static friction, stalk-stalk",
    "stalk_stalk_crf": "coefficient of rolling friction, stalk-stalk",
    "stalk_steel_crf": "coefficient of rolling friction, stalk-steel",
}


@dataclass(frozen=True)
class Estimate:
    """One parameter: value, one standard uncertainty (None: not known), whether the data pinned
    it down (None: not known, e.g. imported from another code), the 95 % interval, its source."""

    value: float
    uncertainty: float | None = None
    pinned_by_data: bool | None = None
    interval: tuple | None = None
    source: str = ""

    def to_dict(self) -> dict:
        return {"value": self.value, "uncertainty": self.uncertainty,
                "pinned_by_data": self.pinned_by_data,
                "interval": None if self.interval is None else list(self.interval),
                "source": self.source}


@dataclass(frozen=True)
class CalibratedSet:
    """The six calibrated contact parameters with the model choices they belong to.

    ``sha256`` is the hash of the ``calibration.json`` bytes it was read from (empty if built
    in memory); ``digest()`` the hash of the parameter set itself, which an export -> import
    round trip keeps.
    """

    parameters: dict            # name -> Estimate, every name of PARAMETER_NAMES
    rolling_model: str = "cdt"
    rolling_damping: float = 0.3          # eta_r of EPSD (kgsim.materials.MaterialSet)
    effects: dict = field(default_factory=dict)
    method: str = ""
    source: str = ""
    sha256: str = ""

    def __post_init__(self):
        missing = [n for n in PARAMETER_NAMES if n not in self.parameters]
        if missing:
            raise UserError(f"{self.source or 'parameter set'}: missing parameters "
                            f"{', '.join(missing)}")
        if self.rolling_model not in ROLLING_MODELS:
            raise UserError(f"{self.source or 'parameter set'}: rolling model "
                            f"{self.rolling_model!r} unknown; expected one of {ROLLING_MODELS}")
        for n in PARAMETER_NAMES:
            check_value(n, self.parameters[n].value, self.source or "parameter set")

    def value(self, name: str) -> float:
        return self.parameters[name].value

    def values(self) -> dict:
        return {n: self.parameters[n].value for n in PARAMETER_NAMES}

    def not_pinned(self) -> list[str]:
        return [n for n in PARAMETER_NAMES if self.parameters[n].pinned_by_data is not True]

    def digest(self) -> str:
        """sha256 of the parameter set (values, uncertainties, pinned flags, intervals, model)."""
        doc = {"parameters": {n: self.parameters[n].to_dict() for n in PARAMETER_NAMES},
               "rolling_model": self.rolling_model, "rolling_damping": self.rolling_damping}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()

    def to_params(self):
        """kgsim's ``Params`` at these values (for running kgsim's virtual tests)."""
        from kgsim.experiments import Params
        return Params(rolling_model=self.rolling_model, **self.values())


def check_value(name: str, v, source: str) -> float:
    """A physically possible value of parameter ``name`` or a ``UserError`` naming it."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise UserError(f"{source}: parameter '{name}': expected a finite number, got {v!r}")
    if name in RESTITUTIONS and not 0.0 < v <= 1.0:
        raise UserError(f"{source}: parameter '{name}': a coefficient of restitution must lie "
                        f"in (0, 1] (no collision returns more energy than it had), got {v}")
    if v < 0:
        raise UserError(f"{source}: parameter '{name}': a friction coefficient must be >= 0, "
                        f"got {v}")
    return float(v)


def _estimate(name: str, d, source: str) -> Estimate:
    if not isinstance(d, dict):
        return Estimate(check_value(name, d, source))
    if "value" not in d:
        raise UserError(f"{source}: parameters.{name}: expected a 'value' key, got {sorted(d)}")
    u = d.get("uncertainty")
    if u is not None:
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not u >= 0:
            raise UserError(f"{source}: parameters.{name}.uncertainty: expected a number >= 0 "
                            f"or null, got {u!r}")
        u = float(u)
    pin = d.get("pinned_by_data")
    if pin is not None and not isinstance(pin, bool):
        raise UserError(f"{source}: parameters.{name}.pinned_by_data: expected true, false or "
                        f"null, got {pin!r}")
    iv = d.get("interval")
    if iv is not None:
        if not (isinstance(iv, (list, tuple)) and len(iv) == 2):
            raise UserError(f"{source}: parameters.{name}.interval: expected [low, high], "
                            f"got {iv!r}")
        iv = tuple(None if x is None else float(x) for x in iv)
    return Estimate(check_value(name, d["value"], source), u, pin, iv, str(d.get("source", "")))


def _rolling_model(doc: dict) -> str:
    if isinstance(doc.get("rolling_model"), str):
        return doc["rolling_model"]
    m = re.search(r"rolling=(\w+)", json.dumps(doc.get("provenance", {})))
    return m.group(1) if m else "cdt"


def read_calibration(path) -> CalibratedSet:
    """Read ``calibration.json``; every problem is a ``UserError`` naming the file and key."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{p}: calibration file not found") from None
    except OSError as exc:
        raise UserError(f"{p}: cannot read the calibration file ({exc.strerror})") from None
    try:
        doc = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("parameters"), dict):
        raise UserError(f"{p}: expected a calibration.json object with 'parameters' "
                        f"{{name: {{\"value\": x, \"uncertainty\": u, ...}}}}")
    pars = doc["parameters"]
    unknown = sorted(set(pars) - set(PARAMETER_NAMES))
    if unknown:
        raise UserError(f"{p}: unknown parameters {', '.join(unknown)}; expected "
                        f"{', '.join(PARAMETER_NAMES)}")
    missing = [n for n in PARAMETER_NAMES if n not in pars]
    if missing:
        raise UserError(f"{p}: parameters missing: {', '.join(missing)}")
    est = {n: _estimate(n, pars[n], str(p)) for n in PARAMETER_NAMES}
    effects = doc.get("effects") or {}
    if isinstance(effects, list):
        effects = {e: {} for e in effects}
    rd = doc.get("rolling_damping", 0.3)
    return CalibratedSet(est, rolling_model=_rolling_model(doc),
                         rolling_damping=float(rd), effects=dict(effects),
                         method=str(doc.get("method", "")), source=str(p),
                         sha256=hashlib.sha256(raw).hexdigest())


def write_calibration(cs: CalibratedSet, path, imported_from: str = "", fmt: str = "",
                      warnings: list | None = None) -> Path:
    """Write ``cs`` as a ``calibration.json`` that ``kg compare`` / ``kg diagnose`` read
    (``pipelines.models.load_calibration``) and ``kg export`` reads back unchanged."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"method": cs.method or "import",
           "parameters": {n: cs.parameters[n].to_dict() for n in PARAMETER_NAMES},
           "rolling_model": cs.rolling_model, "rolling_damping": cs.rolling_damping,
           "n_simulations": 0, "warnings": list(warnings or []),
           "provenance": {"imported_from": imported_from, "format": fmt,
                          "parameter_set_sha256": cs.digest()}}
    if cs.effects:
        doc["effects"] = cs.effects
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path
