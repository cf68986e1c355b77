"""The paper's sequential calibration: one test, one parameter (or three) at a time.

Steps come from the campaign file (``pipelines.campaign.config``):

* ``sweep``: one-factor sweep with repeats (``doe.one_factor_sweep``), polynomial fit and
  inversion at the lab mean (``sweep.fit_sweep`` / ``sweep.invert_sweep``: the parameter's
  uncertainty propagates the lab mean's uncertainty and the fit covariance, whose residuals
  carry the simulation repeat scatter), then a confirmation run;
* ``rsm``: steepest-ascent path (``doe.steepest_ascent_path``), a rotatable CCD centred on the
  path's best point (``doe.central_composite``), full quadratic by OLS with its ANOVA and
  backward elimination (``rsm``), the bounded optimum, then a confirmation run;
* ``verify``: runs at the calibrated set, relative error against the lab (Table 9).

Every step writes its tables (``<n>_<step>_*.csv``). Relative error: ``|sim - lab| / lab``
(the paper's Eq. 6 and Table 9).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from kgvision.errors import UserError
from pipelines import doe, rsm, sweep
from pipelines.campaign.lab import LabSummary, format_condition
from pipelines.campaign.spec import RunSpec

from ._runs import _run, _value
from .result import CalibrationResult, ParamEstimate

CONFIRM_SEED_OFFSET = 1000     # confirmation runs use other seeds than the design runs


@dataclass
class _Ctx:
    lab: LabSummary
    runner: object
    campaign: object
    options: dict
    seed: int
    tables: dict
    keys: set
    warnings: list
    confirmation: list
    ident: dict


def _confirm(ctx, step, idx, params, conditions_list):
    """Runs at the calibrated set, mean and relative error against the lab per condition.

    No later step reads them (each step's design takes the calibrated values, not its
    confirmation), so the runs are only submitted here (``Runner.submit``: every condition
    at once) and the table is made at the end of the campaign (``_finish_confirmations``),
    while the next steps' runs go on beside them. The table and the rows keep their places
    in ``ctx.tables`` and ``ctx.confirmation``: the same result as running them here."""
    reps = int(step.get("confirm_repeats", 3))
    runner = ctx.runner
    subs = []
    for cond in conditions_list:
        specs = [RunSpec(step["test"], dict(cond), dict(params),
                         ctx.seed + CONFIRM_SEED_OFFSET + r, ctx.options) for r in range(reps)]
        desc = f"{step['name']} confirm"
        subs.append((cond, specs, runner.submit(specs, desc=desc)
                     if hasattr(runner, "submit") else None))
        ctx.keys.update(runner.sim.key(s) for s in specs)
    name = f"{idx}_{step['name']}_confirm"

    def finish():
        rows = []
        for cond, specs, batch in subs:
            res = runner.wait(batch) if batch is not None else \
                runner.run(specs, desc=f"{step['name']} confirm")
            vals = np.array([_value(r, step["observable"]) for r in res])
            lab = ctx.lab.find(step["test"], step["observable"], cond, required=False)
            m = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
            rows.append({
                "step": step["name"], "test": step["test"], "observable": step["observable"],
                "condition": format_condition(cond), "sim_mean": m,
                "sim_std": float(np.nanstd(vals, ddof=1)) if np.isfinite(vals).sum() > 1
                else 0.0,
                "n_sim": int(np.isfinite(vals).sum()),
                "lab_mean": lab.mean if lab else math.nan, "lab_u": lab.u if lab else math.nan,
                "rel_error_pct": 100 * abs(m - lab.mean) / abs(lab.mean) if lab else math.nan})
        df = pd.DataFrame(rows)
        ctx.tables[name] = df
        return df.to_dict("records")

    ctx.tables[name] = None                 # its place among the tables
    ctx.confirmation.append(finish)         # its rows' place: made by _finish_confirmations


def _finish_confirmations(ctx) -> None:
    """Wait for the confirmation runs ``_confirm`` submitted and put their rows in place."""
    rows = []
    for c in ctx.confirmation:
        rows.extend(c() if callable(c) else [c])
    ctx.confirmation[:] = rows


def _sweep_step(ctx, step, idx, params, estimates):
    name, obs, test = step["parameter"], step["observable"], step["test"]
    from pipelines.campaign.config import sweep_levels
    levels = sweep_levels(step)
    design = doe.one_factor_sweep(name, levels, int(step.get("repeats", 3)))
    cond = dict(step.get("conditions", {}))
    specs = [RunSpec(test, cond, {**params, name: float(row[name])},
                     ctx.seed + int(row["repeat"]), ctx.options)
             for row in design.to_dict("records")]
    res = _run(ctx, specs, f"{idx} {step['name']}")
    design["seed"] = [s.seed for s in specs]
    design[obs] = [_value(r, obs) for r in res]
    ctx.tables[f"{idx}_{step['name']}_runs"] = design
    ok = design[np.isfinite(design[obs])]
    if len(ok) < len(design):
        ctx.warnings.append(f"step {step['name']}: {len(design) - len(ok)} of {len(design)} "
                            "runs failed and were left out of the fit")
    lab = ctx.lab.find(test, obs, cond)
    fit = sweep.fit_sweep(ok[name], ok[obs], int(step.get("degree", 2)), x_name=name, y_name=obs)
    inv = sweep.invert_sweep(fit, lab.mean, lab.u)
    coef = {f"c{fit.degree - k}": c for k, c in enumerate(fit.coefficients)}
    ctx.tables[f"{idx}_{step['name']}_fit"] = pd.DataFrame([{
        "parameter": name, "observable": obs, **coef, "r2": fit.r2,
        "residual_std": fit.residual_std, "n": fit.n, "lab_mean": lab.mean, "lab_u": lab.u,
        "value": inv.value, "u": inv.u, "u_measurement": inv.u_measurement,
        "u_fit": inv.u_fit, "slope": inv.slope}])
    params[name] = inv.value
    lo, hi = ctx.campaign.bounds()[name]
    estimates[name] = ParamEstimate(
        inv.value, inv.u, bool(inv.u < 0.1 * (hi - lo)),
        (inv.value - 1.96 * inv.u, inv.value + 1.96 * inv.u), f"sequential:{step['name']}")
    _confirm(ctx, step, idx, params, step.get("confirm_conditions") or [cond])


def _rsm_step(ctx, step, idx, params, estimates):
    if step.get("design") in ("lhs",):
        # the quick stacking step: space-filling design instead of path + CCD
        from pipelines.campaign.stacking import space_filling_step
        return space_filling_step(ctx, step, idx, params, estimates)
    test, obs, cond = step["test"], step["observable"], dict(step.get("conditions", {}))
    factors = list(step["factors"])
    lab = ctx.lab.find(test, obs, cond)
    reps = int(step.get("repeats", 1))

    def rel_err(v):
        return 100.0 * np.abs(np.asarray(v) - lab.mean) / abs(lab.mean)

    # steepest ascent (paper Table 5): walk until the relative error stops falling
    sa = step["steepest_ascent"]
    path = doe.steepest_ascent_path(dict(zip(factors, sa["start"])), int(sa["points"]),
                                    step=dict(zip(factors, sa["step"])), repeats=reps)
    specs = [RunSpec(test, cond, {**params, **{f: float(row[f]) for f in factors}},
                     ctx.seed + int(row["repeat"]), ctx.options)
             for row in path.to_dict("records")]
    path["seed"] = [s.seed for s in specs]
    path[obs] = [_value(r, obs) for r in _run(ctx, specs, f"{idx} {step['name']} path")]
    path["rel_error_pct"] = rel_err(path[obs])
    ctx.tables[f"{idx}_{step['name']}_steepest_ascent"] = path
    per_point = path.groupby("step")[obs].mean()
    best = int(rel_err(per_point).argmin())
    centre = {f: float(path.loc[path["step"] == best, f].iloc[0]) for f in factors}

    # rotatable CCD centred on the best point (paper Tables 6-7)
    ccd = step["ccd"]
    codings = [doe.Factor(f, centre[f], float(u)) for f, u in zip(factors, ccd["unit"])]
    alpha = doe.ccd_alpha(len(factors), ccd.get("alpha", "rotatable"))
    design = doe.central_composite(codings, n_centre=int(ccd.get("centre_points", 6)),
                                   alpha=alpha)
    if reps > 1:
        design = design.loc[design.index.repeat(reps)].reset_index(drop=True)
    # replicate points (centre points, repeats) need their own seeds
    point_id = design[[f + "_coded" for f in factors]].round(9).astype(str).agg("|".join, axis=1)
    design["repeat"] = point_id.groupby(point_id).cumcount()
    specs = [RunSpec(test, cond, {**params, **{f: float(row[f]) for f in factors}},
                     ctx.seed + int(row["repeat"]), ctx.options)
             for row in design.to_dict("records")]
    design["seed"] = [s.seed for s in specs]
    design[obs] = [_value(r, obs) for r in _run(ctx, specs, f"{idx} {step['name']} ccd")]
    resp = step.get("response", "rel_error_pct")
    if resp == "observable":
        resp = obs
    elif resp != "rel_error_pct":
        raise UserError(f"{ctx.campaign.source}: step {step['name']} response: expected "
                        f"'rel_error_pct' (the paper's d) or 'observable', got {resp!r}")
    design["rel_error_pct"] = rel_err(design[obs])
    ctx.tables[f"{idx}_{step['name']}_ccd"] = design
    ok = design[np.isfinite(design[obs])]
    coded = pd.DataFrame({f: ok[f + "_coded"].to_numpy() for f in factors})
    coded[resp] = ok[resp].to_numpy()
    full = rsm.fit_quadratic(coded, factors, resp, codings=codings)
    ctx.tables[f"{idx}_{step['name']}_anova"] = rsm.anova_table(full)
    reduced = rsm.eliminate_terms(full, float(step.get("eliminate_alpha", 0.05)))
    ctx.tables[f"{idx}_{step['name']}_anova_reduced"] = rsm.anova_table(reduced)
    ctx.tables[f"{idx}_{step['name']}_coefficients"] = pd.DataFrame({
        "term": reduced.coefficients.index, "coded": reduced.coefficients.to_numpy(),
        "actual": reduced.coefficients_actual().reindex(reduced.coefficients.index).to_numpy()})
    box = {f: (-alpha, alpha) for f in factors}
    if resp == "rel_error_pct":
        opt = rsm.optimize_response(reduced, goal="minimize", bounds=box, seed=ctx.seed)
    else:
        opt = _nearest_target(reduced, codings, lab, alpha, ctx.seed)
    ctx.tables[f"{idx}_{step['name']}_optimum"] = pd.DataFrame(
        [{"factor": f, "coded": opt.coded[f], "actual": opt.actual[f],
          "predicted_" + resp: opt.predicted} for f in factors])

    # interval: the part of the box the surface cannot tell from the optimum, i.e. predicted
    # response within 2 residual standard deviations (+ the lab's 95 % relative uncertainty)
    g = np.linspace(-alpha, alpha, 21)
    grid = np.array(np.meshgrid(*[g] * len(factors), indexing="ij")).reshape(len(factors), -1).T
    pred = reduced.predict(grid)
    s = math.sqrt(float(reduced.results.mse_resid))
    tol = 2.0 * s + (196.0 * lab.u / abs(lab.mean) if resp == "rel_error_pct" else 1.96 * lab.u)
    if resp == "rel_error_pct":
        inside = pred <= opt.predicted + tol
    else:
        inside = np.abs(pred - lab.mean) <= tol
    ident = ctx.ident
    for j, (f, c) in enumerate(zip(factors, codings)):
        zin = grid[inside, j] if inside.any() else np.array([opt.coded[f]])
        lo_, hi_ = float(c.to_actual(zin.min())), float(c.to_actual(zin.max()))
        width_box = 2 * alpha * c.half_range
        pinned = (hi_ - lo_) < 0.5 * width_box and not ident.get(f, False)
        params[f] = float(opt.actual[f])
        estimates[f] = ParamEstimate(params[f], (hi_ - lo_) / (2 * 1.96), pinned, (lo_, hi_),
                                     f"sequential:{step['name']}")
    unpinned = [f for f in factors if not estimates[f].pinned_by_data]
    if unpinned:
        ctx.warnings.append(
            f"step {step['name']}: {obs} of the {test} test does not pin down "
            f"{', '.join(unpinned)}: the response surface is flat within the noise over more "
            "than half the design box; the value is one of many that reproduce the lab")
    _confirm(ctx, step, idx, params, [cond])


def _nearest_target(fit, codings, lab, alpha, seed):
    """Where the fitted observable equals the lab value, the point nearest the design centre.

    One observable and several factors leave a surface of solutions; the design centre (the
    path's best point) is where the quadratic is best supported, so a weak pull towards it
    (``0.01 |z / alpha|^2`` against ``((y(z) - lab) / sigma)^2``, sigma^2 = u_lab^2 + MSE)
    picks one solution, a minimum-norm choice as in Tikhonov regularisation.
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc
    k = len(codings)
    sig2 = lab.u ** 2 + float(fit.results.mse_resid)

    def obj(z):
        return float((fit.predict(z[None, :])[0] - lab.mean) ** 2 / sig2
                     + 0.01 * np.sum((z / alpha) ** 2))
    starts = np.vstack([np.zeros(k), qmc.scale(qmc.Sobol(k, seed=seed).random(8),
                                               -alpha * np.ones(k), alpha * np.ones(k))])
    best = min((minimize(obj, s0, method="L-BFGS-B", bounds=[(-alpha, alpha)] * k)
                for s0 in starts), key=lambda r: r.fun)
    z = np.clip(best.x, -alpha, alpha)
    return rsm.Optimum(coded={c.name: float(v) for c, v in zip(codings, z)},
                       actual={c.name: float(c.to_actual(v)) for c, v in zip(codings, z)},
                       predicted=float(fit.predict(z[None, :])[0]), goal="target",
                       target=float(lab.mean), bounds={c.name: (-alpha, alpha) for c in codings},
                       success=bool(best.success), n_starts=len(starts))


def _verify_step(ctx, step, idx, params, estimates):
    _confirm(ctx, step, idx, params, step["confirm_conditions"])


STEP_KINDS = {"sweep": _sweep_step, "rsm": _rsm_step, "verify": _verify_step}


def calibrate_sequential(lab, runner, campaign, options: dict | None = None,
                         ident_flags: dict | None = None) -> CalibrationResult:
    """Run the campaign's steps in order against ``runner`` (a ``campaign.Runner``).

    Returns a :class:`CalibrationResult` whose ``tables`` hold every step's design, runs, fits
    and confirmation, and whose ``n_simulations`` counts the distinct runs used.
    """
    lab = LabSummary.coerce(lab)
    opts = dict(options or {})
    ctx = _Ctx(lab, runner, campaign, opts, campaign.seed, {}, set(), [], [],
               dict(ident_flags or {}))
    params = campaign.start()
    estimates: dict[str, ParamEstimate] = {}
    for i, step in enumerate(campaign.steps, start=1):
        STEP_KINDS[step["kind"]](ctx, step, i, params, estimates)
    _finish_confirmations(ctx)
    bounds = campaign.bounds()
    for n, v in params.items():
        if n not in estimates:
            estimates[n] = ParamEstimate(v, math.nan, False, bounds[n], "campaign start value")
            ctx.warnings.append(f"{n}: no step calibrates it; the campaign's start value {v:g} "
                                "is used")
    return CalibrationResult("sequential", estimates, len(ctx.keys), ctx.tables, ctx.warnings,
                             ctx.confirmation)


def step_observable(step: dict) -> str:
    """The lab value a sequential step inverts or optimises, in words: its test, observable
    and condition, and the step's name (what ``pinned_by`` records for its parameters)."""
    cond = format_condition(step.get("conditions") or {})
    return (f"{step['test']} {step['observable']}" + (f" [{cond}]" if cond else "")
            + f" (step {step['name']})")


def fill_pinned_by(result, campaign) -> None:
    """Each pinned estimate of a sequential ``result`` records the lab value its step pinned
    it by (``ParamEstimate.pinned_by``, calibration.json "pinned_by"), as the joint
    calibrators record their observables; an estimate left unpinned records none. Called
    once the calibration's intervals are final (``pipelines.calibration`` widens a single
    trial's, which can unpin a parameter)."""
    steps = {s["name"]: s for s in campaign.steps}
    for p in result.parameters.values():
        step = (steps.get(p.source.split(":", 1)[1]) if p.source.startswith("sequential:")
                else None)
        p.pinned_by = step_observable(step) if p.pinned_by_data and step is not None else ""
