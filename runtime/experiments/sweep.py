"""A sweep: run the plan's trials not yet stored, store each as it ends, then export.

**Outputs.** ``<out>/trials.csv`` (one line per trial of this spec, in spec order),
``<out>/table.md`` (Table III per arena and swarm size, the paper comparison, the paper's
summary statements, and every behaviour's statistics; also printed), and with ``--figures``
``<out>/figures/*.png`` (see ``runtime.experiments.report``).
"""

from __future__ import annotations

import signal
import sys
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path

from fsmlang.errors import FsmlangError
from runtime.experiments.executors import open_executor, run_trial
from runtime.experiments.plan import Plan, TrialSpec
from runtime.experiments.spec import ExperimentError
from runtime.experiments.store import (
    CSV_NAME,
    DB_NAME,
    TABLE_NAME,
    _record,
    connect,
    export_csv,
    load_rows,
    store_trial,
    stored_keys,
)


class SweepAborted(FsmlangError):
    """The executor itself failed (a worker process died, the scheduler went away): the sweep
    stops, finished trials stay stored; ``error: <message>``, exit 1."""

    exit_code = 1


@dataclass
class SweepResult:
    plan: Plan
    rows: list[dict]
    ran: int
    skipped: int
    failed: list[tuple[TrialSpec, str]]
    table: str
    figures: list[Path] = field(default_factory=list)


def _args_for(plan: Plan, t: TrialSpec) -> tuple:
    b, a = plan.behavior(t.behavior), plan.arena(t.arena)
    args = (b.path, a.ref, t.robots, t.seed, plan.spec.max_ticks, dict(b.params), plan.failures,
            dict(plan.world), plan.spec.hold_ticks)
    return args + (list(plan.metrics),) if plan.metrics else args  # a trial_fn without metrics keeps working


def run_sweep(plan: Plan, *, workers: int | None = None, executor: str | None = None,
              resume: bool = False, limit: int | None = None, progress: bool = True,
              figures: bool = False, log=None, trial_fn=None) -> SweepResult:
    """Run the plan's trials not yet stored, storing each as it finishes; then export.
    ``trial_fn`` (default :func:`run_trial`, same signature) is for tests."""
    from runtime.experiments import figures as pictures_of
    from runtime.experiments import report

    log = log or (lambda msg: print(msg, file=sys.stderr))
    if figures:
        pictures_of.require_matplotlib()
    try:
        plan.out.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as err:
        raise ExperimentError(f"out: cannot make {plan.out}: {getattr(err, 'strerror', None) or err}") from None
    conn = connect(plan.out / DB_NAME)
    try:
        done = stored_keys(conn)
        if done and not resume:
            raise ExperimentError(f"{plan.out / DB_NAME} already holds {len(done)} trials; "
                                  "pass --resume to continue that sweep, or choose another --out")
        pending = [t for t in plan.trials if t.key not in done]
        skipped = len(plan.trials) - len(pending)
        if limit is not None:
            pending = pending[:max(0, limit)]
        failed: list[tuple[TrialSpec, str]] = []
        ran = 0
        if pending:
            ran, failed = _execute(conn, plan, pending, skipped, workers, executor,
                                   progress, log, trial_fn or run_trial)
        rows = load_rows(conn, plan)
    finally:
        conn.close()
    export_csv(rows, plan.out / CSV_NAME, plan.metric_names)
    table = report.render_tables(rows, plan)
    (plan.out / TABLE_NAME).write_text(table)
    pictures = pictures_of.write_figures(rows, plan, plan.out / "figures") if figures else []
    return SweepResult(plan, rows, ran, skipped, failed, table, pictures)


def compile_kernels_first(log) -> None:
    """A fresh machine: the simulator's kernels compile once, over every core, before a process
    pool's workers start (each would otherwise compile all of them itself, writing the same
    cache at once); it says so when there is anything to compile."""
    from runtime.sim.kernels.prebuild import begin, prebuild

    if begin():
        log("compiling the simulator's kernels first (a fresh machine's first run only)")
        prebuild()


