"""Where a first run's time goes before its first tick: loading or compiling the simulator's kernels.

    python benchmarks/cold_start.py [--behavior FILE] [--robots N] [--ticks T] [--compile | --one-process]

Runs the behaviour (default: behaviors/subgoal.fsm in open1, 100 robots, 1 tick) in a child
process with an empty numba cache and an empty parser cache, as in a fresh checkout, and prints
the child's wall time from start to exit and, per kernel, the seconds numba spent compiling it
(outermost compilations only: a kernel's helpers count in it). A fresh checkout loads the
kernels' shipped machine code (runtime/sim/kernels/shipped.py) and compiles none, where it fits
the machine. ``--compile`` leaves it out, as on a platform it does not fit: before the first
tick the run compiles the kernels its list names on every core (runtime/sim/kernels/prebuild.py),
and the seconds listed are this process's share; ``--one-process`` compiles every kernel here,
in the order a tick first calls them (the first one also pays numba's own start-up).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
import fsmlang
import runtime
from runtime.sim.arena import load_arena
from runtime.sim.kernels.threads import compile_seconds
from runtime.sim.kernels import prebuild

behavior, robots, ticks = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
prebuild.enabled = sys.argv[4] != "one"  # off: each kernel compiles on its first call
with compile_seconds() as timed:
    runtime.simulate(fsmlang.load(behavior), load_arena("open1"), robots=robots, seed=1, max_ticks=ticks)
compiled = {}
for (name, _), seconds in timed.items():
    compiled[name] = compiled.get(name, 0.0) + seconds
print(json.dumps(compiled))
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--behavior", default=str(ROOT / "behaviors" / "subgoal.fsm"))
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--ticks", type=int, default=1)
    p.add_argument("--compile", action="store_true",
                   help="compile every kernel, not loading the shipped machine code "
                        "(FSMLANG_SHIPPED_KERNELS=0: a platform it is not for)")
    p.add_argument("--one-process", action="store_true",
                   help="compile every kernel in the run's process, on its first call (no prebuild)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as cold:
        env = dict(os.environ, NUMBA_CACHE_DIR=f"{cold}/numba", XDG_CACHE_HOME=f"{cold}/xdg")
        if args.compile or args.one_process:
            env["FSMLANG_SHIPPED_KERNELS"] = "0"
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", CHILD, args.behavior, str(args.robots),
                               str(args.ticks), "one" if args.one_process else "all"], env=env, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if done.returncode != 0:
        print(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else "the run failed",
              file=sys.stderr)
        return 1
    compiled = json.loads(done.stdout.strip().splitlines()[-1])
    total = sum(compiled.values())
    where = "in this process alone" if args.one_process else "in this process (its share)"
    print(f"{Path(args.behavior).name}, {args.robots} robots, {args.ticks} tick(s), empty caches: "
          f"{wall:.1f} s from start to exit, {total:.1f} s of it compiling {len(compiled)} kernels {where}")
    for name, seconds in sorted(compiled.items(), key=lambda kv: -kv[1]):
        print(f"{seconds:7.2f} s  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
