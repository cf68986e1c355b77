"""Diagnosis of missing physics: which candidate effect explains what the model gets wrong.

The procedure (what ``kg diagnose`` runs):

1. Re-fit the baseline's own parameters on the tests present, so that a mis-calibrated
   parameter (say a restitution) is not mistaken for a missing effect.
2. The error model (``pipelines.uncertainty``): each observable's variance is its measured u,
   the launch state's covariance propagated through the replay (correlated over a throw), and
   a model discrepancy per group of observables fitted by maximum likelihood with the model
   (Kennedy & O'Hagan 2001). A verdict then rests on the evidence, not on a goodness-of-fit
   p-value that one tight u can flip.
3. The baseline is *consistent* when its residuals keep no structure the fitted error model
   does not produce (the predictive check: the worst trend of the residuals against an offset,
   each condition and the station along the flight) and the discrepancy is not itself strongly
   supported (likelihood ratio against none below the 0.999 quantile of chi2 with one degree
   per group). Then nothing is missing.
4. Otherwise each candidate effect is switched on and its parameters re-fitted with the
   baseline's (which it may interact with) and with the discrepancy. Candidates are ranked by
   BIC = -2 log L + k ln n, k counting the discrepancy variances too (Schwarz 1978); a
   difference below -10 is "very strong" evidence (Kass & Raftery 1995, sec. 3.2).
5. Three verdicts (``status``): ``found`` when the best candidate has very strong evidence,
   removes at least half of the misfit beyond the noise (the fitted discrepancy, in units of
   each group's noise) and leaves residuals that pass the test of step 3 (no trend left, the
   discrepancy with the effect on not strongly supported: the rest is noise), or, failing
   that, is a family that removes at least 80 % of it and leaves a structure the verdict
   states as the effect's shape mismatch (it says how its fitted shape departs from the
   library's fixed one); ``none_explains`` when the baseline's residual
   is structured and no candidate both earns its evidence and removes the structure (the
   verdict says what the residual looks like: which variable, sign, size); ``nothing_missing``
   when the baseline is consistent, or its misfit is unstructured and no candidate improves
   the evidence.

The likelihood-ratio p (Wilks 1938) and the extra-sum-of-squares F p (Seber & Wild 1989,
sec. 5.3) are still reported per candidate, for information.

The model is an injected callable, so the same code diagnoses DEM virtual tests, flight-only
throw replays or any user model:

``model(base_params: dict, effect: str | None, effect_params: dict) -> DataFrame`` with columns
``test, condition, quantity, predicted`` (and optionally ``predicted_u``); a model may also
offer ``launch_covariance(condition, quantities)`` (see ``pipelines.uncertainty.blocks_for``).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Callable

import numpy as np
import pandas as pd
from scipy import optimize, stats

from pipelines.compare import KEY, compare, residual_trends

ModelFn = Callable[[dict, "str | None", dict], pd.DataFrame]


@dataclass(frozen=True)
class Candidate:
    """A candidate physical effect: its parameters with (start, low, high) and metadata.

    ``physics``: what kind of physics it is (drag, jet, restitution, ...): a family candidate
    and the fixed-shape one it generalizes share it. ``shape``: for a family, a function of the
    fitted parameters returning how the fitted shape departs from the library's (or "")."""

    name: str
    parameters: dict            # name -> (x0, lo, hi)
    description: str = ""
    tests: tuple = ()           # bench tests it can change
    interacts: tuple = ()       # baseline parameters re-tuned with it
    physics: str = ""
    shape: Callable | None = None


