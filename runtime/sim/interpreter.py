"""The interpreter: a StateGraph compiled into a program run over numpy arrays of all robots.

Each expression of the graph is compiled once into a closure. Per tick the program groups the
robots by state and evaluates that state's guards, actions, LED and motion over the group at
once: no per-robot Python in the loop. Sensor queries and motion primitives
(``runtime.sim.primitives``) are computed for the whole swarm and indexed, so one query shared by
several guards costs one evaluation per tick (cached by call site when its arguments cannot
change within the tick).

Semantics of one control step, for every robot (ARGoS's ControlStep):
0. (the first step only) the variables whose initial values are not constants are computed, in
   declaration order, and the robots enter the initial state (its ``on entry``);
1. the ``every tick`` actions run, whatever its state;
2. the transitions leaving its state are tried in the graph's order; the first whose guard holds
   fires: the source's ``on exit`` actions, the transition's actions, then the state changes
   (``time_in_state`` restarts) and the target's ``on entry`` actions run;
3. the ``on tick`` actions of the state it is now in run;
4. its LED and motion are those of that state; motion goes through the wheel-turning mechanism
   (a plain motion's length is the fraction of ``max_speed``, a velocity's the speed itself);
5. message fields are encoded into the bytes it broadcasts (values saturate to the field's range).
A robot that has failed does nothing: LED off, wheels still, nothing sent.
6. the world actions (``pick_up``, ``drop``) the robots ran in their actions this step happen,
   together, after it: every robot that dropped, then every robot that picked up (``pick_up``
   before the ``pick_up(KIND)``s, these in alphabetical order of kind), one call of the world's
   each (``World.drop``, ``World.pick_up``), whatever state each robot ran it in. A robot sees the
   effect on the next tick's percepts (``carrying``, ``ground``).

Beyond the robots: ``Program.metrics`` are the behaviour's ``metric`` declarations as
:class:`~runtime.sim.swarm_metrics.MetricSpec`s (a built-in, an aggregate of a compiled robot
expression, or any expression of them as a function of the tick's view), which the run's
observer evaluates after every control step; ``stop when`` reads their values of this tick
(``Run.metric_source``). ``Program.trace_record`` is the ``record`` declaration: name ->
``(fn(view), dtype)`` for the trace. :meth:`Program.check_arena` refuses, before a run, an arena
that lacks an item kind the behaviour names.

Locals (``let``) live in ``Run.locals``: one array over robots per binding (its slot), written
where the binding is evaluated and read by the expressions in its scope, also per received
message (the receiver's value). A binding inside a message predicate holds a value per message
row instead (``Run.message_locals``), read only by the predicate it is in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from fsmlang import catalogue, palette
from fsmlang import model as m
from fsmlang.errors import FsmlangError
from fsmlang.expressions import evaluate_constant
from fsmlang.overrides import resolve_params
from runtime.sim import kernels, primitives, swarm_metrics
from runtime.sim.steering import wheel_speeds


class ArenaMismatch(FsmlangError):
    """A behaviour that names what the arena does not have (an item kind): exit 2."""


_NAMES = ("item", "place", "state")  # constants that stand for a name (catalogue.NAME_ARGS)


def walk(node):
    """Every model node in ``node`` (a node, or a tuple or dict of them), depth first."""
    stack = [node]
    while stack:
        x = stack.pop()
        if isinstance(x, m.Node):
            yield x
            stack.extend(getattr(x, f) for f in type(x).model_fields)
        elif isinstance(x, tuple | list):
            stack.extend(x)
        elif isinstance(x, dict):
            stack.extend(x.values())


def item_kinds(graph: m.StateGraph) -> dict[str, m.Location]:
    """Each item kind the behaviour names (``carrying(food)``, ``pick_up(food)``,
    ``delivered(food)``), with the place of its first use."""
    found: dict[str, m.Location] = {}
    owners = [*graph.variables, *graph.states, *graph.transitions, *graph.metrics,
              *([graph.stop] if graph.stop else [])]
    # in the order they stand in their files (a file's declarations before the next file's)
    owners.sort(key=lambda o: ("", 0, 0) if o.location is None
                else (o.location.path, o.location.line, o.location.column))
    for owner in owners:
        for x in walk(owner):
            if isinstance(x, m.Const) and x.type == "item":
                found.setdefault(x.targets[0], owner.location)
    for x in walk(graph.every_tick):
        if isinstance(x, m.Const) and x.type == "item":
            found.setdefault(x.targets[0], None)
    return found


def _target_mask(names) -> int:
    mask = 0
    for name in names:
        mask |= 1 << palette.TARGET_INDEX[name]
    return mask


def _is_vector(type_name: str) -> bool:
    return type_name in ("vector", "velocity") or type_name.startswith("vector ")


def _local_key(slot: int) -> str:
    return f"\0local{slot}"


def _dtype(type_name: str):
    if type_name == "bool":
        return np.bool_
    if type_name in ("colour",):
        return np.int16
    if type_name == "target":
        return np.int64
    return np.float64


# Primitives whose value changes when a robot changes state within a control step.
_LIVE = {"time_in_state", "ticks_in_state"}
STATE = "\0state"  # the version key that state changes bump


def _reads(e) -> set[str]:
    """What an expression reads that may change during the tick: variables and message fields
    by name, locals by slot (``_local_key``), and ``STATE`` for time in state."""
    if isinstance(e, m.Ref):
        if e.scope == "local":
            return {_local_key(e.slot)}
        return {e.name} if e.scope in ("var", "field") else set()
    if isinstance(e, m.Let):
        return _reads(e.value) | _reads(e.body)
    if isinstance(e, m.Call):
        inner = set().union(*(_reads(a) for a in e.args.values())) if e.args else set()
        return inner | ({STATE} if e.name in _LIVE else set())
    if isinstance(e, m.Unary):
        return _reads(e.operand)
    if isinstance(e, m.Binary):
        return _reads(e.left) | _reads(e.right)
    if isinstance(e, m.Cond):
        return _reads(e.condition) | _reads(e.then) | _reads(e.otherwise)
    return set()


@dataclass
class CompiledState:
    index: int
    state: m.State
    led: object
    motion: object
    on_entry: object
    on_exit: object
    on_tick: object
    path_when: object  # None: every robot of a `path` state is on the path
    transitions: list  # (transition index, guard fn or None, actions fn or None), in order


class Program:
    """A behaviour ready to run for ``n`` robots."""

    def __init__(self, graph: m.StateGraph, params: dict[str, float | bool] | None = None):
        self.graph = graph
        # every parameter's value: the overrides, and those computed from them (fsmlang.overrides)
        self.params = resolve_params(graph, params or {})
        self._message_slots: set[int] = set()  # locals bound inside a message predicate
        self.state_names = [s.name for s in graph.states]
        self.state_index = {name: i for i, name in enumerate(self.state_names)}
        self.path_states = np.array([s.path for s in graph.states], dtype=bool)
        self.idle_states = np.array([s.idle for s in graph.states], dtype=bool)
        self.terminal_states = np.array([s.terminal for s in graph.states], dtype=bool)
        self.labels = [t.label for t in graph.transitions]
        self.fields = {f.name: f for f in (graph.message.fields if graph.message else ())}
        # Bytes each robot sends: the layout's size; a behaviour without a layout sends ARGoS's
        # default 10 bytes, all zero.
        self.message_size = graph.message.size if graph.message else 10
        self._var_types = {v.name: v.type for v in graph.variables}
        self.steering = {name: float(self.params.get(name, spec[1]))
                         for name, spec in catalogue.ROBOT_PARAMETERS.items()}
        # States whose motion is a plain direction (its length is the fraction of max_speed); the
        # others' are velocities (their length is the speed, as ARGoS reads a heading vector).
        self.fraction_states = np.array([s.motion is not None and s.motion.type == "vector"
                                         for s in graph.states], dtype=bool)
        self.states = [self._compile_state(i, s) for i, s in enumerate(graph.states)]
        self.every_tick = self._actions(graph.every_tick)
        self.stop_when = None
        if graph.stop is not None and graph.stop.when is not None:
            self.stop_when = self._expr(graph.stop.when)
        self.metrics = [self._metric(x) for x in graph.metrics]  # for the run's Observer
        self.trace_record = {name: self._recorded(name) for name in graph.record}
        for t_index, tr in enumerate(graph.transitions):
            guard = None if tr.guard is None else self._expr(tr.guard)
            actions = self._actions(tr.actions)
            for src in tr.sources:
                self.states[self.state_index[src]].transitions.append((t_index, guard, actions))

    def check_arena(self, arena) -> None:
        """Refuse an arena without an item kind the behaviour names (``ArenaMismatch``)."""
        have = [k.name for k in getattr(arena, "items", ())]
        for kind, where in item_kinds(self.graph).items():
            if kind not in have:
                at = f" ({where.path}:{where.line})" if where is not None else ""
                listed = ", ".join(have) or "none"
                raise ArenaMismatch(
                    f"behaviour `{self.graph.name}` names items `{kind}`{at}, but arena `{arena.name}` "
                    f"has none (its items: {listed}); run it in an arena with [[items]] name = \"{kind}\"")

    # ---- metrics and recording -----------------------------------------------------------------
    def _metric(self, d: m.Metric) -> swarm_metrics.MetricSpec:
        """A ``metric`` declaration as the observer's MetricSpec: a built-in as itself, an
        aggregate of a compiled robot expression, anything else as a function of the view."""
        e = d.expr
        if isinstance(e, m.Measure):
            return swarm_metrics.metric_spec(d.name, {"metric": e.name, **self._measure_args(e)},
                                             f"metric {d.name}")
        if isinstance(e, m.Aggregate):
            return swarm_metrics.MetricSpec(d.name, e.how, {"of": self._per_robot(e.of)})
        return swarm_metrics.MetricSpec(d.name, "value", {"of": self._swarm(e, {})})

    def _measure_args(self, e: m.Measure) -> dict:
        out = {}
        for name, value in e.args.items():
            if isinstance(value, m.Const) and value.type in _NAMES:
                out[name] = value.targets[0]
            else:
                out[name] = float(evaluate_constant(value, self.params))
        return out

    def _per_robot(self, e):
        """``fn(view) -> (N,)``: a robot expression for every robot, as the tick left them."""
        fn = self._expr(e)
        return lambda view: fn(view.run, view.run.everyone)

    def _swarm(self, e, env: dict):
        """Compile a metric's expression into ``fn(view) -> number | bool`` (NaN: undefined)."""
        if isinstance(e, m.Const):
            value = e.value
            return lambda view: value
        if isinstance(e, m.Ref):
            name = e.name
            if e.scope == "param":
                return lambda view: view.run.params[name]
            if e.scope == "metric":
                return lambda view: _number(view.metrics.get(name))
            slot = e.slot  # a local bound by a `let` of this expression
            return lambda view: env[slot]
        if isinstance(e, m.Let):
            value, body, slot = self._swarm(e.value, env), self._swarm(e.body, env), e.slot

            def bind(view):
                env[slot] = value(view)
                return body(view)

            return bind
        if isinstance(e, m.Unary):
            inner = self._swarm(e.operand, env)
            if e.op == "not":
                return lambda view: not inner(view)
            return lambda view: -inner(view)
        if isinstance(e, m.Binary):
            left, right = self._swarm(e.left, env), self._swarm(e.right, env)
            if e.op == "and":
                return lambda view: bool(left(view)) and bool(right(view))
            if e.op == "or":
                return lambda view: bool(left(view)) or bool(right(view))
            op = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": _divide, "%": _modulo,
                  "==": np.equal, "!=": np.not_equal, "<": np.less, "<=": np.less_equal,
                  ">": np.greater, ">=": np.greater_equal}[e.op]
            return lambda view: _plain(op(left(view), right(view)))
        if isinstance(e, m.Cond):
            c, a, b = self._swarm(e.condition, env), self._swarm(e.then, env), self._swarm(e.otherwise, env)
            return lambda view: a(view) if c(view) else b(view)
        if isinstance(e, m.Measure):
            spec = swarm_metrics.metric_spec(e.name, {"metric": e.name, **self._measure_args(e)}, f"metric {e.name}")
            context = SimpleNamespace(state_index=dict(self.state_index), variables=set(self._var_types),
                                      item_kinds=[])
            measure = swarm_metrics.BUILTINS[e.name].make(dict(spec.args), context)
            return lambda view: _number(measure(view))
        if isinstance(e, m.Aggregate):
            of, how = self._per_robot(e.of), e.how
            return lambda view: _number(swarm_metrics.aggregate(how, of(view), view.world.alive))
        if isinstance(e, m.Call):
            if e.name == "time":
                return lambda view: view.tick * view.run.ctx.config.tick
            if e.name == "swarm_size":
                return lambda view: float(view.run.n)
            spec = catalogue.PRIMITIVES[e.name]
            fold, args = spec.fold, [self._swarm(e.args[a.name], env) for a in spec.args if a.name in e.args]
            return lambda view: fold(*(float(a(view)) for a in args))
        raise TypeError(type(e))

    def _recorded(self, name: str):
        """``(fn(view), dtype)`` for a recorded variable (its value) or message field (the value
        it sends: rounded and saturated as encoded)."""
        if name in self._var_types:
            type_name = self._var_types[name]
            dtype = "bool" if type_name == "bool" else "int16" if type_name == "colour" else "float32"
            return (lambda view: view.run.vars[name]), dtype
        f = self.fields[name]
        dtype = "bool" if f.encoding == "flag" else "int16" if f.encoding == "enum" else "float32"
        return (lambda view: view.run.sent(name)), dtype

    # ---- compilation -------------------------------------------------------------------------
    def _compile_state(self, i: int, s: m.State) -> CompiledState:
        return CompiledState(
            index=i, state=s, led=self._expr(s.led),
            path_when=None if s.path_when is None else self._expr(s.path_when),
            motion=None if s.motion is None else self._expr(s.motion),
            on_entry=self._actions(s.on_entry), on_exit=self._actions(s.on_exit),
            on_tick=self._actions(s.on_tick), transitions=[])

    # Every compiled expression is fn(run, sel). In robot mode ``sel`` picks robots; in message
    # mode (a predicate over received messages) it picks rows of this tick's messages, and a
    # robot's own values are read for each message's receiver.

    def _target(self, e, message: bool = False):
        """Compile ``e`` where a camera target (a bit mask) is expected: a colour stands for the
        target holding just that colour."""
        if e.type != "colour":
            return self._expr(e, message)
        if isinstance(e, m.Const):
            value = _target_mask(e.targets)
            return lambda run, sel: value
        inner = self._expr(e, message)
        return lambda run, sel: np.left_shift(1, np.asarray(inner(run, sel), dtype=np.int64))

    def _expr(self, e, message: bool = False):
        """Compile ``e`` into fn(run, sel) (see above)."""
        if isinstance(e, m.Const):
            if e.type == "colour":
                value = palette.COLOUR_INDEX[e.targets[0]]
            elif e.type == "target":
                value = _target_mask(e.targets)
            elif e.type in _NAMES:  # an item kind, a place, a state: its name
                value = e.targets[0]
            else:
                value = e.value
            return lambda run, sel: value
        if isinstance(e, m.Ref) and e.scope == "metric":  # in `stop when`: one value for all
            name = e.name
            return lambda run, sel: run.metric_value(name)
        if isinstance(e, m.Ref):
            name = e.name
            if e.scope == "local":
                slot = e.slot
                if slot in self._message_slots:  # bound in this predicate: one value per message row
                    return lambda run, sel: run.message_locals[slot]
                if message:
                    return lambda run, sel: run.at_receivers("locals", slot, sel)
                return lambda run, sel: run.locals[slot][sel]
            if e.scope == "param":
                return lambda run, sel: run.params[name]
            if e.scope == "received":
                return lambda run, sel: run.received(name)[sel]
            table = "vars" if e.scope == "var" else "fields"
            if message:
                return lambda run, sel: run.at_receivers(table, name, sel)
            return lambda run, sel: getattr(run, table)[name][sel]
        if isinstance(e, m.Call):
            return self._call(e, message)
        if isinstance(e, m.Unary):
            inner = self._expr(e.operand, message)
            op = np.logical_not if e.op == "not" else np.negative
            return lambda run, sel: op(inner(run, sel))
        if isinstance(e, m.Binary):
            return self._binary(e, message)
        if isinstance(e, m.Let):
            return self._let(e, message)
        if isinstance(e, m.Cond):
            branch = self._target if e.type == "target" else self._expr
            c, a, b = self._expr(e.condition, message), branch(e.then, message), branch(e.otherwise, message)
            vector = _is_vector(e.type)
            # Each branch only for the robots that take it, where that saves reading messages
            # (see _lazy): the same values, over fewer message rows.
            lazy = not message and not vector and e.type != "target" and _lazy(e.then, e.otherwise)
            # A group that takes one branch whole (the same condition for every robot of it)
            # evaluates that branch alone, where the other keeps no state of its call sites
            # and the value is the one np.where gives (a float array; a bool one for a
            # condition): the same values, one branch's work.
            one_branch = not message and e.type != "target" and not _keeps_site_state(e.then, e.otherwise)
            shape = (2,) if vector else ()

            def choose(run, sel):
                cv = np.asarray(c(run, sel))
                if one_branch and cv.dtype == np.bool_ and cv.shape == sel.shape:
                    held = np.count_nonzero(cv)
                    if held == 0 or held == cv.size:
                        taken = (a if held else b)(run, sel)
                        if (isinstance(taken, np.ndarray) and taken.shape == cv.shape + shape
                                and taken.dtype == (np.bool_ if e.type == "bool" else np.float64)):
                            return taken
                        # else (a constant, say: cheap) both branches below, for np.where's type
                if lazy and cv.dtype == np.bool_ and cv.shape == sel.shape:
                    then, otherwise = a(run, sel[cv]), b(run, sel[~cv])
                    out = np.empty(cv.shape, dtype=np.result_type(then, otherwise))
                    out[cv] = then
                    out[~cv] = otherwise
                    return out
                return np.where(cv[:, None] if vector and cv.ndim else cv, a(run, sel), b(run, sel))

            return choose
        raise TypeError(type(e))

    def _let(self, e: m.Let, message: bool):
        slot, key = e.slot, _local_key(e.slot)
        compile_value = self._target if e.value.type == "target" else self._expr
        value = compile_value(e.value, message)
        if message:
            self._message_slots.add(slot)
            body = self._expr(e.body, message)

            def bind_rows(run, sel):
                run.message_locals[slot] = value(run, sel)
                return body(run, sel)

            return bind_rows
        body = self._expr(e.body, message)
        type_name = e.value.type

        def bind(run, sel):
            run.store_local(slot, type_name, sel, value(run, sel))
            run.versions[key] = run.versions.get(key, 0) + 1
            return body(run, sel)

        return bind

    def _binary(self, e: m.Binary, message: bool):
        if message and e.op in ("and", "or"):
            return self._message_logical(e)
        operand = self._target if e.op == "|" else self._expr
        left, right = operand(e.left, message), operand(e.right, message)
        ops = {
            "+": np.add, "-": np.subtract, "*": np.multiply, "/": _divide, "%": _modulo,
            "==": np.equal, "!=": np.not_equal, "<": np.less, "<=": np.less_equal,
            ">": np.greater, ">=": np.greater_equal, "and": np.logical_and, "or": np.logical_or,
            "|": np.bitwise_or,
        }
        op = ops[e.op]
        if _is_vector(e.type) and e.op in ("*", "/"):
            base = op

            def op(a, b):  # a scalar weight per robot multiplies its (x, y)
                a = np.asarray(a)
                b = np.asarray(b)
                if a.ndim == 1:
                    a = a[:, None]
                if b.ndim == 1:
                    b = b[:, None]
                with np.errstate(invalid="ignore", over="ignore"):  # 0 * inf: NaN, which stands still
                    return base(a, b)

        if e.op in ("and", "or"):
            # The right side is skipped where the left side decides every robot: it could not
            # change the value, and evaluating it has no effect (the primitives a boolean can
            # hold keep no state; random draws are keyed by tick and robot, not drawn in turn).
            # Where it reads messages per robot (see _lazy) it is evaluated for the undecided
            # robots alone: the same values, over fewer message rows.
            decisive = e.op == "or"
            lazy = not message and _lazy(e.right)

            def logical(run, sel):
                a = left(run, sel)
                if isinstance(a, np.ndarray) and a.ndim == 1 and a.dtype == np.bool_:
                    held = np.count_nonzero(a)  # cheaper than any() / all() on small arrays
                    if held == (a.size if decisive else 0):
                        return (np.ones if decisive else np.zeros)(a.shape, dtype=bool)
                    if lazy and a.shape == sel.shape:
                        undecided = ~a if decisive else a
                        out = a.copy()
                        out[undecided] = op(a[undecided], right(run, sel[undecided]))
                        return out
                return op(a, right(run, sel))

            return logical
        return lambda run, sel: op(left(run, sel), right(run, sel))

    def _message_logical(self, e: m.Binary):
        """``and`` / ``or`` in a message predicate, over rows of messages. Its operands (the
        whole chain of the one operator) are taken in order of cost: first those that read only
        what the message itself says (the sender's fields, its range), which need no receiver's
        value gathered for each row; each next operand is evaluated on the rows the ones before
        left undecided alone, where those are fewer than half (the chain's nest end, a `formed`
        flag: most messages answer the first question). A predicate has no effects, and ``and``
        and ``or`` of booleans do not depend on the order: the same values, over fewer rows."""
        parts = list(_chain(e, e.op))
        # a local bound around the chain holds one value per row of the whole selection: its
        # operands then all see that selection
        bound_outside = any(isinstance(x, m.Ref) and x.scope == "local" and x.slot in self._message_slots
                            for part in parts for x in walk(part))
        parts.sort(key=lambda x: not _said_by_sender(x))  # stable: the author's order otherwise
        fns = [self._expr(x, message=True) for x in parts]
        decisive = e.op == "or"
        combine = np.logical_or if decisive else np.logical_and

        def logical(run, sel, fns=fns):
            a = _row_bools(fns[0](run, sel), run, sel)
            if len(fns) == 1:
                return a
            undecided = ~a if decisive else a
            count = np.count_nonzero(undecided)
            if count == 0:  # a fresh array: ``a`` may be a value kept for the tick
                return (np.ones if decisive else np.zeros)(a.shape, dtype=bool)
            if bound_outside or 2 * count >= a.size:
                return combine(a, logical(run, sel, fns[1:]))
            at = np.flatnonzero(undecided)
            out = a.copy()
            out[at] = logical(run, (at + (sel.start or 0)) if isinstance(sel, slice) else sel[at], fns[1:])
            return out

        return logical

    def _call(self, e: m.Call, message: bool):
        spec = catalogue.PRIMITIVES[e.name]
        if not message and e.name in _ELEMENTWISE:
            return self._elementwise(e, spec)
        impl = primitives.IMPLEMENTATIONS[e.name]
        arg_fns = {}
        if spec.kind == "sender":  # inside a predicate: the sender of each message row
            if e.name == "sender.bearing":  # the bearings of these rows alone (see Percepts.bearing_at)
                return lambda run, sel: (run.percepts.msg_bearing[sel] if isinstance(sel, slice)
                                         else run.percepts.bearing_at(sel))
            return lambda run, sel: run.percepts.msg_range[sel]
        for arg in spec.args:
            if arg.name not in e.args:
                continue
            if arg.type in ("pred", "per_message"):
                arg_fns[arg.name] = self._expr(e.args[arg.name], message=True)
            elif arg.type == "target":
                arg_fns[arg.name] = self._target(e.args[arg.name])
            else:
                arg_fns[arg.name] = self._expr(e.args[arg.name])
        # a local bound inside the predicate itself does not make it depend on the robot
        inner = {_local_key(slot) for slot in self._message_slots}
        reads = sorted(_reads(e) - inner)
        pred_args = {a.name: a.type for a in spec.args if a.type in ("pred", "per_message")}
        # A predicate over messages that reads robot state is evaluated on the deciding robots'
        # messages only (kept, with the query's value, where those are a slice of rows: see
        # Run.message_rows); everything else is computed once per tick for the whole swarm and
        # kept until an action changes what it reads (the versions of those names).
        cacheable = not (reads and pred_args)
        # Primitives marked `per_site` (random ones, and those keeping per-robot state between
        # ticks) belong to their call site: each site draws its own numbers, keeps its own state.
        random = spec.per_site
        stream = {"stream": e.site} if random else {}
        # Identical calls in several states share one value (the call itself, exactly, is the
        # key); random ones keep their site.
        site = (e.site,) if random else e.model_dump_json()
        args = [(name, fn, pred_args.get(name)) for name, fn in arg_fns.items()]
        # a message argument read on a slice of rows is kept by its text and what it reads
        row_keys = {name: (e.args[name].model_dump_json(), sorted(_reads(e.args[name]) - inner))
                    for name in arg_fns if name in pred_args}

        def whole(run, robots):
            """The primitive for every robot (see above)."""
            rows = None if cacheable else run.message_rows(robots)
            key = None
            if cacheable:
                key = (site, *[run.versions.get(v, 0) for v in reads]) if reads else site
            elif isinstance(rows, slice) and not random:
                # the same query on the same rows, nothing it reads written since: the same
                # value (a random one draws again, as it did)
                key = (site, rows.start, rows.stop, *[run.versions.get(v, 0) for v in reads])
            if key is not None:
                value = run.cache.get(key)
                if value is not None:
                    return value
            kwargs = dict(stream)
            for name, fn, kind in args:
                if kind is None:
                    kwargs[name] = fn(run, run.everyone)
                elif cacheable:
                    kwargs[name] = fn(run, slice(None))
                else:
                    text, arg_reads = row_keys[name]
                    kwargs[name] = run.over_rows(fn, kind, rows, text, arg_reads)
            value = impl(run.ctx, **kwargs)
            if key is not None:
                run.cache[key] = value
            return value

        if message:
            def per_message(run, sel):
                receivers = run.percepts.receiver_index[sel]
                return whole(run, run.everyone)[receivers]

            return per_message
        return lambda run, idx: whole(run, idx)[idx]

    def _elementwise(self, e: m.Call, spec):
        """An arithmetic primitive that works number by number (``abs``, ``min``, ...), as an
        operator is: on the robots asked about alone, its arguments evaluated for them (the
        values the primitive gives for every robot, at a fraction of the calls)."""
        fn = _ELEMENTWISE[e.name]
        operands = [self._expr(e.args[a.name]) for a in spec.args]

        def elementwise(run, sel):
            values = fn(*(np.asarray(x(run, sel), dtype=np.float64) for x in operands))
            return values if values.shape == sel.shape else np.full(sel.shape, values)

        return elementwise

    def _actions(self, actions):
        compiled = [self._action(a) for a in actions]
        if not compiled:
            return None

        def run_all(run, idx):
            for fn in compiled:
                fn(run, idx)

        return run_all

    def _action(self, a):
        if isinstance(a, m.Act):  # a plain `drop` puts the item down wherever the robot stands
            arg = next(iter(a.args.values())).targets[0] if a.args else "anywhere" if a.name == "drop" else None
            key = (a.name, arg)

            def act(run, idx):
                if idx.size:
                    run.request(key, idx)

            return act
        if isinstance(a, m.Bind):
            slot, key, type_name = a.slot, _local_key(a.slot), a.value.type
            value = self._target(a.value) if type_name == "target" else self._expr(a.value)

            def bind(run, idx):
                if idx.size:
                    run.store_local(slot, type_name, idx, value(run, idx))
                    run.versions[key] = run.versions.get(key, 0) + 1

            return bind
        if isinstance(a, m.If):
            cond = self._expr(a.condition)
            then, otherwise = self._actions(a.then), self._actions(a.otherwise)

            def run_if(run, idx):
                c = _holds(cond(run, idx), idx)
                held = np.count_nonzero(c)  # cheaper than any() / all() on small arrays
                if then is not None and held:
                    then(run, idx[c])
                if otherwise is not None and held < c.size:
                    otherwise(run, idx[~c])

            return run_if
        table, name, op = ("vars" if a.scope == "var" else "fields"), a.target, a.op
        declared = self._var_types.get(name) if a.scope == "var" else None
        value = self._target(a.value) if declared == "target" else self._expr(a.value)

        def assign(run, idx):
            if idx.size == 0:
                return
            store = getattr(run, table)[name]
            v = value(run, idx)
            if op == "=":
                store[idx] = v
            elif op == "+=":
                store[idx] = store[idx] + v
            else:
                store[idx] = store[idx] - v
            # after the write: what the value read of `name` (cached under its version) is of
            # the old values, and must not stand for the new ones
            run.versions[name] = run.versions.get(name, 0) + 1

        return assign

    # ---- running -----------------------------------------------------------------------------
    def start(self, n: int, seed: int, ctx) -> Run:
        return Run(self, n, seed, ctx)


