"""The DEM virtual bench tests as a campaign simulator (``kgsim.experiments.simulate``).

``DEMBench(effects=..., rolling_model=...)`` is picklable, so it runs in worker processes and
on Dask. Its ``version`` (kgsim version, rolling model) and ``effects`` enter every run key.
A trial that the DEM cannot measure (``MeasurementFailure``) is raised as an error, which the
runner stores as a failed run with its message. ``spec.options["quick"]`` selects the quick
sizes (``run_campaign(quick=True)`` sets it).
"""
from __future__ import annotations

from dataclasses import dataclass

from .spec import RunSpec


def not_measurable(rec) -> None:
    """A virtual bounce whose H1 the lab's analysis marks not measurable (``no_free_rebound``,
    ``long_contact``) is a failed run, as the lab's drop with that flag is left out of its
    summary (``pipelines.cli_calibrate.calibrate_lab``): both sides leave out the same kind of
    drop."""
    from kgvision.measure.bounce import NOT_MEASURABLE_FLAGS
    bad = [f for f in getattr(rec, "flags", ()) if f in NOT_MEASURABLE_FLAGS]
    if getattr(rec, "test", "") == "bounce" and bad:
        raise RuntimeError(f"bounce run not measurable ({', '.join(bad)})")


@dataclass(frozen=True)
class DEMBench:
    effects: tuple = ()
    rolling_model: str = "cdt"

    @property
    def version(self) -> str:
        import kgsim
        return (f"kgsim-{getattr(kgsim, '__version__', '0')}:rolling={self.rolling_model}"
                ":bounce=freeflight")

    def key_context(self, spec: RunSpec) -> dict:
        """Engine source, bench configuration and templates of this run (run key)."""
        from .fingerprint import dem_context
        return dem_context(spec.test, spec.conditions, spec.params,
                           bool(spec.options.get("quick", False)))

    def __call__(self, spec: RunSpec):
        from kgsim.experiments import Params, simulate
        params = Params.from_dict({**spec.params, "rolling_model": self.rolling_model,
                                   "effects": list(self.effects)}, source="run spec")
        rec = simulate(spec.test, spec.conditions, params, seed=spec.seed,
                       quick=bool(spec.options.get("quick", False)),
                       run_id=f"sim-{spec.test}-{spec.seed}")
        if not rec:
            raise RuntimeError(f"{spec.test} run could not be measured: {rec}")
        not_measurable(rec)
        return with_extras(rec)


def with_extras(rec):
    """A record's flat row plus the extra observables of its test
    (``pipelines.campaign.observables``; the lab side computes them the same way)."""
    from .observables import extras
    from .runner import as_result
    row = as_result(rec)
    row.update(extras(rec))
    return row


def start_warm_up(tests=None):
    """Start ``kgsim.experiments.warm.warm_up`` (a tiny trial of each of ``tests``, default
    all four) in a process of its own, so that numba compiles the bench tests' kernels once,
    beside another stage (the lab's measurement), instead of in every worker of the campaign
    at once on cold caches. Where the cache was warmed for these tests before
    (``_warm_marker``) nothing is started and None returned; else the process, which
    ``finish_warm_up`` waits for. The records do not change: the
    compiled code is the same whoever compiles it."""
    import multiprocessing
    from kgsim.experiments.warm import TESTS
    tests = tuple(t for t in TESTS if tests is None or t in tests)
    marker = _warm_marker(tests)
    if marker is not None and marker.is_file():
        return None             # this cache was warmed for these tests: nothing to compile
    ctx = multiprocessing.get_context("spawn")
    proc = ctx.Process(target=_warm_up_main, args=(tests,), name="kgsim-warm-up", daemon=True)
    proc.start()
    return proc


def _warm_marker(tests):
    """The file that says numba's cache folder (``NUMBA_CACHE_DIR``, named by the sources:
    ``kgvision._numba_cache``) holds the kernels of ``tests``, written once ``warm_up`` has
    run there; None where there is no such folder or the generated step loops' folder
    (``kgsim.engine.codegen.cache_dir``) is empty (their machine code would not be found)."""
    import os
    from pathlib import Path
    from kgsim.engine.codegen import cache_dir
    d = os.environ.get("NUMBA_CACHE_DIR")
    if not d or not any(cache_dir().glob("kgsim_step_*.py")):
        return None
    return Path(d) / f"kgsim-warm-{'-'.join(sorted(tests))}.done"


def _warm_up_main(tests) -> None:
    from kgsim.experiments.warm import warm_up
    warm_up(tests)
    marker = _warm_marker(tests)
    if marker is not None:
        try:
            marker.write_text("kgsim.experiments.warm.warm_up ran with this cache\n")
        except OSError:
            pass


def finish_warm_up(proc, timeout_s: float = 600.0) -> None:
    """Wait for ``start_warm_up``'s process (at most ``timeout_s``: then it is stopped; the
    campaign's workers compile what it had not)."""
    if proc is None:
        return
    proc.join(timeout_s)
    if proc.is_alive():
        proc.terminate()
        proc.join()
