"""The general engine (``kgsim.Scene``, not the fast path) on the LIGGGHTS pour problem: the
cross-check table of docs/kgsim.md.

The pour of ``bench/liggghts_ref/README.md`` (the same lattice, trim and initial velocities as
``kgsim.fastpath.pour``, a box of planes, dt = 2e-5 s, skin 0.5 r, CDT), one thread. Prints at
every 5,000 steps the translational kinetic energy (LIGGGHTS' thermo ``ke``; with rotation in
brackets), twice the sphere-sphere contacts and the height of the centre of mass beside the
README's LIGGGHTS 3.8.0 values for N = 5,000, and on the last line the largest relative
differences of bed height and contact count, the CPU per sphere-step and the CPU other
processes used.

    python3 bench/engine_pour.py [--steps 20000]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

# bench/liggghts_ref/README.md, N = 5,000, 1 process: step -> (ke J, contacts x2, z_cm m)
LIGGGHTS_5K = {0: (0.390, 0, 0.0277), 5000: (0.0181, 10138, 0.0216),
               10000: (2.3e-4, 18944, 0.0204), 15000: (1.8e-5, 20226, 0.0203),
               20000: (5.2e-6, 20418, 0.0203)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps (default 20000 = 0.4 s)")
    a = ap.parse_args()
    from kgsim import Scene, paper_materials, sphere_template
    from kgsim.fastpath import pour_initial_state
    from kgsim.fastpath.pour import RADIUS
    from kgsim.geometry import box_planes
    from kgsim.sysload import busy_cpu_s

    n = 5000
    pos, vel = pour_initial_state(n)
    sc = Scene(paper_materials(), dt=2e-5, skin=0.5 * RADIUS)
    for p in box_planes((-0.15, -0.15, 0.0), (0.15, 0.15, 1.0)):
        sc.add_wall(p)
    sc.add_bodies(sphere_template(RADIUS), pos, velocities=vel)
    sc.run_steps(1)                       # compile (or load from the cache) outside the timing
    print("| step | KE [J] kgsim / LIGGGHTS (kgsim incl. rotation) | contacts x2 kgsim / LIGGGHTS "
          "| z_cm [m] kgsim / LIGGGHTS |")
    print("| --- | --- | --- | --- |")
    dz = dc = 0.0
    cpu = 0.0
    b0, c0 = busy_cpu_s(), sum(os.times()[:4])
    done = 1
    for mark in range(5000, a.steps + 1, 5000):
        t0 = time.process_time()
        sc.run_steps(mark - done)
        cpu += time.process_time() - t0
        done = mark
        ke, ker = sc.kinetic_energy(rotation=False), sc.kinetic_energy()
        c2, z = 2 * sc.n_contacts(), float(sc.positions[:, 2].mean())
        ref = LIGGGHTS_5K.get(mark)
        if ref:
            dz = max(dz, abs(z / ref[2] - 1))
            dc = max(dc, abs(c2 / ref[1] - 1))
            print(f"| {mark:,} | {ke:.3g} / {ref[0]:.3g} ({ker:.3g}) | {c2:,} / {ref[1]:,} "
                  f"| {z:.4f} / {ref[2]:.4f} |")
        else:
            print(f"| {mark:,} | {ke:.3g} ({ker:.3g}) | {c2:,} | {z:.4f} |")
    own = sum(os.times()[:4]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"engine_pour n={n} steps={done} zcm_max_rel_diff={100 * dz:.2f}% "
          f"contacts_max_rel_diff={100 * dc:.2f}% us_cpu_per_sphere_step="
          f"{1e6 * cpu / (n * max(1, done - 1)):.3f} other_cpu_s={other:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