# Primitives computed number by number with results exact in IEEE arithmetic (no library
# routine whose last bit could depend on how many numbers it is given at once).
_ELEMENTWISE = {
    "abs": np.abs, "min": np.minimum, "max": np.maximum, "floor": np.floor, "ceil": np.ceil,
    "clamp": lambda x, low, high: np.minimum(np.maximum(x, low), high),
}

IEEE = {"divide": "ignore", "over": "ignore", "invalid": "ignore"}
"""A controller's arithmetic is IEEE's: ``exp`` of a large number is inf, ``inf - inf`` NaN
(which stands still, compares false); values, not warnings, while the interpreter runs."""


def _number(value):
    """A metric's value for arithmetic: None (undefined) is NaN."""
    return math.nan if value is None else value


def _plain(value):
    """A numpy scalar as a Python one (a metric's value)."""
    return value.item() if isinstance(value, np.generic) else value


def _holds(value, robots: np.ndarray) -> np.ndarray:
    """A condition's value as one bool per robot of ``robots`` (a constant holds for all)."""
    value = np.asarray(value, dtype=bool)
    return value if value.shape == robots.shape else np.broadcast_to(value, robots.shape)


def _divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.divide(a, b)


def _modulo(a, b):
    """Floored, as Python's ``%`` (the result has the divisor's sign); NaN for a zero divisor."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mod(a, b)


def _decoded(f, column: np.ndarray, next_column: np.ndarray | None) -> np.ndarray:
    """A message field's values (SI units) from its byte ``column`` (and the next one, for u16)."""
    if f.encoding == "flag":
        return (column if f.bit is None else column & (1 << f.bit)) != 0
    if f.encoding == "u16":
        return (column * 256.0 + next_column) * f.scale
    return column * f.scale


