"""The builder on tiny sources: units, types, parameters, the message layout, transitions, include."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fsmlang import model as m
from fsmlang import types as t
from fsmlang.builder import load, parse_value
from fsmlang.diagnostics import render_text

STATE = "state A initial {\n  led red\n}\ntransition go: A -> A when time_in_state > 1s\n"


def build(body: str, *, header: str = "behavior t\n", path: str = "t.fsm", clean: bool = True):
    compiled = load(path, header + body)
    if clean:
        assert not compiled.diagnostics, render_text(compiled.diagnostics, compiled.sources)
    return compiled


def params(body: str) -> dict[str, m.Param]:
    uses = " and ".join(f"{n} == {n}" for n in _names(body)) or "true"
    graph = build(body + STATE.replace("time_in_state > 1s", uses), clean=False).graph
    return {p.name: p for p in graph.params}


def _names(body: str) -> list[str]:
    return [line.split()[1] for line in body.splitlines() if line.startswith("param ")]


# ---- units fold to SI -------------------------------------------------------------------------


@pytest.mark.parametrize(("written", "value", "type_"), [
    ("70cm", 0.7, "length"),
    ("3mm", 0.003, "length"),
    ("1.5m", 1.5, "length"),
    ("10cm/s", 0.1, "speed"),
    ("2mm/s", 0.002, "speed"),
    ("1m/s", 1.0, "speed"),
    ("90deg", math.pi / 2, "angle"),
    ("1rad", 1.0, "angle"),
    ("45deg/s", math.pi / 4, "angular_speed"),
    ("5ticks", 0.5, "duration"),
    ("1tick", 0.1, "duration"),
    ("250ms", 0.25, "duration"),
    ("5s", 5.0, "duration"),
    ("50%", 0.5, "number"),
    ("0.25", 0.25, "number"),
    (".5", 0.5, "number"),
    ("1e3", 1000.0, "number"),
    ("-20cm", -0.2, "length"),
    ("2 * 35cm", 0.7, "length"),
    ("1m - 30cm", 0.7, "length"),
    ("true", True, "bool"),
])
def test_units_fold_to_si(written, value, type_):
    p = params(f"param x = {written}\n")["x"]
    assert p.type == type_
    assert p.default == pytest.approx(value, rel=1e-9)
    assert p.written == written


def test_parameters_fold_over_earlier_parameters():
    ps = params("param gap = 70cm\nparam half = gap / 2\nparam slow = gap / 7s\n")
    assert ps["half"].default == pytest.approx(0.35) and ps["half"].type == "length"
    assert ps["slow"].default == pytest.approx(0.1) and ps["slow"].type == "speed"


def test_speed_times_time_over_distance_is_a_number():
    """n = s*t/v + delta (the paper's robots needed): the units cancel."""
    graph = build("param s = 10cm/s\nparam v = 100cm\nvar trip: duration = 0s\nvar n = 0\n"
                  "state A initial {\n  led red\n  on tick { trip = time_in_state; n = s * trip / v + 2 }\n}\n"
                  "transition go: A -> A when n > 3\n").graph
    assign = graph.states[0].on_tick[1]
    assert assign.target == "n" and assign.value.type == "number"
    assert assign.value.left.type == "number"  # s * trip / v
    assert assign.value.left.left.type == "length"  # s * trip


def test_a_quantity_of_the_wrong_dimension_is_refused():
    compiled = build("var n = 0\nparam s = 10cm/s\nstate A initial {\n  led red\n  on tick { n = s * time_in_state }\n}\n"
                     "transition go: A -> A when n > 3\n", clean=False)
    assert [d.code for d in compiled.diagnostics] == ["E407"]
    assert "length" in compiled.diagnostics[0].message


# ---- parameters and overrides -----------------------------------------------------------------


@pytest.mark.parametrize(("text", "type_", "value"), [
    ("60cm", t.LENGTH, 0.6),
    ("10cm/s", t.SPEED, 0.1),
    ("90deg", t.ANGLE, math.pi / 2),
    ("3ticks", t.DURATION, 0.3),
    ("0.1", t.NUMBER, 0.1),
    ("-2", t.NUMBER, -2.0),
    ("2 * 30cm", t.LENGTH, 0.6),
    ("true", t.BOOL, True),
    ("false", t.BOOL, False),
])
def test_parse_value_reads_command_line_overrides(text, type_, value):
    got_type, got = parse_value(text)
    assert got_type == type_
    assert got == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "abc", "70 cm", "1 +", "time_in_state", "red", "camera.count(red)", "{"])
