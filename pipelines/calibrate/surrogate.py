"""Joint calibration of all six parameters with Gaussian-process surrogates (``--calibrators
gp``, the packaged campaign ``joint``), fitted as runs arrive.

1. **Design.** Each virtual test family (``[tests.*]`` of the campaign: slope, bounce on
   steel, bounce on stalks, pile, throw) starts from a Latin hypercube over only the
   parameters that test feels (``pipelines.calibrate.joint._families``), with the lab's
   conditions (release height, rpm) as extra inputs cycled over the lab's levels.
2. **Surrogates.** One Gaussian process per family and observable (:class:`GP`): a linear
   mean (universal kriging) plus a squared-exponential kernel with one length scale per input
   (automatic relevance determination) and a nugget for the run-to-run scatter, its
   hyperparameters by maximum marginal likelihood (Rasmussen and Williams, *Gaussian
   Processes for Machine Learning*, 2006, eq. 2.30 and sec. 2.7 for the explicit basis).
3. **Posterior.** ``log p(theta | lab) = -1/2 sum_j (m_j(theta) - y_j)^2 / s_j^2(theta) -
   sum_j log s_j(theta)`` over every lab mean ``y_j`` of a family, ``s_j^2 = u_j^2 +
   v_j(theta)`` (the lab mean's uncertainty and the surrogate's latent variance: Kennedy and
   O'Hagan 2001, J. R. Stat. Soc. B 63:425, without a discrepancy term), a uniform prior on
   the campaign's box; sampled by the affine-invariant ensemble sampler (Goodman and Weare
   2010; ``emcee``, Foreman-Mackey et al. 2013, PASP 125:306), seeded from the campaign's seed.
4. **Sequential design.** Each round adds, per family, the posterior sample where the
   surrogate's variance relative to the lab's (``sum_j v_j(theta) / u_j^2``) is largest: the
   point where a run shrinks the posterior most (the maximum-variance acquisition of
   Jarvenpaa et al. 2019, Bayesian Analysis 14:595, on the surrogate's share of the
   likelihood's variance). A family whose surrogate variance is below ``stop_ratio`` of the
   lab's everywhere on the posterior gets no new run; the campaign stops there or at
   ``max_simulations``.
5. **Result.** Posterior mean, sd, the 2.5 / 97.5 % quantiles as the 95 % interval, the
   correlation matrix (``gp_correlation.csv``); a parameter is pinned when its posterior sd
   is at most ``pinned_sd`` (0.03 by default: the 95 % interval is then about +-0.06);
   the runs at the posterior mean at every lab condition are the confirmation.

The campaign's ``[gp]`` table: ``initial_points`` ("auto": 2 d + 2 per family of d inputs),
``rounds``, ``points_per_round``, ``max_simulations``, ``walkers``, ``steps``, ``burn``,
``stop_ratio``, ``pinned_sd``, ``stage_sd``; a ``[tests.NAME]`` family may map a lab
observable to the simulated one it is compared with (``sim_observables``), set its own
``initial_points`` and ``points_per_round`` (0: its design and the confirmation only), and a
``stage`` (default 1): a family of a later stage is designed after the earlier ones have run,
over their posterior's mean +- ``stage_sd`` (4) sd per parameter (``gp_design_stages.csv``),
so an expensive bench does not spend its design on what the cheap ones already pin; and
``fixed`` parameters ({name: value}) its runs take whatever the estimate (the rolling onset's
static friction, at which the stalk rolls instead of sliding).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import least_squares, minimize
from scipy.stats import qmc

from kgvision.errors import UserError
from pipelines.campaign.lab import LabSummary, format_condition
from pipelines.campaign.spec import RunSpec

from pipelines.campaign.plan import trial_correlation, trial_scatter

from .joint import _families
from .result import CalibrationResult, ParamEstimate

SEED_OFFSET = 7000          # run seeds: campaign seed + 7000 + i
# a lab summary's values that restate another (e = sqrt(H1/H0), e2 = sqrt(H2/H1), mu =
# tan(angle), the pile's flanks are repeats of its mean angle) or set the condition (H0, the
# release tilt: replayed, pipelines.lab_bench): counting them beside the
# one they restate would count the same data twice; a [tests.NAME] family's ``observables``
# list overrides this
RESTATED = ("e", "mu", "H0_mm", "angle_left_deg", "angle_right_deg", "release_tilt_deg", "e2")
# one standard uncertainty of a measured release tilt (deg): the rms difference between the
# tilt kgvision reads from a drop's fall (pipelines.lab_bench.release_tilts) and the DEM's own
# tilt over the 26 drops of a quick DEM-made lab (kg synth --from-dem --quick, seed 16816):
# 0.47 deg. Near a level impact the rebound changes by ~10 mm per degree, so a replayed tilt
# that is off by this much is a per-drop error the surrogate's tilt slope turns into variance
TILT_SD_DEG = 0.5
TILT_INPUT = "release_tilt_deg"


class GP:
    """Gaussian process regression with a linear mean, ARD squared-exponential kernel and a
    nugget, fitted by maximum marginal likelihood (inputs in [0, 1], outputs standardised).

    ``predict(Z)`` returns the mean and the variance of the latent function (without the
    nugget: the variance of the model's expected value, not of one more run)."""

    def __init__(self, Z, y, start=None):
        Z = np.atleast_2d(np.asarray(Z, float))
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        if ok.sum() < Z.shape[1] + 2:
            raise ValueError(f"a GP in {Z.shape[1]} inputs needs at least {Z.shape[1] + 2} "
                             f"finished runs, has {int(ok.sum())}")
        self.Z, y = Z[ok], y[ok]
        self.mu, self.sc = float(y.mean()), float(y.std()) or 1.0
        self.y = (y - self.mu) / self.sc
        d = Z.shape[1]
        best = None
        # deterministic starts: length scales 0.3 and 1 with nuggets 1e-2 and 1e-4, or the
        # previous round's hyperparameters (``start``: a refit after one more run)
        x0s = [np.r_[np.full(d, np.log(ell)), 0.0, np.log(nug)]
               for ell, nug in ((0.3, 1e-2), (1.0, 1e-4))]
        if start is not None and len(start) == d + 2:
            x0s = [np.asarray(start, float), x0s[0]]
        bnds = ([(np.log(0.05), np.log(20.0))] * d
                + [(np.log(1e-3), np.log(1e2)), (np.log(1e-8), np.log(1.0))])
        for x0 in x0s:
            r = minimize(self._nll, x0, method="L-BFGS-B", bounds=bnds)
            if best is None or r.fun < best.fun:
                best = r
        self.theta = best.x
        self._factor(self.theta)

    def _k(self, A, B, theta):
        d = A.shape[1]
        ell, s2 = np.exp(theta[:d]), np.exp(theta[d])
        D = (A[:, None, :] - B[None, :, :]) / ell
        return s2 * np.exp(-0.5 * np.sum(D * D, axis=2))

    @staticmethod
    def _H(Z):
        return np.hstack([np.ones((len(Z), 1)), Z])

    def _nll(self, theta):
        """Negative log marginal likelihood with the linear mean's coefficients integrated
        out under a flat prior (Rasmussen and Williams 2006, eq. 2.43)."""
        n = len(self.y)
        K = self._k(self.Z, self.Z, theta) + (np.exp(theta[-1]) + 1e-10) * np.eye(n)
        try:
            cf = cho_factor(K, lower=True)
        except np.linalg.LinAlgError:
            return 1e10
        H = self._H(self.Z)
        Ki_y, Ki_H = cho_solve(cf, self.y), cho_solve(cf, H)
        A = H.T @ Ki_H
        try:
            ca = cho_factor(A, lower=True)
        except np.linalg.LinAlgError:
            return 1e10
        b = H.T @ Ki_y
        quad = self.y @ Ki_y - b @ cho_solve(ca, b)
        logdet = 2 * np.sum(np.log(np.diag(cf[0]))) + 2 * np.sum(np.log(np.diag(ca[0])))
        return float(0.5 * quad + 0.5 * logdet + 0.5 * (n - H.shape[1]) * np.log(2 * np.pi))

    def _factor(self, theta):
        n = len(self.y)
        self.nugget = float(np.exp(theta[-1]))
        K = self._k(self.Z, self.Z, theta) + (self.nugget + 1e-10) * np.eye(n)
        self.cf = cho_factor(K, lower=True)
        H = self._H(self.Z)
        self.Ki_H = cho_solve(self.cf, H)
        self.A = H.T @ self.Ki_H
        self.ca = cho_factor(self.A, lower=True)
        self.beta = cho_solve(self.ca, H.T @ cho_solve(self.cf, self.y))
        self.alpha = cho_solve(self.cf, self.y - H @ self.beta)

    def predict(self, Zs):
        Zs = np.atleast_2d(np.asarray(Zs, float))
        Ks = self._k(Zs, self.Z, self.theta)
        Hs = self._H(Zs)
        m = Hs @ self.beta + Ks @ self.alpha
        V = cho_solve(self.cf, Ks.T)
        R = Hs.T - self.Ki_H.T @ Ks.T       # (basis) x (points), eq. 2.42
        var = (np.exp(self.theta[Zs.shape[1]]) - np.sum(Ks * V.T, axis=1)
               + np.sum(R * cho_solve(self.ca, R), axis=0))
        return self.mu + self.sc * m, self.sc ** 2 * np.clip(var, 0.0, None)

    def mean(self, Zs):
        """The predictive mean alone (no variance: a fraction of ``predict``'s cost)."""
        Zs = np.atleast_2d(np.asarray(Zs, float))
        m = self._H(Zs) @ self.beta + self._k(Zs, self.Z, self.theta) @ self.alpha
        return self.mu + self.sc * m

    @property
    def noise_sd(self) -> float:
        return self.sc * math.sqrt(self.nugget)


def calibrate_gp(lab, runner, campaign, options: dict | None = None) -> CalibrationResult:
    """All six parameters at once from every lab value a ``[tests.*]`` family covers (see the
    module docstring)."""
    import emcee
    lab = LabSummary.coerce(lab)
    opts = dict(options or {})
    cfg = dict(campaign.raw.get("gp", {}))
    names = list(campaign.parameters)
    bounds = campaign.bounds()
    lo = np.array([bounds[n][0] for n in names])
    span = np.array([bounds[n][1] for n in names]) - lo
    start = (np.array([campaign.start()[n] for n in names]) - lo) / span
    # per family: {lab observable: simulated one} ([tests.NAME] sim_observables)
    simobs = {n: dict(t.get("sim_observables", {})) for n, t in campaign.tests.items()}
    max_sims = int(cfg.get("max_simulations", 100))
    rounds = int(cfg.get("rounds", 8))
    per_round = int(cfg.get("points_per_round", 1))
    walkers = int(cfg.get("walkers", 32))
    steps, burn = int(cfg.get("steps", 400)), int(cfg.get("burn", 200))
    stop_ratio = float(cfg.get("stop_ratio", 0.1))
    pinned_sd = float(cfg.get("pinned_sd", 0.03))
    seed0 = campaign.seed + SEED_OFFSET
    fams = _families(campaign, lab)
    if not fams:
        raise UserError(f"{lab.source}: no lab value matches a [tests.*] entry of "
                        f"{campaign.source}")
    for f in fams:
        want = campaign.tests.get(f.name, {}).get("observables")
        keep = [o for o in f.observables if (o in want if want else o not in RESTATED)]
        f.observables = keep or f.observables
        f.targets = [v for v in f.targets if v.observable in f.observables]
    keys: set = set()
    n_spec = [0]
    warnings: list[str] = []
    # a bounce family whose runs replay the lab's measured release tilts gets the tilt as a
    # surrogate input: the rebound of a drop is then a function of the parameters and its
    # tilt (deterministic on steel), and a lab mean is predicted as the mean over the lab's
    # own tilts, so the tilt-to-tilt scatter of the lab's drops is no longer noise
    bench = getattr(runner.sim, "fn", runner.sim)
    for f in fams:
        f.tilts = _lab_tilts(f, bench)

    def extra_cols(f):
        return list(f.cond_inputs) + ([TILT_INPUT] if f.tilts else [])

    def cond_scale(f):
        if f.cond_inputs:
            lv = np.asarray(f.cond_levels, float).reshape(len(f.cond_levels), -1)
            c0, cs = lv.min(axis=0), np.where(np.ptp(lv, axis=0) > 0, np.ptp(lv, axis=0), 1.0)
        else:
            c0, cs = np.zeros(0), np.ones(0)
        if f.tilts:
            tt = np.array([t for v in f.tilts.values() for t in v], float)
            c0 = np.r_[c0, tt.min()]
            cs = np.r_[cs, np.ptp(tt) if np.ptp(tt) > 0 else 1.0]
        return c0, cs

    def cond_norm(f, C):
        ne = len(extra_cols(f))
        C = np.asarray(C, float).reshape(len(C), ne)
        if not ne:
            return C
        c0, cs = cond_scale(f)
        return (C - c0) / cs

    def run_points(f, P, conds, tag):
        specs = []
        # a family's ``fixed`` parameters: the values its runs need whatever the estimate (the
        # rolling onset's static friction, high enough that the stalk rolls; the onset does
        # not depend on it while it does: docs/virtual_tests.md, "Rolling onset")
        fixed = {k: float(v) for k, v in fam_cfg[f.name].get("fixed", {}).items()}
        bad = [k for k in fixed if k not in names or k in f.params]
        if bad:
            raise UserError(f"{campaign.source}: [tests.{f.name}] fixed: {', '.join(bad)} is "
                            "not a campaign parameter outside the family's parameters")
        for p, c in zip(P, conds):
            params = dict(zip(names, (lo + span * np.clip(p, 0, 1)).tolist())) | fixed
            cd = {**f.conditions, **dict(zip(f.cond_inputs, c))}
            specs.append(RunSpec(f.test, cd, params, seed0 + n_spec[0], opts))
            n_spec[0] += 1
        res = runner.run(specs, desc=f"gp {f.name} {tag}")
        keys.update(runner.sim.key(s) for s in specs)
        pidx = [names.index(q) for q in f.params]
        for s, r, p, c in zip(specs, res, P, conds):
            # the tilt this run replayed (the bench's choice from the seed)
            tilt = [float(bench.tilt_for(s.conditions, s.seed))] if f.tilts else []
            f.X.append(list(np.clip(p, 0, 1)[pidx]) + list(c) + tilt)
            ok = r.get("_status", "ok") == "ok"
            so = simobs.get(f.name, {})
            f.Y.append({o: float(r.get(so.get(o, o), math.nan)) if ok else math.nan
                        for o in f.observables})
            f.seeds.append(s.seed)
        return res

    # a [tests.NAME] family may set its own initial_points and points_per_round: a bench
    # whose trials scatter (the stalk row, the pile) needs more runs for its surrogate's mean
    # than a deterministic one (the slope), at the same cost in trials
    fam_cfg = {f.name: campaign.tests.get(f.name, {}) for f in fams}

    def n_round(f):
        return int(fam_cfg[f.name].get("points_per_round", per_round))

    # 1. initial designs. A family of a later ``stage`` ([tests.NAME] stage = 2: the pile and
    # the throw, a trial of which costs 10-25 drops) is designed after the earlier stages have
    # run, over the part of the box their posterior leaves (``design_box``): what the cheap
    # benches pin (the slope's stalk-steel static friction, to +-0.006) is then not spread over
    # its whole box in the expensive one's design, where it would be a nuisance input of the
    # surrogate (the pile's angle moves 30 deg per unit of it) that a dozen noisy piles cannot
    # resolve beside the three parameters only the pile sees (the paper calibrates the slope
    # first for the same reason)
    def stage_of(f):
        st = fam_cfg[f.name].get("stage", 1)
        if isinstance(st, bool) or not isinstance(st, int) or st < 1:
            raise UserError(f"{campaign.source}: [tests.{f.name}] stage: expected a positive "
                            f"integer, got {st!r}")
        return st

    def design(k, f, box=None):
        d = len(f.params) + len(f.cond_inputs)
        n0 = fam_cfg[f.name].get("initial_points", cfg.get("initial_points", "auto"))
        n0 = 2 * d + 2 if n0 == "auto" else int(n0)
        U = qmc.LatinHypercube(len(f.params), optimization="random-cd",
                               seed=seed0 + k).random(n0)
        P = np.tile(start, (n0, 1))
        P[:, [names.index(q) for q in f.params]] = scaled(f, U, box)
        run_points(f, P, [f.cond_levels[i % len(f.cond_levels)] for i in range(n0)], "design")

    def scaled(f, U, box):
        if box is None:
            return U
        a = np.array([box[0][names.index(q)] for q in f.params])
        b = np.array([box[1][names.index(q)] for q in f.params])
        return a + (b - a) * U

    def design_more(k, f, box=None):
        """A family whose failed runs (a stalk-row drop that did not rebound) left its first
        observable fewer finished runs than a GP of its inputs needs, plus one, gets more
        space-filling points (after its stage's designs, so the designs' seeds stay put)."""
        need = len(f.params) + len(extra_cols(f)) + 3
        for extra in range(3):
            done = int(np.isfinite([y[f.observables[0]] for y in f.Y]).sum())
            if done >= need:
                break
            n_add = need - done + 2
            U = qmc.LatinHypercube(len(f.params), optimization="random-cd",
                                   seed=seed0 + 50 + 10 * k + extra).random(n_add)
            P = np.tile(start, (n_add, 1))
            P[:, [names.index(q) for q in f.params]] = scaled(f, U, box)
            run_points(f, P, [f.cond_levels[(len(f.X) + i) % len(f.cond_levels)]
                              for i in range(n_add)], "design, more")

    stages = sorted({stage_of(f) for f in fams})
    for k, f in enumerate(fams):
        if stage_of(f) == stages[0]:
            design(k, f)
    for k, f in enumerate(fams):
        if stage_of(f) == stages[0]:
            design_more(k, f)

    # lab targets per family and observable: normalised conditions, means, u^2
    _tcache: dict = {}

    def targets(f, o):
        if (f.name, o) not in _tcache:
            _tcache[(f.name, o)] = _targets(f, o)
        return _tcache[(f.name, o)]

    def _targets(f, o):
        """The lab values of (f, o): the surrogate's input rows (one per lab tilt for a
        tilt family, else one per value), the averaging matrix A (values x rows), the means,
        the part of each value's variance that needs no surrogate, and the number of trials
        over which the surrogate's run-to-run scatter averages (0: the lab's u has it)."""
        tg = [v for v in f.targets if v.observable == o]
        rows, grp, base, n_nug, floor = [], [], [], [], []
        # the surrogate's resolution: 1 % of the observable's spread over the runs, a floor
        # under a lab uncertainty of zero (a noise-free observable would make the likelihood
        # as sharp as the surrogate's interpolation error, and the posterior follow it)
        y = np.array([yy[o] for yy in f.Y], float)
        res = 0.01 * float(np.nanstd(y)) if np.isfinite(y).sum() > 1 else 0.0
        for j, v in enumerate(tg):
            c = [float(v.conditions[k]) for k in f.cond_inputs]
            # a floor under the surrogate's run-to-run scatter: the quick DEM's own, measured
            # by bench/sensitivity_prior.py (a GP fitted to a few single runs can take the
            # scatter for structure, its nugget near zero); only for quick runs
            floor.append(trial_scatter(f.test, o, v.conditions) ** 2 if opts.get("quick")
                         else 0.0)
            if f.tilts:
                tt = f.tilts[tuple(c)]
                rows += [c + [t] for t in tt]
                grp += [j] * len(tt)
                if v.n == len(tt):
                    # the lab's scatter over its drops is their tilts' (replayed); what is
                    # left per drop is the run-to-run scatter at a fixed tilt (the
                    # surrogate's nugget: the stalk row's unmeasured aim) and the tilt's
                    # measurement error
                    base.append(v.u_instr ** 2 + res ** 2)
                    n_nug.append(len(tt))
                else:
                    # measured on some of the drops only (a second bounce the video missed):
                    # which tilts they had is not in the summary, so the mean over all the
                    # lab's tilts is compared with the lab's u, tilt scatter and all
                    base.append(v.u ** 2 + res ** 2)
                    n_nug.append(0)
            else:
                rows.append(c)
                grp.append(j)
                base.append(v.u ** 2 + res ** 2)
                # one pile photographed from several sides: its u lacks the pile-to-pile
                # scatter (pipelines.campaign.lab), the surrogate's nugget supplies it
                n_nug.append(1 if (v.test == "pile" and v.n_piles == 1) else 0)
        grp = np.asarray(grp)
        A = (grp[None, :] == np.arange(len(tg))[:, None]).astype(float)
        A /= A.sum(axis=1, keepdims=True)
        return (tg, cond_norm(f, rows), A, np.array([v.mean for v in tg]),
                np.maximum(np.array(base), 1e-24), np.array(n_nug, float), np.array(floor))

    def lab_var(tg):
        return np.array([v.std ** 2 for v in tg])

    hyper: dict = {}
    dropped: set = set()

    def fit_all():
        _tcache.clear()
        gps = {}
        for f in fams:
            if not f.X:             # a later stage's family, not designed yet
                continue
            X = np.array(f.X, float).reshape(len(f.X), len(f.params) + len(extra_cols(f)))
            Zp = X[:, :len(f.params)]
            Z = np.hstack([Zp, cond_norm(f, X[:, len(f.params):])])
            for o in f.observables:
                y = np.array([yy[o] for yy in f.Y])
                if not np.isfinite(y).any():
                    # the simulator does not return it (e.g. an analytic stand-in): left out
                    if (f.name, o) not in dropped:
                        dropped.add((f.name, o))
                        warnings.append(f"gp: no {f.name} run returned {o}; the lab's {o} "
                                        "is left out")
                    continue
                try:
                    gps[(f.name, o)] = g = GP(Z, y, hyper.get((f.name, o)))
                    hyper[(f.name, o)] = g.theta
                except ValueError as exc:
                    if o == f.observables[0]:
                        raise UserError(f"gp calibrator: {f.name} {o}: {exc}; raise [gp] "
                                        "initial_points") from None
                    # a further observable most runs do not return (a second bounce the
                    # drop did not make): left out while it has too few runs
                    msg = (f"gp: {f.name} {o} left out of the rounds in which fewer than "
                           f"{Z.shape[1] + 2} runs returned it")
                    if msg not in warnings:
                        warnings.append(msg)
        return gps

    def terms(gps, TH):
        """Per (family, observable): for every row of TH (walkers x 6, normalised) the
        surrogate's mean and latent variance of each lab value and the variance ``u2`` the
        value carries besides (walkers x values each)."""
        out = []
        for f in fams:
            pidx = [names.index(q) for q in f.params]
            for o in f.observables:
                if (f.name, o) not in gps:
                    continue
                tg, C, A, ys, base, n_nug, floor = targets(f, o)
                g = gps[(f.name, o)]
                nw, ne = len(TH), len(C)
                P_ = np.repeat(TH[:, pidx], ne, axis=0)
                m, v = g.predict(np.hstack([P_, np.tile(C, (nw, 1))]))
                m, v = m.reshape(nw, ne), v.reshape(nw, ne)
                # the mean over a value's rows; its latent variance as if they were fully
                # correlated (the largest it can be)
                M, V = m @ A.T, (np.sqrt(v) @ A.T) ** 2
                per = np.full((nw, ne), g.noise_sd ** 2)
                tsl = np.zeros((nw, ne))
                if f.tilts:
                    dt = np.zeros(C.shape[1])
                    dt[-1] = TILT_SD_DEG / cond_scale(f)[1][-1]
                    mp = g.mean(np.hstack([P_, np.tile(C + dt, (nw, 1))]))
                    mm = g.mean(np.hstack([P_, np.tile(C - dt, (nw, 1))]))
                    # each lab drop's replayed-tilt error moves all its observables at once
                    # (signed: the cross terms of ``family_blocks``)
                    tsl = 0.5 * (mp - mm).reshape(nw, ne)
                    per = per + tsl ** 2
                per_v = per @ A.T
                if f.tilts:
                    # the lab's own drops say how much scatter the tilts leave: their variance
                    # less the surrogate's over the lab's tilts (Var = Var_tilt + residual);
                    # the larger of that and the surrogate's estimate is used (a surrogate
                    # fitted to single drops can take scatter for structure)
                    dm = m - (m @ A.T) @ (A > 0)
                    k_ = np.maximum((A > 0).sum(axis=1) - 1, 1)
                    v_tilt = (dm ** 2) @ (A > 0).T.astype(float) / k_
                    per_v = np.maximum(per_v, np.maximum(lab_var(tg)[None, :] - v_tilt, 0.0))
                per_v = np.maximum(per_v, floor[None, :])
                q = np.where(n_nug > 0, per_v / np.maximum(n_nug, 1), 0.0)
                U2 = base[None, :] + q
                # what the per-drop part's correlation with another observable's needs
                nug = np.maximum(g.noise_sd ** 2, floor)
                out.append((f, o, tg, M, V, ys, U2,
                            {"q": q, "nug": nug, "tsl": tsl, "A": A, "n_nug": n_nug}))
        return out

    def family_blocks(items):
        """The terms of ``terms`` grouped by family, each as (residuals, variances, S): S is
        None where the family's values are independent, else the covariance (walkers x K x
        K) of its values: two observables of the same lab drops (the same condition and
        number of drops) share their per-drop scatter, the DEM's at a fixed tilt with the
        correlation the quick DEM shows from one drop to the next
        (``pipelines.campaign.plan.trial_correlation``: on the stalk row, where the stalk
        lands moves its H1 and its horizontal speed together) and the replayed tilt's error
        through each observable's slope in the tilt (fully correlated, signed). Its
        correlation coefficient scales the per-drop parts' product (``q``, the diagonal's)."""
        by: dict = {}
        for it in items:
            by.setdefault(it[0].name, []).append(it)
        out = []
        for fname, its in by.items():
            r = np.hstack([m - ys[None, :] for _, _, _, m, _, ys, _, _ in its])
            s2 = np.hstack([u2 + v for _, _, _, _, v, _, u2, _ in its])
            vals = [(k, j) for k, it in enumerate(its) for j in range(len(it[2]))]
            S = None
            for a in range(len(vals)):
                ka, ja = vals[a]
                fa, oa, tga, *_, xa = its[ka]
                if xa["n_nug"][ja] <= 0:
                    continue
                for b in range(a + 1, len(vals)):
                    kb, jb = vals[b]
                    _, ob, tgb, *_, xb = its[kb]
                    if (kb == ka or xb["n_nug"][jb] != xa["n_nug"][ja]
                            or tgb[jb].conditions != tga[ja].conditions):
                        continue
                    rho = trial_correlation(fa.test, oa, ob, tga[ja].conditions)
                    # the same drops: the same lab tilts, in the same order
                    ta = xa["tsl"][:, xa["A"][ja] > 0]
                    tb = xb["tsl"][:, xb["A"][jb] > 0]
                    if ta.shape != tb.shape:
                        continue
                    tt = np.mean(ta * tb, axis=1)
                    ta2, tb2 = np.mean(ta ** 2, axis=1), np.mean(tb ** 2, axis=1)
                    num = rho * math.sqrt(xa["nug"][ja] * xb["nug"][jb]) + tt
                    if not np.any(num) and rho == 0:
                        continue
                    den = np.sqrt((xa["nug"][ja] + ta2) * (xb["nug"][jb] + tb2))
                    c = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
                    cov = np.clip(c, -1.0, 1.0) * np.sqrt(xa["q"][:, ja] * xb["q"][:, jb])
                    # the surrogates' own errors: their runs' scatter goes together as the
                    # lab's does (each run's observables are of one drop), so their latent
                    # variances are taken as correlated with the DEM's rho (exact for two
                    # GPs with the same weights, a fair approximation for similar kernels)
                    cov = cov + rho * np.sqrt(its[ka][4][:, ja] * its[kb][4][:, jb])
                    if S is None:
                        S = np.zeros((len(r), len(vals), len(vals)))
                    S[:, a, b] = S[:, b, a] = cov
            if S is not None:
                S[:, np.arange(len(vals)), np.arange(len(vals))] = s2
            out.append((r, s2, S))
        return out

    def log_prob(gps):
        def lp(TH):
            TH = np.atleast_2d(TH)
            inside = np.all((TH >= 0) & (TH <= 1), axis=1)
            total = np.zeros(len(TH))
            # u2 holds the surrogate's resolution floor
            for r, s2, S in family_blocks(terms(gps, np.clip(TH, 0, 1))):
                if S is None:
                    total += np.sum(-0.5 * r ** 2 / s2 - 0.5 * np.log(s2), axis=1)
                else:
                    L = np.linalg.cholesky(S)
                    z = np.linalg.solve(L, r[:, :, None])[:, :, 0]
                    total += (-0.5 * np.sum(z ** 2, axis=1)
                              - np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1))
            return np.where(inside, total, -np.inf)
        return lp

    def sample(gps, rnd):
        lp = log_prob(gps)
        # the walkers start around the maximum a posteriori (least squares on the
        # standardised residuals from the best points of a space-filling set), spread by its
        # Laplace covariance (J^T J)^-1 (Bates and Watts 1988, sec. 2.3): a start close to the
        # posterior, so a short burn-in suffices
        cand = qmc.Sobol(len(names), seed=seed0 + rnd).random(1024)
        top = cand[np.argsort(-lp(cand), kind="stable")[:4]]

        def resid(x):
            # standardised (whitened by the Cholesky factor where values correlate)
            return np.concatenate([(r / np.sqrt(s2))[0] if S is None
                                   else np.linalg.solve(np.linalg.cholesky(S[0]), r[0])
                                   for r, s2, S in family_blocks(terms(gps, x[None, :]))])
        fits = [least_squares(resid, x0, bounds=(0.0, 1.0), method="trf") for x0 in top]
        best = min(fits, key=lambda r: r.cost)
        J = best.jac
        cov = np.linalg.pinv(J.T @ J + np.eye(len(names)) * 12.0)   # + the box prior
        rng = np.random.default_rng(seed0 + 100 * rnd)
        ball = rng.multivariate_normal(np.zeros(len(names)), cov, size=walkers,
                                       method="eigh")
        p0 = np.clip(best.x + ball, 0.0, 1.0)
        sampler = emcee.EnsembleSampler(walkers, len(names), lp, vectorize=True)
        # the moves' random numbers from the campaign's seed (the same chain everywhere)
        sampler.random_state = np.random.RandomState(seed0 + rnd).get_state()
        sampler.run_mcmc(p0, steps, progress=False)
        return sampler.get_chain(discard=burn, flat=True, thin=2), sampler

    def summary(S):
        val = lo + span * S.mean(axis=0)
        sd = span * S.std(axis=0, ddof=1)
        q = lo + span * np.quantile(S, [0.025, 0.975], axis=0)
        return val, sd, q

    def design_box(S):
        """The design box (normalised) the posterior sample ``S`` of the earlier stages
        leaves: per parameter its mean +- ``stage_sd`` (default 4) sd, clipped to the box,
        where that is narrower than the box; the whole box for a parameter the earlier
        stages do not see (their posterior is then the box's uniform prior)."""
        k_sd = float(cfg.get("stage_sd", 4.0))
        m, sd_ = S.mean(axis=0), S.std(axis=0, ddof=1)
        a, b = np.clip(m - k_sd * sd_, 0.0, 1.0), np.clip(m + k_sd * sd_, 0.0, 1.0)
        return a, b

    stage_boxes = []
    for st in stages[1:]:
        S0, _ = sample(fit_all(), -st)
        box = design_box(S0)
        stage_boxes.append({"stage": st, **{f"{n}_lo": float(lo[i] + span[i] * box[0][i])
                                            for i, n in enumerate(names)},
                            **{f"{n}_hi": float(lo[i] + span[i] * box[1][i])
                               for i, n in enumerate(names)}})
        for k, f in enumerate(fams):
            if stage_of(f) == st:
                design(k, f, box)
        for k, f in enumerate(fams):
            if stage_of(f) == st:
                design_more(k, f, box)

    trace = []
    # the confirmation runs (one per lab condition of every family) count in max_simulations
    budget = max_sims - sum(len(f.cond_levels) for f in fams)
    gps = fit_all()
    S, sampler = sample(gps, 0)
    for rnd in range(1, rounds + 1):
        val, sd, _ = summary(S)
        trace.append({"round": rnd - 1, "n_simulations": len(keys),
                      **{n: float(v) for n, v in zip(names, val)},
                      **{f"{n}_sd": float(s) for n, s in zip(names, sd)}})
        if len(keys) >= budget:
            break
        # acquisition on a thinned set of posterior samples
        cand = S[:: max(1, len(S) // 256)]
        added = 0
        for f in fams:
            if len(keys) >= budget:
                break
            npr = min(n_round(f), budget - len(keys))
            if npr <= 0:            # a family that takes no runs after its design
                continue
            score = np.zeros(len(cand))
            for ff, o, tg, m, v, ys, u2, _ in terms(gps, cand):
                if ff is f:
                    score += np.sum(v / u2, axis=1)
            if score.max() < stop_ratio:
                continue
            order = np.argsort(-score, kind="stable")[:npr]
            conds = [f.cond_levels[(len(f.X) + i) % len(f.cond_levels)]
                     for i in range(npr)]
            run_points(f, cand[order], conds, f"round {rnd}")
            added += npr
        if not added:
            break
        gps = fit_all()
        S, sampler = sample(gps, rnd)
    val, sd, q = summary(S)
    trace.append({"round": len(trace), "n_simulations": len(keys),
                  **{n: float(v) for n, v in zip(names, val)},
                  **{f"{n}_sd": float(s) for n, s in zip(names, sd)}})
    acc = float(np.mean(sampler.acceptance_fraction))
    if not 0.1 < acc < 0.9:
        warnings.append(f"gp: the sampler's acceptance fraction is {acc:.2f} (expected 0.2 to "
                        "0.5): the posterior may be poorly explored")

    # confirmation: the posterior mean at every lab condition
    theta = (val - lo) / span
    conf_rows = []
    for f in fams:
        n_before = len(f.X)
        run_points(f, np.tile(theta, (len(f.cond_levels), 1)), f.cond_levels, "confirm")
        for X, Y in zip(f.X[n_before:], f.Y[n_before:]):
            c = dict(zip(f.cond_inputs, X[len(f.params):]))
            c.pop(TILT_INPUT, None)
            for v in f.targets:
                if all(math.isclose(float(v.conditions[k]), c[k]) for k in f.cond_inputs):
                    y = Y[v.observable]
                    conf_rows.append({
                        "step": "gp", "test": f.test, "observable": v.observable,
                        "condition": format_condition(v.conditions), "sim_mean": y,
                        "n_sim": 1, "lab_mean": v.mean, "lab_u": v.u,
                        "rel_error_pct": 100 * abs(y - v.mean) / abs(v.mean)
                        if v.mean else math.nan})

    cov = np.cov(S.T) * np.outer(span, span)
    corr = cov / np.outer(np.sqrt(np.diag(cov)), np.sqrt(np.diag(cov)))
    # a posterior that runs into its box's bound is cut there by the uniform prior: its sd
    # and interval are then the box's, not the data's, and a small sd does not pin it (the
    # data call for a value outside the box, or for one the model cannot reproduce)
    m_n, sd_n = S.mean(axis=0), S.std(axis=0, ddof=1)
    at_bound = [("lower" if m_n[i] - 2.0 * sd_n[i] < 0.0 else "upper")
                if (m_n[i] - 2.0 * sd_n[i] < 0.0 or m_n[i] + 2.0 * sd_n[i] > 1.0) else ""
                for i in range(len(names))]
    est = {}
    for i, n in enumerate(names):
        est[n] = ParamEstimate(float(val[i]), float(sd[i]),
                               bool(sd[i] <= pinned_sd and not at_bound[i]),
                               (float(q[0, i]), float(q[1, i])), "gp")
        if at_bound[i] and sd[i] <= pinned_sd:
            edge = lo[i] if at_bound[i] == "lower" else lo[i] + span[i]
            warnings.append(f"gp: the posterior of {n} ({val[i]:.3f} +- {sd[i]:.3f}) runs "
                            f"against the box's {at_bound[i]} bound {edge:g}: its interval is "
                            "the box's, not the data's, so it is not pinned; the lab calls "
                            "for a value outside the box or one the model cannot reproduce "
                            "(see the confirmation table)")
    unpinned = [n for n in names if not est[n].pinned_by_data]
    if unpinned:
        warnings.append(f"gp: the lab data do not pin down {', '.join(unpinned)} (posterior "
                        f"sd above {pinned_sd:g}): their values are one of many that "
                        "reproduce the measurements")
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(corr[i, j]) > 0.8:
                warnings.append(f"gp: {names[i]} and {names[j]} are correlated in the "
                                f"posterior ({corr[i, j]:+.2f}): the data constrain a "
                                "combination of them")
    pinned_by, by_rows = pinned_by_table(lambda TH: terms(gps, TH), theta, names, span,
                                         pinned_sd)
    for n in names:
        if est[n].pinned_by_data:
            # kept in the estimate itself (calibration.json "pinned_by"), and said in words
            est[n].pinned_by = str(pinned_by[n])
            warnings.append(f"gp: {n} = {est[n].value:.3f} +- {est[n].uncertainty:.3f} pinned "
                            f"by {pinned_by[n]}")
    fit_rows = []
    for f, o, tg, m, v, ys, u2, _ in terms(gps, theta[None, :]):
        g = gps[(f.name, o)]
        for j, t in enumerate(tg):
            fit_rows.append({"family": f.name, "test": f.test, "observable": o,
                             "condition": format_condition(t.conditions), "lab_mean": t.mean,
                             "lab_u": t.u, "u_used": math.sqrt(float(u2[0, j])),
                             "surrogate": float(m[0, j]),
                             "surrogate_sd": math.sqrt(float(v[0, j])),
                             "run_scatter_sd": g.noise_sd, "n_runs": len(f.X)})
    runs = [{"family": f.name, "seed": s_, **dict(zip(f.params + extra_cols(f), X)), **Y}
            for f in fams for X, Y, s_ in zip(f.X, f.Y, f.seeds)]
    thin = S[:: max(1, len(S) // 1000)]
    tables = {"gp_runs": pd.DataFrame(runs), "gp_fit": pd.DataFrame(fit_rows),
              "gp_trace": pd.DataFrame(trace),
              "gp_posterior": pd.DataFrame(lo + span * thin, columns=names),
              "gp_correlation": pd.DataFrame(corr, index=names, columns=names)
              .reset_index(names="parameter"),
              "gp_confirm": pd.DataFrame(conf_rows), "gp_pinned_by": pd.DataFrame(by_rows)}
    if stage_boxes:
        tables["gp_design_stages"] = pd.DataFrame(stage_boxes)
    return CalibrationResult("gp", est, len(keys), tables, warnings, conf_rows)


def pinned_by_table(terms_fn, theta, names, span, pinned_sd, h: float = 1e-3):
    """Which observables pin which parameter at the estimate: the Fisher information of
    each (family, observable), ``g g^T / s^2`` with the surrogate's gradient ``g`` (central
    differences of ``terms_fn``, the calibrator's per-value means) and ``s^2 = u^2 + v``; an
    observable *pins alone* the parameters whose sd from its information and the box prior
    (width^2 / 12) is at most ``pinned_sd``; a parameter pinned only jointly names the
    observables with the largest shares of its information. Returns ({parameter: text},
    rows)."""
    k = len(names)
    p0 = np.diag(12.0 / np.ones(k))            # box prior in normalised units
    at = terms_fn(theta[None, :])
    TH = np.vstack([theta + s * h * np.eye(k)[i] for i in range(k) for s in (1.0, -1.0)])
    shifted = terms_fn(TH)
    infos = []
    for (f, o, tg, m, v, ys, u2, *_), (_, _, _, ms, *_) in zip(at, shifted):
        G = np.array([(ms[2 * i] - ms[2 * i + 1]) / (2 * h) for i in range(k)])  # k x values
        F = np.zeros((k, k))
        for j in range(len(tg)):
            F += np.outer(G[:, j], G[:, j]) / (u2[0, j] + v[0, j])
        infos.append((f"{f.name} {o}", F))
    total = sum(F for _, F in infos)
    rows, text = [], {}
    for name, F in infos:
        sd = np.sqrt(np.diag(np.linalg.inv(F + p0))) * span
        share = np.diag(F) / np.maximum(np.diag(total), 1e-300)
        rows.append({"observable": name, **{f"sd_alone_{n}": float(s) for n, s in zip(names, sd)},
                     **{f"share_{n}": float(x) for n, x in zip(names, share)}})
    for i, n in enumerate(names):
        alone = [r["observable"] for r in rows if r[f"sd_alone_{n}"] <= pinned_sd]
        if alone:
            text[n] = " / ".join(alone) + (" alone" if len(alone) == 1 else " (each alone)")
        else:
            top = sorted(rows, key=lambda r: -r[f"share_{n}"])[:2]
            text[n] = "jointly: " + " and ".join(f"{r['observable']} ({100 * r[f'share_{n}']:.0f} %)"
                                               for r in top if r[f"share_{n}"] > 0)
    return text, rows


def _lab_tilts(f, bench) -> dict:
    """{condition level: the lab's measured release tilts there} for a bounce family whose
    bench replays them (``pipelines.lab_bench.LabDEMBench``, orientation "lab"); {} else."""
    if (f.test != "bounce" or getattr(bench, "orientation", None) != "lab"
            or not getattr(bench, "bounce_tilts", ()) or not hasattr(bench, "tilt_for")):
        return {}
    out = {}
    for lv in f.cond_levels:
        t = bench.lab_tilts({**f.conditions, **dict(zip(f.cond_inputs, lv))})
        if not t:
            return {}
        out[tuple(float(x) for x in lv)] = [float(x) for x in t]
    return out
