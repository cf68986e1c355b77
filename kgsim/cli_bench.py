"""``kg bench dem``: time the LIGGGHTS pour problem on the sphere fast path.

Runs exactly the problem of ``bench/liggghts_ref/README.md`` (lattice, trim, closed-form initial
velocities, r = 4.5 mm, stalk/steel materials, 0.3 m box, dt = 2e-5 s, skin 0.5 r), prints
LIGGGHTS' thermo columns every 5000 steps and, on its last line, ``sphere_steps_per_s=<value>``
(N * steps / wall seconds of the stepping loop; compilation and set-up excluded).
"""
from __future__ import annotations

import argparse
import time

from kgvision.errors import UserError

HELP = "benchmark the DEM engine on the LIGGGHTS pour problem (prints sphere_steps_per_s)"
EXAMPLE = "kg bench dem --n 20000 --steps 20000 --threads 2"


def _positive(name: str):
    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a whole number, got {text!r}")
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name}: expected >= 1, got {v}")
        return v
    return conv


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("what", choices=["dem"], help="the benchmark to run")
    parser.add_argument("--n", type=_positive("--n"), default=20000,
                        help="number of spheres (default 20000)")
    parser.add_argument("--steps", type=_positive("--steps"), default=20000,
                        help="time steps of 2e-5 s (default 20000)")
    parser.add_argument("--threads", type=_positive("--threads"), default=None,
                        help="numba threads (default: numba's default, all cores)")
    parser.add_argument("--every", type=_positive("--every"), default=5000,
                        help="print KE, contacts x2 and z of centre of mass every this many steps")


def run(args: argparse.Namespace) -> int:
    if args.what != "dem":
        raise UserError(f"kg bench: unknown benchmark {args.what!r}; expected 'dem'")
    t0 = time.perf_counter()
    from kgsim.fastpath import active_layer, run_pour, warm_up
    t_import = time.perf_counter() - t0
    t_compile = warm_up()
    res = run_pour(args.n, args.steps, threads=args.threads, every=args.every)
    print(f"# kgsim fast path: import {t_import:.2f} s, compile/cache load {t_compile:.2f} s, "
          f"set-up {res.setup_s:.2f} s, threading layer {active_layer()}, "
          f"threads {res.threads}")
    print(f"{'step':>8} {'KE_J':>12} {'contacts_x2':>12} {'zcm_m':>10}")
    for row in res.rows:
        print(f"{row.step:>8d} {row.ke_J:>12.4g} {row.contacts_x2:>12d} {row.zcm_m:>10.5f}")
    print(f"# N={res.n} steps={res.steps} wall_s={res.wall_s:.6f} "
          f"us_per_sphere_step={res.us_per_sphere_step:.4f} rebuilds={res.rebuilds}")
    print(f"sphere_steps_per_s={res.sphere_steps_per_s:.6g}")
    return 0
