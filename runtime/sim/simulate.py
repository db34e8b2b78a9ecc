"""One trial: a behaviour, an arena and a swarm, run tick by tick until the behaviour's stop rule
holds (``stop when``; without one, until every robot is terminal or the path forms and holds)
or the time cap.

``simulate(...)`` returns a ``Result`` whose ``summary()`` is the JSON that
``fsmlang simulate --json`` prints; :func:`trial` adds the recorded :class:`Trace` (one tick in
``trace_every``) with its ``meta`` (:func:`trace_meta`). ``runtime.simulate`` is the front door
to :func:`trial`, taking names and files where this takes built objects.
"""

from __future__ import annotations

import time as wallclock
from dataclasses import dataclass, field, replace

import numpy as np

from fsmlang import model as m
from fsmlang import palette
from runtime.sim import primitives
from runtime.sim.arena import Arena
from runtime.sim.interpreter import Program
from runtime.sim.kernels.prebuild import prebuild
from runtime.sim.metrics import Metrics
from runtime.sim.observer import Observer
from runtime.sim.sensors import kernels_unused, nest_beacon
from runtime.sim.trace import Trace, TraceWriter
from runtime.sim.world import World, WorldConfig


@dataclass
class Result:
    behavior: str
    arena: str
    robots: int
    seed: int
    ticks: int
    metrics: Metrics
    state_names: list[str]
    labels: list[str]
    final_states: np.ndarray
    transition_counts: np.ndarray
    first_fired: np.ndarray  # the tick each transition first fired, -1 never
    wall_seconds: float
    params: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    observer: Observer | None = None  # items, declared metrics (runtime.sim.observer)
    path_metrics: bool = True  # False in an arena without a goal, or for a behaviour without
    # `path` states: the path keys are left out

    def summary(self) -> dict:
        out = self._summary()
        if not self.path_metrics:
            for key in PATH_KEYS:
                del out[key]
        if self.observer is not None:
            out.update(self.observer.summary())
        return out

    def _summary(self) -> dict:
        mt = self.metrics
        counts = np.bincount(self.final_states, minlength=len(self.state_names))
        return {
            "behavior": self.behavior,
            "arena": self.arena,
            "robots": self.robots,
            "seed": self.seed,
            "ticks": self.ticks,
            "formed": mt.formed,
            "formation_tick": mt.formation_tick,
            "path_length_m": round(mt.path_length, 4) if mt.formed else None,
            "formation_path_length_m": round(mt.formation_length, 4) if mt.formed else None,
            "settled_tick": mt.settled_tick,
            "path_intact": mt.intact,
            "path": [list(p) for p in mt.path] if mt.formed else [],
            "active_robot_seconds": round(mt.active_robot_seconds, 3),
            "engaged_robots": mt.engaged_robots,
            "state_counts": {name: int(c) for name, c in zip(self.state_names, counts, strict=True)},
            "transition_counts": {lb: int(c) for lb, c in zip(self.labels, self.transition_counts, strict=True)},
            "first_fired": {lb: (int(t) if t >= 0 else None) for lb, t in zip(self.labels, self.first_fired, strict=True)},
            "wall_seconds": round(self.wall_seconds, 3),
        }


PATH_KEYS = ("formed", "formation_tick", "path_length_m", "formation_path_length_m", "settled_tick",
             "path_intact", "path")
"""The summary's keys about the path (nest to goal), absent when the arena has no goal or the
behaviour no `path` state."""


def failure_schedule(n: int, fraction: float, start: int, end: int, seed: int) -> dict[int, np.ndarray]:
    """Robots that fail and when: ``fraction`` of the swarm, at uniform ticks in [start, end)."""
    rng = np.random.default_rng([seed, 0xFA11])
    k = int(round(fraction * n))
    robots = rng.choice(n, size=k, replace=False)
    ticks = rng.integers(start, max(end, start + 1), size=k)
    schedule: dict[int, list] = {}
    for r, t in zip(robots, ticks, strict=True):
        schedule.setdefault(int(t), []).append(int(r))
    return {t: np.array(r) for t, r in schedule.items()}


