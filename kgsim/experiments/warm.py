"""Compile (or load from numba's cache) every kernel the bench tests call, ahead of the runs.

On cold caches (a new checkout, any edit of the sources: ``kgvision._numba_cache``) the first
run of a bench test in a process compiles the engine's step loop and the kernels around it,
about 40 CPU s. A campaign's worker processes start together, so each compiles the same code
at the same time. ``warm_up`` runs a tiny trial of each test instead (a few stalks for a few
milliseconds, through the same functions with the same argument types as a real run), so
numba compiles once and writes its cache; a process started afterwards only loads it
(``pipelines.campaign.dem.start_warm_up`` runs it beside the lab's measurement). The tiny
trials' records are thrown away: they are not measurements (most are failures: too short).
"""
from __future__ import annotations

import dataclasses
import time

TESTS = ("slope", "bounce", "pile", "throw")


def _tiny(test: str):
    """(run function, config, keyword arguments) of a trial of ``test`` through the quick
    bench's code paths, cut to a few milliseconds."""
    from . import config_for
    from .bounce import run_bounce
    from .pile import run_pile
    from .slope import run_slope
    from .throw import run_throw
    if test == "bounce":
        return [(run_bounce, dataclasses.replace(config_for("bounce", {"surface": s}),
                                                 H0_mm=2.0, after_contact_s=0.01), {})
                for s in ("steel", "stalk")]
    if test == "slope":
        return [(run_slope, dataclasses.replace(config_for("slope", {}, quick=True),
                                                settle_s=0.005, max_deg=0.2,
                                                tilt_rate_deg_s=30.0, start_deg=0.0), {})]
    if test == "pile":
        return [(run_pile, dataclasses.replace(config_for("pile", {}, quick=True), n_stalks=5,
                                               fill_settle_s=0.005, max_s=0.01, check_s=0.005,
                                               rest_hold_s=0.005), {"use_cache": False})]
    if test == "throw":
        return [(run_throw, dataclasses.replace(config_for("throw", {"rpm": 500}, quick=True),
                                                n_stalks=1, max_s=0.01), {})]
    raise ValueError(f"warm_up: unknown test {test!r}")


def warm_up(tests=TESTS) -> float:
    """Run a tiny trial of each of ``tests`` (default all four) in this process, so that
    numba's cache holds their kernels; returns the seconds it took. A trial that fails (they
    are cut too short to measure anything) is of no consequence: only the compiling counts."""
    from ._params import Params
    t0 = time.perf_counter()
    for test in tests:
        for fn, cfg, kw in _tiny(test):
            try:
                fn(cfg, Params(), seed=0, **kw)
            except Exception:       # noqa: BLE001 - a cut-short trial may fail anywhere after
                pass                # the kernels it ran have been compiled
    return time.perf_counter() - t0
