"""The report's section "Lab folder summary"."""
from __future__ import annotations

import pandas as pd

from ._common import CONDITIONS, Missing, Ctx, cond_label, _flagged, _lab, _tests_in


# ================================================================ 1. lab folder summary
def lab_summary(ctx: Ctx) -> str:
    a = ctx.art
    if not a.exists("measurements.csv") and not a.exists("failures.csv"):
        raise Missing(["measurements.csv", "failures.csv"], "kg measure")
    out = []
    m, err = ctx.soft(a.csv, "measurements.csv")
    out.append(err)
    fails, err2 = ctx.soft(a.csv, "failures.csv")
    if m is not None:
        lab = _lab(m)
        flags = lab["flags"] if "flags" in lab.columns else pd.Series("", index=lab.index)
        flags = flags.astype(object).fillna("").astype(str)
        # kg measure keeps a run it could not measure as a row flagged "failed"
        failed = flags.str.split(";").map(lambda f: "failed" in f).astype(bool)
        if fails is not None:
            failed |= lab["run_id"].astype(str).isin(fails["run_id"].astype(str))
        flagged = _flagged(flags) & ~failed
        rows = []
        for test in _tests_in(lab["test"]):
            g = lab[lab["test"] == test]
            cols = [c for c in CONDITIONS.get(test, []) if c in g.columns]
            keys = g.apply(lambda r: cond_label(r, cols), axis=1) if len(g) else pd.Series()
            for key in dict.fromkeys(keys):
                sel = g[keys == key]
                rows.append({"test": test, "condition": key, "runs": len(sel),
                             "flagged": int(flagged[sel.index].sum()),
                             "failed": int(failed[sel.index].sum())})
        summ = pd.DataFrame(rows, columns=["test", "condition", "runs", "flagged", "failed"])
        nflag, nfail = int(flagged.sum()), int(failed.sum())
        if fails is not None:
            nfail = max(nfail, len(fails))
        out.append(f"<p>{len(lab)} runs in {lab['test'].nunique()} bench test(s); "
                   f"{nflag} flagged; {nfail} could not be measured.</p>")
        out.append(ctx.doc.table(summ, "lab_runs_per_condition",
                                 "Runs per test and condition (lab source); flagged: measured "
                                 "with a quality flag; failed: not measured.",
                                 flag_col="flagged"))
        if nflag:
            fr = lab[flagged]
            ft = pd.DataFrame({
                "run_id": fr["run_id"], "test": fr["test"],
                "condition": fr.apply(lambda r: cond_label(r, [c for c in CONDITIONS.get(
                    r["test"], []) if c in fr.columns]), axis=1),
                "flags": fr["flags"]})
            out.append("<h4>Flagged runs</h4>")
            out.append(ctx.doc.table(ft, "lab_flagged_runs",
                                     "Runs whose measurement carries a quality flag."))
        if fails is None and "failure" in lab.columns and failed.any():
            fails = pd.DataFrame({"run_id": lab.loc[failed, "run_id"],
                                  "message": lab.loc[failed, "failure"]})
    elif not err:
        ctx.absent.append("measurements.csv")
    out.append(err2)
    if fails is not None and len(fails):
        out.append("<h4>Runs that could not be measured</h4>")
        out.append(ctx.doc.table(fails[["run_id", "message"] + [
            c for c in fails.columns if c not in ("run_id", "message")]],
            "lab_failures", "The run and why it could not be measured."))
    return "".join(out)
