"""The report's section "Calibration steps"."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from .. import _figures as F
from .._artifacts import Artifacts
from .._html import esc, figure, fmt, note
from ._common import Missing, Ctx, _png, _pick, _float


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