def _execute(conn, plan, pending, skipped, workers, executor, progress, log, trial_fn):
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    failed: list[tuple[TrialSpec, str]] = []
    ran = formed = 0
    with open_executor(executor, workers) as (ex, desc, window):
        sweep_id = _record(conn, plan, desc)
        log(f"{len(pending)} trials to run ({skipped} already stored) on {desc}; "
            f"results in {plan.out / DB_NAME}")
        if isinstance(ex, ProcessPoolExecutor):
            compile_kernels_first(log)
        bar = tqdm(total=len(plan.trials), initial=skipped, unit="trial", file=sys.stderr,
                   dynamic_ncols=True, disable=not progress, smoothing=0.1, desc="trials")
        queue = list(reversed(pending))
        inflight: dict[Future, TrialSpec] = {}
        previous = _stop_handlers()
        try:
            while queue or inflight:
                # keep `window` trials in flight, in run order; an interrupt cancels only those
                while queue and len(inflight) < window:
                    t = queue.pop()
                    try:
                        inflight[ex.submit(trial_fn, *_args_for(plan, t))] = t
                    except BrokenExecutor as err:
                        raise SweepAborted(f"the worker pool broke ({err}); {ran} trials of this "
                                           "run are stored, rerun with --resume to continue") from None
                finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
                for fut in sorted(finished, key=lambda f: inflight[f].order):
                    t = inflight.pop(fut)
                    try:
                        summary = fut.result()
                        _check_worker(plan, summary, t)
                    except BrokenExecutor as err:
                        raise SweepAborted(f"a worker process died ({err}); out of memory? "
                                           f"{ran} trials of this run are stored, rerun with "
                                           "--resume to continue") from None
                    except Exception as err:  # reported, not stored: --resume retries it
                        if _STOP["requested"]:
                            raise KeyboardInterrupt from None
                        msg = f"{type(err).__name__}: {err}"
                        failed.append((t, msg))
                        bar.write(f"trial failed: {t.behavior} @ {t.arena}, {t.robots} robots, "
                                  f"trial {t.trial}, seed {t.seed}: {msg}", file=sys.stderr)
                    else:
                        store_trial(conn, sweep_id, plan, t, summary)
                        ran += 1
                        formed += bool(summary.get("formed"))
                    bar.update(1)
                    bar.set_postfix(formed=f"{formed}/{ran}", refresh=False)
                # a signal whose KeyboardInterrupt was swallowed where Python cannot raise it (a
                # callback, a finaliser, compiled code) still stops the sweep here
                if _STOP["requested"]:
                    raise KeyboardInterrupt
        finally:
            for fut in inflight:
                fut.cancel()
            bar.close()
            _restore(previous)
    return ran, failed


def _check_worker(plan: Plan, summary: dict, t: TrialSpec) -> None:
    b = plan.behavior(t.behavior)
    if summary.get("sources_sha256") != b.sha256:
        raise ExperimentError(f"the worker's copy of {b.id} differs from this one (sources sha256 "
                              f"{str(summary.get('sources_sha256'))[:12]} vs {b.sha256[:12]}); "
                              "workers need the same checkout")


_STOP = {"requested": False}


def _raise_interrupt(signum, frame):
    _STOP["requested"] = True
    raise KeyboardInterrupt


def _stop_handlers() -> dict | None:
    """SIGINT and SIGTERM stop the sweep (stored trials stay; --resume continues). The flag
    matters when the signal lands where Python cannot raise: inside compiled (numba) code, which
    turns the KeyboardInterrupt into a SystemError (that trial's error is then taken as the
    interrupt), or in a finaliser or callback (the interrupt is "ignored": the loop sees the flag
    after the trial, and the unraisable hook keeps its traceback off the terminal)."""
    _STOP["requested"] = False
    try:
        previous = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        return None
    previous["unraisable"] = sys.unraisablehook
    sys.unraisablehook = _quiet_interrupts
    return previous


def _quiet_interrupts(unraisable) -> None:
    if not isinstance(unraisable.exc_value, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)


def _restore(previous: dict | None) -> None:
    previous = dict(previous or {})
    if "unraisable" in previous:
        sys.unraisablehook = previous.pop("unraisable")
    for sig, handler in previous.items():
        signal.signal(sig, handler)
