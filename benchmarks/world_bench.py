"""World throughput at the paper's robot density: per-phase milliseconds per tick and the
real-time factor (simulated seconds per wall second).

    python benchmarks/world_bench.py                 # 100, 1000, 10000 robots
    python benchmarks/world_bench.py --sizes 10000 --ticks 50

The arena is the paper's 8 m x 4 m with 100 robots, both sides scaled by sqrt(N / 100) for N
robots, with three box obstacles (scaled with it) so that line of sight has work to do. Robots
start spread over the whole free space; each tick they get random-walk wheel speeds, random LED
colours and random payloads. Camera 1 m, range-and-bearing 3 m with line of sight, 10 physics
substeps (the defaults of ``WorldConfig``).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from runtime.sim.arena import Arena  # noqa: E402
from runtime.sim.sensors import FOOTBOT_RADIUS  # noqa: E402
from runtime.sim.world import World, WorldConfig  # noqa: E402

PHASES = ("physics", "pairs", "line_of_sight", "sensing")


def scaled_arena(n: int) -> Arena:
    s = math.sqrt(n / 100.0)
    w, h = 8.0 * s, 4.0 * s

    def box(x0, y0, x1, y1):
        return ((x0 * s, y0 * s), (x1 * s, y0 * s), (x1 * s, y1 * s), (x0 * s, y1 * s))

    return Arena(
        name=f"bench{n}", width=w, height=h,
        nest=box(0.2, 0.5, 2.2, 3.5), light_position=(1.2 * s, 2.0 * s), light_intensity=3.0,
        goal=(6.2 * s, 2.0 * s), start=box(0.0, 0.0, 8.0, 4.0),
        obstacles=(box(3.0, 1.2, 3.4, 2.8), box(4.6, 0.0, 5.0, 1.4), box(4.6, 2.6, 5.0, 4.0)),
    )


def lattice_start(arena: Arena, n: int, rng: np.random.Generator) -> np.ndarray:
    """n jittered lattice points in the free space (fast at 10,000 robots)."""
    free = arena.free_space(FOOTBOT_RADIUS * 1.05)
    import shapely

    spacing = math.sqrt(free.area / n) * 0.95
    while True:
        xs = np.arange(spacing / 2, arena.width, spacing)
        ys = np.arange(spacing / 2, arena.height, spacing)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        jitter = max(0.0, (spacing - 2.1 * FOOTBOT_RADIUS) / 2)
        pts = pts + rng.uniform(-jitter, jitter, size=pts.shape)
        pts = pts[shapely.contains_xy(free, pts[:, 0], pts[:, 1])]
        if len(pts) >= n:
            return pts[rng.choice(len(pts), size=n, replace=False)]
        spacing *= 0.97


def bench(n: int, ticks: int, warmup: int, seed: int = 1) -> dict[str, float]:
    arena = scaled_arena(n)
    rng = np.random.default_rng(seed)
    t = time.perf_counter()
    world = World(arena, n, seed=seed, config=WorldConfig(), positions=lattice_start(arena, n, rng))
    build = time.perf_counter() - t
    wheels = np.full((n, 2), 0.05)

    def command():
        nonlocal wheels
        wheels = np.clip(wheels + rng.normal(0.0, 0.02, size=(n, 2)), -0.1, 0.1)
        leds = rng.integers(0, 12, size=n)
        payload = rng.integers(0, 256, size=(n, 10), dtype=np.uint8)
        return wheels, leds, payload

    world.sense(*command()[1:])
    for _ in range(warmup):
        world.step(*command())
    for k in world.timings:
        world.timings[k] = 0.0
    t = time.perf_counter()
    messages = blobs = 0
    for _ in range(ticks):
        p = world.step(*command())
        messages += len(p.msg_sender)
        blobs += len(p.blob_colour)
    wall = time.perf_counter() - t
    row = {k: 1e3 * world.timings[k] / ticks for k in PHASES}
    row["total"] = 1e3 * wall / ticks
    row["rtf"] = ticks * world.config.tick / wall
    row["msgs"] = messages / ticks
    row["blobs"] = blobs / ticks
    row["build"] = build
    row["size"] = f"{arena.width:.1f}x{arena.height:.1f}"
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--ticks", type=int, default=None, help="measured ticks per size")
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per size; the fastest is reported (the machine is shared)")
    args = ap.parse_args(argv)
    targets = {100: 100.0, 1000: 10.0, 10000: 1.0}
    head = (f"{'robots':>7} {'arena m':>11} {'physics':>8} {'pairs':>7} {'LOS':>7} {'sensing':>8}"
            f" {'total':>8} {'RTF':>8} {'target':>7} {'msgs/tick':>10} {'blobs/tick':>10}")
    print("per-tick wall milliseconds by phase; RTF = simulated s / wall s")
    print(head)
    for n in args.sizes:
        ticks = args.ticks or max(20, min(300, 30000 // n))
        r = min((bench(n, ticks, args.warmup) for _ in range(args.repeat)),
                key=lambda row: row["total"])
        target = targets.get(n)
        mark = "" if target is None else (f"{target:g}x " + ("ok" if r["rtf"] >= target else "MISS"))
        print(f"{n:>7} {r['size']:>11} {r['physics']:>8.2f} {r['pairs']:>7.2f} "
              f"{r['line_of_sight']:>7.2f} {r['sensing']:>8.2f} {r['total']:>8.2f} "
              f"{r['rtf']:>7.1f}x {mark:>7} {r['msgs']:>10.0f} {r['blobs']:>10.0f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
