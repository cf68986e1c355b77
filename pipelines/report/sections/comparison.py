"""The report's section "Model against measurement"."""
from __future__ import annotations

import pandas as pd

from .. import _figures as F
from .._html import esc, note
from ._common import ALL_CONDITIONS, Missing, Ctx, parse_condition, _png


# ================================================================ 6. comparison
def comparison(ctx: Ctx) -> str:
    a = ctx.art
    if not a.exists("compare.csv") and not a.exists("trends.csv"):
        raise Missing(["compare.csv", "trends.csv"], "kg compare")
    out = []
    c, err = ctx.soft(a.csv, "compare.csv")
    out.append(err)
    if c is not None and not len(c):
        out.append(note("compare.csv has no rows.", "missing"))
        ctx.problems.append("compare.csv: no rows")
    elif c is not None:
        flag = "flag" if "flag" in c.columns else None
        nflag = int(c["flag"].map(F._truthy).sum()) if flag else 0
        out.append(f"<p>{len(c)} measured quantities beside the model's predictions; "
                   f"<b>{nflag}</b> differ by more than their uncertainties allow "
                   "(highlighted).</p>")
        out.append(ctx.doc.table(c, "compare", "compare.csv: measured mean and uncertainty, "
                                 "prediction and its uncertainty, error = predicted - measured,"
                                 " rel_error = error / measured (fraction).", flag_col=flag))
        out.append(_png(ctx, F.parity_figure(c), "Parity plot: predicted against measured, "
                        "bars are one standard uncertainty; red points are flagged."))
        conds = pd.DataFrame([parse_condition(k) for k in c.get("condition", pd.Series(
            "", index=c.index))], index=c.index)
        for k in ALL_CONDITIONS:
            if k in c.columns and k not in conds.columns:
                conds[k] = c[k]
        if "rel_error_pct" in c.columns:
            rel = pd.to_numeric(c["rel_error_pct"], errors="coerce")
        elif "rel_error" in c.columns:
            rel = 100 * pd.to_numeric(c["rel_error"], errors="coerce")
        else:
            rel = 100 * (pd.to_numeric(c["predicted"], errors="coerce")
                         - pd.to_numeric(c["measured_mean"], errors="coerce")) \
                / pd.to_numeric(c["measured_mean"], errors="coerce")
        cols = [k for k in conds.columns if conds[k].notna().any()]
        if cols:
            out.append(_png(ctx, F.residual_figure(pd.concat([c[["quantity"]], conds], axis=1),
                                                   cols, rel),
                            "Relative error (model - lab) against each condition."))
    elif not err:
        ctx.absent.append("compare.csv")
    tr, err = ctx.soft(a.csv, "trends.csv")
    out.append(err)
    if tr is not None and not len(tr):
        out.append(ctx.h3("comparison-trends", "Residual trends"))
        out.append('<p class="meta">trends.csv is empty: no quantity had enough conditions '
                   "to test the residual against them.</p>")
    elif tr is not None:
        out.append(ctx.h3("comparison-trends", "Residual trends"))
        sig = tr["significant"].map(F._truthy) if "significant" in tr.columns else None
        items = []
        for i, r in tr.iterrows():
            strong = sig is not None and sig[i]
            s = esc(r["statement"])
            items.append(f"<li>{'<b>' + s + '</b>' if strong else s}</li>")
        out.append('<ul class="statements">' + "".join(items) + "</ul>")
        out.append(ctx.doc.table(tr, "trends", "trends.csv: residuals regressed on each "
                                 "condition (slope, p-value).",
                                 flag_col="significant" if sig is not None else None))
    elif not err:
        ctx.absent.append("trends.csv")
    return "".join(out)