@dataclass
class Fit:
    effect: str | None
    params: dict                # fitted baseline parameters
    effect_params: dict
    chi2: float                 # whitened sum of squares at the fitted discrepancy
    k: int                      # number of fitted model parameters
    n: int                      # number of observables
    table: pd.DataFrame = field(repr=False)   # compare table at the fit
    nfev: int = 0
    loglik: float = float("nan")
    s2: np.ndarray = field(default=None, repr=False)     # discrepancy variance per group
    groups: list = field(default_factory=list)
    loglik_no_disc: float = float("nan")
    check: object = None        # pipelines.uncertainty.Check
    blocks: object = field(default=None, repr=False)

    @property
    def k_total(self) -> int:
        return self.k + len(self.groups)

    @property
    def bic(self) -> float:
        ll = self.loglik if math.isfinite(self.loglik) else -0.5 * self.chi2
        return -2 * ll + self.k_total * math.log(max(self.n, 1))

    @property
    def aic(self) -> float:
        ll = self.loglik if math.isfinite(self.loglik) else -0.5 * self.chi2
        return -2 * ll + 2 * self.k_total

    @property
    def gof_p(self) -> float:
        dof = self.n - self.k
        return float(stats.chi2.sf(self.chi2, dof)) if dof > 0 else float("nan")

    @property
    def discrepancy_lr(self) -> float:
        """2 (log L with the fitted discrepancy - log L without): the evidence for it."""
        return 2 * (self.loglik - self.loglik_no_disc)


def _residuals(table: pd.DataFrame) -> np.ndarray:
    z = table["z"].to_numpy(float)
    return np.where(np.isfinite(z), z, 0.0)


def fit_model(observed: pd.DataFrame, model: ModelFn, base_params: dict, free: dict,
              effect: str | None = None, effect_free: dict | None = None,
              *, max_nfev: int = 60, flag_alpha: float = 0.05,
              scan_starts: bool = True, s2_start=None) -> Fit:
    """Maximum-likelihood fit of ``free`` baseline and ``effect_free`` effect parameters and
    of the discrepancy variances (``pipelines.uncertainty``).

    ``free`` and ``effect_free`` map a parameter name to ``(x0, lo, hi)``. For given
    discrepancy variances the misfit is the vector of whitened residuals (each throw's block
    by its covariance's Cholesky factor); the fit alternates a least-squares pass in the
    parameters (scaled to [0, 1] so that finite-difference steps are comparable; scipy
    ``least_squares``, trust-region reflective with bounds) and the discrepancy's maximum
    likelihood, twice. ``diff_step`` is large (1-5 % of the range) because DEM predictions are
    piecewise smooth at best.
    """
    from pipelines import uncertainty as U

    effect_free = effect_free or {}
    names = list(free) + list(effect_free)
    spec = {**free, **effect_free}
    lo = np.array([spec[k][1] for k in names], float)
    hi = np.array([spec[k][2] for k in names], float)
    x0 = np.array([(spec[k][0] - spec[k][1]) / (spec[k][2] - spec[k][1]) for k in names], float)
    calls = {"n": 0}
    state = {"s2": None}

    def unpack(s):
        x = lo + np.clip(s, 0, 1) * (hi - lo)
        bp = dict(base_params)
        ep = {}
        for name, v in zip(names, x):
            (bp if name in free else ep)[name] = float(v)
        return bp, ep

    fast = {}

    def table_at(s):
        bp, ep = unpack(s)
        calls["n"] += 1
        pred = model(bp, effect, ep)
        keys = [tuple(pred[c]) for c in KEY]
        if fast.get("keys") == keys:
            # the same rows as the first call: its merge reused (compare's formulas on the
            # new predictions; hundreds of calls per fit spent most of their time merging)
            return _fast_compare(fast["table"], fast["rows"], pred, flag_alpha)
        t = compare(observed, pred, alpha=flag_alpha, with_trends=False).table
        pos = {k: i for i, k in enumerate(zip(*keys))}
        fast.update(keys=keys, table=t,
                    rows=np.array([pos[k] for k in zip(*(t[c] for c in KEY))], int))
        return t

    def blocks(t):
        # the blocks depend on the rows and their u only (the launch covariance is the
        # model's, computed once per throw): computed once per distinct set
        k = (tuple(t["condition"]), tuple(t["quantity"]),
             t["measured_u"].to_numpy(float).tobytes(),
             t["predicted_u"].to_numpy(float).tobytes())
        if fast.get("bkey") != k:
            fast.update(bkey=k, blocks=U.blocks_for(t, model))
        return fast["blocks"]

    def fun(s):
        t = table_at(s)
        b = blocks(t)
        s2 = state["s2"]
        if s2 is None or len(s2) != len(b.groups):
            s2 = np.zeros(len(b.groups))
        return U.whiten(t, b, s2)

    x0 = np.clip(x0, 0, 1)
    t0 = table_at(x0)
    b0 = blocks(t0)
    state["s2"] = (np.zeros(len(b0.groups)) if s2_start is None or len(s2_start) !=
                   len(b0.groups) else np.asarray(s2_start, float))
    # an effect parameter and the baseline parameters it interacts with can form a curved
    # valley in which a local least-squares fit stalls far from the minimum: start from the
    # best of a coarse scan of the effect's parameter over its range (each one alone)
    scan = (0.0, 0.05, 0.2, 0.4, 0.6, 0.8, 0.95, 1.0)
    eff_idx = [i for i, k in enumerate(names) if k in effect_free]
    base_idx = [i for i in range(len(names)) if i not in eff_idx]
    if eff_idx and scan_starts:
        best = (float(np.sum(fun(x0) ** 2)), x0)
        for i in eff_idx:
            for v in scan:
                s = best[1].copy()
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
    s_best = x0
    for rnd in range(2):
        if names:
            # two passes: coarse finite-difference steps (5 % of each range) carry the fit
            # along a valley where a DEM response that is only piecewise smooth stalls 1 %
            # steps; the second pass, from there with 1 % steps, polishes
            r1 = optimize.least_squares(fun, s_best, bounds=(0.0, 1.0), diff_step=5e-2,
                                        max_nfev=max_nfev if rnd == 0 else max_nfev // 2,
                                        x_scale=1.0)
            r2 = optimize.least_squares(fun, r1.x, bounds=(0.0, 1.0), diff_step=1e-2,
                                        max_nfev=max_nfev if rnd == 0 else max_nfev // 2,
                                        x_scale=1.0)
            s_best = r2.x if r2.cost <= r1.cost else r1.x
        t = table_at(s_best)
        b = blocks(t)
        s2_old = state["s2"]
        s2, ll = U.fit_discrepancy(t, b)
        state["s2"] = s2
        if not names or np.allclose(np.sqrt(s2), np.sqrt(s2_old), rtol=0.2, atol=1e-12):
            break
    bp, ep = unpack(s_best)
    chi2 = float(np.sum(U.whiten(t, b, s2) ** 2))
    ll0 = U.loglik(t, b, np.zeros(len(b.groups)))
    check = U.predictive_check(t, b, s2)
    return Fit(effect, bp, ep, chi2, len(names), len(t), t, calls["n"], ll, s2, list(b.groups),
               ll0, check, b)


