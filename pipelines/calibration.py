"""Calibration of a lab folder: measurements -> campaign -> ``calibration.json`` (``kg calibrate``).

``calibrate_lab(lab, out, ...)`` is the job, in order (each stage prints what it does):

1. measure the lab folder as ``kg measure`` does (``kgvision.lab.measure_lab``), or reuse a
   ``measurements.csv`` (``--measurements``, or the one a previous run left in ``OUT`` for the
   same ``runs.csv``);
2. summarise the trials per test and condition (``summarize_measurements``) and fit the
   campaign to what the lab measured (a step whose condition the lab lacks uses the lab's
   nearest release height; a step whose test the lab lacks is left out, its parameters keep
   their start values and the output says so);
3. run the campaign (``pipelines.campaign.run_campaign``) with the DEM virtual bench tests
   (``pipelines.lab_bench.LabDEMBench``: the bounce protocol is
   described there), in local processes or on a Dask cluster (``--scheduler``); every run is
   stored in ``OUT/runs.sqlite`` as it finishes, so an interrupted calibration resumes;
4. write ``OUT/calibration.json``, ``OUT/tables/*.csv``, ``OUT/verification.csv``,
   ``OUT/provenance.json``, the truth of a synthetic lab (``OUT/truth_params.json``) and the
   report ``OUT/report.html``.

Intervals. Each sweep inversion combines the lab mean's uncertainty (repeat scatter
``std / sqrt(n)`` and the vision's) with the fit's, whose residuals carry the simulated repeats'
scatter (``pipelines.sweep.invert_sweep``). A lab condition filmed once has no repeat scatter;
there ``widen_single_trial_intervals`` adds the scatter of the simulated repeats at the
calibrated value as the stand-in for that of a trial (GUM, JCGM 100:2008, 4.3: a type B
estimate from a model of the process), and says so. With replayed tilts the bounce intervals
are conservative: the lab's and the fit's scatter are mostly the spread of tilts, which the
replay makes common to the lab and the simulated means (bench/dem_recovery.py prints the
paired, same-tilt figure beside them).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from pathlib import Path

from kgvision.errors import UserError

from pipelines.lab_bench import (BOUNCE_ORIENTATIONS, TILT_RANGE_DEG, LabDEMBench,  # noqa: F401
                                 make_simulator, parse_effects, release_tilts,
                                 replay_every_tilt)

PARAMETER_NAMES = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr",
                   "stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def lab_stamp(lab: Path) -> str:
    """Hash of runs.csv and every media file's name, size and time stamp: the key under which
    a measurement is reused. The same key as ``pipelines.models.measure_or_reuse`` (kg compare,
    kg diagnose) writes to ``OUT/measured_from.json`` as ``runs_sha1``, so that one measurement
    serves every command run into the same folder."""
    hs = hashlib.sha1((lab / "runs.csv").read_bytes())
    for f in sorted(lab.rglob("*")):
        if f.is_file():
            st = f.stat()
            hs.update(f"{f.relative_to(lab)}:{st.st_size}:{st.st_mtime_ns}".encode())
    return hs.hexdigest()


def measure_into(lab: Path, out: Path, measurements: str | None, progress: bool,
                 overlays: bool = True, workers: int | None = None, pool=None) -> dict:
    """``OUT/measurements.csv`` (+ trajectories, summary, failures, overlays): measured now
    (``workers`` runs at once, default one per core; 0 or 1: in this process; the same
    records either way; ``pool``: a process pool of that many workers to measure in,
    ``kgvision.lab.measure_lab``), copied from ``measurements``' folder, or reused from a
    previous run on the same lab. Returns {"how": ..., "seconds": ...}."""
    import pandas as pd
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    stamp = out / "measured_from.json"
    runs_csv = lab / "runs.csv"
    if measurements:
        src = Path(measurements)
        if not src.is_file():
            raise UserError(f"--measurements {src}: file not found (give kg measure's "
                            "measurements.csv)")
        try:
            cols = pd.read_csv(src, nrows=0).columns
        except Exception as exc:                   # noqa: BLE001 - any unreadable file
            raise UserError(f"--measurements {src}: not a CSV file ({exc})") from None
        for c in ("run_id", "test"):
            if c not in cols:
                raise UserError(f"{src}: missing column '{c}'; expected kg measure's "
                                "measurements.csv")
        if src.resolve() != (out / "measurements.csv").resolve():
            shutil.copyfile(src, out / "measurements.csv")
            for name in ("trajectories.csv", "summary.csv", "failures.csv"):
                if (src.parent / name).is_file():
                    shutil.copyfile(src.parent / name, out / name)
            if (src.parent / "overlays").is_dir():
                shutil.copytree(src.parent / "overlays", out / "overlays", dirs_exist_ok=True)
        print(f"[measure] reusing {src}")
        return {"how": f"reused {src}", "seconds": time.perf_counter() - t0}
    if not runs_csv.is_file():
        raise UserError(f"{lab}: no runs.csv; a lab folder is runs.csv plus media "
                        "(docs/lab_format.md)")
    digest = _sha256(runs_csv)
    sha1 = lab_stamp(lab)
    if (out / "measurements.csv").is_file() and stamp.is_file():
        try:
            old = json.loads(stamp.read_text())
        except (json.JSONDecodeError, OSError):
            old = {}
        from pipelines.campaign.fingerprint import vision_fingerprint
        if old.get("runs_sha1") == sha1 and old.get("lab") == str(lab.resolve()) \
                and old.get("kgvision_src") == vision_fingerprint():   # same measuring code
            print(f"[measure] reusing {out / 'measurements.csv'} (same runs.csv as before)")
            return {"how": "reused from a previous run", "seconds": time.perf_counter() - t0}
    from kgvision.lab import print_measured, write_measurements
    print(f"[measure] measuring {lab} ...", flush=True)
    nw = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    rc = print_measured(write_measurements(lab, out, overlays=overlays, progress=progress,
                                           workers=nw, pool=pool), out)
    from pipelines.campaign.fingerprint import vision_fingerprint
    stamp.write_text(json.dumps({"lab": str(lab.resolve()), "runs_sha1": sha1,
                                 "runs_csv_sha256": digest, "kgvision_src": vision_fingerprint()}))
    sec = time.perf_counter() - t0
    print(f"[measure] done in {sec:.0f} s" + (" (some runs failed; see failures.csv)"
                                              if rc else ""))
    return {"how": "measured", "seconds": sec}


def _nearest(cond: dict, have: list[dict]) -> dict | None:
    """The lab condition matching ``cond`` except the release height, nearest in height."""
    best, dist = None, math.inf
    for h in have:
        if set(h) != set(cond):
            continue
        if any(str(h[k]) != str(cond[k]) for k in cond if k != "release_height_mm"):
            continue
        d = abs(float(h.get("release_height_mm", 0)) - float(cond.get("release_height_mm", 0)))
        if d < dist:
            best, dist = h, d
    return best


def fit_campaign_to_lab(camp, lab) -> tuple[list[str], list[str]]:
    """Adapt the loaded campaign's steps (in place) to the conditions the lab measured.

    Returns (notes, skipped parameters). A sweep/rsm step whose test the lab lacks is dropped;
    a step condition the lab lacks moves to the nearest release height of the same surface;
    confirmation conditions the lab lacks are dropped (keeping the step's own)."""
    from pipelines.campaign.lab import format_condition
    notes, skipped = [], []
    by_test: dict = {}
    for v in lab.values:
        by_test.setdefault(v.test, []).append(v)
    kept = []
    for step in camp.steps:
        test, obs = step["test"], step["observable"]
        vals = [v for v in by_test.get(test, []) if v.observable == obs]
        if not vals:
            ps = [step["parameter"]] if step["kind"] == "sweep" else list(step.get("factors", []))
            skipped += ps
            notes.append(f"step {step['name']}: the lab has no {test} {obs}; step left out"
                         + (f", {', '.join(ps)} keep their start values" if ps else ""))
            continue
        have = [v.conditions for v in vals]
        if step["kind"] in ("sweep", "rsm"):
            cond = dict(step.get("conditions", {}))
            if lab.find(test, obs, cond, required=False) is None:
                alt = _nearest(cond, have)
                if alt is None:
                    ps = ([step["parameter"]] if step["kind"] == "sweep"
                          else list(step.get("factors", [])))
                    skipped += ps
                    notes.append(f"step {step['name']}: the lab has no {test} {obs} at "
                                 f"[{format_condition(cond)}] nor at another release height "
                                 f"(it has {'; '.join(format_condition(h) for h in have)}); "
                                 f"step left out, {', '.join(ps)} keep their start values")
                    continue
                notes.append(f"step {step['name']}: the lab has no {test} at "
                             f"[{format_condition(cond)}]; using [{format_condition(alt)}]")
                step["conditions"] = dict(alt)
        if step.get("confirm_conditions"):
            cc = [c for c in step["confirm_conditions"]
                  if lab.find(test, obs, c, required=False) is not None]
            if len(cc) < len(step["confirm_conditions"]):
                dropped = len(step["confirm_conditions"]) - len(cc)
                notes.append(f"step {step['name']}: {dropped} confirmation condition(s) not "
                             "in the lab left out")
            if not cc:
                cc = [dict(c) for c in have] if step["kind"] == "verify" else \
                    [dict(step.get("conditions", {}))]
            step["confirm_conditions"] = cc
        kept.append(step)
    # a campaign whose calibrators are the joint ones fits its [tests.*] families, not its
    # steps: a lab of a test no step uses (the rolling onset) is still calibrated
    fam_tests = {t.get("test", n) for n, t in camp.tests.items()}
    joint_only = "sequential" not in list(camp.calibrators)
    if not kept and not (joint_only and fam_tests & set(by_test)):
        raise UserError(f"{lab.source}: the lab measured nothing the campaign's steps use")
    camp.steps[:] = kept
    camp.raw["steps"] = camp.steps
    return notes, skipped


def truth_params(lab: Path) -> dict | None:
    """The parameters a synthetic lab was made with: ``truth_params.json`` or the DEM lab's
    ``dem_params.json`` (pipelines.render_lab.from_dem); None for a real lab."""
    for name, key in (("truth_params.json", "parameters"), ("dem_params.json", "params")):
        f = lab / name
        if not f.is_file():
            continue
        try:
            d = json.loads(f.read_text())
        except json.JSONDecodeError as exc:
            raise UserError(f"{f}: not valid JSON (line {exc.lineno}): {exc.msg}") from None
        d = d.get(key, d) if isinstance(d.get(key), dict) else d
        t = {n: float(d[n]) for n in PARAMETER_NAMES if isinstance(d.get(n), (int, float))}
        if t:
            return {"parameters": t, "source": str(f)}
    return None


def failed_runs_summary(out: Path) -> str:
    """One sentence per test with failed simulations in ``OUT/runs.sqlite`` ('' if none)."""
    from pipelines.campaign import ResultStore
    f = out / "runs.sqlite"
    if not f.is_file():
        return ""
    with ResultStore(f) as st:
        t = st.table()
    if t.empty or "status" not in t.columns:
        return ""
    parts = []
    for test, g in t.groupby("test"):
        bad = g[g["status"] != "ok"]
        if len(bad):
            parts.append(f"{len(bad)} of {len(g)} simulated {test} runs failed (first: "
                         f"{str(bad['error'].iloc[0]).strip().splitlines()[-1][:200]}).")
    return " ".join(parts)


def scatter_warnings(result, summary) -> list[str]:
    """Warn where the lab has a single trial but simulated repeats at the calibrated value
    scatter more than the lab's uncertainty: the calibrated interval then misses the
    trial-to-trial scatter (with one trial its standard deviation is unknown, and a sweep whose
    repeats share seeds, common random numbers, shows none of it)."""
    from pipelines.campaign.lab import parse_condition
    out = []
    for c in result.confirmation:
        lab = summary.find(c.get("test"), c.get("observable"),
                           parse_condition(c.get("condition")), required=False)
        sd, m = c.get("sim_std"), c.get("lab_mean")
        if lab is None or lab.n > 1 or sd is None or not math.isfinite(sd) or m is None:
            continue
        if sd > max(3.0 * lab.u, 0.05 * abs(m)):
            out.append(f"step {c.get('step')}: the lab has one trial at [{c.get('condition')}]"
                       f" but {c.get('n_sim')} simulated repeats at the calibrated value scatter"
                       f" by {sd:.3g} (std) around {c.get('sim_mean'):.3g} against the lab's "
                       f"{m:.3g}: the interval covers the measurement and the fit, not this "
                       "scatter; film more trials of this condition")
    return out


def widen_single_trial_intervals(result, summary, campaign) -> list[str]:
    """Where a sweep step's lab condition has one trial (no repeat scatter), widen its
    parameter's uncertainty by the scatter of the simulated repeats at the calibrated value:
    ``u^2 = u_inversion^2 + (s_sim / |dy/dx|)^2`` (one trial scatters like one simulated run;
    the slope is the fitted sweep's at the solution). Changes ``result.parameters`` in place;
    returns notes. Where the simulated repeats do not scatter either (a trial replayed
    deterministically), the note says that a trial's scatter is unknown."""
    from pipelines.campaign.lab import _same, parse_condition
    notes = []
    bounds = campaign.bounds()
    for step in campaign.steps:
        if step.get("kind") != "sweep":
            continue
        name, test, obs = step["name"], step["test"], step["observable"]
        par = step["parameter"]
        cond = dict(step.get("conditions", {}))
        lab = summary.find(test, obs, cond, required=False)
        p = result.parameters.get(par)
        if lab is None or lab.n > 1 or p is None or p.source != f"sequential:{name}":
            continue
        fit = [df for k, df in result.tables.items() if k.endswith(f"_{name}_fit")]
        conf = [c for c in result.confirmation if c.get("step") == name
                and _same(parse_condition(c.get("condition")), cond)]
        if not fit or not conf:
            continue
        slope = float(fit[0]["slope"].iloc[0])
        sd = conf[0].get("sim_std")
        if sd is None or not math.isfinite(sd) or not slope:
            continue
        if sd <= 0:
            notes.append(f"{par}: the lab has one {test} trial at [{conf[0]['condition']}] and "
                         "the simulated repeats do not scatter: the interval holds the "
                         "measurement and the fit only, not a trial's scatter (unknown)")
            continue
        u = math.hypot(p.uncertainty, sd / abs(slope))
        lo, hi = bounds.get(par, (-math.inf, math.inf))
        p.uncertainty = u
        p.interval = (p.value - 1.96 * u, p.value + 1.96 * u)
        p.pinned_by_data = bool(u < 0.1 * (hi - lo))
        notes.append(f"{par}: the lab has one {test} trial at [{conf[0]['condition']}]; its "
                     f"scatter is taken as the simulated repeats' ({sd:.3g} std over "
                     f"{conf[0].get('n_sim')} runs): u = {u:.3f}")
    return notes


def write_verification(result, out: Path) -> None:
    """``OUT/verification.csv`` (the report's Table 9) from the confirmation runs."""
    import pandas as pd
    rows = [{"step": c.get("step"), "test": c.get("test"), "condition": c.get("condition"),
             "quantity": c.get("observable"), "bench": c.get("lab_mean"),
             "bench_u": c.get("lab_u"), "simulation": c.get("sim_mean"),
             "simulation_std": c.get("sim_std"), "n_sim": c.get("n_sim"),
             "rel_error_pct": c.get("rel_error_pct"), "bench_n": c.get("lab_n")}
            for c in result.confirmation]
    if rows:    # each row says whether its runs can decide (pipelines.verification)
        from pipelines.verification import decide
        decide(pd.DataFrame(rows)).to_csv(out / "verification.csv", index=False)


def update_provenance(out: Path, **entries) -> None:
    """Merge ``entries`` into ``OUT/provenance.json`` (dict values are merged one level)."""
    f = out / "provenance.json"
    try:
        d = json.loads(f.read_text()) if f.is_file() else {}
    except json.JSONDecodeError:
        d = {}
    for k, v in entries.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k].update(v)
        else:
            d[k] = v
    f.write_text(json.dumps(d, indent=1, default=str))


