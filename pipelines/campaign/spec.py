"""Run specifications and their hash keys.

A *run* is one virtual bench test: ``(test, conditions, params, seed, options)``. The simulator
is an injected callable ``simulator(spec) -> dict`` that returns the measured record's values
(``H1_mm``, ``angle_deg``, ``distance_mm``, ... plus any extras). The key of a run is the
sha256 of the canonical JSON of its inputs together with the simulator's model version and
the physical effects switched on, so a changed model never reuses an old result.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable


def _canon(obj: Any) -> Any:
    """JSON-ready copy with floats rounded to 12 significant digits (so 0.1+0.2 == 0.3)."""
    if isinstance(obj, dict):
        return {str(k): _canon(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):   # numpy scalar
        obj = obj.item()
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        if not math.isfinite(obj):
            return repr(obj)
        if obj == int(obj) and abs(obj) < 2**53:
            return int(obj)       # 350.0 and 350 are the same condition
        return float(f"{obj:.12g}")
    raise TypeError(f"cannot hash a {type(obj).__name__} in a run spec: {obj!r}")


def canonical_json(obj: Any) -> str:
    return json.dumps(_canon(obj), sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class RunSpec:
    """One virtual bench-test run. ``conditions``: bench settings (surface, rpm, ...);
    ``params``: contact parameters by name; ``options``: numerical options (quick, sizes)."""

    test: str
    conditions: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    seed: int = 0
    options: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"test": self.test, "conditions": _canon(self.conditions),
                "params": _canon(self.params), "seed": int(self.seed),
                "options": _canon(self.options)}

    @classmethod
    def from_dict(cls, d: dict) -> "RunSpec":
        return cls(d["test"], dict(d.get("conditions", {})), dict(d.get("params", {})),
                   int(d.get("seed", 0)), dict(d.get("options", {})))


def run_key(spec: RunSpec, version: str = "", effects: tuple | list = (),
            context: dict | None = None) -> str:
    """sha256 of the canonical JSON of the run's inputs, the model version, the effects and
    the simulator's ``context`` for this spec (what the result depends on beyond the spec:
    engine source, bench configuration, templates; ``fingerprint.dem_context``)."""
    payload = {"spec": spec.to_dict(), "version": str(version),
               "effects": sorted(str(e) for e in effects)}
    if context:
        payload["context"] = context
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()


@dataclass(frozen=True)
class Simulator:
    """An injected simulator: ``fn(spec) -> dict``, its model ``version`` and the ``effects``
    switched on (both enter the run key). ``fn`` must be picklable (a module-level function or
    a picklable object) to run in worker processes or on a Dask cluster."""

    fn: Callable[[RunSpec], dict]
    version: str = "unversioned"
    effects: tuple = ()
    context: Callable[[RunSpec], dict] | None = None    # spec -> what else the result needs

    def key(self, spec: RunSpec) -> str:
        return run_key(spec, self.version, self.effects,
                       self.context(spec) if self.context is not None else None)

    def __call__(self, spec: RunSpec) -> dict:
        return self.fn(spec)


def as_simulator(sim) -> Simulator:
    """Accept a ``Simulator`` or a bare callable (taking ``version``/``effects`` attributes
    from it when it has them)."""
    if isinstance(sim, Simulator):
        return sim
    if not callable(sim):
        raise TypeError(f"simulator must be callable, got {type(sim).__name__}")
    return Simulator(sim, str(getattr(sim, "version", "unversioned")),
                     tuple(getattr(sim, "effects", ())), getattr(sim, "key_context", None))


def canonical_spec(spec: RunSpec) -> RunSpec:
    """The spec as its key sees it (floats to 12 significant digits, 350.0 -> 350): what a
    simulator is given, so that a stored result is a function of its key alone (two specs
    differing below the key's rounding would otherwise store whichever ran first)."""
    return RunSpec.from_dict(spec.to_dict())
