"""``run_campaign``: lab summary + simulator + campaign file -> ``calibration.json``."""
from __future__ import annotations

import datetime as _dt
import math
import re
import time
from pathlib import Path

import pandas as pd

from pipelines import __version__

from .config import load_campaign
from .lab import LabSummary
from .runner import Runner
from .spec import RunSpec, as_simulator
from .store import ResultStore

STORE_NAME = "runs.sqlite"
CALIBRATORS = ("sequential", "joint", "gp")
SCREEN_SEED_OFFSET = 9000


def screen_identifiability(lab: LabSummary, runner: Runner, camp, options: dict, tables: dict):
    """Before the campaign: for each ``rsm`` step (several parameters, one test), a small
    screening design over its factors (``identifiability.screening_design``), run, and
    ``identifiability.analyze_identifiability`` with the lab's uncertainty as the noise.
    Returns (warnings, {parameter: flagged}, run keys)."""
    from pipelines import identifiability as idf
    warnings, flags, keys = [], {}, set()
    cfg = camp.raw.get("identifiability", {})
    if not cfg.get("enabled", True):
        return warnings, flags, keys
    bounds = camp.bounds()
    for i, step in enumerate(camp.steps, start=1):
        if step["kind"] != "rsm" or step.get("design") == "lhs":
            continue       # a space-filling stacking step screens with its own design
        factors = list(step["factors"])
        design = idf.screening_design({f: bounds[f] for f in factors}, cfg.get("n"),
                                      seed=camp.seed)
        cond = dict(step.get("conditions", {}))
        specs = [RunSpec(step["test"], cond, {**camp.start(), **{f: float(r[f]) for f in factors}},
                         camp.seed + SCREEN_SEED_OFFSET + j, options)
                 for j, r in enumerate(design.to_dict("records"))]
        res = runner.run(specs, desc=f"screen {step['name']}")
        keys.update(runner.sim.key(s) for s in specs)
        obs = step["observable"]
        # every observable the lab measured on this test (the step uses only ``obs``)
        done = [r for r in res if r.get("_status", "ok") == "ok"]
        # an extra observable only where every finished run has it (a second bounce that
        # most drops lack would leave no design rows)
        extra = sorted({v.observable for v in lab.values if v.test == step["test"]
                        and v.observable != obs and v.observable in res[0]
                        and all(math.isfinite(float(r.get(v.observable, math.nan)))
                                for r in done)})
        for o in [obs] + extra:
            design[o] = [r.get(o, math.nan) if r.get("_status") == "ok" else math.nan
                         for r in res]
        design = design[design[[obs] + extra].notna().all(axis=1)]
        lab_v = lab.find(step["test"], obs, cond, required=False)
        noise = {obs: lab_v.u} if lab_v is not None and lab_v.u > 0 else None
        ident = idf.analyze_identifiability(design, factors, [obs],
                                            bounds={f: bounds[f] for f in factors}, noise=noise)
        later = []
        if extra:
            noise_all = {o: lab.find(step["test"], o, cond).u for o in [obs] + extra}
            if all(u > 0 for u in noise_all.values()):
                both = idf.analyze_identifiability(design, factors, [obs] + extra,
                                                   bounds={f: bounds[f] for f in factors},
                                                   noise=noise_all)
                tables[f"{i}_{step['name']}_sensitivity_all"] = both.jacobian.reset_index(
                    names="observable")
                msg = ("; ".join(both.warnings) if both.warnings else
                       "they separate every parameter (the joint calibrator uses them all)")
                later.append(f"identifiability ({step['name']}) with "
                             f"{', '.join([obs] + extra)}: {msg}")
        tables[f"{i}_{step['name']}_screening"] = design
        tables[f"{i}_{step['name']}_sensitivity"] = ident.jacobian.reset_index(
            names="observable")
        for w in ident.warnings:
            warnings.append(f"identifiability ({step['name']}): {w}")
            for f in factors:
                if re.search(rf"\b{re.escape(f)}\b", w):
                    flags[f] = True
        warnings.extend(later)
    return warnings, flags, keys


def merge_provenance(out: Path, **entries) -> Path:
    """Merge ``entries`` into ``OUT/provenance.json`` (a dict value replaces its key's)."""
    import json
    f = Path(out) / "provenance.json"
    try:
        d = json.loads(f.read_text()) if f.is_file() else {}
    except (json.JSONDecodeError, OSError):
        d = {}
    d.update(entries)
    f.write_text(json.dumps(d, indent=1, default=str))
    return f


