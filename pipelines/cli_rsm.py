"""``kg rsm``: fit a quadratic response surface to any design table and print its ANOVA.

Parses the options, calls ``pipelines.rsm_table.fit_design_table`` (the fit, described there)
and ``write_design_table_fit`` (with ``-o``), and prints the ANOVA, the coefficients and the
optimum.
"""
from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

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
    from pipelines.rsm_table import fit_design_table, write_design_table_fit

    fit = fit_design_table(args.table, args.factors.split(","), args.response,
                           actual=args.actual, levels=args.levels, bounds=args.bounds,
                           goal=args.goal, target=args.target, ss_type=args.ss_type,
                           eliminate=args.eliminate, hierarchy=not args.no_hierarchy)
    full, final, opt, response, goal = fit.full, fit.final, fit.optimum, fit.response, fit.goal
    print(f"kg rsm: {args.table}: {len(fit.data)} runs, response {response!r}, factors "
          f"{', '.join(fit.factors)} ({'actual' if args.actual else 'coded'} units)")
    print(f"\nANOVA, full quadratic (Type {'I' * args.ss_type if args.ss_type < 3 else 'III'}"
          " sums of squares)")
    print(_fmt_anova(fit.anova_full))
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
    print(fit.coefficients.to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    where = opt.actual if opt.actual is not None else opt.coded
    what = (f"closest to {args.target:g}" if goal == "target"
            else {"minimize": "minimum", "maximize": "maximum"}[goal])
    print(f"\n{what}: {response} = {opt.predicted:.4g} at "
          + ", ".join(f"{k} = {v:.4g}" for k, v in where.items())
          + ("" if opt.actual is None else "  (coded: "
             + ", ".join(f"{k} = {v:.3f}" for k, v in opt.coded.items()) + ")"))
    if args.out:
        written = write_design_table_fit(fit, args.out, plots=not args.no_plots)
        print(f"\nwrote {Path(args.out)}/: " + ", ".join(written))
    return 0
