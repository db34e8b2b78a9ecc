"""Syntax tree -> ``StateGraph``: resolve names, type every expression, lay out the message.

One pass collects declarations (``fsmlang.includes`` follows ``include``s in place), a second
resolves and types them (expressions in ``fsmlang.expressions``). Every problem becomes a
``Diagnostic`` and the pass goes on, so one ``check`` run reports all of them; a node that could
not be typed gets the ``error`` type, which is accepted anywhere, so one mistake is reported
once. What the structural checks (``fsmlang.checks``) need beyond
the graph — where names are read and written — is recorded in ``Usage``.
"""

from __future__ import annotations

import difflib
import functools
import gc
import math
import os
from dataclasses import dataclass
from pathlib import Path

from fsmlang import catalogue, palette
from fsmlang import model as m
from fsmlang import syntax as s
from fsmlang import types as t
from fsmlang.checks import Usage, run_checks
from fsmlang.diagnostics import Diagnostic, has_errors, source_lines
from fsmlang.errors import ReadError
from fsmlang.expressions import (
    MAX_EXPANSION,
    MAX_EXPANSION_DEPTH,
    Expressions,
    _Local,
    _suggest,
    signature,
)
from fsmlang.includes import Includes, TooLarge, read_source
from fsmlang.parser import INT_CAP, parse

FIELD_SIZES = {"u8": 1, "u16": 2, "flag": 1, "enum": 1}
MAX_MESSAGE_BYTES = 64
MAX_PRIORITY = 1000


def _count(n: int) -> str:
    """An integer as written in a layout, for messages (a huge one as what it is at least)."""
    return f"{INT_CAP:,} or more" if n >= INT_CAP else str(n)


class _Includes(Includes):
    """``Includes`` that remembers which file included which (for the order of transitions)."""

    def __init__(self, diags, sources):
        super().__init__(diags, sources)
        self.parent: dict[str, str | None] = {}

    def _include(self, decl):
        before = len(self.sources)
        found = super()._include(decl)
        for path in list(self.sources)[before:]:  # the file it read
            self.parent.setdefault(path, decl.span.path)
        return found

    def file_order(self) -> dict[str, int]:
        """Each file's rank: the files a file includes (in the order it includes them, each with
        its own includes first) come before it. Iterative: include chains may be long."""
        children: dict[str | None, list[str]] = {}
        for path in self.sources:  # in the order the files were read
            children.setdefault(self.parent.get(path), []).append(path)
        rank: dict[str, int] = {}
        stack = [(root, False) for root in reversed(children.get(None, []))]
        while stack:
            path, done = stack.pop()
            if done:
                rank.setdefault(path, len(rank))
                continue
            stack.append((path, True))
            stack.extend((child, False) for child in reversed(children.get(path, [])))
        return rank


@dataclass
class Compiled:
    graph: m.StateGraph | None
    diagnostics: list[Diagnostic]
    sources: dict[str, str]
    usage: Usage
    fragment: bool = False

    @property
    def ok(self) -> bool:
        return self.graph is not None and not has_errors(self.diagnostics)



def location(span: s.Span) -> m.Location:
    return m.Location(path=span.path, line=span.line, column=span.column,
                      end_line=span.end_line, end_column=span.end_column)



