"""Declared metrics: numbers about the whole swarm, evaluated every tick.

A run declares the metrics it wants (an experiment spec's ``[metrics]`` table, ``fsmlang simulate
--metric``, ``runtime.simulate(metrics=...)``); each is evaluated after every control step over
all alive robots (failed robots leave every metric), and its value at the last tick goes into
the run's summary (``"metrics"``), its time series into the trace. They cost nothing when none
is declared. The built-ins (``BUILTINS``; arguments in SI, or as text with a unit, ``"30cm"``):

* ``delivered`` (``kind``: one item kind, default all): items delivered to the nest so far.
* ``available`` / ``carried`` (``kind``): items on the floor / being carried now.
* ``energy`` (``per_item`` = 1000, ``per_active_tick`` = 1): ARGoS's foraging score,
  ``per_item`` x items delivered so far - ``per_active_tick`` x the robot-ticks spent active
  (alive, in a state not marked ``idle``) so far.
* ``largest_cluster`` (``within``, a distance, required): robots in the largest connected group
  when robots whose centres are at most ``within`` apart are linked (a robot alone is a group
  of 1; 0 with no robot alive).
* ``mean_nn_distance`` / ``min_nn_distance``: the mean / smallest distance (m, centre to centre)
  from each robot to its nearest neighbour (undefined, None, with fewer than 2 robots).
* ``order``: the polarisation order parameter ``|mean of the robots' unit heading vectors|``,
  1 when all head the same way, about 0 when headings are random.
* ``in_state`` (``state``: a state's name, or a list of names): robots in those states.
* ``active``: robots alive in states not marked ``idle``.
* ``sum``, ``mean``, ``min``, ``max``, ``count`` (``of``): an aggregate of a per-robot array over
  the alive robots (``count``: how many are non-zero / true). ``of`` is a behaviour's variable
  by name, or ``x``, ``y``, ``heading``, ``carrying`` or ``delivered_by`` (items each robot has
  delivered); from Python, any function ``fn(view) -> (N,) array`` of a :class:`SwarmView`
  (the interpreter's compiled expressions plug in here: ``lambda view: expr(view.run,
  view.run.everyone)``). An empty swarm makes ``mean``, ``min`` and ``max`` undefined (None).
* ``value`` (``of``, a function ``fn(view) -> number``): anything else; a behaviour's ``metric``
  that combines built-ins (``clustered / swarm_size``) is compiled into one (NaN: undefined).

The O(N^2) ones use the compiled cell list of the sensors (``largest_cluster``) and scipy's
k-d tree (nearest neighbours): O(N log N) a tick.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fsmlang.errors import FsmlangError


class MetricError(FsmlangError, ValueError):
    """A metric declaration that cannot be used: ``field: message``."""

    exit_code = 2


@dataclass
class SwarmView:
    """What a metric, an aggregate's function and a stop hook read at one tick: ``tick``, the
    :class:`~runtime.sim.world.World` (positions, headings, alive, items), the interpreter's
    ``run`` (states, variables: ``run.state``, ``run.vars``), the ``program`` (state names,
    idle states), ``active`` ``(N,)`` (alive robots in non-idle states) and ``metrics``, the
    declared metrics' values at this tick (filled in declared order, so a stop hook sees them
    all)."""

    tick: int
    world: Any
    run: Any
    program: Any
    active: np.ndarray
    metrics: dict[str, float | None] = field(default_factory=dict)

    @property
    def alive(self) -> np.ndarray:
        return self.world.alive

    @property
    def position(self) -> np.ndarray:
        return self.world.position

    @property
    def heading(self) -> np.ndarray:
        return self.world.heading

    @property
    def state(self) -> np.ndarray:
        return self.run.state


# --------------------------------------------------------------------------- arguments

_LENGTH = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(m|cm|mm)?\s*$")
_SCALE = {None: 1.0, "m": 1.0, "cm": 0.01, "mm": 0.001}


def parse_length(value, where: str) -> float:
    """A distance: a number (metres) or text with a unit (``"30cm"``, ``"0.3m"``, ``"300mm"``)."""
    if isinstance(value, bool):
        raise MetricError(f"{where}: {value!r} is not a distance; write e.g. 30cm or 0.3")
    if isinstance(value, int | float):
        v = float(value)
    else:
        m = _LENGTH.match(str(value))
        if not m:
            raise MetricError(f"{where}: {value!r} is not a distance; write e.g. 30cm, 0.3m or 0.3")
        v = float(m.group(1)) * _SCALE[m.group(2)]
    if not (math.isfinite(v) and 0.0 < v <= 1000.0):
        raise MetricError(f"{where}: {value!r}: a distance above 0 and at most 1 km")
    return v


def parse_number(value, where: str) -> float:
    try:
        if isinstance(value, bool):
            raise ValueError
        v = float(value)
    except (TypeError, ValueError):
        raise MetricError(f"{where}: {value!r} is not a number") from None
    if not math.isfinite(v) or abs(v) > 1e12:
        raise MetricError(f"{where}: {value!r}: a finite number of at most 1e12")
    return v


def _names(value, where: str) -> list[str]:
    items = value if isinstance(value, list | tuple) else [value]
    if not items or not all(isinstance(x, str) and x for x in items):
        raise MetricError(f"{where}: {value!r}: a name, or a list of names")
    return list(items)


def _name(value, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise MetricError(f"{where}: {value!r}: a name")
    return value


# --------------------------------------------------------------------------- the built-ins

@dataclass(frozen=True)
class Builtin:
    """A built-in metric: its arguments (name -> (parser, default, required)), the one that
    ``--metric NAME:ARG`` sets, whether its values are whole numbers, and ``make(args,
    context) -> fn(view) -> value``."""

    name: str
    summary: str
    args: dict[str, tuple[Callable, Any, bool]]
    main: str | None
    integral: bool
    make: Callable


def _kind_mask(items, kind: str | None) -> np.ndarray:
    if kind is None:
        return np.ones(len(items.kind), dtype=bool)
    return items.kind == items.names.index(kind)


def _make_delivered(args, ctx):
    kind = args.get("kind")

    def value(view):
        items = view.world.items
        if items is None:
            return 0
        return int(items.delivered.sum() if kind is None else items.delivered[items.names.index(kind)])

    return value


def _make_holding(which: str):
    def make(args, ctx):
        kind = args.get("kind")

        def value(view):
            items = view.world.items
            if items is None:
                return 0
            mine = _kind_mask(items, kind)
            held = items.holder == -1 if which == "available" else items.holder >= 0
            return int(np.count_nonzero(mine & held))

        return value

    return make


def _make_energy(args, ctx):
    per_item, per_tick = args.get("per_item", 1000.0), args.get("per_active_tick", 1.0)
    spent = [0]

    def value(view):
        spent[0] += int(np.count_nonzero(view.active))
        items = view.world.items
        delivered = 0 if items is None else int(items.delivered.sum())
        v = per_item * delivered - per_tick * spent[0]
        return int(v) if float(v).is_integer() else float(v)

    return value


def alive_positions(view) -> np.ndarray:
    return np.ascontiguousarray(view.world.position[view.world.alive], dtype=np.float64)


def largest_cluster(positions: np.ndarray, within: float) -> int:
    """Robots in the largest group linked by centre distances of at most ``within``."""
    n = len(positions)
    if n == 0:
        return 0
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from runtime.sim import kernels

    pairs = kernels.neighbour_pairs(np.ascontiguousarray(positions, dtype=np.float64), float(within))
    if not len(pairs):
        return 1
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return int(np.bincount(labels).max())


def nearest_neighbour_distances(positions: np.ndarray) -> np.ndarray:
    """Each robot's distance to its nearest neighbour (k-d tree); empty with fewer than 2."""
    if len(positions) < 2:
        return np.zeros(0)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(positions).query(positions, k=2)
    return d[:, 1]