def parameter_table(result, truth: dict | None = None, reference: dict | None = None,
                    ref_name: str = "paper") -> str:
    """The six parameters as a plain-text table (value, uncertainty, interval, pinned),
    beside the truth or a reference set when given."""
    lines = []
    other = truth or reference
    head = f"{'parameter':<17} {'value':>7} {'u':>7} {'interval (95 %)':>17}  pinned"
    if other:
        head += f" {'truth' if truth else ref_name:>7} {'diff':>7}"
    lines.append(head)
    for n in PARAMETER_NAMES:
        p = result.parameters.get(n)
        if p is None:
            continue
        lo, hi = p.interval
        iv = f"[{lo:.3f}, {hi:.3f}]" if math.isfinite(lo) and math.isfinite(hi) else "-"
        u = f"{p.uncertainty:.3f}" if math.isfinite(p.uncertainty) else "-"
        line = (f"{n:<17} {p.value:>7.3f} {u:>7} {iv:>17}  "
                f"{'yes' if p.pinned_by_data else 'no':>6}")
        if other and n in other:
            line += f" {other[n]:>7.3f} {p.value - other[n]:>+7.3f}"
        lines.append(line)
    return "\n".join(lines)


def default_campaign():
    from importlib import resources
    return resources.files("pipelines").joinpath("data/campaign_dem.toml")