def _lazy(*branches) -> bool:
    """Whether evaluating these expressions for fewer robots saves work: one of them asks a
    question of the messages that depends on the robot asking (a predicate reading its
    variables: evaluated on those robots' message rows alone, see Program._call), and none
    calls a primitive of its own call site (random draws, state kept between ticks), which
    must see every robot it saw before."""
    if _keeps_site_state(*branches):
        return False
    calls = [x for e in branches for x in walk(e) if isinstance(x, m.Call)]
    return any(_reads(x) and any(a.type in ("pred", "per_message") for a in catalogue.PRIMITIVES[x.name].args)
               for x in calls)


def _chain(e, op: str):
    """The operands of a chain of one operator (``a and b and c``), left to right."""
    if isinstance(e, m.Binary) and e.op == op:
        yield from _chain(e.left, op)
        yield from _chain(e.right, op)
    else:
        yield e


def _made_of(e, leaf) -> bool:
    """Whether every leaf of ``e`` (a constant, a reference, a call) passes ``leaf``, through
    its operators and conditionals (a `let` does not)."""
    if isinstance(e, m.Unary):
        return _made_of(e.operand, leaf)
    if isinstance(e, m.Binary):
        return _made_of(e.left, leaf) and _made_of(e.right, leaf)
    if isinstance(e, m.Cond):
        return all(_made_of(x, leaf) for x in (e.condition, e.then, e.otherwise))
    return isinstance(e, m.Const | m.Ref | m.Call) and leaf(e)


