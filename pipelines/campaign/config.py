"""The declarative campaign file (TOML, read with ``tomllib``).

``load_campaign(path=None)`` reads the file (default: the paper's campaign,
``pipelines/data/campaign_paper.toml``), checks it and returns a :class:`Campaign`; with
``quick=True`` the ``[quick]`` overrides are applied to every step. A mistake raises
``UserError`` naming the file, the step and the key.
"""
from __future__ import annotations

import copy
import hashlib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from kgvision.errors import UserError
from pipelines.paper import PARAMETER_NAMES

KINDS = ("sweep", "rsm", "verify")


@dataclass
class Campaign:
    raw: dict
    source: str
    sha256: str
    quick: bool = False
    steps: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.raw.get("campaign", {}).get("name", Path(self.source).stem)

    @property
    def seed(self) -> int:
        return int(self.raw.get("campaign", {}).get("seed", 1))

    @property
    def calibrators(self) -> list[str]:
        return list(self.raw.get("campaign", {}).get("calibrators", ["sequential"]))

    @property
    def parameters(self) -> dict:
        return self.raw["parameters"]

    def start(self) -> dict:
        return {n: float(p["start"]) for n, p in self.parameters.items()}

    def bounds(self) -> dict:
        return {n: (float(p["bounds"][0]), float(p["bounds"][1]))
                for n, p in self.parameters.items()}

    @property
    def tests(self) -> dict:
        return self.raw.get("tests", {})

    @property
    def joint(self) -> dict:
        return self.raw.get("joint", {})


def default_campaign_path():
    return resources.files("pipelines").joinpath("data/campaign_paper.toml")


# packaged campaigns by name (``kg calibrate --campaign joint``)
NAMED = {"paper": "campaign_paper.toml", "dem": "campaign_dem.toml",
         "joint": "campaign_joint.toml"}


def named_campaign(name: str):
    """The packaged campaign file of ``name`` (see ``NAMED``), or None."""
    if name in NAMED:
        return resources.files("pipelines").joinpath("data/" + NAMED[name])
    return None


def sweep_levels(step: dict) -> np.ndarray:
    lv = step["levels"]
    if isinstance(lv, dict):
        n = int(round((lv["stop"] - lv["start"]) / lv["step"])) + 1
        return np.round(lv["start"] + lv["step"] * np.arange(n), 10)
    return np.asarray(lv, dtype=float)


def _err(src, where, msg):
    raise UserError(f"{src}: {where}: {msg}")


def _check(raw: dict, src: str) -> None:
    params = raw.get("parameters")
    if not isinstance(params, dict) or not params:
        _err(src, "[parameters]", "missing; give start and bounds for each parameter")
    for n in PARAMETER_NAMES:
        if n not in params:
            _err(src, "[parameters]", f"missing parameter {n!r}")
    for n, p in params.items():
        if n not in PARAMETER_NAMES:
            _err(src, f"[parameters.{n}]", f"unknown parameter; expected one of "
                 f"{', '.join(PARAMETER_NAMES)}")
        b = p.get("bounds")
        if not (isinstance(b, list) and len(b) == 2 and b[0] < b[1]):
            _err(src, f"[parameters.{n}] bounds", "expected [low, high] with low < high")
        if not b[0] <= p.get("start", float("nan")) <= b[1]:
            _err(src, f"[parameters.{n}] start", f"expected a number within {b}")
    steps = raw.get("steps")
    if not isinstance(steps, list) or not steps:
        _err(src, "[[steps]]", "no steps")
    names = set()
    for i, s in enumerate(steps, start=1):
        where = f"step {i} ({s.get('name', '?')})"
        for key in ("name", "kind", "test", "observable"):
            if key not in s:
                _err(src, where, f"missing key {key!r}")
        if s["name"] in names:
            _err(src, where, "duplicate step name")
        names.add(s["name"])
        if s["kind"] not in KINDS:
            _err(src, f"{where} kind", f"expected one of {', '.join(KINDS)}, got {s['kind']!r}")
        if s["kind"] == "sweep":
            if s.get("parameter") not in PARAMETER_NAMES:
                _err(src, f"{where} parameter", f"expected one of {', '.join(PARAMETER_NAMES)}")
            try:
                lv = sweep_levels(s)
            except (KeyError, TypeError, ZeroDivisionError):
                _err(src, f"{where} levels", "expected {start, stop, step} or a list")
            if len(lv) < int(s.get("degree", 2)) + 1:
                _err(src, f"{where} levels", f"{len(lv)} levels cannot fit degree "
                     f"{s.get('degree', 2)}")
        if s["kind"] == "rsm":
            f = s.get("factors", [])
            if len(f) < 2 or any(x not in PARAMETER_NAMES for x in f):
                _err(src, f"{where} factors", "expected >= 2 parameter names")
            for key in ("steepest_ascent", "ccd"):
                if key not in s:
                    _err(src, where, f"missing table {key!r}")
            sa = s["steepest_ascent"]
            if len(sa.get("start", [])) != len(f) or len(sa.get("step", [])) != len(f):
                _err(src, f"{where} steepest_ascent", "start and step need one value per factor")
            if len(s["ccd"].get("unit", [])) != len(f):
                _err(src, f"{where} ccd.unit", "needs one value per factor")
        if s["kind"] == "verify" and not s.get("confirm_conditions"):
            _err(src, f"{where} confirm_conditions", "a verify step needs conditions")


