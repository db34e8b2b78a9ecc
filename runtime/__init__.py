"""The runtime: a behaviour's StateGraph run for every robot of a swarm of foot-bots.

The front door is :func:`simulate` (one trial, from a notebook or a script). Behind it, by
role: ``runtime.sim`` (the simulation core: arena, world, sensors, kernels, interpreter,
metrics, trace), ``runtime.view`` (replay page, frames, plots, arena pictures),
``runtime.experiments`` (sweeps: spec, plan, executors, store, report) and ``runtime.cli`` (the
runtime's subcommands of ``fsmlang``).
"""

from __future__ import annotations

import math
import os
from dataclasses import fields
from typing import TYPE_CHECKING, Any

import fsmlang  # first: it pins numpy's loops before numpy loads
from runtime.sim.trace import Trace, load_trace

if TYPE_CHECKING:
    from fsmlang.model import StateGraph
    from runtime.sim.arena import Arena
    from runtime.sim.simulate import Run
    from runtime.sim.world import WorldConfig


def simulate(behavior: StateGraph | str | os.PathLike, arena: Arena | str | os.PathLike = "open1", *,
             robots: int = 100, seed: int = 1, max_ticks: int = 30000,
             params: dict[str, Any] | None = None, world: WorldConfig | dict | None = None,
             failures: float | dict | None = None, trace: bool = False, trace_every: int = 1,
             hold_ticks: int = 50, progress=None, metrics=None, stop=None, record=None) -> Run:
    """Run one trial and return its :class:`~runtime.sim.simulate.Run`: ``.summary`` (the dict
    ``fsmlang simulate --json`` prints) and, with ``trace=True``, ``.trace`` (one tick in
    ``trace_every``; ``.trace.save(path)`` writes the ``.npz`` that ``fsmlang replay`` reads).

    ``behavior``: a StateGraph (``fsmlang.load``), a ``.fsm`` path, or a controller's text.
    ``arena``: an Arena, a shipped arena's name or a ``.toml`` path. ``params``: overrides by
    name, as ``--set`` takes them (``"60cm"``) or as numbers in SI units. ``world``: a
    WorldConfig or a dict of its fields. ``failures``: the fraction of robots that fail (at
    uniform ticks over the run), or ``{"fraction", "from", "until"}``. ``progress``: called
    with each tick. ``metrics``: swarm metrics to evaluate every tick (``{"largest_cluster":
    {"within": "30cm"}, "energy": {}}``, ``["order", "delivered:food"]``, see
    ``runtime.sim.swarm_metrics``), in ``.summary["metrics"]`` and the trace; ``stop``: a
    function of a ``SwarmView`` that ends the run when true; ``record``: per-robot arrays to
    trace, name -> function of a ``SwarmView``. Raises ``fsmlang.FsmlangError`` subclasses for
    bad input.
    """
    from fsmlang.errors import UsageError
    from fsmlang.model import StateGraph
    from fsmlang.overrides import parse_sets
    from runtime.sim.arena import Arena, load_arena
    from runtime.sim.simulate import failure_schedule, trial
    from runtime.sim.world import WorldConfig

    graph = behavior if isinstance(behavior, StateGraph) else fsmlang.load(behavior)
    arena = arena if isinstance(arena, Arena) else load_arena(arena)
    if robots < 1:
        raise UsageError(f"robots: {robots}; a swarm needs at least 1 robot")
    known = {p.name: p for p in graph.params}
    values = {}
    for name, value in (params or {}).items():
        if isinstance(value, str):
            values.update(parse_sets(graph, [f"{name}={value}"]))
        elif name not in known:
            raise UsageError(f"params: `{graph.name}` has no parameter `{name}`")
        elif (known[name].type == "bool") != isinstance(value, bool) or not math.isfinite(value):
            raise UsageError(f"params: `{name}` is a {known[name].type}, not {value!r}")
        else:
            values[name] = value
    if isinstance(world, WorldConfig):
        config = world
    else:
        unknown = sorted(set(world or {}) - {f.name for f in fields(WorldConfig)})
        if unknown:
            raise UsageError(f"world: WorldConfig has no field `{unknown[0]}`")
        config = WorldConfig(**(world or {}))
    schedule = None
    if failures:
        f = failures if isinstance(failures, dict) else {"fraction": failures}
        schedule = failure_schedule(robots, f["fraction"], f.get("from", 0), f.get("until") or max_ticks, seed)
    return trial(graph, arena, robots, seed, max_ticks, values or None, config, schedule,
                 trace_every if trace else None, progress, hold_ticks, measure=metrics, stop=stop,
                 record=record)


def __getattr__(name: str):
    if name == "Run":  # imported on first use: `import runtime` loads no physics
        from runtime.sim.simulate import Run

        return Run
    raise AttributeError(f"module 'runtime' has no attribute {name!r}")


__all__ = ["Run", "Trace", "load_trace", "simulate"]
