"""The report's sections, in the issue's order. Each takes the context and returns HTML.

A section raises ``Missing`` when none of its artifacts is in the folder, and lets
``ArtifactError`` through when one is there but unreadable; ``_report`` turns both into a
plain message in place of the section.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.records import TESTS, TRUTH_COLUMNS

from . import _figures as F
from ._artifacts import ArtifactError, Artifacts
from ._html import Doc, esc, figure, fig_to_png, fmt, note

# conditions that define a group of repeats, per test (as pipelines.compare.CONDITION_COLUMNS)
CONDITIONS = {
    "bounce": ["surface", "release_height_mm"],
    "slope": ["orientation"],
    "pile": [],
    "throw": ["rpm"],
}
ALL_CONDITIONS = ["surface", "release_height_mm", "orientation", "rpm"]
VALUE_COLUMNS = list(dict.fromkeys(c for cols in TRUTH_COLUMNS.values() for c in cols))
TEST_TITLES = {"bounce": "Bounce (restitution)", "slope": "Slope (static friction)",
               "pile": "Stacking (pile angle)", "throw": "Throwing"}


# CSVs whose having no rows is a result, not a defect (kg measure writes failures.csv always)
EMPTY_OK = ("failures.csv", "trends.csv")


class Missing(Exception):
    """None of a section's artifacts is in the folder; ``files`` says which were looked for."""

    def __init__(self, files, producer: str = ""):
        super().__init__(", ".join(files))
        self.files = list(files)
        self.producer = producer


@dataclass
class Ctx:
    art: Artifacts
    doc: Doc
    sub: list = field(default_factory=list)      # (anchor, title) of the current section
    absent: list = field(default_factory=list)   # artifacts a present section did without
    problems: list = field(default_factory=list)  # ArtifactError messages met inside a section

    def h3(self, anchor: str, title: str) -> str:
        self.sub.append((anchor, title))
        return f'<h3 id="{esc(anchor)}">{esc(title)}</h3>'

    def soft(self, fn, *a, **kw):
        """Run a reader; a corrupt file becomes a visible message, not a lost section. A CSV
        with no rows is one too, except where none is a finding (no failures, no trends)."""
        try:
            v = fn(*a, **kw)
            if isinstance(v, pd.DataFrame) and not len(v) and a[0] not in EMPTY_OK:
                self.problems.append(f"{a[0]}: no rows (only a header)")
                return None, note(f"<code>{esc(a[0])}</code> has a header but no rows.", "error")
            return v, ""
        except ArtifactError as exc:
            self.problems.append(str(exc))
            return None, note(f"Could not read <code>{esc(exc.rel)}</code>: {esc(exc.message)}",
                              "error")


def cond_label(row, cols) -> str:
    parts = []
    for c in cols:
        v = row.get(c)
        if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
            continue
        parts.append(f"{c}={F._num(v)}")
    return ";".join(parts) if parts else "all"


def parse_condition(key) -> dict:
    out: dict = {}
    if not isinstance(key, str) or key.strip() in ("", "all"):
        return out
    for part in key.replace(",", ";").split(";"):
        k, eq, v = part.strip().partition("=")
        if not eq:
            continue
        try:
            out[k.strip()] = float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def _flagged(s: pd.Series) -> pd.Series:
    return s.map(F._truthy).astype(bool) if s is not None else None


def _lab(m: pd.DataFrame) -> pd.DataFrame:
    if "source" in m.columns and (m["source"].astype(str) == "lab").any():
        return m[m["source"].astype(str) == "lab"]
    return m


def _png(ctx: Ctx, fig, caption: str) -> str:
    return figure(fig_to_png(fig), caption)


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


def _tests_in(s: pd.Series) -> list[str]:
    present = list(dict.fromkeys(s.dropna().astype(str)))
    return [t for t in TESTS if t in present] + [t for t in present if t not in TESTS]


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


# ================================================================ 3. calibration steps
def _pick(d: dict, *keys, default=None):
    for src in (d, d.get("inversion") if isinstance(d.get("inversion"), dict) else {}):
        for k in keys:
            if k in src and src[k] is not None:
                return src[k]
    return default


def _float(v):
    try:
        f = float(v)
        return f if math.isfinite(f) else None
    except (TypeError, ValueError):
        return None


STEP_TABLES = ("anova_reduced", "steepest_ascent", "coefficients", "optimum", "confirm", "runs",
               "fit", "ccd", "anova", "confirm_rounds", "confirm_runs")