def simulate(graph: m.StateGraph, arena: Arena, robots: int, seed: int, max_ticks: int = 30000,
             params: dict | None = None, config: WorldConfig | None = None, trace: TraceWriter | None = None,
             progress=None, stop_when_formed: bool = True, failures: dict[int, np.ndarray] | None = None,
             hold_ticks: int = 50, measure=None, stop=None, record=None) -> Result:
    """One trial. Beyond the path: ``measure``, the declared metrics (anything
    :func:`runtime.sim.swarm_metrics.as_specs` takes); ``stop(view) -> bool``, asked every
    tick whether the run ends there; ``record``, per-robot arrays for the trace (name ->
    ``fn(view)``); see :mod:`runtime.sim.observer`."""
    started = wallclock.perf_counter()
    program = Program(graph, params)
    program.check_arena(arena)  # the item kinds it names
    config = replace(config or WorldConfig(), rab_bytes=program.message_size)  # the layout's bytes
    # a fresh machine: the kernels compile on every core before the first tick
    prebuild(skip=kernels_unused(arena, config))
    world = World(arena, robots, seed=seed, config=config)
    ctx = primitives.Context(percepts=None, tick=0, seed=seed, n=robots, config=config,
                             go_straight_angle=program.steering["go_straight_angle"],
                             diffusion_delta=program.steering["diffusion_delta"], world=world)
    run = program.start(robots, seed, ctx)
    metrics = Metrics(robots, config.tick, config.camera_range,
                      nest_beacon(arena) or tuple(arena.start_centroid),
                      None if arena.goal is None else tuple(arena.goal), arena.obstacle_union(),
                      hold_ticks=hold_ticks)
    observer = Observer.start(world, run, program, arena, measure, stop, record, trace)
    if observer is not None:
        run.metric_source = observer.declared  # `stop when` reads the metrics of each tick
    percepts = world.sense(np.full(robots, palette.OFF), run.payload())
    for phase in world.timings:  # the timings cover the ticks only, not this first look
        world.timings[phase] = 0.0
    interpreter_time = 0.0
    tick = 0
    loop_started = wallclock.perf_counter()
    for tick in range(max_ticks):
        if failures and tick in failures:
            world.fail(failures[tick])
        t0 = wallclock.perf_counter()
        wheels, leds, payload = run.step(percepts, world.alive)
        interpreter_time += wallclock.perf_counter() - t0
        on_path = run.on_path(world.alive)
        active = ~program.idle_states[run.state] & world.alive
        metrics.update(tick, world.position, on_path, active)
        if trace is not None:
            trace.record(tick, world.position, world.heading, run.state, leds, world.alive, run.fired)
        if observer is not None:
            observer.update(tick, active)
        if progress is not None:
            progress(tick)
        if observer is not None and observer.stopping:
            break  # the caller's stop hook
        if run.finished(world.alive, settled=stop_when_formed and metrics.settled):
            break  # the behaviour's `stop` rule, or by default: the path settled, every robot terminal
        percepts = world.step(wheels, leds, payload)
    loop_seconds = wallclock.perf_counter() - loop_started
    timings = dict(world.timings, interpreter=interpreter_time)
    timings["other"] = max(0.0, loop_seconds - sum(timings.values()))  # metrics, bookkeeping
    return Result(behavior=graph.name, arena=arena.name, robots=robots, seed=seed, ticks=tick + 1,
                  metrics=metrics, state_names=program.state_names, labels=program.labels,
                  final_states=run.state.astype(np.int64), transition_counts=run.transition_counts,
                  first_fired=run.first_fired, wall_seconds=wallclock.perf_counter() - started, params=program.params, timings=timings,
                  observer=observer,
                  # a path to report needs a goal to reach and states that make it
                  path_metrics=arena.goal is not None and any(st.path for st in graph.states))


def trace_meta(result: Result, graph: m.StateGraph, arena: Arena, config: WorldConfig) -> dict:
    """The ``meta`` of a trace: what ran, the names behind the arrays' indices, the summary."""
    return {
        "format": "fsmlang-trace/1",
        "behavior": graph.name,
        "arena": arena.name,
        "arena_file": arena.source_path,
        "seed": result.seed,
        "robots": result.robots,
        "tick_seconds": config.tick,
        "states": result.state_names,
        "labels": result.labels,
        # each label's declared edge: its source states (comma-separated) and its target
        "transitions": [[", ".join(t.sources), t.target] for t in graph.transitions],
        "colours": list(palette.COLOURS),
        "landmarks": list(palette.LANDMARKS),
        "summary": result.summary(),
    }


@dataclass
class Run:
    """One trial's outcome: ``summary`` (what ``fsmlang simulate --json`` prints), the
    :class:`Result` behind it, and the :class:`Trace` when one was recorded."""

    summary: dict
    result: Result
    trace: Trace | None = None


def trial(graph: m.StateGraph, arena: Arena, robots: int, seed: int, max_ticks: int = 30000,
          params: dict | None = None, config: WorldConfig | None = None,
          failures: dict[int, np.ndarray] | None = None, trace_every: int | None = None,
          progress=None, hold_ticks: int = 50, measure=None, stop=None, record=None) -> Run:
    """:func:`simulate`, recording one tick in ``trace_every`` (None: no trace)."""
    config = config or WorldConfig()
    writer = TraceWriter(trace_every) if trace_every else None
    result = simulate(graph, arena, robots, seed, max_ticks, params, config, trace=writer,
                      progress=progress, failures=failures, hold_ticks=hold_ticks,
                      measure=measure, stop=stop, record=record)
    trace = writer.trace(trace_meta(result, graph, arena, config)) if writer is not None else None
    return Run(result.summary(), result, trace)
