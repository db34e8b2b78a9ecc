"""Parameter overrides (``--set NAME=VALUE``, an experiment spec's ``[params]``), checked
against a behaviour's parameters and folded to SI, and every parameter's value for a run.

A parameter computed from others (``param half = gap / 2``) keeps its expression in the
StateGraph (``Param.expr``): :func:`resolve_params` computes it again from the overridden
values, so ``--set gap=60cm`` gives ``half`` 30 cm. An override of ``half`` itself replaces its
expression.
"""

from __future__ import annotations

from fsmlang import catalogue
from fsmlang import types as t
from fsmlang.builder import parse_value
from fsmlang.errors import UsageError
from fsmlang.expressions import evaluate_constant

_EXAMPLES = {"number": "0.5", "bool": "true", "length": "60cm", "duration": "5s", "speed": "10cm/s",
             "angle": "90deg", "angular_speed": "45deg/s", "area": "50cm*50cm", "frequency": "2/1s"}


def _example(type_name: str) -> str:
    return _EXAMPLES.get(type_name, "a value of that dimension, e.g. arithmetic over units: 2m/1s/1s")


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
                             f"(default {params[name].written}), not a {type_.name}; "
                             f"write e.g. --set {name}={_example(params[name].type)}")
        problem = catalogue.value_problem(name, type_, value)
        if problem:
            raise UsageError(f"--set {item}: {problem[0]} ({problem[1]})")
        out[name] = value
    try:
        resolve_params(graph, out)
    except ValueError as err:
        raise UsageError(f"--set {' '.join(sets)}: {err}") from None
    return out


def resolve_params(graph, overrides: dict) -> dict:
    """Every parameter's value for a run, in SI: an override where given, else the default
    computed again from the parameters before it (so that overrides reach the parameters computed
    from them). Raises ValueError naming a parameter whose value is not allowed (infinite, or a
    robot parameter out of its range)."""
    values: dict = {}
    for p in graph.params:
        if p.name in overrides:
            value = overrides[p.name]
        elif p.expr is not None and overrides:
            try:
                value = evaluate_constant(p.expr, values)
            except (KeyError, ValueError, TypeError, ZeroDivisionError, OverflowError):
                value = p.default
            if isinstance(p.default, bool):
                value = bool(value)
            else:
                value = float(value)
        else:
            value = p.default
        problem = catalogue.value_problem(p.name, t.type_named(p.type), value)
        if problem:
            raise ValueError(f"{problem[0]} ({problem[1]})" if p.name in overrides else
                             f"with these overrides, {problem[0]} ({problem[1]})")
        values[p.name] = value
    for name, value in overrides.items():  # names the graph does not declare (robot parameters
        values.setdefault(name, value)     # given to a behaviour that leaves them out, tests)
    return values


__all__ = ["parse_sets", "resolve_params"]