_STEP_RE = re.compile(r"^(\d+_.+?)_(" + "|".join(STEP_TABLES) + r")$")


def table_steps(a: Artifacts) -> tuple[dict, list]:
    """``tables/<idx>_<step>_<kind>.csv`` as kg calibrate writes them: {step: {kind: rel}}
    in step order, and the other tables of that folder."""
    d = a.root / "tables"
    steps: dict = {}
    other = []
    if not d.is_dir():
        return steps, other
    rest = []
    for p in sorted(d.glob("*.csv"), key=lambda p: _natural(p.stem)):
        m = _STEP_RE.match(p.stem)
        if m:
            steps.setdefault(m.group(1), {})[m.group(2)] = f"tables/{p.name}"
        else:
            rest.append(p)
    for p in rest:   # other tables of a known step (screening, sensitivity, ...)
        pre = next((k for k in sorted(steps, key=len, reverse=True)
                    if p.stem.startswith(k + "_")), None)
        if pre is not None:
            steps[pre][p.stem[len(pre) + 1:]] = f"tables/{p.name}"
        else:
            other.append(f"tables/{p.name}")
    return steps, other


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def calibration(ctx: Ctx) -> str:
    a = ctx.art
    steps = a.steps()
    tsteps, tother = table_steps(a)
    if not steps and not tsteps and not tother and not a.exists("calibration.json"):
        raise Missing(["calibration.json", "steps/<step>/", "tables/"], "kg calibrate")
    cal, err = ctx.soft(a.json, "calibration.json")
    out = [err]
    info = {}
    if cal is not None:
        for s in cal.get("steps", []) or []:
            if isinstance(s, dict) and isinstance(s.get("name"), str):
                info[s["name"]] = s
        meta = [f"{k}: {fmt(cal[k])}" for k in ("method", "n_simulations")
                if isinstance(cal.get(k), (str, int, float))]
        if meta:
            out.append(f'<p class="meta">calibration.json: {esc("; ".join(meta))}</p>')
        warns = cal.get("warnings") or []
        if isinstance(warns, list) and warns:
            out.append(note("<b>Warnings of the calibration</b><ul>" + "".join(
                f"<li>{esc(w)}</li>" for w in warns) + "</ul>", "missing"))
    if not steps and not tsteps and not tother:
        return "".join(out) + note("calibration.json lists no steps and there is neither a "
                                   "steps/ nor a tables/ folder.", "missing")
    k = 0
    for name in steps:
        k += 1
        out.append(ctx.h3(f"step-{name}", f"Step {k}: {name}"))
        out.append(_step(ctx, name, info.get(name, {}), _load_step_dir(ctx, name)))
    for name, files in tsteps.items():
        if name in steps:
            continue
        k += 1
        out.append(ctx.h3(f"step-{name}", f"Step {k}: {name}"))
        out.append(_step(ctx, name, info.get(name, {}), _load_step_tables(ctx, files)))
    if tother:
        out.append(ctx.h3("calibration-other-tables", "Other calibration tables"))
        for rel in tother:
            df, e = ctx.soft(a.csv, rel, ())
            out.append(e)
            if df is not None:
                out.append(f"<h4>{esc(Path(rel).stem)}</h4>")
                out.append(ctx.doc.table(df, f"calibration_{Path(rel).stem}", rel))
    return "".join(out)


def _load_step_dir(ctx: Ctx, name: str) -> dict:
    a, base = ctx.art, f"steps/{name}"
    L = {"base": base, "errors": [], "extras": [],
         "src": {"design": f"{base}/design.csv", "fit": f"{base}/fit.json",
                 "coef": f"{base}/coefficients.csv", "anova": f"{base}/anova.csv",
                 "opt": f"{base}/optimum.json"}}
    for key, fn, args in (("design", a.csv, ((),)), ("fit", a.json, ()),
                          ("coef", a.csv, (("term",),)), ("anova", a.csv, ()),
                          ("opt", a.json, ())):
        v, e = ctx.soft(fn, L["src"][key], *args)
        L[key] = v
        L["errors"].append(e)
    d = a.root / base
    L["pngs"] = [f"{base}/{p.name}" for p in sorted(d.glob("*.png"))] if d.is_dir() else []
    return L


