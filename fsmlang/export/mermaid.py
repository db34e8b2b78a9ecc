"""StateGraph -> Mermaid ``stateDiagram-v2`` text (renders on GitHub and in most Markdown tools).

Mermaid reads one statement a line, so text from the source (the behaviour's doc string) is put
on one line, and whatever could end a label or start a directive (``;``, ``#``, ``%%``, ``<``,
``>``, quotes) is written as one of Mermaid's entity codes: a doc string cannot add a ``click``
line or any other statement. Guards (with ``guards=True``) are wrapped as the DOT export wraps
them, with ``<br>`` between the lines.
"""

from __future__ import annotations

import re

from fsmlang import model as m
from fsmlang.export import edge_label, edges
from fsmlang.export.dot import wrap_guard
from fsmlang.palette import hex_colour, is_dark
from fsmlang.printer import expr_text, led_colours

_LINE_BREAKS = re.compile(r"[\r\n\x0b\x0c\x85\u2028\u2029]+")
_ENTITIES = {"#": "#35;", ";": "#59;", "%": "#37;", '"': "#quot;", "<": "#lt;", ">": "#gt;",
             "`": "#96;", "{": "#123;", "}": "#125;"}


def text(value: str) -> str:
    """``value`` as one line of Mermaid text: line breaks become spaces, and the characters that
    could end it or start a directive become entity codes."""
    value = " ".join(_LINE_BREAKS.sub(" ", value).split())
    return "".join(_ENTITIES.get(ch, ch) if ch in _ENTITIES or ch.isprintable() else " " for ch in value)


def _guard(guard: m.Expr) -> str:
    # `:` would start a new label part; `<` and `>` stay (always spaced, so never a tag).
    return "<br>".join(line.replace(":", "=").replace(";", " ") for line in wrap_guard(expr_text(guard)))


def to_mermaid(graph: m.StateGraph, guards: bool = False) -> str:
    name = text(graph.name)
    lines = ["stateDiagram-v2", f"    %% {name}: {text(graph.doc)}" if graph.doc else f"    %% {name}"]
    for st in graph.states:
        if st.initial:
            lines.append(f"    [*] --> {st.name}")
    for tr, src, number in edges(graph):
        label = edge_label(tr, number)
        if guards and tr.guard is not None:
            label += " when " + _guard(tr.guard)
        lines.append(f"    {src} --> {tr.target} : {label}")
    for st in graph.states:
        if st.terminal:
            lines.append(f"    {st.name} --> [*]")
    for st in graph.states:
        colour = (led_colours(st.led) or ["black"])[0]
        fill = hex_colour(colour)
        font = "#fff" if is_dark(colour) else "#000"
        dashed = ",stroke-dasharray: 5 5" if colour == "dashed_magenta" else ""
        lines.append(f"    classDef led_{st.name} fill:{fill},color:{font}{dashed}")
        lines.append(f"    class {st.name} led_{st.name}")
    return "\n".join(lines) + "\n"
