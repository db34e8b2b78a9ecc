"""StateGraph -> Graphviz DOT, drawn like the paper's Fig. 4.

Nodes are filled with their LED colour (a state whose LED changes shows its colours as
wedges; the goal founder's dashed magenta is a dashed outline), the initial state is entered
from a dot, terminal states have a double border, path states a bold one. Edges carry the
transition label, and the guard with ``guards=True``.
"""

from __future__ import annotations

import shutil
import subprocess

from fsmlang import model as m
from fsmlang.palette import hex_colour, is_dark
from fsmlang.printer import expr_text, led_colours


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def to_dot(graph: m.StateGraph, guards: bool = False) -> str:
    lines = [
        f"digraph {_quote(graph.name)} {{",
        "  rankdir=LR;",
        '  graph [fontname="Helvetica", nodesep=0.5, ranksep=0.7];',
        '  node [shape=circle, style=filled, fontname="Helvetica", fontsize=11, width=1.3, margin=0.02];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    initial = [s for s in graph.states if s.initial]
    if initial:
        lines.append('  __start [shape=point, width=0.12, fillcolor=black, label=""];')
    for st in graph.states:
        colours = led_colours(st.led) or ["black"]
        # The paper's optimisation-2 robots show red and yellow: draw both.
        shown = [c for colour in colours for c in (("red", "yellow") if colour == "red_yellow" else (colour,))]
        attrs = {"label": st.name, "tooltip": st.doc or st.name}
        style = ["filled"]
        if len(shown) > 1:
            style = ["wedged"]
            attrs["fillcolor"] = ":".join(hex_colour(c) for c in shown)
        else:
            attrs["fillcolor"] = hex_colour(shown[0])
        if any(c == "dashed_magenta" for c in colours):
            style.append("dashed")
            attrs["penwidth"] = "2.5"
        if st.path:
            style.append("bold")
        attrs["style"] = ",".join(style)
        attrs["fontcolor"] = "white" if all(is_dark(c) for c in shown) else "black"
        if st.terminal:
            attrs["peripheries"] = "2"
        attr_text = ", ".join(f"{k}={_quote(v)}" for k, v in attrs.items())
        lines.append(f"  {_quote(st.name)} [{attr_text}];")
    for st in initial:
        lines.append(f"  __start -> {_quote(st.name)};")
    for tr in graph.transitions:
        label = tr.label
        if guards and tr.guard is not None:
            label += "\\n" + expr_text(tr.guard).replace('"', "'")
        for src in tr.sources:
            tooltip = tr.doc or tr.label
            lines.append(f"  {_quote(src)} -> {_quote(tr.target)} [label=\"{label}\", tooltip={_quote(tooltip)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


DOT_TIMEOUT = 60
"""Seconds Graphviz's ``dot`` may take for one picture."""


class GraphvizError(RuntimeError):
    """Graphviz could not draw the picture: not installed, too slow or failed (the DOT text
    itself is fine)."""


def render(dot_text: str, fmt: str) -> bytes:
    """Run Graphviz's ``dot`` to make SVG or PNG."""
    exe = shutil.which("dot")
    if exe is None:
        raise GraphvizError("Graphviz's `dot` is not installed: `apt-get install graphviz` "
                              "(Debian/Ubuntu), `brew install graphviz` (macOS) or `conda install graphviz`")
    try:
        done = subprocess.run([exe, f"-T{fmt}"], input=dot_text.encode(), capture_output=True,
                              timeout=DOT_TIMEOUT)
    except subprocess.TimeoutExpired:
        raise GraphvizError(f"Graphviz's `dot` ({exe}) did not finish within {DOT_TIMEOUT} s "
                            "(a very large graph, or a busy machine): run it on the DOT yourself, "
                            f"`dot -T{fmt} FILE.dot -o FILE.{fmt}`") from None
    if done.returncode != 0:
        raise GraphvizError(f"Graphviz's `dot` ({exe}) failed: "
                            + (done.stderr.decode(errors="replace").strip() or f"exit {done.returncode}"))
    return done.stdout
