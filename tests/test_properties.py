"""Property tests: whatever the text, `load(path, text)` returns diagnostics and never raises.

Three sources of text: arbitrary Unicode, soups of the language's own tokens, and mutations of
the shipped behaviours (lines and characters deleted, duplicated, swapped, inserted). Every
diagnostic must point inside its file, have a known code and a message; a file without errors
must give a graph whose JSON dump round-trips.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import assume as hypothesis_assume
from hypothesis import strategies as st

from fsmlang import catalogue, palette
from fsmlang.builder import load
from fsmlang.diagnostics import CODES, render_json, render_sarif, render_text
from fsmlang.model import StateGraph

ROOT = Path(__file__).resolve().parent.parent
BEHAVIORS = ROOT / "behaviors"
PATH = str(BEHAVIORS / "property.fsm")  # includes resolve against behaviors/ (there is no such file)

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow],
                    derandomize=True)


def _flattened(name: str) -> str:
    """A controller with its includes pasted in (minus their headers), so mutations reach all of it."""
    text = (BEHAVIORS / name).read_text()

    def paste(match: re.Match) -> str:
        body = (BEHAVIORS / match.group(1)).read_text()
        return "\n".join(line for line in body.splitlines() if not line.startswith("fragment "))

    return re.sub(r'^include "([^"]+)"$', paste, text, flags=re.M)


SHIPPED = [_flattened(p.name) for p in sorted(BEHAVIORS.glob("*.fsm"))]


def check_invariants(text: str, path: str = PATH):
    compiled = load(path, text)
    for d in compiled.diagnostics:
        assert d.code in CODES, d
        assert isinstance(d.message, str) and d.message.strip(), d
        assert d.span.path in compiled.sources, d
        lines = compiled.sources[d.span.path].split("\n")  # the parser counts lines at "\n" only
        assert 1 <= d.span.line <= len(lines), (d, len(lines))
        assert 1 <= d.span.column <= len(lines[d.span.line - 1]) + 1, (d, lines[d.span.line - 1])
        assert d.span.end_line >= d.span.line
    # the renderers cope with whatever came out
    render_text(compiled.diagnostics, compiled.sources)
    render_json(compiled.diagnostics)
    render_sarif(compiled.diagnostics, "test")
    if compiled.ok:
        dumped = compiled.graph.model_dump_json()
        again = StateGraph.model_validate_json(dumped)
        assert again.model_dump_json() == dumped
    return compiled


def test_shipped_behaviours_flattened_are_clean():
    for text in SHIPPED:
        compiled = check_invariants(text)
        assert compiled.ok and not compiled.diagnostics, [d.message for d in compiled.diagnostics]


# ---- arbitrary text ---------------------------------------------------------------------------


@SETTINGS
@given(st.text(max_size=400))
def test_random_text(text):
    check_invariants(text)


@SETTINGS
@given(st.text(alphabet=st.sampled_from(list("{}()[]:;,.@|=<>!+-*/#\"\\ \t\n\r0123456789abcdefxyz_")),
               max_size=300))
def test_random_punctuation(text):
    check_invariants(text)


@SETTINGS
@given(st.text(max_size=200))
def test_random_text_after_a_valid_header(text):
    check_invariants('behavior random "after a header"\n' + text)


# ---- token soups ------------------------------------------------------------------------------

KEYWORDS = ["behavior", "fragment", "include", "param", "var", "message", "state", "transition", "initial",
            "terminal", "path", "idle", "led", "move", "on", "entry", "exit", "tick", "when", "then", "if",
            "else", "and", "or", "not", "true", "false", "u8", "u16", "flag", "enum", "in"]
OPERATORS = ["{", "}", "(", ")", "[", "]", ":", ",", ".", "@", "->", "|", "=", "+=", "-=", "==", "!=", "<",
             "<=", ">", ">=", "+", "-", "*", "/", ";", "\n"]
NAMES = (["A", "B", "Exploring", "x", "n", "gap", "Data", "received", "camera", "field", "goal", "nest"]
         + list(palette.COLOURS)[:6] + sorted(catalogue.PRIMITIVES)[:12])
NUMBERS = ["0", "1", "2.5", ".5", "1e3", "70cm", "10cm/s", "90deg", "5ticks", "1tick", "3s", "250ms", "50%",
           "1e999", "0.0001mm", "65535", "256"]
STRINGS = ['"doc"', '""', '"a \\" quote"']
TOKENS = KEYWORDS + OPERATORS + NAMES + NUMBERS + STRINGS


@SETTINGS
@given(st.lists(st.sampled_from(TOKENS), max_size=80), st.sampled_from([" ", "\n", "  ", ""]))
def test_token_soup(tokens, sep):
    check_invariants(sep.join(tokens))


# Soups that start like a real controller get much further into the builder.
PRELUDE = ('behavior soup\nparam gap = 70cm\nvar n = 0\nmessage Data[4] { f: flag @ 0; v: u16 in ticks @ 1 }\n'
           "state A initial {\n  led red\n}\nstate B {\n  led blue\n}\n")


@SETTINGS
@given(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=60))
def test_token_soup_after_a_prelude(tokens):
    check_invariants(PRELUDE + " ".join(tokens))


EXPR_ATOMS = ["n", "gap", "time_in_state", "on_nest", "red", "goal | red", "diffuse", "2", "70cm", "1s",
              "true", "f", "v", "camera.sees(red)", "received.any(f)", "received.value(v)", "id", "light"]
EXPR_OPS = ["+", "-", "*", "/", "and", "or", "==", "<", ">=", "|"]


@st.composite
def expressions(draw, depth=0):
    if depth > 4 or draw(st.booleans()):
        return draw(st.sampled_from(EXPR_ATOMS))
    kind = draw(st.sampled_from(["binary", "not", "neg", "paren", "cond", "call"]))
    inner = draw(expressions(depth + 1))
    # compound forms are parenthesised, so that every program parses and only typing can fail
    if kind == "binary":
        return f"({inner} {draw(st.sampled_from(EXPR_OPS))} {draw(expressions(depth + 1))})"
    if kind == "not":
        return f"(not {inner})"
    if kind == "neg":
        return f"-({inner})"
    if kind == "paren":
        return f"({inner})"
    if kind == "cond":
        return f"(if {inner} then {draw(expressions(depth + 1))} else {draw(expressions(depth + 1))})"
    name = draw(st.sampled_from(sorted(catalogue.PRIMITIVES)))
    return f"{name}({inner})"


@pytest.mark.slow
@SETTINGS
@given(expressions(), expressions(), expressions(), expressions())
def test_well_formed_programs_with_random_expressions(guard, led, motion, value):
    """Syntactically valid controllers whose expressions are random: only type diagnostics."""
    text = PRELUDE + (f"state C {{\n  led {led}\n  move {motion}\n  on tick {{ n = {value}; f = {guard} }}\n}}\n"
                      f"transition go: A -> B when {guard}\ntransition back: B, C -> A when {guard}\n"
                      "transition c: A -> C when received.any(f)\n")
    compiled = check_invariants(text)
    assert not [d for d in compiled.diagnostics if d.code.startswith("E1")], render_text(
        compiled.diagnostics, compiled.sources)


# ---- mutations of the shipped behaviours ------------------------------------------------------


@st.composite
def mutated(draw):
    text = draw(st.sampled_from(SHIPPED))
    for _ in range(draw(st.integers(1, 4))):
        lines = text.split("\n")
        op = draw(st.sampled_from(["del_line", "dup_line", "swap_lines", "del_char", "dup_char", "swap_chars",
                                   "insert_token", "replace_token"]))
        if op.endswith("line") or op.endswith("lines"):
            i = draw(st.integers(0, len(lines) - 1))
            if op == "del_line":
                del lines[i]
            elif op == "dup_line":
                lines.insert(i, lines[i])
            else:
                j = draw(st.integers(0, len(lines) - 1))
                lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
        elif not text:
            continue
        elif op in ("del_char", "dup_char", "swap_chars"):
            i = draw(st.integers(0, len(text) - 1))
            if op == "del_char":
                text = text[:i] + text[i + 1:]
            elif op == "dup_char":
                text = text[:i] + text[i] + text[i:]
            else:
                j = draw(st.integers(0, len(text) - 1))
                a, b = sorted((i, j))
                if a != b:
                    text = text[:a] + text[b] + text[a + 1:b] + text[a] + text[b + 1:]
        else:
            i = draw(st.integers(0, len(text)))
            token = draw(st.sampled_from(TOKENS))
            if op == "insert_token":
                text = text[:i] + " " + token + " " + text[i:]
            else:
                words = list(re.finditer(r"[A-Za-z_][A-Za-z_0-9]*|[0-9.]+[a-z%/]*", text))
                if words:
                    w = words[draw(st.integers(0, len(words) - 1))]
                    text = text[:w.start()] + token + text[w.end():]
    return text


@pytest.mark.slow
@SETTINGS
@given(mutated())
def test_mutated_behaviours(text):
    check_invariants(text)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.sampled_from(SHIPPED), st.data())
def test_every_deleted_line_is_survivable(text, data):
    """Deleting one line of a clean controller either keeps it clean or explains why."""
    lines = text.split("\n")
    i = data.draw(st.integers(0, len(lines) - 1))
    compiled = check_invariants("\n".join(lines[:i] + lines[i + 1:]))
    if compiled.graph is None:
        assert compiled.diagnostics


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(["", "cm", "s", "deg", "ticks", "%"]))
def test_any_number_literal(value, unit):
    literal = repr(abs(value)) if math.isfinite(value) else "1e999"
    if "e" in literal and "e-" not in literal and "e+" not in literal:
        literal = literal.replace("e", "e+")
    check_invariants(f"behavior n\nparam p = {literal}{unit}\nstate A initial {{\n  led red\n}}\n"
                     f"transition go: A -> A when p == p\n")


# ---- controllers generated from the grammar and the catalogue, simulated ---------------------
#
# A generator that writes whole controllers, type-directed: every expression is drawn for the
# type it must have, from literals, declared names, operators, `if`, `let`, definitions and the
# catalogue's primitives (their signatures say what each argument needs and what they give).
# Most of them check clean; every one that does must run 50 ticks without an internal error.

QUANTITIES = {"number": ["0", "1", "2.5", "0.1", "id", "swarm_size", "pn"],
              "length": ["30cm", "1m", "0m", "pl"], "duration": ["2s", "1tick", "0s", "pt"],
              "angle": ["45deg", "-90deg", "pa"], "speed": ["5cm/s", "ps"]}
VARS = {"number": "vn", "length": "vl", "duration": "vt", "angle": "va", "bool": "vb", "target": "vg"}
FIELDS = {"number": "fn", "length": "fl", "duration": "ft", "angle": "fa", "bool": "fb"}
GEN_PRELUDE = """behavior generated "a controller drawn by the property test"
param pn = 0.5
param pl = 40cm
param pt = 3s
param pa = 30deg
param ps = 8cm/s
message Data[10] {
  fn: u8 @ 0
  fl: u16 in cm @ 1
  ft: u16 in ticks @ 3
  fa: u16 in deg @ 5
  fb: flag @ 7 bit 0
  fe: enum(low, high) @ 8
}
"""
_QUERY_RESULTS = {"duration", "number", "length", "angle", "bool"}


def _primitives_for(type_: str, message: bool):
    """Catalogue primitives that can give a value of ``type_`` (and the type their quantity
    arguments take)."""
    out = []
    for prim in catalogue.PRIMITIVES.values():
        if prim.kind == "sender" and not message:
            continue
        if prim.kind == "motion" or prim.result == "vector":
            if type_ == "vector":
                out.append((prim, "number"))
            continue
        if prim.result == type_:
            out.append((prim, "number"))
        elif prim.result in ("quantity", "per_message") and type_ in QUANTITIES:
            out.append((prim, type_))
    return out


@st.composite
def typed(draw, type_: str, depth: int = 0, message: bool = False, variables: bool = True):
    """An expression of ``type_`` (number, length, duration, angle, speed, bool, target, vector);
    ``variables`` False: no variable in it (an initial value)."""
    leaf = depth >= 3 or draw(st.integers(0, 2)) == 0
    if type_ == "target":
        return " | ".join(draw(st.lists(st.sampled_from(["red", "blue", "green", "goal", "nest"]),
                                        min_size=1, max_size=3)))
    if type_ == "colour":
        if leaf:
            return draw(st.sampled_from(["red", "blue", "green", "yellow", "black"]))
        return f"(if {draw(typed('bool', depth + 1, message, variables))} then red else blue)"
    if leaf:
        if type_ == "bool":
            return draw(st.sampled_from(["true", "false", "fb", "on_nest"] + ["vb"] * variables))
        if type_ == "vector":
            return draw(st.sampled_from(["diffuse", "forward", "hold", "toward_light", "away_from_light"]))
        pool = list(QUANTITIES[type_])
        if type_ in VARS and variables:
            pool.append(VARS[type_])
        if type_ in FIELDS:
            pool.append(FIELDS[type_])
        if message and type_ == "length":
            pool.append("sender.range")
        if message and type_ == "angle":
            pool.append("sender.bearing")
        return draw(st.sampled_from(pool))
    kind = draw(st.sampled_from(["call", "call", "op", "if", "let"]))
    if kind == "if":
        return (f"(if {draw(typed('bool', depth + 1, message, variables))} then {draw(typed(type_, depth + 1, message, variables))}"
                f" else {draw(typed(type_, depth + 1, message, variables))})")
    if kind == "let":
        return f"(let w{depth} = {draw(typed(type_, depth + 1, message, variables))} in w{depth})"
    if kind == "op":
        if type_ == "bool":
            q = draw(st.sampled_from(sorted(QUANTITIES)))
            op = draw(st.sampled_from(["<", "<=", ">", ">=", "==", "!="]))
            if draw(st.booleans()):
                return f"({draw(typed(q, depth + 1, message, variables))} {op} {draw(typed(q, depth + 1, message, variables))})"
            join = draw(st.sampled_from(["and", "or"]))
            return f"(not {draw(typed('bool', depth + 1, message, variables))} {join} {draw(typed('bool', depth + 1, message, variables))})"
        if type_ == "vector":
            return (f"({draw(typed('vector', depth + 1, False, variables))} + "
                    f"{draw(typed('number', depth + 1, False, variables))} * {draw(typed('vector', depth + 1, False, variables))})")
        op = draw(st.sampled_from(["+", "-", "%", "*", "/"]))
        if op in "*/":
            return f"({draw(typed(type_, depth + 1, message, variables))} {op} {draw(typed('number', depth + 1, message, variables))})"
        return f"({draw(typed(type_, depth + 1, message, variables))} {op} {draw(typed(type_, depth + 1, message, variables))})"
    choices = _primitives_for(type_, message)
    if not choices:
        return draw(typed(type_, 3, message, variables))
    prim, quantity = draw(st.sampled_from(choices))
    args = []
    for i, arg in enumerate(prim.args):
        if arg.optional and draw(st.booleans()):
            continue
        if arg.type == "pred":
            value = draw(typed("bool", depth + 1, True, variables))
        elif arg.type == "per_message":
            value = draw(typed(quantity if quantity in QUANTITIES else "number", depth + 1, True, variables))
        elif arg.type == "like_of":  # the robot's own value, of the type of `of`
            value = draw(typed(quantity if quantity in QUANTITIES else "number", depth + 1, False, variables))
        elif arg.type == "quantity":
            value = draw(typed(quantity, depth + 1, False, variables))
        elif arg.type == "motion":
            value = draw(typed("vector", depth + 1, False, variables))
        elif arg.type == "item":  # an item kind: the generated runs use an arena that has it
            value = "food"
        else:
            value = draw(typed(arg.type if arg.type in QUANTITIES or arg.type in ("bool", "target") else "number",
                               depth + 1, False, variables))
        args.append(value if catalogue.written_positionally(prim, i) and len(args) == i
                    else f"{arg.name}: {value}")
    if prim.name in ("sqrt", "pow", "atan2") and quantity != "number":
        return draw(typed(type_, 3, message, variables))
    return f"{prim.name}({', '.join(args)})" if args or prim.arity[0] else prim.name


@st.composite
def actions(draw, depth: int = 0):
    out = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["assign", "assign", "field", "if", "let", "do", "world"]))
        if kind == "do" and depth:
            kind = "assign"  # `nudge` itself is drawn at depth 1: it must not run itself
        if kind == "if" and depth < 2:
            out.append(f"if {draw(typed('bool', 1))} {{ {'; '.join(draw(actions(depth + 1)))} }}"
                       f" else {{ {'; '.join(draw(actions(depth + 1)))} }}")
        elif kind == "field":  # within the field's range, mostly (a constant that does not fit is E502)
            type_ = draw(st.sampled_from(sorted(FIELDS)))
            value = draw(typed(type_, 1))
            value = {"number": f"round(abs({value}))", "angle": f"({value}) % 360deg",
                     "bool": value}.get(type_, f"abs({value})")
            out.append(f"{FIELDS[type_]} = {value}")
        elif kind == "let":
            out.append(f"let k{depth}_{len(out)} = {draw(typed('number', 1))}")
        elif kind == "do":
            out.append("do nudge")
        elif kind == "world":
            out.append(draw(st.sampled_from(["pick_up", "pick_up(food)", "drop", "drop(in: nest)",
                                             "drop(in: anywhere)"])))
        else:
            type_ = draw(st.sampled_from(sorted(VARS)))
            op = draw(st.sampled_from(["=", "+="])) if type_ in QUANTITIES else "="
            out.append(f"{VARS[type_]} {op} {draw(typed(type_, 1))}")
    return out


@st.composite
def controllers(draw):
    lines = [GEN_PRELUDE]
    for type_, name in VARS.items():
        default = {"bool": "false", "target": "red"}.get(type_) or QUANTITIES[type_][1]
        initial = draw(typed(type_, 2, variables=False)) if type_ != "target" and draw(st.booleans()) else default
        lines.append(f"var {name}: {type_} = {initial}")
    lines.append(f"let crowd = {draw(typed('number', 1))}")
    lines.append(f"action nudge {{ vn = vn + crowd; {'; '.join(draw(actions(1)))} }}")
    if draw(st.booleans()):
        lines.append(f"every tick {{ {'; '.join(draw(actions()))} }}")
    metric = draw(st.sampled_from(["largest_cluster(within: pl)", "delivered(food)", "energy", "order",
                                   f"mean({draw(typed('number', 1))})", f"count({draw(typed('bool', 1))})",
                                   f"min_nn_distance / 1m + max({draw(typed('number', 1))})"]))
    lines.append(f"metric gm = {metric}")
    lines.append("record vn, fb")
    lines.append(draw(st.sampled_from(["", "stop never", f"stop when {draw(typed('bool', 1))}",
                                       f"stop when gm > 2 or {draw(typed('bool', 1))}"])))
    states = ["A", "B", "C"][: draw(st.integers(1, 3))]
    for i, name in enumerate(states):
        motion = draw(typed("vector"))
        if draw(st.booleans()):
            motion = f"({motion}) * {draw(st.sampled_from(['ps', '5cm/s']))}"
        hooks = " ".join(f"on {h} {{ {'; '.join(draw(actions()))} }}" for h in ("entry", "tick", "exit")
                         if draw(st.booleans()))
        lines.append(f"state {name}{' initial' if i == 0 else ''} {{ led {draw(typed('colour'))}"
                     f"  move {motion}  {hooks} }}")
    for i, name in enumerate(states):
        target = draw(st.sampled_from(states))
        lines.append(f"transition t{i}: {name} -> {target} when {draw(typed('bool'))}"
                     f" then {{ {'; '.join(draw(actions()))} }}")
        lines.append(f"transition r{i}: {name} -> {states[0]} when time_in_state > 2s")
    # every name is used, so that only errors, not warnings, can keep one from checking clean
    lines.append(f"transition use: {states[0]} -> {states[0]} priority -1 when received.any(fn > 0 and fl > 0m "
                 "and ft > 0s and fa > 0deg and fb and fe == high) and vb and camera.sees(vg) and "
                 "vl > 0m and vt > 0s and va > 0deg and pn > 0 and pl > 0m and pt > 0s and pa > 0deg "
                 "and ps > 0cm/s then { fe = high }")
    return "\n".join(lines) + "\n"


def _simulate_generated(text: str):
    from runtime.sim.arena import load_arena
    from runtime.sim.interpreter import item_kinds
    from runtime.sim.simulate import trial

    compiled = load("generated.fsm", text)
    hypothesis_assume(compiled.ok)
    arena = load_arena("foraging") if item_kinds(compiled.graph) else _arena()
    trial(compiled.graph, arena, robots=4, seed=1, max_ticks=50)


def _arena():
    global _ARENA
    if _ARENA is None:
        from runtime.sim.arena import load_arena

        _ARENA = load_arena(str(ROOT / "tests" / "controllers" / "scattered.toml"))
    return _ARENA


_ARENA = None
GENERATED = dict(deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@settings(max_examples=6, **GENERATED)
@given(controllers())
def test_generated_controllers_that_check_clean_simulate(text):
    _simulate_generated(text)


@pytest.mark.slow
@settings(max_examples=300, **GENERATED)
@given(controllers())
def test_many_generated_controllers_that_check_clean_simulate(text):
    _simulate_generated(text)
