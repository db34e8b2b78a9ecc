"""Expressions of the StateGraph back to readable source text (for graph labels and messages)."""

from __future__ import annotations

from fsmlang import model as m
from fsmlang import types as t

_PRECEDENCE = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4, "|": 5,
               "+": 6, "-": 6, "*": 7, "/": 7, "%": 7}


def expr_text(e: m.Expr, parent: int = 0) -> str:
    if isinstance(e, m.Const):
        if e.targets:
            return " | ".join(e.targets)
        if isinstance(e.value, bool):
            return "true" if e.value else "false"
        if e.value is None:
            return "?"
        return t.format_quantity(e.value, t.type_named(e.type))
    if isinstance(e, m.Ref):
        return e.name
    if isinstance(e, m.Call):
        if not e.args:
            return e.name
        from fsmlang.catalogue import PRIMITIVES, written_positionally

        spec = PRIMITIVES[e.name]
        parts = []
        for i, arg in enumerate(spec.args):
            if arg.name in e.args:
                text = expr_text(e.args[arg.name])
                parts.append(text if written_positionally(spec, i) else f"{arg.name}: {text}")
        return f"{e.name}({', '.join(parts)})"
    if isinstance(e, m.Unary):
        inner = expr_text(e.operand, 8)
        return f"not {inner}" if e.op == "not" else f"-{inner}"
    if isinstance(e, m.Binary):
        p = _PRECEDENCE[e.op]
        text = f"{expr_text(e.left, p)} {e.op} {expr_text(e.right, p + 1)}"
        return f"({text})" if p < parent else text
    if isinstance(e, m.Cond):
        text = f"if {expr_text(e.condition)} then {expr_text(e.then)} else {expr_text(e.otherwise)}"
        return f"({text})" if parent else text
    if isinstance(e, m.Let):
        text = f"let {e.name} = {expr_text(e.value)} in {expr_text(e.body)}"
        return f"({text})" if parent else text
    if isinstance(e, m.Measure):
        if not e.args:
            return e.name
        from fsmlang.catalogue import METRICS, written_positionally

        spec = METRICS[e.name]
        parts = [expr_text(e.args[a.name]) if written_positionally(spec, i) else f"{a.name}: {expr_text(e.args[a.name])}"
                 for i, a in enumerate(spec.args) if a.name in e.args]
        return f"{e.name}({', '.join(parts)})"
    if isinstance(e, m.Aggregate):
        return f"{e.how}({expr_text(e.of)})"
    raise TypeError(type(e))


def action_text(a: m.Action) -> str:
    """One action as it reads in source (an `if` on one line)."""
    if isinstance(a, m.Assign):
        return f"{a.target} {a.op} {expr_text(a.value)}"
    if isinstance(a, m.Bind):
        return f"let {a.name} = {expr_text(a.value)}"
    if isinstance(a, m.Act):
        if not a.args:
            return a.name
        (key, value), = a.args.items()
        return f"{a.name}({expr_text(value) if key == 'kind' else f'{key}: {expr_text(value)}'})"
    if isinstance(a, m.If):
        text = f"if {expr_text(a.condition)} {{ {'; '.join(action_text(x) for x in a.then)} }}"
        if a.otherwise:
            text += f" else {{ {'; '.join(action_text(x) for x in a.otherwise)} }}"
        return text
    raise TypeError(type(a))


def led_colours(e: m.Expr) -> list[str]:
    """Every colour an LED expression can show, in order of appearance."""
    if isinstance(e, m.Const):
        return list(e.targets)
    if isinstance(e, m.Cond):
        return list(dict.fromkeys(led_colours(e.then) + led_colours(e.otherwise)))
    return []
