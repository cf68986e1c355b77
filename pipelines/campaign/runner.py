"""Run lists of virtual bench tests in parallel, storing each run the moment it finishes.

Local processes by default (``concurrent.futures.ProcessPoolExecutor``, one worker per core);
with ``scheduler="tcp://ADDRESS"`` (or a ``distributed.Client``) the runs go to a Dask
distributed cluster through ``Client.submit`` / ``distributed.as_completed``. Finished runs
are looked up in the store first and never run again, so an interrupted campaign (Ctrl-C, a
killed process, a lost cluster) resumes where it stopped.
"""
from __future__ import annotations

import heapq
import itertools
import multiprocessing
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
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


@dataclass
class Batch:
    """Runs submitted together (``Runner.submit``): their keys in the order of the specs,
    the specs by key, and the results once ``Runner.wait`` has them."""
    keys: list
    unique: dict
    desc: str = "runs"
    results: dict | None = None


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
    pool : a ``concurrent.futures`` process pool of ``workers`` processes to run in instead of
        one started here; it is the caller's to close (``kg demo`` measures in the same)
    """

    def __init__(self, simulator, store: ResultStore, scheduler=None, workers: int | None = None,
                 progress: bool = True, mp_context: str = "spawn", retry_failed: bool = False,
                 pool=None):
        self.sim = as_simulator(simulator)
        self.store = store
        self.scheduler = scheduler
        self.workers = (os.cpu_count() or 1) if workers is None else int(workers)
        self.progress = progress
        self.mp_context = mp_context
        self.retry_failed = retry_failed
        self.stats = RunStats()
        self.used: set[str] = set()     # keys of every run asked for (the virtual trials used)
        self._pool = pool
        self._own_pool = pool is None
        self._client = None
        self._own_client = False
        # the local pool's queue and runs in flight (submit / wait)
        self._heap: list = []
        self._seq = itertools.count()
        self._queued: dict = {}
        self._inflight: dict = {}
        self._inflight_keys: set = set()
        self._env_errors: dict = {}
        self._seen = None

    # -- lifecycle -------------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._pool is not None and self._own_pool:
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
        return self.wait(self.submit(specs, desc))

    def submit(self, specs: list[RunSpec], desc: str = "runs") -> "Batch":
        """Start ``specs`` and return at once; ``wait(batch)`` gives their results. With local
        worker processes the runs of every submitted batch share one queue, longest expected
        runs first (``_longest_first``), so the short runs of a batch nobody waits for yet
        (a step's confirmation) fill the cores the long runs of the next one leave idle; a
        run asked for by two batches runs once. Without a local pool (``workers=0``, Dask)
        the batch runs here and now. Only when a run executes changes: each result is a
        function of its spec alone, stored under its key, and ``wait`` returns them in the
        order of ``specs``."""
        # the simulator gets the spec as its key sees it (spec.canonical_spec)
        specs = [canonical_spec(s) for s in specs]
        keys = [self.sim.key(s) for s in specs]
        self.used.update(keys)
        unique = dict(zip(keys, specs))
        batch = Batch(keys, unique, desc)
        self._seen = None            # the store's mean wall per test, read again (_cost)
        if self.scheduler is not None or self.workers == 0:
            batch.results = self._run_now(unique, desc)
            return batch
        done = self._lookup(unique)
        todo = {k: sp for k, sp in unique.items() if k not in done and k not in self._queued
                and k not in self._inflight_keys}
        for key, spec in self._longest_first(todo).items():
            self._queued[key] = spec
            heapq.heappush(self._heap, (-self._cost(spec), next(self._seq), key))
        self._dispatch()
        return batch

    def wait(self, batch: "Batch") -> list[dict]:
        """The results of ``batch`` (``submit``) in the order of its specs, once all are
        done; runs of other batches that finish meanwhile are stored as they come."""
        if batch.results is None:
            need = [k for k in batch.unique if k in self._queued or k in self._inflight_keys]
            bar = None
            if self.progress and need:
                from tqdm import tqdm
                bar = tqdm(total=len(batch.unique), initial=len(batch.unique) - len(need),
                           desc=batch.desc, unit="run", dynamic_ncols=True, leave=False)
            left = set(need)
            try:
                while left:
                    for key in self._collect():
                        if key in left:
                            left.discard(key)
                            if bar is not None:
                                bar.update(1)
            except BaseException:
                # Ctrl-C or an error: drop queued runs; finished ones are already stored
                self._abandon()
                raise
            finally:
                if bar is not None:
                    bar.close()
            errs = [self._env_errors.pop(k) for k in batch.unique if k in self._env_errors]
            if errs:
                self._raise_env(errs, batch.desc)
            batch.results = self.store.get_many(batch.unique)
        return [batch.results[k] for k in batch.keys]

    def _lookup(self, unique: dict) -> dict:
        """The runs of ``unique`` finished in the store (failed ones deleted first with
        ``retry_failed``); counted as reused."""
        done = self.store.get_many(unique)
        if self.retry_failed:
            failed = [k for k, r in done.items() if r.get("_status") == "failed"]
            self.store.delete(failed)
            for k in failed:
                del done[k]
        self.stats.reused += len(done)
        return done

    def _store(self, key, spec, result, err, wall, env) -> None:
        if env:          # not the trial's failure: not stored (ENVIRONMENT_ERRORS)
            self._env_errors[key] = (spec, err)
            return
        self.store.put(key, spec, result, status="failed" if err else "ok",
                       error=err, wall_s=wall)
        self.stats.simulated += 1
        self.stats.failed += bool(err)

    def _raise_env(self, env_errors, desc) -> None:
        spec, err = env_errors[0]
        raise RunEnvironmentError(
            f"{len(env_errors)} {desc} run(s) failed for a reason of the machine, not "
            f"of the trial (first: {spec.test} seed {spec.seed}: {err.splitlines()[0]});"
            " they are not stored, a rerun resumes and tries them again")

    def _run_now(self, unique: dict, desc: str) -> dict:
        """Run ``unique`` to the end here (in this process or on Dask); their results."""
        done = self._lookup(unique)
        todo = self._longest_first({k: s for k, s in unique.items() if k not in done})
        if todo:
            bar = None
            if self.progress:
                from tqdm import tqdm
                bar = tqdm(total=len(unique), initial=len(done), desc=desc, unit="run",
                           dynamic_ncols=True, leave=False)
            try:
                for key, spec, (result, err, wall, env) in self._iter_results(todo):
                    self._store(key, spec, result, err, wall, env)
                    if bar is not None:
                        bar.update(1)
            finally:
                if bar is not None:
                    bar.close()
            errs = [self._env_errors.pop(k) for k in todo if k in self._env_errors]
            if errs:
                self._raise_env(errs, desc)
            done.update(self.store.get_many(k for k in todo if k not in done))
        return done

    # the local pool's queue: every submitted run not yet handed to a worker, longest first
    # (then in submission order); a worker is given a run only as one frees, so a long run
    # submitted later still goes before the short ones waiting
    def _cost(self, spec) -> float:
        hint = getattr(self.sim.fn, "expected_wall_s", None)
        if self._seen is None:
            self._seen = self.store.mean_wall_s()
        if spec.test in self._seen:
            return self._seen[spec.test]
        return float(hint(spec)) if hint is not None else 0.0

    def _dispatch(self) -> None:
        """Hand queued runs to the pool while fewer than ``workers + 1`` are in flight (one
        waiting in the pool, so a worker that finishes need not wait for this process)."""
        pool = None
        while self._heap and len(self._inflight) < self.workers + 1:
            _, _, key = heapq.heappop(self._heap)
            spec = self._queued.pop(key)
            pool = pool or self._get_pool()
            self._inflight[pool.submit(_execute, self.sim, spec)] = (key, spec)
            self._inflight_keys.add(key)

    def _collect(self):
        """Wait for at least one run in flight to finish; store what finished, refill the
        pool, and yield the finished keys."""
        from concurrent.futures import FIRST_COMPLETED, wait
        if not self._inflight:
            raise RuntimeError("campaign runner: waiting for runs that were never started")
        fin, _ = wait(list(self._inflight), return_when=FIRST_COMPLETED)
        keys = []
        for fut in fin:
            key, spec = self._inflight.pop(fut)
            self._inflight_keys.discard(key)
            self._store(key, spec, *fut.result())
            keys.append(key)
        self._dispatch()
        return keys

    def _abandon(self) -> None:
        for f in self._inflight:
            f.cancel()
        self._inflight.clear()
        self._inflight_keys.clear()
        self._heap.clear()
        self._queued.clear()
        if self._pool is not None and self._own_pool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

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
        """``_run_now``'s runs: on Dask, or one after another in this process."""
        if self.scheduler is not None:
            yield from self._iter_dask(todo)
        else:
            for key, spec in todo.items():
                yield key, spec, _execute(self.sim, spec)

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