def _load_step_tables(ctx: Ctx, files: dict) -> dict:
    """A step of kg calibrate's tables/ folder in the shape of a steps/<step>/ folder."""
    a = ctx.art
    L = {"base": "tables/", "errors": [], "extras": [], "pngs": [], "fit": None, "opt": None,
         "coef": None, "anova": None, "design": None, "src": {}}
    got = {}
    for kind, rel in files.items():
        v, e = ctx.soft(a.csv, rel, ())
        L["errors"].append(e)
        if v is not None:
            got[kind] = (v, rel)
    for kind in ("ccd", "runs", "steepest_ascent"):
        if kind in got:
            L["design"], L["src"]["design"] = got.pop(kind)
            break
    if "coefficients" in got:
        df, rel = got.pop("coefficients")
        if "term" in df.columns:
            L["coef"], L["src"]["coef"] = df, rel
        else:
            got["coefficients"] = (df, rel)
    if "anova" in got:
        L["anova"], L["src"]["anova"] = got.pop("anova")
    if "fit" in got:
        df, rel = got.pop("fit")
        L["src"]["fit"] = rel
        if len(df):
            r = df.iloc[0].to_dict()
            cs = sorted((int(c[1:]), v) for c, v in r.items() if re.fullmatch(r"c\d+", str(c)))
            fit = {"parameter": r.get("parameter"), "response": r.get("observable"),
                   "r2": r.get("r2"), "measured": r.get("lab_mean"),
                   "measured_u": r.get("lab_u"), "inverted": r.get("value"),
                   "inverted_u": r.get("u")}
            if cs:
                fit["coefficients"] = [v for _, v in sorted(cs, reverse=True)]
                fit["equation"] = f"{r.get('observable')} = " + " ".join(
                    f"{v:+.5g}·x^{k}" if k > 1 else (f"{v:+.5g}·x" if k == 1 else f"{v:+.5g}")
                    for k, v in sorted(cs, reverse=True)).lstrip("+")
            L["fit"] = {k: v for k, v in fit.items() if v is not None}
            extra = {k: v for k, v in r.items() if k not in fit and not re.fullmatch(
                r"c\d+", str(k)) and k not in ("observable", "lab_mean", "lab_u", "value", "u")}
            if extra:
                L["fit"]["details"] = extra
    if "optimum" in got:
        df, rel = got.pop("optimum")
        L["src"]["opt"] = rel
        if {"factor", "actual"} <= set(df.columns):
            pred = [c for c in df.columns if str(c).startswith("predicted_")]
            L["opt"] = {"factors": list(df["factor"]),
                        "response": pred[0][len("predicted_"):] if pred else None,
                        "optimum": {"actual": dict(zip(df["factor"], df["actual"])),
                                    "predicted": float(df[pred[0]].iloc[0]) if pred else None}}
        else:
            L["extras"].append(("Optimum", df, rel))
    titles = {"steepest_ascent": "Steepest ascent", "runs": "Runs", "confirm":
              "Confirmation at the calibrated value", "anova_reduced":
              "ANOVA after elimination of non-significant terms", "coefficients": "Coefficients",
              "confirm_rounds": "Confirmation rounds (fresh replicate seeds each round, a "
              "correction when the mean misses; every round pooled at the calibrated set; "
              "all columns in the CSV)", "confirm_runs": "Confirmation runs"}
    for kind in ("steepest_ascent", "runs", "anova_reduced", "coefficients", "confirm",
                 "confirm_rounds", "confirm_runs"):
        if kind in got:
            df, rel = got.pop(kind)
            if kind == "confirm_rounds":     # the page shows what answers "reproduced?"
                names = ("round", "n_sim", "sim_mean", "pooled_n", "pooled_mean",
                         "pooled_ci95_low", "pooled_ci95_high", "lab_mean", "difference",
                         "within_tolerance", "shown_within_tolerance", "calibrated_set")
                keep = [c for c in df.columns if c in names or (
                    str(c).startswith("stalk_") and not str(c).endswith(("_coded", "_mean")))]
                df = df[keep] if "pooled_mean" in df.columns else df
            L["extras"].append((titles[kind], df, rel))
    for kind, (df, rel) in got.items():
        L["extras"].append((kind.replace("_", " ").capitalize(), df, rel))
    return L


