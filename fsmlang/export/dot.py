"""StateGraph -> Graphviz DOT, drawn like the paper's Fig. 4.

Nodes are filled with their LED colour (a state whose LED changes shows its colours as
wedges; the goal founder's dashed magenta is a dashed outline), the initial state is entered
from a dot, terminal states have a double border, path states a bold one. Edges carry the
transition label, and the guard with ``guards=True``: wrapped at operator boundaries to about
``GUARD_WIDTH`` characters a line, and cut after ``GUARD_LINES`` lines with "…" (the whole guard
is then in the edge's tooltip). A label over several wedges is written in the colour that contrasts
best with all of them, or on a white plate where no colour reads well on every wedge.

Every string that comes from the source (names, doc strings) is escaped: it cannot end the DOT
string it is in.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from html import escape as _html

from fsmlang import model as m
from fsmlang.export import edge_label, edges
from fsmlang.palette import hex_colour, is_dark, rgb
from fsmlang.printer import expr_text, led_colours

GUARD_WIDTH = 40  # characters a guard line aims at
GUARD_LINES = 4  # lines of a guard shown; the rest becomes "…"
READABLE = 3.0  # WCAG contrast ratio below which a label gets a plate (large text: 3)

_NEWLINES = re.compile(r"\r\n|[\r\n\x0b\x0c\x85\u2028\u2029]")
_BREAK = re.compile(r" (?=(and|or|then|else|==|!=|<=|>=|<|>|\+|-|\*|/|\|) )|(?<=,) ")
# Breaks before looser operators are preferred (a line ends where the reader pauses).
_RANK = {"then": 0, "else": 0, "or": 1, "and": 2, "==": 3, "!=": 3, "<=": 3, ">=": 3, "<": 3, ">": 3,
         "|": 4, "+": 5, "-": 5, "*": 6, "/": 6, None: 7}


def _escape(text: str) -> str:
    """``text`` for inside a DOT string: backslashes and quotes escaped, line breaks as ``\\n``."""
    text = text.replace("\\", "\\\\").replace('"', '\\"')
    return _NEWLINES.sub("\\\\n", text)


def _quote(text: str) -> str:
    return '"' + _escape(text) + '"'


def wrap_guard(text: str, width: int = GUARD_WIDTH, max_lines: int = GUARD_LINES) -> list[str]:
    """``text`` (an expression as ``expr_text`` writes it) in lines of about ``width``
    characters, broken before binary operators and after commas, preferring the breaks least
    deep in parentheses, then before the loosest operator; at most ``max_lines`` lines, the last
    ending in "…" when cut."""
    text = " ".join(_NEWLINES.sub(" ", text).split())
    breaks = []  # (position of the space, (parenthesis depth there, operator rank))
    depth = 0
    for i, ch in enumerate(text):
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif ch == " " and (found := _BREAK.match(text, i)):
            breaks.append((i, (depth, _RANK[found.group(1)])))
    lines, start = [], 0
    while len(text) - start > width:
        fits = [(rank, -i) for i, rank in breaks if width // 2 <= i - start <= width]
        if fits:
            cut = -min(fits)[1]
        else:
            later = [i for i, _ in breaks if i > start]
            if not later:
                break
            fits = [i for i in later if i - start <= width]
            cut = fits[-1] if fits else later[0]
        lines.append(text[start:cut])
        start = cut + 1
    lines.append(text[start:])
    if len(lines) > max_lines:
        lines = lines[: max_lines - 1] + [lines[max_lines - 1] + " …"]
    return lines


def _luminance(colour: str) -> float:
    def channel(c: int) -> float:
        c = c / 255
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    r, g, b = rgb(colour)
    return 0.2126 * channel(r) + 0.7152 * channel(g) + 0.0722 * channel(b)


def contrast(fg: float, bg: float) -> float:
    """The WCAG contrast ratio of two relative luminances."""
    hi, lo = max(fg, bg), min(fg, bg)
    return (hi + 0.05) / (lo + 0.05)


def label_colour(colours: list[str]) -> tuple[str, float]:
    """The font colour (black or white) that reads best on every one of ``colours``, and the
    worst contrast it has there."""
    shades = [_luminance(c) for c in colours]
    best = max((min(contrast(font, s) for s in shades), name) for name, font in (("black", 0.0), ("white", 1.0)))
    return best[1], best[0]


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
        shown = list(dict.fromkeys(
            c for colour in colours for c in (("red", "yellow") if colour == "red_yellow" else (colour,))))
        attrs = {"label": st.name, "tooltip": st.doc or st.name}
        plate = False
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
        if len(shown) == 1:
            attrs["fontcolor"] = "white" if is_dark(shown[0]) else "black"
        else:  # a label across wedges: the colour that reads on all of them, or a plate
            attrs["fontcolor"], worst = label_colour(shown)
            plate = worst < READABLE
        if st.terminal:
            attrs["peripheries"] = "2"
        attr_text = ", ".join(f"{k}={_quote(v)}" for k, v in attrs.items())
        if plate:
            attrs["fontcolor"] = "black"
            attr_text = ", ".join(f"{k}={_quote(v)}" for k, v in attrs.items() if k != "label")
            attr_text = (f'label=<<table border="0" cellborder="0" cellpadding="2" bgcolor="white">'
                         f'<tr><td>{_html(st.name)}</td></tr></table>>, ' + attr_text)
        lines.append(f"  {_quote(st.name)} [{attr_text}];")
    for st in initial:
        lines.append(f"  __start -> {_quote(st.name)};")
    for tr, src, number in edges(graph):
        label = _escape(edge_label(tr, number))
        tooltip = tr.doc or tr.label
        if guards and tr.guard is not None:
            guard = expr_text(tr.guard)
            shown = wrap_guard(guard)
            label += "".join("\\n" + _escape(line) for line in shown)
            if shown[-1].endswith("…"):
                tooltip += "\n" + guard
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