def order_parameter(headings: np.ndarray) -> float | None:
    """``|mean unit heading|`` (None for no robot)."""
    if len(headings) == 0:
        return None
    return float(math.hypot(float(np.cos(headings).mean()), float(np.sin(headings).mean())))


def _make_cluster(args, ctx):
    within = args["within"]
    return lambda view: largest_cluster(alive_positions(view), within)


def _make_nn(reduce):
    def make(args, ctx):
        def value(view):
            d = nearest_neighbour_distances(alive_positions(view))
            return float(reduce(d)) if len(d) else None

        return value

    return make


def _make_order(args, ctx):
    return lambda view: order_parameter(view.world.heading[view.world.alive])


def _make_in_state(args, ctx):
    names = args["state"]
    index = np.array([ctx.state_index[s] for s in names], dtype=np.int64)

    def value(view):
        return int(np.count_nonzero(np.isin(view.run.state, index) & view.world.alive))

    return value


def _make_active(args, ctx):
    return lambda view: int(np.count_nonzero(view.active))


ROBOT_ARRAYS: dict[str, Callable] = {
    "x": lambda view: view.world.position[:, 0],
    "y": lambda view: view.world.position[:, 1],
    "heading": lambda view: view.world.heading,
    "carrying": lambda view: view.world.carrying(),
    "delivered_by": lambda view: (view.world.items.delivered_by if view.world.items is not None
                                  else np.zeros(view.world.n, dtype=np.int64)),
}
"""Per-robot arrays an aggregate's ``of`` may name besides the behaviour's variables."""


