"""Typing of expressions: every expression of a behaviour resolved, given its type and unit,
and folded when constant; calls of the catalogue checked against their signatures.

:class:`Expressions` is the half of the builder that types expressions; it reads the names the
builder has declared (``params``, ``vars``, ``fields``, ``enum_members``) and reports through
its ``error``.
"""

from __future__ import annotations

import difflib
import hashlib
import math
from dataclasses import dataclass

from fsmlang import catalogue, palette
from fsmlang import model as m
from fsmlang import syntax as s
from fsmlang import types as t


def _suggest(name: str, candidates) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.7)
    return f"did you mean `{close[0]}`?" if close else ""


@dataclass
class _Typed:
    expr: m.Expr
    type: t.Type
    const: float | bool | None = None  # folded value when constant over params


_ERR = _Typed(m.Const(type="error"), t.ERROR)


def _const(type_: t.Type, value) -> _Typed:
    return _Typed(m.Const(type=type_.name, value=value), type_, value)


class Expressions:
    """Expression typing, mixed into :class:`fsmlang.builder.Builder`."""

    def expr(self, e, const: bool = False, message: bool = False) -> _Typed:
        """Type ``e``. ``const``: only literals and parameters may appear (declarations).
        ``message``: inside a message predicate, field names mean the sender's values."""
        method = getattr(self, "_" + type(e).__name__.lower())
        return method(e, const, message)

    def colour_expr(self, e, message: bool = False) -> _Typed:
        """Type an LED colour or a camera target: a name that is not defined is an unknown colour."""
        saved, self.colour_context = self.colour_context, True
        try:
            return self.expr(e, message=message)
        finally:
            self.colour_context = saved

    def _number(self, e: s.Number, const, message):
        if e.unit:
            type_, factor = t.UNITS[e.unit]
            return _const(type_, round(e.value * factor, 12))
        return _const(t.NUMBER, e.value)

    def _boolean(self, e: s.Boolean, const, message):
        return _const(t.BOOL, e.value)

    def _name(self, e: s.Name, const, message):
        name = e.dotted
        if len(e.parts) == 2 and e.parts[1] in self.fields and e.parts[0] == self.message_name:  # Data.field
            name = e.parts[1]
        if name in self.params:
            self.usage.param_reads.add(name)
            type_, value = self.params[name]
            return _Typed(m.Ref(type=type_.name, scope="param", name=name), type_, value)
        if name in palette.COLOUR_INDEX:
            return _Typed(m.Const(type="colour", targets=(name,)), t.COLOUR)
        if name in palette.LANDMARKS:
            return _Typed(m.Const(type="target", targets=(name,)), t.TARGET)
        if name in self.enum_members:
            return _const(t.NUMBER, float(self.enum_members[name]))
        if const:
            if name in self.vars or name in self.fields or name in catalogue.PRIMITIVES \
                    or self.kinds.get(name) in ("variable", "message field"):
                self.error("E408", f"`{name}` changes at run time; here only constants may appear", e.span,
                           "use parameters and literals")
                return _ERR
        if name in self.vars:
            self.usage.var_reads.add(name)
            return _Typed(m.Ref(type=self.vars[name].name, scope="var", name=name), self.vars[name])
        if name in self.fields:
            f = self.fields[name]
            type_ = t.TYPE_NAMES.get(f.type) or t.NUMBER
            if message:
                self.usage.field_reads.add(name)
                return _Typed(m.Ref(type=type_.name, scope="received", name=name), type_)
            return _Typed(m.Ref(type=type_.name, scope="field", name=name), type_)
        prim = catalogue.PRIMITIVES.get(name)
        if prim is not None:
            return self._call(s.Call(e, (), e.span), const, message)
        if name in self.claimed:  # declared but unusable (e.g. a parameter with an error)
            if self.kinds.get(name) == "parameter" and name not in self.broken:
                self.usage.param_reads.add(name)
                self.error("E204", f"parameter `{name}` is used before its declaration "
                                   f"(line {self.claimed[name].line})", e.span,
                           f"parameters are read in order: move `param {name}` above this line")
            return _ERR
        known = list(self.params) + list(self.vars) + list(self.fields) + list(palette.TARGET_INDEX) \
            + list(catalogue.PRIMITIVES)
        suggestion = _suggest(name, known)
        colour = _suggest(name, palette.TARGET_INDEX)
        if self.colour_context and (colour or not suggestion):
            self.error("E205", f"no colour named `{name}`", e.span,
                       colour or f"colours: {', '.join(palette.COLOURS)}; the camera also sees "
                                 f"{' and '.join(palette.LANDMARKS)}")
            return _ERR
        self.error("E204", f"`{name}` is not defined", e.span,
                   suggestion or "declare it with `param` or `var`, or check the spelling")
        return _ERR

    def _call(self, e: s.Call, const, message):
        name = e.callee.dotted
        prim = catalogue.PRIMITIVES.get(name)
        if prim is None:
            self.error("E206", f"no primitive named `{name}`", e.callee.span,
                       _suggest(name, catalogue.PRIMITIVES) or "see the catalogue in the README")
            return _ERR
        if const:
            self.error("E408", f"`{name}` is measured at run time; here only constants may appear", e.span,
                       "use parameters and literals; measure it in an action: on entry { NAME = ... }")
            return _ERR
        bound: dict[str, s.Argument] = {}
        positional = [a for a in e.args if a.keyword is None]
        if len(positional) > len(prim.args):
            self.error("E402", f"`{name}` takes {_arity_text(prim)}, given {len(e.args)}", e.span,
                       f"signature: {signature(prim)}")
            return _ERR
        for arg, spec in zip(positional, prim.args):
            bound[spec.name] = arg
        names = {a.name for a in prim.args}
        for arg in e.args:
            if arg.keyword is None:
                continue
            if arg.keyword not in names:
                self.error("E207", f"`{name}` has no argument `{arg.keyword}`", arg.span,
                           f"signature: {signature(prim)}")
                return _ERR
            if arg.keyword in bound:
                self.error("E207", f"argument `{arg.keyword}` is given twice", arg.span)
                return _ERR
            bound[arg.keyword] = arg
        missing = [a.name for a in prim.args if not a.optional and a.name not in bound]
        if missing:
            self.error("E402", f"`{name}` needs {_arity_text(prim)}; missing `{'`, `'.join(missing)}`", e.span,
                       f"signature: {signature(prim)}")
            return _ERR
        args: dict[str, m.Expr] = {}
        quantity_dim: t.Type | None = None
        field_type: t.Type | None = None
        failed = False
        for spec in prim.args:
            if spec.name not in bound:
                continue
            arg = bound[spec.name]
            if spec.type == "pred":
                typed = self.expr(arg.value, message=True)
                if typed.type.kind not in ("bool", "error"):
                    self.error("E403", f"`{spec.name}` of `{name}` must be a condition on the received "
                                       f"message, not {typed.type}", arg.value.span,
                               "e.g. received.any(request and robot_id != id)")
                    failed = True
            elif spec.type == "field":
                target = arg.value
                fname = target.parts[-1] if isinstance(target, s.Name) else None
                if fname not in self.fields:
                    self.error("E410", f"`{spec.name}` of `{name}` must name a message field", arg.value.span,
                               f"fields: {', '.join(self.fields) or 'none declared'}")
                    failed = True
                    continue
                typed = self.expr(s.Name((fname,), target.span), message=True)
                field_type = typed.type
            else:
                typed = (self.colour_expr(arg.value, message=message) if spec.type == "target"
                         else self.expr(arg.value, message=message))
                if spec.type == "quantity":
                    if typed.type.kind not in ("quantity", "error"):
                        self.error("E403", f"`{spec.name}` of `{name}` must be a quantity, not {typed.type}",
                                   arg.value.span)
                        failed = True
                    elif typed.type.kind == "quantity":
                        if quantity_dim is None:
                            quantity_dim = typed.type
                        elif quantity_dim != typed.type:
                            self.error("E403", f"`{name}` mixes {quantity_dim} and {typed.type}", arg.value.span,
                                       "both arguments need the same unit dimension")
                            failed = True
                else:
                    expected = catalogue.type_of(spec.type)
                    if not expected.accepts(typed.type):
                        self.error("E403", f"`{spec.name}` of `{name}` must be {expected}, not {typed.type}",
                                   arg.value.span, f"signature: {signature(prim)}")
                        failed = True
            args[spec.name] = typed.expr
        if failed:
            return _ERR
        if prim.result == "quantity":
            result = quantity_dim or t.NUMBER
        elif prim.result == "field":
            result = field_type or t.NUMBER
        else:
            result = catalogue.type_of(prim.result)
        site = self._site(site_text(m.Call(type=result.name, name=name, args=args))) if prim.per_site else 0
        return _Typed(m.Call(type=result.name, name=name, args=args, site=site), result)

    def _site(self, text: str) -> int:
        """The key of a call site of a primitive that draws random numbers or keeps state per
        site (31 bits): a hash of the state or transition it is written in, the call as written,
        and how many identical calls come before it there. Randomness streams
        and per-call state key on it, so an edit elsewhere leaves every other call's draws as
        they were, and two controllers that share states draw the same numbers in them (paired
        seeds compare them on the same swarms until they act differently)."""
        k = self.site_counts.get((self.owner, text), 0)
        self.site_counts[(self.owner, text)] = k + 1
        salt = 0
        while True:
            digest = hashlib.blake2b(f"{self.owner}|{text}|{k}|{salt}".encode(), digest_size=4).digest()
            key = int.from_bytes(digest, "big") >> 1
            if key not in self.site_keys:
                self.site_keys.add(key)
                return key
            salt += 1

    def _unary(self, e: s.Unary, const, message):
        operand = self.expr(e.operand, const, message)
        ty = operand.type
        if ty.kind == "error":
            return _ERR
        if e.op == "not":
            if ty.kind != "bool":
                self.error("E400", f"`not` needs a boolean, not {ty}", e.span)
                return _ERR
            value = (not operand.const) if operand.const is not None else None
        else:
            if ty.kind not in ("quantity", "vector"):
                self.error("E400", f"cannot negate {ty}", e.span)
                return _ERR
            value = -operand.const if operand.const is not None else None
        if value is not None and isinstance(operand.expr, m.Const):
            return _Typed(m.Const(type=ty.name, value=value), ty, value)
        # Over a parameter the value is known (for declarations) but the expression stays, so
        # that `--set` overrides reach it.
        return _Typed(m.Unary(type=ty.name, op=e.op, operand=operand.expr), ty, value)

    def _binary(self, e: s.Binary, const, message):
        left = self.expr(e.left, const, message)
        right = self.expr(e.right, const, message)
        a, b, op = left.type, right.type, e.op
        if a.kind == "error" or b.kind == "error":
            return _ERR
        result = self._binary_type(op, a, b, e)
        if result is None:
            return _ERR
        if op == "|" and isinstance(left.expr, m.Const) and isinstance(right.expr, m.Const):
            targets = tuple(dict.fromkeys(left.expr.targets + right.expr.targets))
            return _Typed(m.Const(type="target", targets=targets), t.TARGET)
        value = _fold(op, left.const, right.const)
        if value is not None and isinstance(left.expr, m.Const) and isinstance(right.expr, m.Const):
            return _Typed(m.Const(type=result.name, value=value), result, value)
        return _Typed(m.Binary(type=result.name, op=op, left=left.expr, right=right.expr), result, value)

    def _binary_type(self, op, a: t.Type, b: t.Type, e) -> t.Type | None:
        q = a.kind == "quantity" and b.kind == "quantity"
        if op in ("and", "or"):
            if a.kind == b.kind == "bool":
                return t.BOOL
            self.error("E400", f"`{op}` needs booleans, not {a} and {b}", e.span)
        elif op == "|":
            if a.kind in ("colour", "target") and b.kind in ("colour", "target"):
                return t.TARGET
            self.error("E400", f"`|` joins camera targets (colours, goal, nest), not {a} and {b}", e.span)
        elif op in ("+", "-"):
            if (q and a == b) or (a.kind == b.kind == "vector"):
                return a
            self.error("E400", f"cannot {'add' if op == '+' else 'subtract'} {b} {'to' if op == '+' else 'from'} {a}",
                       e.span, _unit_hint(a, b) or ("motions add to motions; weight them by plain numbers: "
                                                    "diffuse + 0.5 * toward_light"
                                                    if "vector" in (a.kind, b.kind) else ""))
        elif op == "*":
            if q:
                return a.times(b)
            if {a.kind, b.kind} == {"vector", "quantity"} and (a == t.NUMBER or b == t.NUMBER):
                return t.VECTOR
            self.error("E400", f"cannot multiply {a} by {b}", e.span,
                       "motions are weighted by plain numbers: 0.5 * diffuse")
        elif op == "/":
            if q:
                return a.over(b)
            if a.kind == "vector" and b == t.NUMBER:
                return t.VECTOR
            self.error("E400", f"cannot divide {a} by {b}", e.span)
        else:  # comparisons
            if q and a == b:
                return t.BOOL
            if op in ("==", "!=") and a.kind == b.kind and a.kind in ("bool", "colour"):
                return t.BOOL
            self.error("E401", f"cannot compare {a} with {b}", e.span, _unit_hint(a, b))
        return None

    def _conditional(self, e: s.Conditional, const, message):
        cond = self.expr(e.condition, const, message)
        then = self.expr(e.then, const, message)
        other = self.expr(e.otherwise, const, message)
        if cond.type.kind not in ("bool", "error"):
            self.error("E409", f"the condition is {cond.type}, not a boolean", e.condition.span,
                       "compare it, e.g. `if visits > 0 then ...`")
            return _ERR
        if t.ERROR in (cond.type, then.type, other.type):
            return _ERR
        if then.type.accepts(other.type):
            result = then.type
        elif other.type.accepts(then.type):
            result = other.type
        else:
            self.error("E400", f"the two branches differ: {then.type} and {other.type}", e.span,
                       "both branches need the same type")
            return _ERR
        if cond.const is not None and isinstance(cond.expr, m.Const):
            return then if cond.const else other
        value = None if cond.const is None else then.const if cond.const else other.const
        return _Typed(m.Cond(type=result.name, condition=cond.expr, then=then.expr, otherwise=other.expr),
                      result, value)