def _fast_compare(t0: pd.DataFrame, rows: np.ndarray, pred: pd.DataFrame,
                  alpha: float) -> pd.DataFrame:
    """``compare(observed, pred).table`` for a ``pred`` with the rows of the one that made
    ``t0`` (``rows``: the row of ``pred`` for each row of ``t0``): the same formulas
    (``pipelines.compare.compare`` with no floor), without the merge."""
    t = t0.copy()
    pv = pd.to_numeric(pred["predicted"], errors="coerce").to_numpy(float)[rows]
    pu = pd.to_numeric(pred["predicted_u"], errors="coerce").to_numpy(float)[rows] \
        if "predicted_u" in pred else np.zeros(len(rows))
    m = t["measured_mean"].to_numpy(float)
    mu = t["measured_u"].to_numpy(float)
    err = pv - m
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(m != 0, err / np.where(m != 0, m, 1.0), np.nan)
        u = np.sqrt(mu ** 2 + np.nan_to_num(pu, nan=0.0) ** 2)
        z = np.where(u > 0, err / np.where(u > 0, u, 1.0), np.nan)
    t["predicted"] = pv
    t["predicted_u"] = pu
    t["error"] = err
    t["rel_error"] = rel
    t["z"] = z
    t["flag"] = np.abs(z) > stats.norm.ppf(1 - alpha / 2)
    return t


def _put(s: np.ndarray, idx: list, vals) -> np.ndarray:
    out = s.copy()
    out[idx] = vals
    return out