def per_robot(of) -> Callable:
    """``fn(view) -> (N,)`` for an aggregate's ``of``: a function itself, a built-in array's
    name (``ROBOT_ARRAYS``), or a behaviour variable's name (``view.run.vars[name]``)."""
    if callable(of):
        return of
    if of in ROBOT_ARRAYS:
        return ROBOT_ARRAYS[of]
    return lambda view: view.run.vars[of]


def aggregate(how: str, values: np.ndarray, alive: np.ndarray):
    """``sum`` / ``mean`` / ``min`` / ``max`` / ``count`` of ``values`` over the alive robots."""
    v = np.broadcast_to(np.asarray(values), alive.shape)[alive]
    if how == "count":
        return int(np.count_nonzero(v))
    if how == "sum":
        s = v.sum()
        return int(s) if v.dtype.kind in "iub" else float(s)
    if not len(v):
        return None
    r = {"mean": np.mean, "min": np.min, "max": np.max}[how](v.astype(np.float64))
    return float(r)


def _make_aggregate(how: str):
    def make(args, ctx):
        fn = per_robot(args["of"])
        return lambda view: aggregate(how, fn(view), view.world.alive)

    return make


def _of(value, where: str):
    if callable(value):
        return value
    return _name(value, where)


def _function(value, where: str):
    if not callable(value):
        raise MetricError(f"{where}: {value!r}: a function of the tick's view (from Python, or a "
                          "behaviour's `metric` expression)")
    return value


def _make_value(args, ctx):
    return args["of"]


_KIND = {"kind": (lambda v, w: _name(v, w), None, False)}
BUILTINS: dict[str, Builtin] = {b.name: b for b in [
    Builtin("delivered", "items delivered to the nest so far", _KIND, "kind", True, _make_delivered),
    Builtin("available", "items on the floor now", _KIND, "kind", True, _make_holding("available")),
    Builtin("carried", "items being carried now", _KIND, "kind", True, _make_holding("carried")),
    Builtin("energy", "ARGoS foraging's energy: per_item x delivered - per_active_tick x active robot-ticks",
            {"per_item": (parse_number, 1000.0, False), "per_active_tick": (parse_number, 1.0, False)},
            None, False, _make_energy),
    Builtin("largest_cluster", "robots in the largest group linked within a distance",
            {"within": (parse_length, None, True)}, "within", True, _make_cluster),
    Builtin("mean_nn_distance", "mean distance to the nearest neighbour (m)", {}, None, False,
            _make_nn(np.mean)),
    Builtin("min_nn_distance", "smallest distance to a nearest neighbour (m)", {}, None, False,
            _make_nn(np.min)),
    Builtin("order", "|mean unit heading| (polarisation)", {}, None, False, _make_order),
    Builtin("in_state", "robots in the given states", {"state": (_names, None, True)}, "state", True,
            _make_in_state),
    Builtin("active", "alive robots in states not marked idle", {}, None, True, _make_active),
    *[Builtin(how, f"the {how} of a per-robot array over the alive robots",
              {"of": (_of, None, True)}, "of", how == "count", _make_aggregate(how))
      for how in ("sum", "mean", "min", "max", "count")],
    Builtin("value", "any function of the tick's view (a behaviour's `metric` expression, or Python)",
            {"of": (_function, None, True)}, "of", False, _make_value),
]}


