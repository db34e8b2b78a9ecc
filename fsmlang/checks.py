"""Structural checks over a built ``StateGraph``: one function per rule, listed in ``RULES``.

Name and type errors are found while building (``fsmlang.builder``); these rules look at the
graph as a whole. A new rule is a function here plus one line in ``RULES``.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

from fsmlang import model as m
from fsmlang.catalogue import ROBOT_PARAMETERS
from fsmlang.diagnostics import Diagnostic
from fsmlang.syntax import Span


@dataclass
class Usage:
    """Where names are read and written, for the unused/never-read checks."""

    param_reads: set[str] = field(default_factory=set)
    var_reads: set[str] = field(default_factory=set)
    field_reads: set[str] = field(default_factory=set)  # read from received messages
    field_writes: set[str] = field(default_factory=set)
    spans: dict[str, Span] = field(default_factory=dict)  # declaration span by name
    state_spans: dict[str, Span] = field(default_factory=dict)
    transition_spans: dict[str, Span] = field(default_factory=dict)
    led_spans: dict[str, Span] = field(default_factory=dict)
    # file-level `let`s and `action` blocks: name -> ("definition" | "action block", span); and
    # those used somewhere (expanded, or run by `do`)
    definitions: dict[str, tuple[str, Span]] = field(default_factory=dict)
    definition_uses: set[str] = field(default_factory=set)
    # (sources, target) of transitions left out of the graph for an error already reported
    # (unknown state, repeated label): the structural checks count them, so there is no cascade.
    dropped_edges: list[tuple[tuple[str, ...], str]] = field(default_factory=list)


def _span(loc: m.Location) -> Span:
    return Span(loc.path, loc.line, loc.column, loc.end_line, loc.end_column)


def initial_state(graph: m.StateGraph, usage: Usage):
    initial = [s for s in graph.states if s.initial]
    if not initial and graph.states:
        first = graph.states[0]
        yield Diagnostic("E300", "no state is marked `initial`", _span(first.location),
                         f"mark where robots start: state {first.name} initial {{ ... }}")
    for extra in initial[1:]:
        yield Diagnostic("E301", f"`{extra.name}` is a second initial state (the first is `{initial[0].name}`)",
                         _span(extra.location), "keep `initial` on one state")


def unreachable_states(graph: m.StateGraph, usage: Usage):
    initial = [s.name for s in graph.states if s.initial]
    if not initial:
        return
    edges = defaultdict(set)
    for sources, target in [(tr.sources, tr.target) for tr in graph.transitions] + usage.dropped_edges:
        for src in sources:
            edges[src].add(target)
    seen, todo = set(initial), list(initial)
    while todo:
        for nxt in edges[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    for st in graph.states:
        if st.name not in seen:
            yield Diagnostic("W302", f"state `{st.name}` cannot be reached from `{initial[0]}`",
                             _span(st.location), "add a transition into it or remove it")


def dead_ends(graph: m.StateGraph, usage: Usage):
    """Without a `stop` rule a run ends once every robot is in a terminal state, so a state that
    no transition leaves must say that robots end there (`terminal`), or it is a mistake. With
    one, robots may stay in any state for good: the rule ends the run."""
    sources = {src for tr in graph.transitions for src in tr.sources}
    left = sources | {src for srcs, _ in usage.dropped_edges for src in srcs}  # dropped: reported already
    for st in graph.states:
        if not st.terminal and st.name not in left and graph.stop is None:
            yield Diagnostic("E303", f"no transition leaves `{st.name}`", _span(st.location),
                             f"add one; or mark it `terminal` if robots are meant to end there "
                             f"(state {st.name} terminal {{ ... }}); or, for a controller that runs "
                             f"for ever, declare `stop never` (or `stop when COND`)")
        if st.terminal and st.name in sources:
            first = next(tr for tr in graph.transitions if st.name in tr.sources)
            yield Diagnostic("E305", f"`{st.name}` is terminal but transition `{first.label}` leaves it",
                             _span(first.location), "remove `terminal` or the transition")


def _always(guard) -> bool:
    return guard is None or (isinstance(guard, m.Const) and guard.value is True)


def shadowed_transitions(graph: m.StateGraph, usage: Usage):
    unconditional: dict[str, m.Transition] = {}
    for tr in graph.transitions:
        for src in tr.sources:
            if src in unconditional:
                first = unconditional[src]
                yield Diagnostic("W304", f"transition `{tr.label}` from `{src}` never fires: `{first.label}` "
                                         f"(line {first.location.line}) always fires first",
                                 _span(tr.location), f"give `{first.label}` a `when` guard or move it after `{tr.label}`")
        for src in tr.sources:
            if _always(tr.guard):
                unconditional.setdefault(src, tr)


def same_led(graph: m.StateGraph, usage: Usage):
    shown: dict[str, m.State] = {}
    for st in graph.states:
        if isinstance(st.led, m.Const) and st.led.targets:
            colour = st.led.targets[0]
            if colour in shown:
                span = usage.led_spans.get(st.name) or _span(st.location)
                yield Diagnostic("W602", f"`{st.name}` shows {colour} like `{shown[colour].name}`: "
                                         "robots cannot tell them apart on camera", span,
                                 "give each state its own colour")
            else:
                shown[colour] = st


def unused_names(graph: m.StateGraph, usage: Usage):
    for p in graph.params:
        if p.name not in usage.param_reads and p.name not in ROBOT_PARAMETERS:
            yield Diagnostic("W600", f"parameter `{p.name}` is never used", _span(p.location), "remove it")
    for v in graph.variables:
        if v.name not in usage.var_reads:
            yield Diagnostic("W601", f"variable `{v.name}` is never read", _span(v.location), "remove it")
    for name, (kind, span) in usage.definitions.items():
        if name not in usage.definition_uses:
            use = f"do {name}" if kind == "action block" else name
            yield Diagnostic("W603", f"{kind} `{name}` is never used", span,
                             f"remove it, or use it: {use}")


def message_traffic(graph: m.StateGraph, usage: Usage):
    if graph.message is None:
        return
    for f in graph.message.fields:
        written, read = f.name in usage.field_writes, f.name in usage.field_reads
        if written and not read and f.name not in graph.record:  # a recorded field is for the trace
            yield Diagnostic("W504", f"`{f.name}` is sent but no robot reads it", _span(f.location),
                             f"read it with received.any({f.name} ...) or remove it")
        elif read and not written:
            yield Diagnostic("W505", f"`{f.name}` is read from messages but never sent", _span(f.location),
                             f"set it in an action: {f.name} = ...")


RULES = (initial_state, unreachable_states, dead_ends, shadowed_transitions, same_led, unused_names,
         message_traffic)


def run_checks(graph: m.StateGraph, usage: Usage) -> list[Diagnostic]:
    return [d for rule in RULES for d in rule(graph, usage)]
