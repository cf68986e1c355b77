"""Run lists of virtual bench tests in parallel, storing each run the moment it finishes.

Local processes by default (``concurrent.futures.ProcessPoolExecutor``, one worker per core);
with ``scheduler="tcp://ADDRESS"`` (or a ``distributed.Client``) the runs go to a Dask
distributed cluster through ``Client.submit`` / ``distributed.as_completed``. Finished runs
are looked up in the store first and never run again, so an interrupted campaign (Ctrl-C, a
killed process, a lost cluster) resumes where it stopped.
"""
from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

from .spec import RunSpec, Simulator, as_simulator, canonical_spec
from .store import ResultStore


# failures of the machine, not of the trial: out of memory, a full disk, a lost file or
# connection, a worker that cannot import. Stored, they would make the answer depend on the
# machine and its load (a rerun elsewhere simulates the run), so they are never stored: the
# campaign stops and a rerun resumes and tries the run again.
ENVIRONMENT_ERRORS = (MemoryError, OSError, ImportError, EOFError)


class RunEnvironmentError(RuntimeError):
    """A run failed for a reason of the machine (``ENVIRONMENT_ERRORS``), not of the trial."""


def _execute(sim: Simulator, spec: RunSpec):
    """Worker side: run one spec; a simulator exception is a failed run, not a crash.
    Returns (result, error or None, wall seconds, environment failure?)."""
    t0 = time.perf_counter()
    env = False
    try:
        result = as_result(sim(spec))
        err = None
    except Exception as exc:  # noqa: BLE001 - the failure is stored with its message
        env = isinstance(exc, ENVIRONMENT_ERRORS)
        # the message only (no traceback: its file paths differ between machines)
        result, err = {}, f"{type(exc).__name__}: {exc}"
        if env:
            err += "\n" + traceback.format_exc(limit=3)
    return result, err, time.perf_counter() - t0, env


def as_result(out) -> dict:
    """A simulator may return a dict or a ``kgvision.records`` record; a record becomes its
    flat row (measured values, ``_u`` uncertainties; arrays and text fields are dropped)."""
    if hasattr(out, "to_row"):
        out = {k: v for k, v in out.to_row().items()
               if isinstance(v, (int, float)) and not isinstance(v, bool)}
    return dict(out)


@dataclass
class RunStats:
    simulated: int = 0      # runs executed in this session
    reused: int = 0         # runs found finished in the store
    failed: int = 0


