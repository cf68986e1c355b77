"""The stacking step of a quick DEM calibration: a space-filling design on the pile test.

The paper's stacking step (steepest ascent, then a rotatable CCD of 20 runs, ``sequential.
_rsm_step``) costs 27+ pile runs; at quick scale that is a quarter of an hour on two cores.
With ``design = "lhs"`` (the campaign's ``[quick]`` table of the stacking step) the step runs
instead:

1. a Latin hypercube of ``points`` over the box of the three factors (``scipy.stats.qmc``,
   optimised by random coordinate descent) plus the box centre, every point on the same
   seed(s) (common random numbers: the same filled funnel and the same release, so the
   differences between points are the parameters' effect, not the filling's; Law & Kelton,
   *Simulation Modeling and Analysis*, 3rd ed., sec. 11.2); the seeds differ from the lab's;
   the centre is run on a second seed too, which measures the seed-to-seed scatter;
2. per observable a linear or a linear + square-terms surface by OLS (statsmodels), chosen by
   AIC;
3. the bounded calibration: ``chi2(z) = sum_obs ((f_obs(z) - lab_obs) / s_obs)^2`` with
   ``s_obs^2 = u_lab^2 + s_seed^2 + MSE_fit``, plus a weak pull to the campaign's start values
   (minimum-norm choice on the solution surface, Tikhonov), multi-start L-BFGS-B on the box;
4. intervals: profile likelihood, each parameter's range where the minimum of chi2 over the
   others stays within 3.84 of the global minimum (95 %, one parameter; Bates & Watts 1988
   sec. 6.1); a parameter is pinned when that range is under half the box;
5. confirmation by replicates: ``confirm_seeds`` runs at the calibrated set on fresh seeds
   (neither the design's nor the lab's, new ones every round); a single run says little,
   since two runs of the same filling at nearly the same parameters differ by several
   degrees (the discharge is chaotic; common random numbers keep only the filling). After
   each round every round's replicates are pooled at the current set by a local linear model
   whose gradient prior is the design's first-order surface (``pooled_level``), and the
   mean's 95 % interval is compared with the lab's value. While the mean misses the lab by
   more than ``tolerance_deg`` (``confirm_until = "within"``) or its interval is not inside
   the lab's value +- ``tolerance_deg`` (``"shown"``), at most ``refine_rounds`` times, a
   Gauss-Newton step along the posterior gradient moves the set and a new round runs there.
   The last round's set is the calibrated set; its measured offset from the surfaces shifts
   them for the intervals, and the output says whether the angle is reproduced within the
   tolerance, whether the interval shows it, how many replicates would, and how the
   difference stands against the lab's own uncertainty (a one-pile lab's widened by the
   replicates' pile-to-pile scatter, ``pile_id``).

The pile's left and right flanks are measured and fitted, but the bench is axially symmetric:
both flanks estimate the same angle, so they add repeat measurements, not an equation. The
simulation also records what the photo cannot give (the time the funnel takes to empty, the
height-to-width ratio of the heap); their sensitivities are reported so that a user can see
what a video or a scaled photo would add (``*_sensitivity.csv``).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy.optimize import minimize
from scipy.stats import qmc

from pipelines import doe
from pipelines.campaign.lab import format_condition
from pipelines.campaign.spec import RunSpec

# observables the simulator returns for a pile that no lab photo gives (pile_row)
SIM_ONLY = ("funnel_empty_s", "height_ratio", "angle_views_mean_deg")
FLANKS = ("angle_deg", "angle_left_deg", "angle_right_deg")
CHI2_95_1DOF = 3.841     # chi-square 0.95 quantile, 1 degree of freedom


def pile_row(rec) -> dict:
    """A pile record as the campaign stores it (a jammed funnel is an error): the lab's values
    (``to_row``) plus what only the simulation knows: ``funnel_empty_s`` (time until 95 % of the stalks have left the
    funnel), ``height_ratio`` (pile height over the half width of its silhouette at 15 % of
    the height, scale-free), ``n_fell_off`` (stalks fallen off a fixed base)."""
    pv = rec.provenance or {}
    if "funnel_jammed" in tuple(rec.flags):
        # an arch over the outlet held more than a tenth of the stalks: not a pile test (the
        # run is stored as failed and left out of the surfaces)
        raise RuntimeError(f"pile run {rec.run_id}: the funnel jammed ({pv.get('n_in_funnel')} "
                           f"of {pv.get('n_stalks')} stalks left in it)")
    row = {k: v for k, v in rec.to_row().items()
           if isinstance(v, (int, float)) and not isinstance(v, bool)}
    row["funnel_empty_s"] = float(pv.get("funnel_empty_s", math.nan))
    row["angle_views_mean_deg"] = float(pv.get("angle_views_mean_deg", math.nan))
    row["n_fell_off"] = float(pv.get("n_fell_off", 0))
    row["height_ratio"] = height_ratio(rec.profile_x, rec.profile_h)
    # the shape observables (height, base width, flank profile; the views' mean, as the lab
    # averages its photos of a pile): pipelines.campaign.observables.pile_extras
    from pipelines.campaign.observables import pile_extras
    row.update(pile_extras(rec))
    return row


def height_ratio(x, h) -> float:
    """Height of a silhouette over its half width at 15 % of the height (nan if empty)."""
    if x is None or h is None or len(h) == 0:
        return math.nan
    x, h = np.asarray(x, float), np.asarray(h, float)
    top = float(np.max(h))
    if not top > 0:
        return math.nan
    above = x[h >= 0.15 * top]
    half = 0.5 * float(above.max() - above.min())
    return top / half if half > 0 else math.nan


def _linear_surface(Z: np.ndarray, y: np.ndarray):
    """First-order OLS of y on coded Z, in ``_surface``'s (results, terms) form."""
    def lin(z):
        return sm.add_constant(np.atleast_2d(z), has_constant="add")
    return sm.OLS(y, lin(Z)).fit(), lin


