"""Diagnosis of missing physics: which candidate effect explains what the model gets wrong.

The procedure (what ``kg diagnose`` runs):

1. Re-fit the baseline's own parameters on the tests present, so that a mis-calibrated
   parameter (say a restitution) is not mistaken for a missing effect.
2. Compare the re-fitted baseline with the lab (``pipelines.compare``). If the observables
   flagged are no more than chance flags (binomial upper tail at the flag level) and the
   chi-square goodness of fit is acceptable, nothing is missing.
3. For each candidate effect, switch it on and re-fit its own parameters together with the
   baseline parameters (which it may interact with) against the same observables.
4. Rank candidates by the Bayesian information criterion. With known measurement variances the
   Gaussian log-likelihood is ``-chi2/2 + const``, so ``BIC = chi2 + k ln n`` and
   ``AIC = chi2 + 2k`` (Burnham & Anderson 2002, sec. 2.2 and 6.4). An extra parameter must earn
   its place: a likelihood-ratio test, ``chi2_0 - chi2_1 ~ chi2(k1 - k0)`` under the baseline
   (Wilks 1938), and the extra-sum-of-squares F test when the variance scale is unknown
   (Seber & Wild 1989, sec. 5.3).
5. A candidate *explains* the residual when it is significant (LR p < alpha), strongly
   preferred by BIC (delta BIC < -6: "strong" on the scale of Kass & Raftery 1995), and leaves
   a fit consistent with the uncertainties (goodness-of-fit p above ``gof_alpha``). When none
   does, the verdict says so and describes the residual's pattern instead of forcing a pick.

The model is an injected callable, so the same code diagnoses DEM virtual tests, flight-only
throw replays or any user model:

``model(base_params: dict, effect: str | None, effect_params: dict) -> DataFrame`` with columns
``test, condition, quantity, predicted`` (and optionally ``predicted_u``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np
import pandas as pd
from scipy import optimize, stats

from pipelines.compare import KEY, compare, residual_trends

ModelFn = Callable[[dict, "str | None", dict], pd.DataFrame]


@dataclass(frozen=True)
class Candidate:
    """A candidate physical effect: its parameters with (start, low, high) and metadata."""

    name: str
    parameters: dict            # name -> (x0, lo, hi)
    description: str = ""
    tests: tuple = ()           # bench tests it can change
    interacts: tuple = ()       # baseline parameters re-tuned with it


@dataclass
class Fit:
    effect: str | None
    params: dict                # fitted baseline parameters
    effect_params: dict
    chi2: float
    k: int                      # number of fitted parameters
    n: int                      # number of observables
    table: pd.DataFrame = field(repr=False)   # compare table at the fit
    nfev: int = 0

    @property
    def bic(self) -> float:
        return self.chi2 + self.k * math.log(max(self.n, 1))

    @property
    def aic(self) -> float:
        return self.chi2 + 2 * self.k

    @property
    def gof_p(self) -> float:
        dof = self.n - self.k
        return float(stats.chi2.sf(self.chi2, dof)) if dof > 0 else float("nan")


def _residuals(table: pd.DataFrame) -> np.ndarray:
    z = table["z"].to_numpy(float)
    return np.where(np.isfinite(z), z, 0.0)


def fit_model(observed: pd.DataFrame, model: ModelFn, base_params: dict, free: dict,
              effect: str | None = None, effect_free: dict | None = None,
              *, max_nfev: int = 60, flag_alpha: float = 0.05,
              scan_starts: bool = True) -> Fit:
    """Least-squares fit of ``free`` baseline and ``effect_free`` effect parameters.

    ``free`` and ``effect_free`` map a parameter name to ``(x0, lo, hi)``. The misfit is the
    vector of z-scores of :func:`pipelines.compare.compare`; parameters are scaled to [0, 1] so
    that finite-difference steps are comparable (scipy ``least_squares``, trust-region
    reflective with bounds). ``diff_step`` is large (1 % of the range) because DEM predictions
    are piecewise smooth at best.
    """
    effect_free = effect_free or {}
    names = list(free) + list(effect_free)
    spec = {**free, **effect_free}
    lo = np.array([spec[k][1] for k in names], float)
    hi = np.array([spec[k][2] for k in names], float)
    x0 = np.array([(spec[k][0] - spec[k][1]) / (spec[k][2] - spec[k][1]) for k in names], float)
    calls = {"n": 0}

    def unpack(s):
        x = lo + np.clip(s, 0, 1) * (hi - lo)
        bp = dict(base_params)
        ep = {}
        for name, v in zip(names, x):
            (bp if name in free else ep)[name] = float(v)
        return bp, ep

    def table_at(s):
        bp, ep = unpack(s)
        calls["n"] += 1
        return compare(observed, model(bp, effect, ep), alpha=flag_alpha).table

    x0 = np.clip(x0, 0, 1)
    # an effect parameter and the baseline parameters it interacts with can form a curved
    # valley in which a local least-squares fit stalls far from the minimum: start from the
    # best of a coarse scan of the effect's parameter over its range (each one alone)
    scan = (0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 1.0)
    eff_idx = [i for i, k in enumerate(names) if k in effect_free]
    base_idx = [i for i in range(len(names)) if i not in eff_idx]
    fun = lambda s: _residuals(table_at(s))
    if eff_idx and scan_starts:
        best = (float(np.sum(fun(x0) ** 2)), x0)
        for i in eff_idx:
            for v in scan:
                s = x0.copy()
                s[i] = v
                if base_idx:
                    # profile: the baseline parameters re-fitted (briefly) at this value
                    sub = lambda b, s=s: fun(_put(s, base_idx, b))
                    rb = optimize.least_squares(sub, s[base_idx], bounds=(0.0, 1.0),
                                                diff_step=5e-2, max_nfev=8)
                    s = _put(s, base_idx, rb.x)
                c = float(np.sum(fun(s) ** 2))
                if c < best[0]:
                    best = (c, s)
        x0 = best[1]
    if names:
        # two passes: coarse finite-difference steps (5 % of each range) carry the fit along a
        # valley where a DEM response that is only piecewise smooth stalls 1 % steps; the
        # second pass, from there with 1 % steps, polishes
        r1 = optimize.least_squares(fun, x0, bounds=(0.0, 1.0), diff_step=5e-2,
                                    max_nfev=max_nfev, x_scale=1.0)
        r2 = optimize.least_squares(fun, r1.x, bounds=(0.0, 1.0), diff_step=1e-2,
                                    max_nfev=max_nfev, x_scale=1.0)
        s_best = r2.x if r2.cost <= r1.cost else r1.x
    else:
        s_best = np.zeros(0)
    bp, ep = unpack(s_best)
    t = table_at(s_best)
    chi2 = float(np.sum(_residuals(t) ** 2))
    return Fit(effect, bp, ep, chi2, len(names), len(t), t, calls["n"])


def _put(s: np.ndarray, idx: list, vals) -> np.ndarray:
    out = s.copy()
    out[idx] = vals
    return out


def rms_rel_error(table: pd.DataFrame, keys: pd.DataFrame) -> float:
    """Root-mean-square relative error over the observables listed in ``keys``."""
    sel = table.merge(keys[KEY], on=KEY)
    if sel.empty:
        return float("nan")
    return float(np.sqrt(np.mean(sel["rel_error"].to_numpy(float) ** 2)))


@dataclass
class Diagnosis:
    ranked: list
    missing_effect: str | None
    verdict: str
    baseline: dict
    failing: list
    trends: list

    def to_json(self) -> dict:
        return asdict(self)


def describe_pattern(table: pd.DataFrame, max_statements: int = 3) -> str:
    """Words for a residual pattern: significant trends (the strongest ``max_statements``),
    else the sign and size of the error."""
    tr = residual_trends(table)
    sig = tr[tr["significant"]].sort_values("p_value") if not tr.empty else tr
    if not sig.empty:
        st = sig["statement"].tolist()
        more = len(st) - max_statements
        return "; ".join(st[:max_statements]) + (
            f" (and {more} more significant trend{'s' if more > 1 else ''})" if more > 0 else "")
    parts = []
    for (test, q), g in table[table["flag"]].groupby(["test", "quantity"]):
        mean_rel = float(np.nanmean(g["rel_error"])) * 100
        parts.append(f"the model's {test} {q} is off by {mean_rel:+.1f} % on average over "
                     f"{len(g)} condition(s) without a trend")
    return "; ".join(parts) if parts else "residuals are small and patternless"


def _p(p: float) -> str:
    return "< 1e-16" if p < 1e-16 else f"= {p:.2g}"


def diagnose(observed: pd.DataFrame, model: ModelFn, base_params: dict, free: dict,
             candidates: list[Candidate], *, alpha: float = 0.01, gof_alpha: float = 1e-3,
             bic_strong: float = -6.0, max_nfev: int = 60, flag_alpha: float = 0.05,
             progress: Callable[[str], None] | None = None) -> Diagnosis:
    """Rank candidate effects by how much of the re-fitted baseline's residual they remove.

    Returns a :class:`Diagnosis` whose ``ranked`` entries are dicts with effect, parameters,
    error_before, error_after (RMS relative error of the baseline's failing observables, the
    same measure before and after), delta_bic, delta_aic, p_value (likelihood ratio),
    p_value_f (extra-sum-of-squares F), gof_p and explains.
    """
    say = progress or (lambda s: None)
    say("re-fitting the baseline's own parameters on the tests present")
    base = fit_model(observed, model, base_params, free, None, None, max_nfev=max_nfev,
                     flag_alpha=flag_alpha)
    failing = base.table[base.table["flag"]]
    baseline = {"params": base.params, "chi2": base.chi2, "n": base.n, "k": base.k,
                "bic": base.bic, "gof_p": base.gof_p, "n_failing": int(len(failing))}
    trends = residual_trends(base.table).to_dict("records")
    # flags expected by chance: each observable is flagged at level flag_alpha under the
    # baseline, so the count is binomial(n, flag_alpha); a count that chance explains (upper
    # tail p >= alpha) with an acceptable chi-square is no evidence of a missing effect
    p_flags = float(stats.binom.sf(len(failing) - 1, base.n, flag_alpha)) if len(failing) \
        else 1.0
    baseline["p_flags_by_chance"] = p_flags
    if p_flags >= alpha and not (base.gof_p < gof_alpha):
        within = ("every observable within its uncertainty" if failing.empty else
                  f"the observables within their uncertainties but {len(failing)} of "
                  f"{base.n}, as many as chance flags (binomial p = {p_flags:.2g})")
        return Diagnosis([], None,
                         f"The re-fitted baseline model reproduces {within} "
                         f"(chi2 = {base.chi2:.1f} for {base.n} observables, "
                         f"goodness-of-fit p = {base.gof_p:.2g}): no missing effect.",
                         baseline, failing[KEY].to_dict("records"), trends)
    keys = failing if not failing.empty else base.table
    err_before = rms_rel_error(base.table, keys)
    ranked = []
    for cand in candidates:
        say(f"fitting candidate effect '{cand.name}'")
        ef = dict(cand.parameters)
        # start from the re-fitted baseline (the candidate then only has to add its effect)
        free_c = {k: (min(max(base.params[k], lo), hi), lo, hi)
                  for k, (_, lo, hi) in free.items()}
        f = fit_model(observed, model, base_params, free_c, cand.name, ef, max_nfev=max_nfev,
                      flag_alpha=flag_alpha)
        dk = f.k - base.k
        dchi = base.chi2 - f.chi2
        p_lr = float(stats.chi2.sf(max(dchi, 0.0), dk)) if dk > 0 else float("nan")
        dof1 = f.n - f.k
        if dk > 0 and dof1 > 0 and f.chi2 > 0:
            F = (max(dchi, 0.0) / dk) / (f.chi2 / dof1)
            p_f = float(stats.f.sf(F, dk, dof1))
        else:
            p_f = float("nan")
        err_after = rms_rel_error(f.table, keys)
        entry = {
            "effect": cand.name, "parameters": f.effect_params,
            "refitted_baseline": f.params,
            "error_before": err_before, "error_after": err_after,
            "error_removed_frac": (1 - err_after / err_before) if err_before > 0 else 0.0,
            "delta_bic": f.bic - base.bic, "delta_aic": f.aic - base.aic,
            "p_value": p_lr, "p_value_f": p_f, "chi2": f.chi2, "gof_p": f.gof_p,
            "description": cand.description,
        }
        entry["explains"] = bool(
            (p_lr < alpha) and (entry["delta_bic"] < bic_strong) and
            (not (f.gof_p < gof_alpha)))
        ranked.append(entry)
    order = {c.name: i for i, c in enumerate(candidates)}
    nparams = {c.name: len(c.parameters) for c in candidates}
    ranked.sort(key=lambda r: r["delta_bic"])
    # BIC differences below 2 are "not worth more than a bare mention" (Kass & Raftery 1995,
    # sec. 3.2): among candidates that explain the data and are that close to the best, the
    # simpler one (fewer parameters, then earlier in the library) is named, and the verdict
    # says the data cannot tell them apart.
    tied = []
    if ranked and ranked[0]["explains"]:
        close = [r for r in ranked if r["explains"] and
                 r["delta_bic"] - ranked[0]["delta_bic"] < 2.0]
        close.sort(key=lambda r: (nparams.get(r["effect"], 0), order.get(r["effect"], 0)))
        if close[0] is not ranked[0]:
            ranked.remove(close[0])
            ranked.insert(0, close[0])
        tied = [r["effect"] for r in close[1:]]
        for r in ranked:
            r["indistinguishable_from_best"] = r["effect"] in tied
    best = ranked[0] if ranked else None
    pattern = describe_pattern(base.table)
    if best is not None and best["explains"]:
        also = ""
        if tied:
            also = (f" The data cannot tell it apart from {', '.join(tied)} (BIC within 2): "
                    "the simpler candidate is named; more varied conditions would separate them.")
        verdict = (f"Missing effect: {best['effect']}.{also} Switching it on removes "
                   f"{100 * best['error_removed_frac']:.0f} % of the failing observables' error "
                   f"(RMS relative error {100 * best['error_before']:.2f} % -> "
                   f"{100 * best['error_after']:.2f} %), delta BIC {best['delta_bic']:.1f}, "
                   f"likelihood-ratio p {_p(best['p_value'])}. Residual before: {pattern}.")
        missing = best["effect"]
    else:
        if best is None:
            tail = "no candidate effects were given"
        else:
            tail = (f"the best candidate, {best['effect']}, removes "
                    f"{100 * best['error_removed_frac']:.0f} % of the error but leaves a fit "
                    f"inconsistent with the uncertainties (goodness-of-fit p = "
                    f"{best['gof_p']:.2g}, delta BIC {best['delta_bic']:.1f})")
        verdict = ("No candidate in the library explains the residual: " + tail +
                   f". The residual's pattern: {pattern}.")
        missing = None
    return Diagnosis(ranked, missing, verdict, baseline,
                     failing[KEY].to_dict("records"), trends)
