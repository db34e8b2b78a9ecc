"""Syntax tree -> ``StateGraph``: resolve names, type every expression, lay out the message.

One pass collects declarations (following ``include``s in place), a second resolves and types
them. Every problem becomes a ``Diagnostic`` and the pass goes on, so one ``check`` run reports
all of them; a node that could not be typed gets the ``error`` type, which is accepted anywhere,
so one mistake is reported once. What the structural checks (``fsmlang.checks``) need beyond
the graph — where names are read and written — is recorded in ``Usage``.
"""

from __future__ import annotations

import difflib
import functools
import gc
import hashlib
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
from fsmlang.parser import parse
from fsmlang.printer import expr_text

FIELD_SIZES = {"u8": 1, "u16": 2, "flag": 1, "enum": 1}
MAX_MESSAGE_BYTES = 64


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


def read_source(path: str) -> str:
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise ReadError(f"cannot read {path}: {err.strerror or err}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ReadError(f"{path}:{line}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})") from None


def location(span: s.Span) -> m.Location:
    return m.Location(path=span.path, line=span.line, column=span.column,
                      end_line=span.end_line, end_column=span.end_column)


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


class Builder:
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
        self.included: set[Path] = set()  # every file read so far, resolved

    def error(self, code: str, message: str, span: s.Span, hint: str = "") -> None:
        self.diags.append(Diagnostic(code, message, span, hint))

    # ---- files ---------------------------------------------------------------------------------
    def collect(self, path: str, text: str, seen: tuple[str, ...]) -> tuple[s.Module | None, list]:
        """Parse ``path`` and return its module and its declarations with includes expanded."""
        self.sources[path] = text
        self.included.add(Path(path).resolve())
        module, diags = parse(text, path)
        self.diags.extend(diags)
        if module is None:
            return None, []
        decls = []
        for decl in module.declarations:
            if isinstance(decl, s.Header):
                self.error("E106", "a `behavior` or `fragment` header must be the first line", decl.span,
                           "move it to the top of the file")
            elif isinstance(decl, s.Include):
                joined = Path(path).parent / decl.path
                target = str(joined.resolve().relative_to(Path.cwd().resolve())) \
                    if _inside_cwd(joined) else os.path.normpath(joined)
                # compared resolved: `../x/a.fsm` from x/a.fsm is a.fsm itself, wherever the cwd is
                if target in seen or target in self.sources or joined.resolve() in self.included:
                    self.error("E105", f"`{decl.path}` is already included", decl.span,
                               "include each file once; remove this line")
                    continue
                try:
                    sub_text = read_source(target)
                except ReadError as err:
                    self.error("E105", str(err), decl.span, "the path is relative to this file")
                    continue
                _, sub = self.collect(target, sub_text, seen + (path,))
                decls.extend(sub)
            else:
                decls.append(decl)
        return module, decls

    # ---- the whole graph -----------------------------------------------------------------------
    def build(self, path: str, text: str) -> Compiled:
        module, decls = self.collect(path, text, ())
        if module is None:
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
        if not states and (header is not None or decls):
            self.error("E300", "the behaviour has no states", header.span if header else s.Span(path, 1, 1, 1, 2),
                       'declare where robots start: state Exploring initial { led black }')

        self.declare_names(params, variables, messages)
        built_params = [p for p in (self.param(d) for d in params) if p]
        message = self.message(messages)
        built_vars = [v for v in (self.variable(d) for d in variables) if v]
        state_names = self.declare_states(states)
        built_states = [self.state(d) for d in states if d.name in state_names and state_names[d.name] is d]
        built_transitions = self.transitions(transitions, state_names)

        graph = m.StateGraph(
            name=header.name if header else Path(path).stem,
            doc=header.doc if header else "",
            files=tuple(self.sources),
            params=tuple(built_params),
            variables=tuple(built_vars),
            message=message,
            states=tuple(built_states),
            transitions=tuple(built_transitions),
        )
        return Compiled(graph, self.diags, self.sources, self.usage)

    # ---- names ---------------------------------------------------------------------------------
    def declare_names(self, params, variables, messages):
        seen: dict[str, s.Span] = {}

        def claim(name: str, span: s.Span, what: str) -> None:
            if name in seen:
                first = seen[name]
                self.error("E203", f"`{name}` is already declared (line {first.line})", span,
                           f"rename this {what}")
            elif name in palette.TARGET_INDEX:
                self.error("E203", f"`{name}` is a colour name", span, f"rename this {what}")
            elif name in catalogue.PRIMITIVES:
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
        self.params[d.name] = (typed.type, typed.const)
        text = self.sources[d.span.path]
        return m.Param(name=d.name, type=typed.type.name, default=typed.const,
                       written=_slice(text, d.value.span), doc=d.doc, location=location(d.name_span))

    def variable(self, d: s.VarDecl) -> m.Variable | None:
        if self.usage.spans.get(d.name) is not d.name_span:
            return None
        typed = self.expr(d.value, const=True)
        declared = None
        if d.type_name is not None:
            declared = t.TYPE_NAMES.get(d.type_name)
            if declared is None:
                self.error("E209", f"unknown type `{d.type_name}`", d.type_span,
                           _suggest(d.type_name, t.TYPE_NAMES) or f"one of: {', '.join(t.TYPE_NAMES)}")
        if typed.type.kind != "error" and typed.const is None and not isinstance(typed.expr, m.Const):
            self.error("E408", f"initial value of `{d.name}` must be a constant", d.value.span,
                       "write a literal or arithmetic over parameters")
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
            self.error("E503", f"a message of {msg.size} bytes", msg.size_span,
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
                self.error("E501", f"`{f.name}` covers bytes {f.offset}..{f.offset + size - 1} "
                                   f"of a {msg.size}-byte message", f.span,
                           f"use offsets 0..{msg.size - size} or enlarge the layout")
            bits = range(8)  # a field holds whole bytes, a flag with `bit N` one bit
            if f.bit is not None and f.encoding != "flag":
                self.error("E506", f"`{f.name}` is a {f.encoding}: only a flag fits in one bit",
                           f.bit_span or f.span, "drop `bit N`, or make the field a flag")
                bits = ()
            elif f.bit is not None and not 0 <= f.bit <= 7:
                self.error("E506", f"`{f.name}` at bit {f.bit}: a byte has bits 0 to 7",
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
            if not ok:
                self.usage.dropped_edges.append(_edge(d, states))
            else:
                built.append(m.Transition(label=d.label, doc=d.doc, sources=tuple(n for n, _ in d.sources),
                                          target=d.target, guard=guard, actions=actions,
                                          location=location(d.label_span)))
        return built

    # ---- actions -------------------------------------------------------------------------------
    def actions(self, actions) -> tuple:
        return tuple(a for a in (self.action(x) for x in actions) if a is not None)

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
                if a.op == "=" and (counts < 0 or counts > f.max_count + 1e-9 or abs(counts - round(counts)) > 1e-6):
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

    # ---- expressions ---------------------------------------------------------------------------
    def expr(self, e, const: bool = False, message: bool = False) -> _Typed:
        """Type ``e``. ``const``: only literals and parameters may appear (declarations).
        ``message``: inside a message predicate, field names mean the sender's values."""
        method = getattr(self, "_" + type(e).__name__.lower())
        return method(e, const, message)

    def colour_expr(self, e, message: bool = False) -> _Typed:
        """Type an LED colour or a camera target: a name that is not defined is an unknown colour."""
        saved, self.colour_context = self.colour_context, True
        try:
            return self.expr(e, message=message)
        finally:
            self.colour_context = saved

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
        if name in self.params:
            self.usage.param_reads.add(name)
            type_, value = self.params[name]
            return _Typed(m.Ref(type=type_.name, scope="param", name=name), type_, value)
        if name in palette.COLOUR_INDEX:
            return _Typed(m.Const(type="colour", targets=(name,)), t.COLOUR)
        if name in palette.LANDMARKS:
            return _Typed(m.Const(type="target", targets=(name,)), t.TARGET)
        if name in self.enum_members:
            return _const(t.NUMBER, float(self.enum_members[name]))
        if const:
            if name in self.vars or name in self.fields or name in catalogue.PRIMITIVES \
                    or self.kinds.get(name) in ("variable", "message field"):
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
            if self.kinds.get(name) == "parameter" and name not in self.broken:
                self.usage.param_reads.add(name)
                self.error("E204", f"parameter `{name}` is used before its declaration "
                                   f"(line {self.claimed[name].line})", e.span,
                           f"parameters are read in order: move `param {name}` above this line")
            return _ERR
        known = list(self.params) + list(self.vars) + list(self.fields) + list(palette.TARGET_INDEX) \
            + list(catalogue.PRIMITIVES)
        suggestion = _suggest(name, known)
        colour = _suggest(name, palette.TARGET_INDEX)
        if self.colour_context and (colour or not suggestion):
            self.error("E205", f"no colour named `{name}`", e.span,
                       colour or f"colours: {', '.join(palette.COLOURS)}; the camera also sees "
                                 f"{' and '.join(palette.LANDMARKS)}")
            return _ERR
        self.error("E204", f"`{name}` is not defined", e.span,
                   suggestion or "declare it with `param` or `var`, or check the spelling")
        return _ERR

    def _call(self, e: s.Call, const, message):
        name = e.callee.dotted
        prim = catalogue.PRIMITIVES.get(name)
        if prim is None:
            self.error("E206", f"no primitive named `{name}`", e.callee.span,
                       _suggest(name, catalogue.PRIMITIVES) or "see the catalogue in the README")
            return _ERR
        if const:
            self.error("E408", f"`{name}` is measured at run time; here only constants may appear", e.span,
                       "use parameters and literals; measure it in an action: on entry { NAME = ... }")
            return _ERR
        bound: dict[str, s.Argument] = {}
        positional = [a for a in e.args if a.keyword is None]
        if len(positional) > len(prim.args):
            self.error("E402", f"`{name}` takes {_arity_text(prim)}, given {len(e.args)}", e.span,
                       f"signature: {signature(prim)}")
            return _ERR
        for arg, spec in zip(positional, prim.args):
            bound[spec.name] = arg
        names = {a.name for a in prim.args}
        for arg in e.args:
            if arg.keyword is None:
                continue
            if arg.keyword not in names:
                self.error("E207", f"`{name}` has no argument `{arg.keyword}`", arg.span,
                           f"signature: {signature(prim)}")
                return _ERR
            if arg.keyword in bound:
                self.error("E207", f"argument `{arg.keyword}` is given twice", arg.span)
                return _ERR
            bound[arg.keyword] = arg
        missing = [a.name for a in prim.args if not a.optional and a.name not in bound]
        if missing:
            self.error("E402", f"`{name}` needs {_arity_text(prim)}; missing `{'`, `'.join(missing)}`", e.span,
                       f"signature: {signature(prim)}")
            return _ERR
        args: dict[str, m.Expr] = {}
        quantity_dim: t.Type | None = None
        field_type: t.Type | None = None
        failed = False
        for spec in prim.args:
            if spec.name not in bound:
                continue
            arg = bound[spec.name]
            if spec.type == "pred":
                typed = self.expr(arg.value, message=True)
                if typed.type.kind not in ("bool", "error"):
                    self.error("E403", f"`{spec.name}` of `{name}` must be a condition on the received "
                                       f"message, not {typed.type}", arg.value.span,
                               "e.g. received.any(request and robot_id != id)")
                    failed = True
            elif spec.type == "field":
                target = arg.value
                fname = target.parts[-1] if isinstance(target, s.Name) else None
                if fname not in self.fields:
                    self.error("E410", f"`{spec.name}` of `{name}` must name a message field", arg.value.span,
                               f"fields: {', '.join(self.fields) or 'none declared'}")
                    failed = True
                    continue
                typed = self.expr(s.Name((fname,), target.span), message=True)
                field_type = typed.type
            else:
                typed = (self.colour_expr(arg.value, message=message) if spec.type == "target"
                         else self.expr(arg.value, message=message))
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
                                       "both arguments need the same unit dimension")
                            failed = True
                else:
                    expected = catalogue.type_of(spec.type)
                    if not expected.accepts(typed.type):
                        self.error("E403", f"`{spec.name}` of `{name}` must be {expected}, not {typed.type}",
                                   arg.value.span, f"signature: {signature(prim)}")
                        failed = True
            args[spec.name] = typed.expr
        if failed:
            return _ERR
        if prim.result == "quantity":
            result = quantity_dim or t.NUMBER
        elif prim.result == "field":
            result = field_type or t.NUMBER
        else:
            result = catalogue.type_of(prim.result)
        site = self._site(expr_text(m.Call(type=result.name, name=name, args=args))) if prim.per_site else 0
        return _Typed(m.Call(type=result.name, name=name, args=args, site=site), result)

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
        if op in ("and", "or"):
            if a.kind == b.kind == "bool":
                return t.BOOL
            self.error("E400", f"`{op}` needs booleans, not {a} and {b}", e.span)
        elif op == "|":
            if a.kind in ("colour", "target") and b.kind in ("colour", "target"):
                return t.TARGET
            self.error("E400", f"`|` joins camera targets (colours, goal, nest), not {a} and {b}", e.span)
        elif op in ("+", "-"):
            if (q and a == b) or (a.kind == b.kind == "vector"):
                return a
            self.error("E400", f"cannot {'add' if op == '+' else 'subtract'} {b} {'to' if op == '+' else 'from'} {a}",
                       e.span, _unit_hint(a, b) or ("motions add to motions; weight them by plain numbers: "
                                                    "diffuse + 0.5 * toward_light"
                                                    if "vector" in (a.kind, b.kind) else ""))
        elif op == "*":
            if q:
                return a.times(b)
            if {a.kind, b.kind} == {"vector", "quantity"} and (a == t.NUMBER or b == t.NUMBER):
                return t.VECTOR
            self.error("E400", f"cannot multiply {a} by {b}", e.span,
                       "motions are weighted by plain numbers: 0.5 * diffuse")
        elif op == "/":
            if q:
                return a.over(b)
            if a.kind == "vector" and b == t.NUMBER:
                return t.VECTOR
            self.error("E400", f"cannot divide {a} by {b}", e.span)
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


def _fold(op, a, b):
    if a is None or b is None or isinstance(a, bool) != isinstance(b, bool):
        return None
    try:
        return {
            "+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
            "/": lambda: a / b if b != 0 else math.copysign(math.inf, a) if a else math.nan,
            "==": lambda: a == b, "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
            ">": lambda: a > b, ">=": lambda: a >= b, "and": lambda: a and b, "or": lambda: a or b,
        }[op]()
    except (KeyError, OverflowError):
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


def _inside_cwd(p: Path) -> bool:
    try:
        p.resolve().relative_to(Path.cwd().resolve())
        return True
    except ValueError:
        return False


def _arity_text(prim: catalogue.Primitive) -> str:
    lo, hi = prim.arity
    if lo == hi:
        return f"{lo} argument{'s' * (lo != 1)}"
    return f"{lo} to {hi} arguments"


def signature(prim: catalogue.Primitive) -> str:
    args = ", ".join(f"{a.name}: {a.type}{'?' if a.optional else ''}" for a in prim.args)
    return f"{prim.name}({args}) -> {prim.result}"


def load(path: str | os.PathLike, text: str | None = None) -> Compiled:
    """Build the graph of the behaviour in ``path`` (``text`` given: don't read the file)."""
    path = os.fspath(path)
    if text is None:
        text = read_source(path)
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