def _surface(Z: np.ndarray, y: np.ndarray):
    """OLS of y on coded Z: linear, or linear + squares when AIC prefers it (and the degrees
    of freedom allow). Returns (results, terms) where terms builds the design matrix."""
    k = Z.shape[1]

    def quad(z):
        z = np.atleast_2d(z)
        return sm.add_constant(np.hstack([z, z ** 2]), has_constant="add")
    best = _linear_surface(Z, y)
    if len(y) >= 2 * k + 1 + 3:
        r2 = sm.OLS(y, quad(Z)).fit()
        if r2.aic < best[0].aic - 2.0:
            best = (r2, quad)
    return best


def _anova(Z: np.ndarray, y, names: list[str], quad: bool | None = None) -> pd.DataFrame | None:
    """ANOVA of the step's surface for the calibrated observable (statsmodels ``anova_lm``,
    type II sums of squares), in the layout of ``kg rsm``'s anova.csv (source, sum_sq, df,
    mean_sq, F, p; residual and total rows), so the report shows it as the paper's Table 8.
    ``quad``: whether the step's surface has the squares (None: ``_surface``'s AIC choice)."""
    from statsmodels.formula.api import ols
    from statsmodels.stats.anova import anova_lm
    if y is None:
        return None
    m = np.isfinite(y)
    k = Z.shape[1]
    if m.sum() < k + 3:
        return None
    cols = [f"z{i + 1}" for i in range(k)]
    df = pd.DataFrame(Z[m], columns=cols)
    df["y"] = y[m]
    if quad is None:
        quad = len(_surface(Z[m], y[m])[0].params) > k + 1
    rhs = " + ".join(cols + ([f"I({c} ** 2)" for c in cols] if quad else []))
    fit = ols(f"y ~ {rhs}", data=df).fit()
    a = anova_lm(fit, typ=2)
    label = {c: n for c, n in zip(cols, names)}
    label.update({f"I({c} ** 2)": f"{n}^2" for c, n in zip(cols, names)})
    rows = []
    for src, r in a.iterrows():
        name = "residual" if src == "Residual" else label.get(src, src)
        rows.append({"source": name, "sum_sq": float(r["sum_sq"]), "df": float(r["df"]),
                     "mean_sq": float(r["sum_sq"] / r["df"]) if r["df"] else math.nan,
                     "F": float(r["F"]) if np.isfinite(r["F"]) else math.nan,
                     "p": float(r["PR(>F)"]) if np.isfinite(r["PR(>F)"]) else math.nan})
    sst = float(((df["y"] - df["y"].mean()) ** 2).sum())
    rows.append({"source": "total", "sum_sq": sst, "df": float(len(df) - 1),
                 "mean_sq": math.nan, "F": math.nan, "p": math.nan})
    return pd.DataFrame(rows)


def _predict(fit, z):
    res, X = fit
    return X(z) @ np.asarray(res.params, float)


def _profile_interval(chi2, j, k, z_best, level):
    """Profile-likelihood interval of coded parameter ``j``: the z_j where the minimum of chi2
    over the other parameters stays within ``level`` of the global minimum (Bates & Watts
    1988, sec. 6.1; Venzon & Moolgavkar 1988). Returns (lo, hi, global minimum)."""
    others = [i for i in range(k) if i != j]
    zs = np.linspace(-1.0, 1.0, 41)
    starts = [np.asarray(z_best)[others], np.zeros(k - 1)]
    prof = np.empty(len(zs))
    best_w = starts[0]
    for n, zj in enumerate(zs):
        def f(w, zj=zj):
            z = np.empty(k)
            z[j] = zj
            z[others] = w
            return float(chi2(z[None, :])[0])
        if n:        # warm start from the neighbouring grid point
            starts[0] = best_w
        res_n = [minimize(f, x0, method="L-BFGS-B", bounds=[(-1, 1)] * (k - 1))
                 for x0 in starts]
        r_best = min(res_n, key=lambda r: r.fun)
        best_w = r_best.x
        prof[n] = r_best.fun
    c_min = float(prof.min())
    inside = prof <= c_min + level
    idx = np.flatnonzero(inside)
    lo_i, hi_i = idx.min(), idx.max()

    def edge(a, b):      # linear interpolation of the crossing between grid points a (in), b
        ca, cb = prof[a] - c_min - level, prof[b] - c_min - level
        return zs[a] + (zs[b] - zs[a]) * ca / (ca - cb) if cb != ca else zs[a]
    lo = zs[0] if lo_i == 0 else edge(lo_i, lo_i - 1)
    hi = zs[-1] if hi_i == len(zs) - 1 else edge(hi_i, hi_i + 1)
    return float(lo), float(hi), c_min


