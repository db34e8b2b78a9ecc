"""What a run measures and records beyond its path: items, declared metrics, a stop hook and
recorded per-robot arrays. :func:`runtime.sim.simulate.simulate` makes one :class:`Observer`
when a run has any of them (None otherwise: a run without them does nothing more than before)
and calls :meth:`Observer.update` once a tick, after the control step and the path metrics:

1. the declared metrics (:mod:`runtime.sim.swarm_metrics`) are evaluated on a
   :class:`~runtime.sim.swarm_metrics.SwarmView` of the tick;
2. the trace, on a recorded tick, gets the items (positions, holders, deliveries), the metrics'
   values and the recorded per-robot arrays (``record``: name -> ``fn(view) -> (N,)``, or
   ``(fn, dtype)`` with dtype ``float32``, ``int16`` or ``bool``; by default from the first
   values: bool, int16 for integers, float32);
3. the stop hook ``stop(view) -> bool`` is asked whether the run ends at this tick (the tick
   is recorded first).

:meth:`summary` gives what the run's summary adds: ``"items"`` (per kind: delivered, available,
carried) where the arena has items, ``"metrics"`` (each declared metric's value at the last tick)
where any is declared.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from runtime.sim.swarm_metrics import DeclaredMetrics, MetricError, SwarmView, as_specs
from runtime.sim.trace import EXTRA_DTYPES, TraceWriter, extra_dtype


class Observer:
    def __init__(self, world, run, program, arena, metrics=None, stop: Callable | None = None,
                 record: Mapping | None = None, trace: TraceWriter | None = None):
        self.world, self.run, self.program = world, run, program
        specs = as_specs(metrics)
        self.declared = DeclaredMetrics(specs, program, arena) if specs else None
        self.stop_hook = stop
        self.record = {}
        for name, spec in (record or {}).items():
            fn, dtype = spec if isinstance(spec, tuple) else (spec, None)
            if not callable(fn) or (dtype is not None and dtype not in EXTRA_DTYPES):
                raise MetricError(f"record.{name}: a function, or (function, one of "
                                  f"{', '.join(EXTRA_DTYPES)})")
            self.record[name] = [fn, dtype]
        self.trace = trace
        self.stopping = False
        self._described = False

    @classmethod
    def start(cls, world, run, program, arena, metrics=None, stop=None, record=None,
              trace=None) -> Observer | None:
        """An observer, or None when the run has nothing for one to do. A program may bring
        its own declarations (the behaviour's): ``program.metrics`` (what :func:`as_specs`
        takes) go before the caller's, ``program.trace_record`` (name -> function) under the
        caller's ``record``."""
        own = getattr(program, "metrics", None)
        if own:
            metrics = [*as_specs(own), *as_specs(metrics)]
        own_record = getattr(program, "trace_record", None)
        if own_record:
            record = {**own_record, **(record or {})}
        if world.items is None and not metrics and stop is None and not record:
            return None
        return cls(world, run, program, arena, metrics, stop, record, trace)

    def _describe(self, view: SwarmView) -> None:
        items = self.world.items
        extra = {}
        for name, entry in self.record.items():
            if entry[1] is None:
                entry[1] = extra_dtype(entry[0](view))
            extra[name] = entry[1]
        self.trace.describe(
            items=None if items is None else [
                {"name": k.name, "radius": k.radius, "grey": k.grey, "rgb": list(k.rgb)}
                for k in items.kinds],
            item_kind=None if items is None else items.kind,
            metrics=None if self.declared is None else self.declared.names, extra=extra)
        self._described = True

    def update(self, tick: int, active: np.ndarray) -> None:
        view = SwarmView(tick, self.world, self.run, self.program, active)
        if self.declared is not None:
            self.declared.update(view)
        if self.trace is not None and self.trace.records(tick):
            if not self._described:
                self._describe(view)
            items = self.world.items
            self.trace.record_more(
                tick,
                items=None if items is None else (items.positions(self.world.position),
                                                  items.holder, items.delivered),
                metrics=None if self.declared is None else self.declared.row(),
                extra={name: fn(view) for name, (fn, _) in self.record.items()})
        if self.stop_hook is not None and self.stop_hook(view):
            self.stopping = True

    def summary(self) -> dict:
        out = {}
        if self.world.items is not None:
            out["items"] = self.world.items.counts()
        if self.declared is not None:
            out["metrics"] = self.declared.summary()
        return out


__all__ = ["Observer"]
