"""Exports of the state graph: Graphviz DOT (and SVG/PNG through `dot`) and Mermaid."""
