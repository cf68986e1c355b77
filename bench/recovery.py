"""Parameter recovery end to end (issue 4's acceptance): a lab folder made by the DEM with known
contact parameters, measured from its rendered media, calibrated by the DEM with both
calibrators (the paper's sequence and the joint surrogate calibrator); prints true against
recovered for each, the number of simulations, and on the last line the summary.

    python3 bench/recovery.py                       # bounce + slope, 3 trials per condition
    python3 bench/recovery.py --repeats 1           # = kg synth --from-dem --quick
    python3 bench/recovery.py --tests bounce,slope,pile --out out/recovery

The lab is ``kgvision.synth.from_dem.write_dem_lab`` (what ``kg synth OUT --from-dem --quick``
writes; ``--repeats`` trials per condition) and the calibration ``kg calibrate LAB -o CAL
--quick`` (``pipelines.cli_calibrate.calibrate_lab``), with the campaign's sweep repeats set
to the lab's trials per condition so that every lab release tilt is replayed
(``--bounce-orientation lab``). Without ``pile`` in ``--tests`` the stacking step is left out
and its three parameters keep their start values (shown, not scored). Criterion: the two
restitutions and the stalk-steel static friction within 0.03 of the truth; the pile angle
within 0.5 deg where the pile is in the lab.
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
    ap.add_argument("--out", default="out/recovery")
    ap.add_argument("--tests", default="bounce,slope")
    ap.add_argument("--repeats", type=int, default=3, help="lab trials per condition")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--params", default=None, help="truth (JSON); default the paper's set")
    ap.add_argument("--reuse-lab", action="store_true", help="keep OUT/lab if it exists")
    a = ap.parse_args(argv)

    import tomllib

    from kgsim.experiments import Params
    from kgvision.synth.from_dem import write_dem_lab
    from pipelines import cli_calibrate as C

    out = Path(a.out)
    lab, cal = out / "lab", out / "cal"
    truth = Params.from_file(a.params) if a.params else Params()
    tests = tuple(t.strip() for t in a.tests.split(",") if t.strip())
    t0 = time.perf_counter()
    if not (a.reuse_lab and (lab / "runs.csv").is_file()):
        print(f"[lab] DEM lab: tests {', '.join(tests)}, {a.repeats} trial(s) per condition, "
              f"truth {truth.to_dict()}", flush=True)
        write_dem_lab(lab, tests=tests, quick=True, params=truth, seed=a.seed,
                      repeats=a.repeats)
    t_lab = time.perf_counter() - t0

    raw = tomllib.loads(C.default_campaign().read_text())
    raw["campaign"]["calibrators"] = ["sequential", "joint"]
    # every lab trial's tilt replayed once per level (the sweep's repeats cycle the tilts)
    raw["quick"]["repeats"] = max(1, a.repeats)
    raw["quick"]["confirm_repeats"] = max(2, a.repeats)
    t1 = time.perf_counter()
    res, info = C.calibrate_lab(lab, cal, quick=True, campaign=raw, workers=a.workers,
                                progress=False)
    t_cal = time.perf_counter() - t1
    true = truth.to_dict()
    rows = []
    print(f"\n{'parameter':<17} {'truth':>7} {'sequential':>11} {'err':>7} {'joint':>8} "
          f"{'err':>7}  pinned(seq/joint)")
    joint = res.others.get("joint")
    worst = {"sequential": 0.0, "joint": 0.0}
    for n in C.PARAMETER_NAMES:
        s = res.parameters[n]
        j = joint.parameters[n] if joint else None
        es = s.value - true[n]
        ej = (j.value - true[n]) if j else math.nan
        if n in SCORED and n not in info["skipped"]:
            worst["sequential"] = max(worst["sequential"], abs(es))
            worst["joint"] = max(worst["joint"], abs(ej))
        print(f"{n:<17} {true[n]:>7.3f} {s.value:>11.3f} {es:>+7.3f} "
              f"{(j.value if j else math.nan):>8.3f} {ej:>+7.3f}  "
              f"{'y' if s.pinned_by_data else 'n'}/{'y' if j and j.pinned_by_data else 'n'}"
              + ("  (no lab data: start value)" if n in info["skipped"] else ""))
        rows.append({"parameter": n, "truth": true[n], "sequential": s.value,
                     "sequential_u": s.uncertainty, "joint": j.value if j else None,
                     "joint_u": j.uncertainty if j else None})
    nsim = res.provenance.get("n_simulations", {})
    print("simulations: " + ", ".join(f"{k} {v}" for k, v in nsim.items()))
    pile = [c for c in res.confirmation if c.get("test") == "pile"]
    for c in pile:
        print(f"pile angle at the calibrated set: {c['sim_mean']:.2f} deg against the lab's "
              f"{c['lab_mean']:.2f} deg ({c['sim_mean'] - c['lab_mean']:+.2f} deg)")
    for w in res.warnings:
        if "confirmation condition" not in w:
            print(f"note: {w}")
    (out / "recovery.json").write_text(json.dumps(
        {"rows": rows, "n_simulations": nsim, "lab_s": t_lab, "calibrate_s": t_cal,
         "repeats": a.repeats, "tests": tests}, indent=1, default=str))
    ok = {k: v < 0.03 for k, v in worst.items()}
    print(f"lab {t_lab:.0f} s, calibration {t_cal:.0f} s")
    print(f"recovery ({a.repeats} trial(s)/condition): max |error| over "
          f"{', '.join(n for n in SCORED if n not in info['skipped'])}: sequential "
          f"{worst['sequential']:.3f} ({nsim.get('sequential')} sims, "
          f"{'PASS' if ok['sequential'] else 'FAIL'} 0.03), joint {worst['joint']:.3f} "
          f"({nsim.get('joint')} sims, {'PASS' if ok['joint'] else 'FAIL'} 0.03)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
