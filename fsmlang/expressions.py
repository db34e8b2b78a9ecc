"""Typing of expressions: every expression of a behaviour resolved, given its type and unit,
and folded when constant; calls of the catalogue checked against their signatures.

:class:`Expressions` is the half of the builder that types expressions; it reads the names the
builder has declared (``params``, ``vars``, ``fields``, ``enum_members``, ``definitions``) and
reports through its ``error``.

Names bound by ``let`` (in an expression, or in a block) are *locals*: each binding gets a slot,
unique in the graph, and its uses are ``Ref(scope="local", slot=...)``. A file-level ``let``
(a definition) and an ``action`` block are expanded where they are used, typed there as if they
were written there (the same call-site keys, the sender's fields inside a predicate); their
parameters are bound like locals. A scope is a list of frames; a ``None`` frame is a barrier
that an expansion puts up, so that a definition sees its own parameters and the file's names,
never the locals of the place it is used in.
"""

from __future__ import annotations

import difflib
import hashlib
import math
from dataclasses import dataclass

from fsmlang import catalogue, palette
from fsmlang import model as m
from fsmlang import syntax as s
from fsmlang import types as t

MAX_EXPANSION_DEPTH = 64  # definitions and action blocks expanded one inside another
MAX_EXPRESSION_DEPTH = 200  # an expression with the definitions in it expanded (the parser's limit)
MAX_EXPANSION = 20_000  # expression nodes typed through definitions and action blocks, in all:
# each use of a definition types it afresh, so ten definitions each using the one before twice
# would be a thousand copies of the first; past this the file is refused (E214)


def _suggest(name: str, candidates) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.7)
    return f"did you mean `{close[0]}`?" if close else ""


@dataclass
class _Typed:
    expr: m.Expr
    type: t.Type
    const: float | bool | None = None  # folded value when constant over params


_ERR = _Typed(m.Const(type="error"), t.ERROR)


def _const(type_: t.Type, value) -> _Typed:
    return _Typed(m.Const(type=type_.name, value=value), type_, value)


@dataclass
class _Local:
    slot: int
    type: t.Type
    context: int  # 0: a robot's value; k > 0: a value of each message of predicate context k
    const: float | bool | None = None


class _Expansion(Exception):
    """Raised out of a definition or action block that expands too far (reported once)."""


SWARM_PRIMITIVES = ("time", "swarm_size")
"""Robot primitives that are one value for the whole swarm: a metric may read them."""


