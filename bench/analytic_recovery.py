"""Parameter recovery on the analytic bench: the tables of docs/campaign.md.

The lab is ``pipelines.campaign.analytic.synthetic_lab`` (5 noisy repeats per target of the
paper's Eq. 2, 4, 5 stand-in at the paper's calibrated set); ``run_campaign`` calibrates it
with the analytic bench as the simulator (seconds, no DEM). Per calibrator it prints each
parameter's truth, value, uncertainty and whether the data pin it, and on the last line the
runs and the largest error of the swept three (or of all six with ``--observables``), with
the CPU other processes used.

    python3 bench/analytic_recovery.py                   # sequential and joint, full campaign
    python3 bench/analytic_recovery.py --quick           # the quick campaign
    python3 bench/analytic_recovery.py --observables discharge   # + the funnel's emptying time
    python3 bench/analytic_recovery.py --seed 10001      # another synthetic lab
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the quick campaign")
    ap.add_argument("--seed", type=int, default=10_000, help="the synthetic lab's noise seed")
    ap.add_argument("--calibrators", default="sequential,joint",
                    help="comma-separated (default sequential,joint)")
    ap.add_argument("--observables", choices=("paper", "discharge"), default="paper",
                    help="discharge: the funnel's emptying time as a second pile observable "
                         "(joint only)")
    a = ap.parse_args()
    from kgsim.sysload import busy_cpu_s
    from pipelines.campaign import run_campaign
    from pipelines.campaign.analytic import PAPER_TARGETS, AnalyticBench, synthetic_lab
    from pipelines.paper import CALIBRATED, PARAMETER_NAMES

    targets = PAPER_TARGETS
    cals = a.calibrators.split(",")
    if a.observables == "discharge":
        targets = PAPER_TARGETS + [("pile", "discharge_time_s", {})]
        cals = ["joint"]
    b0, c0 = busy_cpu_s(), sum(os.times()[:4])
    with tempfile.TemporaryDirectory() as out:
        res = run_campaign(synthetic_lab(targets=targets, seed=a.seed), AnalyticBench(), None,
                           out, quick=a.quick, workers=0, progress=False, calibrators=cals)
    results = {res.method: res, **getattr(res, "others", {})}
    swept = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr")
    names = PARAMETER_NAMES if a.observables == "discharge" else swept
    last = []
    for m, r in results.items():
        print(f"{m}: {r.n_simulations} runs (P: pinned by data)")
        for n in PARAMETER_NAMES:
            p = r.parameters[n]
            print(f"  {n:16s} truth {CALIBRATED[n]:.3f}  {p.value:.3f} +/- {p.uncertainty:.3f}"
                  f"{' P' if p.pinned_by_data else ''}")
        worst = max(abs(r.parameters[n].value - CALIBRATED[n]) for n in names)
        last.append(f"{m}_runs={r.n_simulations} {m}_max_err={worst:.4f}")
    own = sum(os.times()[:4]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"analytic_recovery seed={a.seed} quick={a.quick} observables={a.observables} "
          + " ".join(last) + f" other_cpu_s={other:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