def _step(ctx: Ctx, name: str, info: dict, L: dict) -> str:
    a = ctx.art
    base = L["base"]
    src = L["src"]
    out = []
    desc = [f"{k}: {fmt(v)}" for k, v in info.items()
            if k not in ("name",) and isinstance(v, (str, int, float, list))]
    if desc:
        out.append(f'<p class="meta">{esc("; ".join(desc))}</p>')
    design, fit, coefcsv, anova, opt = (L["design"], L["fit"], L["coef"], L["anova"],
                                        L["opt"])
    e1 = "".join(L["errors"])
    e2 = e3 = e4 = e5 = ""
    fitd, optd = fit or {}, opt or {}
    found = [n for n, v in (("design", design), ("fit", fit), ("anova", anova),
                            ("optimum", opt), ("coefficients", coefcsv)) if v is not None]
    drew = False
    out.append(e1)
    start = len(out)   # design and fit go beside the sweep figure
    if design is not None:
        out.append("<h4>Design</h4>")
        out.append(ctx.doc.table(design, f"step_{name}_design",
                                 f"{src['design']}: the simulated runs of this step."))
    # what the fit is over: fit.json, else optimum.json (kg rsm writes factors there)
    factors = fitd.get("factors") or optd.get("factors") or []
    factors = [str(f) for f in factors] if isinstance(factors, list) else []
    x = _pick(fitd, "parameter", "x", "factor", "x_name")
    x = x if isinstance(x, str) else None
    if not factors and isinstance(x, str):
        factors = [x]
    if not factors and fit is not None and design is not None:
        factors = [design.columns[0]]
    y = _pick(fitd, "response", "y", "y_name") or optd.get("response")
    y = y if isinstance(y, str) else None
    if y is None and design is not None:
        num = [c for c in design.columns if c not in factors
               and pd.api.types.is_numeric_dtype(design[c])]
        y = num[-1] if num else None
    coefs, units = fitd.get("coefficients"), fitd.get("units", "actual")
    out += [e2, e5]
    if coefs is None and coefcsv is not None:
        col = next((c for c in ("actual", "coefficient", "value", "coded") if c in coefcsv
                    and pd.to_numeric(coefcsv[c], errors="coerce").notna().any()), None)
        if col is not None:
            coefs = dict(zip(coefcsv["term"].astype(str),
                             pd.to_numeric(coefcsv[col], errors="coerce")))
            units = "coded" if col == "coded" else "actual"
    if isinstance(coefs, dict):
        coefs = {k: (_float(v.get("value")) if isinstance(v, dict) else _float(v))
                 for k, v in coefs.items()}
    fit_start = len(out)
    if fit is not None or coefs is not None:
        out.append("<h4>Fit</h4>")
        eq = _pick(fitd, "equation", "formula", default="")
        r2 = _float(_pick(fitd, "r2", "R2", "r_squared", "rsquared")
                    if fit is not None else optd.get("r2"))
        r2a = _float(_pick(fitd, "r2_adj", "adj_r2", "rsquared_adj")
                     if fit is not None else optd.get("adj_r2"))
        meas = _float(_pick(fitd, "measured", "measured_value", "y_measured", "target", "bench"))
        meas_u = _float(_pick(fitd, "measured_u", "measured_uncertainty", "u_y"))
        inv = _float(_pick(fitd, "inverted", "inverted_value", "value", "calibrated"))
        inv_u = _float(_pick(fitd, "inverted_u", "inverted_uncertainty", "uncertainty", "u"))
        facts = []
        if eq:
            facts.append(f"<b>Equation</b>: <code>{esc(eq)}</code>")
        if r2 is not None:
            facts.append(f"<b>R²</b> = {r2:.4f}" + (f", adjusted R² = {r2a:.4f}" if r2a else ""))
        if meas is not None:
            facts.append(f"<b>bench value</b> {esc(y or '')} = {meas:.4g}"
                         + (f" ± {meas_u:.2g}" if meas_u else ""))
        if inv is not None:
            facts.append(f"<b>inverted</b> {esc(factors[0] if factors else '')} = {inv:.4g}"
                         + (f" ± {inv_u:.2g}" if inv_u else ""))
        if facts:
            out.append("<p>" + "<br>".join(facts) + "</p>")
        if isinstance(coefs, dict) and coefs:
            ct = pd.DataFrame({"term": list(coefs), "coefficient": list(coefs.values())})
            out.append(ctx.doc.table(ct, f"step_{name}_coefficients",
                                     f"{src['fit'] if fitd.get('coefficients') is not None else src.get('coef')}"
                                     f": fitted coefficients ({units} units)."))
        elif isinstance(coefs, (list, tuple)):
            out.append(f'<p class="meta">coefficients, highest power first: '
                       f"{esc(fmt(list(coefs)))}</p>")
    f = _surface(coefs, factors, units, fitd, optd) if coefs is not None and factors else None
    if coefs is not None and factors and f is None:
        ctx.problems.append(f"{src.get('coef') if fitd.get('coefficients') is None else src['fit']}"
                            ": coefficients not readable as a polynomial (term names or "
                            f"values) in {', '.join(factors)}")
        out.append(note(f"{esc(base)}: the coefficients could not be read as a polynomial "
                        f"in {esc(', '.join(factors))} (term names or values), so the curve or "
                        "surface is not drawn.",
                        "missing"))
    if len(factors) == 1 and design is not None and fit is not None:
        if y in design.columns and factors[0] in design.columns:
            fig = _png(ctx, F.fit_figure(design, factors[0], y, f, measured=meas,
                                         inverted=inv, inverted_u=inv_u, equation=eq,
                                         r2=r2, title=name),
                       f"{name}: simulated {y} against {factors[0]}, the fit and the "
                       "inversion at the bench value (as the paper's Figs. 6 to 8).")
            left = "".join(out[start:])
            del out[start:]
            out.append(f'<div class="row"><div class="col">{left}</div>{fig}</div>')
            drew = True
        else:
            out.append(note(f"{esc(src['design'])} has no column {esc(repr(factors[0]))} or {esc(repr(y))}; the fit "
                            "plot is not drawn.", "missing"))
    out.append(e3)
    anova_start = len(out)
    if anova is not None:
        out.append("<h4>ANOVA</h4>")
        out.append(ctx.doc.table(anova, f"step_{name}_anova",
                                 f"{src['anova']} (as the paper's Table 8)."))
    out.append(e4)
    opt_start = len(out)
    optimum = {}
    if opt is not None:
        optimum = _optimum_values(opt, factors)
        resp = _pick(opt, "response", "predicted", "value")
        if not isinstance(resp, (int, float)) and isinstance(opt.get("optimum"), dict):
            resp = opt["optimum"].get("predicted")
        ot = pd.DataFrame({"parameter": list(optimum), "optimum": list(optimum.values())})
        out.append("<h4>Optimum</h4>")
        out.append(ctx.doc.table(ot, f"step_{name}_optimum", f"{src['opt']}"
                                 + (f"; predicted response {fmt(_float(resp))}"
                                    if _float(resp) is not None else "") + "."))
    if len(factors) >= 2 and len(out) > fit_start:
        # a response surface: fit, ANOVA and optimum side by side under the design
        blocks = ["".join(out[a:b]) for a, b in ((fit_start, anova_start),
                                                 (anova_start, opt_start), (opt_start, None))]
        del out[fit_start:]
        out.append('<div class="row wrap">' + "".join(
            f'<div class="colauto{" fit" if i == 0 else ""}">{b}</div>'
            for i, b in enumerate(blocks) if b) + "</div>")
    if len(factors) >= 2 and f is not None:
        bounds = _bounds(fitd, optd, design, factors)
        if bounds is not None:
            out.append(_png(ctx, F.contour_figure(f, factors, bounds, optimum, y or "response"),
                            f"{name}: response-surface contours from the fitted coefficients, "
                            "the other factor at its optimum; star: the optimum (as the paper's "
                            "Fig. 13)."))
            drew = True
        else:
            out.append(note("No factor bounds (fit.json 'bounds', optimum.json 'bounds' or the "
                            "factor columns of design.csv): contours not drawn.", "missing"))
    for title, df, rel in L["extras"]:
        out.append(f"<h4>{esc(title)}</h4>")
        out.append(ctx.doc.table(df, f"step_{name}_{Path(rel).stem}", f"{rel}."))
    pngs = L["pngs"]
    if pngs and not drew:
        figs = []
        for rel in pngs:
            png, err = ctx.soft(a.png, rel, 900)
            figs.append(err if png is None else figure(png, rel))
        out.append('<div class="row wrap">' + "".join(figs) + "</div>")
    elif pngs:
        out.append('<p class="meta">Figures written by the step: ' + ", ".join(
            f"<code>{esc(r)}</code>" for r in pngs) + "</p>")
    if not found and not pngs and not L["extras"]:
        out.append(note(f"{esc(base)} holds none of design.csv, fit.json, anova.csv, "
                        "optimum.json.", "missing"))
    return "".join(out)