class Expressions:
    """Expression typing, mixed into :class:`fsmlang.builder.Builder`."""

    # the builder sets these up (see Builder.__init__)
    # None: a robot's expression; "metric": a metric's (the swarm's; robots' values only inside
    # an aggregate); "stop": `stop when` (a robot's, which may read the metrics)
    swarm_mode: str | None = None
    current_metric: str | None = None  # the metric being typed: its name may be its built-in's
    metric_types: dict
    scopes: list
    message_context: int
    next_context: int
    next_slot: int
    expanding: list
    expansion_left: int
    depth: int

    def expr(self, e, const: bool = False, message: bool = False) -> _Typed:
        """Type ``e``. ``const``: only literals and parameters may appear (declarations).
        ``message``: inside a message predicate, field names mean the sender's values."""
        method = getattr(self, "_" + type(e).__name__.lower())
        if self.expanding:
            self.expansion_left -= 1
            if self.expansion_left < 0:
                raise _Expansion()
        if self.depth >= MAX_EXPRESSION_DEPTH:  # only through definitions: the parser bounds the rest
            self.error("E104", f"expression nested more than {MAX_EXPRESSION_DEPTH} levels deep, with the "
                               "definitions in it written out", e.span,
                       "a definition used in a definition used in ...: name a part with `let` or a `var`")
            return _ERR
        self.depth += 1
        try:
            return method(e, const, message)
        finally:
            self.depth -= 1

    def colour_expr(self, e, message: bool = False) -> _Typed:
        """Type an LED colour or a camera target: a name that is not defined is an unknown colour."""
        saved, self.colour_context = self.colour_context, True
        try:
            return self.expr(e, message=message)
        finally:
            self.colour_context = saved

    def message_expr(self, e) -> _Typed:
        """Type ``e`` as a value of each received message: a new predicate context."""
        saved = self.message_context
        self.next_context += 1
        self.message_context = self.next_context
        try:
            return self.expr(e, message=True)
        finally:
            self.message_context = saved

    def robot_expr(self, e, kind: str = "") -> _Typed:
        """Type ``e`` as a value of the robot itself (a call's argument, even inside a predicate)."""
        saved = self.message_context
        self.message_context = 0
        try:
            return self.colour_expr(e) if kind == "target" else self.expr(e)
        finally:
            self.message_context = saved

    # ---- locals --------------------------------------------------------------------------------
    def lookup_local(self, name: str) -> _Local | None:
        for frame in reversed(self.scopes):
            if frame is None:
                return None
            if name in frame:
                return frame[name]
        return None

    def bind_local(self, name: str, span: s.Span, typed: _Typed) -> _Local | None:
        """A new local ``name`` in the innermost frame (None, reported, where the name is taken)."""
        taken = self.taken_name(name)
        if taken:
            self.error("E203", f"`{name}` {taken}", span, "choose another name for the `let`")
            return None
        if typed.type.kind in ("error",):
            local = _Local(self._slot(), t.ERROR, self.message_context)
        else:
            local = _Local(self._slot(), typed.type, self.message_context,
                           typed.const if isinstance(typed.expr, m.Const) else None)
        self.scopes[-1][name] = local
        return local

    def taken_name(self, name: str) -> str:
        """Why ``name`` cannot be a local or a parameter of a definition ("" when it can)."""
        if name in self.claimed:
            return f"is already declared (line {self.claimed[name].line})"
        if name in palette.TARGET_INDEX:
            return "is a colour name"
        if catalogue.reserved(name):
            return "is a built-in primitive"
        if self.lookup_local(name) is not None:
            return "is already bound by a `let` here"
        return ""

    def _slot(self) -> int:
        self.next_slot += 1
        return self.next_slot

    # ---- leaves --------------------------------------------------------------------------------
    def _number(self, e: s.Number, const, message):
        if e.unit:
            type_, factor = t.UNITS[e.unit]
            return _const(type_, round(e.value * factor, 12))
        return _const(t.NUMBER, e.value)

    def _boolean(self, e: s.Boolean, const, message):
        return _const(t.BOOL, e.value)

    def _name(self, e: s.Name, const, message):
        name = e.dotted
        if len(e.parts) == 2 and e.parts[1] in self.fields and e.parts[0] == self.message_name:  # Data.field
            name = e.parts[1]
        local = self.lookup_local(name) if len(e.parts) == 1 else None
        if local is not None:
            if local.context and local.context != self.message_context:
                self.error("E410", f"`{name}` is a value of each message of an enclosing predicate; "
                                   "it has no meaning inside another call", e.span,
                           "bind it outside the predicate, or write the value out here")
                return _ERR
            if local.type.kind == "error":
                return _ERR
            return _Typed(m.Ref(type=local.type.name, scope="local", name=name, slot=local.slot),
                          local.type, local.const)
        if name in self.params:
            self.usage.param_reads.add(name)
            type_, value = self.params[name]
            return _Typed(m.Ref(type=type_.name, scope="param", name=name), type_, value)
        if name in self.definitions:
            return self._expand_definition(name, None, e.span, const, message)
        if name in palette.COLOUR_INDEX:
            return _Typed(m.Const(type="colour", targets=(name,)), t.COLOUR)
        if name in palette.LANDMARKS:
            return _Typed(m.Const(type="target", targets=(name,)), t.TARGET)
        if name in self.enum_members:
            return _const(t.NUMBER, float(self.enum_members[name]))
        if self.kinds.get(name) == "metric" and len(e.parts) == 1 and not (
                name == self.current_metric and name in catalogue.METRICS):  # metric order = order
            return self._metric_ref(name, e.span, const)
        if self.swarm_mode == "metric" and not const and len(e.parts) == 1 and (
                name not in self.claimed or name == self.current_metric):
            if name in catalogue.METRICS:
                return self._measure(catalogue.METRICS[name], s.Call(e, (), e.span))
            if name in catalogue.AGGREGATES:
                return self._aggregate(catalogue.AGGREGATES[name], s.Call(e, (), e.span))
        if self.swarm_mode == "metric" and not const and (name in self.vars or name in self.fields):
            self.error("E412", f"`{name}` is each robot's own; a metric is a number of the whole swarm",
                       e.span, f"aggregate it over the robots: mean({name}), min({name}), max({name}), "
                               f"sum({name}), count(...)")
            return _ERR
        if const:
            if name in self.vars or name in self.fields or name in catalogue.PRIMITIVES \
                    or self.kinds.get(name) in ("variable", "message field", "metric"):
                self.error("E408", f"`{name}` changes at run time; here only constants may appear", e.span,
                           "use parameters and literals")
                return _ERR
        if name in self.vars:
            self.usage.var_reads.add(name)
            return _Typed(m.Ref(type=self.vars[name].name, scope="var", name=name), self.vars[name])
        if name in self.fields:
            f = self.fields[name]
            type_ = t.TYPE_NAMES.get(f.type) or t.NUMBER
            if message:
                self.usage.field_reads.add(name)
                return _Typed(m.Ref(type=type_.name, scope="received", name=name), type_)
            return _Typed(m.Ref(type=type_.name, scope="field", name=name), type_)
        prim = catalogue.PRIMITIVES.get(name)
        if prim is not None:
            return self._call(s.Call(e, (), e.span), const, message)
        if name in self.claimed:  # declared but unusable (e.g. a parameter with an error)
            kind = self.kinds.get(name)
            if kind in ("parameter", "variable") and name not in self.broken:
                if kind == "parameter":
                    self.usage.param_reads.add(name)
                else:
                    self.usage.var_reads.add(name)
                self.error("E204", f"{kind} `{name}` is used before its declaration "
                                   f"(line {self.claimed[name].line})", e.span,
                           f"{kind}s are read in order: move `{'param' if kind == 'parameter' else 'var'} "
                           f"{name}` above this line")
            return _ERR
        known = list(self.params) + list(self.vars) + list(self.fields) + list(palette.TARGET_INDEX) \
            + list(catalogue.PRIMITIVES) + list(self.definitions) + list(self.metric_types)
        if self.swarm_mode == "metric":
            known += list(catalogue.METRICS)
        suggestion = _suggest(name, known)
        colour = _suggest(name, palette.TARGET_INDEX)
        if self.colour_context and (colour or not suggestion):
            self.error("E205", f"no colour named `{name}`", e.span,
                       colour or f"colours: {', '.join(palette.COLOURS)}; the camera also sees "
                                 f"{' and '.join(palette.LANDMARKS)}")
            return _ERR
        self.error("E204", f"`{name}` is not defined", e.span,
                   suggestion or "declare it with `param`, `var` or `let`, or check the spelling")
        return _ERR

    # ---- definitions (file-level `let`) --------------------------------------------------------
    def _expand_definition(self, name, args, span, const, message):
        d = self.definitions[name]
        self.usage.definition_uses.add(name)
        formals = d.formals or ()
        given = args or ()
        if any(a.keyword for a in given):
            self.error("E207", f"`{name}` takes its arguments in order, without keywords", span,
                       f"write {name}({', '.join(f for f, _ in formals)})")
            return _ERR
        if len(given) != len(formals):
            self.error("E402", f"`{name}` takes {len(formals)} argument{'s' * (len(formals) != 1)}, "
                               f"given {len(given)}", span,
                       f"it is declared: let {name}({', '.join(f for f, _ in formals)}) (line {d.name_span.line})")
            return _ERR
        if name in self.expanding:
            chain = " -> ".join(self.expanding[self.expanding.index(name):] + [name])
            self.error("E213", f"`{name}` refers to itself ({chain})", span,
                       "a definition cannot use itself; write the value out")
            return _ERR
        if len(self.expanding) >= MAX_EXPANSION_DEPTH:
            self.error("E214", f"`{name}` is used through more than {MAX_EXPANSION_DEPTH} definitions "
                               "and action blocks, one inside another", span,
                       "name a part with a `var` instead")
            return _ERR
        values = [self.expr(a.value, const, message) for a in given]
        if any(v.type.kind == "error" for v in values):
            return _ERR
        self.scopes.append(None)
        self.scopes.append({})
        locals_ = []
        try:
            for (formal, _), value in zip(formals, values, strict=True):
                local = _Local(self._slot(), value.type, self.message_context,
                               value.const if isinstance(value.expr, m.Const) else None)
                self.scopes[-1][formal] = local
                locals_.append((formal, local, value))
            body = self._expanding(name, lambda: self.expr(d.value, const, message))
        finally:
            self.scopes.pop()
            self.scopes.pop()
        if body is None or body.type.kind == "error":
            return _ERR
        for formal, local, value in reversed(locals_):
            body = _let(formal, local.slot, value, body)
        return body

    def _expanding(self, name, build):
        """``build()`` with ``name`` on the expansion stack; None where it expands too far."""
        outermost = not self.expanding
        if outermost:
            self.expansion_left = MAX_EXPANSION
        self.expanding.append(name)
        try:
            return build()
        except _Expansion:
            if not outermost:
                raise
            d = self.definitions.get(name) or self.action_blocks.get(name)
            self.error("E214", f"`{name}` expands to more than {MAX_EXPANSION:,} expressions",
                       d.name_span if d is not None else self.usage.spans.get(name),
                       "definitions that use each other several times multiply; compute a part "
                       "once in a `var` or a `let`")
            return None
        finally:
            self.expanding.pop()

    # ---- let ... in ... ------------------------------------------------------------------------
    def _let(self, e: s.Let, const, message):
        self.scopes.append({})
        bound = []
        try:
            for b in e.bindings:
                value = self.expr(b.value, const, message)
                local = self.bind_local(b.name, b.name_span, value)
                if local is None or value.type.kind == "error":
                    continue
                bound.append((b.name, local, value))
            body = self.expr(e.body, const, message)
        finally:
            self.scopes.pop()
        if body.type.kind == "error" or len(bound) != len(e.bindings):
            return _ERR
        for name, local, value in reversed(bound):
            body = _let(name, local.slot, value, body)
        return body

    # ---- calls ---------------------------------------------------------------------------------
    def bind_arguments(self, prim: catalogue.Primitive, given, span: s.Span) -> dict[str, s.Argument] | None:
        """The arguments of a call of ``prim`` by name (positional ones in order, then keywords);
        None, reported, for too many, an unknown or repeated keyword, or a missing one."""
        name = prim.name
        bound: dict[str, s.Argument] = {}
        positional = [a for a in given if a.keyword is None]
        if len(positional) > len(prim.args):
            self.error("E402", f"`{name}` takes {_arity_text(prim)}, given {len(given)}", span,
                       f"signature: {signature(prim)}")
            return None
        for arg, spec in zip(positional, prim.args):
            bound[spec.name] = arg
        names = {a.name for a in prim.args}
        for arg in given:
            if arg.keyword is None:
                continue
            if arg.keyword not in names:
                self.error("E207", f"`{name}` has no argument `{arg.keyword}`", arg.span,
                           f"signature: {signature(prim)}")
                return None
            if arg.keyword in bound:
                self.error("E207", f"argument `{arg.keyword}` is given twice", arg.span)
                return None
            bound[arg.keyword] = arg
        missing = [a.name for a in prim.args if not a.optional and a.name not in bound]
        if missing:
            self.error("E402", f"`{name}` needs {_arity_text(prim)}; missing `{'`, `'.join(missing)}`", span,
                       f"signature: {signature(prim)}")
            return None
        return bound

    def name_argument(self, prim: catalogue.Primitive, spec: catalogue.Arg, arg: s.Argument) -> m.Const | None:
        """An argument written as a bare name (``catalogue.NAME_ARGS``): an item kind, a state or
        a place, as a ``Const`` of that type; None, reported, for anything else."""
        value = arg.value
        examples = {"item": f"{prim.name}(food)", "state": f"{prim.name}(Resting)",
                    "place": f"{prim.name}(in: nest)"}
        what = {"item": "the name of an item kind, as the arena's [[items]] name it",
                "state": "the name of one of the behaviour's states",
                "place": "`nest` or `anywhere`"}[spec.type]
        if not (isinstance(value, s.Name) and len(value.parts) == 1):
            self.error("E403", f"`{spec.name}` of `{prim.name}` must be {what}", value.span,
                       f"e.g. {examples[spec.type]}")
            return None
        word = value.parts[0]
        if spec.type == "state" and word not in getattr(self, "state_names", {}):
            self.error("E200", f"no state named `{word}`", value.span,
                       _suggest(word, getattr(self, "state_names", {})) or "name one of the behaviour's states")
            return None
        if spec.type == "place" and word not in catalogue.PLACES:
            self.error("E403", f"`{spec.name}` of `{prim.name}` must be {what}, not `{word}`", value.span,
                       f"e.g. {examples['place']}")
            return None
        return m.Const(type=spec.type, targets=(word,))

    def _integer_argument(self, prim, spec, typed: _Typed, span) -> bool:
        """Whether ``typed`` is a constant integer in ``spec.integer`` (reported if not)."""
        low, high = spec.integer
        choices = ", ".join(str(k) for k in range(low, high + 1))
        if typed.const is None or isinstance(typed.const, bool):
            self.error("E408", f"`{spec.name}` of `{prim.name}` must be a constant: {choices}", span,
                       f"e.g. {prim.name}({low})")
            return False
        value = typed.const
        if not (math.isfinite(value) and value == int(value) and low <= value <= high):
            self.error("E411", f"`{spec.name}` of `{prim.name}` is {value:g}: it is one of {choices}", span,
                       f"the foot-bot has {high - low + 1} of them")
            return False
        return True

    def _measure(self, prim: catalogue.Primitive, e: s.Call) -> _Typed:
        """A swarm built-in (``catalogue.METRICS``) in a metric: its arguments are constants."""
        bound = self.bind_arguments(prim, e.args, e.span)
        if bound is None:
            return _ERR
        args: dict[str, m.Expr] = {}
        for spec in prim.args:
            if spec.name not in bound:
                continue
            arg = bound[spec.name]
            if spec.type in catalogue.NAME_ARGS:
                value = self.name_argument(prim, spec, arg)
                if value is None:
                    return _ERR
                args[spec.name] = value
                continue
            typed = self.expr(arg.value, const=True)
            if typed.type.kind == "error":
                return _ERR
            expected = catalogue.type_of(spec.type)
            if not expected.accepts(typed.type):
                hint = f"give the number a unit, e.g. {_UNIT_EXAMPLES[expected.name]}" \
                    if typed.type == t.NUMBER and expected.name in _UNIT_EXAMPLES else f"signature: {signature(prim)}"
                self.error("E403", f"`{spec.name}` of `{prim.name}` must be {expected}, not {typed.type}",
                           arg.value.span, hint)
                return _ERR
            value = typed.const
            if spec.type == "length" and not (math.isfinite(value) and 0 < value <= 1000):
                self.error("E411", f"`{spec.name}` of `{prim.name}` is {t.format_quantity(value, typed.type)}: "
                                   "it must be above 0 and at most 1 km", arg.value.span, "e.g. within: 30cm")
                return _ERR
            if spec.type == "number" and not (math.isfinite(value) and abs(value) <= 1e12):
                self.error("E411", f"`{spec.name}` of `{prim.name}` is {value:g}: a finite number of at "
                                   "most 1e12", arg.value.span, "e.g. per_item: 1000")
                return _ERR
            args[spec.name] = typed.expr
        result = catalogue.type_of(prim.result)
        return _Typed(m.Measure(type=result.name, name=prim.name, args=args), result)

    def _aggregate(self, prim: catalogue.Primitive, e: s.Call) -> _Typed:
        """``sum(x)`` ... ``count(c)`` in a metric: ``x`` is a value of each robot."""
        bound = self.bind_arguments(prim, e.args, e.span)
        if bound is None:
            return _ERR
        arg = bound["of"]
        saved, self.swarm_mode = self.swarm_mode, None
        try:
            typed = self.expr(arg.value)
        finally:
            self.swarm_mode = saved
        kind = typed.type.kind
        if kind == "error":
            return _ERR
        if prim.name == "count":
            if kind != "bool":
                self.error("E403", f"`count` counts the robots a condition holds for, not {typed.type}",
                           arg.value.span, "e.g. count(carrying), count(clock > 2s)")
                return _ERR
            result = t.NUMBER
        elif kind == "bool" and prim.name in ("sum", "mean"):
            result = t.NUMBER  # true counts 1: mean(carrying) is the share that carries
        elif kind != "quantity":
            self.error("E403", f"`{prim.name}` of {typed.type}: it aggregates numbers and quantities",
                       arg.value.span, f"e.g. {prim.name}(position.x)")
            return _ERR
        else:
            result = typed.type
        return _Typed(m.Aggregate(type=result.name, how=prim.name, of=typed.expr), result)

    def _metric_ref(self, name: str, span: s.Span, const: bool) -> _Typed:
        """A declared metric read by name: in `stop when` and in the metrics after it."""
        if const:
            self.error("E408", f"`{name}` is measured at run time; here only constants may appear", span,
                       "use parameters and literals")
            return _ERR
        if self.swarm_mode is None:
            self.error("E412", f"`{name}` is a metric of the whole swarm: robots cannot read it", span,
                       "read it in `stop when` or in another `metric`; a robot knows only what it senses")
            return _ERR
        type_ = self.metric_types.get(name)
        if type_ is None:
            if name not in self.broken:
                self.error("E204", f"metric `{name}` is used before its declaration (line "
                                   f"{self.claimed[name].line})", span,
                           "metrics are measured in order: move this one below it")
            return _ERR
        return _Typed(m.Ref(type=type_.name, scope="metric", name=name), type_)

    def _call(self, e: s.Call, const, message):
        name = e.callee.dotted
        if name in self.definitions:
            return self._expand_definition(name, e.args, e.span, const, message)
        if self.swarm_mode == "metric" and not const:
            if name in catalogue.METRICS:
                return self._measure(catalogue.METRICS[name], e)
            if name in catalogue.AGGREGATES and (name not in ("min", "max") or len(e.args) == 1):
                return self._aggregate(catalogue.AGGREGATES[name], e)
        prim = catalogue.PRIMITIVES.get(name)
        if prim is not None and self.swarm_mode == "metric" and prim.fold is None \
                and name not in SWARM_PRIMITIVES and not const:
            self.error("E412", f"`{name}` is each robot's own; a metric is a number of the whole swarm",
                       e.span, f"aggregate it over the robots: mean({name}), min(...), max(...), "
                               "sum(...), count(...)")
            return _ERR
        if prim is None:
            self.error("E206", f"no primitive named `{name}`", e.callee.span,
                       _suggest(name, list(catalogue.PRIMITIVES) + list(self.definitions))
                       or "see the primitives in docs/language.md, or define it with `let`")
            return _ERR
        if const and prim.fold is None:
            self.error("E408", f"`{name}` is measured at run time; here only constants may appear", e.span,
                       "use parameters and literals; measure it in an action: on entry { NAME = ... }")
            return _ERR
        if prim.kind == "sender" and not message:
            self.error("E410", f"`{name}` is the sender's: it has a meaning only inside a message "
                               "predicate (`where:`) or a value of each message", e.span,
                       f"e.g. received.count(where: {name} < 30cm)" if name == "sender.range"
                       else f"e.g. received.mean({name})")
            return _ERR
        bound = self.bind_arguments(prim, e.args, e.span)
        if bound is None:
            return _ERR
        args: dict[str, m.Expr] = {}
        typed_args: dict[str, _Typed] = {}
        quantity_dim: t.Type | None = None
        per_message: t.Type | None = None
        failed = False
        for spec in prim.args:
            if spec.name not in bound:
                continue
            arg = bound[spec.name]
            if spec.type in catalogue.NAME_ARGS:
                value = self.name_argument(prim, spec, arg)
                if value is None:
                    failed = True
                else:
                    args[spec.name] = value
                continue
            if spec.type == "pred":
                typed = self.message_expr(arg.value)
                if typed.type.kind not in ("bool", "error"):
                    self.error("E403", f"`{spec.name}` of `{name}` must be a condition on the received "
                                       f"message, not {typed.type}", arg.value.span,
                               "e.g. received.any(request and robot_id != id)")
                    failed = True
            elif spec.type == "per_message":
                typed = self.message_expr(arg.value)
                allowed = ("quantity", "bool", "error") if prim.name == "received.value" else ("quantity", "error")
                if typed.type.kind not in allowed:
                    self.error("E403", f"`{spec.name}` of `{name}` must be a quantity of each received "
                                       f"message, not {typed.type}", arg.value.span,
                               "a field's name (the sender's value), `sender.range`, `sender.bearing`, "
                               "or arithmetic over them")
                    failed = True
                per_message = typed.type
            elif spec.type == "like_of":  # a robot's value, what the query gives when none is picked
                typed = self.robot_expr(arg.value) if message else self.expr(arg.value, const)
                expected = per_message or t.NUMBER
                if not expected.accepts(typed.type):
                    hint = f"the type of `of` ({expected})"
                    if typed.type == t.NUMBER and expected.name in _UNIT_EXAMPLES:
                        hint += f", e.g. {_UNIT_EXAMPLES[expected.name]}"
                    self.error("E403", f"`{spec.name}` of `{name}` must be {expected}, like `of`, not {typed.type}",
                               arg.value.span, hint)
                    failed = True
            else:
                typed = (self.robot_expr(arg.value, spec.type) if message
                         else self.colour_expr(arg.value) if spec.type == "target"
                         else self.expr(arg.value, const))
                if spec.type == "quantity":
                    if typed.type.kind not in ("quantity", "error"):
                        self.error("E403", f"`{spec.name}` of `{name}` must be a quantity, not {typed.type}",
                                   arg.value.span)
                        failed = True
                    elif typed.type.kind == "quantity":
                        if quantity_dim is None:
                            quantity_dim = typed.type
                        elif quantity_dim != typed.type:
                            self.error("E403", f"`{name}` mixes {quantity_dim} and {typed.type}", arg.value.span,
                                       "its arguments need the same unit dimension")
                            failed = True
                elif spec.type == "motion":
                    if typed.type.kind not in ("vector", "error"):
                        self.error("E403", f"`{spec.name}` of `{name}` must be a motion, not {typed.type}",
                                   arg.value.span, "e.g. direction(approach(red) + diffuse)")
                        failed = True
                else:
                    expected = catalogue.type_of(spec.type)
                    if not expected.accepts(typed.type):
                        hint = f"signature: {signature(prim)}"
                        if typed.type == t.NUMBER and expected.name in _UNIT_EXAMPLES:
                            hint = f"give the number a unit, e.g. {_UNIT_EXAMPLES[expected.name]}"
                        self.error("E403", f"`{spec.name}` of `{name}` must be {expected}, not {typed.type}",
                                   arg.value.span, hint)
                        failed = True
                    elif spec.integer is not None and typed.type.kind != "error" \
                            and not self._integer_argument(prim, spec, typed, arg.value.span):
                        failed = True
            args[spec.name] = typed.expr
            typed_args[spec.name] = typed
        if failed or any(v.type.kind == "error" for v in typed_args.values()):
            return _ERR
        result = self._result_type(prim, quantity_dim, per_message, typed_args, e)
        if result is None:
            return _ERR
        if prim.fold is not None:
            values = [typed_args[a.name].const for a in prim.args if a.name in typed_args]
            if all(v is not None and not isinstance(v, bool) for v in values):
                value = prim.fold(*values)
                if all(isinstance(typed_args[a].expr, m.Const) for a in typed_args):
                    return _Typed(m.Const(type=result.name, value=value), result, value)
                return _Typed(m.Call(type=result.name, name=name, args=args), result, value)
        site = self._site(site_text(m.Call(type=result.name, name=name, args=args))) if prim.per_site else 0
        return _Typed(m.Call(type=result.name, name=name, args=args, site=site), result)

    def _result_type(self, prim, quantity_dim, per_message, typed_args, e) -> t.Type | None:
        if prim.result == "quantity":
            return quantity_dim or t.NUMBER
        if prim.result == "per_message":
            return per_message or t.NUMBER
        if prim.result == "sqrt":
            x = typed_args["x"].type
            if any(d % 2 for d in x.dim):
                self.error("E403", f"`sqrt` of {x}: its dimension has an odd power", e.span,
                           "the square root of an area is a length; of a length it has no unit: "
                           "divide by a unit first, e.g. sqrt(d / 1m)")
                return None
            return t.quantity(tuple(d // 2 for d in x.dim))
        if prim.result == "pow":
            x, n = typed_args["x"], typed_args["n"]
            if x.type == t.NUMBER:
                return t.NUMBER
            k = n.const
            if k is None or isinstance(k, bool) or not math.isfinite(k) or k != int(k) or abs(k) > 16:
                self.error("E403", f"`pow` of {x.type} needs a constant integer exponent (|n| <= 16)",
                           e.span, "e.g. pow(d, 2) is an area; a plain number takes any exponent: pow(x / 1m, 1.5)")
                return None
            return t.quantity(tuple(d * int(k) for d in x.type.dim))
        return catalogue.type_of(prim.result)

    def _site(self, text: str) -> int:
        """The key of a call site of a primitive that draws random numbers or keeps state per
        site (31 bits): a hash of the state or transition it is written in, the call as written,
        and how many identical calls come before it there. Randomness streams
        and per-call state key on it, so an edit elsewhere leaves every other call's draws as
        they were, and two controllers that share states draw the same numbers in them (paired
        seeds compare them on the same swarms until they act differently)."""
        k = self.site_counts.get((self.owner, text), 0)
        self.site_counts[(self.owner, text)] = k + 1
        salt = 0
        while True:
            digest = hashlib.blake2b(f"{self.owner}|{text}|{k}|{salt}".encode(), digest_size=4).digest()
            key = int.from_bytes(digest, "big") >> 1
            if key not in self.site_keys:
                self.site_keys.add(key)
                return key
            salt += 1

    # ---- operators -----------------------------------------------------------------------------
    def _unary(self, e: s.Unary, const, message):
        operand = self.expr(e.operand, const, message)
        ty = operand.type
        if ty.kind == "error":
            return _ERR
        if e.op == "not":
            if ty.kind != "bool":
                self.error("E400", f"`not` needs a boolean, not {ty}", e.span)
                return _ERR
            value = (not operand.const) if operand.const is not None else None
        else:
            if ty.kind not in ("quantity", "vector"):
                self.error("E400", f"cannot negate {ty}", e.span)
                return _ERR
            value = -operand.const if operand.const is not None else None
        if value is not None and isinstance(operand.expr, m.Const):
            return _Typed(m.Const(type=ty.name, value=value), ty, value)
        # Over a parameter the value is known (for declarations) but the expression stays, so
        # that `--set` overrides reach it.
        return _Typed(m.Unary(type=ty.name, op=e.op, operand=operand.expr), ty, value)

    def _binary(self, e: s.Binary, const, message):
        left = self.expr(e.left, const, message)
        right = self.expr(e.right, const, message)
        a, b, op = left.type, right.type, e.op
        if a.kind == "error" or b.kind == "error":
            return _ERR
        result = self._binary_type(op, a, b, e)
        if result is None:
            return _ERR
        if op == "|" and isinstance(left.expr, m.Const) and isinstance(right.expr, m.Const):
            targets = tuple(dict.fromkeys(left.expr.targets + right.expr.targets))
            return _Typed(m.Const(type="target", targets=targets), t.TARGET)
        value = _fold(op, left.const, right.const)
        if value is not None and isinstance(left.expr, m.Const) and isinstance(right.expr, m.Const):
            return _Typed(m.Const(type=result.name, value=value), result, value)
        return _Typed(m.Binary(type=result.name, op=op, left=left.expr, right=right.expr), result, value)

    def _binary_type(self, op, a: t.Type, b: t.Type, e) -> t.Type | None:
        q = a.kind == "quantity" and b.kind == "quantity"
        vectors = "vector" in (a.kind, b.kind)
        if op in ("and", "or"):
            if a.kind == b.kind == "bool":
                return t.BOOL
            self.error("E400", f"`{op}` needs booleans, not {a} and {b}", e.span)
        elif op == "|":
            if a.kind in ("colour", "target") and b.kind in ("colour", "target"):
                return t.TARGET
            self.error("E400", f"`|` joins camera targets (colours, goal, nest), not {a} and {b}", e.span)
        elif op in ("+", "-"):
            if (q or a.kind == b.kind == "vector") and a == b:
                return a
            hint = _unit_hint(a, b)
            if a.kind == b.kind == "vector":
                hint = ("a velocity (a motion times a speed) and a plain motion do not add: multiply "
                        "both by a speed, or neither")
            elif vectors:
                hint = "motions add to motions; weight them by plain numbers: diffuse + 0.5 * toward_light"
            self.error("E400", f"cannot {'add' if op == '+' else 'subtract'} {b} {'to' if op == '+' else 'from'} {a}",
                       e.span, hint)
        elif op == "*":
            if q:
                return a.times(b)
            if {a.kind, b.kind} == {"vector", "quantity"}:
                return a.times(b)  # a weight: a number keeps the motion's unit, a speed makes a velocity
            self.error("E400", f"cannot multiply {a} by {b}", e.span,
                       "motions are weighted by numbers (0.5 * diffuse) or speeds (forward * 5cm/s)")
        elif op == "/":
            if q or (a.kind == "vector" and b.kind == "quantity"):
                return a.over(b)
            self.error("E400", f"cannot divide {a} by {b}", e.span)
        elif op == "%":
            if q and (a == b or b == t.NUMBER):
                return a
            self.error("E400", f"`%` needs two quantities of one dimension, not {a} and {b}", e.span,
                       _unit_hint(a, b) or "e.g. time % 10s, heading % 360deg, ticks_in_state % 5")
        else:  # comparisons
            if q and a == b:
                return t.BOOL
            if op in ("==", "!=") and a.kind == b.kind and a.kind in ("bool", "colour"):
                return t.BOOL
            self.error("E401", f"cannot compare {a} with {b}", e.span, _unit_hint(a, b))
        return None

    def _conditional(self, e: s.Conditional, const, message):
        cond = self.expr(e.condition, const, message)
        then = self.expr(e.then, const, message)
        other = self.expr(e.otherwise, const, message)
        if cond.type.kind not in ("bool", "error"):
            self.error("E409", f"the condition is {cond.type}, not a boolean", e.condition.span,
                       "compare it, e.g. `if visits > 0 then ...`")
            return _ERR
        if t.ERROR in (cond.type, then.type, other.type):
            return _ERR
        if then.type.accepts(other.type):
            result = then.type
        elif other.type.accepts(then.type):
            result = other.type
        else:
            self.error("E400", f"the two branches differ: {then.type} and {other.type}", e.span,
                       "both branches need the same type")
            return _ERR
        if cond.const is not None and isinstance(cond.expr, m.Const):
            return then if cond.const else other
        value = None if cond.const is None else then.const if cond.const else other.const
        return _Typed(m.Cond(type=result.name, condition=cond.expr, then=then.expr, otherwise=other.expr),
                      result, value)


def _let(name: str, slot: int, value: _Typed, body: _Typed) -> _Typed:
    """``let name = value in body``; a constant body needs no binding."""
    if isinstance(body.expr, m.Const):
        return body
    return _Typed(m.Let(type=body.type.name, name=name, slot=slot, value=value.expr, body=body.expr),
                  body.type, body.const)


def _fold(op, a, b):
    if a is None or b is None or isinstance(a, bool) != isinstance(b, bool):
        return None
    try:
        return {
            "+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
            "/": lambda: a / b if b != 0 else math.copysign(math.inf, a) if a else math.nan,
            "%": lambda: a % b if b != 0 and math.isfinite(a) else math.nan,
            "==": lambda: a == b, "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
            ">": lambda: a > b, ">=": lambda: a >= b, "and": lambda: a and b, "or": lambda: a or b,
        }[op]()
    except (KeyError, OverflowError, ValueError):
        return None


_UNIT_EXAMPLES = {"length": "30cm", "duration": "5s", "speed": "10cm/s", "angle": "90deg",
                  "angular_speed": "45deg/s"}


def _unit_hint(a: t.Type, b: t.Type) -> str:
    if a.is_quantity and b.is_quantity:
        for plain, other in ((a, b), (b, a)):
            if plain == t.NUMBER and other.name in _UNIT_EXAMPLES:
                return (f"a plain number and a {other}: give the number a unit, e.g. {_UNIT_EXAMPLES[other.name]} "
                        f"(parameters too: param NAME = {_UNIT_EXAMPLES[other.name]})")
        return f"{a} and {b} have different units; convert one (e.g. 30cm, 90deg, 5s)"
    return ""


def _arity_text(prim: catalogue.Primitive) -> str:
    lo, hi = prim.arity
    if lo == hi:
        return f"{lo} argument{'s' * (lo != 1)}"
    return f"{lo} to {hi} arguments"


def signature(prim: catalogue.Primitive) -> str:
    args = ", ".join(f"{a.name}: {a.type}{'?' if a.optional else ''}" for a in prim.args)
    return f"{prim.name}({args}) -> {prim.result}"


# The text a call site's key is hashed from (format "site/1"). Every random draw of a run
# depends on it, so it is fixed here, apart from the printer (whose output is for people and may
# change): numbers as 6 significant digits in their display unit, calls with their optional
# arguments named (a `where` written first excepted), infix operators parenthesised by precedence.
_SITE_PRECEDENCE = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4, "|": 5,
                    "+": 6, "-": 6, "*": 7, "/": 7, "%": 7}


def site_text(e: m.Expr, parent: int = 0) -> str:
    """The canonical text of an expression for call-site keys (see above)."""
    if isinstance(e, m.Const):
        if e.targets:
            return " | ".join(e.targets)
        if isinstance(e.value, bool):
            return "true" if e.value else "false"
        return "?" if e.value is None else t.format_quantity(e.value, t.type_named(e.type))
    if isinstance(e, m.Ref):
        return e.name
    if isinstance(e, m.Call):
        if not e.args:
            return e.name
        prim = catalogue.PRIMITIVES[e.name]
        written = [(i, a, e.args[a.name]) for i, a in enumerate(prim.args) if a.name in e.args]
        inner = ", ".join(site_text(v) if catalogue.written_positionally(prim, i) else f"{a.name}: {site_text(v)}"
                          for i, a, v in written)
        return f"{e.name}({inner})"
    if isinstance(e, m.Unary):
        return ("not " if e.op == "not" else "-") + site_text(e.operand, 8)
    if isinstance(e, m.Binary):
        p = _SITE_PRECEDENCE[e.op]
        text = f"{site_text(e.left, p)} {e.op} {site_text(e.right, p + 1)}"
        return f"({text})" if p < parent else text
    if isinstance(e, m.Cond):
        text = f"if {site_text(e.condition)} then {site_text(e.then)} else {site_text(e.otherwise)}"
        return f"({text})" if parent else text
    if isinstance(e, m.Let):
        text = f"let {e.name} = {site_text(e.value)} in {site_text(e.body)}"
        return f"({text})" if parent else text
    raise TypeError(type(e))


def evaluate_constant(e: m.Expr, params: dict):
    """The value of a constant expression (a parameter's default) given every parameter's value:
    how an override of one parameter reaches those computed from it."""
    stack_locals: dict[int, object] = {}

    def ev(x):
        if isinstance(x, m.Const):
            return x.value
        if isinstance(x, m.Ref):
            return stack_locals[x.slot] if x.scope == "local" else params[x.name]
        if isinstance(x, m.Unary):
            v = ev(x.operand)
            return (not v) if x.op == "not" else -v
        if isinstance(x, m.Binary):
            value = _fold(x.op, ev(x.left), ev(x.right))
            if value is None:
                raise ValueError(f"cannot compute `{x.op}`")
            return value
        if isinstance(x, m.Cond):
            return ev(x.then) if ev(x.condition) else ev(x.otherwise)
        if isinstance(x, m.Let):
            stack_locals[x.slot] = ev(x.value)
            return ev(x.body)
        if isinstance(x, m.Call):
            prim = catalogue.PRIMITIVES[x.name]
            if prim.fold is None:
                raise ValueError(f"`{x.name}` is not a constant")
            return prim.fold(*[ev(x.args[a.name]) for a in prim.args if a.name in x.args])
        raise TypeError(type(x))

    return ev(e)
