"""``kg demo`` timed: the figures the README quotes for the demo on the embedded sample.

Runs ``pipelines.demo.run_demo`` (what ``kg demo -o OUT`` runs; ``--tiny`` for the two-run
subset) into a temporary folder (or ``--out``) and prints what the demo prints (the six
parameters beside the truth, the confirmation), then the time of each stage
(``pipelines.demo.stage_table``: wall and CPU of measure, calibrate (its simulations and the
worker time without a run), verify, compare, diagnose, report), calibration.json's sha256,
and on the last line the wall time, the CPU time of this process and its workers, and the
CPU that other processes used meanwhile.

    python3 bench/demo_run.py [--tiny] [--workers N] [--out OUT]
"""
from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default=None, help="output folder kept (default: a temporary one)")
    a = ap.parse_args()
    from kgsim.sysload import busy_cpu_s
    from pipelines.demo import run_demo, stage_table

    b0, t0 = busy_cpu_s(), time.perf_counter()
    c0 = sum(os.times()[:4])
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.out or tmp)
        run_demo(out, tiny=a.tiny, workers=a.workers, progress=False)
        wall = time.perf_counter() - t0
        own = sum(os.times()[:4]) - c0
        other = max(0.0, busy_cpu_s() - b0 - own)
        print("\n" + "\n".join(stage_table(out)))
        cal = out / "calibration.json"
        if cal.is_file():
            print(f"calibration.json sha256 {hashlib.sha256(cal.read_bytes()).hexdigest()}")
    print(f"kg demo{' --tiny' if a.tiny else ''}: {wall // 60:.0f} min {wall % 60:.0f} s wall, "
          f"{own / 60:.1f} min CPU (this process and its workers), other processes "
          f"{other:.0f} CPU s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