def _surface(coefs, factors, units, fitd, optd):
    """The fitted polynomial in actual units; coded coefficients are mapped with the codings
    (``{name: {centre, half_range}}``) when they are given, else drawn in coded units."""
    f = F.polynomial(coefs, factors)
    if f is None or units != "coded":
        return f
    cod = fitd.get("codings") or optd.get("codings")
    if not isinstance(cod, dict) or not all(isinstance(cod.get(n), dict) for n in factors):
        return f
    c = [_float(cod[n].get("centre", cod[n].get("center"))) for n in factors]
    h = [_float(cod[n].get("half_range", cod[n].get("step"))) for n in factors]
    if any(v is None for v in c + h):
        return f
    return lambda *xs: f(*[(np.asarray(x, float) - ci) / hi for x, ci, hi in zip(xs, c, h)])


def _optimum_values(opt: dict, factors: list[str]) -> dict:
    for k in ("parameters", "optimum", "actual", "x", "point"):
        v = opt.get(k)
        if isinstance(v, dict) and isinstance(v.get("actual"), dict):
            v = v["actual"]
        elif isinstance(v, dict) and isinstance(v.get("coded"), dict):
            v = v["coded"]
        if isinstance(v, dict):
            vals = {n: _float(x) for n, x in v.items() if _float(x) is not None}
            if vals:
                return vals
    return {n: _float(v) for n, v in opt.items()
            if _float(v) is not None and (not factors or n in factors)}


