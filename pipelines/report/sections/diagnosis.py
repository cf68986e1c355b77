"""The report's section "Diagnosis: the missing effect"."""
from __future__ import annotations

import pandas as pd

from .. import _figures as F
from .._artifacts import ArtifactError
from .._html import esc, fmt, note
from ._common import Missing, Ctx, _png, _float


# ================================================================ 7. diagnosis
def diagnosis(ctx: Ctx) -> str:
    a = ctx.art
    if not a.exists("diagnosis.json") and not a.exists("ledger.csv"):
        raise Missing(["diagnosis.json", "ledger.csv"], "kg diagnose")
    out = []
    d, err = ctx.soft(a.json, "diagnosis.json")
    out.append(err)
    if d is not None:
        verdict = d.get("verdict") or "(diagnosis.json has no verdict)"
        me = d.get("missing_effect")
        out.append(f'<div class="verdict"><b>Verdict.</b> {esc(verdict)}<br>'
                   f"<b>Status:</b> {esc(str(d.get('status') or 'not given'))}; "
                   f"<b>Missing effect:</b> {esc(me) if me else 'none reported'}</div>")
        ranked = d.get("ranked") or []
        if not isinstance(ranked, list):
            raise ArtifactError("diagnosis.json", "'ranked' must be a list of objects")
        rows = []
        for i, r in enumerate(ranked, 1):
            if not isinstance(r, dict):
                raise ArtifactError("diagnosis.json", f"ranked[{i - 1}] is not an object")
            p = r.get("parameters")
            ps = ", ".join(f"{k}={fmt(v)}" for k, v in p.items()) if isinstance(p, dict) \
                else fmt(p)
            eb, ea = _float(r.get("error_before")), _float(r.get("error_after"))
            rows.append({"rank": i, "effect": r.get("effect"), "parameters": ps,
                         "error_before_pct": None if eb is None else 100 * eb,
                         "error_after_pct": None if ea is None else 100 * ea,
                         "removed_pct": None if not eb or ea is None else 100 * (1 - ea / eb),
                         "delta_bic": _float(r.get("delta_bic")),
                         "p_value": _float(r.get("p_value")),
                         **{k: (_float(r[k]) if k.startswith(("delta", "p_", "gof")) else r[k])
                            for k in ("delta_aic", "gof_p", "explains", "description")
                            if k in r}})
        if rows:
            out.append(ctx.doc.table(pd.DataFrame(rows), "diagnosis_ranked",
                                     "diagnosis.json: candidate effects, best first; errors are "
                                     "RMS relative errors of the failing observables (%), "
                                     "delta_bic < 0 favours the effect."))
        else:
            out.append(note("diagnosis.json ranks no candidate effect.", "missing"))
        failing = d.get("failing")
        if isinstance(failing, list) and failing and all(isinstance(f, dict) for f in failing):
            out.append("<h4>Failing observables</h4>")
            out.append(ctx.doc.table(pd.DataFrame(failing), "diagnosis_failing",
                                     "diagnosis.json: the observables the baseline model fails, "
                                     "on which the candidates were judged."))
    elif not err:
        ctx.absent.append("diagnosis.json")
    led, err = ctx.soft(a.csv, "ledger.csv")
    out.append(err)
    if led is not None and not pd.to_numeric(led["error"], errors="coerce").notna().any():
        out.append(note("ledger.csv has no numeric error.", "missing"))
        ctx.problems.append("ledger.csv: no rows with a numeric error")
    elif led is not None:
        out.append(ctx.h3("diagnosis-ledger", "Ledger of model versions"))
        err_pct = 100 * pd.to_numeric(led["error"], errors="coerce")
        out.append(_png(ctx, F.ledger_figure(led.assign(error=err_pct), "RMS relative, %"),
                        "Error per model version against this lab folder: thin lines per "
                        "test, bold the mean over all tests and conditions."))
        summ = led.assign(error_pct=err_pct).groupby("version", sort=False).agg(
            **({"effects": ("effects", "first")} if "effects" in led.columns else {}),
            mean_error_pct=("error_pct", "mean"), rows=("error_pct", "size")).reset_index()
        out.append(ctx.doc.table(summ, "ledger_versions", "ledger.csv: mean error per model "
                                 "version (the full ledger is ledger.csv itself)."))
    elif not err:
        ctx.absent.append("ledger.csv")
    return "".join(out)