def rms_rel_error(table: pd.DataFrame, keys: pd.DataFrame) -> float:
    """Root-mean-square relative error over the observables listed in ``keys``."""
    sel = table.merge(keys[KEY], on=KEY)
    e = sel["rel_error"].to_numpy(float)
    e = e[np.isfinite(e)]
    if not len(e):
        return float("nan")
    return float(np.sqrt(np.mean(e ** 2)))


def noise_sq(table: pd.DataFrame, b) -> np.ndarray:
    """Per row, the squared residual the noise alone leaves after the launch adjustment
    (``pipelines.uncertainty.launch_adjusted`` with no discrepancy): for a throw's block with
    noise D and launch part P the adjusted residual D (P + D)^-1 r has covariance
    D - D (P + D)^-1 D (the conditional covariance of the noise given the sum, e.g. Searle,
    Casella & McCulloch 1992 sec. 7.4); elsewhere the measured u squared."""
    out = np.nan_to_num(table["measured_u"].to_numpy(float), nan=0.0) ** 2
    for ii, C, P in zip(b.idx, b.cov, b.launch or [None] * len(b.idx)):
        if P is None or not np.any(P):
            continue
        D = C - P
        try:
            out[ii] = np.diag(D - D @ np.linalg.solve(C, D))
        except np.linalg.LinAlgError:
            pass
    return out


def excess_rel_error(table: pd.DataFrame, keys: pd.DataFrame, nsq: np.ndarray) -> float:
    """The root-mean-square relative error over ``keys`` beyond what the noise leaves
    (``nsq``, from :func:`noise_sq`): sqrt(max(mean(e^2 - n^2) / m^2, 0)), the method-of-moments
    estimate of the systematic part of the error (the noise's expected square subtracted, as
    in a variance-components estimate, Searle, Casella & McCulloch 1992 sec. 3.5)."""
    t = table.assign(_nsq=nsq)
    sel = t.merge(keys[KEY], on=KEY)
    e = sel["rel_error"].to_numpy(float)
    m = sel["measured_mean"].to_numpy(float)
    n2 = sel["_nsq"].to_numpy(float) / np.where(m != 0, m, np.nan) ** 2
    ok = np.isfinite(e) & np.isfinite(n2)
    if not ok.any():
        return float("nan")
    return float(math.sqrt(max(float(np.mean(e[ok] ** 2 - n2[ok])), 0.0)))


STATUSES = ("found", "none_explains", "nothing_missing")


@dataclass
class Diagnosis:
    ranked: list
    missing_effect: str | None
    verdict: str
    baseline: dict
    failing: list
    trends: list
    status: str = "nothing_missing"
    summary: str = ""           # the verdict's first, plain sentence
    # per model (None: the re-fitted baseline, else the candidate's name) its compare table
    # with each throw moved to the launch state its data call for
    # (``pipelines.uncertainty.launch_adjusted``), and the observables the error measures
    # are taken over (the baseline's failing ones): for a bench that knows the noise-free
    # truth (``bench/diagnose_hidden.py``). Not written to diagnosis.json.
    adjusted: dict = field(default_factory=dict, repr=False)
    error_keys: object = field(default=None, repr=False)

    def to_json(self) -> dict:
        d = asdict(replace(self, adjusted={}, error_keys=None))
        d.pop("adjusted", None)
        d.pop("error_keys", None)
        return d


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
    return "; ".join(parts[:max_statements]) if parts else "residuals are small and patternless"


def _p(p: float) -> str:
    return "< 1e-16" if p < 1e-16 else f"= {p:.2g}"


def _error_model(f: Fit) -> dict:
    from pipelines.uncertainty import per_test_u
    return {"groups": per_test_u(f.table, f.blocks, f.s2),
            "discrepancy_lr": f.discrepancy_lr,
            "check": asdict(f.check) if f.check is not None else None}