def test_parse_value_refuses_what_is_not_a_value(text):
    with pytest.raises(ValueError):
        parse_value(text)


def test_an_override_reaches_expressions_over_the_parameter():
    """`--set patience=40s` must change `patience / 2` too: it is not folded to a constant."""
    graph = build("param patience = 20s\nstate A initial {\n  led red\n}\n"
                  "transition go: A -> A when time_in_state > patience / 2\n").graph
    guard = graph.transitions[0].guard
    assert isinstance(guard, m.Binary) and isinstance(guard.right, m.Binary)
    assert guard.right.left == m.Ref(type="duration", scope="param", name="patience")
    # literals alone still fold
    graph = build("state A initial {\n  led red\n}\ntransition go: A -> A when time_in_state > 40s / 2\n").graph
    assert graph.transitions[0].guard.right == m.Const(type="duration", value=20.0)


def test_robot_parameters_must_have_their_type():
    compiled = build("param max_speed = 10cm/s\nparam no_turn_angle = 10deg\n" + STATE)
    assert {p.name: p.type for p in compiled.graph.params} == {"max_speed": "speed", "no_turn_angle": "angle"}
    compiled = build("param max_speed = 10\n" + STATE, clean=False)
    assert [d.code for d in compiled.diagnostics] == ["E407"]


def test_variables_keep_declared_types_and_initial_values():
    graph = build("param base = 1s\nvar a: duration = 2 * base\nvar b: target = goal | red\nvar c = false\n"
                  "state A initial {\n  led red\n}\n"
                  "transition go: A -> A when time_in_state > a and camera.sees(b) and not c\n").graph
    vs = {v.name: v for v in graph.variables}
    assert vs["a"].type == "duration" and isinstance(vs["a"].initial, m.Binary)
    assert vs["b"].type == "target" and vs["b"].initial.targets == ("goal", "red")
    assert vs["c"].type == "bool" and vs["c"].initial.value is False


# ---- the message layout -----------------------------------------------------------------------


def test_message_fields_sizes_offsets_scales():
    graph = build(
        "message Data[10] {\n"
        "  trip: u16 in ticks @ 0 \"time\"\n"
        "  level: u8 @ 2\n"
        "  spacing: u8 in cm @ 3\n"
        "  heading: u16 in deg @ 4\n"
        "  busy: flag @ 6\n"
        "  role: enum(scout, worker, idler) @ 7\n"
        "  speed: u8 in mm/s @ 8\n"
        "}\n"
        "state A initial {\n  led red\n"
        "  on tick { trip = 5s; level = 3; spacing = 30cm; heading = 90deg; busy = true; role = worker; "
        "speed = 5cm/s }\n}\n"
        "transition go: A -> A when received.any(trip > 1s and level > 1 and spacing > 1cm and heading > 0deg "
        "and busy and role == scout and speed > 0cm/s)\n").graph
    msg = graph.message
    assert (msg.name, msg.size) == ("Data", 10)
    f = {x.name: x for x in msg.fields}
    assert [(x.name, x.offset, x.size) for x in msg.fields] == [
        ("trip", 0, 2), ("level", 2, 1), ("spacing", 3, 1), ("heading", 4, 2), ("busy", 6, 1), ("role", 7, 1),
        ("speed", 8, 1)]
    assert (f["trip"].encoding, f["trip"].type, f["trip"].scale) == ("u16", "duration", pytest.approx(0.1))
    assert (f["level"].type, f["level"].scale, f["level"].max_count) == ("number", 1.0, 255)
    assert (f["spacing"].type, f["spacing"].scale) == ("length", 0.01)
    assert (f["heading"].type, f["heading"].scale, f["heading"].max_count) == ("angle", pytest.approx(math.pi / 180), 65535)
    assert (f["busy"].encoding, f["busy"].type, f["busy"].max_count) == ("flag", "bool", 1)
    assert (f["role"].members, f["role"].max_count, f["role"].type) == (("scout", "worker", "idler"), 2, "number")
    assert (f["speed"].type, f["speed"].scale) == ("speed", 0.001)
    assert f["trip"].doc == "time"
    # enum members are numbers 0, 1, 2
    role = graph.states[0].on_tick[5]
    assert role.scope == "field" and role.value == m.Const(type="number", value=1.0)


