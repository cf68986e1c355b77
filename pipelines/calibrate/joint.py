"""A joint calibrator: all six parameters fitted at once to every lab measurement.

Sequential surrogate-based optimisation (Jones, Schonlau and Welch 1998, "Efficient global
optimization of expensive black-box functions", J. Global Optim. 13, 455; Forrester, Sobester
and Keane, *Engineering Design via Surrogate Modelling*, 2008, ch. 2-3), with quadratic
response surfaces as the surrogates:

1. Each virtual test family (``[tests.*]`` of the campaign file: slope, bounce on steel,
   bounce on stalks, pile, throw) gets a space-filling design (Latin hypercube
   optimised for centred discrepancy, ``scipy.stats.qmc``) over only the parameters that test can feel, with the lab's
   conditions (release height, rpm) as extra surrogate inputs, cycled over the lab's levels.
2. A full quadratic in those inputs is fitted per observable by weighted least squares
   (statsmodels WLS), the weights a Gaussian kernel around the current optimum so the
   surrogate is most accurate where it matters (moving least squares).
3. The six parameters minimise ``sum_j ((s_j(theta) - y_j) / sigma_j)^2`` over every lab mean
   ``y_j``, with ``sigma_j^2 = u_lab^2 + var(s_j)`` (lab uncertainty and surrogate prediction
   variance), plus a weak Gaussian prior on each parameter (centre: the campaign's start,
   sd: ``prior_width`` of its bounds width) that keeps directions the data cannot see
   finite (scipy ``least_squares`` with bounds, multi-start).
4. Refinement: each round adds points near the current optimum (shrinking radius); the last
   round runs every lab condition at the optimum, which is also the confirmation run.

Uncertainty: the Laplace (Gauss-Newton) covariance ``(J^T J)^-1`` of the standardised
residuals at the optimum (Bates and Watts, *Nonlinear Regression Analysis*, 1988, sec. 2.3;
Gelman et al., *Bayesian Data Analysis*, 3rd ed., sec. 4.1). A parameter is
``pinned_by_data`` when its posterior sd is below 10 % of its bounds width (the prior's sd
is ``prior_width`` = 50 % by default, so the data must shrink it five-fold).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import statsmodels.api as sm
from scipy.optimize import least_squares
from scipy.stats import qmc

from kgvision.errors import UserError
from pipelines.campaign.lab import LabSummary, format_condition
from pipelines.campaign.spec import RunSpec

from .result import CalibrationResult, ParamEstimate

PINNED_FRACTION = 0.10


@dataclass
class Family:
    """One virtual test with its categorical conditions, active parameters, lab targets."""

    name: str
    test: str
    conditions: dict
    params: list
    cond_inputs: list                  # numeric condition keys that vary across the targets
    cond_levels: list                  # the lab's distinct condition tuples
    targets: list                      # LabValue
    observables: list
    X: list = field(default_factory=list)       # raw inputs (params..., conds...)
    Y: list = field(default_factory=list)       # dict observable -> value
    seeds: list = field(default_factory=list)
    # bounce families whose runs replay the lab's measured release tilts: {condition level:
    # the lab's tilts there} (pipelines.calibrate.surrogate makes the tilt a surrogate input)
    tilts: dict = field(default_factory=dict)


def _families(camp, lab: LabSummary) -> list[Family]:
    fams = []
    used = set()
    for name, t in camp.tests.items():
        test = t.get("test", name)
        cond = dict(t.get("conditions", {}))
        params = list(t["parameters"])
        targets = [v for v in lab.values if v.test == test and all(
            str(v.conditions.get(k)) == str(c) for k, c in cond.items())]
        if not targets:
            continue
        used.update(id(v) for v in targets)
        extra = sorted({k for v in targets for k in v.conditions if k not in cond})
        for v in targets:
            miss = [k for k in extra if k not in v.conditions]
            if miss:
                raise UserError(f"{lab.source}: {test} [{format_condition(v.conditions)}] lacks "
                                f"condition(s) {', '.join(miss)} that other {name} rows have")
        levels = sorted({tuple(float(v.conditions[k]) for k in extra) for v in targets})
        varying = [k for i, k in enumerate(extra) if len({lv[i] for lv in levels}) > 1]
        levels = sorted({tuple(float(v.conditions[k]) for k in varying) for v in targets})
        const = {k: targets[0].conditions[k] for k in extra if k not in varying}
        fams.append(Family(name, test, {**cond, **const}, params, varying, levels, targets,
                           sorted({v.observable for v in targets})))
    return fams


def _terms(d: int):
    """Exponent tuples of the full quadratic in d inputs (intercept, linear, cross, squares)."""
    out = [tuple([0] * d)]
    for i in range(d):
        e = [0] * d
        e[i] = 1
        out.append(tuple(e))
    for i, j in itertools.combinations(range(d), 2):
        e = [0] * d
        e[i] = e[j] = 1
        out.append(tuple(e))
    for i in range(d):
        e = [0] * d
        e[i] = 2
        out.append(tuple(e))
    return out


def _basis(Z: np.ndarray, terms) -> np.ndarray:
    Z = np.atleast_2d(Z)
    return np.column_stack([np.prod(Z ** np.asarray(t, dtype=float), axis=1) for t in terms])


class _Surrogate:
    """Quadratic in normalised inputs, WLS fit; predicts mean and its variance."""

    def __init__(self, Z, y, w, terms):
        self.terms = terms
        X = _basis(Z, terms)
        ok = np.isfinite(y)
        self.res = sm.WLS(y[ok], X[ok], weights=w[ok]).fit()
        self.beta = np.asarray(self.res.params)
        dof = self.res.df_resid
        self.cov = np.asarray(self.res.cov_params()) if dof > 0 else np.zeros((len(terms),) * 2)

    def predict(self, Z):
        return _basis(Z, self.terms) @ self.beta

    def var(self, Z):
        B = _basis(Z, self.terms)
        return np.einsum("ij,jk,ik->i", B, self.cov, B)


def calibrate_joint(lab, runner, campaign, options: dict | None = None) -> CalibrationResult:
    """Fit the six parameters jointly to every lab value that a ``[tests.*]`` family covers."""
    lab = LabSummary.coerce(lab)
    opts = dict(options or {})
    cfg = campaign.joint
    names = list(campaign.parameters)
    bounds = campaign.bounds()
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])
    span = hi - lo
    start = (np.array([campaign.start()[n] for n in names]) - lo) / span
    prior_sd = float(cfg.get("prior_width", 0.5))
    rounds = int(cfg.get("refine_rounds", 3))
    per_round = int(cfg.get("refine_points", 1))
    bandwidth = float(cfg.get("local_bandwidth", 0.6))
    base_seed = campaign.seed + 5000        # other seeds than the sequential campaign's
    fams = _families(campaign, lab)
    if not fams:
        raise UserError(f"{lab.source}: no lab value matches a [tests.*] entry of "
                        f"{campaign.source}")
    keys: set = set()
    warnings: list[str] = []

    def cond_scale(f: Family):
        lv = np.array(f.cond_levels, dtype=float).reshape(len(f.cond_levels), -1)
        return lv.min(axis=0), np.where(np.ptp(lv, axis=0) > 0, np.ptp(lv, axis=0), 1.0)

    def normalise(f: Family, X):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        pidx = [names.index(p) for p in f.params]
        Zp = (X[:, :len(pidx)] - lo[pidx]) / span[pidx]
        if f.cond_inputs:
            c0, cs = cond_scale(f)
            return np.hstack([Zp, (X[:, len(pidx):] - c0) / cs])
        return Zp

    def run_points(f: Family, P, conds, tag):
        specs = []
        for p, c in zip(P, conds):
            params = dict(zip(names, (lo + span * p).tolist()))
            cd = {**f.conditions, **dict(zip(f.cond_inputs, c))}
            seed = base_seed + len(f.seeds) + len(specs)
            specs.append(RunSpec(f.test, cd, params, seed, opts))
        res = runner.run(specs, desc=f"joint {f.name} {tag}")
        keys.update(runner.sim.key(s) for s in specs)
        pidx = [names.index(q) for q in f.params]
        for s, r, p, c in zip(specs, res, P, conds):
            f.X.append(list((lo + span * p)[pidx]) + list(c))
            ok = r.get("_status", "ok") == "ok"
            f.Y.append({o: float(r.get(o, math.nan)) if ok else math.nan for o in f.observables})
            f.seeds.append(s.seed)

    # 1. space-filling start per family (LHS in the family's own parameters)
    for k, f in enumerate(fams):
        d = len(f.params) + len(f.cond_inputs)
        n0 = cfg.get("initial_points", "auto")
        n0 = len(_terms(d)) + int(cfg.get("initial_extra", 2)) if n0 == "auto" else int(n0)
        U = qmc.LatinHypercube(len(f.params), optimization="random-cd",
                               seed=base_seed + k).random(n0)
        P = np.tile(start, (n0, 1))
        P[:, [names.index(q) for q in f.params]] = U
        conds = [f.cond_levels[i % len(f.cond_levels)] for i in range(n0)]
        run_points(f, P, conds, "design")
    for f in fams:      # an observable the simulator does not return (an analytic stand-in),
        # or returns for too few runs for its quadratic (a second bounce most drops lack)
        need = len(_terms(len(f.params) + len(f.cond_inputs))) + 1
        gone = [o for o in f.observables if np.isfinite([y[o] for y in f.Y]).sum() < need]
        if gone and len(gone) < len(f.observables):
            warnings.append(f"joint: too few {f.name} runs returned {', '.join(gone)} (fewer "
                            f"than {need}); the lab's values of it are left out")
            f.observables = [o for o in f.observables if o not in gone]
            f.targets = [v for v in f.targets if v.observable in f.observables]

    def fit(theta_n):
        """Surrogates per family and observable, weighted around theta (normalised)."""
        sur = {}
        for f in fams:
            Z = normalise(f, np.array(f.X))
            pidx = [names.index(q) for q in f.params]
            dz = Z[:, :len(pidx)] - theta_n[pidx]
            w = np.exp(-0.5 * np.sum(dz ** 2, axis=1) / bandwidth ** 2) if math.isfinite(
                bandwidth) else np.ones(len(Z))
            terms = _terms(Z.shape[1])
            for o in f.observables:
                y = np.array([yy[o] for yy in f.Y])
                if np.isfinite(y).sum() <= len(terms):
                    raise UserError(f"joint calibrator: too few finished {f.name} runs "
                                    f"({np.isfinite(y).sum()}) for a quadratic in {Z.shape[1]} "
                                    "inputs; raise [joint] initial_points")
                sur[(f.name, o)] = _Surrogate(Z, y, w, terms)
        return sur

    def residual_fn(sur, theta_fix):
        rows, groups = [], []
        for f in fams:
            pidx = [names.index(q) for q in f.params]
            for o in f.observables:
                tg = [v for v in f.targets if v.observable == o]
                C = np.array([[float(v.conditions[k]) for k in f.cond_inputs] for v in tg])
                C = C.reshape(len(tg), len(f.cond_inputs))
                if f.cond_inputs:
                    c0, cs = cond_scale(f)
                    C = (C - c0) / cs
                ys = np.array([v.mean for v in tg])
                s_ = sur[(f.name, o)]
                # sigma fixed at theta_fix (the prediction variance is not differentiated)
                Z = np.hstack([np.tile(theta_fix[pidx], (len(tg), 1)), C])
                sig = np.maximum(np.sqrt(np.array([v.u ** 2 for v in tg]) + s_.var(Z)), 1e-12)
                groups.append((pidx, C, ys, sig, s_))
                rows.extend((f, pidx, v, [float(v.conditions[k]) for k in f.cond_inputs])
                            for v in tg)

        def fun(theta):
            parts = []
            for pidx, C, ys, sig, s_ in groups:
                Z = np.hstack([np.tile(theta[pidx], (len(ys), 1)), C])
                parts.append((s_.predict(Z) - ys) / sig)
            parts.append((theta - start) / prior_sd)
            return np.concatenate(parts)
        return fun, rows

    def optimise(theta0, n_random=0):
        theta = theta0.copy()
        for _ in range(3):      # re-fix sigma and the kernel at the new optimum
            sur = fit(theta)
            fun, rows = residual_fn(sur, theta)
            starts = [theta, start] + list(qmc.LatinHypercube(len(names), seed=base_seed)
                                           .random(n_random) if n_random else [])
            best = min((least_squares(fun, s, bounds=(0.0, 1.0), method="trf")
                        for s in starts), key=lambda r: r.cost)
            moved = np.max(np.abs(best.x - theta))
            theta = best.x
            if moved < 1e-3:
                break
        return theta, best, sur, rows

    theta, best, sur, rows = optimise(start, n_random=6)
    trace = [{"round": 0, "n_simulations": len(keys), "cost": 2 * best.cost,
              **dict(zip(names, lo + span * theta))}]
    rng = np.random.default_rng(base_seed)
    # 2. refinement near the optimum, shrinking radius
    for rd in range(1, rounds + 1):
        radius = 0.2 / 2 ** (rd - 1)
        for k, f in enumerate(fams):
            pidx = [names.index(q) for q in f.params]
            P = np.tile(theta, (per_round, 1))
            P[:, pidx] = np.clip(theta[pidx] + radius * rng.uniform(-1, 1, (per_round, len(pidx))),
                                 0, 1)
            conds = [f.cond_levels[(len(f.X) + i) % len(f.cond_levels)]
                     for i in range(per_round)]
            run_points(f, P, conds, f"refine {rd}")
        theta, best, sur, rows = optimise(theta)
        trace.append({"round": rd, "n_simulations": len(keys), "cost": 2 * best.cost,
                      **dict(zip(names, lo + span * theta))})
    # 3. confirmation: every lab condition at the optimum (also the last refinement points)
    conf_rows = []
    for f in fams:
        n_before = len(f.X)
        run_points(f, np.tile(theta, (len(f.cond_levels), 1)), f.cond_levels, "confirm")
        for X, Y in zip(f.X[n_before:], f.Y[n_before:]):
            c = dict(zip(f.cond_inputs, X[len(f.params):]))
            for v in f.targets:
                if all(math.isclose(float(v.conditions[k]), c[k]) for k in f.cond_inputs):
                    conf_rows.append({
                        "step": "joint", "test": f.test, "observable": v.observable,
                        "condition": format_condition(v.conditions), "sim_mean": Y[v.observable],
                        "n_sim": 1, "lab_mean": v.mean, "lab_u": v.u,
                        "rel_error_pct": 100 * abs(Y[v.observable] - v.mean) / abs(v.mean)})
    theta_c = theta
    theta, best, sur, rows = optimise(theta)
    trace.append({"round": rounds + 1, "n_simulations": len(keys), "cost": 2 * best.cost,
                  **dict(zip(names, lo + span * theta))})
    if np.max(np.abs(theta - theta_c)) > 0.02:
        warnings.append("joint: the optimum moved by more than 2 % of a parameter's range "
                        "after the confirmation runs; add refine_rounds")

    # 4. Laplace covariance of the standardised residuals (prior rows included)
    J = best.jac
    cov_n = np.linalg.pinv(J.T @ J)
    sd = np.sqrt(np.clip(np.diag(cov_n), 0, None)) * span
    val = lo + span * theta
    est = {}
    for i, n in enumerate(names):
        pinned = bool(sd[i] < PINNED_FRACTION * span[i])
        est[n] = ParamEstimate(float(val[i]), float(sd[i]), pinned,
                               (float(max(lo[i], val[i] - 1.96 * sd[i])),
                                float(min(hi[i], val[i] + 1.96 * sd[i]))), "joint")
    corr = cov_n / np.outer(np.sqrt(np.diag(cov_n)), np.sqrt(np.diag(cov_n)))
    unpinned = [n for n in names if not est[n].pinned_by_data]
    if unpinned:
        warnings.append("joint: the lab data do not pin down " + ", ".join(unpinned)
                        + " (posterior sd above 10 % of the bounds width); their values are "
                        "one of many that reproduce the measurements")
    for i, j in itertools.combinations(range(len(names)), 2):
        if abs(corr[i, j]) > 0.9:
            warnings.append(f"joint: {names[i]} and {names[j]} are correlated "
                            f"({corr[i, j]:+.2f}): the data constrain a combination of them")
    fit_rows = []
    for f, pidx, v, c in rows:
        z = normalise(f, [list(val[pidx]) + c])
        s = sur[(f.name, v.observable)]
        fit_rows.append({"family": f.name, "test": f.test, "observable": v.observable,
                         "condition": format_condition(v.conditions), "lab_mean": v.mean,
                         "lab_u": v.u, "surrogate": float(s.predict(z)[0]),
                         "surrogate_sd": math.sqrt(max(float(s.var(z)[0]), 0.0)),
                         "r2": float(s.res.rsquared), "n_runs": len(f.X)})
    runs = []
    for f in fams:
        for X, Y, sd_ in zip(f.X, f.Y, f.seeds):
            runs.append({"family": f.name, "seed": sd_,
                         **dict(zip(f.params + f.cond_inputs, X)), **Y})
    tables = {"joint_runs": pd.DataFrame(runs), "joint_fit": pd.DataFrame(fit_rows),
              "joint_trace": pd.DataFrame(trace),
              "joint_correlation": pd.DataFrame(corr, index=names, columns=names)
              .reset_index(names="parameter"),
              "joint_confirm": pd.DataFrame(conf_rows)}
    return CalibrationResult("joint", est, len(keys), tables, warnings, conf_rows)