def _said_by_sender(e) -> bool:
    """Whether a message predicate's operand reads only what each message itself carries: the
    sender's fields, its range, constants and parameters (no receiver's value, no primitive)."""
    def leaf(x) -> bool:
        if isinstance(x, m.Ref):
            return x.scope in ("received", "param")
        return isinstance(x, m.Const) or x.name == "sender.range"

    return _made_of(e, leaf)


def _row_bools(value, run, sel) -> np.ndarray:
    """A predicate operand's value as one bool per message row of ``sel`` (a constant holds for
    every row)."""
    value = np.asarray(value, dtype=bool)
    if value.ndim:
        return value
    rows = len(run.percepts.msg_receiver)
    count = len(range(*sel.indices(rows))) if isinstance(sel, slice) else len(sel)
    return np.full(count, bool(value))


def _keeps_site_state(*branches) -> bool:
    """Whether these expressions call a primitive of its own call site (random draws, state
    kept between ticks), which must see every robot it saw before, every tick."""
    return any(isinstance(x, m.Call) and catalogue.PRIMITIVES[x.name].per_site
               for e in branches for x in walk(e))


def _static(e) -> bool:
    """Whether ``e`` is known before the run starts: constants and parameters only."""
    return _made_of(e, lambda x: isinstance(x, m.Const) or (isinstance(x, m.Ref) and x.scope == "param"))


