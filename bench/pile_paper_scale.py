"""One paper-scale stacking run (200 stalks, fixed funnel 75 mm above the plate): time, size,
what the time goes to, and the angle.

    PYTHONPATH=. python bench/pile_paper_scale.py seed=1 csf=0.65 crf=0.2 scrf=0.35 skin=3

Prints the run's counts (spheres, steps, step size, neighbour-list rebuilds), the wall time of
filling (cached per seed) and of discharge + rest, and on the last line the pile angle (deg).
At most two of these should run on the shared two-core machine (each takes minutes).
"""
from __future__ import annotations

import dataclasses
import sys
import time

from kgsim.experiments import Params
from kgsim.experiments.pile import PileConfig, run_pile


def main(argv):
    kv = dict(a.split("=", 1) for a in argv)
    c = dataclasses.replace(PileConfig(), skin_mm=float(kv.get("skin", 0.0)))
    p = Params(stalk_stalk_csf=float(kv.get("csf", 0.393)),
               stalk_stalk_crf=float(kv.get("crf", 0.072)),
               stalk_steel_crf=float(kv.get("scrf", 0.144)),
               rolling_model=kv.get("rolling", "cdt"))
    t0 = time.perf_counter()
    r = run_pile(c, p, seed=int(kv.get("seed", 0)))
    wall = time.perf_counter() - t0
    if not r:
        print("FAILED", r)
        print("nan")
        return
    pr = r.provenance
    eng = pr["engine"]
    print(f"{kv}: {pr['n_stalks']} stalks, {pr['n_spheres']} spheres, {eng['steps']} steps of "
          f"{eng['dt_s'] * 1e6:.2f} us, {pr['n_rebuilds']} neighbour-list rebuilds, simulated {pr['sim_time_s']:.2f} s; fill "
          f"{pr['fill_s']:.0f} s (cached: {pr['fill_cached']}), discharge + rest + check "
          f"{pr['run_s']:.0f} s ({pr['run_s'] / eng['steps'] * 1e3:.2f} ms/step), wall {wall:.0f} s")
    print(f"angle {r.angle_deg:.2f} (u {r.angle_deg_u:.2f}; L {r.angle_left_deg:.1f} R "
          f"{r.angle_right_deg:.1f}); views mean {pr['angle_views_mean_deg']:.2f}; top "
          f"{max(r.profile_h):.0f} mm; funnel empty {pr['funnel_empty_s']:.2f} s; at rest "
          f"{pr['at_rest']}; drift {pr['drift_after_rest_mm']:.2f} mm; flags {r.flags}")
    print(f"{r.angle_deg:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
