"""Kernels compiled twice, serial and threaded: threads pay off only for big swarms.
"""

from __future__ import annotations

import contextlib
import functools
import types

import numba

PARALLEL_MIN_ROBOTS = 4096


PARALLEL_MIN_PAIRS = 65536


def _threaded(size_arg: int, min_size: int):
    """Compile a ``prange`` kernel twice, threaded and serial (``prange`` as ``range``), and
    call the threaded one only when ``args[size_arg]`` has at least ``min_size`` rows and numba
    has more than one thread. Both give the same bits."""

    def wrap(fn):
        serial_py = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                       fn.__defaults__, fn.__closure__)
        serial_py.__qualname__ = fn.__qualname__ + "_serial"
        serial_py.__module__ = fn.__module__
        serial = numba.njit(cache=True)(serial_py)
        threaded = numba.njit(cache=True, parallel=True)(fn)

        @functools.wraps(fn)
        def call(*args):
            if args[size_arg].shape[0] >= min_size and numba.get_num_threads() > 1:
                return threaded(*args)
            return serial(*args)

        call.serial, call.threaded = serial, threaded
        return call

    return wrap


@contextlib.contextmanager
def compile_notices(notify):
    """While inside, call ``notify(status)`` when numba starts compiling one of the simulator's
    kernels (the first run on a machine, before its cache holds the machine code), and while
    this process waits for the other cores' last kernels (``runtime.sim.kernels.prebuild``):
    ``status`` says how many are done (of how many, where the cores share a list) and which one
    compiles here now; ``notify(None)`` when none is compiling any more. A progress bar can say
    why the first tick takes seconds."""
    from numba.core import event

    from runtime.sim.kernels import prebuild

    ours: list[str] = []  # the kernels of runtime.* being compiled, outermost first
    done = [0]

    def kernel(ev) -> str | None:
        fn = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(fn, "__module__", "") or ""
        return fn.__name__ if module.startswith("runtime.") else None  # not numba's own helpers

    def count() -> str:
        shared = prebuild.progress()  # every core's count, while they share the list
        return f"{done[0]} done" if shared is None else f"{shared[0]} of {shared[1]} done"

    class Notices(event.Listener):
        def on_start(self, ev):
            name = kernel(ev)
            if name is not None:
                ours.append(name)
                notify(f"{count()}, now {ours[0]}")

        def on_end(self, ev):
            if kernel(ev) is not None:
                ours.pop()
                done[0] += 1
                if ours:
                    notify(f"{count()}, now {ours[0]}")
                else:  # between two of the list's kernels, the count stays up
                    notify(count() if prebuild.progress() is not None else None)

    def waiting(finished, total):
        notify(None if finished >= total else f"{finished} of {total} done, the other cores finishing theirs")

    prebuild.watchers.append(waiting)
    try:
        with event.install_listener("numba:compile", Notices()):
            yield
    finally:
        prebuild.watchers.remove(waiting)


@contextlib.contextmanager
def compile_seconds():
    """While inside, the seconds numba spends compiling each of the simulator's kernels called
    from Python (outermost compilations only: the kernels one calls compile with it, and count in
    it), by ``(module.name, argument types)``: the figures of benchmarks/cold_start.py and of
    the prebuild list (benchmarks/record_prebuild.py)."""
    import time

    from numba.core import event

    seconds: dict[tuple[str, tuple], float] = {}
    starts: list[tuple[float, str | None]] = []

    def kernel(ev) -> str | None:
        fn = getattr(ev.data.get("dispatcher"), "py_func", None)
        module = getattr(fn, "__module__", "") or ""
        return f"{module}.{fn.__name__}" if module.startswith("runtime.") else None

    class Timer(event.Listener):
        def on_start(self, ev):
            starts.append((time.perf_counter(), kernel(ev)))

        def on_end(self, ev):
            started, name = starts.pop()
            if name is not None and not any(k is not None for _, k in starts):
                key = (name, tuple(ev.data.get("args")))
                seconds[key] = seconds.get(key, 0.0) + time.perf_counter() - started

    with event.install_listener("numba:compile", Timer()):
        yield seconds