def replicate_ci(vals, level: float = 0.95):
    """Mean, sample sd and the Student-t confidence interval of the mean of replicate runs
    (independent seeds: each run a draw of the pile's seed scatter; Student 1908, the
    t interval for a mean with unknown variance). Returns (mean, sd, n, lo, hi)."""
    from scipy import stats
    v = np.asarray(vals, float)
    v = v[np.isfinite(v)]
    n = len(v)
    if n == 0:
        return math.nan, math.nan, 0, math.nan, math.nan
    m = float(v.mean())
    if n == 1:
        return m, math.nan, 1, -math.inf, math.inf
    sd = float(v.std(ddof=1))
    h = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return m, sd, n, m - h, m + h


def difference_ci(mean, sd, n, lab_mean, lab_u, level: float = 0.95):
    """The simulated mean minus the lab's, with its interval: the standard error of the
    replicates' mean and the lab's standard uncertainty combined in quadrature (GUM, JCGM
    100:2008, sec. 5.1), the coverage factor from Student's t with the Welch-Satterthwaite
    degrees of freedom (GUM G.4; the lab's u counted as known, infinite degrees of freedom).
    Returns (difference, lo, hi)."""
    from scipy import stats
    d = float(mean - lab_mean)
    if n < 2 or not math.isfinite(sd):
        return d, -math.inf, math.inf
    u_sim2 = sd * sd / n
    u_lab2 = float(lab_u) ** 2 if math.isfinite(lab_u) else 0.0
    u = math.sqrt(u_sim2 + u_lab2)
    nu = (u ** 4) / (u_sim2 ** 2 / (n - 1)) if u_sim2 > 0 else math.inf
    h = float(stats.t.ppf(0.5 + level / 2, nu)) * u if math.isfinite(nu) else 1.96 * u
    return d, d - h, d + h


