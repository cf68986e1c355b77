"""Response surfaces: the full quadratic model by OLS, its ANOVA, elimination, optimum.

The model is fitted with the statsmodels formula API in coded units, as Design-Expert does
(Montgomery, *Design and Analysis of Experiments*, 8th ed., ch. 11; Myers, Montgomery and
Anderson-Cook, *Response Surface Methodology*, 3rd ed., ch. 2-3):

    y = b0 + sum_i b_i z_i + sum_{i<j} b_ij z_i z_j + sum_i b_ii z_i^2 + e

Term labels are plain text: ``"X1"``, ``"X1:X2"`` (interaction), ``"X1^2"`` (square), and
``"Intercept"``. The ANOVA uses Type III (partial) sums of squares by default, which is what
Design-Expert prints and what reproduces the paper's Table 8 (the sequential Type I sums differ
for the squares, whose columns are not orthogonal to each other even in a rotatable CCD).

Public API
----------
fit_quadratic, anova_table, eliminate_terms, optimize_response, RSMFit, Optimum,
paper_table7
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import statsmodels.api as sm
import statsmodels.formula.api as smf
from scipy.optimize import minimize
from scipy.stats import qmc

from pipelines.doe import Factor

__all__ = ["RSMFit", "Optimum", "fit_quadratic", "anova_table", "eliminate_terms",
           "optimize_response", "quadratic_terms", "paper_table7"]


# --------------------------------------------------------------------------- terms

def quadratic_terms(factors: Sequence[str], *, interactions: bool = True,
                    squares: bool = True) -> list[str]:
    """Labels of the full quadratic model's terms, in Design-Expert's order.

    >>> quadratic_terms(["A", "B"])
    ['A', 'B', 'A:B', 'A^2', 'B^2']
    """
    terms = list(factors)
    if interactions:
        terms += [f"{a}:{b}" for a, b in itertools.combinations(factors, 2)]
    if squares:
        terms += [f"{a}^2" for a in factors]
    return terms


def _exponents(term: str, factors: Sequence[str]) -> tuple[int, ...]:
    """Exponent tuple of a term label (``"X1:X2"`` -> (1, 1, 0))."""
    e = [0] * len(factors)
    if term == "Intercept":
        return tuple(e)
    for part in term.split(":"):
        name, _, power = part.partition("^")
        if name not in factors:
            raise ValueError(f"term {term!r} names {name!r}, which is not a factor {list(factors)}")
        e[list(factors).index(name)] += int(power or 1)
    return tuple(e)


def _label(expo: Sequence[int], factors: Sequence[str]) -> str:
    parts = []
    for name, p in zip(factors, expo):
        if p == 1:
            parts.append(name)
        elif p > 1:
            parts.append(f"{name}^{p}")
    return ":".join(parts) if parts else "Intercept"


def _patsy(term: str, factors: Sequence[str]) -> str:
    """Patsy spelling of a term on the internal column names f0, f1, ..."""
    e = _exponents(term, factors)
    parts = []
    for i, p in enumerate(e):
        if p == 1:
            parts.append(f"f{i}")
        elif p > 1:
            parts.append(f"I(f{i} ** {p})")
    return ":".join(parts)


def _contains(big: str, small: str, factors: Sequence[str]) -> bool:
    """True if term ``small`` is marginal to ``big`` (hierarchy: X1 is in X1:X2 and X1^2)."""
    eb, es = _exponents(big, factors), _exponents(small, factors)
    return big != small and all(s <= b for s, b in zip(es, eb)) and (
        all((s > 0) <= (b > 0) for s, b in zip(es, eb)))


def _poly_eval(poly: Mapping[tuple, float], z: np.ndarray) -> np.ndarray:
    z = np.atleast_2d(np.asarray(z, dtype=float))
    out = np.zeros(z.shape[0])
    for expo, c in poly.items():
        out += c * np.prod(z ** np.asarray(expo, dtype=float), axis=1)
    return out


# --------------------------------------------------------------------------- fit

@dataclass
class RSMFit:
    """A fitted response surface (coded units) with its statsmodels results.

    Attributes
    ----------
    results : statsmodels RegressionResults
        The OLS fit on internal columns ``f0, f1, ...`` (factor i) and ``y``; keep it for
        ``conf_int()``, ``summary()`` and influence measures.
    factors : tuple of str
        Factor names, in order.
    response : str
        Response name.
    terms : tuple of str
        Term labels in the model (no intercept), e.g. ``("X1", "X1:X2", "X1^2")``.
    data : DataFrame
        The coded factor columns and the response, one row per run.
    codings : tuple of Factor or None
        Coded <-> actual conversion of each factor, if known.
    eliminated : tuple of str
        Terms removed by :func:`eliminate_terms`, in the order removed.
    """

    results: object
    factors: tuple[str, ...]
    response: str
    terms: tuple[str, ...]
    data: pd.DataFrame
    codings: tuple[Factor, ...] | None = None
    eliminated: tuple[str, ...] = ()
    _names: dict = field(default_factory=dict, repr=False)

    # ---- coefficients
    @property
    def coefficients(self) -> pd.Series:
        """Coded-unit coefficients indexed by term label (``"Intercept"`` first)."""
        p = self.results.params
        return pd.Series({lab: float(p[self._names[lab]]) for lab in ("Intercept",) + self.terms})

    @property
    def std_errors(self) -> pd.Series:
        """Standard errors of the coded coefficients, by term label."""
        b = self.results.bse
        return pd.Series({lab: float(b[self._names[lab]]) for lab in ("Intercept",) + self.terms})

    def polynomial(self) -> dict[tuple[int, ...], float]:
        """Coded polynomial as ``{exponent tuple: coefficient}``."""
        return {_exponents(t, self.factors): c for t, c in self.coefficients.items()}

    def actual_polynomial(self, codings: Sequence[Factor] | None = None) -> dict[tuple, float]:
        """The same polynomial in actual units, expanded exactly.

        Substitutes ``z_i = (x_i - c_i) / h_i`` and expands each monomial with the binomial
        theorem, so the actual-unit polynomial equals the coded one at every point (no refit).
        A reduced coded model that breaks hierarchy gives extra actual-unit terms, as it must.
        """
        cod = self._codings(codings)
        out: dict[tuple, float] = {}
        for expo, coef in self.polynomial().items():
            # product over factors of sum_m C(e,m) (1/h)^m x^m (-c/h)^(e-m)
            per_factor = []
            for f, e in zip(cod, expo):
                per_factor.append([(m, math.comb(e, m) * (1 / f.half_range) ** m
                                    * (-f.centre / f.half_range) ** (e - m)) for m in range(e + 1)])
            for combo in itertools.product(*per_factor):
                key = tuple(m for m, _ in combo)
                out[key] = out.get(key, 0.0) + coef * float(np.prod([w for _, w in combo]))
        return out

    def coefficients_actual(self, codings: Sequence[Factor] | None = None) -> pd.Series:
        """Actual-unit coefficients by term label (``"Intercept"`` first, then by degree)."""
        poly = self.actual_polynomial(codings)
        # Design-Expert's order: intercept, linear, interactions, squares
        keys = sorted(poly, key=lambda e: (sum(e), sum(e) == max(e) > 1, tuple(-x for x in e)))
        return pd.Series({_label(k, self.factors): poly[k] for k in keys})

    def _codings(self, codings):
        cod = tuple(codings) if codings is not None else self.codings
        if cod is None:
            raise ValueError("no codings: pass codings= (a Factor per factor) to convert units")
        names = [f.name for f in cod]
        if names != list(self.factors):
            cod_map = {f.name: f for f in cod}
            missing = [n for n in self.factors if n not in cod_map]
            if missing:
                raise ValueError(f"codings lack factor(s) {missing}")
            cod = tuple(cod_map[n] for n in self.factors)
        return cod

    # ---- prediction and quality
    def predict(self, z) -> np.ndarray:
        """Prediction at coded points: ``(N, k)`` array or a DataFrame with factor columns."""
        if isinstance(z, pd.DataFrame):
            z = z[list(self.factors)].to_numpy(dtype=float)
        return _poly_eval(self.polynomial(), z)

    def predict_actual(self, x, codings: Sequence[Factor] | None = None) -> np.ndarray:
        """Prediction at actual-unit points (same shapes as :meth:`predict`)."""
        if isinstance(x, pd.DataFrame):
            x = x[list(self.factors)].to_numpy(dtype=float)
        cod = self._codings(codings)
        x = np.atleast_2d(np.asarray(x, dtype=float))
        z = np.column_stack([f.to_coded(x[:, i]) for i, f in enumerate(cod)])
        return self.predict(z)

    @property
    def r2(self) -> float:
        """Coefficient of determination."""
        return float(self.results.rsquared)

    @property
    def adj_r2(self) -> float:
        """Adjusted R^2, ``1 - (1 - R^2)(n - 1)/(n - p)``."""
        return float(self.results.rsquared_adj)

    @property
    def pred_r2(self) -> float:
        """Predicted R^2 = 1 - PRESS / SS_total (Myers et al., sec. 2.7; Design-Expert)."""
        h = self.results.get_influence().hat_matrix_diag
        e = np.asarray(self.results.resid)
        with np.errstate(divide="ignore", invalid="ignore"):
            press = float(np.sum((e / (1.0 - h)) ** 2))
        sst = float(self.results.centered_tss)
        return 1.0 - press / sst if np.isfinite(press) and sst > 0 else float("nan")

    def anova(self, typ: int = 3) -> pd.DataFrame:
        """Shortcut for :func:`anova_table`."""
        return anova_table(self, typ=typ)


def _check_frame(data: pd.DataFrame, factors: Sequence[str], response: str) -> pd.DataFrame:
    cols = list(factors) + [response]
    missing = [c for c in cols if c not in data.columns]
    if missing:
        raise ValueError(f"column(s) {missing} not in the table (it has {list(data.columns)})")
    if len(set(factors)) != len(factors) or response in factors:
        raise ValueError(f"factor names must be distinct and differ from the response: "
                         f"{list(factors)}, {response!r}")
    out = data[cols].apply(pd.to_numeric, errors="coerce")
    bad = out.isna() | ~np.isfinite(out)
    if bad.to_numpy().any():
        r, c = np.argwhere(bad.to_numpy())[0]
        raise ValueError(f"row {r + 1}, column {cols[c]!r}: expected a finite number, "
                         f"got {data[cols].iloc[r, c]!r}")
    return out.reset_index(drop=True)


def fit_quadratic(data: pd.DataFrame, factors: Sequence[str], response: str, *,
                  terms: Sequence[str] | None = None,
                  codings: Sequence[Factor] | None = None,
                  coded: bool = True) -> RSMFit:
    """Fit a (full or reduced) quadratic response surface by OLS.

    Parameters
    ----------
    data : DataFrame
        One row per run, a column per factor and the response.
    factors : sequence of str
        Factor columns.
    response : str
        Response column.
    terms : sequence of str, optional
        Term labels to include (default: :func:`quadratic_terms`, the full quadratic).
    codings : sequence of Factor, optional
        Coded <-> actual conversion per factor. Needed for actual-unit coefficients, and to
        code the table when ``coded=False``.
    coded : bool
        True (default) if the factor columns are already coded; False if they are in actual
        units (then ``codings`` converts them; without it, each factor is coded with its
        centre at the mid-range and its half-range half the data range).

    Returns
    -------
    RSMFit

    Raises
    ------
    ValueError
        Missing/non-numeric columns (the message names row and column), too few runs.
    """
    factors = tuple(factors)
    frame = _check_frame(data, factors, response)
    if not coded:
        if codings is None:
            codings = tuple(Factor.from_bounds(n, frame[n].min(), frame[n].max())
                            if frame[n].max() > frame[n].min() else Factor(n, frame[n].min(), 1.0)
                            for n in factors)
        cmap = {f.name: f for f in codings}
        for n in factors:
            frame[n] = cmap[n].to_coded(frame[n].to_numpy())
    if codings is not None:
        cmap = {f.name: f for f in codings}
        missing = [n for n in factors if n not in cmap]
        if missing:
            raise ValueError(f"codings lack factor(s) {missing}")
        codings = tuple(cmap[n] for n in factors)
    terms = tuple(quadratic_terms(factors) if terms is None else terms)
    for t in terms:
        _exponents(t, factors)
    if len(frame) <= len(terms) + 1:
        raise ValueError(f"{len(frame)} runs cannot fit {len(terms) + 1} coefficients "
                         f"(need more runs than coefficients for a residual)")
    internal = pd.DataFrame({f"f{i}": frame[n].to_numpy() for i, n in enumerate(factors)})
    internal["y"] = frame[response].to_numpy()
    rhs = " + ".join(_patsy(t, factors) for t in terms) if terms else "1"
    results = smf.ols(f"y ~ {rhs}", data=internal).fit()
    names = {"Intercept": "Intercept"}
    names.update({t: _patsy(t, factors) for t in terms})
    if len(set(names.values())) != len(names):
        raise ValueError(f"duplicate terms in {list(terms)}")
    missing = [t for t, n in names.items() if n not in results.params.index]
    if missing:
        raise RuntimeError(f"statsmodels named the terms {list(results.params.index)}; "
                           f"expected {list(names.values())}")
    if np.linalg.matrix_rank(results.model.exog) < results.model.exog.shape[1]:
        raise ValueError("the design cannot estimate every term (singular model matrix); "
                         "add runs or drop terms")
    return RSMFit(results=results, factors=factors, response=response, terms=terms,
                  data=frame, codings=codings, _names=names)


# --------------------------------------------------------------------------- ANOVA

def _pure_error(fit: RSMFit) -> tuple[float, int]:
    """Pure-error SS and df from replicated factor settings (Montgomery sec. 11.3.2)."""
    keys = fit.data[list(fit.factors)].round(9)
    y = fit.data[fit.response]
    groups = y.groupby([keys[c] for c in keys.columns])
    ss = float(groups.apply(lambda g: ((g - g.mean()) ** 2).sum()).sum())
    df = int(len(y) - groups.ngroups)
    return ss, df


def anova_table(fit: RSMFit, typ: int = 3) -> pd.DataFrame:
    """ANOVA of a response surface, in Design-Expert's layout.

    Parameters
    ----------
    fit : RSMFit
    typ : {1, 2, 3}
        Sums of squares per term: 1 sequential, 2 and 3 partial (default 3, Design-Expert's).

    Returns
    -------
    DataFrame
        Columns ``source, sum_sq, df, mean_sq, F, p``; rows ``Model``, one per term (its
        label), ``Residual``, ``Lack of fit``, ``Pure error``, ``Total``. Terms are tested
        against the residual mean square; lack of fit against pure error. Where the design has
        no replicates, pure error has df 0 and lack of fit has no F.
    """
    if typ not in (1, 2, 3):
        raise ValueError(f"typ must be 1, 2 or 3, got {typ}")
    res = fit.results
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = sm.stats.anova_lm(res, typ=typ)
    ss_col = "sum_sq"
    ms_e = float(res.mse_resid)
    df_e = int(round(res.df_resid))
    rows = [{"source": "Model", "sum_sq": float(res.ess), "df": int(round(res.df_model)),
             "mean_sq": float(res.ess / res.df_model) if res.df_model else float("nan"),
             "F": float(res.fvalue) if res.df_model else float("nan"),
             "p": float(res.f_pvalue) if res.df_model else float("nan")}]
    from scipy.stats import f as fdist
    for t in fit.terms:
        r = a.loc[fit._names[t]]
        ss, df = float(r[ss_col]), int(round(r["df"]))
        F = (ss / df) / ms_e if ms_e > 0 else float("inf")
        rows.append({"source": t, "sum_sq": ss, "df": df, "mean_sq": ss / df, "F": F,
                     "p": float(fdist.sf(F, df, df_e))})
    ss_e = float(res.ssr)
    rows.append({"source": "Residual", "sum_sq": ss_e, "df": df_e, "mean_sq": ms_e,
                 "F": float("nan"), "p": float("nan")})
    ss_pe, df_pe = _pure_error(fit)
    ss_lof, df_lof = ss_e - ss_pe, df_e - df_pe
    ms_pe = ss_pe / df_pe if df_pe > 0 else float("nan")
    ms_lof = ss_lof / df_lof if df_lof > 0 else float("nan")
    if df_pe > 0 and df_lof > 0 and ms_pe > 0:
        F_lof = ms_lof / ms_pe
        p_lof = float(fdist.sf(F_lof, df_lof, df_pe))
    else:
        F_lof = p_lof = float("nan")
    rows.append({"source": "Lack of fit", "sum_sq": ss_lof, "df": df_lof, "mean_sq": ms_lof,
                 "F": F_lof, "p": p_lof})
    rows.append({"source": "Pure error", "sum_sq": ss_pe, "df": df_pe, "mean_sq": ms_pe,
                 "F": float("nan"), "p": float("nan")})
    rows.append({"source": "Total", "sum_sq": float(res.centered_tss),
                 "df": int(round(res.nobs)) - 1, "mean_sq": float("nan"),
                 "F": float("nan"), "p": float("nan")})
    return pd.DataFrame(rows, columns=["source", "sum_sq", "df", "mean_sq", "F", "p"])


def eliminate_terms(fit: RSMFit, alpha: float = 0.05, *, hierarchy: bool = True,
                    typ: int = 3) -> RSMFit:
    """Backward elimination of non-significant terms.

    Repeatedly drops the term with the largest p value above ``alpha`` and refits. With
    ``hierarchy=True`` a term is kept while a higher-order term containing it remains (X1
    stays while X1:X2 or X1^2 is in the model), the usual rule for response surfaces
    (Montgomery sec. 11.3; Peixoto 1990, "A property of well-formulated polynomial
    regression models", Am. Stat. 44, 26-30).

    Returns
    -------
    RSMFit
        The reduced fit, with ``eliminated`` listing the dropped terms in order.
    """
    current = fit
    dropped = list(fit.eliminated)
    while current.terms:
        tab = anova_table(current, typ=typ).set_index("source")
        cand = []
        for t in current.terms:
            if hierarchy and any(_contains(o, t, current.factors) for o in current.terms):
                continue
            p = float(tab.loc[t, "p"])
            if p > alpha:
                cand.append((p, t))
        if not cand:
            break
        _, worst = max(cand)
        dropped.append(worst)
        current = fit_quadratic(current.data, current.factors, current.response,
                                terms=[t for t in current.terms if t != worst],
                                codings=current.codings)
    return replace(current, eliminated=tuple(dropped))


# --------------------------------------------------------------------------- optimum

@dataclass(frozen=True)
class Optimum:
    """The bounded optimum of a response surface.

    Attributes
    ----------
    coded, actual : dict
        Factor -> value at the optimum (``actual`` is None without codings).
    predicted : float
        The surface's value there.
    goal : str
        "minimize", "maximize" or "target".
    target : float or None
        The target value for goal "target".
    bounds : dict
        Factor -> (low, high) in coded units, the box searched.
    success : bool
        True if the best start converged.
    n_starts : int
        Number of starts of the multi-start search.
    """

    coded: dict
    actual: dict | None
    predicted: float
    goal: str
    target: float | None
    bounds: dict
    success: bool
    n_starts: int

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        return {"goal": self.goal, "target": self.target, "predicted": self.predicted,
                "coded": self.coded, "actual": self.actual,
                "bounds_coded": {k: list(v) for k, v in self.bounds.items()},
                "success": self.success, "n_starts": self.n_starts}


def optimize_response(fit: RSMFit, *, goal: str = "minimize", target: float | None = None,
                      bounds: Mapping[str, tuple[float, float]] | None = None,
                      actual_bounds: Mapping[str, tuple[float, float]] | None = None,
                      n_starts: int = 16, seed: int = 0) -> Optimum:
    """Bounded optimum of the fitted surface by multi-start L-BFGS-B (scipy).

    Parameters
    ----------
    fit : RSMFit
    goal : {"minimize", "maximize", "target"}
        For "target", minimises ``(y - target)^2``; many points may reach the target, the one
        returned is the best of the starts.
    target : float, optional
        Required for goal "target".
    bounds : mapping, optional
        Factor -> (low, high) in coded units. Default: the design's range of each factor
        (the paper's Eq. 9 box is exactly the CCD's axial range).
    actual_bounds : mapping, optional
        The same in actual units (needs codings); overrides ``bounds``.
    n_starts : int
        Sobol starts in the box, plus its centre.
    seed : int
        Seed of the scrambled Sobol sequence.
    """
    if goal not in ("minimize", "maximize", "target"):
        raise ValueError(f"goal must be 'minimize', 'maximize' or 'target', got {goal!r}")
    if goal == "target" and target is None:
        raise ValueError("goal 'target' needs target=")
    k = len(fit.factors)
    if actual_bounds is not None:
        cod = fit._codings(None)
        bounds = {f.name: tuple(sorted(float(v) for v in f.to_coded(actual_bounds[f.name])))
                  for f in cod}
    if bounds is None:
        bounds = {n: (float(fit.data[n].min()), float(fit.data[n].max())) for n in fit.factors}
    lo = np.array([bounds[n][0] for n in fit.factors], dtype=float)
    hi = np.array([bounds[n][1] for n in fit.factors], dtype=float)
    if np.any(hi < lo):
        raise ValueError(f"bounds must have low <= high: {dict(bounds)}")
    poly = fit.polynomial()

    def obj(z):
        y = _poly_eval(poly, z)[0]
        if goal == "minimize":
            return y
        if goal == "maximize":
            return -y
        return (y - target) ** 2

    starts = qmc.scale(qmc.Sobol(k, scramble=True, seed=seed).random(max(int(n_starts), 1)),
                       lo, np.where(hi > lo, hi, lo + 1e-12))
    starts = np.vstack([0.5 * (lo + hi), starts])
    best = None
    for s in starts:
        r = minimize(obj, s, method="L-BFGS-B", bounds=list(zip(lo, hi)))
        if best is None or r.fun < best.fun:
            best = r
    z = np.clip(best.x, lo, hi)
    coded = {n: float(v) for n, v in zip(fit.factors, z)}
    actual = None
    if fit.codings is not None:
        actual = {f.name: float(f.to_actual(coded[f.name])) for f in fit.codings}
    return Optimum(coded=coded, actual=actual, predicted=float(_poly_eval(poly, z)[0]),
                   goal=goal, target=None if target is None else float(target),
                   bounds={n: (float(a), float(b)) for n, a, b in zip(fit.factors, lo, hi)},
                   success=bool(best.success), n_starts=len(starts))


# --------------------------------------------------------------------------- paper data

TABLE7_FACTORS = ("stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")


def paper_table7() -> tuple[pd.DataFrame, tuple[Factor, ...]]:
    """The paper's Table 7 (CCD on the stacking test) from ``paper_tables.json``.

    Returns
    -------
    frame : DataFrame
        Columns ``run, X1, X2, X3`` (coded), the three parameters in actual units
        (``stalk_stalk_csf, stalk_stalk_crf, stalk_steel_crf``) and ``d`` (relative error of
        the pile angle, %).
    codings : tuple of Factor
        Codings of X1, X2, X3: the Eq. 9 bounds sit at the axial points +/-1.682 (the paper's
        "optimization ranges were 0.35-0.45, 0.04-0.10 and 0.10-0.20"; its Table 6 levels
        0.37/0.43 etc. are these +/-1 points rounded). Table 6's printed axial code 1.628 is a
        typo for 1.682 (paper_tables notes).
    """
    from pipelines.paper import tables
    st = tables()["stacking_test"]
    z = np.asarray(st["ccd_runs_coded"], dtype=float)
    alpha = 1.682
    codings = tuple(Factor.from_bounds(f"X{i + 1}", *st["bounds"][f"X{i + 1}"], at=alpha)
                    for i in range(3))
    df = pd.DataFrame({"run": np.arange(1, len(z) + 1)})
    for i in range(3):
        df[f"X{i + 1}"] = z[:, i]
    for i, name in enumerate(TABLE7_FACTORS):
        df[name] = np.round(codings[i].to_actual(z[:, i]), 6)
    df["d"] = np.asarray(st["ccd_rel_error_pct"], dtype=float)
    return df, codings
