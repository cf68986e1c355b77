"""The report's section "Provenance"."""
from __future__ import annotations

import pandas as pd

from .._artifacts import ArtifactError
from .._html import esc, fmt
from ._common import Missing, Ctx


# ================================================================ 8. provenance
def provenance(ctx: Ctx) -> str:
    a = ctx.art
    calp = None
    try:
        if a.exists("calibration.json"):
            calp = a.json("calibration.json").get("provenance")
    except ArtifactError:
        pass
    if not isinstance(calp, dict) or not calp:
        calp = None
    if not a.exists("provenance.json") and calp is None:
        raise Missing(["provenance.json"], "kg measure / calibrate / compare / diagnose")
    out = []
    if a.exists("provenance.json"):
        out.append(_provenance_tables(ctx, a.json("provenance.json"), "provenance"))
    else:
        ctx.absent.append("provenance.json")
    if calp is not None:
        out.append(ctx.h3("provenance-calibration", "Calibration (calibration.json)"))
        out.append(_provenance_tables(ctx, calp, "calibration_provenance"))
    return "".join(out)


def _provenance_tables(ctx: Ctx, p: dict, slug: str) -> str:
    out = []
    scal = {k: v for k, v in p.items() if not isinstance(v, (dict, list))}
    if scal:
        out.append(ctx.doc.table(pd.DataFrame({"item": list(scal),
                                               "value": [fmt(v) for v in scal.values()]}),
                                 slug, slug.replace("_", " ")))
    for k, v in p.items():
        if isinstance(v, dict):
            out.append(f"<h4>{esc(k)}</h4>")
            out.append(ctx.doc.table(pd.DataFrame({
                "key": list(v), "value": [fmt(x) if not isinstance(x, dict) else
                                          "; ".join(f"{a}={fmt(b)}" for a, b in x.items())
                                          for x in v.values()]}),
                f"{slug}_{k}", f"{slug.replace('_', ' ')}: {k}"))
        elif isinstance(v, list):
            out.append(f"<h4>{esc(k)}</h4>")
            if v and all(isinstance(x, dict) for x in v):
                out.append(ctx.doc.table(pd.DataFrame(v), f"{slug}_{k}",
                                         f"{slug.replace('_', ' ')}: {k}"))
            else:
                out.append("<p>" + esc(", ".join(fmt(x) for x in v)) + "</p>")
    return "".join(out)