def _fold(op, a, b):
    if a is None or b is None or isinstance(a, bool) != isinstance(b, bool):
        return None
    try:
        return {
            "+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
            "/": lambda: a / b if b != 0 else math.copysign(math.inf, a) if a else math.nan,
            "==": lambda: a == b, "!=": lambda: a != b, "<": lambda: a < b, "<=": lambda: a <= b,
            ">": lambda: a > b, ">=": lambda: a >= b, "and": lambda: a and b, "or": lambda: a or b,
        }[op]()
    except (KeyError, OverflowError):
        return None


_UNIT_EXAMPLES = {"length": "30cm", "duration": "5s", "speed": "10cm/s", "angle": "90deg",
                  "angular_speed": "45deg/s"}


def _unit_hint(a: t.Type, b: t.Type) -> str:
    if a.is_quantity and b.is_quantity:
        for plain, other in ((a, b), (b, a)):
            if plain == t.NUMBER and other.name in _UNIT_EXAMPLES:
                return (f"a plain number and a {other}: give the number a unit, e.g. {_UNIT_EXAMPLES[other.name]} "
                        f"(parameters too: param NAME = {_UNIT_EXAMPLES[other.name]})")
        return f"{a} and {b} have different units; convert one (e.g. 30cm, 90deg, 5s)"
    return ""


