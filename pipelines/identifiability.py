"""Identifiability before spending compute: can these observables separate these parameters?

From a small screening design (Latin hypercube or Sobol via ``scipy.stats.qmc``, or a 2-level
factorial with a centre point) each observable is fitted by OLS as a linear or quadratic
function of the coded parameters ``z = (p - centre) / half_range``. The coded linear
coefficients are the local sensitivities at the centre of the box; scaled by each observable's
noise (or its spread over the design) they form the Jacobian ``J`` (observables x parameters)
of a weighted least-squares calibration. Then (Bates and Watts, *Nonlinear Regression Analysis
and its Applications*, 1988, sec. 2.1; Brun, Reichert and Kuensch 2001, "Practical
identifiability analysis of large environmental simulation models", Water Resour. Res. 37,
1015-1030, doi:10.1029/2000WR900350):

* the Fisher information ``F = J^T J`` and its eigen-decomposition: a small eigenvalue is a
  direction in parameter space the observables barely see;
* the condition number of ``J`` (``sqrt(lambda_max / lambda_min)``) and the collinearity of its
  columns (``|cos|`` between two parameters' effect vectors; Brun et al.'s collinearity index
  ``1 / sqrt(lambda_min)`` of the normalised columns);
* the correlation matrix of the estimates from ``F^-1`` (pseudo-inverse where singular).

A plain warning is written when a parameter has no effect, when two parameters' effects are
near-collinear (the pile angle alone against static and rolling friction: one number, two
unknowns), or when the set is ill-conditioned.

Public API
----------
screening_design, analyze_identifiability, assess_identifiability, Identifiability
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy.stats import qmc

__all__ = ["Identifiability", "screening_design", "analyze_identifiability",
           "assess_identifiability"]


def screening_design(bounds: Mapping[str, tuple[float, float]], n: int | None = None, *,
                     method: str = "lhs", seed: int = 0, centre: bool = True) -> pd.DataFrame:
    """A small space-filling or factorial design over a box of parameters.

    Parameters
    ----------
    bounds : mapping
        Parameter -> (low, high), actual units.
    n : int, optional
        Number of points for "lhs" and "sobol" (default ``max(2k + 2, 8)``); "sobol" rounds
        it up to a power of two (at least 8), which its balance properties need.
    method : {"lhs", "sobol", "factorial"}
        Latin hypercube (``scipy.stats.qmc.LatinHypercube``, optimised by random CD),
        scrambled Sobol, or the full 2-level factorial (2^k corners).
    seed : int
        Seed of the sequence.
    centre : bool
        Add the centre of the box as the last point.

    Returns
    -------
    DataFrame
        ``run`` (1-based) and one column per parameter.
    """
    names = list(bounds)
    k = len(names)
    if k == 0:
        raise ValueError("bounds is empty")
    lo = np.array([float(bounds[n][0]) for n in names])
    hi = np.array([float(bounds[n][1]) for n in names])
    if np.any(~(hi > lo)):
        bad = [n for n, a, b in zip(names, lo, hi) if not b > a]
        raise ValueError(f"bounds need high > low for {bad}")
    if method == "lhs":
        n = n or max(2 * k + 2, 8)
        u = qmc.LatinHypercube(k, seed=seed, optimization="random-cd").random(n)
    elif method == "sobol":
        # Sobol' balance needs a power of two: n is rounded up to one
        m = int(np.ceil(np.log2(max(n or 2 * k + 2, 8))))
        u = qmc.Sobol(k, scramble=True, seed=seed).random_base2(m)
    elif method == "factorial":
        u = np.array(list(itertools.product((0.0, 1.0), repeat=k)))
    else:
        raise ValueError(f"unknown method {method!r}; expected 'lhs', 'sobol' or 'factorial'")
    x = qmc.scale(u, lo, hi)
    if centre:
        x = np.vstack([x, 0.5 * (lo + hi)])
    df = pd.DataFrame(x, columns=names)
    df.insert(0, "run", np.arange(1, len(df) + 1))
    return df


@dataclass(frozen=True)
class Identifiability:
    """What a set of observables can tell about a set of parameters.

    Attributes
    ----------
    parameters, observables : tuple of str
    sensitivity : DataFrame
        Observables x parameters: change of each observable per coded unit of each parameter
        (half the box width), in the observable's units, at the centre of the box.
    jacobian : DataFrame
        ``sensitivity`` divided by each observable's scale (its noise, or its spread over the
        design when no noise is given): the weighted Jacobian of a calibration.
    src : DataFrame
        Standardised regression coefficients ``b_j sd(p_j) / sd(y)`` of the linear fits.
    r2 : Series
        R^2 of each observable's surrogate fit.
    fisher : DataFrame
        ``J^T J``.
    eigenvalues : ndarray
        Of ``fisher``, descending.
    eigenvectors : DataFrame
        Columns are the eigenvectors (parameters as rows), in the order of ``eigenvalues``.
    condition_number : float
        ``sqrt(lambda_max / lambda_min)`` of ``J`` (inf when singular).
    collinearity : DataFrame
        ``|cos|`` between the parameters' columns of ``J``.
    correlation : DataFrame
        Correlation of the parameter estimates from ``pinv(fisher)``.
    warnings : tuple of str
        Plain-language problems; empty when the observables separate every parameter.
    """

    parameters: tuple[str, ...]
    observables: tuple[str, ...]
    sensitivity: pd.DataFrame
    jacobian: pd.DataFrame
    src: pd.DataFrame
    r2: pd.Series
    fisher: pd.DataFrame
    eigenvalues: np.ndarray
    eigenvectors: pd.DataFrame
    condition_number: float
    collinearity: pd.DataFrame
    correlation: pd.DataFrame
    warnings: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        """True when no warning was raised."""
        return not self.warnings

    def report(self) -> str:
        """A short text report: sensitivities, condition number, warnings."""
        lines = [f"identifiability of {', '.join(self.parameters)} from "
                 f"{', '.join(self.observables)}",
                 "scaled sensitivity (per half-range of each parameter):",
                 self.jacobian.round(3).to_string(),
                 f"condition number: {self.condition_number:.3g}"]
        lines += ["WARNING: " + w for w in self.warnings] or ["the observables separate every "
                                                              "parameter"]
        return "\n".join(lines)


def _fit_linear_terms(z: np.ndarray, y: np.ndarray, quadratic: bool):
    """OLS of y on coded z; returns (linear coefficients, R^2, linear-only coefficients)."""
    n, k = z.shape
    cols = [np.ones(n), *z.T]
    if quadratic:
        cols += [z[:, i] * z[:, j] for i, j in itertools.combinations(range(k), 2)]
        cols += [z[:, i] ** 2 for i in range(k)]
    X = np.column_stack(cols)
    if n <= X.shape[1]:
        raise ValueError(f"{n} runs cannot fit a {'quadratic' if quadratic else 'linear'} "
                         f"surrogate with {X.shape[1]} coefficients; use more runs")
    res = sm.OLS(y, X).fit()
    sst = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(res.ssr) / sst if sst > 0 else float("nan")
    return np.asarray(res.params[1:k + 1]), r2


def analyze_identifiability(table: pd.DataFrame, parameters: Sequence[str],
                            observables: Sequence[str], *,
                            bounds: Mapping[str, tuple[float, float]] | None = None,
                            model: str = "linear",
                            noise: Mapping[str, float] | None = None,
                            max_collinearity: float = 0.99, max_condition: float = 30.0,
                            min_effect: float = 0.05) -> Identifiability:
    """Sensitivities, Fisher information and warnings from a table of screening runs.

    Parameters
    ----------
    table : DataFrame
        One row per run: a column per parameter (actual units) and per observable.
    parameters, observables : sequence of str
        Column names.
    bounds : mapping, optional
        Parameter -> (low, high) defining the coding (default: the table's range).
    model : {"linear", "quadratic"}
        Surrogate per observable; the sensitivities are its coded linear coefficients (the
        gradient at the centre of the box).
    noise : mapping, optional
        Observable -> standard uncertainty (measurement or simulation scatter), the weight of
        the calibration. Default: each observable's standard deviation over the design, which
        makes observables in different units comparable.
    max_collinearity : float
        Warn when ``|cos|`` between two parameters' columns exceeds it.
    max_condition : float
        Warn when the condition number of ``J`` exceeds it.
    min_effect : float
        Warn when a parameter's column norm is below this fraction of the largest one.

    Returns
    -------
    Identifiability
    """
    parameters, observables = tuple(parameters), tuple(observables)
    if model not in ("linear", "quadratic"):
        raise ValueError(f"model must be 'linear' or 'quadratic', got {model!r}")
    missing = [c for c in parameters + observables if c not in table.columns]
    if missing:
        raise ValueError(f"column(s) {missing} not in the table (it has {list(table.columns)})")
    data = table[list(parameters + observables)].apply(pd.to_numeric, errors="coerce")
    if data.isna().to_numpy().any():
        r, c = np.argwhere(data.isna().to_numpy())[0]
        raise ValueError(f"row {r + 1}, column {data.columns[c]!r}: expected a number")
    x = data[list(parameters)].to_numpy(dtype=float)
    if bounds is None:
        lo, hi = x.min(axis=0), x.max(axis=0)
    else:
        lo = np.array([bounds[p][0] for p in parameters], dtype=float)
        hi = np.array([bounds[p][1] for p in parameters], dtype=float)
    if np.any(hi <= lo):
        bad = [p for p, a, b in zip(parameters, lo, hi) if not b > a]
        raise ValueError(f"parameter(s) {bad} do not vary in the design")
    z = (x - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    k = len(parameters)
    S = np.zeros((len(observables), k))
    src = np.zeros_like(S)
    r2 = {}
    scale = np.zeros(len(observables))
    for i, o in enumerate(observables):
        y = data[o].to_numpy(dtype=float)
        S[i], r2[o] = _fit_linear_terms(z, y, model == "quadratic")
        b_lin, _ = _fit_linear_terms(z, y, False) if model == "quadratic" else (S[i], None)
        sd_y = float(np.std(y, ddof=1))
        src[i] = b_lin * z.std(axis=0, ddof=1) / sd_y if sd_y > 0 else 0.0
        scale[i] = float(noise[o]) if noise is not None else sd_y
        if not scale[i] > 0:
            scale[i] = 1.0  # a constant observable: zero sensitivities, the warning says so
    J = S / scale[:, None]
    F = J.T @ J
    w, V = np.linalg.eigh(F)
    order = np.argsort(w)[::-1]
    w, V = np.clip(w[order], 0.0, None), V[:, order]
    cond = float(np.sqrt(w[0] / w[-1])) if w[-1] > 1e-12 * max(w[0], 1e-300) else float("inf")
    norms = np.linalg.norm(J, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = np.abs((J.T @ J) / np.outer(norms, norms))
    cos = np.where(np.isfinite(cos), cos, 0.0)
    cov = np.linalg.pinv(F)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    corr = np.where(np.isfinite(corr), corr, 0.0)

    msgs = []
    obs_txt = (f"the observable {observables[0]!r} alone" if len(observables) == 1
               else "the observables " + ", ".join(repr(o) for o in observables))
    big = norms.max() if norms.size else 0.0
    dead = [p for p, nrm in zip(parameters, norms) if nrm <= min_effect * big or big == 0]
    for p in dead:
        msgs.append(f"{p} hardly changes {obs_txt} over its range: it is not identifiable "
                    f"from this test; fix it from another test")
    live = [j for j, p in enumerate(parameters) if p not in dead]
    pairs = []
    if len(observables) == 1 and len(live) >= 2:
        # one number cannot fix two unknowns: every pair of columns is collinear in 1-D
        ref = live[int(np.argmax(norms[live]))]
        trade = "; ".join(
            f"one half-range of {parameters[ref]} does what {J[0, ref] / J[0, j]:+.3g} "
            f"half-ranges of {parameters[j]} does" for j in live if j != ref)
        msgs.append(f"{obs_txt} (one number) cannot separate "
                    f"{', '.join(parameters[j] for j in live)}: {trade}; only a combination "
                    f"is pinned down, so fix all but one from other tests or add observables")
        pairs = list(itertools.combinations(live, 2))
    else:
        for a, b in itertools.combinations(live, 2):
            if cos[a, b] > max_collinearity:
                pairs.append((a, b))
                ratio = np.dot(J[:, a], J[:, b]) / np.dot(J[:, b], J[:, b])
                msgs.append(
                    f"{obs_txt} cannot separate {parameters[a]} and {parameters[b]}: their "
                    f"effects are near-collinear (|cos| = {cos[a, b]:.4f}); one half-range of "
                    f"{parameters[a]} does what {ratio:+.3g} half-ranges of {parameters[b]} "
                    f"does, so only a combination of the two is pinned down")
    if len(live) > len(observables) and not pairs:
        msgs.append(f"{obs_txt} ({len(observables)} numbers) cannot pin down "
                    f"{len(live)} parameters ({', '.join(parameters[j] for j in live)}); "
                    f"add observables or fix parameters")
    if not msgs and cond > max_condition:
        v = V[:, -1]
        top = np.argsort(np.abs(v))[::-1][:2]
        msgs.append(f"{obs_txt} is ill-conditioned for these parameters (condition number "
                    f"{cond:.3g} > {max_condition:g}): the weakest direction mixes "
                    + " and ".join(f"{parameters[j]} ({v[j]:+.2f})" for j in top)
                    + "; expect wide, correlated intervals")
    P, O = list(parameters), list(observables)
    return Identifiability(
        parameters=parameters, observables=observables,
        sensitivity=pd.DataFrame(S, index=O, columns=P), jacobian=pd.DataFrame(J, index=O, columns=P),
        src=pd.DataFrame(src, index=O, columns=P), r2=pd.Series(r2),
        fisher=pd.DataFrame(F, index=P, columns=P), eigenvalues=w,
        eigenvectors=pd.DataFrame(V, index=P), condition_number=cond,
        collinearity=pd.DataFrame(cos, index=P, columns=P),
        correlation=pd.DataFrame(corr, index=P, columns=P), warnings=tuple(msgs))


def assess_identifiability(simulator: Callable[[dict], Mapping[str, float] | float],
                           bounds: Mapping[str, tuple[float, float]],
                           observables: Sequence[str] | None = None, *,
                           n: int | None = None, method: str = "lhs", seed: int = 0,
                           model: str = "linear", noise: Mapping[str, float] | None = None,
                           **thresholds) -> Identifiability:
    """Run ``simulator`` on a screening design and analyse identifiability.

    Parameters
    ----------
    simulator : callable
        ``simulator(params: dict) -> {observable: value}`` (or a float, named "y"). In the
        campaign this is a virtual bench test; in tests, an analytic stand-in.
    bounds : mapping
        Parameter -> (low, high), actual units.
    observables : sequence of str, optional
        Which of the simulator's outputs to use (default: all).
    n, method, seed
        See :func:`screening_design`; with ``model="quadratic"`` the default ``n`` is twice
        the number of the quadratic's coefficients.
    model, noise, thresholds
        See :func:`analyze_identifiability`.

    Returns
    -------
    Identifiability
    """
    if n is None and model == "quadratic":
        k = len(bounds)
        n = 2 * (1 + 2 * k + k * (k - 1) // 2)      # twice the quadratic's coefficients
    design = screening_design(bounds, n, method=method, seed=seed)
    rows = []
    for _, r in design.iterrows():
        out = simulator({p: float(r[p]) for p in bounds})
        rows.append(dict(out) if isinstance(out, Mapping) else {"y": float(out)})
    res = pd.DataFrame(rows)
    obs = list(observables) if observables is not None else list(res.columns)
    table = pd.concat([design.reset_index(drop=True), res], axis=1)
    return analyze_identifiability(table, list(bounds), obs, bounds=bounds, model=model,
                                   noise=noise, **thresholds)


# ---------------------------------------------------------------- before any run: the plan
def _box_prior_sd(bounds: Mapping[str, tuple[float, float]], names) -> np.ndarray:
    """One standard deviation of a uniform prior on each parameter's box (width / sqrt(12))."""
    return np.array([(bounds[n][1] - bounds[n][0]) / np.sqrt(12.0) for n in names])


@dataclass(frozen=True)
class PlannedObservable:
    """One observable a campaign can compare with the lab: its local sensitivities
    (``gradient``: change per unit of each parameter) and the standard uncertainty ``sd`` of
    the lab-versus-model difference it gives (lab mean and simulated scatter combined)."""

    test: str
    condition: str
    observable: str
    gradient: Mapping[str, float]
    sd: float
    in_lab: bool = True
    source: str = ""

    @property
    def name(self) -> str:
        return f"{self.test}[{self.condition}] {self.observable}" if self.condition else \
            f"{self.test} {self.observable}"


@dataclass
class IdentifiabilityPlan:
    """What the planned observables can pin, computed from sensitivities alone (no run).

    The information of observable ``o`` is ``g_o g_o^T / sd_o^2`` (Fisher information of a
    Gaussian measurement, linearised: Bates and Watts 1988 sec. 2.1; the Cramer-Rao bound
    ``C >= F^-1``); the box of each parameter enters as a Gaussian prior of its uniform
    variance ``width^2 / 12``, so a parameter no observable sees keeps its box. A parameter is
    *pinned* when ``1.96 sqrt(C_jj) <= halfwidth`` with ``C = (F + P_0)^-1``. The smallest
    set of observables that pins every parameter is found by enumerating subsets by size;
    among the smallest ones the D-optimal (largest ``log det(F + P_0)``; Atkinson, Donev and
    Tobias, *Optimum Experimental Designs, with SAS*, 2007, ch. 10) is reported.
    """

    parameters: tuple
    halfwidth: float
    observables: list               # PlannedObservable, lab ones first
    pins_alone: dict                # name -> [parameters it pins with the box prior only]
    sd_lab: dict                    # parameter -> posterior sd from all the lab's observables
    pinned_lab: list                # parameters the lab's observables pin together
    correlation_lab: pd.DataFrame
    minimal_set: list | None        # smallest set (any candidate) pinning all; None: none does
    minimal_set_lab: list | None    # ... among the lab's observables only
    unpinnable: list                # parameters no candidate set pins
    source: str = ""
    trials_factor: float | None = None   # x the planned trials of every candidate to pin all

    def to_dict(self) -> dict:
        def f(v):
            return None if v is None or not np.isfinite(v) else float(round(v, 10))
        return {"method": "Fisher information of the planned observables with a box prior "
                          "(Cramer-Rao), before any run",
                "halfwidth_95": self.halfwidth, "sensitivities": self.source,
                "observables": [{"name": o.name, "in_lab": o.in_lab, "sd": f(o.sd),
                                 "pins_alone": self.pins_alone[o.name]}
                                for o in self.observables],
                "lab_posterior_sd": {p: f(v) for p, v in self.sd_lab.items()},
                "pinned_by_lab_observables": list(self.pinned_lab),
                "smallest_set_pinning_all": self.minimal_set,
                "smallest_lab_set_pinning_all": self.minimal_set_lab,
                "not_pinned_by_any_candidate": list(self.unpinnable),
                "trials_factor_to_pin_all": self.trials_factor}

    def lines(self) -> list[str]:
        out = [f"identifiability before any run (sensitivities: {self.source}; pinned: 95 % "
               f"half-width <= {self.halfwidth:g}):"]
        for o in self.observables:
            if o.in_lab:
                p = self.pins_alone[o.name]
                out.append(f"  {o.name} (u {o.sd:.3g}) pins {', '.join(p) if p else 'nothing alone'}")
        out.append("  the lab's observables together pin "
                   + (", ".join(self.pinned_lab) if self.pinned_lab else "nothing")
                   + "; posterior sd " + ", ".join(f"{p} {v:.3f}" for p, v in self.sd_lab.items()))
        if self.minimal_set_lab:
            out.append("  smallest set of the lab's observables that pins all six: "
                       + "; ".join(self.minimal_set_lab))
        if self.minimal_set:
            out.append("  smallest set of all the benches' observables that pins all six: "
                       + "; ".join(self.minimal_set))
        elif self.unpinnable:
            out.append("  no set of the benches' observables pins "
                       + ", ".join(self.unpinnable) + " at these trial counts"
                       + (f"; all of them together would at {self.trials_factor:g} times as "
                          "many trials" if self.trials_factor else
                          "; no number of trials would (a parameter no observable sees)"))
        return out


def _posterior(G: np.ndarray, sd: np.ndarray, prior_sd: np.ndarray):
    F = (G / sd[:, None]).T @ (G / sd[:, None]) if len(G) else np.zeros((G.shape[1],) * 2)
    A = F + np.diag(1.0 / prior_sd ** 2)
    C = np.linalg.inv(A)
    return C, float(np.linalg.slogdet(A)[1])


def plan_identifiability(observables: Sequence[PlannedObservable],
                         bounds: Mapping[str, tuple[float, float]], *,
                         halfwidth: float = 0.03, max_set: int = 8,
                         source: str = "") -> IdentifiabilityPlan:
    """The identifiability plan of ``observables`` over the parameters of ``bounds`` (see
    :class:`IdentifiabilityPlan`)."""
    names = tuple(bounds)
    obs = sorted(observables, key=lambda o: (not o.in_lab, o.test, o.condition, o.observable))
    G = np.array([[float(o.gradient.get(p, 0.0)) for p in names] for o in obs]).reshape(
        len(obs), len(names))
    sd = np.array([float(o.sd) for o in obs])
    if np.any(~(sd > 0)):
        bad = [o.name for o, s in zip(obs, sd) if not s > 0]
        raise ValueError(f"planned observables need a positive sd: {bad}")
    p0 = _box_prior_sd(bounds, names)

    def pinned(idx):
        C, _ = _posterior(G[list(idx)], sd[list(idx)], p0)
        return [p for j, p in enumerate(names) if 1.96 * np.sqrt(C[j, j]) <= halfwidth], C

    pins_alone = {o.name: pinned([i])[0] for i, o in enumerate(obs)}
    lab_idx = [i for i, o in enumerate(obs) if o.in_lab]
    pl, C = pinned(lab_idx)
    s = np.sqrt(np.diag(C))
    corr = pd.DataFrame(C / np.outer(s, s), index=names, columns=names)

    def smallest(pool):
        for size in range(1, min(len(pool), max_set) + 1):
            best = None
            for sub in itertools.combinations(pool, size):
                ok, _ = pinned(sub)
                if len(ok) == len(names):
                    ld = _posterior(G[list(sub)], sd[list(sub)], p0)[1]
                    if best is None or ld > best[0]:
                        best = (ld, sub)
            if best is not None:
                return [obs[i].name for i in best[1]]
        return None

    # only observables that see something can help; at most 8 in a set (2^n subsets)
    useful = [i for i in range(len(obs)) if np.any(G[i] != 0)]
    all_pinned, _ = pinned(useful)
    factor = None
    if len(all_pinned) < len(names) and useful:
        # the information grows with the number of trials: the smallest factor (powers of 2
        # up to 1024) at which every candidate together pins all
        for k in 2.0 ** np.arange(1, 11):
            C, _ = _posterior(G[useful], sd[useful] / np.sqrt(k), p0)
            if np.all(1.96 * np.sqrt(np.diag(C)) <= halfwidth):
                factor = float(k)
                break
    return IdentifiabilityPlan(
        parameters=names, halfwidth=halfwidth, observables=obs, pins_alone=pins_alone,
        sd_lab={p: float(v) for p, v in zip(names, s)}, pinned_lab=pl, correlation_lab=corr,
        minimal_set=smallest(useful) if len(all_pinned) == len(names) else None,
        minimal_set_lab=smallest([i for i in useful if obs[i].in_lab])
        if len(pl) == len(names) else None,
        unpinnable=[p for p in names if p not in all_pinned], source=source,
        trials_factor=factor)
