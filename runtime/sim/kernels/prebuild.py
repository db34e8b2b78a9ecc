"""Compiling the kernels on every core at once: a fresh machine's first run.

numba compiles a kernel on its first call, one after another, in the process that calls it: the
first tick on a machine whose cache is empty waits for all of them (tens of seconds on one
core). :func:`prebuild` compiles the kernels that are not in numba's on-disk cache yet before
the first tick, spread over the machine's cores: helper processes (forked, so they start
without importing anything) and this one take the kernels one at a time, the longest first,
compile them with ``cache=True``, and the helpers exit; the run then loads their machine code
from the cache as it would in any later process. :func:`begin` starts the helpers earlier, as
soon as the command knows what it will run (``fsmlang simulate``: before it reads the
behaviour), so that they compile while this process does its own work. Nothing depends on
it: a kernel missing from the list, or a platform without ``fork``, compiles on its first call
as before, and the bits are the same either way (the same compiler, the same code). The time to the
main job's first tick with empty caches: ``python benchmarks/results.py main`` (docs/results.md).

Which kernels with which argument types: ``prebuild.txt`` beside this module, one line per
signature with the seconds it took to compile (the weights that balance the cores), written by
``benchmarks/record_prebuild.py``, which runs the shipped behaviours for a few ticks
with an empty cache and records what they compiled. tests/test_prebuild.py checks that it lists
everything the main job compiles.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from numba import types as nt

from runtime.sim.kernels import shipped

MANIFEST = Path(__file__).with_name("prebuild.txt")
MODULES = ("runtime.sim.kernels.geometry", "runtime.sim.kernels.light", "runtime.sim.kernels.messages",
           "runtime.sim.kernels.navigation", "runtime.sim.kernels.pairs", "runtime.sim.kernels.proximity",
           "runtime.sim.kernels.segments", "runtime.sim.rng", "runtime.sim.steering")
"""The modules whose ``numba.njit`` kernels are listed (imported by the runtime anyway)."""

enabled = True
"""False: no prebuild, every kernel compiles on its first call (the list's recorder, and
``benchmarks/cold_start.py --one-process``, which time each kernel so)."""

_considered: set[int] = set()  # the list's lines this process compiled or found in the cache
_listed: list | None = None  # the list as read_manifest read it, once per process


def dispatchers() -> dict[str, object]:
    """Every compiled kernel of :data:`MODULES` by ``module:name`` (both builds of a threaded
    one); kernels inlined into their callers are left out (never compiled alone)."""
    import importlib

    from numba.core.registry import CPUDispatcher

    found = {}
    for module_name in MODULES:
        module = importlib.import_module(module_name)
        for value in vars(module).values():
            for d in (value, getattr(value, "serial", None), getattr(value, "threaded", None)):
                if (isinstance(d, CPUDispatcher) and d.py_func.__module__ == module_name
                        and d.targetoptions.get("inline", "never") == "never"):
                    found[f"{module_name}:{d.py_func.__name__}"] = d
    return found


def encode(t) -> str | None:
    """A numba type as text: ``float64``, ``float64[2]`` (a C-contiguous writable 2-d array),
    ``(a, b)`` (a tuple); None for a type this list does not carry."""
    if isinstance(t, nt.Array):
        if t.layout != "C" or not t.mutable or not t.aligned or not isinstance(t.dtype, (nt.Number, nt.Boolean)):
            return None
        return f"{t.dtype}[{t.ndim}]"
    if isinstance(t, nt.BaseTuple) and not isinstance(t, nt.BaseNamedTuple):
        parts = [encode(x) for x in t.types]
        return None if None in parts else "(" + ", ".join(parts) + ")"
    if isinstance(t, (nt.Number, nt.Boolean)):
        return str(t)
    return None


def decode(text: str):
    """The numba type of :func:`encode`'s text."""
    text = text.strip()
    if text.startswith("("):
        return nt.Tuple(tuple(decode(part) for part in _split(text[1:-1])))
    if text.endswith("]"):
        dtype, ndim = text[:-1].split("[")
        return nt.Array(_scalar(dtype), int(ndim), "C")
    return _scalar(text)


def _scalar(name: str):
    t = getattr(nt, "boolean" if name == "bool" else name, None)
    if not isinstance(t, (nt.Number, nt.Boolean)):
        raise ValueError(f"not a scalar type: {name}")
    return t


