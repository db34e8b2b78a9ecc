"""Where a controller's interpreter time goes: per state's guards, hooks, LED and motion.

    python benchmarks/controller_profile.py BEHAVIOR.fsm [--arena A] [--robots N] [--seed S]
                                            [--ticks T] [--top K]

Runs one trial as `fsmlang simulate` does (same seed, same run: the clock only reads the time
around each compiled part), and lists the parts of the control step by the time they took:
`every tick`, each state's transition guards (`Exploring: guard e`), the actions of a transition
that fired (`then e`), the hooks (`on entry`, `on tick`, `on exit`), its `led` and `move`. The
rest of the step (grouping robots by state, the wheels, encoding the messages) is one line, and
the world's phases (physics, sensing, ...) are beside it. A line sums the time in the
primitives (sensor queries, motions, arithmetic; each with the arguments it evaluates), the
dearest named: the rest of the interpreter's time is the glue around them. A query several
parts share (a sensor reading, a message field decoded for the tick) is computed once a tick
and paid by the first part that asks for it.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# isort: off
import fsmlang  # noqa: E402  (before numpy: the pinned loops, docs/install.md)
from runtime.sim import simulate as sim  # noqa: E402
from runtime.cli.bench import scaled_arena  # noqa: E402
from runtime.sim.arena import DEFAULT_ARENA, load_arena  # noqa: E402
from runtime.sim.interpreter import Program, Run  # noqa: E402
# isort: on


class _Clock:
    """Seconds and calls per part of the control step, and per primitive."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: Counter = Counter()
        self.messages = 0  # received, summed over the ticks
        self.primitive_seconds: dict[str, float] = defaultdict(float)
        self._depth = 0  # primitives evaluated inside another's arguments are the outer one's

    def wrap_primitive(self, name: str, fn):
        seconds, clock = self.primitive_seconds, time.perf_counter

        def timed(run, sel):
            self._depth += 1
            t = clock()
            try:
                return fn(run, sel)
            finally:
                self._depth -= 1
                if self._depth == 0:
                    seconds[name] += clock() - t

        return timed

    def wrap(self, label: str, fn):
        if fn is None:
            return None
        seconds, calls, clock = self.seconds, self.calls, time.perf_counter

        def timed(run, idx):
            t = clock()
            try:
                return fn(run, idx)
            finally:
                seconds[label] += clock() - t
                calls[label] += 1

        return timed


# a compiled state's parts, by the words of the language
_PARTS = {"led": "led", "motion": "move", "on_entry": "on entry", "on_exit": "on exit", "on_tick": "on tick"}


def _profiled(clock: _Clock):
    """A Program whose compiled parts report to ``clock``."""

    class Profiled(Program):
        def __init__(self, graph, params=None):
            super().__init__(graph, params)
            for cs in self.states:
                name = cs.state.name
                for part, label in _PARTS.items():
                    setattr(cs, part, clock.wrap(f"{name}: {label}", getattr(cs, part)))
                cs.transitions = [(t, clock.wrap(f"{name}: guard {self.labels[t]}", guard),
                                   clock.wrap(f"{name}: then {self.labels[t]}", actions))
                                  for t, guard, actions in cs.transitions]
            self.every_tick = clock.wrap("every tick", self.every_tick)

        def _call(self, e, message):
            return clock.wrap_primitive(e.name, super()._call(e, message))

    return Profiled


def profile(graph, arena, robots: int, seed: int, ticks: int):
    """Run one trial with the clock on; (result, clock, seconds of whole control steps). The
    clock also counts the messages the robots received (``clock.messages``, over all ticks)."""
    clock = _Clock()
    whole = [0.0]
    step = Run.step

    def timed_step(run, percepts, alive):
        clock.messages += len(percepts.msg_receiver)
        t = time.perf_counter()
        try:
            return step(run, percepts, alive)
        finally:
            whole[0] += time.perf_counter() - t

    saved = sim.Program
    sim.Program, Run.step = _profiled(clock), timed_step
    try:
        result = sim.simulate(graph, arena, robots, seed=seed, max_ticks=ticks)
    finally:
        sim.Program, Run.step = saved, step
    return result, clock, whole[0]


def report(result, clock: _Clock, step_seconds: float, top: int) -> str:
    ticks = result.ticks
    parts = sorted(clock.seconds.items(), key=lambda kv: -kv[1])
    lines = [f"{result.behavior} @ {result.arena}, {result.robots} robots, seed {result.seed}: "
             f"{ticks} ticks; interpreter {1000 * step_seconds / ticks:.3f} ms per tick",
             f"{'ms/tick':>8} {'share':>6} {'calls':>7}  part"]

    def line(ms_total: float, calls, label: str) -> str:
        share = 100 * ms_total / step_seconds if step_seconds else 0.0
        return f"{1000 * ms_total / ticks:8.3f} {share:5.1f}% {calls:>7}  {label}"

    for label, seconds in parts[:top]:
        lines.append(line(seconds, clock.calls[label], label))
    if len(parts) > top:
        rest = sum(s for _, s in parts[top:])
        lines.append(line(rest, sum(clock.calls[k] for k, _ in parts[top:]), f"({len(parts) - top} more parts)"))
    # every part runs inside a step and none inside another, so the parts add up
    lines.append(line(step_seconds - sum(clock.seconds.values()), "", "rest of the step (groups, wheels, messages)"))
    prims = sorted(clock.primitive_seconds.items(), key=lambda kv: -kv[1])
    total = sum(clock.primitive_seconds.values())
    share = 100 * total / step_seconds if step_seconds else 0.0
    lines.append(f"primitives (with what their arguments evaluate): {1000 * total / ticks:.3f} ms per tick, "
                 f"{share:.0f}% of the interpreter; the dearest: "
                 + ", ".join(f"{name} {1000 * v / ticks:.3f}" for name, v in prims[:6]))
    lines.append(f"messages received: {clock.messages / (ticks * result.robots):.1f} per robot per tick "
                 "(each message predicate runs over them)")
    world = ", ".join(f"{k} {1000 * v / ticks:.3f}" for k, v in result.timings.items() if k != "interpreter")
    lines.append(f"world, ms per tick: {world}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("behavior")
    p.add_argument("--arena", default=DEFAULT_ARENA,
                   help="an arena name or .toml file; `bench`: the bench's open arena, scaled to the "
                        "paper's density for --robots")
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--ticks", type=int, default=1000, help="at most this many ticks (the run may end sooner)")
    p.add_argument("--top", type=int, default=25, help="list this many parts (default 25)")
    args = p.parse_args(argv)
    try:
        graph = fsmlang.load(args.behavior)
        arena = scaled_arena(args.robots) if args.arena == "bench" else load_arena(args.arena)
        measured = profile(graph, arena, args.robots, args.seed, args.ticks)
    except fsmlang.FsmlangError as err:  # a swarm too large for the arena's start area, say
        sys.exit(f"error: {err}")
    print(report(*measured, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
