"""The checker's rules and messages beyond the golden files, the codes table, and the language
reference (docs/language.md) kept current with the catalogue and the codes.

`UPDATE_GOLDEN=1 python -m pytest tests/test_check.py` rewrites the generated tables of
docs/language.md (between its `BEGIN GENERATED` / `END GENERATED` markers).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import pytest

from fsmlang import catalogue, palette
from fsmlang import types as t
from fsmlang.builder import load
from fsmlang.diagnostics import (
    CODES,
    Diagnostic,
    render_json,
    render_sarif,
    render_text,
    source_lines,
)
from fsmlang.syntax import Span

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "language.md"  # the language reference
UPDATE = bool(os.environ.get("UPDATE_GOLDEN"))
TWO = "state A initial {\n  led red\n}\nstate B {\n  led blue\n}\n"


def codes(text: str, path: str = "t.fsm") -> list[str]:
    return [d.code for d in load(path, text).diagnostics]


def diags(text: str, path: str = "t.fsm") -> list[Diagnostic]:
    return load(path, text).diagnostics


# ---- the codes table --------------------------------------------------------------------------


def test_codes_table_is_consistent():
    assert len(CODES) == len({c.code for c in CODES.values()})
    for code, entry in CODES.items():
        assert re.fullmatch(r"[EW][1-6]\d\d", code)
        assert entry.severity == {"E": "error", "W": "warning"}[code[0]]
        assert entry.title and entry.title == entry.title.strip()
    assert list(CODES) == sorted(CODES, key=lambda c: c[1:])


# ---- structure --------------------------------------------------------------------------------


def test_a_misspelt_state_is_reported_once():
    """No E303/W302 cascade from the transition that could not be built."""
    two = "behavior t\nstate Search initial {\n  led red\n}\nstate Rest {\n  led blue\n}\n"
    text = two + "transition go: Search -> Rst when on_nest\ntransition back: Rest -> Search when on_nest\n"
    assert codes(text) == ["E200"]
    text = two + "transition go: Search -> Rest when on_nest\ntransition back: Rset -> Search when on_nest\n"
    assert codes(text) == ["E200"]
    # with nothing it resembles, the state really is unreachable
    text = two + "transition go: Search -> Nowhere when on_nest\ntransition back: Rest -> Search when on_nest\n"
    assert codes(text) == ["W302", "E200"]


def test_a_repeated_label_is_reported_once():
    text = "behavior t\n" + TWO + "transition go: A -> B when on_nest\ntransition go: B -> A when on_nest\n"
    assert codes(text) == ["E202"]


def test_a_terminal_state_left_by_a_dropped_transition():
    text = ("behavior t\nstate A initial {\n  led red\n}\nstate Z terminal {\n  led blue\n}\n"
            "transition go: A -> Z when on_nest\ntransition back: Z -> Nowhere when on_nest\n")
    assert codes(text) == ["E200"]


def test_shadowing_counts_folded_guards_but_not_parameters():
    base = "behavior t\nparam always = true\n" + TWO + "transition back: B -> A when on_nest and always\n"
    assert codes(base + "transition x: A -> B when 1 < 2\ntransition y: A -> A when on_nest\n") == ["W304"]
    assert codes(base + "transition x: A -> B when always\ntransition y: A -> A when on_nest\n") == []
    assert codes(base + "transition x: A -> B when false\ntransition y: A -> A when on_nest\n") == []


def test_a_self_loop_is_a_way_out():
    assert codes("behavior t\nstate A initial {\n  led red\n}\ntransition go: A -> A\n") == []


def test_every_unreachable_state_is_reported():
    text = ("behavior t\n" + TWO + "state C {\n  led green\n}\n"
            "transition a: A -> A when on_nest\ntransition b: B -> C when on_nest\ntransition c: C -> B when on_nest\n")
    assert [(d.code, d.span.line) for d in diags(text)] == [("W302", 5), ("W302", 8)]


def test_conditional_leds_are_not_lookalikes():
    text = ("behavior t\nvar x = false\nstate A initial {\n  led red\n}\nstate B {\n  led if x then red else blue\n}\n"
            "transition a: A -> B when on_nest\ntransition b: B -> A when on_nest\n")
    assert codes(text) == []


# ---- names and colours ------------------------------------------------------------------------


def test_unknown_names_in_colour_positions():
    text = ("behavior t\nvar placed = false\nstate A initial {\n  led if placd then rd else white\n}\n"
            "transition a: A -> A when camera.sees(nst) and camera.count(red | zzz) > 0\n")
    found = sorted((d.code, d.message) for d in diags(text))
    assert found == [("E204", "`placd` is not defined"), ("E205", "no colour named `nst`"),
                     ("E205", "no colour named `rd`"), ("E205", "no colour named `zzz`"),
                     ("W601", "variable `placed` is never read")]
    hints = {d.message: d.hint for d in diags(text)}
    assert hints["`placd` is not defined"] == "did you mean `placed`?"
    assert hints["no colour named `rd`"] == "did you mean `red`?"
    assert hints["no colour named `nst`"] == "did you mean `nest`?"
    assert "colours: black, white" in hints["no colour named `zzz`"]


def test_robot_parameters_are_never_unused():
    text = "behavior t\nparam max_speed = 5cm/s\nparam go_straight_angle = 3deg\n" + "state A initial {\n  led red\n}\n" \
        "transition a: A -> A when on_nest\n"
    assert codes(text) == []


def test_a_reserved_word_cannot_start_a_name():
    """Keywords are contextual: `var initial = 1` is a variable named `initial` (allowed)."""
    assert codes("behavior t\nvar initial = 1\nstate A initial {\n  led red\n}\ntransition a: A -> A when initial > 0\n") == []


# ---- the message layout -----------------------------------------------------------------------


@pytest.mark.parametrize(("field", "value", "fits"), [
    ("u8", "255", True), ("u8", "256", False), ("u8", "0", True), ("u8", "-1", False), ("u8", "1.5", False),
    ("u16", "65535", True), ("u16", "65536", False),
    ("u16 in ticks", "6553.5s", True), ("u16 in ticks", "6553.6s", False), ("u16 in ticks", "0.05s", False),
    ("u8 in cm", "2.55m", True), ("u8 in cm", "256cm", False),
    ("enum(a, b, c)", "c", True), ("enum(a, b, c)", "3", False),
])
def test_constants_must_fit_their_field(field, value, fits):
    text = (f"behavior t\nmessage Data[2] {{\n  f: {field} @ 0\n}}\n"
            f"state A initial {{\n  led red\n  on tick {{ f = {value} }}\n}}\n"
            "transition a: A -> A when received.any(f == f)\n")
    assert codes(text) == ([] if fits else ["E502"])


def test_received_field_reads_and_writes():
    head = "behavior t\nmessage Data[2] {\n  a: flag @ 0\n  b: flag @ 1\n}\nstate A initial {\n  led red\n"
    tail = "}\ntransition go: A -> A when on_nest\n"
    # own values read outside a predicate do not count as reading messages
    assert codes(head + "  on tick { a = true; b = a }\n" + tail) == ["W504", "W504"]
    assert codes(head + "  on tick { a = received.any(b); b = received.any(a) }\n" + tail) == []
    assert codes(head + "  on tick { a = received.value(b) }\n" + tail) == ["W504", "W505"]


# ---- units and hints --------------------------------------------------------------------------


def test_a_plain_number_compared_with_a_quantity_gets_a_unit_hint():
    (d,) = diags("behavior t\nparam wait = 5\nstate A initial {\n  led red\n}\ntransition a: A -> A when time_in_state > wait\n")
    assert d.code == "E401" and "5s" in d.hint
    (d,) = diags("behavior t\nstate A initial {\n  led red\n}\ntransition a: A -> A when camera.distance(red) < 30\n")
    assert "30cm" in d.hint


def test_syntax_hints():
    (d,) = diags("behavior t\nparam gap = 70 cm/s\n")
    assert d.code == "E101" and "70cm/s" in d.hint
    (d,) = diags("behavior t\nstate A initial {\n  led red\n\ntransition a: A -> A when on_nest\n")
    assert d.code == "E101" and "`}`" in d.hint
    (d,) = diags("behavior t\nstate A initial {\n  led red\n}\ntransition a: A -> A when on_nest = true\n")
    assert "`==`" in d.hint
    (d,) = diags("behavior t\nstate A initial {\n  led red\n")
    assert d.code == "E102" and "`}`" in d.hint


def test_every_error_has_a_message_and_most_have_a_hint():
    """Over all golden files: a message always, a hint for at least nine in ten diagnostics."""
    folder = ROOT / "tests" / "golden" / "check"
    everything = []
    for fsm in sorted(folder.glob("*.fsm")):
        everything += load(str(fsm)).diagnostics
    assert everything and all(d.message for d in everything)
    with_hint = sum(bool(d.hint) for d in everything)
    assert with_hint >= 0.9 * len(everything), [d.message for d in everything if not d.hint]


# ---- the renderers ----------------------------------------------------------------------------


def test_render_text_long_line_tabs_and_multiline_spans():
    text = "\tled red\n" + "x" * 500 + "\nab\ncd\n"
    out = render_text([
        Diagnostic("E100", "tab", Span("f", 1, 2, 1, 5), "h"),
        Diagnostic("E100", "long", Span("f", 2, 400, 2, 401)),
        Diagnostic("E100", "multi", Span("f", 3, 1, 4, 2)),
        Diagnostic("W602", "outside", Span("f", 99, 1, 99, 2)),
    ], {"f": text}).splitlines()
    assert out[1] == "   1 |  led red" and out[2] == "        ^^^"
    long_line = out[5]
    assert len(long_line) < 200 and "^" in out[6]
    assert out[8] == "   3 | ab" and out[9] == "       ^^"
    assert out[10] == "f:99:1: W602 outside"
    assert out[-1] == "3 errors, 1 warning"


def test_lines_are_counted_at_newlines_only():
    """Form feeds, lone carriage returns and U+2028 are not line breaks (the parser agrees)."""
    assert source_lines("a\x0cb\nc\r\nd\u2028e\n") == ["a\x0cb", "c", "d\u2028e"]
    compiled = load("t.fsm", "behavior t\x0c\nstate A initial {\r\n  led red $\r\n}\r\n")
    (d,) = compiled.diagnostics
    assert (d.code, d.span.line, d.span.column) == ("E100", 3, 11)
    assert "   3 |   led red $\n" in render_text(compiled.diagnostics, compiled.sources) + "\n"


def test_renderers_on_nothing():
    assert render_text([], {}) == ""
    assert render_json([]) == "[]"
    assert '"results": []' in render_sarif([], "1")


# ---- the benchmark's generated controller -----------------------------------------------------


def test_benchmark_controller_is_valid_and_clean(bench_script):
    bench = bench_script("check_bench")
    text = bench.generate(600)
    compiled = load("bench.fsm", text)
    assert not compiled.diagnostics, render_text(compiled.diagnostics[:5], compiled.sources)
    assert 550 <= text.count("\n") <= 700
    assert len(compiled.graph.states) >= 20


# ---- the language reference -------------------------------------------------------------------


def _fmt_si(factor: float, type_: t.Type) -> str:
    si = {"length": "m", "duration": "s", "angle": "rad", "speed": "m/s", "angular_speed": "rad/s"}
    unit = si.get(type_.name, "")
    shown = "π/180" if math.isclose(factor, math.pi / 180) else f"{factor:g}"
    return f"{shown} {unit}".strip()


def generated_tables() -> dict[str, str]:
    units = ["| Unit | Dimension | In SI |", "|---|---|---|"]
    for unit, (type_, factor) in t.UNITS.items():
        units.append(f"| `{unit}` | {type_} | {_fmt_si(factor, type_)} |")
    prims = ["| Primitive | Arguments | Result | What it gives |", "|---|---|---|---|"]
    for p in catalogue.PRIMITIVES.values():
        args = ", ".join(f"{a.name}: {a.type}{'?' if a.optional else ''}" for a in p.args)
        prims.append(f"| `{p.name}` | {f'`{args}`' if args else ''} | {p.result} | {p.doc.replace('|', chr(92) + '|')} |")
    robot = ["| Parameter | Type | Default | Meaning |", "|---|---|---|---|"]
    for name, (type_name, default, meaning) in catalogue.ROBOT_PARAMETERS.items():
        robot.append(f"| `{name}` | {type_name} | {t.format_quantity(default, t.TYPE_NAMES[type_name])} | {meaning} |")
    table = ["| Code | Severity | Meaning |", "|---|---|---|"]
    for c in CODES.values():
        table.append(f"| {c.code} | {c.severity} | {c.title} |")
    return {"units": "\n".join(units), "primitives": "\n".join(prims), "robot-parameters": "\n".join(robot),
            "codes": "\n".join(table)}


def _block(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- BEGIN GENERATED: {name} -->\n)(.*?)(\n<!-- END GENERATED: {name} -->)", re.S)


def test_language_reference_tables_are_current():
    doc = DOC.read_text()
    tables = generated_tables()
    if UPDATE:
        for name, table in tables.items():
            doc = _block(name).sub(lambda m, table=table: m.group(1) + table + m.group(3), doc)
        DOC.write_text(doc)
    for name, table in tables.items():
        match = _block(name).search(doc)
        assert match, f"README.md has no generated `{name}` table"
        assert match.group(2) == table, f"the `{name}` table is stale: UPDATE_GOLDEN=1 pytest tests/test_check.py"


def test_language_reference_lists_every_code_and_primitive():
    doc = DOC.read_text()
    for code, entry in CODES.items():
        assert re.search(rf"\| {code} \| {entry.severity} \|", doc), code
    for name in catalogue.PRIMITIVES:
        assert f"`{name}`" in doc, name
    for name in catalogue.ROBOT_PARAMETERS:
        assert f"`{name}`" in doc, name
    for colour in palette.COLOURS:
        assert f"`{colour}`" in doc, colour
    for unit in t.UNITS:
        assert f"`{unit}`" in doc, unit


def test_language_reference_examples_parse():
    blocks = re.findall(r"```fsm\n(.*?)```", DOC.read_text(), re.S)
    assert len(blocks) >= 5
    first = load("doc.fsm", blocks[0])
    assert not first.diagnostics, render_text(first.diagnostics, first.sources)
    for block in blocks[1:]:
        found = load("doc.fsm", "behavior snippet\n" + block).diagnostics
        assert not [d for d in found if d.code.startswith("E1")], block


def test_unit_factors_are_si():
    assert t.UNITS["cm"][1] == 0.01 and t.UNITS["ticks"][1] == t.TICK_SECONDS == 0.1
    assert t.UNITS["deg"][1] == pytest.approx(math.pi / 180)
