"""Pick numba's threading layer before any parallel kernel runs.

Measured here (docs/benchmarks.md, NUMBA_NOTES): a parallel region costs ~20 us with TBB,
~150 us with workqueue and much less with OpenMP, and the step loop opens two regions per
step, so OpenMP is asked for explicitly when numba has it.
"""
from __future__ import annotations

import os

import numba


def _omp_available() -> bool:
    try:
        import numba.np.ufunc.omppool  # noqa: F401
    except ImportError:
        return False
    return True


def select_layer() -> str:
    """Set ``numba.config.THREADING_LAYER`` to 'omp' if available (unless the user chose).

    Also asks OpenMP for passive waiting (unless OMP_WAIT_POLICY is set): on this shared 2-core
    machine, with other jobs running, spinning threads made a 2-thread 5k pour 8-15 times slower
    than one thread (5,000 steps: 26.7 s spinning vs 1.9-5.7 s passive vs 3.1 s on one thread),
    because a spinning thread holds the core its partner needs.  It must be set before libgomp
    is loaded, i.e. before the omppool import below.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if "NUMBA_THREADING_LAYER" not in os.environ and _omp_available():
        numba.config.THREADING_LAYER = "omp"
    return str(numba.config.THREADING_LAYER)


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
