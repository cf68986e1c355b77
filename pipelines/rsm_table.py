"""A quadratic response surface fitted to any design table (``kg rsm``): ``fit_design_table``.

A Design-Expert replacement for a central composite (or any) design: full quadratic model by
OLS in coded units, Type III ANOVA with lack of fit and pure error, R^2 / adjusted / predicted
R^2, optional backward elimination, coefficients in coded and actual units, the bounded
optimum (``pipelines.rsm``) and contour/surface plots (``pipelines.plots``).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.errors import Problem, UserError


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


@dataclass
class DesignTableFit:
    """The fits of ``fit_design_table``: ``full`` (the full quadratic) and ``final`` (after
    backward elimination, else ``full``), the full model's ANOVA, the optimum of ``final``,
    its coefficients table (coded, standard error, actual) and the inputs."""

    table: str
    data: pd.DataFrame
    factors: list
    response: str
    actual: bool
    ss_type: int
    eliminate: float | None
    goal: str
    target: float | None
    full: object
    final: object
    anova_full: pd.DataFrame
    optimum: object
    coefficients: pd.DataFrame


def fit_design_table(table, factors: list[str], response: str, *, actual: bool = False,
                     levels: str | None = None, bounds: str | None = None, goal="minimize",
                     target: float | None = None, ss_type: int = 3,
                     eliminate: float | None = None, hierarchy: bool = True) -> DesignTableFit:
    """Fit the full quadratic of ``response`` in ``factors`` to the CSV design table ``table``.

    ``actual``: the factor columns are in actual units (else coded); ``levels``
    ``"NAME=LOW:HIGH[@AT],..."``: the coding of each factor; ``bounds`` ``"NAME=LOW:HIGH,..."``:
    the optimum's search box (default: the design's range); ``goal`` "minimize" or
    "maximize", or ``target`` (closest to it); ``ss_type`` 1, 2 or 3 (sums of squares);
    ``eliminate``: drop terms with p above it one at a time (``hierarchy`` keeps the parents
    of a remaining interaction or square). Every bad input is a UserError naming the file,
    row and column, or the option."""
    from pipelines.doe import Factor
    from pipelines.rsm import eliminate_terms, fit_quadratic, optimize_response

    factors = [f.strip() for f in factors if f.strip()]
    if len(factors) < 1:
        raise UserError("--factors: give at least one factor column, e.g. --factors X1,X2")
    response = response.strip()
    df = read_design_table(table, factors, response)

    codings = None
    if levels:
        lv = _parse_ranges(levels, "--levels", factors, with_at=True)
        missing = [f for f in factors if f not in lv]
        if missing and not actual:
            raise UserError(f"--levels: no coding for factor(s) {missing}; give every factor")
        codings = []
        for f in factors:
            if f in lv:
                lo, hi, at = lv[f]
                codings.append(Factor.from_bounds(f, lo, hi, at=at))
            else:
                codings.append(Factor.from_bounds(f, df[f].min(), df[f].max()))
    elif actual:
        codings = [Factor.from_bounds(f, df[f].min(), df[f].max()) for f in factors]

    try:
        full = fit_quadratic(df, factors, response, codings=codings, coded=not actual)
    except ValueError as exc:
        raise UserError(f"{table}: {exc}") from None
    anova_full = full.anova(typ=ss_type)
    final = full
    if eliminate is not None:
        if not 0 < eliminate < 1:
            raise UserError(f"--eliminate: ALPHA must be between 0 and 1, got {eliminate}")
        final = eliminate_terms(full, eliminate, hierarchy=hierarchy, typ=ss_type)

    box = actual_box = None
    if bounds:
        b = {k: (lo, hi) for k, (lo, hi, _) in
             _parse_ranges(bounds, "--bounds", factors, with_at=False).items()}
        full_b = {f: b.get(f, (float(df[f].min()), float(df[f].max()))) for f in factors}
        if actual:
            actual_box = full_b
        else:
            box = full_b
    goal = "target" if target is not None else goal
    opt = optimize_response(final, goal=goal, target=target, bounds=box,
                            actual_bounds=actual_box)

    coef = pd.DataFrame({"term": final.coefficients.index, "coded": final.coefficients.values,
                         "std_error_coded": final.std_errors.values})
    if final.codings is not None:
        act = final.coefficients_actual()
        # a reduced coded model that breaks hierarchy has extra actual-unit terms
        order = list(coef["term"]) + [t for t in act.index if t not in set(coef["term"])]
        coef = coef.set_index("term").reindex(order)
        coef["actual"] = act.reindex(order).fillna(0.0)
        coef = coef.rename_axis("term").reset_index()
    return DesignTableFit(str(table), df, factors, response, actual, ss_type, eliminate, goal,
                          target, full, final, anova_full, opt, coef)


def write_design_table_fit(fit: DesignTableFit, out, plots: bool = True) -> list[str]:
    """``anova.csv`` (and ``anova_reduced.csv``), ``coefficients.csv``, ``optimum.json`` and
    the figures into ``out`` (created); returns the names written."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"-o {out}: cannot create the folder ({exc})") from None
    full, final = fit.full, fit.final
    fit.anova_full.to_csv(out / "anova.csv", index=False)
    if final is not full:
        final.anova(typ=fit.ss_type).to_csv(out / "anova_reduced.csv", index=False)
    fit.coefficients.to_csv(out / "coefficients.csv", index=False)
    summary = {"table": fit.table, "response": fit.response, "factors": fit.factors,
               "units": "actual" if fit.actual else "coded", "n_runs": len(fit.data),
               "r2": full.r2, "adj_r2": full.adj_r2, "pred_r2": full.pred_r2,
               "eliminated": list(final.eliminated), "model_terms": list(final.terms),
               "codings": None if final.codings is None else
               {f.name: {"centre": f.centre, "half_range": f.half_range}
                for f in final.codings},
               "optimum": fit.optimum.to_dict()}
    (out / "optimum.json").write_text(json.dumps(summary, indent=2) + "\n")
    written = ["anova.csv", "coefficients.csv", "optimum.json"]
    if plots:
        from pipelines.plots import save_rsm_figures
        written += [p.name for p in save_rsm_figures(final, out, optimum=fit.optimum)]
    return written
