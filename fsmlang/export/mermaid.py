"""StateGraph -> Mermaid ``stateDiagram-v2`` text (renders on GitHub and in most Markdown tools)."""

from __future__ import annotations

from fsmlang import model as m
from fsmlang.palette import hex_colour, is_dark
from fsmlang.printer import expr_text, led_colours


def to_mermaid(graph: m.StateGraph, guards: bool = False) -> str:
    lines = ["stateDiagram-v2", f"    %% {graph.name}: {graph.doc}" if graph.doc else f"    %% {graph.name}"]
    for st in graph.states:
        if st.initial:
            lines.append(f"    [*] --> {st.name}")
    for tr in graph.transitions:
        label = tr.label
        if guards and tr.guard is not None:
            label += ": " + expr_text(tr.guard).replace(":", "=")
        for src in tr.sources:
            lines.append(f"    {src} --> {tr.target} : {label}")
    for st in graph.states:
        if st.terminal:
            lines.append(f"    {st.name} --> [*]")
    for st in graph.states:
        colour = (led_colours(st.led) or ["black"])[0]
        fill = hex_colour(colour)
        text = "#fff" if is_dark(colour) else "#000"
        dashed = ",stroke-dasharray: 5 5" if colour == "dashed_magenta" else ""
        lines.append(f"    classDef led_{st.name} fill:{fill},color:{text}{dashed}")
        lines.append(f"    class {st.name} led_{st.name}")
    return "\n".join(lines) + "\n"