def run_campaign(lab_summary, simulator, campaign=None, out_dir="out", scheduler=None,
                 quick: bool = False, *, workers: int | None = None, progress: bool = True,
                 calibrators: list[str] | None = None, options: dict | None = None,
                 log=None, pool=None):
    """Run a calibration campaign and write ``OUT/calibration.json``, the tables, the store.

    Parameters
    ----------
    lab_summary : DataFrame, CSV path or LabSummary
        Measured means (columns test, observable, condition, mean, std, n[, u_instr]).
    simulator : Simulator or callable ``RunSpec -> dict``
        The virtual bench tests (picklable for worker processes and Dask).
    campaign : path, dict, Campaign or None
        The campaign file (None: the paper's, ``pipelines/data/campaign_paper.toml``).
    out_dir : path
        Output folder; its ``runs.sqlite`` makes a rerun resume.
    scheduler : None, ``"tcp://host:port"`` or a ``distributed.Client``
        None runs in local processes (``workers``, default one per core; 0: in this process).
    quick : bool
        Apply the campaign's ``[quick]`` overrides; the runs get ``options["quick"] = True``.
    calibrators : list, optional
        ``["sequential"]``, ``["joint"]``, ``["gp"]`` (Gaussian-process surrogates and MCMC,
        ``pipelines.calibrate.surrogate``) or several (default: the campaign's ``calibrators``);
        the first one's values go to ``calibration.json``'s ``parameters``.
    pool : concurrent.futures process pool, optional
        The local worker processes to run in (``workers`` of them, "spawn"), kept open
        (``Runner``'s ``pool``); default: a pool started and closed here.
    log : callable, optional
        Receives the lines of the identifiability plan, computed before any run
        (``pipelines.campaign.plan.plan_for_lab``; also in ``calibration.json``).

    Returns
    -------
    CalibrationResult
    """
    from pipelines.calibrate.joint import calibrate_joint
    from pipelines.calibrate.result import write_calibration_json, write_tables
    from pipelines.calibrate.sequential import calibrate_sequential

    t0 = time.perf_counter()
    started = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    lab = LabSummary.coerce(lab_summary)
    camp = load_campaign(campaign, quick=quick)
    sim = as_simulator(simulator)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    opts = dict(options or {})
    if quick:
        opts["quick"] = True
    which = list(calibrators or camp.calibrators)
    bad = [c for c in which if c not in CALIBRATORS]
    if bad or not which:
        from kgvision.errors import UserError
        raise UserError(f"{camp.source}: calibrators must be some of "
                        f"{', '.join(CALIBRATORS)}, got {which}")
    lab.to_frame().to_csv(out / "lab_summary.csv", index=False)
    from .plan import plan_for_lab
    bench = getattr(sim, "fn", sim)
    plan = plan_for_lab(lab, camp.bounds(), replayed_tilts=bool(
        getattr(bench, "orientation", None) == "lab" and getattr(bench, "bounce_tilts", ())))
    for line in plan.lines():
        (log or (lambda s: None))(f"[identifiability] {line}")
    # which observable pins which parameter at the campaign's budget of virtual trials
    from .plan import lab_trial_counts, pinning_lines, pinning_report
    budget = int(camp.raw.get("gp", {}).get("max_simulations", 100))
    trials = lab_trial_counts(lab)
    pins = pinning_report(camp.bounds(), trials, budgets=(budget,)) if trials else None
    for line in pinning_lines(pins) if pins is not None else []:
        (log or (lambda s: None))(f"[identifiability] {line}")
    with ResultStore(out / STORE_NAME, session=started) as store, \
            Runner(sim, store, scheduler=scheduler, workers=workers, progress=progress,
                   pool=pool) as runner:
        tables: dict = {}
        warn, flags, screen_keys = screen_identifiability(lab, runner, camp, opts, tables)
        results = {}
        for c in which:
            if c == "sequential":
                r = calibrate_sequential(lab, runner, camp, opts, ident_flags=flags)
            elif c == "gp":
                from pipelines.calibrate.surrogate import calibrate_gp
                r = calibrate_gp(lab, runner, camp, opts)
            else:
                r = calibrate_joint(lab, runner, camp, opts)
            r.warnings[:0] = warn
            results[c] = r
        stats = runner.stats
    main = results[which[0]]
    main.others = {c: r for c, r in results.items() if c != which[0]}
    for r in results.values():
        tables.update(r.tables)
    if len(results) > 1:
        rows = []
        for n in main.parameters:
            row = {"parameter": n}
            for c, r in results.items():
                p = r.parameters[n]
                row.update({f"{c}_value": p.value, f"{c}_uncertainty": p.uncertainty,
                            f"{c}_pinned": p.pinned_by_data})
            rows.append(row)
        rows.append({"parameter": "n_simulations",
                     **{f"{c}_value": r.n_simulations for c, r in results.items()}})
        tables["calibrator_comparison"] = pd.DataFrame(rows)
    tables["identifiability_plan"] = pd.DataFrame(
        [{"observable": o.name, "in_lab": o.in_lab, "sd": o.sd,
          "pins_alone": ";".join(plan.pins_alone[o.name]),
          **{f"d_{p}": o.gradient.get(p, 0.0) for p in plan.parameters}}
         for o in plan.observables])
    if pins is not None:
        tables["pinning_report"] = pins
    main.tables = tables
    main.identifiability = plan.to_dict()
    write_tables(tables, out / "tables")
    # calibration.json: only what the lab, the campaign and the code determine (the same
    # bytes on every machine of one CPU kind, cold or warm, any workers or scheduler)
    main.simulations = len(runner.used)
    main.provenance = {
        "campaign_file": Path(str(camp.source)).name, "campaign_sha256": camp.sha256,
        "campaign": camp.name, "quick": quick, "base_seed": camp.seed,
        "seeds": "design repeat r: base+r; confirmation: base+1000+r; joint: base+5000+i; "
                 "screening: base+9000+i",
        "simulator_version": sim.version, "effects": list(sim.effects),
        "run_options": opts,
        "n_simulations": {c: r.n_simulations for c, r in results.items()}
        | {"screening": len(screen_keys)},
        "simulations": main.simulations,
        "kgcal_version": __version__, "calibrators": which}
    # this session's facts: provenance.json
    main.session = {
        "campaign_file": str(camp.source), "scheduler": None if scheduler is None
        else str(scheduler), "workers": runner.workers,
        "n_simulated_this_session": stats.simulated, "n_reused_from_store": stats.reused,
        "n_failed_this_session": stats.failed, "run_time_s": round(time.perf_counter() - t0, 3),
        "started_at": started, "store": str(out / STORE_NAME)}
    for r in main.others.values():
        r.provenance, r.session = main.provenance, main.session
    merge_provenance(out, campaign_session=main.session)
    write_calibration_json(main, out / "calibration.json")
    return main