class Builder(Expressions):
    def __init__(self):
        self.diags: list[Diagnostic] = []
        self.sources: dict[str, str] = {}
        self.usage = Usage()
        self.params: dict[str, tuple[t.Type, float | bool]] = {}
        self.vars: dict[str, t.Type] = {}
        self.fields: dict[str, m.MessageField] = {}
        self.enum_members: dict[str, int] = {}
        self.owner = ""  # the state or transition whose expressions are being built
        self.site_counts: dict[tuple[str, str], int] = {}  # (owner, call text) -> calls so far
        self.site_keys: set[int] = set()
        self.kinds: dict[str, str] = {}  # declared name -> "parameter" | "variable" | "message field"
        self.broken: set[str] = set()  # declared names whose declaration had an error
        self.message_name: str | None = None
        self.colour_context = False  # typing an LED or a camera target: unknown names are colours
        self.includes = _Includes(self.diags, self.sources)
        self.definitions: dict[str, s.Definition] = {}  # file-level `let`s
        self.action_blocks: dict[str, s.ActionBlock] = {}
        self.scopes: list = []  # frames of locals (see fsmlang.expressions); None: a barrier
        self.message_context = 0  # 0: a robot's own values; k: inside predicate context k
        self.next_context = 0
        self.next_slot = 0
        self.expanding: list[str] = []  # the definitions and action blocks being expanded
        self.expansion_left = MAX_EXPANSION
        self.depth = 0  # expressions being typed, one inside another
        self._reported: set = set()
        self.swarm_mode = None  # see Expressions.swarm_mode
        self.metric_types: dict[str, t.Type] = {}  # metrics built so far, in declared order
        self.state_names: dict = {}

    def error(self, code: str, message: str, span: s.Span, hint: str = "") -> None:
        key = (code, message, span)
        if key in self._reported:  # a definition used twice reports its own mistakes once
            return
        self._reported.add(key)
        self.diags.append(Diagnostic(code, message, span, hint))


    # ---- the whole graph -----------------------------------------------------------------------
    def build(self, path: str, text: str) -> Compiled:
        module, decls = self.includes.collect(path, text)
        if module is None or self.includes.unread:  # an include not read: see Includes.unread
            return Compiled(None, self.diags, self.sources, self.usage)
        header = module.header
        if header is not None and header.kind == "fragment":
            # A fragment is meaningful only inside the behaviour that includes it.
            return Compiled(None, self.diags, self.sources, self.usage, fragment=True)
        if header is None:
            self.error("E106", "the file does not start with a `behavior` header",
                       s.Span(path, 1, 1, 1, 2), 'start with: behavior NAME "what it does"')
        params = [d for d in decls if isinstance(d, s.ParamDecl)]
        variables = [d for d in decls if isinstance(d, s.VarDecl)]
        messages = [d for d in decls if isinstance(d, s.MessageDecl)]
        states = [d for d in decls if isinstance(d, s.StateDecl)]
        transitions = [d for d in decls if isinstance(d, s.TransitionDecl)]
        definitions = [d for d in decls if isinstance(d, s.Definition | s.ActionBlock)]
        every = [d for d in decls if isinstance(d, s.EveryTick)]
        stops = [d for d in decls if isinstance(d, s.Stop)]
        metric_decls = [d for d in decls if isinstance(d, s.MetricDecl)]
        records = [d for d in decls if isinstance(d, s.RecordDecl)]
        if not states and (header is not None or decls):
            self.error("E300", "the behaviour has no states", header.span if header else s.Span(path, 1, 1, 1, 2),
                       'declare where robots start: state Exploring initial { led black }')

        self.declare_names(params, variables, messages, definitions, metric_decls)
        built_params = [p for p in (self.param(d) for d in params) if p]
        message = self.message(messages)
        built_vars = [v for v in (self.variable(d) for d in variables) if v]
        every_tick = self.every_tick(every)
        state_names = self.declare_states(states)
        self.state_names = state_names
        built_states = [self.state(d) for d in states if d.name in state_names and state_names[d.name] is d]
        built_transitions = self.transitions(transitions, state_names)
        built_metrics = [x for x in (self.metric(d) for d in metric_decls) if x]
        stop = self.stop(stops)
        record = self.record(records)

        graph = m.StateGraph(
            name=header.name if header else Path(path).stem,
            doc=header.doc if header else "",
            files=tuple(self.sources),
            params=tuple(built_params),
            variables=tuple(built_vars),
            message=message,
            states=tuple(built_states),
            transitions=tuple(built_transitions),
            every_tick=every_tick,
            stop=stop,
            metrics=tuple(built_metrics),
            record=record,
        )
        return Compiled(graph, self.diags, self.sources, self.usage)

    # ---- names ---------------------------------------------------------------------------------
    def declare_names(self, params, variables, messages, definitions=(), metrics=()):
        seen: dict[str, s.Span] = {}

        def claim(name: str, span: s.Span, what: str) -> None:
            if name in seen:
                first = seen[name]
                self.error("E203", f"`{name}` is already declared (line {first.line})", span,
                           f"rename this {what}")
            elif name in palette.TARGET_INDEX:
                self.error("E203", f"`{name}` is a colour name", span, f"rename this {what}")
            elif catalogue.reserved(name):
                self.error("E203", f"`{name}` is a built-in primitive", span, f"rename this {what}")
            else:
                seen[name] = span
                self.usage.spans[name] = span
                self.kinds[name] = what

        for p in params:
            claim(p.name, p.name_span, "parameter")
        for v in variables:
            claim(v.name, v.name_span, "variable")
        for msg in messages[:1]:
            field_lines: dict[str, int] = {}
            for f in msg.fields:
                if f.name in field_lines:
                    self.error("E211", f"message field `{f.name}` is already declared (line {field_lines[f.name]})",
                               f.name_span, "rename one of them")
                    continue
                field_lines[f.name] = f.name_span.line
                claim(f.name, f.name_span, "message field")
                for member in f.members:
                    if member in seen:
                        self.error("E211", f"enum member `{member}` is already declared", f.span,
                                   "enum members share the file's names; rename it")
                    else:
                        seen[member] = f.span
        for d in metrics:
            claim(d.name, d.name_span, "metric")
        for d in definitions:
            what = "definition" if isinstance(d, s.Definition) else "action block"
            claim(d.name, d.name_span, what)
            if self.usage.spans.get(d.name) is d.name_span:
                self.usage.definitions[d.name] = (what, d.name_span)
                (self.definitions if isinstance(d, s.Definition) else self.action_blocks)[d.name] = d
                for formal, span in d.formals or ():
                    if formal in seen or formal in palette.TARGET_INDEX or catalogue.reserved(formal):
                        self.error("E203", f"parameter `{formal}` of `{d.name}` takes a declared name",
                                   span, "choose another name")
        self.claimed = seen

    def param(self, d: s.ParamDecl) -> m.Param | None:
        if self.usage.spans.get(d.name) is not d.name_span:
            return None
        typed = self.expr(d.value, const=True)
        if typed.type.kind == "error":
            self.broken.add(d.name)
            return None
        if typed.type.kind not in ("quantity", "bool"):
            self.error("E408", f"parameter `{d.name}` must be a number, quantity or boolean, not {typed.type}",
                       d.value.span, "colours, camera targets and motions cannot be parameters; use a `var`")
            self.broken.add(d.name)
            return None
        if typed.const is None:
            self.error("E408", f"parameter `{d.name}` must be a constant", d.value.span,
                       "write a literal such as 70cm, or arithmetic over earlier parameters")
            self.broken.add(d.name)
            return None
        robot = catalogue.ROBOT_PARAMETERS.get(d.name)
        if robot and typed.type.name != robot[0]:
            self.error("E407", f"`{d.name}` configures the robot and must be a {robot[0]}, not {typed.type}",
                       d.value.span, f"it is the {robot[2]}")
        elif (problem := catalogue.value_problem(d.name, typed.type, typed.const)) is not None:
            self.error("E411", problem[0], d.value.span, problem[1])
            self.broken.add(d.name)
            return None
        self.params[d.name] = (typed.type, typed.const)
        text = self.sources[d.span.path]
        return m.Param(name=d.name, type=typed.type.name, default=typed.const,
                       written=_slice(text, d.value.span),
                       expr=None if isinstance(typed.expr, m.Const) else typed.expr,
                       doc=d.doc, location=location(d.name_span))

    def variable(self, d: s.VarDecl) -> m.Variable | None:
        if self.usage.spans.get(d.name) is not d.name_span:
            return None
        self.owner = f"var {d.name}"  # random draws of an initial value key on it
        typed = self.colour_expr(d.value) if d.type_name in ("target", "colour") else self.expr(d.value)
        declared = None
        if d.type_name is not None:
            declared = t.TYPE_NAMES.get(d.type_name)
            if declared is None:
                self.error("E209", f"unknown type `{d.type_name}`", d.type_span,
                           _suggest(d.type_name, t.TYPE_NAMES) or f"one of: {', '.join(t.TYPE_NAMES)}")
        if typed.type.kind == "vector":
            self.error("E407", f"`{d.name}` cannot hold a motion", d.value.span,
                       "variables hold numbers, quantities, booleans, colours and targets; name a "
                       "motion with `let`")
            typed = typed.__class__(m.Const(type="error"), t.ERROR)
        type_ = declared or typed.type
        if declared and not declared.accepts(typed.type):
            self.error("E407", f"`{d.name}` is declared {declared} but its initial value is {typed.type}",
                       d.value.span, "change the type or the value")
        self.vars[d.name] = type_
        return m.Variable(name=d.name, type=type_.name, initial=typed.expr, doc=d.doc,
                          location=location(d.name_span))

    def message(self, messages: list[s.MessageDecl]) -> m.Message | None:
        for extra in messages[1:]:
            self.error("E210", f"a second message layout `{extra.name}`", extra.span,
                       "robots broadcast one layout; merge the fields into the first")
        if not messages:
            return None
        msg = messages[0]
        self.message_name = msg.name
        if not 1 <= msg.size <= MAX_MESSAGE_BYTES:
            self.error("E503", f"a message of {_count(msg.size)} bytes", msg.size_span,
                       f"the range-and-bearing payload is 1 to {MAX_MESSAGE_BYTES} bytes (ARGoS: 10)")
        owner: dict[tuple[int, int], str] = {}  # (byte, bit): the field that holds it
        fields = []
        for f in msg.fields:
            size = FIELD_SIZES[f.encoding]
            if f.unit:
                type_, scale = t.UNITS[f.unit]
                if f.encoding in ("flag", "enum"):
                    self.error("E410", f"a {f.encoding} field cannot have a unit", f.span,
                               "use u8 or u16 for quantities")
                    type_, scale = (t.BOOL if f.encoding == "flag" else t.NUMBER), 1.0
            else:
                type_ = t.BOOL if f.encoding == "flag" else t.NUMBER
                scale = 1.0
            if f.encoding == "enum" and len(f.members) > 256:
                self.error("E502", f"an enum of {len(f.members)} members does not fit a byte (at most 256)", f.span,
                           "split it into two fields")
            if f.offset + size > msg.size:
                where = (f"bytes {f.offset}..{f.offset + size - 1}" if f.offset < INT_CAP
                         else f"byte {_count(f.offset)}")
                self.error("E501", f"`{f.name}` covers {where} of a {_count(msg.size)}-byte message", f.span,
                           f"use offsets 0..{msg.size - size} or enlarge the layout")
            bits = range(8)  # a field holds whole bytes, a flag with `bit N` one bit
            if f.bit is not None and f.encoding != "flag":
                self.error("E506", f"`{f.name}` is a {f.encoding}: only a flag fits in one bit",
                           f.bit_span or f.span, "drop `bit N`, or make the field a flag")
                bits = ()
            elif f.bit is not None and not 0 <= f.bit <= 7:
                self.error("E506", f"`{f.name}` at bit {_count(f.bit)}: a byte has bits 0 to 7",
                           f.bit_span or f.span, "bit 0 is the lowest, 7 the highest")
                bits = ()
            elif f.bit is not None:
                bits = (f.bit,)
            taken = [(byte, b) for byte in range(f.offset, f.offset + size) for b in bits]
            clash = next((k for k in taken if k in owner), None)
            if clash:
                where = f"byte {clash[0]}" + (f" bit {clash[1]}" if f.bit is not None else "")
                self.error("E500", f"`{f.name}` overlaps `{owner[clash]}` at {where}", f.span,
                           "give each field its own bytes (a u16 takes two), or flags their own bits")
            for k in taken:
                owner.setdefault(k, f.name)
            if f.name in self.fields or self.usage.spans.get(f.name) is not f.name_span:
                continue
            built = m.MessageField(name=f.name, encoding=f.encoding, offset=f.offset, size=size, bit=f.bit,
                                   type=type_.name, scale=scale, members=f.members, doc=f.doc,
                                   location=location(f.name_span))
            self.fields[f.name] = built
            for i, member in enumerate(f.members):
                self.enum_members.setdefault(member, i)
            fields.append(built)
        return m.Message(name=msg.name, size=msg.size, fields=tuple(fields), location=location(msg.span))

    # ---- states and transitions ----------------------------------------------------------------
    def declare_states(self, states):
        names: dict[str, s.StateDecl] = {}
        for d in states:
            if d.name in names:
                self.error("E201", f"state `{d.name}` is already declared (line {names[d.name].name_span.line})",
                           d.name_span, "rename one of them")
            else:
                names[d.name] = d
                self.usage.state_spans[d.name] = d.name_span
        return names

    def state(self, d: s.StateDecl) -> m.State:
        self.owner = f"state {d.name}"
        markers = {}
        for name, span in d.markers:
            if name in markers:
                self.error("E212", f"`{name}` is written twice", span, "remove one")
            markers[name] = span
        for extra in d.leds[1:]:
            self.error("E212", f"state `{d.name}` sets its LED twice", extra[1], "keep one `led`")
        for extra in d.moves[1:]:
            self.error("E212", f"state `{d.name}` has two `move`s", extra[1],
                       "combine them as a weighted sum: move a + 0.5 * b")
        led: m.Expr = m.Const(type="colour", targets=("black",))
        if d.leds:
            expr, span = d.leds[0]
            typed = self.colour_expr(expr)
            if typed.type.kind not in ("colour", "error"):
                hint = ("the LED shows one colour; landmarks and unions are camera targets"
                        if typed.type.kind == "target" else f"colours: {', '.join(palette.COLOURS)}")
                self.error("E406", f"`led` needs a colour, not {typed.type}", expr.span, hint)
            led = typed.expr
            self.usage.led_spans[d.name] = expr.span
        motion = None
        if d.moves:
            expr, span = d.moves[0]
            typed = self.expr(expr)
            if typed.type.kind not in ("vector", "error"):
                self.error("E405", f"`move` needs a motion vector, not {typed.type}", expr.span,
                           "combine motion primitives: move diffuse + 0.5 * away_from_light")
            elif typed.type.kind == "vector" and typed.type not in (t.VECTOR, t.VELOCITY):
                self.error("E405", f"`move` needs a motion (no unit) or a velocity (a motion times a speed), "
                                   f"not a {typed.type}", expr.span,
                           "e.g. move 0.5 * forward (half speed) or move forward * 5cm/s")
            motion = typed.expr
        hooks: dict[str, tuple] = {}
        for hook in d.hooks:
            if hook.kind in hooks:
                self.error("E212", f"`on {hook.kind}` is written twice in `{d.name}`", hook.span,
                           "merge the two blocks")
                continue
            hooks[hook.kind] = self.actions(hook.actions)
        path_when = None
        if d.path_when is not None:
            path_when = self.condition(d.path_when, "E409", "`path when` needs a condition",
                                       "e.g. state Subgoal path when placed { ... }")
        return m.State(name=d.name, doc=d.doc, led=led, motion=motion, path_when=path_when,
                       initial="initial" in markers,
                       terminal="terminal" in markers, path="path" in markers, idle="idle" in markers,
                       on_entry=hooks.get("entry", ()), on_exit=hooks.get("exit", ()),
                       on_tick=hooks.get("tick", ()), location=location(d.name_span))

    def transitions(self, decls, states) -> list[m.Transition]:
        labels: dict[str, s.Span] = {}
        built = []
        for d in decls:
            if d.label in labels:
                self.error("E202", f"label `{d.label}` is already used (line {labels[d.label].line})",
                           d.label_span, "each transition has its own label; list several sources "
                           "instead: A, B -> C")
                self.usage.dropped_edges.append(_edge(d, states))
                continue
            labels[d.label] = d.label_span
            self.usage.transition_spans[d.label] = d.label_span
            self.owner = f"transition {d.label}"
            ok = True
            for name, span in list(d.sources) + [(d.target, d.target_span)]:
                if name not in states:
                    ok = False
                    self.error("E200", f"no state named `{name}`", span,
                               _suggest(name, states) or "declare it with: state NAME { ... }")
            guard = None
            if d.guard is not None:
                guard = self.condition(d.guard, "E404", "the guard is not a boolean",
                                       "compare it: e.g. time_in_state > 5s")
            actions = self.actions(d.actions)
            priority = d.priority or 0
            if abs(priority) > MAX_PRIORITY:
                self.error("E411", f"priority {_count(abs(priority))} is out of range", d.priority_span,
                           f"priorities are integers from -{MAX_PRIORITY} to {MAX_PRIORITY}")
                priority = 0
            if not ok:
                self.usage.dropped_edges.append(_edge(d, states))
            else:
                built.append(m.Transition(label=d.label, doc=d.doc, sources=tuple(n for n, _ in d.sources),
                                          target=d.target, guard=guard, actions=actions, priority=priority,
                                          location=location(d.label_span)))
        # The order transitions are tried in: higher priority first; then as declared, where an
        # included file's transitions come before those of the file that includes it (wherever its
        # `include` stands).
        rank = self.includes.file_order()
        position = {id(tr): i for i, tr in enumerate(built)}
        built.sort(key=lambda tr: (-tr.priority, rank.get(tr.location.path, len(rank)), position[id(tr)]))
        return built

    def every_tick(self, blocks) -> tuple:
        for extra in blocks[1:]:
            self.error("E306", "a second `every tick` block", extra.span, "merge it into the first")
        if not blocks:
            return ()
        block = blocks[0]
        if block.hook != "tick":
            self.error("E101", f"unexpected `{block.hook}`", block.hook_span,
                       "write `every tick { ... }`: entry and exit belong to states")
        self.owner = "every tick"
        return self.actions(block.actions)

    def metric(self, d: s.MetricDecl) -> m.Metric | None:
        """``metric NAME = EXPR``: typed as the swarm's (see Expressions.swarm_mode)."""
        if self.usage.spans.get(d.name) is not d.name_span:
            return None
        self.owner = f"metric {d.name}"
        self.swarm_mode, self.current_metric = "metric", d.name
        try:
            typed = self.expr(d.value)
        finally:
            self.swarm_mode = self.current_metric = None
        if typed.type.kind == "error":
            self.broken.add(d.name)
            return None
        if typed.type.kind not in ("quantity", "bool"):
            self.error("E403", f"metric `{d.name}` is {typed.type}: a metric is a number (or a condition)",
                       d.value.span, "e.g. metric clustered = largest_cluster(within: 30cm)")
            self.broken.add(d.name)
            return None
        self.metric_types[d.name] = typed.type
        return m.Metric(name=d.name, type=typed.type.name, expr=typed.expr, doc=d.doc,
                        location=location(d.name_span))

    def record(self, decls) -> tuple[str, ...]:
        """``record a, b``: the variables and message fields the trace keeps, in order."""
        names: dict[str, s.Span] = {}
        for d in decls:
            for name, span in d.names:
                if name in names:
                    self.error("E203", f"`{name}` is already recorded (line {names[name].line})", span,
                               "record each name once")
                elif name in self.vars or name in self.fields:
                    names[name] = span
                    if name in self.vars:
                        self.usage.var_reads.add(name)
                elif name not in self.broken:
                    kind = self.kinds.get(name)
                    hint = (f"`{name}` is a {kind}; the trace records variables and message fields"
                            if kind else _suggest(name, list(self.vars) + list(self.fields))
                            or "record a `var` or a message field")
                    self.error("E204", f"no variable or message field named `{name}` to record", span, hint)
        return tuple(names)

    def stop(self, stops) -> m.Stop | None:
        for extra in stops[1:]:
            self.error("E306", "a second `stop` rule", extra.span,
                       "a behaviour has one: combine the conditions with `or`")
        if not stops:
            return None
        d = stops[0]
        self.owner = "stop"
        when = None
        if d.condition is not None:
            self.swarm_mode = "stop"  # a robot's condition that may read the metrics
            try:
                when = self.condition(d.condition, "E409", "`stop when` needs a condition",
                                      "e.g. stop when time > 300s")
            finally:
                self.swarm_mode = None
        return m.Stop(when=when, location=location(d.span))

    # ---- actions -------------------------------------------------------------------------------
    def actions(self, actions) -> tuple:
        """A block's actions; a `let` in it names a value for the actions after it."""
        built: list = []
        self.scopes.append({})
        try:
            for x in actions:
                if isinstance(x, s.Do):
                    built.extend(self.do(x))
                elif isinstance(x, s.WorldAction):
                    act = self.world_action(x)
                    if act is not None:
                        built.append(act)
                elif isinstance(x, s.LetAction):
                    value = self.expr(x.value)
                    local = self.bind_local(x.name, x.name_span, value)
                    if local is not None and value.type.kind != "error":
                        built.append(m.Bind(name=x.name, slot=local.slot, value=value.expr))
                else:
                    a = self.action(x)
                    if a is not None:
                        built.append(a)
        finally:
            self.scopes.pop()
        return tuple(built)

    def world_action(self, a: s.WorldAction) -> m.Act | None:
        """``pick_up``, ``pick_up(food)``, ``drop``, ``drop(in: nest)``."""
        prim = catalogue.ACTIONS[a.name]
        bound = self.bind_arguments(prim, a.args, a.span)
        if bound is None:
            return None
        args = {}
        for spec in prim.args:
            if spec.name in bound:
                value = self.name_argument(prim, spec, bound[spec.name])
                if value is None:
                    return None
                args[spec.name] = value
        return m.Act(name=a.name, args=args)

    def do(self, a: s.Do) -> list:
        """``do NAME(args)``: the block's actions, typed here as if written here, after a `let`
        for each parameter."""
        block = self.action_blocks.get(a.name)
        if block is None:
            if a.name in self.definitions:
                hint = f"`{a.name}` is a `let` (a value); `do` runs an `action` block"
            else:
                hint = _suggest(a.name, self.action_blocks) or 'declare it: action NAME "what it does" { ... }'
            self.error("E204", f"no action block named `{a.name}`", a.name_span, hint)
            return []
        self.usage.definition_uses.add(a.name)
        formals, given = block.formals or (), a.args or ()
        if any(arg.keyword for arg in given):
            self.error("E207", f"`{a.name}` takes its arguments in order, without keywords", a.span,
                       f"write do {a.name}({', '.join(f for f, _ in formals)})")
            return []
        if len(given) != len(formals):
            self.error("E402", f"`{a.name}` takes {len(formals)} argument{'s' * (len(formals) != 1)}, "
                               f"given {len(given)}", a.span,
                       f"it is declared: action {a.name}({', '.join(f for f, _ in formals)}) "
                       f"(line {block.name_span.line})")
            return []
        if a.name in self.expanding:
            chain = " -> ".join(self.expanding[self.expanding.index(a.name):] + [a.name])
            self.error("E213", f"`{a.name}` runs itself ({chain})", a.span,
                       "an action block cannot `do` itself, directly or through another")
            return []
        if len(self.expanding) >= MAX_EXPANSION_DEPTH:
            self.error("E214", f"`{a.name}` is run through more than {MAX_EXPANSION_DEPTH} action blocks, "
                               "one inside another", a.span, "run fewer blocks from blocks")
            return []
        values = [self.expr(arg.value) for arg in given]
        if any(v.type.kind == "error" for v in values):
            return []
        binds = []
        self.scopes.append(None)
        self.scopes.append({})
        try:
            for (formal, _), value in zip(formals, values, strict=True):
                local = _Local(self._slot(), value.type, 0,
                               value.const if isinstance(value.expr, m.Const) else None)
                self.scopes[-1][formal] = local
                binds.append(m.Bind(name=formal, slot=local.slot, value=value.expr))
            body = self._expanding(a.name, lambda: self.actions(block.actions))
        finally:
            self.scopes.pop()
            self.scopes.pop()
        return binds + list(body or ())

    def condition(self, e, code: str, what: str, hint: str) -> m.Expr:
        """Type ``e`` where a boolean is required (a guard, an `if`, `path when`)."""
        typed = self.expr(e)
        if typed.type.kind not in ("bool", "error"):
            self.error(code, f"{what}: it is {typed.type}", e.span, hint)
        return typed.expr

    def action(self, a) -> m.Action | None:
        if isinstance(a, s.If):
            cond = self.condition(a.condition, "E409", "the condition is not a boolean",
                                  "compare it, e.g. `if visits > 0 { ... }`")
            return m.If(condition=cond, then=self.actions(a.then), otherwise=self.actions(a.otherwise))
        name = a.target
        value = self.expr(a.value)
        if name in self.vars:
            scope, type_ = "var", self.vars[name]
        elif name in self.fields:
            scope, f = "field", self.fields[name]
            type_ = t.TYPE_NAMES.get(f.type) or t.NUMBER
            self.usage.field_writes.add(name)
            if value.const is not None and value.type.kind == "quantity":
                counts = value.const / f.scale
                if a.op == "=" and (not math.isfinite(counts) or counts < 0 or counts > f.max_count + 1e-9
                                    or abs(counts - round(counts)) > 1e-6):
                    shown = t.format_quantity(value.const, value.type) if f.scale != 1 else f"{value.const:g}"
                    self.error("E502", f"{shown} does not fit `{name}` ({f.encoding}: 0..{f.max_count}"
                                       f"{' counts of ' + t.format_quantity(f.scale, type_) if f.scale != 1 else ''})",
                               a.value.span, "use a wider field or a coarser unit")
        elif name in self.params:
            self.error("E208", f"`{name}` is a parameter and cannot change", a.target_span,
                       f"declare a variable: var {name}_now = {name}")
            return None
        else:
            self.error("E208", f"no variable or message field named `{name}`", a.target_span,
                       _suggest(name, list(self.vars) + list(self.fields)) or "declare it: var NAME = VALUE")
            return None
        if a.op != "=" and type_.kind != "quantity":
            self.error("E407", f"`{a.op}` needs a quantity; `{name}` is {type_}", a.span, "use `=`")
        elif not type_.accepts(value.type):
            self.error("E407", f"`{name}` is {type_} but the value is {value.type}", a.value.span,
                       "convert the value or change the declaration")
        return m.Assign(scope=scope, target=name, op=a.op, value=value.expr)




