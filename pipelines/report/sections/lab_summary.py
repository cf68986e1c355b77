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
        out.append(_extras(ctx, lab[~failed]))
    elif not err:
        ctx.absent.append("measurements.csv")
    out.append(err2)
    if fails is not None and len(fails):
        out.append("<h4>Runs that could not be measured</h4>")
        out.append(ctx.doc.table(fails[["run_id", "message"] + [
            c for c in fails.columns if c not in ("run_id", "message")]],
            "lab_failures", "The run and why it could not be measured."))
    return "".join(out)


def _extras(ctx: Ctx, lab: pd.DataFrame) -> str:
    """The observables beyond the paper's (docs/lab_format.md): per test, condition and
    observable, how many trials measured it, their mean, scatter and mean uncertainty, and
    the commonest reason where a trial has no value."""
    from pipelines.campaign.lab import EXTRA_OBSERVABLES
    rows = []
    for test, names in EXTRA_OBSERVABLES.items():
        g = lab[lab["test"] == test]
        names = [n for n in names if n in g.columns]
        if g.empty or not names:
            continue
        cols = [c for c in CONDITIONS.get(test, []) if c in g.columns]
        keys = g.apply(lambda r: cond_label(r, cols), axis=1)
        reasons = (g["extras_reasons"].astype(object).fillna("").astype(str)
                   if "extras_reasons" in g.columns else pd.Series("", index=g.index))
        for key in dict.fromkeys(keys):
            sel = g[keys == key]
            for n in names:
                v = pd.to_numeric(sel[n], errors="coerce")
                u = pd.to_numeric(sel.get(n + "_u", pd.Series(index=sel.index, dtype=float)),
                                  errors="coerce")
                why = [part.split(": ", 1)[1] for r in reasons[sel.index]
                       for part in r.split(" | ") if part.startswith(n + ": ")]
                rows.append({"test": test, "condition": key, "observable": n,
                             "measured": int(v.notna().sum()), "trials": len(sel),
                             "mean": float(v.mean()) if v.notna().any() else float("nan"),
                             "std": float(v.std(ddof=1)) if v.notna().sum() > 1 else float("nan"),
                             "mean_u": float(u[v.notna()].mean()) if v.notna().any() else
                             float("nan"),
                             "commonest_reason_missing": (max(set(why), key=why.count)
                                                          if why else "")})
    if not rows:
        return ""
    t = pd.DataFrame(rows)
    return ("<h4>Observables beyond the paper's</h4>" + ctx.doc.table(
        t, "lab_extra_observables",
        "Measured by kgvision from the lab's media and by the same function on every simulated "
        "trial (docs/lab_format.md, \"Observables beyond the paper's\"): trials that measured "
        "each, mean, repeat scatter, mean standard uncertainty, and the commonest reason a "
        "trial has no value."))
