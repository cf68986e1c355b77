#!/usr/bin/env python3
"""Stacking at the paper's calibrated set with the two rolling-friction models.

Quick piles (``kgsim.experiments.pile.QUICK``: the paper's bench, 200 stalks, 0.25 T_R) at
stalk-stalk csf 0.393, crf 0.072 and stalk-steel crf 0.144 (the other three the paper's),
CDT (EDEM type A) and EPSD (type C) rolling friction, on the same filled funnels (seeds), each
pile measured as the stacking step measures it: ``angle_views_mean_deg`` (the mean over the
views' photos of each photo's flank mean) and the front view's angle.

    python3 bench/pile_rolling_models.py --seeds 0-3

Last line: mean angle per model and the paper's simulated 26.91 / bench 26.22 deg.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kgsim.experiments import Params  # noqa: E402
from kgsim.experiments.pile import QUICK, run_pile  # noqa: E402

PAPER_SIM_DEG, PAPER_BENCH_DEG = 26.91, 26.22


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-3", help="a-b or comma list")
    ap.add_argument("--models", default="cdt,epsd")
    a = ap.parse_args()
    if "-" in a.seeds:
        lo, hi = (int(x) for x in a.seeds.split("-"))
        seeds = list(range(lo, hi + 1))
    else:
        seeds = [int(x) for x in a.seeds.split(",")]
    res = {}
    print("| rolling | seed | views mean (deg) | front view L / R (deg) | at rest | drift after rest (mm) | funnel empty (s) | run (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for m in a.models.split(","):
        for s in seeds:
            p = Params(stalk_stalk_csf=0.393, stalk_stalk_crf=0.072, stalk_steel_crf=0.144,
                       rolling_model=m)
            t0 = time.perf_counter()
            r = run_pile(QUICK, p, seed=s)
            wall = time.perf_counter() - t0
            if not r:
                print(f"| {m} | {s} | failed: {r.message} | | | | | {wall:.0f} |")
                continue
            pr = r.provenance
            v = float(pr["angle_views_mean_deg"])
            res.setdefault(m, []).append(v)
            print(f"| {m} | {s} | {v:.2f} | {r.angle_left_deg:.1f} / {r.angle_right_deg:.1f} | "
                  f"{pr['at_rest']} | {pr['drift_after_rest_mm']:.2f} | "
                  f"{pr['funnel_empty_s']:.2f} | {wall:.0f} |", flush=True)
    parts = []
    for m, vs in res.items():
        sd = statistics.stdev(vs) if len(vs) > 1 else float("nan")
        parts.append(f"{m}_mean_deg={statistics.mean(vs):.2f} {m}_sd_deg={sd:.2f} {m}_n={len(vs)}")
    print(" ".join(parts) + f" paper_sim_deg={PAPER_SIM_DEG} paper_bench_deg={PAPER_BENCH_DEG}")


if __name__ == "__main__":
    main()