def misfit_size(f: Fit, ref: Fit | None = None) -> float:
    """The model's misfit beyond the noise: the fitted discrepancy variances in units of each
    group's variance without them (``ref``'s, default ``f``'s), summed over the observables:
    sum_g n_g s2_g / u_g^2. Zero when the model is consistent with the data."""
    from pipelines.uncertainty import per_test_u
    ref = ref or f
    us = {g["group"]: max(g["total_u"] ** 2 - g["discrepancy_sd"] ** 2, 1e-300)
          for g in per_test_u(ref.table, ref.blocks, ref.s2)}
    tot = 0.0
    for g in per_test_u(f.table, f.blocks, f.s2):
        if g["group"] in us:
            tot += g["n"] * g["discrepancy_sd"] ** 2 / us[g["group"]]
    return tot


def _disc_within_noise(f: Fit, factor: float = 1.0) -> bool:
    """Every group's fitted discrepancy sd at most ``factor`` times the group's median u
    without it: an unstructured misfit no larger than the noise the data already carry
    (media whose errors the vision understates), not a missing effect."""
    from pipelines.uncertainty import per_test_u
    # the measured u (the vision's, the track residuals, the repeat scatter), not the launch
    # state's part: a throw is replayed about its most probable launch state
    # (pipelines.models._recentred), so a launch error does not hide a misfit of 10 mm in a
    # landing whose launch part is 30 mm
    for g in per_test_u(f.table, f.blocks, f.s2):
        base_u = g["measured_u"]
        if g["discrepancy_sd"] > factor * base_u:
            return False
    return True