def _apply_quick(raw: dict) -> dict:
    q = raw.get("quick", {})
    out = copy.deepcopy(raw)
    joint = out.setdefault("joint", {})
    for k, v in q.items():
        if k.startswith("joint_"):
            joint[k[len("joint_"):]] = v
        if k.startswith("gp_"):          # the gp calibrator's [gp] keys
            out.setdefault("gp", {})[k[len("gp_"):]] = v
    for s in out["steps"]:
        if isinstance(s.get("quick"), dict):     # a step's own [quick] overrides
            s.update(copy.deepcopy(s.pop("quick")))
        if "repeats" in q and "repeats" in s:
            s["repeats"] = int(q["repeats"])
        if "confirm_repeats" in q:
            s["confirm_repeats"] = int(q["confirm_repeats"])
        if s["kind"] == "sweep" and "sweep_levels" in q:
            lv = sweep_levels(s)
            s["levels"] = [float(x) for x in np.round(np.linspace(lv[0], lv[-1], int(q["sweep_levels"])), 10)]
        if s["kind"] == "rsm":
            if "ccd_centre_points" in q:
                s["ccd"]["centre_points"] = int(q["ccd_centre_points"])
            if "rsm_response" in q:
                s["response"] = q["rsm_response"]
            if "steepest_ascent_points" in q:
                s["steepest_ascent"]["points"] = int(q["steepest_ascent_points"])
    return out


def load_campaign(path=None, quick: bool = False) -> Campaign:
    """Read and check a campaign file (``None``: the paper's campaign); a dict is accepted."""
    if isinstance(path, Campaign):
        if quick and not path.quick:
            eff = _apply_quick(path.raw)
            return Campaign(eff, path.source, path.sha256, True, eff["steps"])
        return path
    if isinstance(path, dict):
        raw, src = copy.deepcopy(path), "<campaign dict>"
        import json
        data = json.dumps(raw, sort_keys=True, default=str).encode()
    else:
        named = named_campaign(path) if isinstance(path, str) and not Path(path).exists() \
            else None
        p = default_campaign_path() if path is None else (named or Path(path))
        src = str(p)
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise UserError(f"{src}: cannot read the campaign file ({exc.strerror})") from None
        try:
            raw = tomllib.loads(data.decode())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{src}: not a valid TOML campaign file: {exc}") from None
    _check(raw, src)
    eff = _apply_quick(raw) if quick else raw
    return Campaign(eff, src, hashlib.sha256(data).hexdigest(), quick, eff["steps"])
