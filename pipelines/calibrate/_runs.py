"""Running a step's simulations and reading their values: shared by the sequential
calibration and the steps it hands on (``pipelines.campaign.stacking``), so that neither
imports the other."""
from __future__ import annotations

import math


def _run(ctx, specs, desc):
    res = ctx.runner.run(specs, desc=desc)
    ctx.keys.update(ctx.runner.sim.key(s) for s in specs)
    return res


def _value(res: dict, obs: str) -> float:
    v = res.get(obs, math.nan)
    return float(v) if res.get("_status", "ok") == "ok" and v is not None else math.nan
