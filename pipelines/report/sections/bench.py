"""The report's section "Bench tests: detections and measured values"."""
from __future__ import annotations

import numpy as np
import pandas as pd

from kgvision.records import TRUTH_COLUMNS

from .._html import esc, figure, note
from ._common import (CONDITIONS, ALL_CONDITIONS, TEST_TITLES, Missing, Ctx, cond_label,
                      _flagged, _lab, _tests_in)


# ================================================================ 2. bench tests
def bench(ctx: Ctx) -> str:
    a = ctx.art
    if not any(a.exists(f) for f in ("measurements.csv", "summary.csv", "lab_summary.csv")):
        raise Missing(["measurements.csv", "summary.csv", "overlays/"], "kg measure")
    out = []
    m, err = ctx.soft(a.csv, "measurements.csv")
    s, err2 = ctx.soft(a.csv, "summary.csv")
    out += [err, err2]
    sname = "summary.csv"
    if s is None and not err2 and a.exists("lab_summary.csv"):
        # kg calibrate's copy of the lab's observables (observable in place of quantity)
        ls, err3 = ctx.soft(a.csv, "lab_summary.csv", ("test", "observable", "mean"))
        out.append(err3)
        if ls is not None:
            s, sname = ls.rename(columns={"observable": "quantity"}), "lab_summary.csv"
            s["condition"] = s["condition"].fillna("all") if "condition" in s else "all"
    tests = _tests_in(pd.concat([x["test"] for x in (m, s) if x is not None])) \
        if (m is not None or s is not None) else []
    if s is None and not err2:
        ctx.absent.append("summary.csv")
        if m is not None:
            out.append(note("summary.csv is missing: the tables below are computed from "
                            "measurements.csv (mean, sample std, n over unflagged lab runs).",
                            "missing"))
    if m is None and not err:
        ctx.absent.append("measurements.csv (overlays need it)")
    for test in tests:
        out.append(ctx.h3(f"bench-{test}", TEST_TITLES.get(test, test)))
        if m is not None:
            out.append(_overlays(ctx, _lab(m), test))
        if s is not None:
            t = _order(s[s["test"].astype(str) == test].dropna(axis=1, how="all"))
            cap = f"{sname}, test {test}: mean, standard deviation and number of runs."
        elif m is not None:
            t = _order(_summarise(_lab(m), test))
            cap = f"Computed from measurements.csv, test {test}."
        else:
            continue
        if len(t):
            out.append(ctx.doc.table(_wide(t), f"bench_{test}_summary", cap, group_sep=" "))
        else:
            out.append(note(f"No summary rows for test {esc(test)}.", "missing"))
    return "".join(out)


def _wide(t: pd.DataFrame) -> pd.DataFrame:
    """One row per condition, ``<quantity> mean/std/n`` columns in the records' order (as the
    paper's Tables 3 and 4 put release height against bounce height)."""
    idx = [c for c in ["condition"] + ALL_CONDITIONS if c in t.columns]
    vals = [c for c in t.columns if c not in idx + ["test", "quantity"]]
    if "quantity" not in t.columns or not vals:
        return t.reset_index(drop=True)
    t = t.assign(_k=0) if not idx else t
    keys = idx or ["_k"]
    w = t.set_index(keys + ["quantity"])[vals]
    if w.index.duplicated().any():
        return t.drop(columns="_k", errors="ignore").reset_index(drop=True)
    w = w.unstack("quantity")
    qs = list(dict.fromkeys(t["quantity"]))
    w = w[[(v, q) for q in qs for v in vals if (v, q) in w.columns]]
    w.columns = [f"{q} {v}" for v, q in w.columns]
    w = w.reset_index()
    return w.drop(columns="_k", errors="ignore")


def _order(t: pd.DataFrame) -> pd.DataFrame:
    """test, conditions, quantity, mean, std, n, then the rest; rows by quantity."""
    first = ["test", "condition"] + [c for c in ALL_CONDITIONS if c in t.columns] + ["quantity", "mean",
                                                                        "std", "n"]
    cols = [c for c in first if c in t.columns] + [c for c in t.columns if c not in first]
    t = t[cols]
    if "quantity" in t.columns:
        q = list(dict.fromkeys(t["quantity"]))
        t = t.assign(_q=t["quantity"].map({k: i for i, k in enumerate(q)})) \
            .sort_values("_q", kind="stable").drop(columns="_q")
    return t


def _summarise(m: pd.DataFrame, test: str) -> pd.DataFrame:
    g = m[m["test"].astype(str) == test]
    if "flags" in g.columns:
        g = g[~_flagged(g["flags"])]
    cols = [c for c in CONDITIONS.get(test, []) if c in g.columns]
    rows = []
    for q in TRUTH_COLUMNS.get(test, ()):
        if q not in g.columns:
            continue
        groups = g.groupby(cols, dropna=False) if cols else [((), g)]
        for key, gg in groups:
            v = pd.to_numeric(gg[q], errors="coerce").dropna()
            if not len(v):
                continue
            key = key if isinstance(key, tuple) else (key,)
            row = {"test": test, **dict(zip(cols, key)), "quantity": q, "mean": v.mean(),
                   "std": v.std(ddof=1) if len(v) > 1 else np.nan, "n": len(v)}
            rows.append(row)
    return pd.DataFrame(rows)


def _overlays(ctx: Ctx, m: pd.DataFrame, test: str, k: int = 2) -> str:
    g = m[m["test"].astype(str) == test]
    if not len(g):
        return ""
    ok = ~_flagged(g["flags"]) if "flags" in g.columns else pd.Series(True, index=g.index)
    cols = [c for c in CONDITIONS.get(test, []) if c in g.columns]
    order = list(g[ok].index) + list(g[~ok].index)
    picked, seen = [], set()
    for pass_ in (0, 1):  # first different conditions, then anything
        for i in order:
            if len(picked) >= k:
                break
            r = g.loc[i]
            key = cond_label(r, cols)
            if i in picked or (pass_ == 0 and key in seen):
                continue
            if ctx.art.exists(f"overlays/{r['run_id']}.png"):
                picked.append(i)
                seen.add(key)
    if not picked:
        ctx.absent.append(f"overlays/ for {test}")
        return note(f"No overlay image for the {esc(test)} runs (overlays/&lt;run_id&gt;.png).",
                    "missing")
    figs = []
    for i in picked:
        r = g.loc[i]
        rel = f"overlays/{r['run_id']}.png"
        png, err = ctx.soft(ctx.art.png, rel)
        if png is None:
            figs.append(err)
            continue
        cap = f"{r['run_id']} ({cond_label(r, cols)}): what kg measure detected."
        figs.append(figure(png, cap))
    return '<div class="row">' + "".join(figs) + "</div>"
