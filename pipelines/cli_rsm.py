"""``kg rsm``: fit a quadratic response surface to any design table and print its ANOVA.

A Design-Expert replacement for a central composite (or any) design: full quadratic model by
OLS in coded units, Type III ANOVA with lack of fit and pure error, R^2 / adjusted / predicted
R^2, optional backward elimination, coefficients in coded and actual units, the bounded
optimum and contour/surface plots.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.errors import Problem, UserError

HELP = "fit a quadratic response surface to a design table; ANOVA, coefficients, optimum"
EXAMPLE = """\
kg rsm pipelines/data/table7_ccd.csv --factors X1,X2,X3 --response d \\
    --levels X1=0.35:0.45@1.682,X2=0.04:0.10@1.682,X3=0.10:0.20@1.682 -o out/rsm
kg rsm runs.csv --actual --factors csf,crf --response angle --target 26.22 -o out/rsm"""


def add_arguments(p) -> None:
    p.add_argument("table", help="CSV design table: one row per run, a column per factor "
                                 "and the response")
    p.add_argument("--factors", required=True,
                   help="comma-separated factor columns, e.g. X1,X2,X3")
    p.add_argument("--response", required=True, help="response column, e.g. d")
    units = p.add_mutually_exclusive_group()
    units.add_argument("--coded", dest="actual", action="store_false",
                       help="factor columns are coded (-alpha..+alpha); the default")
    units.add_argument("--actual", dest="actual", action="store_true",
                       help="factor columns are in actual units")
    p.set_defaults(actual=False)
    p.add_argument("--levels", default=None,
                   help="coding of each factor: NAME=LOW:HIGH[@AT],... where LOW and HIGH are "
                        "the actual values at coded -AT and +AT (AT defaults to 1; use @1.682 "
                        "when LOW:HIGH are the axial points of a rotatable 3-factor CCD). "
                        "With --coded it gives the actual-unit coefficients and optimum; with "
                        "--actual it codes the table (default: mid-range and half the range)")
    goal = p.add_mutually_exclusive_group()
    goal.add_argument("--minimize", dest="goal", action="store_const", const="minimize",
                      help="find the bounded minimum of the response (default)")
    goal.add_argument("--maximize", dest="goal", action="store_const", const="maximize",
                      help="find the bounded maximum")
    goal.add_argument("--target", type=float, default=None, metavar="V",
                      help="find the point where the response is closest to V")
    p.set_defaults(goal="minimize")
    p.add_argument("--bounds", default=None,
                   help="search box NAME=LOW:HIGH,... in the table's units (default: the "
                        "design's range of each factor)")
    p.add_argument("--ss-type", type=int, choices=(1, 2, 3), default=3,
                   help="sums of squares per term: 3 partial (Design-Expert, default), "
                        "2 partial, 1 sequential")
    p.add_argument("--eliminate", type=float, default=None, metavar="ALPHA",
                   help="drop non-significant terms (p > ALPHA) one at a time; the reduced "
                        "model gives the coefficients and optimum")
    p.add_argument("--no-hierarchy", action="store_true",
                   help="with --eliminate, allow dropping X1 while X1:X2 or X1^2 remains")
    p.add_argument("--no-plots", action="store_true", help="with -o, skip the figures")
    p.add_argument("-o", "--out", default=None, help="output folder")


# --------------------------------------------------------------------------- input

def _parse_ranges(text: str, option: str, names: list[str], with_at: bool):
    """'A=0.3:0.5@1.682,B=1:2' -> {name: (low, high, at)}."""
    out = {}
    for item in [s.strip() for s in text.split(",") if s.strip()]:
        name, eq, rest = item.partition("=")
        name = name.strip()
        at = 1.0
        try:
            if not eq:
                raise ValueError
            if "@" in rest:
                if not with_at:
                    raise ValueError
                rest, at_s = rest.split("@", 1)
                at = float(at_s)
            lo_s, hi_s = rest.split(":")
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            form = "NAME=LOW:HIGH[@AT]" if with_at else "NAME=LOW:HIGH"
            raise UserError(f"{option}: cannot read {item!r}; expected {form}, "
                            f"e.g. X1=0.35:0.45{'@1.682' if with_at else ''}") from None
        if name not in names:
            raise UserError(f"{option}: {name!r} is not one of the factors {names}")
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo and at > 0):
            raise UserError(f"{option}: {item!r} needs finite LOW < HIGH and AT > 0")
        out[name] = (lo, hi, at)
    return out


def read_design_table(path: str | Path, factors: list[str], response: str) -> pd.DataFrame:
    """Read and check a design table; every problem becomes one UserError naming file,
    row (1-based data row) and column."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: not a readable CSV table ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if len(set(factors)) != len(factors):
        raise UserError(f"--factors names a column twice: {factors}")
    if response in factors:
        raise UserError(f"--response {response!r} is also listed in --factors")
    missing = [c for c in factors + [response] if c not in df.columns]
    if missing:
        raise UserError(f"{path}: no column(s) {', '.join(repr(m) for m in missing)}; the "
                        f"table has columns {list(df.columns)}")
    problems = []
    for c in factors + [response]:
        vals = pd.to_numeric(df[c], errors="coerce")
        for i in np.flatnonzero(~np.isfinite(vals.to_numpy(dtype=float))):
            raw = df[c].iloc[i]
            problems.append(Problem(str(path), f"expected a number, got "
                                    f"{'an empty cell' if pd.isna(raw) else repr(raw)}",
                                    row=int(i) + 1, column=c))
        df[c] = vals
    if problems:
        more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
        raise UserError("; ".join(str(p) for p in problems[:5]) + more)
    n_coef = 1 + 2 * len(factors) + len(factors) * (len(factors) - 1) // 2
    if len(df) <= n_coef:
        raise UserError(f"{path}: {len(df)} runs cannot fit the full quadratic in "
                        f"{len(factors)} factors ({n_coef} coefficients); a central composite "
                        f"design has {2 ** len(factors) + 2 * len(factors)} runs plus centres")
    for c in factors:
        if df[c].nunique() < 3:
            raise UserError(f"{path}: column {c!r} has only {df[c].nunique()} distinct "
                            f"level(s); a quadratic term needs at least 3")
    return df


