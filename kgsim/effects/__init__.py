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
    "drag_power",
    "air_jet_family",
    "restitution_power",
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


# ------------------------------------------------------------------ user effects (--effects FILE)

_KERNEL_TAIL = {"body": 15, "restitution": 6, "normal": 5}   # arguments after the parameters
USER_EFFECTS_ENV = "KGCAL_EFFECTS_FILES"


def load_effects_file(path) -> list[str]:
    """Load a user's Python file defining ``EFFECT = Effect(...)`` (or ``EFFECTS = [...]``)
    with its njit kernel(s), and register the effect(s); returns their names.

    The file is imported as the module ``kgsim_user_<hash>`` (hash of its text, so the
    compiled step modules cached on disk stay valid across runs) and kept in ``sys.modules``, so the step module that ``kgsim.engine.codegen``
    generates can import the kernel by that name. The path is appended to the environment
    variable ``KGCAL_EFFECTS_FILES``, which this package reads on import: worker processes
    started from here (process pools, Dask workers on this machine) load the same files.
    """
    import hashlib
    import importlib.util
    import inspect
    import os
    import sys
    from pathlib import Path

    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise UserError(f"{path}: effects file not found")
    text = p.read_text()
    name = "kgsim_user_" + hashlib.sha1(text.encode()).hexdigest()[:12]
    mod = sys.modules.get(name)
    if mod is None:
        spec = importlib.util.spec_from_file_location(name, p)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
        except Exception as exc:            # the user's code: report, do not trace back
            del sys.modules[name]
            raise UserError(f"{p}: could not be imported: {type(exc).__name__}: {exc}") from None
    effs = getattr(mod, "EFFECTS", None) or ([mod.EFFECT] if hasattr(mod, "EFFECT") else [])
    if not effs:
        raise UserError(f"{p}: defines no EFFECT = kgsim.effects.Effect(...) (nor EFFECTS)")
    names = []
    for e in effs:
        if not isinstance(e, Effect):
            raise UserError(f"{p}: EFFECT must be a kgsim.effects.Effect, got {type(e).__name__}")
        if e.kind not in KINDS:
            raise UserError(f"{p}: effect '{e.name}': kind must be one of {KINDS}, got {e.kind!r}")
        fn = getattr(e.kernel, "py_func", None)
        if fn is None:
            raise UserError(f"{p}: effect '{e.name}': the kernel must be a numba @njit function")
        nargs = len(inspect.signature(fn).parameters)
        want = len(e.params) + _KERNEL_TAIL[e.kind]
        if nargs != want:
            raise UserError(f"{p}: effect '{e.name}': a {e.kind} kernel with {len(e.params)} "
                            f"parameter(s) takes {want} arguments (parameters, then the "
                            f"{e.kind} arguments listed in kgsim.effects), it takes {nargs}")
        old = EFFECTS.get(e.name)
        if old is not None and old.kernel.__module__ != name and \
                not old.kernel.__module__.startswith("kgsim_user_"):
            raise UserError(f"{p}: effect name '{e.name}' is a built-in effect; choose another")
        EFFECTS[e.name] = e
        names.append(e.name)
    files = [f for f in os.environ.get(USER_EFFECTS_ENV, "").split(os.pathsep) if f]
    if str(p) not in files:
        os.environ[USER_EFFECTS_ENV] = os.pathsep.join(files + [str(p)])
    return names


def _load_env_effects() -> None:
    import os
    for f in os.environ.get(USER_EFFECTS_ENV, "").split(os.pathsep):
        if f:
            try:
                load_effects_file(f)
            except UserError:
                pass            # a file gone since the parent loaded it: the parent reported it


_load_env_effects()
