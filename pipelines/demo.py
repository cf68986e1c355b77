"""The whole job on the embedded sample lab, for a newcomer (``kg demo -o OUT``): ``run_demo(out)``.

measure -> calibrate (quick campaign) -> verify (the campaign's throw step) -> compare ->
diagnose -> report, on ``sample_media/dem/`` (or ``--lab``), printing each stage and, at the
end, the report's path and the six parameters beside the truth the lab was made with.

``sample_media/dem/`` was made by the DEM itself (``kg synth --from-dem --quick``,
``pipelines.render_lab.from_dem``) with a known parameter set (its ``dem_params.json``, neither the
paper's calibrated set nor the campaign's start values), so the demo can show how far the quick
campaign lands from the truth, and every virtual test runs in the same DEM (``--simulator dem``,
the default). A lab made by the vision synth (``--lab sample_media``) has true heights, angles
and distances but no true contact parameters; the parameters are then shown beside the paper's
calibrated set, and the output says so.

``--tiny`` runs the same plumbing on a two-run subset (one steel bounce, one slope video) in
about half a minute: the test suite's check of the demo.
"""
from __future__ import annotations

import csv
import os
import re
import shutil
import sys
import time
from pathlib import Path

from kgvision.errors import UserError

TINY_RUNS = ("dem_bounce_steel_350_1", "dem_slope_transverse_1")
# files of a synthetic lab that name the parameters it was made with (calibration.truth_params)
TRUTH_FILES = ("dem_params.json", "truth_params.json")


def sample_media(dem: bool = True) -> Path:
    """The embedded sample lab (beside the package in a source checkout): the DEM-made
    ``sample_media/dem/`` (known contact parameters), or with ``dem=False`` the vision synth's
    ``sample_media/``."""
    import pipelines
    root = Path(pipelines.__file__).resolve().parent.parent
    lab = root / "sample_media" / ("dem" if dem else "")
    if not (lab / "runs.csv").is_file():
        raise UserError(f"{lab}: the sample lab is not there (kg demo needs a source checkout "
                        "installed with pip install -e .); give a lab folder with --lab")
    return lab