def diagnose(observed: pd.DataFrame, model: ModelFn, base_params: dict, free: dict,
             candidates: list[Candidate], *, alpha: float = 0.01, gof_alpha: float = 1e-3,
             bic_strong: float = -10.0, check_alpha: float = 0.01, disc_level: float = 0.999,
             min_misfit_removed: float = 0.5, mismatch_misfit_removed: float = 0.8,
             max_nfev: int = 60, flag_alpha: float = 0.05,
             progress: Callable[[str], None] | None = None) -> Diagnosis:
    """Diagnose the missing effect (see the module doc for the three verdicts).

    Returns a :class:`Diagnosis` with ``status`` and ``ranked`` entries (dicts with effect,
    parameters, error_before, error_after (RMS relative error of the baseline's failing
    observables, the same measure before and after), delta_bic, delta_aic, p_value
    (likelihood ratio), p_value_f, gof_p, check_p (the predictive check), shape, explains).
    ``gof_alpha`` is kept for the reported goodness of fit only; it decides nothing.
    """
    say = progress or (lambda s: None)
    adjusted: dict = {}
    error_keys: dict = {}

    def _diag(*a, **k) -> Diagnosis:
        d = Diagnosis(*a, **k)
        d.adjusted, d.error_keys = adjusted, error_keys.get("keys")
        return d

    say("re-fitting the baseline's own parameters on the tests present")
    base = fit_model(observed, model, base_params, free, None, None, max_nfev=max_nfev,
                     flag_alpha=flag_alpha)
    failing = base.table[base.table["flag"]]
    ng = len(base.groups)
    disc_crit = float(stats.chi2.ppf(disc_level, max(ng, 1)))
    baseline = {"params": base.params, "chi2": base.chi2, "n": base.n, "k": base.k,
                "bic": base.bic, "gof_p": base.gof_p, "n_failing": int(len(failing)),
                "loglik": base.loglik, "error_model": _error_model(base),
                "discrepancy_critical": disc_crit}
    trends = residual_trends(base.table).to_dict("records")
    p_flags = float(stats.binom.sf(len(failing) - 1, base.n, flag_alpha)) if len(failing) \
        else 1.0
    baseline["p_flags_by_chance"] = p_flags
    # one observable far outside its interval: a count of flags swamps it (a 5-sigma row among
    # 24 is one flag, binomial p 0.7), so the largest |z| is tested on its own against the
    # Bonferroni critical value at ``alpha`` over the n observables (the max-|z| test of n
    # independent normals, e.g. Miller 1981, Simultaneous Statistical Inference, sec. 2.3)
    zs = np.abs(base.table["z"].to_numpy(float))
    zs = np.where(np.isfinite(zs), zs, 0.0)
    z_crit = float(stats.norm.isf(alpha / (2 * max(base.n, 1))))
    i_max = int(np.argmax(zs)) if len(zs) else -1
    z_max = float(zs[i_max]) if len(zs) else 0.0
    baseline["max_abs_z"], baseline["max_abs_z_critical"] = z_max, z_crit
    outlier = z_max >= z_crit
    out_words = ""
    if outlier:
        r = base.table.iloc[i_max]
        out_words = (f"{r['test']} {r['quantity']} at {r['condition']} lies {z_max:.1f} sigma "
                     f"off (above the Bonferroni critical {z_crit:.2f} over {base.n})")
        baseline["outlier"] = out_words
    consistent = base.check.p >= check_alpha and not outlier
    small_disc = base.discrepancy_lr < disc_crit
    disc_words = "; ".join(f"{g['group']} {g['discrepancy_sd']:.3g}" for g in
                           baseline["error_model"]["groups"] if g["discrepancy_sd"] > 0)

    def nothing(reason: str) -> Diagnosis:
        within = ("every observable within its uncertainty" if failing.empty else
                  f"the observables within their uncertainties but {len(failing)} of "
                  f"{base.n}" + (f", as many as chance flags (binomial p = {p_flags:.2g})"
                                 if p_flags >= alpha else ""))
        summary = ("Nothing is missing: the re-fitted baseline model is consistent with the "
                   "measurements.")
        verdict = (f"{summary} It reproduces {within} ({reason}; predictive check p = "
                   f"{base.check.p:.2g}, worst trend: {base.check.statement}"
                   + (f"; fitted model discrepancy {disc_words}" if disc_words else "") +
                   "): no missing effect.")
        return _diag(ranked, None, verdict, baseline, failing[KEY].to_dict("records"),
                         trends, "nothing_missing", summary)

    ranked: list = []
    if consistent and small_disc:
        return nothing(f"discrepancy likelihood ratio {base.discrepancy_lr:.1f} < "
                       f"{disc_crit:.1f}")
    from pipelines.uncertainty import launch_adjusted

    keys = failing if not failing.empty else base.table
    # the error measure: each throw replayed from the launch state its data call for under the
    # model (else the six launch frames' error, which no effect removes, hides what one does)
    adj = lambda f: launch_adjusted(f.table, f.blocks, f.s2)
    adjusted[None] = adj(base)
    error_keys["keys"] = keys[KEY].reset_index(drop=True)
    err_before = rms_rel_error(adjusted[None], keys)
    xs_before = excess_rel_error(adj(base), keys, noise_sq(base.table, base.blocks))
    for cand in candidates:
        say(f"fitting candidate effect '{cand.name}'")
        ef = dict(cand.parameters)
        # start from the re-fitted baseline (the candidate then only has to add its effect)
        free_c = {k: (min(max(base.params[k], lo), hi), lo, hi)
                  for k, (_, lo, hi) in free.items()}
        f = fit_model(observed, model, base_params, free_c, cand.name, ef, max_nfev=max_nfev,
                      flag_alpha=flag_alpha, s2_start=base.s2)
        dk = f.k - base.k
        lr = 2 * (f.loglik - base.loglik)
        p_lr = float(stats.chi2.sf(max(lr, 0.0), dk)) if dk > 0 else float("nan")
        dof1 = f.n - f.k
        dchi = base.chi2 - f.chi2
        if dk > 0 and dof1 > 0 and f.chi2 > 0:
            F = (max(dchi, 0.0) / dk) / (f.chi2 / dof1)
            p_f = float(stats.f.sf(F, dk, dof1))
        else:
            p_f = float("nan")
        adjusted[cand.name] = adj(f)
        err_after = rms_rel_error(adjusted[cand.name], keys)
        xs_after = excess_rel_error(adj(f), keys, noise_sq(f.table, f.blocks))
        m0, m1 = misfit_size(base), misfit_size(f, base)
        shape = cand.shape(f.effect_params) if cand.shape is not None else ""
        entry = {
            "effect": cand.name, "physics": cand.physics or cand.name,
            "parameters": f.effect_params, "refitted_baseline": f.params,
            "error_before": err_before, "error_after": err_after,
            "error_removed_frac": (1 - err_after / err_before) if err_before > 0 else 0.0,
            # the same error beyond what the noise leaves: what an effect can remove
            "excess_error_before": xs_before, "excess_error_after": xs_after,
            "excess_error_removed_frac": (1 - xs_after / xs_before) if xs_before > 0
            else float("nan"),
            "misfit_removed_frac": (1 - math.sqrt(m1 / m0)) if m0 > 0 else float("nan"),
            "delta_bic": f.bic - base.bic, "delta_aic": f.aic - base.aic,
            "p_value": p_lr, "p_value_f": p_f, "chi2": f.chi2, "gof_p": f.gof_p,
            "check_p": f.check.p, "check": f.check.statement,
            "discrepancy_lr": f.discrepancy_lr, "error_model": _error_model(f),
            "description": cand.description, "shape": shape,
        }
        # explains: very strong evidence, no structure left, and most of the misfit beyond
        # the noise gone (a candidate that buys its evidence by absorbing a third of another
        # effect's misfit, at the edge of its ranges, does not explain it)
        # an effect parameter fitted onto the far edge of its range (not its "off" end at the
        # start of the range) is no interior maximum: the evidence of a likelihood ratio on a
        # boundary is not the chi-square one (Self & Liang 1987), and the family is
        # extrapolating: such a fit explains nothing (its evidence still says that something
        # is missing)
        entry["at_bound"] = [k for k, (_, lo, hi) in ef.items()
                             if abs(f.effect_params[k] - hi) <= 5e-3 * (hi - lo)
                             and len(ef) > 1]
        mr = entry["misfit_removed_frac"]
        most = (not math.isfinite(mr) or mr >= min_misfit_removed) and not entry["at_bound"]
        # "the rest is consistent with noise": with the effect on, the model passes the test
        # that says nothing_missing of a baseline (no trend left, and the discrepancy not
        # itself strongly supported: likelihood ratio below the chi2 quantile); an effect
        # that mimics part of another one's signature leaves a discrepancy the data support
        entry["rest_is_noise"] = bool(f.discrepancy_lr < disc_crit)
        entry["explains"] = bool(entry["delta_bic"] < bic_strong and f.check.p >= check_alpha
                                 and most and entry["rest_is_noise"])
        # the right direction, the wrong shape: nearly all of the misfit gone, a structure
        # left that the verdict states (found, with the shape mismatch said): only a family
        # whose fitted shape departs from the library's says how, so only it can be found so
        # a family driven onto the edge of its range by a shape it cannot resolve (an outlet
        # flow the data see only as a kick in the first centimetres: its speed to the top,
        # its length and width to the bottom of their ranges) is found so only when the rest
        # is noise and passes the predictive check; the verdict says its shape is unresolved
        edge_ok = not entry["at_bound"] or (entry["rest_is_noise"] and f.check.p >= check_alpha)
        entry["explains_with_mismatch"] = bool(
            not entry["explains"] and entry["delta_bic"] < bic_strong and bool(shape) and
            math.isfinite(mr) and mr >= mismatch_misfit_removed and edge_ok)
        if entry["at_bound"] and shape:
            entry["shape"] = (f"{shape}; {', '.join(entry['at_bound'])} at the edge of the "
                              "family's range: the data resolve no more of its shape than that")
        ranked.append(entry)
    order = {c.name: i for i, c in enumerate(candidates)}
    nparams = {c.name: len(c.parameters) for c in candidates}
    ranked.sort(key=lambda r: r["delta_bic"])
    # the best candidate that explains comes first; BIC differences below 2 are "not worth
    # more than a bare mention" (Kass & Raftery 1995, sec. 3.2): among candidates that explain
    # the data and are that close to the best, the simpler one (fewer parameters, then earlier
    # in the library) is named, and the verdict says the data cannot tell them apart.
    tied = []
    expl = [r for r in ranked if r["explains"]]
    if expl:
        top = expl[0]
        close = [r for r in expl if r["delta_bic"] - top["delta_bic"] < 2.0]
        close.sort(key=lambda r: (nparams.get(r["effect"], 0), order.get(r["effect"], 0)))
        ranked.remove(close[0])
        ranked.insert(0, close[0])
        tied = [r["effect"] for r in close[1:]]
        for r in ranked:
            r["indistinguishable_from_best"] = r["effect"] in tied
    elif any(r["explains_with_mismatch"] for r in ranked):
        top = next(r for r in ranked if r["explains_with_mismatch"])
        ranked.remove(top)
        ranked.insert(0, top)
    best = ranked[0] if ranked else None
    pattern = describe_pattern(base.table)
    if best is not None and best["explains_with_mismatch"]:
        shape = best["shape"] or f"a {best['physics']} whose shape the library's form misses"
        summary = f"Missing effect: {best['effect']}, with a shape the library does not hold."
        verdict = (f"{summary} Its fitted shape: {shape}. Switching it on removes "
                   f"{100 * best['misfit_removed_frac']:.0f} % of the model's misfit beyond "
                   f"the noise (the fitted discrepancy) and "
                   f"{100 * best['error_removed_frac']:.0f} % of the failing observables' error, "
                   f"delta BIC {best['delta_bic']:.1f}; what is left is that shape mismatch: "
                   f"{best['check']} (predictive check p = {best['check_p']:.2g}). "
                   f"Residual before: {pattern}.")
        return _diag(ranked, best["effect"], verdict, baseline,
                         failing[KEY].to_dict("records"), trends, "found", summary)
    if best is not None and best["explains"]:
        also = ""
        if tied:
            also = (f" The data cannot tell it apart from {', '.join(tied)} (BIC within 2): "
                    "the simpler candidate is named; more varied conditions would separate them.")
        shape = f" Its fitted shape: {best['shape']}." if best["shape"] else ""
        summary = f"Missing effect: {best['effect']}."
        verdict = (f"{summary}{also}{shape} Switching it on removes "
                   f"{100 * best['misfit_removed_frac']:.0f} % of the model's misfit beyond "
                   f"the noise (the fitted discrepancy) and "
                   f"{100 * best['error_removed_frac']:.0f} % of the failing observables' error "
                   f"(RMS relative error {100 * best['error_before']:.2f} % -> "
                   f"{100 * best['error_after']:.2f} %), delta BIC {best['delta_bic']:.1f}, "
                   f"likelihood-ratio p {_p(best['p_value'])}; what is left passes the "
                   f"predictive check (p = {best['check_p']:.2g}). Residual before: {pattern}.")
        return _diag(ranked, best["effect"], verdict, baseline,
                         failing[KEY].to_dict("records"), trends, "found", summary)
    strong = [r for r in ranked if r["delta_bic"] < bic_strong]
    if not strong and consistent and _disc_within_noise(base):
        return nothing(f"no candidate improves the evidence (best delta BIC "
                       f"{best['delta_bic']:.1f})" if best else "no candidates")
    if best is None:
        tail = "no candidate effects were given"
    elif strong:
        b = strong[0]
        tail = (f"the best candidate, {b['effect']}, removes "
                f"{100 * b['error_removed_frac']:.0f} % of the error and "
                f"{100 * b['misfit_removed_frac']:.0f} % of the misfit beyond the noise (delta "
                f"BIC {b['delta_bic']:.1f}) but leaves a residual: {b['check']} "
                f"(predictive check p = {b['check_p']:.2g})"
                + (f"; its fitted shape: {b['shape']}" if b["shape"] else ""))
    else:
        tail = (f"none improves the evidence (best, {best['effect']}: delta BIC "
                f"{best['delta_bic']:.1f})")
    if outlier:
        tail += f"; {out_words}"
    summary = ("No candidate in the library explains the residual: something is missing that "
               "the library does not hold.")
    verdict = (f"No candidate in the library explains the residual: {tail}. The residual's "
               f"pattern: {base.check.statement} (predictive check p = {base.check.p:.2g}); "
               f"{pattern}.")
    return _diag(ranked, None, verdict, baseline, failing[KEY].to_dict("records"), trends,
                     "none_explains", summary)