def _bounds(fit, opt, design, factors):
    for src in (fit, opt or {}, (opt or {}).get("optimum") or {}):
        b = src.get("bounds") if isinstance(src, dict) else None
        if isinstance(b, dict) and all(n in b for n in factors):
            return {n: (float(b[n][0]), float(b[n][1])) for n in factors}
    if design is not None and all(n in design.columns for n in factors):
        return {n: (float(design[n].min()), float(design[n].max())) for n in factors}
    # kg rsm: coded bounds of the optimum search and the codings (actual = centre + c * half)
    opt = opt or {}
    bc = (opt.get("optimum") or {}).get("bounds_coded") if isinstance(opt.get("optimum"),
                                                                       dict) else None
    cod = fit.get("codings") or opt.get("codings")
    if isinstance(bc, dict) and isinstance(cod, dict) and all(
            n in bc and isinstance(cod.get(n), dict) for n in factors):
        out = {}
        for n in factors:
            c = _float(cod[n].get("centre", cod[n].get("center")))
            h = _float(cod[n].get("half_range", cod[n].get("step")))
            if c is None or h is None:
                return None
            out[n] = (c + float(bc[n][0]) * h, c + float(bc[n][1]) * h)
        return out
    return None


# ================================================================ 4. verification
def verification(ctx: Ctx) -> str:
    a = ctx.art
    conf = _confirmation(ctx) if not a.exists("verification.csv") else None
    if not a.exists("verification.csv") and not a.exists("trajectories.csv") and conf is None:
        raise Missing(["verification.csv", "trajectories.csv"], "kg calibrate")
    out = []
    v, err = ctx.soft(a.csv, "verification.csv")
    out.append(err)
    if v is None and conf is not None:
        v = conf
        out.append('<p class="meta">No verification.csv: the table is calibration.json\'s '
                   "confirmation runs (simulation at the calibrated parameters against the "
                   "lab, per step and condition).</p>")
    if v is not None:
        v = v.copy()
        b = pd.to_numeric(v["bench"], errors="coerce")
        sim = pd.to_numeric(v["simulation"], errors="coerce")
        v["recomputed_pct"] = 100 * (sim - b).abs() / b.abs()
        if "rel_error_pct" not in v.columns:
            v["rel_error_pct"] = v.pop("recomputed_pct")
            out.append(note("verification.csv has no rel_error_pct column: computed as "
                            "100 |simulation - bench| / |bench|.", "missing"))
        out.append(ctx.doc.table(v, "verification", "Bench against simulation at the "
                                 "calibrated parameters (as the paper's Table 9); recomputed_pct"
                                 " = 100 |simulation - bench| / bench, as a check."))
    elif not err:
        ctx.absent.append("verification.csv")
    t, err = ctx.soft(a.csv, "trajectories.csv")
    out.append(err)
    if t is not None and "x_mm" in t.columns and t["x_mm"].notna().any():
        out.append(_trajectories(ctx, t))
    elif t is not None:
        out.append("<p>No throw trajectories in this lab folder.</p>")
    elif not err:
        ctx.absent.append("trajectories.csv")
    return "".join(out)


