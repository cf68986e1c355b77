"""The four bench tests of the paper as virtual experiments in the DEM, and kgcal's rolling
onset on the slope bench (``roll``: one free stalk across the tilting plate).

Each test is a frozen config dataclass (geometry as data, the paper's values as defaults,
documented choices where the paper gives none) and a ``run_*`` function that returns the same
record type ``kgvision`` produces from lab media (``kgvision.records``), with ``source="sim"``
and provenance holding the seed, the parameters, the config and the run's cost.

The one entry point for calibration loops is ``simulate``::

    rec = simulate("bounce", {"surface": "steel", "release_height_mm": 350},
                   Params(stalk_steel_cr=0.6), seed=3, quick=True)

``quick=True`` gives sizes that run in well under a minute on two cores (the test suite's
sizes); ``quick=False`` the paper-scale bench (see docs/virtual_tests.md for both).
"""
from __future__ import annotations

import dataclasses

from kgvision.errors import UserError

from ._params import CALIBRATED, PARAMETER_NAMES, Params
from .bounce import BounceConfig, run_bounce
from .pile import PileConfig, filled_funnel, run_pile
from .roll import RollConfig, run_roll
from .slope import SlopeConfig, pinned_pair, run_slope
from .throw import LaunchState, ThrowConfig, fly, run_throw

__all__ = ["CALIBRATED", "PARAMETER_NAMES", "Params", "BounceConfig", "PileConfig",
           "SlopeConfig", "ThrowConfig", "LaunchState", "RollConfig", "run_bounce", "run_pile",
           "run_slope", "run_roll",
           "run_throw", "fly", "filled_funnel", "pinned_pair", "simulate", "config_for"]

TESTS = ("bounce", "slope", "pile", "throw", "roll")

# conditions (runs.csv column names) -> config fields
_COND = {
    "bounce": {"surface": "surface", "release_height_mm": "H0_mm", "H0_mm": "H0_mm",
               "orientation": "orientation", "template": "template"},
    "slope": {"orientation": "orientation", "template": "template",
              "tilt_rate_deg_s": "tilt_rate_deg_s"},
    "pile": {"n_stalks": "n_stalks"},
    "throw": {"rpm": "rpm", "n_stalks": "n_stalks", "drop_mm": "drop_mm"},
    "roll": {"surface": "surface", "template": "template", "tilt_rate_deg_s": "tilt_rate_deg_s"},
}
# quick roll: the slow tilt starts this far below the lowest onset the parameter box gives
# (23.8 deg on stalk rails at stalk-stalk rolling friction 0.01, 24.4 deg on steel at 0.05:
# docs/virtual_tests.md, "Rolling onset"); the stalk settles on the flat plate first, so the
# onset does not depend on where the slow tilt starts (sd 0.03 deg over 5 placements at start
# 15 and 21 deg, the same values)
ROLL_QUICK_START_DEG = 20.0


def config_for(test: str, conditions: dict | None = None, quick: bool = False,
               params: Params | None = None):
    """The config of ``test`` for runs.csv-style ``conditions`` at quick or paper scale."""
    conditions = dict(conditions or {})
    if test not in TESTS:
        raise UserError(f"unknown test {test!r}; expected one of {TESTS}")
    mapping = _COND[test]
    kw = {}
    for k, v in conditions.items():
        if k not in mapping:
            raise UserError(f"{test} conditions: unknown key '{k}'; expected some of "
                            f"{sorted(mapping)}")
        if v is None or v == "":
            continue
        kw[mapping[k]] = v
    if test == "bounce":
        if "H0_mm" in kw:
            kw["H0_mm"] = float(kw["H0_mm"])
        return BounceConfig(**kw)
    if test == "slope":
        if quick:
            # start a few degrees below the friction angle: the pair sticks until then anyway
            import math
            mu = (params or Params()).stalk_steel_csf
            kw.setdefault("start_deg", max(0.0, math.degrees(math.atan(mu)) - 3.0))
            kw.setdefault("tilt_rate_deg_s", 3.0)
        return SlopeConfig(**kw)
    if test == "roll":
        if quick:
            kw.setdefault("start_deg", ROLL_QUICK_START_DEG)
            kw.setdefault("tilt_rate_deg_s", 3.0)
        if "tilt_rate_deg_s" in kw:
            kw["tilt_rate_deg_s"] = float(kw["tilt_rate_deg_s"])
        return RollConfig(**kw)
    if test == "pile":
        from .pile import QUICK
        base = QUICK if quick else PileConfig()
        return dataclasses.replace(base, **{k: int(v) for k, v in kw.items()})
    if test == "throw":
        from .throw import QUICK_N
        if "rpm" in kw:
            kw["rpm"] = float(kw["rpm"])
        if quick:
            kw.setdefault("n_stalks", QUICK_N)
        return ThrowConfig(**kw)


def simulate(test: str, conditions: dict | None = None, params: Params | dict | None = None,
             seed: int = 0, quick: bool = False, run_id: str | None = None, **kw):
    """Run one virtual trial of ``test`` and return its record (or a ``MeasurementFailure``).

    Parameters
    ----------
    test : {"bounce", "slope", "pile", "throw", "roll"}
    conditions : dict
        The trial's runs.csv conditions (``surface``, ``release_height_mm``, ``orientation``,
        ``rpm``; see ``_COND``), plus a few size keys (``n_stalks``).
    params : Params or dict
        Contact parameters; a dict uses the paper's calibrated set for missing keys.
    seed : int
        Seed of every random choice (orientation, placement, filling).
    quick : bool
        Small sizes for tests and quick looks.
    kw : passed to the ``run_*`` function (e.g. ``cache_dir`` for the pile).
    """
    if params is None:
        params = Params()
    elif isinstance(params, dict):
        params = Params.from_dict(params)
    cfg = config_for(test, conditions, quick, params)
    runner = {"bounce": run_bounce, "slope": run_slope, "pile": run_pile,
              "throw": run_throw, "roll": run_roll}[test]
    return runner(cfg, params, seed=seed, run_id=run_id, **kw)
