"""DEM end-to-end recovery of the three bounce/slope parameters:
``kg synth OUT --from-dem --quick --tests bounce,slope`` (the paper's calibrated set unless
``--params``), then ``kg calibrate OUT -o CAL --quick --simulator mixed`` (the paper's
sequence: slope -> stalk_steel_csf, steel bounces -> stalk_steel_cr, stalk-row bounces ->
stalk_stalk_cr), and the joint surrogate calibrator on the same lab (``--calibrators``).
Prints true against recovered with the uncertainty and 95 % interval of each, the number of
simulations, and on the last line the worst error of each calibrator and the criterion (0.03).
(This replaced bench/recovery.py, which ran both calibrators without the paired diagnostic.)

    python3 bench/dem_recovery.py                     # quick lab: 6 steel, 24 stalk-row drops
    python3 bench/dem_recovery.py --stalk-trials 8 --out out/dem_recovery8

What the virtual runs replay: the release tilts the vision reads off the lab's videos
(``--bounce-orientation lab``). What they draw: the drop point on the stalk row (the bench
protocol, ``BounceConfig.aim_sd``) and the slope's placement, from the campaign's own seeds;
the lab's draws come from its own generator (``pipelines.render_lab.from_dem``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCORED = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/dem_recovery")
    ap.add_argument("--seed", type=int, default=0, help="the lab's seed")
    ap.add_argument("--steel-trials", type=int, default=None)
    ap.add_argument("--stalk-trials", type=int, default=None)
    ap.add_argument("--sim-per-tilt", type=int, default=1,
                    help="simulated drops per lab tilt and sweep level (other seeds)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--params", default=None, help="truth (JSON); default the paper's set")
    ap.add_argument("--reuse-lab", action="store_true", help="keep OUT/lab if it exists")
    ap.add_argument("--calibrators", default="sequential,joint",
                    help="sequential (the paper's sequence), joint (the surrogate calibrator of "
                         "all parameters at once) or both (default)")
    ap.add_argument("--tests", default="bounce,slope",
                    help="lab tests (add pile for the stacking step; its three parameters are "
                         "then scored against the pile angle, not the truth)")
    a = ap.parse_args(argv)
    calibrators = [c.strip() for c in a.calibrators.split(",") if c.strip()]
    tests = tuple(t.strip() for t in a.tests.split(",") if t.strip())

    import tomllib

    import pipelines.render_lab.from_dem as FD
    from kgsim.experiments import Params
    from pipelines import calibration as C

    out = Path(a.out)
    lab, cal = out / "lab", out / "cal"
    truth = Params.from_file(a.params) if a.params else Params()
    trials = dict(FD.QUICK_BOUNCE_TRIALS)
    if a.steel_trials:
        trials["steel"] = a.steel_trials
    if a.stalk_trials:
        trials["stalk"] = a.stalk_trials
    t0 = time.perf_counter()
    if not (a.reuse_lab and (lab / "runs.csv").is_file()):
        FD.QUICK_BOUNCE_TRIALS = trials
        print(f"[lab] DEM lab (quick): bounce {trials}, slope x{FD.QUICK_SLOPE_TRIALS}, "
              f"seed {a.seed}", flush=True)
        FD.write_dem_lab(lab, tests=tests, quick=True, params=truth, seed=a.seed)
    t_lab = time.perf_counter() - t0
    raw = tomllib.loads(C.default_campaign().read_text())
    raw["campaign"]["calibrators"] = calibrators
    if a.sim_per_tilt > 1:
        # repeats r cycle the lab's tilts (seed mod n): k * n repeats replay each tilt k times
        for st in raw["steps"]:
            if st["test"] == "bounce":
                n = trials[st["conditions"]["surface"]]
                st["repeats"] = st["confirm_repeats"] = a.sim_per_tilt * n
        raw["quick"].pop("repeats", None)
        raw["quick"].pop("confirm_repeats", None)
    t1 = time.perf_counter()
    res, info = C.calibrate_lab(lab, cal, quick=True, campaign=raw, workers=a.workers,
                                simulator="mixed", progress=False, report=False,
                                overlays=False)
    t_cal = time.perf_counter() - t1
    true = truth.to_dict()
    results = {calibrators[0]: res, **{k: v for k, v in res.others.items() if k in calibrators}}
    worst = {}
    print(f"\n{'calibrator':<11} {'parameter':<16} {'truth':>6} {'recovered':>9} {'error':>7} "
          f"{'u':>6} {'95 % interval':>16}  covers  pinned")
    for name, r in results.items():
        worst[name] = 0.0
        for n in SCORED:
            p = r.parameters[n]
            err = p.value - true[n]
            worst[name] = max(worst[name], abs(err))
            lo, hi = p.interval
            print(f"{name:<11} {n:<16} {true[n]:>6.3f} {p.value:>9.3f} {err:>+7.3f} "
                  f"{p.uncertainty:>6.3f} [{lo:.3f}, {hi:.3f}]  "
                  f"{'yes' if lo <= true[n] <= hi else 'NO':<6}  "
                  f"{'y' if p.pinned_by_data else 'n'}")
    for c in [c for c in res.confirmation if c.get("test") == "pile"]:
        print(f"pile angle at the calibrated set: {c['sim_mean']:.2f} deg against the lab's "
              f"{c['lab_mean']:.2f} deg ({c['sim_mean'] - c['lab_mean']:+.2f} deg)")
    paired = paired_uncertainty(cal, info, res, raw)
    for n, (sd, k, u) in paired.items():
        print(f"paired (diagnostic) {n}: lab - sim at the calibrated value, same tilt: std "
              f"{sd:.2f} mm over {k} pairs -> u {u:.3f}")
    nsim = res.provenance.get("n_simulations", {})
    print("simulations: " + ", ".join(f"{k} {v}" for k, v in nsim.items()))
    for w in res.warnings:
        if "one " in w or "unreliable" in w:
            print(f"note: {w}")
    print(f"lab {t_lab:.0f} s, calibration {t_cal:.0f} s")
    (out / "dem_recovery.json").write_text(json.dumps({
        "truth": {n: true[n] for n in SCORED},
        "recovered": {k: {n: r.parameters[n].to_dict() for n in SCORED}
                      for k, r in results.items()},
        "n_simulations": nsim, "bounce_trials": trials, "tests": list(tests)}, indent=1,
        default=str))
    summary = ", ".join(f"{k} {w:.3f} ({nsim.get(k)} sims, "
                        f"{'met' if w <= 0.03 else 'NOT met'})" for k, w in worst.items())
    print(f"worst |recovered - truth| over {', '.join(SCORED)} (criterion 0.03): {summary}")
    return 0 if all(math.isfinite(w) for w in worst.values()) else 1


def paired_uncertainty(cal: Path, info: dict, res, raw: dict) -> dict:
    """The bounce steps' uncertainty if the pairing were used: each confirmation run (seed
    ``campaign.seed + 1000 + r``) replays lab tilt ``seed mod n`` of its condition, so the
    difference to that lab trial is free of the tilt's spread; ``u = std(d) / sqrt(n) /
    |slope|``. A diagnostic beside the calibrator's unpaired interval, not used by it."""
    import sqlite3

    import numpy as np
    import pandas as pd
    meas = pd.read_csv(cal / "measurements.csv")
    out = {}
    con = sqlite3.connect(f"file:{cal / 'runs.sqlite'}?mode=ro", uri=True)
    # the latest run of each spec (a store reused across code versions holds older keys too)
    latest = {}
    for sp, r, st in con.execute("select spec, result, status from runs where test = 'bounce' "
                                 "order by finished_at"):
        d = json.loads(sp)
        latest[json.dumps([d["conditions"], d["params"], d["seed"]], sort_keys=True)] = (d, r, st)
    con.close()
    rows = [(d, json.loads(r)) for d, r, st in latest.values() if st == "ok"]
    base = int(raw["campaign"].get("seed", 1)) + 1000
    for step, par in (("bounce_steel", "stalk_steel_cr"), ("bounce_stalk", "stalk_stalk_cr")):
        surf = step.split("_")[1]
        p = res.parameters[par]
        lab = meas[(meas["test"] == "bounce") & (meas["surface"] == surf)]
        tilts = [t for s_, h, t in info["tilts"] if s_ == surf]
        if not tilts or len(tilts[0]) != len(lab):
            continue
        n = len(tilts[0])
        h1_lab = lab["H1_mm"].to_numpy()
        d = []
        for sp, r in rows:
            if (sp["conditions"].get("surface") == surf and sp["seed"] >= base
                    and abs(sp["params"][par] - p.value) < 1e-9):
                d.append(h1_lab[int(sp["seed"]) % n] - r["H1_mm"])
        fit = [df for k, df in res.tables.items() if k.endswith(f"_{step}_fit")]
        if len(d) > 1 and fit:
            sd = float(np.std(d, ddof=1))
            out[par] = (sd, len(d), sd / math.sqrt(len(d)) / abs(float(fit[0]["slope"].iloc[0])))
    return out


if __name__ == "__main__":
    sys.exit(main())