def _split(text: str) -> list[str]:
    """``a, (b, c), d`` -> ``["a", "(b, c)", "d"]``."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if text[start:].strip():
        parts.append(text[start:])
    return parts


def read_manifest(path: Path = MANIFEST) -> list[tuple[str, float, tuple]]:
    """``(kernel, seconds, argument types)`` per line of the list; none when it is missing."""
    if not path.is_file():
        return []
    entries = []
    for line in path.read_text().splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        kernel, seconds, args = line.split("\t")
        entries.append((kernel, float(seconds), tuple(decode(a) for a in _split(args))))
    return entries


def _cached(dispatcher, sig) -> bool:
    """Whether numba's on-disk cache holds this signature's machine code: its index has the key
    a call would look up (numba's own cache, read without loading the code)."""
    cache = getattr(dispatcher, "_cache", None)
    try:
        return shipped.index_key(dispatcher, sig) in cache._cache_file._load_index()
    except Exception:  # another numba's cache, or none: leave it to the first call, as without us
        return True


def by_weight(cold: list[tuple[str, float, tuple]]) -> list[list[tuple[str, float, tuple]]]:
    """``cold`` grouped by kernel, the longest to compile first: the work the processes take
    one group at a time (a kernel's signatures stay together, so no two processes write the
    same kernel's cache index; the longest first, so the last groups taken are short)."""
    by_kernel: dict[str, list] = {}
    for entry in cold:
        by_kernel.setdefault(entry[0], []).append(entry)
    return sorted(by_kernel.values(), key=lambda g: -sum(e[1] for e in g))


def _compile(group, found) -> None:
    for kernel, _, sig in group:
        try:
            found[kernel].compile(sig)
        except Exception:  # a signature no call uses any more: a real call compiles its own types
            pass          # and reports its own errors, as without this list


def _take(batch) -> None:
    """Compile the batch's groups one after another, each taken by the next free process (the
    shared counter), until none is left: the processes balance themselves, whatever each
    group's compile time is on this machine."""
    while True:
        with batch.next.get_lock():
            i = batch.next.value
            batch.next.value += 1
        if i >= len(batch.groups):
            return
        _compile(batch.groups[i], batch.found)
        with batch.done.get_lock():
            batch.done.value += len(batch.groups[i])


def _helper(batch) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the run's to handle, not ours
    quiet = os.open(os.devnull, os.O_WRONLY)  # the run's progress bar is the run's to draw: the
    os.dup2(quiet, 1)                          # fork inherited its compile notices
    os.dup2(quiet, 2)
    _take(batch)


@dataclass
class _Batch:
    """Kernels being compiled: ``groups`` (:func:`by_weight`), ``next`` (the index of the group
    the next free process takes) and ``done`` (the signatures compiled so far, by any
    process), both shared with the ``helpers`` compiling."""

    groups: list
    found: dict
    next: object
    done: object
    helpers: list

    @property
    def total(self) -> int:
        return sum(len(group) for group in self.groups)


watchers: list = []
"""Called with ``(done, total)`` (the signatures of the batch under way compiled by every
process, and how many it has) each half second while this process waits for the helpers'
last kernels, and with ``done == total`` once the batch is compiled:
``runtime.sim.kernels.threads.compile_notices`` puts the count on the progress bar."""


def progress() -> tuple[int, int] | None:
    """``(done, total)`` of the batch under way (every process's), or None when none is."""
    batch = _begun
    return None if batch is None else (batch.done.value, batch.total)


_begun: _Batch | None = None  # the batch :func:`begin` started, finished by :func:`prebuild`


def _named(kernel: str, names) -> bool:
    """Whether a listed kernel (``module:name``, a threaded kernel's serial build ``name_serial``)
    is one of ``names`` (plain names: ``occlude_pairs``)."""
    name = kernel.rpartition(":")[2]
    return name in names or name.removesuffix("_serial") in names


def begin(processes: int | None = None, skip=()) -> int:
    """Start compiling the listed kernels missing from numba's cache, but not those named in
    ``skip``, in helper processes, and return at once: the caller goes on (reading the
    behaviour, building its program) on this process while they compile, and :func:`prebuild`,
    before the first tick, joins them. ``processes``: this one included (default: the CPUs this
    process may use), so one fewer helper than that. Helpers only where ``fork`` is safe
    (Linux) and this process may have children (not a daemon); elsewhere nothing starts here
    and :func:`prebuild` compiles them on this process, as its first calls would. Returns how
    many signatures are missing from the cache (0: nothing to compile)."""
    global _begun, _listed
    if _begun is not None or not enabled or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return 0
    if _listed is None:
        _listed = read_manifest()
    entries = _listed
    todo = [i for i, e in enumerate(entries) if i not in _considered and not _named(e[0], skip)]
    if not todo:
        return 0
    _considered.update(todo)
    found = dispatchers()
    shipped.seed(found[entries[i][0]] for i in todo if entries[i][0] in found)
    cold = [entries[i] for i in todo if entries[i][0] in found and not _cached(found[entries[i][0]], entries[i][2])]
    if not cold:
        return 0
    groups = by_weight(cold)
    forks = sys.platform.startswith("linux") and not multiprocessing.current_process().daemon
    k = min((processes or len(os.sched_getaffinity(0))) if forks else 1, len(groups))
    ctx = multiprocessing.get_context("fork") if forks else None
    shared = ctx or multiprocessing
    _begun = _Batch(groups, found, shared.Value("q", 0), shared.Value("q", 0), [])
    for _ in range(k - 1):
        helper = ctx.Process(target=_helper, args=(_begun,), daemon=True)
        helper.start()
        _begun.helpers.append(helper)
    return len(cold)


def prebuild(processes: int | None = None, skip=()) -> int:
    """Compile the listed kernels missing from numba's cache over ``processes`` processes (see
    :func:`begin`), but not those named in ``skip`` (kernels the run will not call: see
    ``runtime.sim.sensors.kernels_unused``), and return when they are compiled: how many
    signatures were missing. This process takes its part of the work, and waits for the
    helpers' last kernels. A process looks at each listed signature once: a later call
    compiles only those an earlier one skipped; after :func:`begin`, this finishes its batch
    first (the skip it was given stands)."""
    global _begun
    missing = 0
    for _ in range(2):  # the batch begun earlier, if any, then what it left out and is needed
        if _begun is None:
            begin(processes, skip)
            if _begun is None:  # nothing missing
                break
        batch = _begun
        missing += batch.total
        _take(batch)
        for helper in batch.helpers:
            while helper.is_alive():
                for watch in watchers:
                    watch(batch.done.value, batch.total)
                helper.join(0.5)
        _begun = None
        for watch in watchers:  # all compiled
            watch(batch.total, batch.total)
    return missing
