"""Machine load from /proc/stat, without importing numba (benchmark parents use it, and
importing kgsim.fastpath would choose the OpenMP wait policy for their child processes)."""
from __future__ import annotations

import os


def busy_cpu_s() -> float:
    """Busy CPU seconds of the whole machine since boot (Linux /proc/stat: user nice system
    irq softirq steal, as bench/liggghts_ref/run_liggghts.sh counts them), or nan.
    Benchmarks difference it to see what other processes used during a run."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v[k] for k in (0, 1, 2, 5, 6, 7)) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")
