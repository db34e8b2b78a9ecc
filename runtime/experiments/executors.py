"""Where trials run: in-process, a local process pool or a Dask cluster, one
``concurrent.futures`` code path; and :func:`run_trial`, the one function they run.

**Executors.** One ``concurrent.futures`` code path: ``--workers 1`` runs trials in-process
one after another; otherwise a local ``ProcessPoolExecutor(max_workers=K)`` (K defaults to
``os.cpu_count()``); ``--executor dask://HOST:PORT`` sends them to a Dask scheduler through
``distributed.Client(address).get_executor()`` (the ``dask`` extra). Workers run
:func:`run_trial`, a top-level function of plain data; Dask workers need the same checkout
(they read the behaviour and arena files; a worker whose behaviour sources differ is refused).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from functools import lru_cache

from runtime.experiments.plan import _arena_cached, _sources_digest, behavior_sources
from runtime.experiments.spec import ExperimentError

DASK_CONNECT_TIMEOUT = 10.0
"""Seconds to wait for a Dask scheduler before giving up."""


@lru_cache(maxsize=16)
def _graph_cached(path: str, mtime_ns: int):
    return behavior_sources(path)


def run_trial(behavior: str, arena: str, robots: int, seed: int, max_ticks: int,
              params: dict | None = None, failures: dict | None = None, world: dict | None = None,
              hold_ticks: int = 50, metrics: list[dict] | None = None) -> dict:
    """One trial, from plain data: a behaviour file, an arena (name or file), a swarm size, a
    seed, a time cap, parameter overrides (folded to SI, as ``parse_sets`` returns them), an
    optional failure model ``{"fraction", "from", "until"}``, WorldConfig fields and the
    declared metrics (``[{"name", "metric", ...}]``, see runtime.sim.swarm_metrics). Returns
    ``Result.summary()`` with ``sources_sha256`` (the behaviour's source digest, as the worker
    saw it) and ``version`` added. Top-level and picklable, for process pools and Dask."""
    import fsmlang
    from runtime.sim.simulate import failure_schedule, simulate
    from runtime.sim.world import WorldConfig

    graph, shas = _graph_cached(behavior, os.stat(behavior).st_mtime_ns)
    schedule = None
    if failures:
        schedule = failure_schedule(robots, failures["fraction"], failures["from"], failures["until"], seed)
    result = simulate(graph, _arena_cached(arena), robots, seed, max_ticks, params or None,
                      WorldConfig(**(world or {})), failures=schedule, hold_ticks=hold_ticks,
                      measure=metrics or None)
    summary = result.summary()
    summary["sources_sha256"] = _sources_digest(shas)
    summary["version"] = fsmlang.__version__
    return summary


class SerialExecutor(Executor):
    """Runs each call in-process when it is submitted (``--workers 1``): the same
    ``concurrent.futures`` path as the pools (the sweep submits one trial at a time to it), with
    no pickling and no processes."""

    def submit(self, fn, /, *args, **kwargs):
        fut: Future = Future()
        fut.set_running_or_notify_cancel()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as err:
            fut.set_exception(err)
        return fut


def _init_worker(parent: int):
    """Pool workers: Ctrl-C goes to the parent only; one numba thread each unless
    NUMBA_NUM_THREADS says otherwise (K processes x K threads would oversubscribe the CPUs);
    and a worker whose parent is gone (killed with -9: nothing told the pool) exits at once
    instead of waiting for work for ever."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True,
                     name="exit-with-parent").start()


def _exit_with_parent(parent: int, every: float = 0.5) -> None:
    while os.getppid() == parent:  # reparented (to init or a subreaper) once the parent dies,
        # which may be before this worker even started
        time.sleep(every)
    os._exit(1)


def _dask_address(executor: str) -> str:
    for prefix in ("dask://", "tcp://"):
        if executor.startswith(prefix):
            rest = executor[len(prefix):]
            if not rest or ":" not in rest:
                raise ExperimentError(f"--executor {executor}: write dask://HOST:PORT")
            return "tcp://" + rest
    raise ExperimentError(f"--executor {executor}: choose local or dask://HOST:PORT")


@contextmanager
def open_executor(executor: str | None, workers: int | None, timeout: float | None = None):
    """Yields ``(executor, description, window)``: serial, a process pool, or a Dask client's
    executor; ``window`` is how many trials to keep in flight."""
    executor = executor or "local"
    if workers is not None and workers < 1:
        raise ExperimentError("--workers must be at least 1")
    if executor == "local":
        if workers == 1:
            yield SerialExecutor(), "serial (in-process)", 1
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        k = workers or os.cpu_count() or 1
        # spawn, never fork: numba's OpenMP threading layer aborts a forked child
        ex = ProcessPoolExecutor(max_workers=k, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_init_worker, initargs=(os.getpid(),))
        try:
            yield ex, f"process pool, {k} workers", 2 * k
        except BaseException:
            _kill_pool(ex)
            raise
        else:
            ex.shutdown(wait=True)
        return
    address = _dask_address(executor)
    try:
        from distributed import Client
    except ImportError:
        raise ExperimentError(f"--executor {executor} needs Dask: pip install 'fsmlang[dask]' "
                              "(dask and distributed)") from None
    try:
        client = Client(address, timeout=timeout or DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as err:
        raise ExperimentError(f"cannot reach the Dask scheduler at {address}: {err}") from None
    try:
        ex = client.get_executor()
        try:
            info = client.scheduler_info().get("workers", {})
            threads = sum(w.get("nthreads", 1) for w in info.values())
            yield ex, f"dask {address}, {len(info)} workers", max(4, 2 * threads)
        finally:
            ex.shutdown(wait=False)
    finally:
        client.close()


def _kill_pool(ex) -> None:
    # the workers first: shutdown() forgets them (and the interpreter's exit would then wait for
    # the trials in flight to finish, minutes after the sweep said it was interrupted)
    processes = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in processes:  # stop trials in flight now
        if proc.is_alive():
            proc.terminate()