def _edge(d: s.TransitionDecl, states) -> tuple[tuple[str, ...], str]:
    """A dropped transition's edge, a misspelt state read as the state it resembles."""
    def named(name: str) -> str:
        close = difflib.get_close_matches(name, list(states), n=1, cutoff=0.7)
        return name if name in states or not close else close[0]
    return tuple(named(n) for n, _ in d.sources), named(d.target)


@functools.lru_cache(maxsize=8)
def _lines(text: str) -> list[str]:
    return source_lines(text)


def _slice(text: str, span: s.Span) -> str:
    lines = _lines(text)
    if span.line != span.end_line:
        return lines[span.line - 1][span.column - 1 :].strip()
    return lines[span.line - 1][span.column - 1 : span.end_column - 1]



def load(path: str | os.PathLike, text: str | None = None) -> Compiled:
    """Build the graph of the behaviour in ``path`` (``text`` given: don't read the file)."""
    path = os.fspath(path)
    if text is None:
        try:
            text = read_source(path)
        except TooLarge as err:
            span = s.Span(path, 1, 1, 1, 2)
            return Compiled(None, [Diagnostic("E103", str(err).removeprefix(f"{path}: "), span,
                                              "split the controller with `include`")], {path: ""}, Usage())
    # Parsing and building allocate many small objects and free none of them meanwhile: the
    # cyclic garbage collector would only rescan them (a fifth of the time of a large file).
    collecting = gc.isenabled()
    gc.disable()
    try:
        compiled = Builder().build(path, text)
        if compiled.graph is not None:
            compiled.diagnostics.extend(run_checks(compiled.graph, compiled.usage))
    finally:
        if collecting:
            gc.enable()
    compiled.diagnostics.sort(key=lambda d: (d.span.path != path, d.span.path, d.span.line, d.span.column, d.code))
    return compiled


def parse_value(text: str) -> tuple[t.Type, float | bool]:
    """A parameter value given on the command line (``--set gap=60cm``), folded to SI."""
    b = Builder()
    module, diags = parse(f"param __value = {text}\n", "<--set>")
    if module is None or len(module.declarations) != 1:
        raise ValueError(f"`{text}` is not a value; write e.g. 70cm, 10cm/s, 0.1, true")
    b.claimed = {}
    typed = b.expr(module.declarations[0].value, const=True)
    if b.diags or typed.const is None:
        raise ValueError(b.diags[0].message if b.diags else f"`{text}` is not a constant")
    return typed.type, typed.const


__all__ = ["Compiled", "ReadError", "Usage", "load", "parse_value", "read_source", "signature"]