class Run:
    """The per-robot state of one program over one swarm, advanced one control step at a time."""

    def __init__(self, program: Program, n: int, seed: int, ctx):
        self.program = program
        self.n = n
        self.seed = seed
        self.ctx = ctx
        self.params = program.params
        self.everyone = np.arange(n)
        self.state = np.full(n, program.state_index[program.graph.initial_state.name], dtype=np.int16)
        self.entered_tick = np.zeros(n, dtype=np.int64)
        self.tick = 0
        self.cache: dict = {}
        self.versions: dict[str, int] = {}  # bumped when an action writes a name (see _call)
        self.locals: dict[int, np.ndarray] = {}  # `let` bindings by slot, over robots
        self.message_locals: dict[int, object] = {}  # bindings inside a predicate, per message row
        self.percepts = None
        self._received: dict = {}
        self.vars = {}
        self.fields = {name: np.zeros(n, dtype=_dtype(f.type)) for name, f in program.fields.items()}
        self._payload = np.zeros((n, program.message_size), dtype=np.uint8)
        self._encoded: dict[str, int] = {}  # field -> the version its bytes in _payload encode
        self._encoded_values: dict[str, np.ndarray] = {}  # field -> the values they encode
        self.mechanism = np.zeros(n, dtype=np.int8)
        self.requests: dict[tuple, np.ndarray] = {}  # world actions of this step: key -> robots
        self.metric_source = None  # the run's DeclaredMetrics (its values of this tick), if any
        self.transition_counts = np.zeros(len(program.labels), dtype=np.int64)
        self.first_fired = np.full(len(program.labels), -1, dtype=np.int64)  # tick, -1 never
        self.fired = np.full(n, -1, dtype=np.int16)  # transition fired this tick, -1 none
        # Initial values: constants now; the others (sensors, random draws, other variables) at
        # the first control step, in declaration order.
        self._initial = []
        for v in program.graph.variables:
            compile_ = program._target if v.type == "target" else program._expr
            fn = compile_(v.initial)
            if _static(v.initial):
                self.vars[v.name] = np.full(n, fn(self, self.everyone), dtype=_dtype(v.type))
            else:
                self.vars[v.name] = np.zeros(n, dtype=_dtype(v.type))
                self._initial.append((v.name, fn))

    def store_local(self, slot: int, type_name: str, idx, value) -> None:
        """Write a `let` binding's value for the robots ``idx``."""
        store = self.locals.get(slot)
        if store is None:
            shape = (self.n, 2) if _is_vector(type_name) else (self.n,)
            store = self.locals[slot] = np.zeros(shape, dtype=np.float64 if _is_vector(type_name)
                                                 else _dtype(type_name))
        store[idx] = value

    def request(self, key: tuple, idx: np.ndarray) -> None:
        """Robots ``idx`` ran the world action ``key`` (``("pick_up", kind)``, ``("drop", place)``)."""
        mask = self.requests.get(key)
        if mask is None:
            mask = self.requests[key] = np.zeros(self.n, dtype=bool)
        mask[idx] = True

    def act(self) -> None:
        """The world actions of this step, together (see the module docstring, 6.)."""
        requests, self.requests = self.requests, {}
        world = self.ctx.world
        if world is None or not requests:
            return
        anywhere, nest = requests.get(("drop", "anywhere")), requests.get(("drop", "nest"))
        if anywhere is not None:
            world.drop(anywhere, "anywhere")
        if nest is not None:
            world.drop(nest if anywhere is None else nest & ~anywhere, "nest")
        kinds = sorted(k for name, k in requests if name == "pick_up" and k is not None)
        if ("pick_up", None) in requests:
            world.pick_up(requests[("pick_up", None)])
        for kind in kinds:
            world.pick_up(requests[("pick_up", kind)], kind=kind)

    def metric_value(self, name: str) -> float:
        """A declared metric's value at this tick (NaN: undefined, or not measured)."""
        values = getattr(self.metric_source, "values", None) or {}
        value = values.get(name)
        return math.nan if value is None else float(value)

    def sent(self, name: str) -> np.ndarray:
        """What every robot sends in field ``name`` (SI): its value as encoded, rounded and
        saturated to the field's range."""
        f = self.program.fields[name]
        values = self.fields[name]
        if f.encoding == "flag":
            return np.asarray(values, dtype=np.int64) != 0
        counts = np.clip(np.rint(np.nan_to_num(np.asarray(values, dtype=np.float64) / f.scale, nan=0.0)),
                         0, f.max_count)
        return counts * f.scale

    def finished(self, alive: np.ndarray, settled: bool = False) -> bool:
        """Whether the run ends after this tick's control step: the behaviour's `stop` rule
        (``stop when COND``: COND holds for every alive robot; ``stop never``: not before the tick
        cap), or by default once the path has ``settled`` or every alive robot is terminal."""
        program = self.program
        stop = program.graph.stop
        if stop is None:
            return settled or bool(alive.any() and program.terminal_states[self.state[alive]].all())
        if program.stop_when is None:
            return False
        idx = np.flatnonzero(alive)
        with np.errstate(**IEEE):
            return bool(idx.size) and bool(_holds(program.stop_when(self, idx), idx).all())

    def message_rows(self, robots: np.ndarray) -> np.ndarray | slice:
        """Rows of this tick's messages received by ``robots`` (sorted, as every selection of
        robots is), in CSR order; or the run of rows from the first robot's to the last's, a
        slice, where the robots' own rows are at least half of it (all of it for consecutive
        robots: every robot alive, say). A slice reads the rows' values as views, and costs
        less to evaluate a predicate on than gathering the robots' rows; the rows between are
        other robots' messages, whose values the robots asked for never read."""
        start = self.percepts.msg_start
        if robots.size == 0:
            return np.zeros(0, dtype=np.int64)
        if robots[-1] - robots[0] == robots.size - 1:  # consecutive: no need to count
            return slice(int(start[robots[0]]), int(start[robots[-1] + 1]))
        first, count = start[robots], start[robots + 1] - start[robots]
        total = int(count.sum())
        span = slice(int(first[0]), int(start[robots[-1] + 1]))
        if 2 * total >= span.stop - span.start:
            return span
        offsets = np.repeat(first - np.cumsum(count) + count, count)
        return offsets + np.arange(total)

    def over_rows(self, fn, kind: str, rows, text: str, reads) -> np.ndarray:
        """A message argument (``kind`` "pred" or "per_message") for every row of this tick's
        messages: ``fn`` on ``rows``, zero elsewhere. On a slice of rows it is kept for the tick
        by its ``text`` and the versions of what it ``reads``: the queries that share a
        predicate (``from_follower``, say) compute it once."""
        key = None
        if isinstance(rows, slice):
            key = ("\0rows", kind, text, rows.start, rows.stop, *[self.versions.get(v, 0) for v in reads])
            full = self.cache.get(key)
            if full is not None:
                return full
        full = np.zeros(len(self.percepts.msg_receiver), dtype=bool if kind == "pred" else np.float64)
        full[rows] = fn(self, rows)
        if key is not None:
            self.cache[key] = full
        return full

    def at_receivers(self, table: str, name, sel) -> np.ndarray:
        """A robot's own value (``table``: "vars", "fields" or "locals", by name or slot) for
        the message rows ``sel``: its receiver's. Over a slice of rows it is read from the
        value for every row, gathered once per tick and version of what it reads, which
        the message predicates of the tick share."""
        values = getattr(self, table)[name]
        receiver = self.percepts.receiver_index
        if not isinstance(sel, slice):
            return values[receiver[sel]]
        version = _local_key(name) if table == "locals" else name
        key = ("\0receivers", table, name, self.versions.get(version, 0))
        every = self.cache.get(key)
        if every is None:
            every = self.cache[key] = values[receiver]
        return every[sel]

    def received(self, name: str) -> np.ndarray:
        """A field's value in every message received this tick (SI units): decoded once per
        sender from the bytes it sent, then one value per message (percepts that carry each
        message's own bytes, as tests build them, are decoded message by message)."""
        value = self._received.get(name)
        if value is None:
            f, p = self.program.fields[name], self.percepts
            per_sender = p.payloads is not None
            column = (lambda k: p.payloads[:, k]) if per_sender else p.msg_byte
            value = _decoded(f, column(f.offset), column(f.offset + 1) if f.encoding == "u16" else None)
            if per_sender:
                value = value[p.sender_index]
            self._received[name] = value
        return value

    def payload(self) -> np.ndarray:
        """Every robot's message bytes (a fresh array). A field's bytes are encoded again only
        after an action has written the field (its version, see ``_call``) and its values are
        not those last encoded (most writes, every tick, write what the field held)."""
        for name, f in self.program.fields.items():
            version = self.versions.get(name, 0)
            if self._encoded.get(name) == version:
                continue
            self._encoded[name] = version
            values = self.fields[name]
            if np.array_equal(values, self._encoded_values.get(name)):
                continue
            self._encoded_values[name] = values.copy()
            if f.encoding == "flag":
                counts = values.astype(np.int64) != 0
            else:  # saturated to the field's counts; an undefined value (NaN) sends 0
                counts = np.clip(np.rint(np.nan_to_num(np.asarray(values, dtype=np.float64) / f.scale,
                                                       nan=0.0)), 0, f.max_count)
            counts = counts.astype(np.int64)
            if f.encoding == "u16":
                self._payload[:, f.offset] = counts >> 8
                self._payload[:, f.offset + 1] = counts & 0xFF
            elif f.bit is not None:  # a flag sharing its byte: only its bit changes
                column = self._payload[:, f.offset] & ~np.uint8(1 << f.bit)
                self._payload[:, f.offset] = column | (counts << f.bit).astype(np.uint8)
            else:
                self._payload[:, f.offset] = counts
        return self._payload.copy()

    def step(self, percepts, alive: np.ndarray):
        """One control step on this tick's percepts: returns (wheels (N,2), leds (N,), payload)."""
        with np.errstate(**IEEE):
            return self._step(percepts, alive)

    def _step(self, percepts, alive: np.ndarray):
        self.percepts = percepts
        self.cache.clear()
        self._received.clear()
        self.ctx.percepts = percepts
        self.ctx.tick = self.tick
        self.ctx.time_in_state = (self.tick - self.entered_tick) * self.ctx.config.tick
        self.ctx.ticks_in_state = (self.tick - self.entered_tick).astype(np.float64)
        program = self.program
        self.fired[:] = -1
        self.message_locals.clear()
        if self.tick == 0:  # initial values, then robots enter the initial state (`on entry` once)
            for name, fn in self._initial:
                self.vars[name][:] = fn(self, self.everyone)
                self.versions[name] = self.versions.get(name, 0) + 1
            first = program.states[int(self.state[0])] if self.n else None
            if first is not None and first.on_entry is not None:
                first.on_entry(self, np.flatnonzero(alive))
        if program.every_tick is not None:
            program.every_tick(self, np.flatnonzero(alive))
        groups = self._groups(alive)
        moved = self.versions.get(STATE, 0)
        for cs, idx in zip(program.states, groups, strict=True):
            remaining = idx
            for t_index, guard, actions in cs.transitions:
                if remaining.size == 0:
                    break
                if guard is None:
                    fire, remaining = remaining, remaining[:0]
                else:
                    g = _holds(guard(self, remaining), remaining)
                    fire, remaining = remaining[g], remaining[~g]
                if fire.size:
                    self._fire(cs, t_index, actions, fire)
        if self.versions.get(STATE, 0) != moved:  # a transition fired: regroup
            groups = self._groups(alive)
        for cs, idx in zip(program.states, groups, strict=True):
            if idx.size and cs.on_tick is not None:
                cs.on_tick(self, idx)
        leds = np.full(self.n, palette.OFF, dtype=np.int16)
        vectors = np.zeros((self.n, 2))
        # on-tick actions change no state, so the groups still hold
        for cs, idx in zip(program.states, groups, strict=True):
            if idx.size == 0:
                continue
            leds[idx] = cs.led(self, idx)
            if cs.motion is not None:
                vectors[idx] = cs.motion(self, idx)
        st = program.steering
        fraction = program.fraction_states[self.state] if program.fraction_states.any() else None
        wheels = wheel_speeds(vectors, self.mechanism, st["hard_turn_angle"], st["soft_turn_angle"],
                              st["no_turn_angle"], st["max_speed"], fraction=fraction)
        payload = self.payload()
        if not alive.all():
            wheels[~alive] = 0.0
            payload[~alive] = 0
        if self.requests:
            self.act()
        self.tick += 1
        return wheels, leds, payload

    def on_path(self, alive: np.ndarray) -> np.ndarray:
        """Which robots form the path now: alive, in a `path` state, and its `when` holding."""
        with np.errstate(**IEEE):
            return self._on_path(alive)

    def _on_path(self, alive: np.ndarray) -> np.ndarray:
        on = self.program.path_states[self.state] & alive
        for cs in self.program.states:
            if cs.path_when is None or not cs.state.path:
                continue
            idx = np.flatnonzero(on & (self.state == cs.index))
            if idx.size:
                holds = _holds(cs.path_when(self, idx), idx)
                on[idx[~holds]] = False
        return on

    def _groups(self, alive: np.ndarray) -> list[np.ndarray]:
        """The alive robots of each state, in index order (one counting sort, compiled)."""
        ordered, bounds = kernels.group_by_key(self.state, alive, len(self.program.states))
        return [ordered[bounds[i]:bounds[i + 1]] for i in range(len(self.program.states))]

    def _fire(self, source: CompiledState, t_index: int, actions, idx: np.ndarray):
        program = self.program
        target = program.states[program.state_index[program.graph.transitions[t_index].target]]
        if source.on_exit is not None:
            source.on_exit(self, idx)
        if actions is not None:
            actions(self, idx)
        self.state[idx] = target.index
        self.entered_tick[idx] = self.tick
        self.versions[STATE] = self.versions.get(STATE, 0) + 1
        self.ctx.time_in_state[idx] = 0.0
        self.ctx.ticks_in_state[idx] = 0.0
        if target.on_entry is not None:
            target.on_entry(self, idx)
        self.transition_counts[t_index] += idx.size
        if self.first_fired[t_index] < 0:
            self.first_fired[t_index] = self.tick
        self.fired[idx] = t_index


__all__ = ["Program", "Run"]
