"""The engine's rebound ratio against the time steps per Hertz contact: the table of
docs/kgsim.md.

One stalk sphere (r = 4.5 mm) on the steel plate at 2.62 m/s (the LIGGGHTS bounce check's
impact speed), no gravity, through ``kgsim.validation.impact`` (the general engine), against
the dimensional ODE of the same contact law (``kgsim.validation.ode_reference``). Prints the
table, and on the last line the largest relative deficit |ratio / e - 1| at 16 and at 250
steps per contact, with the CPU other processes used.

    python3 bench/restitution_steps.py [--e 0.3 0.5 0.523 0.656 0.7 0.9] [--steps 10 16 25 50 100 250]
"""
from __future__ import annotations

import argparse
import os
import sys


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--e", type=float, nargs="+", default=[0.3, 0.5, 0.523, 0.656, 0.7, 0.9],
                    help="input restitution coefficients")
    ap.add_argument("--steps", type=float, nargs="+", default=[10, 16, 25, 50, 100, 250],
                    help="time steps per Hertz contact duration")
    ap.add_argument("--v0", type=float, default=2.62, help="impact speed, m/s (default 2.62)")
    a = ap.parse_args()
    from kgsim.sysload import busy_cpu_s
    from kgsim.validation import impact

    b0, c0 = busy_cpu_s(), sum(os.times()[:4])
    print("| input e | ODE | " + " | ".join(f"{s:g}" for s in a.steps) + " steps/contact |")
    print("| --- " * (len(a.steps) + 2) + "|")
    worst = {s: 0.0 for s in a.steps}
    for e in a.e:
        row, ode = [], None
        for s in a.steps:
            r = impact(e, "plate", v0=a.v0, steps_per_contact=s)
            ode = r["ode_ratio"]
            row.append(f"{r['ratio']:.4f}")
            worst[s] = max(worst[s], abs(r["ratio"] / e - 1))
        print(f"| {e:g} | {ode:.6f} | " + " | ".join(row) + " |")
    own = sum(os.times()[:4]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    parts = " ".join(f"max_deficit_{s:g}={100 * worst[s]:.2f}%" for s in (16, 250) if s in worst)
    print(f"restitution_steps v0={a.v0} {parts} other_cpu_s={other:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
