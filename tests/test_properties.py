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

from hypothesis import HealthCheck, given, settings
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


@SETTINGS
@given(mutated())
def test_mutated_behaviours(text):
    check_invariants(text)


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