def _confirmation(ctx: Ctx) -> pd.DataFrame | None:
    """calibration.json's ``confirmation`` list as a verification table, or None."""
    try:
        cal = ctx.art.json("calibration.json") if ctx.art.exists("calibration.json") else None
    except ArtifactError:
        return None
    rows = (cal or {}).get("confirmation")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        return None
    c = pd.DataFrame(rows)
    if not {"lab_mean", "sim_mean"} <= set(c.columns):
        return None
    out = pd.DataFrame({"test": c.get("test"), "condition": c.get("condition"),
                        "quantity": c.get("observable"), "bench": c["lab_mean"],
                        "simulation": c["sim_mean"]})
    for k in ("rel_error_pct", "lab_u", "sim_std", "n_sim", "step"):
        if k in c.columns:
            out[k] = c[k]
    return out


def _trajectories(ctx: Ctx, t: pd.DataFrame) -> str:
    out = []
    t = t.copy()
    m = None
    if ctx.art.exists("measurements.csv"):
        try:
            m = ctx.art.csv("measurements.csv")
        except ArtifactError:
            m = None
    if "test" not in t.columns and m is not None:
        t = t.merge(m[["run_id", "test"]].drop_duplicates("run_id"), on="run_id", how="left")
    throws = t[t["test"].astype(str) == "throw"] if "test" in t.columns else t
    ycol = "y_mm" if "y_mm" in t.columns else ("height_mm" if "height_mm" in t.columns else None)
    if len(throws) and ycol is not None:
        if "rpm" not in throws.columns and m is not None and "rpm" in m.columns:
            throws = throws.merge(m[["run_id", "rpm"]].drop_duplicates("run_id"), on="run_id",
                                  how="left")
        group = "rpm" if "rpm" in throws.columns and throws["rpm"].notna().any() else None
        has_sim = "source" in throws.columns and (throws["source"].astype(str) == "sim").any()
        out.append(_png(ctx, F.trajectory_figure(throws, group, ycol),
                        "Throw trajectories: lab points (open circles) against simulated "
                        "flights (lines) at each plate speed (as the paper's Fig. 14)."
                        if has_sim else "Throw trajectories measured in the lab, per plate "
                        "speed; trajectories.csv holds no simulated flight (source 'sim')."))
    if "test" in t.columns and "height_mm" in t.columns and "t_s" in t.columns:
        bo = t[t["test"].astype(str) == "bounce"]
        if len(bo):
            out.append(_png(ctx, _bounce_figure(bo), "Bounce: height of the stalk's centroid "
                            "against time, lab and simulation."))
    if not out:
        return ""
    return (ctx.h3("verification-trajectories", "Trajectories") + '<div class="row">'
            + "".join(out) + "</div>")


def _bounce_figure(bo: pd.DataFrame):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(layout="constrained", figsize=(5.6, 3.8))
    src = bo["source"].astype(str) if "source" in bo.columns else pd.Series("lab", bo.index)
    colors = {"lab": "#1f5fa8", "sim": "#c0392b"}
    for s in dict.fromkeys(src):
        ids = list(dict.fromkeys(bo.loc[src == s, "run_id"]))[:4]
        for j, rid in enumerate(ids):
            r = bo[bo["run_id"] == rid].sort_values("t_s")
            ax.plot(r["t_s"], r["height_mm"], "-" if s == "sim" else ".",
                    color=colors.get(s, "#555"), lw=1.2, ms=3, alpha=0.85,
                    label=s if j == 0 else None)
    ax.set_xlabel(F.label("t_s", "time"))
    ax.set_ylabel(F.label("height_mm", "height of centroid"))
    F._style(ax)
    ax.legend(fontsize=8, frameon=False)
    return fig