def test_field_names_in_a_received_predicate_mean_the_senders_values():
    graph = build("message Data[2] {\n  level: u8 @ 0\n}\n"
                  "state A initial {\n  led red\n  on tick { level = 2 }\n}\n"
                  "transition go: A -> A when received.any(level > 1) and level > 0\n").graph
    guard = graph.transitions[0].guard
    received, own = guard.left, guard.right
    assert received.args["where"].left == m.Ref(type="number", scope="received", name="level")
    assert own.left == m.Ref(type="number", scope="field", name="level")


def test_data_dot_field_names_the_field():
    graph = build("message Data[1] {\n  busy: flag @ 0\n}\n"
                  "state A initial {\n  led red\n  on tick { busy = true }\n}\n"
                  "transition go: A -> A when received.any(Data.busy)\n").graph
    assert graph.transitions[0].guard.args["where"] == m.Ref(type="bool", scope="received", name="busy")
    compiled = build("message Data[1] {\n  busy: flag @ 0\n}\n"
                     "state A initial {\n  led red\n  on tick { busy = true }\n}\n"
                     "transition go: A -> A when received.any(Other.busy)\n", clean=False)
    assert "E204" in [d.code for d in compiled.diagnostics]


# ---- states and transitions -------------------------------------------------------------------


def test_transitions_keep_declared_order_and_sources():
    graph = build("state A initial {\n  led red\n}\nstate B {\n  led blue\n}\nstate C {\n  led green\n}\n"
                  "transition z: A -> B when time_in_state > 1s\n"
                  "transition y: A, B -> C when on_nest\n"
                  "transition x: C -> A when time_in_state > 2s\n"
                  "transition w: B, C, A -> A when chance(0.5)\n").graph
    assert [tr.label for tr in graph.transitions] == ["z", "y", "x", "w"]
    assert {tr.label: tr.sources for tr in graph.transitions} == {
        "z": ("A",), "y": ("A", "B"), "x": ("C",), "w": ("B", "C", "A")}
    assert graph.transitions[1].target == "C"


def test_state_markers_hooks_and_motion():
    graph = build("var n = 0\nstate A initial path idle \"doc\" {\n  led if n > 1 then red else blue\n"
                  "  move diffuse + 0.5 * toward_light\n  on entry { n = 0 }\n  on exit { n -= 1 }\n"
                  "  on tick { if n < 3 { n += 1 } else { n = 0 } }\n}\n"
                  "state Z terminal {\n  led green\n}\n"
                  "transition go: A -> Z when n > 2\n").graph
    a, z = graph.states
    assert (a.initial, a.path, a.idle, a.terminal, a.doc) == (True, True, True, False, "doc")
    assert z.terminal and z.motion is None
    assert isinstance(a.led, m.Cond) and a.motion.type == "vector"
    assert [x.op for x in a.on_entry + a.on_exit] == ["=", "-="]
    assert isinstance(a.on_tick[0], m.If) and a.on_tick[0].otherwise[0].op == "="


def test_a_state_without_led_is_dark():
    graph = build("state A initial {\n  move hold\n}\ntransition go: A -> A when on_nest\n").graph
    assert graph.states[0].led == m.Const(type="colour", targets=("black",))


