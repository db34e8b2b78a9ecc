"""`fsmlang bench`: how fast the runtime is, per swarm size.

The paper's controller (``behaviors/subgoal.fsm``) runs in an open arena scaled to keep the
paper's density (100 robots per 8 m x 4 m: both sides grow with sqrt(N / 100)), robots spread
over the whole floor, with the camera at 1 m, range-and-bearing at 3 m with line of sight on and
10 physics substeps. It reports robot-steps per second, the real-time factor (simulated seconds
per wall second) and where the time goes. The clock covers the ticks only (building the world
and placing the robots is not counted), and a few ticks (numba compilation, caches) run first.
Each row also says the machine's CPUs and numba's threads (``NUMBA_NUM_THREADS=1`` for one
core), the process's peak resident memory after that size, and the memory the size added per
robot (peak after the run less the resident memory before it; run sizes from small to large).
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from pathlib import Path

from fsmlang.errors import UsageError
from fsmlang.options import whole

WARMUP_TICKS = 5
# a small swarm runs 3 s first: past the first trip's 1 s budget, so every state's kernels load
WARMUP_SMALL = (100, 30)
DEFAULT_BEHAVIOR = Path(__file__).resolve().parents[2] / "behaviors" / "subgoal.fsm"


def scaled_arena(n: int):
    from runtime.sim.arena import arena_from_dict

    k = math.sqrt(n / 100.0)
    w, h = 8.0 * k, 4.0 * k
    return arena_from_dict({
        "name": f"bench{n}",
        "description": f"open, {w:.1f} m x {h:.1f} m: the paper's density for {n} robots",
        "size": [w, h],
        "goal": [w - 0.5, h / 2],
        "nest": {"rect": [0.2, 0.2, min(2.2, w / 3), h - 0.2]},
        "light": {"position": [1.2, h / 2], "intensity": 3.0},
        "start": {"rect": [0.2, 0.2, w - 0.2, h - 0.2]},
    })


def resident_mb() -> float:
    """The process's resident memory now, MB (Linux /proc; else its peak so far)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return peak_mb()


def peak_mb() -> float:
    """The process's peak resident memory so far, MB (ru_maxrss: KB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def bench_one(graph, n: int, ticks: int) -> dict:
    import numba

    from runtime.sim.simulate import simulate
    from runtime.sim.world import WorldConfig

    arena = scaled_arena(n)
    config = WorldConfig(camera_range=1.0, rab_range=3.0, line_of_sight=True, substeps=10)
    small, small_ticks = WARMUP_SMALL
    simulate(graph, scaled_arena(small), small, seed=1, max_ticks=small_ticks, config=config,
             stop_when_formed=False)
    before = resident_mb()
    simulate(graph, arena, n, seed=1, max_ticks=WARMUP_TICKS, config=config, stop_when_formed=False)
    stamps: list[float] = []  # the clock at the end of each tick
    result = simulate(graph, arena, n, seed=1, max_ticks=ticks, config=config, stop_when_formed=False,
                      progress=lambda tick: stamps.append(time.perf_counter()))
    wall = sum(result.timings.values())  # the ticks alone: building the world is not counted
    simulated = result.ticks * config.tick
    # the steady state: the last half of the ticks (the first are cheap: robots still close
    # together, few seeking or sending), measured from the tick stamps
    half = len(stamps) // 2
    steady_wall = stamps[-1] - stamps[half] if len(stamps) >= 4 else 0.0
    steady = (len(stamps) - 1 - half) * config.tick / steady_wall if steady_wall > 0 else None
    return {
        "robots": n,
        "ticks": result.ticks,
        "wall_seconds": round(wall, 3),
        "robot_steps_per_second": round(n * result.ticks / wall),
        "real_time_factor": round(simulated / wall, 2),
        "steady_real_time_factor": None if steady is None else round(steady, 2),
        "steady_from_tick": half,
        "ms_per_tick": {k: round(1000 * v / result.ticks, 3) for k, v in result.timings.items()},
        "cpus": os.cpu_count(),
        "threads": numba.get_num_threads(),
        "peak_memory_mb": round(peak_mb(), 1),
        "kb_per_robot": round(max(0.0, peak_mb() - before) * 1024 / n, 1),
    }


def bench_arguments(p) -> None:
    p.add_argument("--robots", default="100,1000,10000", help="comma-separated swarm sizes")
    p.add_argument("--ticks", type=whole(1, 1_000_000), default=100)
    p.add_argument("--behavior", default=None, help="default: behaviors/subgoal.fsm")
    p.add_argument("--json", action="store_true")


def bench(args) -> int:
    import fsmlang

    graph = fsmlang.load(args.behavior or DEFAULT_BEHAVIOR)
    try:
        sizes = [int(x) for x in str(args.robots).split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"--robots {args.robots}: give swarm sizes like 100,1000,10000") from None
    if not sizes or min(sizes) < 1:
        raise UsageError("--robots needs swarm sizes of at least 1 robot")
    rows = []
    for n in sizes:
        print(f"bench: {n} robots x {args.ticks} ticks ...", file=sys.stderr)
        rows.append(bench_one(graph, n, args.ticks))
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    phases = sorted({k for r in rows for k in r["ms_per_tick"]})
    head = (f"{'robots':>7} {'steps/s':>10} {'x real time':>11} {'last half':>9}  "
            + " ".join(f"{p:>13}" for p in phases))
    print(f"behaviour {graph.name}; camera 1 m, range-and-bearing 3 m, line of sight on, 10 substeps; "
          f"{rows[0]['cpus']} CPUs, {rows[0]['threads']} numba thread(s)")
    print(head + "   (ms per tick)" + f"{'peak MB':>10} {'KB/robot':>9}")
    for r in rows:
        steady = r["steady_real_time_factor"]
        print(f"{r['robots']:>7} {r['robot_steps_per_second']:>10,} {r['real_time_factor']:>11.2f} "
              f"{'-' if steady is None else f'{steady:.2f}':>9}  "
              + " ".join(f"{r['ms_per_tick'].get(p, 0):>13.3f}" for p in phases)
              + f"{'':15}{r['peak_memory_mb']:>10,.0f} {r['kb_per_robot']:>9,.1f}")
    print(ticks_guidance(rows, args.ticks))
    return 0


def ticks_guidance(rows: list[dict], ticks: int) -> str:
    """What the rates mean for this --ticks: the first ticks are cheaper than the steady state."""
    slower = [r for r in rows if r["steady_real_time_factor"]
              and r["steady_real_time_factor"] < 0.9 * r["real_time_factor"]]
    if ticks < 600:
        return (f"{ticks} ticks: the first ticks are cheap (the robots still close together, few "
                "seeking or sending); give --ticks 600 or more for the steady rate, and compare "
                "figures at the same --ticks")
    if slower:
        sizes = ", ".join(f"{r['robots']:,}" for r in slower)
        return (f"the rate still fell over the run at {sizes} robots (last half over 10% slower): "
                "give more --ticks for the steady rate; compare figures at the same --ticks")
    return (f"{ticks} ticks: 'last half' is the steady rate (ticks {rows[0]['steady_from_tick']} on); "
            "compare figures at the same --ticks")
