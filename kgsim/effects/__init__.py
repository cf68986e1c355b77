"""Body and field effects as plug-ins.

A new effect is one new file in this folder defining ``EFFECT = Effect(...)`` plus one line in
``_MODULES`` below. Kinds and the scalar kernel signature each must have (``@njit(cache=True)``,
parameters first, in the order of ``params``):

* ``"body"``: a force and torque on every free body, e.g. gravity, air drag, an air-flow field:
  ``kernel(*params, t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3) -> (fx, fy, fz, tx, ty, tz)``
  (world frame, SI; q = (w, x, y, z) body-to-world orientation).
* ``"restitution"``: changes the coefficient of restitution of a contact, e.g. a
  velocity-dependent restitution:
  ``kernel(*params, e, vn0, delta, Rstar, mstar, wall) -> e``; vn0 = normal approach speed at
  first touch, wall = 1 for a particle-wall contact, else 0. The engine then uses the EDEM
  damping map of that e for the contact.
* ``"normal"``: an extra normal force added to the repulsive Hertz + damping force (negative
  values attract), e.g. cohesion:
  ``kernel(*params, delta, vn, Rstar, Estar, wall) -> f``.

Switching an effect off removes it from the compiled step (kgsim.engine.codegen generates and
caches one step function per combination of active effects), so it costs nothing at run time.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field

from kgvision.errors import UserError

KINDS = ("body", "restitution", "normal")


@dataclass(frozen=True)
class Param:
    name: str
    default: float
    bounds: tuple[float, float]
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Effect:
    name: str
    kind: str
    kernel: object                  # the njit scalar kernel
    params: tuple[Param, ...]
    description: str
    tests: tuple[str, ...] = ()     # which virtual bench tests it can change (bounce, slope, pile, throw)
    default_on: bool = False

    def check_values(self, values: dict) -> list[float]:
        known = {p.name for p in self.params}
        for k in values:
            if k not in known:
                raise UserError(f"effect '{self.name}': unknown parameter '{k}'; known: {sorted(known)}")
        out = []
        for p in self.params:
            v = float(values.get(p.name, p.default))
            lo, hi = p.bounds
            if not (lo <= v <= hi):
                raise UserError(f"effect '{self.name}': parameter '{p.name}' = {v} outside [{lo}, {hi}] {p.unit}")
            out.append(v)
        return out


# the registry: one line per effect module in this folder
_MODULES = [
    "gravity",
    "drag_quadratic",
    "drag_linear",
    "air_jet",
    "restitution_viscoelastic",
    "cohesion_sjkr",
    "magnus_lift",
]

EFFECTS: dict[str, Effect] = {}
for _m in _MODULES:
    _e = importlib.import_module(f"kgsim.effects.{_m}").EFFECT
    if _e.kind not in KINDS:
        raise RuntimeError(f"effect {_e.name}: kind must be one of {KINDS}")
    EFFECTS[_e.name] = _e


def get(name: str) -> Effect:
    try:
        return EFFECTS[name]
    except KeyError:
        raise UserError(f"unknown effect '{name}'; known: {sorted(EFFECTS)}") from None


@dataclass
class ActiveEffect:
    effect: Effect
    values: list[float] = field(default_factory=list)
