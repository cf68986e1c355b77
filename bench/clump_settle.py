#!/usr/bin/env python3
"""Clump benchmark: paper stalks (the 6:15:3:7 small:medium:large:semi mix of multi-sphere
templates) settling in a steel box, on kgsim's general engine (``kgsim.Scene``).

    python3 bench/clump_settle.py                      # 2,000 stalks, 0.02 s simulated
    python3 bench/clump_settle.py --bodies 500 --sim-time 0.005

The stalks are inserted without overlap by ``kgsim.factory.Factory`` (seeded, random
orientation) in a 0.3 m x 0.3 m box of planes and fall and settle under gravity; the time step
is the Scene's default (0.15 of the Rayleigh time of the smallest sphere).  Compilation and
insertion are excluded from the timing.  As a reference run in the same script, the sphere fast
path times the LIGGGHTS pour problem with about as many spheres, so the cost per sphere-step of
clumps (quaternion integration, per-body force sums, the general contact pipeline) is printed as
a ratio to that of plain spheres.

Last line: ``sim_seconds_per_wall_hour=<value> ...`` for the stalk box.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def busy_s() -> float:
    """Busy CPU seconds of the whole machine (/proc/stat), as run_liggghts.sh counts them."""
    from kgsim.sysload import busy_cpu_s
    return busy_cpu_s()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bodies", type=int, default=2000)
    ap.add_argument("--sim-time", type=float, default=0.02, help="simulated seconds to time")
    ap.add_argument("--height", type=float, default=0.75, help="top of the insertion region [m]")
    ap.add_argument("--pre-time", type=float, default=0.1,
                    help="simulated seconds run before the timed window (not timed), so that the "
                         "window is in the settling, contact-rich phase")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2,
                    help="numba threads of the general engine's force loop (default 2: two cores)")
    ap.add_argument("--no-reference", action="store_true", help="skip the fast-path reference")
    args = ap.parse_args()

    import numba

    from kgsim import Scene, paper_materials, paper_templates
    from kgsim.factory import Factory
    from kgsim.geometry import box_planes

    half = 0.15
    sc = Scene(paper_materials(), threads=args.threads)
    for p in box_planes((-half, -half, 0.0), (half, half, 1.0), open_top=True):
        sc.add_wall(p)
    templates = list(paper_templates().values())
    fac = Factory(templates, lo=(-half, -half, 0.0), hi=(half, half, args.height),
                  seed=args.seed)
    t0 = time.perf_counter()
    fac.insert(sc, args.bodies)
    t_ins = time.perf_counter() - t0
    nsph = sc.n_spheres
    t0 = time.perf_counter()
    sc.run_steps(2)                    # compile / load the generated step loop
    t_comp = time.perf_counter() - t0
    dt = sc.dt
    pre = int(round(args.pre_time / dt))
    t0 = time.perf_counter()
    if pre > 0:
        sc.run_steps(pre)
    t_pre = time.perf_counter() - t0
    c_start = sc.n_contacts()
    steps = max(1, int(round(args.sim_time / dt)))
    b0, c0, w0 = busy_s(), time.process_time(), time.perf_counter()
    sc.run_steps(steps)
    wall = time.perf_counter() - w0
    own = time.process_time() - c0
    other = max(0.0, busy_s() - b0 - own)
    sim = steps * dt
    rate = sim / wall * 3600.0
    us_ss = 1e6 * wall / (nsph * steps)
    counts = {t.name: 0 for t in templates}
    for name in sc.body_templates():
        counts[name] = counts.get(name, 0) + 1
    print(f"# {args.bodies} stalks ({', '.join(f'{k} {v}' for k, v in counts.items())}), "
          f"{nsph} spheres; dt {dt:.3g} s; insertion {t_ins:.1f} s, compile/cache {t_comp:.1f} s")
    print(f"# general engine: {steps} steps = {sim:.4g} s simulated in {wall:.1f} s wall "
          f"(own CPU {own:.1f} s, other processes {other:.1f} s, engine threads "
          f"{args.threads}, numba threads {numba.get_num_threads()}); {us_ss:.3f} us per sphere-step; "
          f"contacts {c_start} at the start of the window (after {pre} untimed steps, "
          f"{t_pre:.0f} s), {sc.n_contacts()} at its end")
    ratio = float("nan")
    if not args.no_reference:
        from kgsim.fastpath import run_pour
        ref = run_pour(nsph, max(200, min(2000, steps)), threads=1)
        ratio = us_ss / ref.us_per_sphere_step
        print(f"# reference: sphere fast path, pour of {nsph} spheres, {ref.steps} steps, "
              f"1 thread: {ref.us_per_sphere_step:.3f} us per sphere-step -> clumps cost "
              f"{ratio:.1f} x per sphere-step")
    print(f"sim_seconds_per_wall_hour={rate:.4g} threads={args.threads} bodies={args.bodies} spheres={nsph} "
          f"us_per_sphere_step={us_ss:.4f} ratio_to_fastpath={ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
