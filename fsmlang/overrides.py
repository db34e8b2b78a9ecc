"""Parameter overrides (``--set NAME=VALUE``, an experiment spec's ``[params]``), checked
against a behaviour's parameters and folded to SI."""

from __future__ import annotations

from fsmlang.builder import parse_value
from fsmlang.errors import UsageError


def parse_sets(graph, sets: list[str]) -> dict:
    """``NAME=VALUE`` overrides of ``graph``'s parameters, by name, in SI. Raises UsageError."""
    params = {p.name: p for p in graph.params}
    out = {}
    for item in sets or []:
        if "=" not in item:
            raise UsageError(f"--set {item}: write NAME=VALUE, e.g. --set subgoal_gap=60cm")
        name, text = (x.strip() for x in item.split("=", 1))
        if name not in params:
            close = [p for p in params if p.startswith(name[:3])]
            raise UsageError(f"--set {item}: `{graph.name}` has no parameter `{name}`"
                             + (f" (did you mean {', '.join(close[:3])}?)" if close else ""))
        try:
            type_, value = parse_value(text)
        except ValueError as err:
            raise UsageError(f"--set {item}: {err}") from None
        if type_.name != params[name].type:
            raise UsageError(f"--set {item}: `{name}` is a {params[name].type} "
                             f"(default {params[name].written}), not a {type_.name}")
        out[name] = value
    return out


__all__ = ["parse_sets"]