def test_dump_round_trips():
    graph = load("behaviors/subgoal_task_allocation.fsm").graph
    assert m.StateGraph.model_validate_json(graph.model_dump_json()) == graph


# ---- include ----------------------------------------------------------------------------------


def test_include_of_a_fragment(tmp_path: Path):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "rest.fsm").write_text(
        'fragment rest\nparam pause = 5s\nstate Resting idle {\n  led white\n}\n'
        "transition wake: Resting -> A when time_in_state > pause\n")
    main = tmp_path / "main.fsm"
    main.write_text('behavior main\ninclude "parts/rest.fsm"\n'
                    "state A initial {\n  led red\n}\ntransition tired: A -> Resting when time_in_state > pause\n")
    compiled = load(str(main))
    assert not compiled.diagnostics, render_text(compiled.diagnostics, compiled.sources)
    graph = compiled.graph
    assert [s.name for s in graph.states] == ["Resting", "A"]  # in place of the include
    assert [tr.label for tr in graph.transitions] == ["wake", "tired"]
    assert graph.files == (str(main), str(tmp_path / "parts" / "rest.fsm"))
    assert graph.states[0].location.path == str(tmp_path / "parts" / "rest.fsm")


def test_diagnostics_inside_an_included_file_carry_its_path(tmp_path: Path):
    frag = tmp_path / "frag.fsm"
    frag.write_text("fragment frag\n\nstate B {\n  led bleu\n}\ntransition back: B -> A when time_in_state > 1s\n")
    main = tmp_path / "main.fsm"
    main.write_text('behavior main\nstate A initial {\n  led red\n}\ninclude "frag.fsm"\n'
                    "transition go: A -> B when time_in_state > 1s\nvar x = undefined_thing\n")
    compiled = load(str(main))
    found = [(d.span.path, d.span.line, d.span.column, d.code) for d in compiled.diagnostics]
    # the entry file first, then the included one
    assert found == [(str(main), 7, 5, "W601"), (str(main), 7, 9, "E204"), (str(frag), 4, 7, "E205")]
    text = render_text(compiled.diagnostics, compiled.sources)
    assert f"{frag}:4:7: E205" in text and "   4 |   led bleu" in text


def test_a_syntax_error_in_an_included_file(tmp_path: Path):
    (tmp_path / "frag.fsm").write_text("fragment frag\nstate B {\n  led blue\n")
    main = tmp_path / "main.fsm"
    main.write_text('behavior main\nstate A initial {\n  led red\n}\ninclude "frag.fsm"\n'
                    "transition go: A -> A when time_in_state > 1s\n")
    compiled = load(str(main))
    assert [(Path(d.span.path).name, d.code) for d in compiled.diagnostics] == [("frag.fsm", "E102")]


def test_a_fragment_alone_builds_no_graph(tmp_path: Path):
    frag = tmp_path / "frag.fsm"
    frag.write_text("fragment frag\nstate B {\n  led blue\n}\n")
    compiled = load(str(frag))
    assert compiled.fragment and compiled.graph is None and not compiled.diagnostics


def test_include_cycles_are_caught_wherever_the_files_are(tmp_path: Path):
    """`../here/a.fsm` from here/a.fsm is a.fsm itself: one E105, not a file included forever."""
    here = tmp_path / "here"
    here.mkdir()
    main = here / "a.fsm"
    main.write_text('behavior a\ninclude "../here/a.fsm"\nstate A initial {\n  led red\n}\n'
                    "transition go: A -> A when on_nest\n")
    assert [(d.code, d.span.line) for d in load(str(main)).diagnostics] == [("E105", 2)]
    (here / "b.fsm").write_text('fragment b\ninclude "./c.fsm"\n')
    (here / "c.fsm").write_text('fragment c\ninclude "../here/b.fsm"\n')
    main.write_text('behavior a\ninclude "b.fsm"\nstate A initial {\n  led red\n}\ntransition go: A -> A when on_nest\n')
    found = [(Path(d.span.path).name, d.code) for d in load(str(main)).diagnostics]
    assert found == [("c.fsm", "E105")]
