"""Write runtime/sim/kernels/prebuild.txt: the kernels a fresh machine compiles on every core
before its first tick (runtime/sim/kernels/prebuild.py), with their compile seconds; and their
machine code, which a fresh checkout loads instead of compiling, into
runtime/sim/kernels/compiled/ (runtime/sim/kernels/shipped.py). Run it after changing a kernel.

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/record_prebuild.py

Runs the shipped behaviours (SCENES) in this process with an empty numba cache, so that every
kernel compiles here, one after another, and records what each compiled from Python.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fsmlang  # noqa: E402  first: it pins numpy's loops before numpy loads
from runtime.sim.kernels import prebuild  # noqa: E402

SCENES = (("behaviors/subgoal.fsm", "open1", 100, 3200, {}),  # the main job, long enough for a
          # seeking robot to meet its first obstacle (a wall), where `light_lean` is first called
          ("behaviors/subgoal.fsm", "obstacle2", 100, 300, {"light_model": "paper"}),
          ("behaviors/subgoal_task_allocation.fsm", "complex1", 100, 300, {"rab_noise": 0.01, "rab_drop": 0.1}),
          *((f"behaviors/library/{name}.fsm", arena, 20, 100, {}) for name, arena in (
              ("aggregation", "aggregation"), ("dispersion", "dispersion"), ("flocking", "flocking"),
              ("foraging", "foraging"), ("perception", "perception"))))
"""What the list is recorded from: the paper's controllers in an open and two obstacle arenas,
the library's each in its own arena (behaviour, arena, robots, ticks, world). A kernel that
none of them calls compiles on its first call, mid-run (the progress bar says so)."""


def record(path: Path = prebuild.MANIFEST) -> int:
    """Run :data:`SCENES` in this process (its numba cache empty: run it with
    ``NUMBA_CACHE_DIR`` set to an empty folder) and write every kernel signature they compiled
    from Python, with its compile seconds (the kernels it calls included: they compile with it),
    to ``path``."""
    import datetime

    import numba

    from runtime.sim.arena import load_arena
    from runtime.sim.kernels.threads import compile_seconds
    from runtime.sim.simulate import simulate
    from runtime.sim.world import WorldConfig

    prebuild.enabled = False  # compiled here, one after another, to time each
    _start_numba()
    names = {f"{d.py_func.__module__}.{d.py_func.__name__}": k for k, d in prebuild.dispatchers().items()}
    with compile_seconds() as timed:
        for behavior, arena, robots, ticks, world in SCENES:
            simulate(fsmlang.load(behavior), load_arena(arena), robots, seed=1, max_ticks=ticks,
                     config=WorldConfig(**world), stop_when_formed=False)
    seconds = {(names[name], sig): took for (name, sig), took in timed.items() if name in names}
    lines = []
    for (kernel, sig), took in sorted(seconds.items(), key=lambda kv: (kv[0][0], str(kv[0][1]))):
        text = [prebuild.encode(t) for t in sig]
        if None not in text:
            lines.append(f"{kernel}\t{took:.2f}\t{', '.join(text)}")
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    path.write_text(f"# kernel\tcompile seconds\targument types; written {stamp} by\n"
                    f"# NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/record_prebuild.py (numba {numba.__version__})\n"
                    + "\n".join(lines) + "\n")
    return len(lines)


def _start_numba() -> None:
    """Compile a throwaway kernel first: numba's own start-up in a process (its compiler, LLVM,
    the array support: seconds) would otherwise be billed to whichever kernel compiles first,
    and the weights that balance the cores' shares would be off by that much (every share pays
    it once, whatever its kernels)."""
    import numba
    import numpy as np

    @numba.njit
    def warm(a, n):
        out = np.zeros((n, 2), dtype=np.float64)
        keep = np.empty(n, dtype=np.bool_)
        for i in range(n):
            out[i, 0] = min(a[i, 0], 1.0)
            keep[i] = a[i, 1] > 0.0
        return out[:n], keep

    warm(np.zeros((2, 2)), 2)


if __name__ == "__main__":
    from runtime.sim.kernels import shipped

    print(f"{record()} signatures written to {prebuild.MANIFEST}")
    print(f"{shipped.write(prebuild.dispatchers().values())} kernels' machine code written to {shipped.SHIPPED}")