def _arity_text(prim: catalogue.Primitive) -> str:
    lo, hi = prim.arity
    if lo == hi:
        return f"{lo} argument{'s' * (lo != 1)}"
    return f"{lo} to {hi} arguments"


def signature(prim: catalogue.Primitive) -> str:
    args = ", ".join(f"{a.name}: {a.type}{'?' if a.optional else ''}" for a in prim.args)
    return f"{prim.name}({args}) -> {prim.result}"


# The text a call site's key is hashed from (format "site/1"). Every random draw of a run
# depends on it, so it is fixed here, apart from the printer (whose output is for people and may
# change): numbers as 6 significant digits in their display unit, calls with their optional
# arguments named, infix operators parenthesised by precedence.
_SITE_PRECEDENCE = {"or": 1, "and": 2, "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4, "|": 5,
                    "+": 6, "-": 6, "*": 7, "/": 7}


def site_text(e: m.Expr, parent: int = 0) -> str:
    """The canonical text of an expression for call-site keys (see above)."""
    if isinstance(e, m.Const):
        if e.targets:
            return " | ".join(e.targets)
        if isinstance(e.value, bool):
            return "true" if e.value else "false"
        return "?" if e.value is None else t.format_quantity(e.value, t.type_named(e.type))
    if isinstance(e, m.Ref):
        return e.name
    if isinstance(e, m.Call):
        if not e.args:
            return e.name
        written = [(a, e.args[a.name]) for a in catalogue.PRIMITIVES[e.name].args if a.name in e.args]
        inner = ", ".join(f"{a.name}: {site_text(v)}" if a.optional else site_text(v) for a, v in written)
        return f"{e.name}({inner})"
    if isinstance(e, m.Unary):
        return ("not " if e.op == "not" else "-") + site_text(e.operand, 8)
    if isinstance(e, m.Binary):
        p = _SITE_PRECEDENCE[e.op]
        text = f"{site_text(e.left, p)} {e.op} {site_text(e.right, p + 1)}"
        return f"({text})" if p < parent else text
    if isinstance(e, m.Cond):
        text = f"if {site_text(e.condition)} then {site_text(e.then)} else {site_text(e.otherwise)}"
        return f"({text})" if parent else text
    raise TypeError(type(e))