# --------------------------------------------------------------------------- declarations

NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class MetricSpec:
    """One declared metric: its ``name`` (the summary's key and the column), the built-in it
    is (``metric``) and its arguments, checked and in SI (an aggregate's ``of`` may be a
    function)."""

    name: str
    metric: str
    args: Mapping[str, Any] = field(default_factory=dict)

    def plain(self) -> dict:
        """As plain data (JSON, pickling to workers); a function ``of`` cannot be."""
        if any(callable(v) for v in self.args.values()):
            raise MetricError(f"metric {self.name}: a function cannot leave this process")
        return {"name": self.name, "metric": self.metric, **self.args}


def metric_spec(name: str, table: Mapping[str, Any] | None = None, where: str | None = None) -> MetricSpec:
    """Check one declaration: ``name`` (a built-in, or any name with ``metric = "builtin"`` in
    ``table``) and its arguments. ``where`` prefixes error messages (default ``metrics.NAME``)."""
    where = where or f"metrics.{name}"
    if not isinstance(table, Mapping):
        raise MetricError(f"{where}: {table!r}: a table of the metric's arguments, e.g. "
                          f'{{within = "30cm"}}, or {{}} for none')
    table = dict(table)
    if not isinstance(name, str) or not NAME.match(name):
        raise MetricError(f"{where}: {name!r} is not a name (letters, digits and _)")
    named = "metric" in table
    metric = table.pop("metric", name)
    if not isinstance(metric, str) or metric not in BUILTINS:
        known = ", ".join(BUILTINS)
        hint = "" if named else \
            f'; to name one yourself, write {name} = {{metric = "largest_cluster", ...}}'
        raise MetricError(f"{where}: no metric `{metric}` (known: {known}){hint}")
    b = BUILTINS[metric]
    args = {}
    for key, value in table.items():
        if key not in b.args:
            allowed = ", ".join(b.args) or "none"
            raise MetricError(f"{where}.{key}: `{metric}` has no argument `{key}` (its arguments: {allowed})")
        args[key] = b.args[key][0](value, f"{where}.{key}")
    for key, (_, default, required) in b.args.items():
        if key not in args and required:
            raise MetricError(f"{where}: `{metric}` needs `{key}`")
        if key not in args and default is not None:
            args[key] = default
    return MetricSpec(name, metric, args)


def parse_option(text: str) -> MetricSpec:
    """``--metric [LABEL=]NAME[:ARG]``: ``largest_cluster:30cm``, ``energy``,
    ``delivered:food``, ``resting=in_state:Resting``, ``mean_budget=mean:budget``."""
    where = f"--metric {text}"
    label, _, rest = text.rpartition("=") if "=" in text else ("", "", text)
    metric, _, arg = rest.partition(":")
    metric = metric.strip()
    if metric not in BUILTINS:
        raise MetricError(f"{where}: no metric `{metric}` (known: {', '.join(BUILTINS)})")
    b = BUILTINS[metric]
    table: dict[str, Any] = {"metric": metric}
    if arg:
        if b.main is None:
            raise MetricError(f"{where}: `{metric}` takes no argument")
        table[b.main] = arg.split(",") if b.main == "state" else arg
    return metric_spec(label.strip() or metric, table, where)