def newton_step(grads: np.ndarray, resid: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The smallest move of the coded parameters that cancels the measured misfits to first
    order: the Gauss-Newton step -J^+ r with the surfaces' gradients as J (each row scaled by
    its observable's sigma, as the residuals are), the minimum-norm least-squares solution
    (Nocedal & Wright, Numerical Optimization, 2nd ed., sec. 10.3); clipped to the box."""
    dz, *_ = np.linalg.lstsq(np.atleast_2d(grads), -np.asarray(resid, float), rcond=None)
    return np.clip(z + dz, -1.0, 1.0)


def _gradient(fit, z, h: float = 1e-4) -> np.ndarray:
    k = len(z)
    E = np.eye(k) * h
    return np.array([(_predict(fit, (z + E[j])[None, :])[0]
                      - _predict(fit, (z - E[j])[None, :])[0]) / (2 * h) for j in range(k)])


def pooled_level(fit, Zr: np.ndarray, y: np.ndarray, rounds: np.ndarray, z_at: np.ndarray,
                 level: float = 0.95) -> dict:
    """The mean of the observable at ``z_at`` from every confirmation replicate of every
    round: the local linear model ``y_i = a + g . (z_i - z_at) + e_i`` fitted to all of them,
    with the design's first-order surface (``fit``, ``_linear_surface``) as the prior of the
    gradient ``g`` (normal, its mean and covariance from the design's OLS) and a flat prior on
    the level ``a`` (conjugate normal linear model with the noise variance plugged in:
    Gelman et al., *Bayesian Data Analysis*, 3rd ed., sec. 14.2 and 14.8; the design's slope
    is one seed's, so the rounds' own data may correct it along the path they took).

    The rounds are independent draws (fresh seeds every round); the interval for ``a`` is
    the posterior's with the pooled within-round variance ``s_w^2`` (N - R degrees of
    freedom, Student's t), valid whatever sets the earlier rounds chose from the data (a
    Monte Carlo of the whole procedure covers the true mean 95 % of the time:
    tests/pipelines/test_pile_robust_confirmation.py). With one round it is the replicates'
    own t interval. ``p_rounds``: how well the rounds' means sit on the fitted model
    (chi-square of their residuals, R - 1 degrees of freedom); small means the local linear
    model does not hold and the calibrated set should be confirmed again.
    Returns mean, u, lo, hi, n, n_rounds, dof, p_rounds, grad (the posterior gradient)."""
    from scipy import stats
    res, _X = fit
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    Zr, y, rounds = np.atleast_2d(Zr)[ok], y[ok], np.asarray(rounds)[ok]
    n = len(y)
    beta = np.asarray(res.params, float)
    k = len(beta) - 1
    out = {"mean": math.nan, "u": math.nan, "lo": -math.inf, "hi": math.inf, "n": n,
           "n_rounds": len(set(rounds.tolist())), "dof": math.nan, "p_rounds": math.nan,
           "grad": beta[1:].copy()}
    if n == 0:
        return out
    groups = list(dict.fromkeys(rounds.tolist()))
    D = Zr - np.asarray(z_at, float)[None, :]
    dof = n - len(groups)
    s2 = (float(sum(((y[rounds == r] - y[rounds == r].mean()) ** 2).sum() for r in groups))
          / dof) if dof >= 1 else math.nan
    if not (math.isfinite(s2) and s2 > 0):
        out["mean"] = float(y.mean() - D.mean(axis=0) @ beta[1:])
        return out
    cov_g = np.asarray(res.cov_params(), float)[1:, 1:]
    P0 = np.linalg.pinv(cov_g) if np.all(np.isfinite(cov_g)) else np.zeros((k, k))
    M = np.hstack([np.ones((n, 1)), D])
    A = M.T @ M / s2
    A[1:, 1:] += P0
    rhs = M.T @ y / s2
    rhs[1:] += P0 @ beta[1:]
    cov = np.linalg.pinv(A)
    theta = cov @ rhs
    m, u = float(theta[0]), math.sqrt(max(float(cov[0, 0]), 0.0))
    h = float(stats.t.ppf(0.5 + level / 2, dof)) * u
    out.update(mean=m, u=u, lo=m - h, hi=m + h, dof=float(dof), grad=theta[1:])
    if len(groups) >= 2:
        fitted = M @ theta
        chi = sum((rounds == r).sum() * ((y - fitted)[rounds == r].mean()) ** 2
                  for r in groups) / s2
        out["p_rounds"] = float(stats.chi2.sf(chi, len(groups) - 1))
    return out


def _confirm_replicates(ctx, step, idx, fits, targets, lab_vals, obs, zopt, codings,
                        specs_for, table, seed0, lin_fit):
    """Confirmation by replicates: ``confirm_seeds`` runs at the calibrated set on fresh
    seeds (neither the design's nor the lab's, and new ones every round, so that every
    replicate is an independent draw of the pile-to-pile scatter). After each round the mean
    at the current set is estimated from the replicates of all rounds (``pooled_level``).
    While that misses the lab by more than ``tolerance_deg`` (or, with ``confirm_until =
    "shown"``, while its interval does not lie inside the lab's value +- tolerance), at most
    ``refine_rounds`` times: a Gauss-Newton step from the current set, the pooled model's
    posterior gradient (the other targets' surfaces) for the direction and slope, the pooled
    misfit for the size (the design ran on one seed, so its surfaces' level is that
    filling's; the replicates measure the level over fillings), then a new round there. The
    last round's set is the calibrated set.
    Returns (runs table, rounds table, per-target offset replicates - surface, z)."""
    from pipelines.calibrate._runs import _run
    tol = float(step.get("tolerance_deg", 0.5))
    n_rep = max(int(step.get("confirm_seeds", 4)), 2)
    rounds = int(step.get("refine_rounds", 1))
    until = str(step.get("confirm_until", "within"))
    if until not in ("within", "shown"):
        from kgvision.errors import UserError
        raise UserError(f"campaign step {step['name']}: confirm_until must be 'within' or "
                        f"'shown', got {until!r}")
    lab = lab_vals[obs]
    run_rows, round_rows, state = [], [], []
    z = np.asarray(zopt, float)
    zcols = [c.name + "_coded" for c in codings]
    for rnd in range(rounds + 1):
        seeds = [seed0 + 2 + rnd * n_rep + r for r in range(n_rep)]
        rc = _run(ctx, specs_for([z] * n_rep, seeds), f"{idx} {step['name']} confirm")
        t = table([z] * n_rep, seeds, rc, f"confirm{rnd}")
        t["round"] = rnd
        t["predicted"] = float(_predict(fits[obs], z[None, :])[0])
        t["lab_mean"] = lab.mean
        t["abs_error_deg"] = (t[obs] - lab.mean).abs()
        run_rows.append(t)
        allr = pd.concat(run_rows, ignore_index=True)
        m, sd, n, lo, hi = replicate_ci(t[obs])
        pl = pooled_level(lin_fit, allr[zcols].to_numpy(float), allr[obs].to_numpy(float),
                          allr["round"].to_numpy(), z)
        if pl["n_rounds"] > 1 and math.isfinite(pl["p_rounds"]) and pl["p_rounds"] < 0.01:
            ctx.warnings.append(
                f"step {step['name']} (confirmation round {rnd}): the rounds' means do not sit "
                f"on the local linear model (chi-square p = {pl['p_rounds']:.3g}): the pile's "
                "response is not linear over the rounds' sets, or one round drew an unusual "
                "set of fillings; look at the confirmation rounds")
        pm = pl["mean"] if math.isfinite(pl["mean"]) else m
        u_p = pl["u"]
        # a lab that photographed one pile (pile_id) has no pile-to-pile scatter in its u:
        # the replicates' run-to-run scatter is the model's estimate of it (GUM 4.3, a type B
        # evaluation from other information), added for the comparison with the lab
        u_lab = lab.u
        if getattr(lab, "n_piles", 0) == 1 and math.isfinite(sd):
            u_lab = math.sqrt(lab.u ** 2 + sd ** 2)
        # difference_ci takes (sd, n) of a mean: u_p * sqrt(N) and N give its standard error
        d, dlo, dhi = difference_ci(pm, u_p * math.sqrt(max(pl["n"], 2)), max(pl["n"], 2),
                                    lab.mean, u_lab) if math.isfinite(u_p) else \
            (pm - lab.mean, -math.inf, math.inf)
        means = {o: float(np.nanmean(t[o])) if np.isfinite(t[o]).any() else math.nan
                 for o in targets}
        means[obs] = pm
        shown = bool(lab.mean - tol <= pl["lo"] and pl["hi"] <= lab.mean + tol)
        row = {"round": rnd, **{c.name: float(c.to_actual(z[j])) for j, c in enumerate(codings)},
               **{c.name + "_coded": float(z[j]) for j, c in enumerate(codings)},
               "n_sim": n, "n_failed": n_rep - n, "sim_mean": m, "sim_std": sd,
               "sim_ci95_low": lo, "sim_ci95_high": hi,
               "predicted": float(t["predicted"].iloc[0]),
               "pooled_mean": pm, "pooled_u": u_p, "pooled_ci95_low": pl["lo"],
               "pooled_ci95_high": pl["hi"], "pooled_n": pl["n"],
               "pooled_rounds": pl["n_rounds"], "rounds_consistency_p": pl["p_rounds"],
               "lab_mean": lab.mean, "lab_u": lab.u, "lab_u_compared": u_lab,
               "lab_piles": int(getattr(lab, "n_piles", 0) or lab.n), "difference": d,
               "difference_ci95_low": dlo, "difference_ci95_high": dhi,
               "within_tolerance": bool(abs(d) <= tol),
               # the model's mean angle at this set, interval and all, inside the lab's
               # measured value +- tol: what "reproduces the lab's angle" asks
               "shown_within_tolerance": shown,
               # ... and whether the difference is within the lab's own uncertainty too
               "consistent_with_lab": bool(dlo <= 0.0 <= dhi),
               # replicates in all for the interval to fit once the mean sits on the lab's
               # value (more while it is off; the corrections move it there)
               "replicates_to_show_tol": _runs_needed(
                   math.sqrt(pl["n"]) * u_p if math.isfinite(u_p) else sd, tol)}
        for o in targets:
            if o != obs:
                row[f"{o}_sim_mean"] = means[o]
                row[f"{o}_lab_mean"] = lab_vals[o].mean
        round_rows.append(row)
        state.append((z.copy(), means))
        done = shown if until == "shown" else abs(d) <= tol
        if not math.isfinite(pm) or done or rnd == rounds:
            break
        ok = [o for o in targets if math.isfinite(means[o])]
        sig = {o: math.sqrt(lab_vals[o].u ** 2 + float(fits[o][0].mse_resid)) or 1.0 for o in ok}
        # the observable's slope: the posterior gradient of the pooled model (the design's
        # first-order surface, corrected by the rounds), so that the step puts the pooled
        # mean on the lab's value to first order
        J = np.array([(np.asarray(pl["grad"], float) if o == obs else _gradient(fits[o], z))
                      / sig[o] for o in ok])
        r = np.array([(means[o] - lab_vals[o].mean) / sig[o] for o in ok])
        z_new = newton_step(J, r, z)
        if np.allclose(z_new, z, atol=1e-6):
            if abs(d) > tol:
                ctx.warnings.append(
                    f"step {step['name']}: the correction step cannot move (the calibrated "
                    "set is at the edge of the box along the gradient)")
                break
            # on the lab's value already: more replicates at the same set narrow it
        z = z_new
    rounds_df = pd.DataFrame(round_rows)
    best = len(rounds_df) - 1
    rounds_df["calibrated_set"] = rounds_df.index == best
    z_best, means = state[best]
    bias = {o: (means[o] - float(_predict(fits[o], z_best[None, :])[0]))
            if math.isfinite(means.get(o, math.nan)) else 0.0 for o in targets}
    return pd.concat(run_rows, ignore_index=True), rounds_df, bias, z_best


def _runs_needed(sd, tol) -> float:
    """Replicates in all for the pooled mean's 95 % interval to fit inside the lab's value
    +- ``tol`` once the mean sits on it (normal approximation, 1.96 sd / sqrt(N) <= tol)."""
    if not (math.isfinite(sd) and sd > 0):
        return math.nan
    return float(math.ceil((1.96 * sd / tol) ** 2))


def _confirm_sentence(name, test, obs, last, lab, tol, n_rounds) -> str:
    where = ("at the calibrated set" if n_rounds == 1 else
             f"at the calibrated set after {n_rounds - 1} correction step(s)")
    # a jammed funnel or an unmeasurable pile leaves the mean; at high friction that can bias
    # it, so say how many
    failed = (f" ({int(last['n_failed'])} more failed: jammed funnel or unmeasurable pile)"
              if last.get("n_failed", 0) else "")
    s = (f"step {name} (confirmation): {int(last['n_sim'])} runs on fresh seeds{failed} {where} "
         f"give {obs} {last['sim_mean']:.2f} deg (95 % CI {last['sim_ci95_low']:.2f} to "
         f"{last['sim_ci95_high']:.2f}; run-to-run sd {last['sim_std']:.2f})")
    if int(last.get("pooled_rounds", 1)) > 1:
        s += (f"; with the {int(last['pooled_n'])} replicates of all {int(last['pooled_rounds'])}"
              f" rounds in one local linear model (the design's slopes its prior), the mean at "
              f"the calibrated set is "
              f"{last['pooled_mean']:.2f} deg (95 % CI {last['pooled_ci95_low']:.2f} to "
              f"{last['pooled_ci95_high']:.2f})")
    s += (f"; the lab measured {lab.mean:.2f} deg: ")
    if last["shown_within_tolerance"]:
        s += (f"the {test} angle is reproduced within {tol:g} deg, the whole interval inside "
              f"{lab.mean - tol:.2f} to {lab.mean + tol:.2f}")
    elif last["within_tolerance"]:
        need = last["replicates_to_show_tol"]
        s += (f"the mean is within {tol:g} deg, but the interval is wider than +-{tol:g} deg, "
              f"so these runs do not show it"
              + (f" (at their run-to-run sd and a mean on the lab's value about {need:.0f} "
                 f"replicates in all would, more while it is off; --confirm-until shown)"
                 if math.isfinite(need) else ""))
    else:
        s += f"the {test} angle is NOT reproduced within {tol:g} deg"
    # the lab's own uncertainty is not the model's to shrink: say how the difference stands
    # against it separately
    one = int(last.get("lab_piles", 0)) == 1 and last["lab_u_compared"] > lab.u
    s += (f". Against the lab's own uncertainty (+- {last.get('lab_u_compared', lab.u):.2f} deg"
          + (f": its {lab.n} photos show one pile, so the run-to-run sd of the replicates is "
             f"added to their +- {lab.u:.2f} for the pile-to-pile scatter" if one else "")
          + f") the difference "
          f"{last['difference']:+.2f} deg (95 % CI {last['difference_ci95_low']:+.2f} to "
          f"{last['difference_ci95_high']:+.2f}) is "
          + ("consistent with zero" if last.get("consistent_with_lab", True) else
             "NOT consistent with zero"))
    return s


def space_filling_step(ctx, step, idx, params, estimates):
    """The quick stacking step (see the module docstring); writes its tables into
    ``ctx.tables`` and fills ``estimates`` and ``params`` for the three factors."""
    from pipelines.calibrate.result import ParamEstimate
    from pipelines.identifiability import analyze_identifiability

    test, lab_obs, cond = step["test"], step["observable"], dict(step.get("conditions", {}))
    # the simulated value compared with the lab's (the same estimator: a lab's mean over its
    # photos <-> the mean over a simulated pile's views)
    obs = step.get("sim_observable", lab_obs)
    factors = list(step["factors"])
    k = len(factors)
    bounds = ctx.campaign.bounds()
    box = {f: tuple(step.get("box", {}).get(f, bounds[f])) for f in factors}
    codings = [doe.Factor.from_bounds(f, *box[f]) for f in factors]
    n_pts = int(step.get("points", 8))
    tol = float(step.get("tolerance_deg", 0.5))
    seed0 = ctx.seed
    lhs = qmc.LatinHypercube(d=k, seed=seed0, optimization="random-cd").random(n_pts)
    Z = np.vstack([2.0 * lhs - 1.0, np.zeros(k)])
    seeds = [seed0] * len(Z) + [seed0 + 1]       # the centre again on a second seed
    Z = np.vstack([Z, np.zeros(k)])

    def specs_for(Zs, ss):
        return [RunSpec(test, cond, {**params, **{c.name: float(c.to_actual(z[j]))
                                                  for j, c in enumerate(codings)}},
                        int(s), ctx.options) for z, s in zip(Zs, ss)]

    from pipelines.calibrate._runs import _run, _value
    res = _run(ctx, specs_for(Z, seeds), f"{idx} {step['name']} design")
    observables = list(FLANKS) + list(SIM_ONLY)

    def table(Zs, ss, rs, kind):
        rows = []
        for z, s, r in zip(Zs, ss, rs):
            row = {"kind": kind, "seed": int(s)}
            for j, c in enumerate(codings):
                row[c.name] = float(c.to_actual(z[j]))
                row[c.name + "_coded"] = float(z[j])
            for o in observables:
                row[o] = _value(r, o)
            rows.append(row)
        return pd.DataFrame(rows)
    design = table(Z, seeds, res, "design")
    if obs != lab_obs and lab_obs in design and not np.isfinite(design[obs]).any() \
            and np.isfinite(design[lab_obs]).any():
        # a simulator without the views' mean (the analytic stand-in): its own angle
        obs = lab_obs
    ctx.tables[f"{idx}_{step['name']}_design"] = design

    # the pile's flanks share one expectation: fit the mean angle; the lab's flank scatter is
    # in its uncertainty (u of a mean of the photos' flanks)
    lab = ctx.lab.find(test, lab_obs, cond)
    lab_vals = {obs: lab}
    targets = [obs]
    # beyond the photo: a lab that also timed the funnel (a video) or reports the heap's
    # height-to-width ratio gives more equations (lab summary rows pile/funnel_empty_s, ...)
    for o in ("funnel_empty_s", "height_ratio"):
        v = ctx.lab.find(test, o, cond, required=False)
        if v is not None:
            lab_vals[o] = v
            targets.append(o)
    centre = design[(design[[c.name + "_coded" for c in codings]].abs().sum(axis=1) == 0)]
    def seed_scatter(o):
        cv = centre[o].to_numpy(float)
        cv = cv[np.isfinite(cv)]
        return float(abs(cv[0] - cv[1]) / math.sqrt(2)) if len(cv) >= 2 else 0.0
    s_seeds = {o: seed_scatter(o) for o in targets}
    s_seed = s_seeds[obs]
    start = np.array([c.to_coded(ctx.campaign.start()[c.name]) for c in codings])
    start = np.clip(start, -1, 1)

    def solve(d):
        ok = d[np.isfinite(d[obs])]
        Zd = ok[[c.name + "_coded" for c in codings]].to_numpy(float)
        fits = {o: _surface(Zd, ok[o].to_numpy(float)) for o in targets}
        sig2 = {o: lab_vals[o].u ** 2 + s_seeds[o] ** 2 + float(fits[o][0].mse_resid)
                for o in targets}

        def chi2(z):
            z = np.atleast_2d(z)
            return sum((_predict(fits[o], z) - lab_vals[o].mean) ** 2 / sig2[o] for o in targets)

        def obj(z):
            return float(chi2(z)[0] + 0.01 * np.sum((z - start) ** 2))
        x0s = np.vstack([start, np.zeros(k), qmc.Sobol(k, seed=seed0).random(8) * 2 - 1])
        best = min((minimize(obj, x0, method="L-BFGS-B", bounds=[(-1, 1)] * k) for x0 in x0s),
                   key=lambda r: r.fun)
        return fits, sig2, chi2, np.clip(best.x, -1, 1)

    fits, sig2, chi2, zopt = solve(design)
    okd = design[np.isfinite(design[obs])]
    lin_fit = _linear_surface(okd[[c.name + "_coded" for c in codings]].to_numpy(float),
                              okd[obs].to_numpy(float))
    conf, rounds_df, bias, zopt = _confirm_replicates(
        ctx, step, idx, fits, targets, lab_vals, obs, zopt, codings, specs_for, table, seed0,
        lin_fit)
    ctx.tables[f"{idx}_{step['name']}_design"] = design
    ctx.tables[f"{idx}_{step['name']}_confirm_runs"] = conf
    ctx.tables[f"{idx}_{step['name']}_confirm_rounds"] = rounds_df
    if any(bias.values()):
        # the replicates' level at the calibrated set replaces the design seed's: every
        # target's surface shifted by its measured offset there (the surfaces keep their
        # slopes, the replicates give the level), for the intervals below
        def chi2(z, _f=fits, _s=sig2, _b=bias):
            z = np.atleast_2d(z)
            return sum((_predict(_f[o], z) + _b[o] - lab_vals[o].mean) ** 2 / _s[o]
                       for o in targets)

    # fit table: coefficients per observable (all observables, for the sensitivities)
    ok = design[np.isfinite(design[obs])]
    Zd = ok[[c.name + "_coded" for c in codings]].to_numpy(float)
    fit_rows = []
    squares = {}
    for o in observables:
        y = ok[o].to_numpy(float)
        if np.isfinite(y).sum() < k + 2:
            continue
        m = np.isfinite(y)
        res_o, X = _surface(Zd[m], y[m])
        squares[o] = len(res_o.params) > k + 1
        names = ["const"] + [c.name for c in codings] + (
            [c.name + "^2" for c in codings] if squares[o] else [])
        fit_rows.append({"observable": o, "r2": float(res_o.rsquared),
                         "residual_std": float(math.sqrt(res_o.mse_resid)), "n": int(m.sum()),
                         **{f"coef_{nm}": float(v) for nm, v in zip(names, res_o.params)},
                         **{f"p_{nm}": float(v) for nm, v in zip(names, res_o.pvalues)}})
    ctx.tables[f"{idx}_{step['name']}_fit"] = pd.DataFrame(fit_rows)
    an = _anova(Zd, ok[obs].to_numpy(float) if obs in ok else None, [c.name for c in codings],
                squares.get(obs))
    if an is not None:
        ctx.tables[f"{idx}_{step['name']}_anova"] = an

    # identifiability from the design itself (Brun et al. 2001 via pipelines.identifiability)
    have = [o for o in observables if ok[o].notna().sum() >= k + 2 and ok[o].std() > 0]
    # each observable's noise: its seed-to-seed scatter at the centre (the pair of seeds),
    # floored at 5 % of its spread over the design (one pair is a crude estimate)
    noise = {}
    for o in have:
        cvo = centre[o].to_numpy(float)
        cvo = cvo[np.isfinite(cvo)]
        sc = float(abs(cvo[0] - cvo[1]) / math.sqrt(2)) if len(cvo) >= 2 else 0.0
        noise[o] = max(sc, 0.05 * float(ok[o].std()), 1e-9)
    try:
        ident = analyze_identifiability(ok[factors + have], factors, have, bounds=box,
                                        noise=noise)
        sens = ident.sensitivity.copy()
        sens.insert(0, "observable", sens.index)
        sens["in_lab_media"] = [o in FLANKS + ("angle_views_mean_deg",) for o in sens.index]
        sens["noise"] = [noise[o] for o in sens.index]
        ctx.tables[f"{idx}_{step['name']}_sensitivity"] = sens.reset_index(drop=True)
        ident_lab = analyze_identifiability(ok[factors + [obs]], factors, [obs], bounds=box,
                                            noise={obs: max(s_seed, 1e-9)})
        for w in ident_lab.warnings:
            ctx.warnings.append(f"step {step['name']} (identifiability): {w}")
    except (ValueError, np.linalg.LinAlgError) as exc:   # a degenerate design: say so
        ctx.warnings.append(f"step {step['name']}: identifiability not computed ({exc})")

    # intervals: profile likelihood of chi2 at the 95 % level, one parameter at a time
    rows = []
    for j, c in enumerate(codings):
        zlo, zhi, _ = _profile_interval(chi2, j, k, zopt, CHI2_95_1DOF)
        lo_, hi_ = float(c.to_actual(zlo)), float(c.to_actual(zhi))
        width = box[c.name][1] - box[c.name][0]
        pinned = (hi_ - lo_) < 0.5 * width and not ctx.ident.get(c.name, False)
        val = float(c.to_actual(zopt[j]))
        params[c.name] = val
        estimates[c.name] = ParamEstimate(val, (hi_ - lo_) / (2 * 1.96), pinned, (lo_, hi_),
                                          f"sequential:{step['name']}")
        rows.append({"factor": c.name, "coded": float(zopt[j]), "actual": val, "low95": lo_,
                     "high95": hi_, "box_low": box[c.name][0], "box_high": box[c.name][1],
                     "pinned_by_data": pinned})
    ctx.tables[f"{idx}_{step['name']}_optimum"] = pd.DataFrame(rows)
    unpinned = [r["factor"] for r in rows if not r["pinned_by_data"]]
    pinned = [r["factor"] for r in rows if r["pinned_by_data"]]
    if unpinned:
        ctx.warnings.append(
            f"step {step['name']}: "
            + (f"the {test} angle (one number; the two flanks of an axially symmetric pile "
               f"measure the same angle)" if len(targets) == 1 else
               f"the {test} observables {', '.join(targets)}")
            + f" do{'es' if len(targets) == 1 else ''} not pin down {', '.join(unpinned)}"
            + (f"; it pins {', '.join(pinned)}" if pinned else "")
            + ": every set in the 95 % region (intervals in "
            f"{idx}_{step['name']}_optimum.csv) reproduces the lab within its uncertainty")
    last = rounds_df[rounds_df["calibrated_set"]].iloc[0]
    # the calibrated set's value: the pooled level of every round's replicates there
    summary = [{"step": step["name"], "test": test, "observable": obs,
                "condition": format_condition(cond),
                "seeds": (f"{int(last['pooled_n'])} replicate seeds in "
                          f"{int(last['pooled_rounds'])} round(s), pooled at the calibrated set"),
                "sim_mean": float(last["pooled_mean"]), "sim_std": float(last["sim_std"]),
                "n_sim": int(last["pooled_n"]), "sim_ci95_low": float(last["pooled_ci95_low"]),
                "sim_ci95_high": float(last["pooled_ci95_high"]),
                "last_round_mean": float(last["sim_mean"]),
                "last_round_n": int(last["n_sim"]),
                "lab_mean": lab.mean, "lab_u": lab.u, "difference": float(last["difference"]),
                "difference_ci95_low": float(last["difference_ci95_low"]),
                "difference_ci95_high": float(last["difference_ci95_high"]),
                "tolerance": tol, "within_tolerance": bool(last["within_tolerance"]),
                "shown_within_tolerance": bool(last["shown_within_tolerance"]),
                "consistent_with_lab": bool(last["consistent_with_lab"]),
                "rel_error_pct": 100 * abs(float(last["pooled_mean"]) - lab.mean) / abs(lab.mean)}]
    df = pd.DataFrame(summary)
    ctx.tables[f"{idx}_{step['name']}_confirm"] = df
    ctx.confirmation.extend(df.to_dict("records"))
    ctx.warnings.append(_confirm_sentence(step["name"], test, obs, last, lab, tol,
                                          len(rounds_df)))
    return conf