class Runner:
    """Execute run specs with a store in front.

    Parameters
    ----------
    simulator : Simulator or callable ``spec -> dict``
    store : ResultStore
    scheduler : None (local processes), ``"tcp://host:port"`` or a ``distributed.Client``
    workers : local worker processes (default: number of cores); 0 runs in this process
    progress : show a tqdm bar (count, rate and remaining time)
    retry_failed : run again the runs stored as failed (default: a failure is a result too,
        so a deterministic blow-up is not repeated on every resume)
    mp_context : start method of the local workers ("spawn": safe with threads and numba)
    """

    def __init__(self, simulator, store: ResultStore, scheduler=None, workers: int | None = None,
                 progress: bool = True, mp_context: str = "spawn", retry_failed: bool = False):
        self.sim = as_simulator(simulator)
        self.store = store
        self.scheduler = scheduler
        self.workers = (os.cpu_count() or 1) if workers is None else int(workers)
        self.progress = progress
        self.mp_context = mp_context
        self.retry_failed = retry_failed
        self.stats = RunStats()
        self.used: set[str] = set()     # keys of every run asked for (the virtual trials used)
        self._pool = None
        self._client = None
        self._own_client = False

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None

    def _get_client(self):
        if self._client is None:
            from distributed import Client
            if isinstance(self.scheduler, str):
                self._client = Client(self.scheduler)
                self._own_client = True
            else:
                self._client = self.scheduler
        return self._client

    def _get_pool(self):
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context(self.mp_context))
        return self._pool

    # -- running ---------------------------------------------------------------------------
    def run(self, specs: list[RunSpec], desc: str = "runs") -> list[dict]:
        """Results of ``specs`` in their order (a finished run is taken from the store)."""
        # the simulator gets the spec as its key sees it (spec.canonical_spec)
        specs = [canonical_spec(s) for s in specs]
        keys = [self.sim.key(s) for s in specs]
        self.used.update(keys)
        unique = dict(zip(keys, specs))
        done = self.store.get_many(unique)
        if self.retry_failed:
            failed = [k for k, r in done.items() if r.get("_status") == "failed"]
            self.store.delete(failed)
            for k in failed:
                del done[k]
        self.stats.reused += len(done)
        todo = self._longest_first({k: s for k, s in unique.items() if k not in done})
        if todo:
            bar = None
            if self.progress:
                from tqdm import tqdm
                bar = tqdm(total=len(unique), initial=len(done), desc=desc, unit="run",
                           dynamic_ncols=True, leave=False)
            env_errors = []
            try:
                for key, spec, (result, err, wall, env) in self._iter_results(todo):
                    if env:          # not the trial's failure: not stored (ENVIRONMENT_ERRORS)
                        env_errors.append((spec, err))
                        continue
                    self.store.put(key, spec, result, status="failed" if err else "ok",
                                   error=err, wall_s=wall)
                    self.stats.simulated += 1
                    self.stats.failed += bool(err)
                    done[key] = self.store.get(key)
                    if bar is not None:
                        bar.update(1)
            finally:
                if bar is not None:
                    bar.close()
            if env_errors:
                spec, err = env_errors[0]
                raise RunEnvironmentError(
                    f"{len(env_errors)} {desc} run(s) failed for a reason of the machine, not "
                    f"of the trial (first: {spec.test} seed {spec.seed}: {err.splitlines()[0]});"
                    " they are not stored, a rerun resumes and tries them again")
        return [done[k] for k in keys]

    def _longest_first(self, todo: dict[str, RunSpec]) -> dict[str, RunSpec]:
        """``todo`` in the order the workers should take it: the runs expected to take
        longest first (a longest-processing-time schedule), so a long run does not start last
        while the other workers idle at the end of the list. Expected wall time per test:
        the mean of this store's finished runs of that test, else the simulator's
        ``expected_wall_s(spec)`` when it has one; runs without an estimate go last, in order.
        Only the order of execution changes: each run's result is a function of its spec
        alone, and ``run`` returns the results in the order of its specs."""
        if len(todo) < 2:
            return todo
        hint = getattr(self.sim.fn, "expected_wall_s", None)
        seen = self.store.mean_wall_s()
        def cost(spec):
            if spec.test in seen:
                return seen[spec.test]
            return float(hint(spec)) if hint is not None else 0.0
        order = sorted(todo.items(), key=lambda kv: -cost(kv[1]))   # stable: ties keep order
        return dict(order)

    def _iter_results(self, todo: dict[str, RunSpec]):
        if self.scheduler is not None:
            yield from self._iter_dask(todo)
        elif self.workers == 0:
            for key, spec in todo.items():
                yield key, spec, _execute(self.sim, spec)
        else:
            pool = self._get_pool()
            futs = {pool.submit(_execute, self.sim, spec): key for key, spec in todo.items()}
            try:
                for fut in as_completed(futs):
                    key = futs[fut]
                    yield key, todo[key], fut.result()
            except BaseException:
                # Ctrl-C or an error: drop queued runs; finished ones are already stored
                for f in futs:
                    f.cancel()
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
                raise

    def _iter_dask(self, todo: dict[str, RunSpec]):
        from distributed import as_completed as dask_as_completed
        client = self._get_client()
        # the simulator is sent to the workers once, not with every task
        sim = client.scatter(self.sim, broadcast=True, hash=False)
        futs = {}
        for key, spec in todo.items():
            fut = client.submit(_execute, sim, spec, key=f"kgrun-{key}", pure=False)
            futs[fut.key] = (key, fut)
        try:
            for fut, res in dask_as_completed([f for _, f in futs.values()], with_results=True):
                key, _ = futs[fut.key]
                yield key, todo[key], res
        except BaseException:
            client.cancel([f for _, f in futs.values()])
            raise
