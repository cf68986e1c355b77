"""Contact parameters of a virtual bench test: the six the paper calibrates, plus the model choices.

The defaults are the paper's calibrated set (its Conclusions and Tables 2-9): stalk-steel static
friction 0.372, stalk-steel restitution 0.656, stalk-stalk restitution 0.523, stalk-stalk static
friction 0.393, stalk-stalk rolling friction 0.072, stalk-steel rolling friction 0.144.
``pipelines.paper.CALIBRATED`` holds the same numbers; they are repeated here because ``kgsim``
must not import ``pipelines`` (dependencies point ``pipelines -> kgsim -> kgvision``), and a test
checks that both agree.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from kgvision.errors import UserError

# the six names, spelled as pipelines.paper.PARAMETER_NAMES
PARAMETER_NAMES = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr",
                   "stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")
ROLLING_MODELS = ("cdt", "epsd", "none")


@dataclass(frozen=True)
class Params:
    """Contact parameters of one virtual test (dimensionless coefficients).

    ``rolling_model``: ``"cdt"`` constant directional torque (EDEM's standard rolling friction,
    "type A"; LIGGGHTS ``cdt``), ``"epsd"`` elastic-plastic spring-dashpot (EDEM "type C",
    Ai et al. 2011, Powder Technol. 206:269, doi:10.1016/j.powtec.2010.09.030), or ``"none"``.
    The paper used EDEM with its standard rolling friction, hence ``"cdt"`` by default.
    ``extra`` is passed through to the engine's interaction (e.g. an effect's coefficients).
    """

    stalk_steel_csf: float = 0.372
    stalk_steel_cr: float = 0.656
    stalk_stalk_cr: float = 0.523
    stalk_stalk_csf: float = 0.393
    stalk_stalk_crf: float = 0.072
    stalk_steel_crf: float = 0.144
    rolling_model: str = "cdt"
    # coefficients of dynamic friction follow the static ones (Hertz-Mindlin has one mu)
    # optional engine effects (kgsim.effects.EFFECTS): names, or (name, {param: value}) pairs
    effects: tuple = ()
    # (an entry may also be (name, {param: value}): an effect with its parameters; see
    # effect_settings)

    def __post_init__(self):
        object.__setattr__(self, "effects", _normalise_effects(self.effects))
        for k in PARAMETER_NAMES:
            v = getattr(self, k)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise UserError(f"parameter '{k}': expected a finite number >= 0, got {v!r}")
        for k in ("stalk_steel_cr", "stalk_stalk_cr"):
            if not 0.0 < getattr(self, k) <= 1.0:
                raise UserError(f"parameter '{k}': a restitution coefficient must lie in (0, 1], "
                                f"got {getattr(self, k)!r}")
        if self.rolling_model not in ROLLING_MODELS:
            raise UserError(f"parameter 'rolling_model': expected one of {ROLLING_MODELS}, "
                            f"got {self.rolling_model!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["effects"] = [e if isinstance(e, str) else [e[0], dict(e[1])] for e in self.effects]
        return d

    def effect_settings(self) -> list:
        """``[(name, {param: value}), ...]`` of the effects to switch on (defaults: {})."""
        return [(e, {}) if isinstance(e, str) else (e[0], dict(e[1])) for e in self.effects]

    def replace(self, **kw) -> "Params":
        return dataclasses.replace(self, **kw)

    @classmethod
    def from_dict(cls, d: dict, source: str = "params") -> "Params":
        """Build from a mapping; unknown keys are a ``UserError`` naming the key and ``source``."""
        if not isinstance(d, dict):
            raise UserError(f"{source}: expected a JSON object of parameter names to values")
        known = {f.name for f in dataclasses.fields(cls)}
        kw = {}
        for k, v in d.items():
            if k not in known:
                raise UserError(f"{source}: unknown parameter '{k}'; expected some of "
                                f"{', '.join(sorted(known))}")
            if k in PARAMETER_NAMES:
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    raise UserError(f"{source}: parameter '{k}': expected a number, "
                                    f"got {v!r}") from None
            if k == "effects":
                v = _normalise_effects(v)
            kw[k] = v
        try:
            return cls(**kw)
        except UserError as exc:
            raise UserError(f"{source}: {exc}") from None

    @classmethod
    def from_file(cls, path) -> "Params":
        """Read a JSON file ``{"stalk_steel_cr": 0.6, ...}``; a ``calibration.json`` whose
        parameters sit under ``"values"`` or ``"parameters"`` is accepted too."""
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except FileNotFoundError:
            raise UserError(f"{p}: parameter file not found") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}): "
                            f"{exc.msg}") from None
        if isinstance(d, dict):
            for key in ("values", "parameters"):
                if isinstance(d.get(key), dict):
                    d = d[key]
                    break
        if isinstance(d, dict):
            # values given as {"value": x, "u": ...} objects
            d = {k: (v["value"] if isinstance(v, dict) and "value" in v else v)
                 for k, v in d.items()}
        return cls.from_dict(d, source=str(p))


def _normalise_effects(effects) -> tuple:
    """Effect entries as hashable ``name`` or ``(name, ((param, value), ...))``; a mapping
    ``{name: {param: value}}`` or ``[name, {param: value}]`` pairs are accepted."""
    if isinstance(effects, dict):
        effects = list(effects.items())
    out = []
    for e in effects or ():
        if isinstance(e, str):
            out.append(e)
            continue
        try:
            name, kv = e
            kv = dict(kv)
        except (TypeError, ValueError):
            raise UserError(f"parameter 'effects': expected names or (name, {{param: value}}) "
                            f"pairs, got {e!r}") from None
        if not kv:
            out.append(str(name))
            continue
        try:
            kv = tuple(sorted((str(k), float(v)) for k, v in kv.items()))
        except (TypeError, ValueError):
            raise UserError(f"parameter 'effects': effect '{name}': parameter values must be "
                            f"numbers, got {kv!r}") from None
        out.append((str(name), kv))
    return tuple(out)


CALIBRATED = Params()