# --------------------------------------------------------------------------- output

def _fmt_anova(tab: pd.DataFrame) -> str:
    lines = [f"{'source':<14}{'sum_sq':>12}{'df':>5}{'mean_sq':>12}{'F':>10}{'p':>10}"]
    for _, r in tab.iterrows():
        def num(v, f):
            return "" if (v is None or (isinstance(v, float) and math.isnan(v))) else format(v, f)
        p = r["p"]
        p_s = "" if math.isnan(p) else ("< 0.0001" if p < 1e-4 else f"{p:.4f}")
        lines.append(f"{r['source']:<14}{num(r['sum_sq'], '12.4f')}{int(r['df']):>5d}"
                     f"{num(r['mean_sq'], '12.4f')}{num(r['F'], '10.3f')}{p_s:>10}")
    return "\n".join(lines)


def run(args) -> int:
    from pipelines.doe import Factor
    from pipelines.rsm import eliminate_terms, fit_quadratic, optimize_response

    factors = [s.strip() for s in args.factors.split(",") if s.strip()]
    if len(factors) < 1:
        raise UserError("--factors: give at least one factor column, e.g. --factors X1,X2")
    response = args.response.strip()
    df = read_design_table(args.table, factors, response)

    codings = None
    if args.levels:
        lv = _parse_ranges(args.levels, "--levels", factors, with_at=True)
        missing = [f for f in factors if f not in lv]
        if missing and not args.actual:
            raise UserError(f"--levels: no coding for factor(s) {missing}; give every factor")
        codings = []
        for f in factors:
            if f in lv:
                lo, hi, at = lv[f]
                codings.append(Factor.from_bounds(f, lo, hi, at=at))
            else:
                codings.append(Factor.from_bounds(f, df[f].min(), df[f].max()))
    elif args.actual:
        codings = [Factor.from_bounds(f, df[f].min(), df[f].max()) for f in factors]

    try:
        full = fit_quadratic(df, factors, response, codings=codings, coded=not args.actual)
    except ValueError as exc:
        raise UserError(f"{args.table}: {exc}") from None
    anova_full = full.anova(typ=args.ss_type)
    final = full
    if args.eliminate is not None:
        if not 0 < args.eliminate < 1:
            raise UserError(f"--eliminate: ALPHA must be between 0 and 1, got {args.eliminate}")
        final = eliminate_terms(full, args.eliminate, hierarchy=not args.no_hierarchy,
                                typ=args.ss_type)

    bounds = actual_bounds = None
    if args.bounds:
        b = {k: (lo, hi) for k, (lo, hi, _) in
             _parse_ranges(args.bounds, "--bounds", factors, with_at=False).items()}
        full_b = {f: b.get(f, (float(df[f].min()), float(df[f].max()))) for f in factors}
        if args.actual:
            actual_bounds = full_b
        else:
            bounds = full_b
    goal = "target" if args.target is not None else args.goal
    opt = optimize_response(final, goal=goal, target=args.target, bounds=bounds,
                            actual_bounds=actual_bounds)

    coef = pd.DataFrame({"term": final.coefficients.index, "coded": final.coefficients.values,
                         "std_error_coded": final.std_errors.values})
    if final.codings is not None:
        act = final.coefficients_actual()
        # a reduced coded model that breaks hierarchy has extra actual-unit terms
        order = list(coef["term"]) + [t for t in act.index if t not in set(coef["term"])]
        coef = coef.set_index("term").reindex(order)
        coef["actual"] = act.reindex(order).fillna(0.0)
        coef = coef.rename_axis("term").reset_index()

    print(f"kg rsm: {args.table}: {len(df)} runs, response {response!r}, factors "
          f"{', '.join(factors)} ({'actual' if args.actual else 'coded'} units)")
    print(f"\nANOVA, full quadratic (Type {'I' * args.ss_type if args.ss_type < 3 else 'III'}"
          " sums of squares)")
    print(_fmt_anova(anova_full))
    print(f"\nR^2 = {full.r2:.4f}   adjusted R^2 = {full.adj_r2:.4f}   "
          f"predicted R^2 = {full.pred_r2:.4f}")
    if final is not full:
        print(f"\nbackward elimination (alpha = {args.eliminate:g}) dropped: "
              f"{', '.join(final.eliminated) or 'nothing'}")
        print(_fmt_anova(final.anova(typ=args.ss_type)))
        print(f"R^2 = {final.r2:.4f}   adjusted R^2 = {final.adj_r2:.4f}   "
              f"predicted R^2 = {final.pred_r2:.4f}")
    print("\ncoefficients" + ("" if final.codings is not None else
                              " (coded only; give --levels for actual units)"))
    print(coef.to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    where = opt.actual if opt.actual is not None else opt.coded
    what = (f"closest to {args.target:g}" if goal == "target"
            else {"minimize": "minimum", "maximize": "maximum"}[goal])
    print(f"\n{what}: {response} = {opt.predicted:.4g} at "
          + ", ".join(f"{k} = {v:.4g}" for k, v in where.items())
          + ("" if opt.actual is None else "  (coded: "
             + ", ".join(f"{k} = {v:.3f}" for k, v in opt.coded.items()) + ")"))

    if args.out:
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"-o {out}: cannot create the folder ({exc})") from None
        anova_full.to_csv(out / "anova.csv", index=False)
        if final is not full:
            final.anova(typ=args.ss_type).to_csv(out / "anova_reduced.csv", index=False)
        coef.to_csv(out / "coefficients.csv", index=False)
        summary = {"table": str(args.table), "response": response, "factors": factors,
                   "units": "actual" if args.actual else "coded", "n_runs": len(df),
                   "r2": full.r2, "adj_r2": full.adj_r2, "pred_r2": full.pred_r2,
                   "eliminated": list(final.eliminated), "model_terms": list(final.terms),
                   "codings": None if final.codings is None else
                   {f.name: {"centre": f.centre, "half_range": f.half_range}
                    for f in final.codings},
                   "optimum": opt.to_dict()}
        (out / "optimum.json").write_text(json.dumps(summary, indent=2) + "\n")
        written = ["anova.csv", "coefficients.csv", "optimum.json"]
        if not args.no_plots:
            from pipelines.plots import save_rsm_figures
            written += [p.name for p in save_rsm_figures(final, out, optimum=opt)]
        print(f"\nwrote {out}/: " + ", ".join(written))
    return 0