# ================================================================ 5. final parameters
def parameters(ctx: Ctx) -> str:
    a = ctx.art
    if not a.exists("calibration.json"):
        raise Missing(["calibration.json"], "kg calibrate")
    cal = a.json("calibration.json")
    params = cal.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ArtifactError("calibration.json", "no 'parameters' object "
                            "({name: {value, uncertainty, interval, pinned_by_data}})")
    truth, err = ctx.soft(a.json, "truth_params.json")
    tv = _truth_values(truth) if truth is not None else {}
    rows = []
    for n, p in params.items():
        p = p if isinstance(p, dict) else {"value": p}
        iv = p.get("interval") or [None, None]
        if not isinstance(iv, (list, tuple)) or len(iv) != 2 or any(
                v is not None and _float(v) is None for v in iv):
            raise ArtifactError("calibration.json", f"parameter {n!r}: 'interval' must be "
                                f"[low, high], found {iv!r}")
        if p.get("value") is not None and _float(p.get("value")) is None:
            raise ArtifactError("calibration.json", f"parameter {n!r}: 'value' must be a "
                                f"number, found {p.get('value')!r}")
        row = {"parameter": n, "value": _float(p.get("value")),
               "uncertainty": _float(p.get("uncertainty")),
               "interval_low": _float(iv[0]), "interval_high": _float(iv[1]),
               "pinned_by_data": p.get("pinned_by_data")}
        if p.get("source"):
            row["source"] = p.get("source")
        if tv:
            t = tv.get(n)
            row["truth"] = t
            row["value_minus_truth"] = None if t is None or row["value"] is None \
                else row["value"] - t
            lo, hi = row["interval_low"], row["interval_high"]
            row["truth_in_interval"] = (None if t is None or lo is None or hi is None
                                        else bool(lo <= t <= hi))
        rows.append(row)
    df = pd.DataFrame(rows)
    out = [err]
    if truth is None and not err:
        out.append('<p class="meta">No truth_params.json: the lab is not synthetic, so there '
                   "is no truth to show beside the calibrated values.</p>")
    out.append(ctx.doc.table(df, "parameters", "calibration.json: the calibrated parameters "
                             "(one standard uncertainty; interval as calibration.json gives it)"
                             + ("; truth from truth_params.json." if tv else ".")))
    nan = float("nan")
    fig = F.parameters_figure(
        list(df["parameter"]), df["value"].astype(float).fillna(nan),
        [x if x is not None else (v - u if v is not None and u is not None else nan)
         for x, v, u in zip(df["interval_low"], df["value"], df["uncertainty"])],
        [x if x is not None else (v + u if v is not None and u is not None else nan)
         for x, v, u in zip(df["interval_high"], df["value"], df["uncertainty"])], tv)
    out.append(_png(ctx, fig, "Calibrated parameters with their intervals"
                    + (" and the truth (crosses)." if tv else ".")))
    others = cal.get("other_calibrators")
    if isinstance(others, dict) and others:
        rows = []
        main = cal.get("method", "main")
        for n, p in params.items():
            r = {"parameter": n, f"{main}_value": _float((p or {}).get("value"))
                 if isinstance(p, dict) else _float(p)}
            for k, o in others.items():
                op = (o.get("parameters") or {}).get(n) if isinstance(o, dict) else None
                r[f"{k}_value"] = _float(op.get("value")) if isinstance(op, dict) else None
                r[f"{k}_uncertainty"] = _float(op.get("uncertainty")) \
                    if isinstance(op, dict) else None
            if n in tv:
                r["truth"] = tv[n]
            rows.append(r)
        nsim = {"parameter": "n_simulations", f"{main}_value": _float(cal.get("n_simulations"))}
        for k, o in others.items():
            nsim[f"{k}_value"] = _float(o.get("n_simulations")) if isinstance(o, dict) else None
        rows.append(nsim)
        out.append("<h4>Other calibrators</h4>")
        out.append(ctx.doc.table(pd.DataFrame(rows), "parameters_other_calibrators",
                                 "calibration.json other_calibrators: the same lab calibrated "
                                 "another way, and the number of simulations each needed."))
    return "".join(out)


def _truth_values(truth: dict) -> dict:
    t = truth.get("parameters", truth) if isinstance(truth.get("parameters"), dict) else truth
    out = {}
    for k, v in t.items():
        if isinstance(v, dict):
            v = v.get("value")
        if _float(v) is not None:
            out[k] = _float(v)
    return out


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


SECTIONS = (
    ("lab", "Lab folder summary", lab_summary),
    ("bench", "Bench tests: detections and measured values", bench),
    ("calibration", "Calibration steps", calibration),
    ("verification", "Verification: bench against simulation", verification),
    ("parameters", "Calibrated parameters", parameters),
    ("comparison", "Model against measurement", comparison),
    ("diagnosis", "Diagnosis: the missing effect", diagnosis),
    ("provenance", "Provenance", provenance),
)