def calibrate_lab(lab, out, *, quick: bool = False, scheduler=None, campaign=None,
                  workers: int | None = None, measurements: str | None = None,
                  simulator: str = "dem", bounce_orientation: str = "lab",
                  calibrators: list | None = None, progress: bool = True,
                  report: bool = True, overlays: bool = True, effects: tuple = (),
                  confirm: dict | None = None, pool=None):
    """Calibrate the six contact parameters from the lab folder ``lab`` into ``out`` (the
    whole of ``kg calibrate``: see the module docstring for the stages and what is written).

    Parameters
    ----------
    lab, out : path
        The lab folder (runs.csv + media) and the output folder (created; a rerun into the
        same folder resumes from ``out/runs.sqlite``).
    quick : bool
        The campaign's ``[quick]`` overrides (fewer levels and repeats, quick DEM sizes).
    scheduler : str or None
        A Dask scheduler address; None runs local processes (``workers``; 0: this process).
    campaign : path, dict or None
        A campaign file or its parsed TOML (default: ``default_campaign()``).
    measurements : path or None
        Reuse ``kg measure``'s measurements.csv instead of measuring.
    simulator : {"dem", "mixed", "analytic"}
    bounce_orientation : {"lab", "inplane", "random"}
        How simulated bounces drop the stalk (``pipelines.lab_bench``).
    calibrators : list of {"sequential", "joint"} or None
    effects : tuple of (name, {param: value})
        kgsim effects switched on in every run (``parse_effects`` makes them from text).
    confirm : dict or None
        ``confirm_until``, ``confirm_seeds``, ``refine_rounds`` of the stacking confirmation.
    pool : concurrent.futures process pool or None
        Worker processes (``workers`` of them, "spawn") to measure and simulate in instead
        of pools started and stopped here; the caller closes it (``kg demo``: one set of
        processes for both stages).

    Returns
    -------
    (CalibrationResult, dict)
        The result (``.parameters``: value, uncertainty, interval, pinned_by_data) and an
        ``info`` dict: notes, skipped parameters, the truth of a synthetic lab, timings, the
        report's path.
    """
    import pandas as pd

    from pipelines.campaign import load_campaign, run_campaign
    from pipelines.campaign.lab import summarize_measurements

    lab, out = Path(lab), Path(out)
    if not lab.is_dir():
        raise UserError(f"{lab}: not a folder; give a lab folder holding runs.csv and the media")
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a folder")
    if bounce_orientation not in BOUNCE_ORIENTATIONS:
        raise UserError(f"--bounce-orientation: expected one of "
                        f"{', '.join(BOUNCE_ORIENTATIONS)}, got {bounce_orientation!r}")
    confirm = {k: v for k, v in (confirm or {}).items() if v is not None}
    for k, low in (("confirm_seeds", 2), ("refine_rounds", 0)):
        if k in confirm and confirm[k] < low:
            raise UserError(f"--{k.replace('_', '-')}: expected {low} or more, got {confirm[k]}")
    t0 = time.perf_counter()
    m_info = measure_into(lab, out, measurements, progress, overlays, workers, pool)
    meas = pd.read_csv(out / "measurements.csv")
    traj_f = out / "trajectories.csv"
    traj = pd.read_csv(traj_f) if traj_f.is_file() else None
    if "source" in meas.columns:
        meas_lab = meas[meas["source"].fillna("lab") == "lab"]
    else:
        meas_lab = meas
    if "flags" in meas_lab.columns:
        from kgvision.measure.bounce import NOT_MEASURABLE_FLAGS
        fl = meas_lab["flags"].astype(object).fillna("").astype(str)
        failed = fl.str.contains("failed")
        # a drop whose H1 the analysis marks not measurable is left out (and its tilt is not
        # replayed); a simulated drop with the same flag is a failed run (not_measurable)
        unmeasurable = (meas_lab["test"] == "bounce") & fl.apply(
            lambda f: any(x in f.split(";") for x in NOT_MEASURABLE_FLAGS))
        if unmeasurable.any():
            print(f"[campaign] {int(unmeasurable.sum())} bounce drop(s) left out, H1 not "
                  f"measurable: " + ", ".join(meas_lab["run_id"][unmeasurable].astype(str)))
        meas_lab = meas_lab[~failed & ~unmeasurable]
    from pipelines.campaign.observables import add_lab_extras    # rebound spin, from the series
    meas_lab = add_lab_extras(meas_lab, traj)
    summary = summarize_measurements(meas_lab, source=str(out / "measurements.csv"))
    camp = load_campaign(campaign if campaign is not None else default_campaign(), quick=quick)
    for k, v in confirm.items():      # --confirm-until / --confirm-seeds / --refine-rounds
        for st in camp.steps:
            if st.get("test") == "pile" and st.get("kind") == "rsm":
                st[k] = v
    notes, skipped = fit_campaign_to_lab(camp, summary)
    for n in notes:
        print(f"[campaign] {n}")
    tilts = release_tilts(meas_lab, traj) if bounce_orientation == "lab" else ()
    if bounce_orientation == "lab":
        if tilts:
            desc = "; ".join(f"{s} {h:g} mm: " + ", ".join(f"{t:.1f}" for t in tt)
                             for s, h, tt in tilts)
            print(f"[campaign] bounce simulations replay the lab's release tilts (deg): {desc}")
        elif any(v.test == "bounce" for v in summary.values):
            print("[campaign] no release tilt could be read from trajectories.csv; bounce "
                  f"simulations draw in-plane tilts within +/-{TILT_RANGE_DEG:g} deg")
    for n_ in replay_every_tilt(camp, tilts):
        notes.append(n_)
        print(f"[campaign] {n_}")
    sim = make_simulator(simulator, tilts, bounce_orientation, effects)
    if simulator == "mixed":
        print("[campaign] pile and throw runs use the analytic stand-in (--simulator mixed); "
              "slope and bounces run in the DEM")
    print(f"[campaign] {camp.name} ({Path(str(camp.source)).name}"
          f"{', quick' if quick else ''}): steps "
          f"{', '.join(s['name'] for s in camp.steps)}; simulator {sim.version}", flush=True)
    t1 = time.perf_counter()
    try:
        result = run_campaign(summary, sim, camp, out_dir=out, scheduler=scheduler,
                              quick=quick, workers=workers, progress=progress,
                              calibrators=calibrators, log=print, pool=pool)
    except (UserError, KeyboardInterrupt):
        raise
    except Exception as exc:        # noqa: BLE001 - explain a campaign stopped by failed runs
        why = failed_runs_summary(out)
        if not why:
            raise
        raise UserError(f"the campaign stopped ({type(exc).__name__}: {exc}). {why} Every "
                        f"finished run is kept in {out / 'runs.sqlite'}; a rerun resumes "
                        "(after fixing the model, or with --simulator mixed to give the pile "
                        "and throw to the analytic stand-in).") from None
    t_cal = time.perf_counter() - t1
    # the sequential campaign's steps set the parameters; the joint calibrators fit every
    # parameter a [tests.*] family with lab data sees (their own pinned flags say what the
    # data pin), so a step the lab lacks leaves nothing at its start value there
    if skipped and result.method == "sequential":
        result.warnings.append("not calibrated (no lab data for their step): "
                               + ", ".join(skipped) + "; they keep the campaign's start values")
        for n in skipped:
            if n in result.parameters:
                p = result.parameters[n]
                p.pinned_by_data = False
                p.pinned_by = ""
                p.source = "start value (no lab data)"
    result.warnings[:0] = notes
    if simulator == "mixed":
        result.warnings.insert(0, "simulator 'mixed': the pile and throw runs are the analytic "
                               "stand-in (pipelines.campaign.analytic: a smooth pile-angle "
                               "function and a ballistic throw), not the DEM; the stacking "
                               "parameters and the throw verification show the pipeline, not "
                               "this DEM's calibration (kg calibrate --simulator dem)")
    elif simulator == "analytic":
        result.warnings.insert(0, "simulator 'analytic': every run is the analytic stand-in "
                               "(the paper's fitted equations), not the DEM")
    result.warnings.extend(scatter_warnings(result, summary))
    result.warnings.extend(widen_single_trial_intervals(result, summary, camp))
    if result.method == "sequential":
        from pipelines.calibrate.sequential import fill_pinned_by
        fill_pinned_by(result, camp)
    from pipelines.calibrate.result import write_calibration_json
    write_calibration_json(result, out / "calibration.json")
    write_verification(result, out)
    truth = truth_params(lab)
    if truth:
        (out / "truth_params.json").write_text(json.dumps(truth, indent=1))
    inputs = {"runs.csv": _sha256(lab / "runs.csv")[:16] if (lab / "runs.csv").is_file()
              else None, "measurements.csv": _sha256(out / "measurements.csv")[:16]}
    from pipelines import __version__
    update_provenance(out, suite_version=f"kgcal {__version__}", lab_folder=str(lab),
                      input_hashes_sha256=inputs,
                      seeds={"campaign_base_seed": camp.seed},
                      run_times_s={"measure": round(m_info["seconds"], 1),
                                   "calibrate": round(t_cal, 1)},
                      calibration={"campaign": str(camp.source), "quick": quick,
                                   "simulator": sim.version, "measurements": m_info["how"],
                                   "n_simulations": result.provenance.get("n_simulations")})
    rep = None
    if report:
        from pipelines.report import write_report
        rep = write_report(out)
    if effects:          # kg compare / kg diagnose read the model's effects from here
        cj = out / "calibration.json"
        doc = json.loads(cj.read_text())
        doc["effects"] = {name: values for name, values in effects}
        cj.write_text(json.dumps(doc, indent=2))
    info = {"notes": notes, "skipped": skipped, "truth": truth, "report": rep,
            "seconds": time.perf_counter() - t0, "measure_s": m_info["seconds"],
            "calibrate_s": t_cal, "tilts": tilts, "simulator": sim.version}
    return result, info


def result_text(result, info, reference: dict | None = None) -> str:
    """What ``kg calibrate`` prints at the end: the parameter table (beside the truth of a
    synthetic lab, else ``reference``), the simulation counts, every other calibrator's table
    and the notes."""
    truth = (info.get("truth") or {}).get("parameters")
    lines = ["", parameter_table(result, truth, None if truth else reference)]
    n = result.provenance.get("n_simulations", {})
    lines.append("simulations: " + ", ".join(f"{k} {v}" for k, v in n.items()))
    for c, r in result.others.items():
        lines += [f"\n{c} calibrator ({r.n_simulations} simulations):", parameter_table(r, truth)]
    lines += [f"note: {w}" for w in result.warnings]
    return "\n".join(lines)
