"""Verification rows that know their power: can a comparison of model and bench decide?

A relative error from two simulated runs against a bench spread of 200 mm is not a 23 % miss:
the simulated mean is itself uncertain by its runs' scatter over the square root of their
number, and the bench mean by its own. Each row here gets

* ``diff_u``: the standard uncertainty of (simulation - bench), the bench mean's u and the
  simulated mean's ``sim_std / sqrt(n_sim)`` combined (GUM, JCGM 100:2008, sec. 5.1.2); with
  fewer than two simulated runs the simulated mean's u is unknown, and the bench's trial
  scatter is used for it when the bench's repeat count is known (the same trial, the same
  scatter), else the row cannot be decided;
* the 95 % interval of the relative difference;
* ``decision``: ``agrees`` (the interval lies within +-``tolerance`` of the bench),
  ``differs`` (the interval excludes 0), or ``cannot tell`` (the interval holds 0 and reaches
  past the tolerance: too few runs to say either);
* ``n_sim_needed``: the simulated runs after which the simulated mean is known at least as
  well as the bench's (``sim_std^2 / bench_u^2``), so that the comparison's power is the lab's.
"""
from __future__ import annotations

import math

import pandas as pd

Z95 = 1.959963984540054
DECISIONS = ("agrees", "differs", "cannot tell")


def _f(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def decide_row(bench, bench_u, simulation, sim_std, n_sim, bench_n=None,
               tolerance: float = 0.05) -> dict:
    """The decision for one verification row (see the module doc)."""
    b, bu, s = _f(bench), _f(bench_u), _f(simulation)
    sd, n = _f(sim_std), _f(n_sim)
    bn = _f(bench_n)
    out = {"diff_u": math.nan, "rel_diff_lo_pct": math.nan, "rel_diff_hi_pct": math.nan,
           "n_sim_needed": math.nan, "decision": "cannot tell", "why": ""}
    if not (math.isfinite(b) and math.isfinite(s)) or b == 0:
        out["why"] = "no bench or simulated value"
        return out
    bu = bu if math.isfinite(bu) else 0.0
    if math.isfinite(n) and n >= 2 and math.isfinite(sd):
        su = sd / math.sqrt(n)
        scatter = sd
    elif math.isfinite(bn) and bn >= 1 and bu > 0:
        scatter = bu * math.sqrt(bn)              # the bench's trial scatter
        su = scatter / math.sqrt(n if math.isfinite(n) and n >= 1 else 1.0)
    else:
        out["why"] = (f"{'one simulated run' if n == 1 else 'no simulated scatter'}: the "
                      "simulated mean's uncertainty is unknown")
        return out
    du = math.hypot(bu, su)
    d = s - b
    lo, hi = (d - Z95 * du) / abs(b), (d + Z95 * du) / abs(b)
    out.update(diff_u=du, rel_diff_lo_pct=100 * lo, rel_diff_hi_pct=100 * hi)
    if bu > 0:
        out["n_sim_needed"] = int(math.ceil(scatter ** 2 / bu ** 2))
    if lo > 0 or hi < 0:
        out["decision"] = "differs"
        out["why"] = f"the 95 % interval of the difference, {100 * lo:+.1f} to {100 * hi:+.1f} %, excludes 0"
    elif -tolerance <= lo and hi <= tolerance:
        out["decision"] = "agrees"
        out["why"] = (f"the 95 % interval, {100 * lo:+.1f} to {100 * hi:+.1f} %, lies within "
                      f"+-{100 * tolerance:g} %")
    else:
        need = out["n_sim_needed"]
        have = n if math.isfinite(n) else 0
        # past the bench's precision more simulated runs do not narrow the interval: then the
        # bench's own u is what keeps the row open
        short = (f"too few runs to decide (about {need} simulated runs match the bench's "
                 "precision)" if math.isfinite(need) and need > have else
                 "too few runs to decide" if not math.isfinite(need) else
                 "the bench's own uncertainty is too wide to decide (more bench trials would "
                 "narrow it; more simulated runs would not)")
        out["why"] = (f"the 95 % interval, {100 * lo:+.1f} to {100 * hi:+.1f} %, holds 0 and "
                      f"reaches past +-{100 * tolerance:g} %: " + short)
    return out


def decide(table: pd.DataFrame, tolerance: float = 0.05) -> pd.DataFrame:
    """``verification.csv``'s rows with the columns of :func:`decide_row` added.

    Expects ``bench, bench_u, simulation, simulation_std, n_sim`` (and optionally
    ``bench_n``)."""
    rows = []
    for _, r in table.iterrows():
        rows.append(decide_row(r.get("bench"), r.get("bench_u"), r.get("simulation"),
                               r.get("simulation_std"), r.get("n_sim"), r.get("bench_n"),
                               tolerance))
    extra = pd.DataFrame(rows, index=table.index)
    out = pd.concat([table, extra], axis=1)
    return out


def summary(table: pd.DataFrame) -> str:
    """One sentence: how many rows the verification can and cannot decide."""
    if "decision" not in table.columns or table.empty:
        return "no verification rows"
    c = table["decision"].value_counts()
    parts = [f"{int(c.get(k, 0))} {k}" for k in DECISIONS if c.get(k, 0)]
    return (f"verification: {', '.join(parts)} of {len(table)} rows"
            + ("; a row that cannot tell needs more simulated runs, not a correction"
               if c.get("cannot tell", 0) else ""))
