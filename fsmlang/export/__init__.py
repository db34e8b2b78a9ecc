"""Exports of a StateGraph: Graphviz DOT (``dot``) and Mermaid (``mermaid``).

Both write each edge's try number: the transitions leaving a state are tried in the graph's
order (higher ``priority`` first, then as declared, an included file's before the includer's),
and the first whose guard holds fires; ``2. e`` is the second one tried from its source.
"""

from __future__ import annotations

from fsmlang import model as m


def edges(graph: m.StateGraph):
    """``(transition, source, try number)`` for every edge, in the graph's order."""
    tried: dict[str, int] = {}
    for tr in graph.transitions:
        for src in tr.sources:
            tried[src] = tried.get(src, 0) + 1
            yield tr, src, tried[src]


def edge_label(tr: m.Transition, number: int) -> str:
    """``2. e``, or ``2. e (priority 5)`` when the transition has a priority."""
    return f"{number}. {tr.label}" + (f" (priority {tr.priority})" if tr.priority else "")
