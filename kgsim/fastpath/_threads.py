"""Pick numba's threading layer before any parallel kernel runs.

Measured here (docs/benchmarks.md, NUMBA_NOTES): a parallel region costs ~20 us with TBB,
~150 us with workqueue and much less with OpenMP, and the step loop opens two regions per
step, so OpenMP is asked for explicitly when numba has it.
"""
from __future__ import annotations

import os
import time

import numba

from kgsim.sysload import busy_cpu_s


def _omp_available() -> bool:
    try:
        import numba.np.ufunc.omppool  # noqa: F401
    except ImportError:
        return False
    return True


def _busy_cores(sample_s: float = 0.1) -> float:
    """Cores kept busy by all processes over ``sample_s`` seconds, or inf."""
    b0, t0 = busy_cpu_s(), time.perf_counter()
    time.sleep(sample_s)
    b1, t1 = busy_cpu_s(), time.perf_counter()
    v = (b1 - b0) / (t1 - t0)
    return v if v == v else float("inf")


def wait_policy() -> str:
    """How idle OpenMP threads wait between the two parallel regions of every step.

    A region lasts 0.1-1 ms here, so how a thread waits decides the two-thread speed-up.
    Measured on this 2-core machine (5k pour, 5,000 steps, 2 threads; 1 thread took 1.85 s):
    quiet machine, passive (sleep at once) 1.85-2.10 s, bounded spin (GOMP_SPINCOUNT=50000,
    then sleep) 1.01-1.13 s; with one other busy process, passive 0.48 s and bounded spin 1.27 s
    for 2,000 steps (1 thread: 0.38 s): a spinning thread holds the core its partner needs.
    So: bounded spin when other processes use less than half a core at start-up, else passive;
    ``KGSIM_OMP_WAIT=spin|passive`` or the user's own OMP_WAIT_POLICY / GOMP_SPINCOUNT win.
    """
    if "OMP_WAIT_POLICY" in os.environ or "GOMP_SPINCOUNT" in os.environ:
        return "user"
    choice = os.environ.get("KGSIM_OMP_WAIT", "auto").lower()
    if choice not in ("auto", "spin", "passive"):
        choice = "auto"
    if choice == "auto":
        choice = "spin" if _busy_cores() < 0.5 else "passive"
    if choice == "spin":
        os.environ["GOMP_SPINCOUNT"] = "50000"      # libgomp: spin this many polls, then sleep
    else:
        os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    return choice


_POLICY = None


def select_layer() -> str:
    """Set ``numba.config.THREADING_LAYER`` to 'omp' if available (unless the user chose).

    Also sets how OpenMP threads wait (``wait_policy``), which must happen before libgomp is
    loaded, i.e. before the omppool import below.
    """
    global _POLICY
    if _POLICY is None:
        _POLICY = wait_policy()
    if "NUMBA_THREADING_LAYER" not in os.environ and _omp_available():
        numba.config.THREADING_LAYER = "omp"
    return str(numba.config.THREADING_LAYER)


def policy() -> str:
    """The wait policy chosen by ``select_layer`` ('spin', 'passive', 'user' or 'unset')."""
    return _POLICY or "unset"


def active_layer() -> str:
    """The layer that actually runs (valid once a parallel kernel has run)."""
    try:
        return numba.threading_layer()
    except ValueError:
        return "none yet"


def set_threads(threads: int | None) -> int:
    """Set the number of numba threads (None: numba's default) and return it."""
    from kgvision.errors import UserError

    maxt = numba.config.NUMBA_NUM_THREADS
    if threads is None:
        threads = numba.get_num_threads()
    if threads < 1 or threads > maxt:
        raise UserError(f"threads: expected 1..{maxt} (numba's NUMBA_NUM_THREADS), got {threads}")
    numba.set_num_threads(threads)
    return threads
