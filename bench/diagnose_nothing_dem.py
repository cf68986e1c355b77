"""kg diagnose on DEM-made labs with nothing missing, over many seeds: how often it says
``nothing_missing`` (issue: at least 19 of 20).

Each lab is ``pipelines.render_lab.hidden.dem_measurement_lab`` with no hidden effect: throws
at 400-700 rpm flown by the DEM's flight (``kgsim.experiments.fly``) and, with ``--bounce``,
drops from 100-600 mm through the DEM bounce test, seen at the measurement level by a camera
(pixel noise, the vision's distance), with the paper's calibrated parameters, which made
them. Each seed draws its own launch states, noise and camera frame phase. The last line is
the figure (the count of nothing_missing), with the CPU other processes used
(``kgsim.sysload``).

    PYTHONPATH=$PWD python3 bench/diagnose_nothing_dem.py [--seeds 20] [--bounce]
"""
from __future__ import annotations

import argparse
import os
import sys
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first", type=int, default=300, help="the first seed")
    ap.add_argument("--bounce", action="store_true", help="bounces too (DEM impacts: slower)")
    a = ap.parse_args(argv)
    from kgsim.experiments import Params
    from kgsim.sysload import busy_cpu_s
    from pipelines.diagnosis import run_diagnosis
    from pipelines.render_lab.hidden import dem_measurement_lab

    b0, c0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    tests = ("throw", "bounce") if a.bounce else ("throw",)
    got = []
    for seed in range(a.first, a.first + a.seeds):
        table, traj, _ = dem_measurement_lab(None, seed, tests=tests, throws_per_rpm=2,
                                             heights=(100, 350, 600), bounces_per_height=2)
        d = run_diagnosis(table, traj, Params())[0]
        got.append(d.status)
        best = d.ranked[0] if d.ranked else None
        print(f"seed {seed}: {d.status:<16} {len(table)} runs"
              + (f"; best {best['effect']} dBIC {best['delta_bic']:+.1f}" if best else ""),
              flush=True)
    own = (time.process_time() - c0) + sum(os.times()[2:4])
    other = max(0.0, busy_cpu_s() - b0 - own)
    n = got.count("nothing_missing")
    print(f"DEM-made labs with nothing missing: nothing_missing in {n} of {len(got)} "
          f"({'meets' if n >= 0.95 * len(got) else 'MISSES'} the 19-of-20 target; "
          f"{time.perf_counter() - t0:.0f} s; other processes used {other:.0f} CPU s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