def as_specs(metrics) -> list[MetricSpec]:
    """Metric declarations from what callers give: MetricSpecs, ``{name: table}`` mappings, a
    list of ``{"name", "metric", ...}`` dicts, or ``--metric`` texts. Names must be unique."""
    if metrics is None:
        return []
    out: list[MetricSpec] = []
    if isinstance(metrics, Mapping):
        out = [metric_spec(k, v) for k, v in metrics.items()]
    else:
        for m in metrics:
            if isinstance(m, MetricSpec):
                out.append(m)
            elif isinstance(m, str):
                out.append(parse_option(m))
            elif isinstance(m, Mapping):
                m = dict(m)
                name = m.pop("name", m.get("metric"))
                out.append(metric_spec(name, m))
            else:
                raise MetricError(f"metrics: {m!r} is not a metric declaration")
    seen = set()
    for s in out:
        if s.name in seen:
            raise MetricError(f"metrics.{s.name}: declared twice; give each its own name "
                              f"(e.g. {s.name}_2 = {{metric = \"{s.metric}\", ...}}, or "
                              f"--metric {s.name}_2={s.metric}:ARG)")
        seen.add(s.name)
    return out


@dataclass
class _Context:
    state_index: dict[str, int]
    variables: set[str]
    item_kinds: list[str]


class DeclaredMetrics:
    """The declared metrics of one run, compiled against its program and arena; call
    :meth:`update` once a tick. ``names``, ``values`` (the last tick's) and :meth:`series`
    (``(T, K)`` float64, NaN where undefined)."""

    def __init__(self, specs: Sequence[MetricSpec], program, arena):
        ctx = _Context(dict(program.state_index), {v.name for v in program.graph.variables},
                       [k.name for k in getattr(arena, "items", ())])
        self.specs = list(specs)
        self.names = [s.name for s in self.specs]
        self.integral = [BUILTINS[s.metric].integral for s in self.specs]
        self._fns = []
        for s in self.specs:
            where = f"metrics.{s.name}"
            kind = s.args.get("kind")
            if kind is not None and kind not in ctx.item_kinds:
                have = ", ".join(ctx.item_kinds) or "none"
                raise MetricError(f"{where}.kind: arena {arena.name} has no items `{kind}` (its items: {have})")
            for st in s.args.get("state", ()) if s.metric == "in_state" else ():
                if st not in ctx.state_index:
                    raise MetricError(f"{where}.state: `{program.graph.name}` has no state `{st}` "
                                      f"(its states: {', '.join(ctx.state_index)})")
            of = s.args.get("of")
            if isinstance(of, str) and of not in ROBOT_ARRAYS and of not in ctx.variables:
                raise MetricError(f"{where}.of: `{of}` is neither a variable of `{program.graph.name}` "
                                  f"nor one of {', '.join(ROBOT_ARRAYS)}")
            self._fns.append(BUILTINS[s.metric].make(dict(s.args), ctx))
        self.values: dict[str, float | int | None] = {}
        self._rows: list[list[float]] = []

    def update(self, view: SwarmView) -> dict[str, float | int | None]:
        """Evaluate every metric at ``view``'s tick (each sees the earlier ones in
        ``view.metrics``); returns the values by name."""
        view.metrics = self.values = {}
        for name, fn in zip(self.names, self._fns, strict=True):
            self.values[name] = fn(view)
        self._rows.append([np.nan if v is None else float(v) for v in self.values.values()])
        return self.values

    def row(self) -> np.ndarray:
        """The last tick's values, ``(K,)`` float64 (NaN where undefined)."""
        return np.asarray(self._rows[-1] if self._rows else [np.nan] * len(self.names))

    def series(self) -> np.ndarray:
        return np.asarray(self._rows, dtype=np.float64).reshape(-1, len(self.names))

    def summary(self) -> dict[str, float | int | None]:
        """The values at the last tick, for the run's summary (floats to 6 decimals)."""
        out = {}
        for name, integral in zip(self.names, self.integral, strict=True):
            v = self.values.get(name)
            if v is None or (isinstance(v, float) and not math.isfinite(v)):
                out[name] = None
            elif integral:
                out[name] = int(v)
            else:
                out[name] = v if isinstance(v, int) else round(float(v), 6)
        return out


__all__ = ["BUILTINS", "DeclaredMetrics", "MetricError", "MetricSpec", "SwarmView", "aggregate",
           "as_specs", "largest_cluster", "metric_spec", "nearest_neighbour_distances",
           "order_parameter", "parse_length", "parse_option"]