def tiny_runs(lab: Path) -> tuple:
    """The two runs of ``--tiny``: ``TINY_RUNS`` when the lab has them (the embedded sample),
    else the lab's first steel bounce and first slope run (``--lab LAB --tiny``)."""
    with (lab / "runs.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    ids = [r.get("run_id", "") for r in rows]
    if all(r in ids for r in TINY_RUNS):
        return TINY_RUNS
    steel = [r["run_id"] for r in rows
             if r.get("test") == "bounce" and r.get("surface") == "steel"]
    slope = [r["run_id"] for r in rows if r.get("test") == "slope"]
    if not steel or not slope:
        raise UserError(f"{lab / 'runs.csv'}: --tiny needs a bounce run on steel and a slope "
                        f"run (the lab has {'no steel bounce' if not steel else 'no slope run'})")
    return (steel[0], slope[0])


def _lab_tests(lab: Path) -> set:
    """The tests of the lab's runs (runs.csv's ``test`` column)."""
    with (lab / "runs.csv").open(newline="") as f:
        return {r.get("test", "") for r in csv.DictReader(f)}


def tiny_lab(lab: Path, dest: Path, run_ids=TINY_RUNS) -> Path:
    """A lab folder holding only ``run_ids`` of ``lab`` (runs.csv rows, media, truth rows, and
    the file naming the parameters a synthetic lab was made with)."""
    lab, dest = Path(lab), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for name in TRUTH_FILES:
        if (lab / name).is_file():
            shutil.copyfile(lab / name, dest / name)
    for name in ("runs.csv", "truth.csv"):
        src = lab / name
        if not src.is_file():
            continue
        with src.open(newline="") as f:
            rows = list(csv.reader(f))
        keep = [rows[0]] + [r for r in rows[1:] if r and r[0] in run_ids]
        if name == "runs.csv":
            if len(keep) - 1 != len(run_ids):
                raise UserError(f"{src}: --tiny needs the runs {', '.join(run_ids)}")
            # the run's media and, for a pile, the video of its funnel (funnel_media)
            cols = [rows[0].index(c) for c in ("media", "funnel_media") if c in rows[0]]
            for r in keep[1:]:
                for m in (r[i] for i in cols if i < len(r) and r[i].strip()):
                    s, d = lab / m, dest / m
                    d.parent.mkdir(parents=True, exist_ok=True)
                    (shutil.copytree(s, d, dirs_exist_ok=True) if s.is_dir()
                     else shutil.copyfile(s, d))
        with (dest / name).open("w", newline="") as f:
            csv.writer(f).writerows(keep)
    return dest


_T0 = [time.perf_counter()]
_SIMULATOR_SAYS = {
    "dem": "every virtual test (slope, bounces, pile, throws) runs in kgsim's DEM",
    "mixed": "slope and bounces in the DEM; pile and throw by the analytic stand-in "
             "(pipelines.campaign.analytic), not the DEM",
    "analytic": "every run by the analytic stand-in (the paper's fitted equations), not the DEM",
}


def _stage(i: int, n: int, text: str) -> None:
    print(f"\n=== [{i}/{n}] {text}   (at {time.perf_counter() - _T0[0]:.0f} s)", flush=True)


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished workers (os.times: user and system,
    children counted once they are reaped, which the worker pools do when they close)."""
    t = os.times()
    return t[0] + t[1] + t[2] + t[3]


class _Stages:
    """Wall and CPU seconds of each stage of the demo (``provenance.json``'s
    ``demo_stages``; ``stage_table`` lays them out)."""

    def __init__(self):
        self.rows: list[dict] = []
        self._open = None

    def start(self, name: str) -> None:
        self.stop()
        self._open = (name, time.perf_counter(), _cpu_s())

    def stop(self) -> None:
        if self._open is not None:
            name, t, c = self._open
            self.rows.append({"stage": name, "wall_s": round(time.perf_counter() - t, 2),
                              "cpu_s": round(_cpu_s() - c, 2)})
            self._open = None


# the demo's calibrators: the joint Gaussian-process campaign (every parameter at once from
# every bench, pipelines.calibrate.surrogate) or the paper's sequential campaign
# (pipelines.calibrate.sequential on campaign_dem.toml's steps)
CALIBRATORS = {"joint": "joint", "paper": None}
DEFAULT_CALIBRATOR = "paper"
_CALIBRATOR_SAYS = {
    "joint": "joint campaign: Gaussian-process surrogates of every bench, the posterior of all "
             "six parameters by MCMC",
    "paper": "the paper's sequential campaign: slope, bounce on steel, bounce on stalks, "
             "stacking",
}


def worker_pool(workers: int | None):
    """The demo's worker processes ("spawn", one per core or ``workers``), shared by the
    measurement and the campaign (``measure_into`` and ``calibrate_lab``'s ``pool``); None
    for ``workers`` 0 or 1, where both run in this process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n <= 1:
        return None
    return ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"))


def run_demo(out, *, lab=None, tiny: bool = False, simulator: str = "dem",
             workers: int | None = None, progress: bool = True,
             calibrator: str = DEFAULT_CALIBRATOR) -> Path:
    """measure -> calibrate (quick campaign) -> verify -> compare -> diagnose -> report on
    ``lab`` (default: the embedded ``sample_media/dem/``) into ``out``, printing each stage,
    then the six parameters beside the truth the lab was made with (or the paper's
    calibrated set). ``tiny``: two runs of the lab, the plumbing in about half a minute (the
    paper's sequential campaign whatever ``calibrator`` says: a joint campaign's surrogates
    need more runs than two lab runs justify).
    ``simulator``: "dem", "mixed" or "analytic" (``pipelines.lab_bench``). ``calibrator``:
    "joint" or "paper" (``CALIBRATORS``, default ``DEFAULT_CALIBRATOR``). Returns the report's path. A later stage
    that fails is reported and skipped; the report shows it as missing."""
    from pipelines import calibration as C
    from pipelines.paper import CALIBRATED
    from pipelines.report import write_report

    t_all = _T0[0] = time.perf_counter()
    out = Path(out)
    lab = Path(lab) if lab else sample_media()
    if not (lab / "runs.csv").is_file():
        raise UserError(f"{lab}: not a lab folder (no runs.csv)")
    if tiny:
        lab = tiny_lab(lab, out / "tiny_lab", tiny_runs(lab))
    n = 6
    print(f"kg demo: lab {lab} -> {out}")

    stages = _Stages()
    stages.start("measure")
    _stage(1, n, f"measure {lab}")
    # the DEM's kernels compiled (or loaded) once beside the measurement, not in each
    # campaign worker at once (pipelines.campaign.dem.start_warm_up)
    warm = None
    if simulator != "analytic" and workers != 0:
        from pipelines.campaign.dem import start_warm_up
        warm = start_warm_up(_lab_tests(lab) if simulator == "dem" else ("slope", "bounce"))
    # one set of worker processes measures the lab and then runs the campaign (started
    # once: the campaign's first runs need not wait for new processes and their imports)
    pool = worker_pool(workers)
    try:
        C.measure_into(lab, out, None, progress, workers=workers, pool=pool)
    except BaseException:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        from pipelines.campaign.dem import finish_warm_up
        finish_warm_up(warm)

    stages.start("calibrate")
    if calibrator not in CALIBRATORS:
        raise UserError(f"--calibrator: expected one of {', '.join(CALIBRATORS)}, got "
                        f"{calibrator!r}")
    if tiny:
        calibrator = "paper"
    _stage(2, n, f"calibrate (quick: {_CALIBRATOR_SAYS[calibrator]}; simulator "
                 f"{simulator})")
    print(_SIMULATOR_SAYS[simulator], flush=True)
    campaign = CALIBRATORS[calibrator]
    if tiny:
        # the plumbing, not the accuracy: three sweep levels (a quadratic's minimum) and one
        # confirmation run per condition
        import tomllib
        campaign = tomllib.loads(C.default_campaign().read_text())
        campaign["quick"].update(sweep_levels=3, confirm_repeats=1)
    result, info = C.calibrate_lab(lab, out, quick=True, workers=workers,
                                   simulator=simulator, progress=progress,
                                   report=False, campaign=campaign, pool=pool)
    if pool is not None:        # (a failed calibration ends the demo, and the pool with it)
        pool.shutdown(wait=True)

    stages.start("verify")
    _stage(3, n, "verify (the campaign's throw step: simulation at the calibrated set "
                 "against the bench, the paper's Table 9)")
    ver = out / "verification.csv"
    if ver.is_file():
        import pandas as pd
        v = pd.read_csv(ver)
        with pd.option_context("display.width", 120, "display.max_columns", 20):
            print(v[[c for c in ("step", "condition", "quantity", "bench", "simulation",
                     "rel_error_pct", "decision") if c in v.columns]].to_string(
                index=False, float_format=lambda x: f"{x:.3g}"))
        from pipelines.verification import summary
        print(summary(v))
    else:
        print("no confirmation runs")

    stages.start("compare")
    _stage(4, n, "compare model and measurement")
    state = {"lab": lab}
    _model_stage("compare", lab, out, state)

    stages.start("diagnose")
    _stage(5, n, "diagnose: which physical effect is missing")
    _model_stage("diagnose", lab, out, state)

    stages.start("report")
    _stage(6, n, "report")
    C.update_provenance(out, command="kg demo" + (" --tiny" if tiny else ""),
                        run_times_s={r["stage"]: round(r["wall_s"], 1) for r in stages.rows})
    rep = write_report(out)
    stages.stop()
    C.update_provenance(out, demo_stages=stages.rows)

    truth = (info.get("truth") or {}).get("parameters")
    print(f"\nreport: {rep}")
    if truth:
        print(f"the six parameters beside the truth the lab was made with "
              f"({info['truth']['source']}):")
    else:
        print("the six parameters beside the paper's calibrated set: this lab was made by the "
              "vision synth (kgvision.synth), which renders motions, not contacts, so it has no "
              "true contact parameters")
    print(C.parameter_table(result, truth, None if truth else dict(CALIBRATED)))
    for line in pinned_lines(result, truth, campaign):
        print(line)
    nsim = result.provenance.get("n_simulations", {})
    print("simulations: " + ", ".join(f"{k} {v}" for k, v in nsim.items()))
    for w in result.warnings:
        if "not in the lab left out" not in w:
            print(f"note: {w}")
    print(f"total {time.perf_counter() - t_all:.0f} s", file=sys.stderr)
    return rep


def stage_table(out) -> list[str]:
    """The demo's time, stage by stage (``OUT/provenance.json``'s ``demo_stages``: wall, and
    CPU of this process and its reaped workers), with the calibrate stage's worker time split
    into its simulations (this session's runs in ``OUT/runs.sqlite``: each run's wall time in
    its worker, by test; its CPU on a quiet machine) and the worker time with no run (workers
    x wall - the runs: worker start-up, waiting for the fits between steps or for a step's
    last run). The workers' CPU counts when they are reaped: with the demo's one pool
    (``worker_pool``) the measurement's worker CPU shows in the calibrate row."""
    import json
    out = Path(out)
    prov = json.loads((out / "provenance.json").read_text())
    rows = prov.get("demo_stages") or []
    sess = prov.get("campaign_session") or {}
    lines = [f"{'stage':<26}{'wall s':>9}{'CPU s':>9}"]
    for r in rows:
        lines.append(f"{r['stage']:<26}{r['wall_s']:>9.1f}{r['cpu_s']:>9.1f}")
        if r["stage"] != "calibrate" or not (out / "runs.sqlite").is_file():
            continue
        from pipelines.campaign.store import ResultStore
        with ResultStore(out / "runs.sqlite") as st:
            tab = st.table()
        if not tab.empty and sess.get("started_at"):
            tab = tab[tab["session"] == sess["started_at"]]
        if tab.empty:
            lines.append("  no run simulated (all found in the store)")
            continue
        by = tab.groupby("test")["wall_s"].agg(["count", "sum"])
        sim = float(by["sum"].sum())
        w = int(sess.get("workers") or 1)
        span = float(sess.get("run_time_s") or r["wall_s"])
        lines.append(f"  {len(tab)} simulations: {sim:.1f} worker-s (" + ", ".join(
            f"{t} {int(c)} runs {v:.0f} s" for t, (c, v) in by.iterrows()) + ")")
        lines.append(f"  workers without a run: {max(0.0, w * span - sim):.1f} worker-s of "
                     f"{w} x {span:.0f} s (start-up, the fits, a step's last run)")
    lines.append(f"{'total':<26}{sum(r['wall_s'] for r in rows):>9.1f}"
                 f"{sum(r['cpu_s'] for r in rows):>9.1f}")
    return lines


def pinned_lines(result, truth: dict | None, campaign=None) -> list[str]:
    """Which parameters the data pin down (a step of the campaign inverted or optimised them
    from the lab's numbers, or the joint posterior's sd is small) and which keep a start value
    or come out unidentified; which observable pinned each (``pinned_by``); with a truth, which
    truths lie inside their 95 % intervals."""
    import math
    pars = result.parameters
    pinned = [n for n, p in pars.items() if p.pinned_by_data]
    loose = [n for n, p in pars.items() if not p.pinned_by_data]
    out = [f"pinned down by the data: {', '.join(pinned) or 'none'}",
           f"not pinned (start value, or the data do not identify it): "
           f"{', '.join(loose) or 'none'}"]
    by = pinned_by(result, campaign)
    if by:
        w = max(len(n) for n in by)
        out.append("which observable pinned which parameter:")
        out += [f"  {n:<{w}}  by {by[n]}" for n in pinned if n in by]
    if truth:
        inside, outside = [], []
        for n in pinned:
            lo, hi = pars[n].interval
            if n in truth and math.isfinite(lo) and math.isfinite(hi):
                (inside if lo <= truth[n] <= hi else outside).append(n)
        out.append("truth inside the 95 % interval of a pinned parameter: "
                   f"{', '.join(inside) or 'none'}"
                   + (f"; outside: {', '.join(outside)}" if outside else ""))
    return out


# the joint calibrator's note per pinned parameter (pipelines.calibrate.surrogate: the
# observables whose Fisher information at the estimate pins it, alone or jointly)
_GP_PINNED = re.compile(r"^gp: (?P<name>\w+) = \S+ \+- \S+ pinned by (?P<by>.+)$")


def pinned_by(result, campaign=None) -> dict:
    """{parameter: the observable(s) that pinned it} for the pinned parameters of ``result``.
    The joint calibrator (method ``gp``) names them itself, from each observable's Fisher
    information at the estimate, in each estimate's ``pinned_by`` (calibration.json; also
    ``tables/gp_pinned_by.csv``); the sequential campaign records the lab value the
    parameter's step inverted or optimised (``pipelines.calibrate.sequential.fill_pinned_by``),
    and a result written before it did is filled from the steps of ``campaign`` (a path, a
    dict or None for ``pipelines/data/campaign_dem.toml``)."""
    pars = result.parameters
    # the calibrator's own record (ParamEstimate.pinned_by, calibration.json "pinned_by")
    found = {n: p.pinned_by for n, p in pars.items()
             if p.pinned_by_data and getattr(p, "pinned_by", "")}
    if found or result.method == "gp":
        if not found:       # a result from before the field: the calibrator's notes
            for w in result.warnings:
                m = _GP_PINNED.match(w)
                if m and m["name"] in pars and pars[m["name"]].pinned_by_data:
                    found[m["name"]] = m["by"]
        return found
    # a sequential result written before the calibrator recorded it: its steps, as the
    # calibrator records them now (pipelines.calibrate.sequential.fill_pinned_by)
    import copy

    from pipelines import calibration as C
    from pipelines.calibrate.sequential import fill_pinned_by
    from pipelines.campaign import load_campaign
    filled = copy.deepcopy(result)
    fill_pinned_by(filled, load_campaign(
        campaign if campaign is not None else C.default_campaign(), quick=True))
    found = {n: p.pinned_by for n, p in filled.parameters.items() if p.pinned_by}
    return found


def strobe_runs(lab: Path) -> list[str]:
    """Throw runs filmed as one multi-exposure photo (``fps`` blank: no frame times)."""
    with (lab / "runs.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    return [r["run_id"] for r in rows
            if r.get("test") == "throw" and not (r.get("fps") or "").strip()]


def _compare(lab: Path, out: Path) -> int:
    from pipelines.comparison import compare_folder, summary_lines
    c = compare_folder(lab, out / "calibration.json", out, report=False)
    print("\n".join(summary_lines(c, 0.01)))
    return 0


def _diagnose(lab: Path, out: Path) -> int:
    from pipelines.diagnosis import diagnose_folder, ranking_lines
    d, model, rep = diagnose_folder(lab, out / "calibration.json", out, report=False,
                                    progress=lambda s: print("  " + s, flush=True))
    print("\n".join(ranking_lines(d, model, rep)))
    return 0


_STAGES = {"compare": _compare, "diagnose": _diagnose}


def _model_stage(name: str, lab: Path, out: Path, state: dict):
    """Compare or diagnose on the lab; if the stage fails and the lab has strobe-photo throws
    (points without times, which the flight replay cannot use), once more on the lab without
    them, saying so."""
    rc = _safe(name, _STAGES[name], state["lab"], out)
    if rc == 3 and state["lab"] == lab:
        strobe = strobe_runs(lab)
        if strobe:
            with (lab / "runs.csv").open(newline="") as f:
                ids = [r["run_id"] for r in csv.DictReader(f) if r["run_id"] not in strobe]
            state["lab"] = tiny_lab(lab, out / "lab_without_strobe", tuple(ids))
            print(f"retrying kg {name} without the strobe-photo throw(s) {', '.join(strobe)} "
                  f"(points without frame times): lab {state['lab']}")
            rc = _safe(name, _STAGES[name], state["lab"], out)
    if rc != 0:
        print(f"kg {name}: section skipped; the report shows it as missing")
    return rc


def _safe(name, fn, *a):
    """A later stage that fails (a bug or a lab it cannot use) must not lose the report: print
    the error and go on; the report shows that section as missing."""
    try:
        return fn(*a)
    except UserError as exc:
        print(f"skipped: {exc}")
        return 2
    except Exception as exc:          # noqa: BLE001 - a bug in a later stage: keep the report
        import traceback
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"kg {name} failed ({type(exc).__name__}: {exc}; at "
              f"{Path(tb.filename).name}:{tb.lineno})")
        return 3
