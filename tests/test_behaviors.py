"""The shipped controllers: clean, and as the paper describes them (Peter et al., Table I, Fig. 4-5)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from fsmlang import model as m
from fsmlang.builder import load
from fsmlang.diagnostics import render_text
from fsmlang.printer import led_colours
from runtime.sim.interpreter import walk

ROOT = Path(__file__).resolve().parent.parent
BEHAVIORS = sorted((ROOT / "behaviors").glob("*.fsm"))
FRAGMENTS = sorted((ROOT / "behaviors" / "common").glob("*.fsm"))  # behaviors/library: tests/test_library.py

# Table I / Fig. 5: state -> LED colour (the colour a settled robot shows).
TA_STATES = {
    "Exploring": "black",
    "ReturnToNest": "cyan",
    "Subgoal": "red",
    "Optimisation1": "blue",
    "Optimisation2": "red_yellow",
    "GoalFounder": "dashed_magenta",
    "Recovery": "magenta",
    "DecisionMaking": "intense_magenta",
    "Resting": "white",
}
PATH_FORMATION = ["Exploring", "ReturnToNest", "Subgoal", "Optimisation1", "Optimisation2", "Recovery", "Resting"]

# Table II: label -> (sources, target)
EDGES = {
    "a": ({"Exploring", "ReturnToNest"}, "Resting"),
    "b": ({"Exploring"}, "ReturnToNest"),
    "c": ({"Exploring", "ReturnToNest"}, "Subgoal"),
    "d": ({"ReturnToNest"}, "Exploring"),
    "e": ({"Exploring", "ReturnToNest", "Recovery"}, "Subgoal"),
    "f": ({"Subgoal", "Optimisation1", "Optimisation2"}, "Recovery"),
    "g": ({"Subgoal"}, "Optimisation1"),
    "h": ({"Optimisation1"}, "Optimisation2"),
    "i": ({"Resting"}, "Exploring"),
    # j: "during the exploration phase" (a trip, out and back: our reading of the text)
    "j": ({"Exploring", "ReturnToNest"}, "GoalFounder"),
    "k": ({"Exploring", "ReturnToNest"}, "DecisionMaking"),
    "l": ({"DecisionMaking"}, "Resting"),
}


@pytest.fixture(scope="module")
def ta() -> m.StateGraph:
    return _graph("subgoal_task_allocation")


@pytest.fixture(scope="module")
def subgoal() -> m.StateGraph:
    return _graph("subgoal")


def _graph(name: str) -> m.StateGraph:
    compiled = load(str(ROOT / "behaviors" / f"{name}.fsm"))
    assert compiled.ok
    return compiled.graph


def _settled(led: m.Expr) -> str:
    """The colour a state shows once its condition holds (the `then` branch of a conditional LED)."""
    while isinstance(led, m.Cond):
        led = led.then
    assert isinstance(led, m.Const) and len(led.targets) == 1
    return led.targets[0]


def test_there_are_behaviours():
    assert {p.stem for p in BEHAVIORS} >= {"subgoal", "subgoal_task_allocation"}


@pytest.mark.parametrize("path", BEHAVIORS, ids=[p.stem for p in BEHAVIORS])
def test_every_behaviour_checks_clean(path: Path):
    compiled = load(str(path))
    assert not compiled.diagnostics, render_text(compiled.diagnostics, compiled.sources)
    assert compiled.graph is not None and not compiled.fragment


@pytest.mark.parametrize("path", FRAGMENTS, ids=[p.stem for p in FRAGMENTS])
def test_every_fragment_parses_clean(path: Path):
    compiled = load(str(path))
    assert compiled.fragment and not compiled.diagnostics


def test_task_allocation_has_the_nine_states_and_colours(ta):
    assert {s.name for s in ta.states} == set(TA_STATES)
    assert {s.name: _settled(s.led) for s in ta.states} == TA_STATES
    assert ta.initial_state.name == "Exploring"


def test_subgoal_is_white_while_seeking_its_place(ta, subgoal):
    for graph in (ta, subgoal):
        led = graph.state("Subgoal").led
        assert isinstance(led, m.Cond)
        assert led.condition == m.Ref(type="bool", scope="var", name="placed")
        assert led_colours(led) == ["red", "white"]


def test_optimisation1_turns_blue_after_aligning(ta):
    led = ta.state("Optimisation1").led
    assert isinstance(led, m.Cond) and led_colours(led) == ["blue", "red"]


def test_state_markers(ta, subgoal):
    for graph in (ta, subgoal):
        assert [s.name for s in graph.states if s.path] == ["Subgoal", "Optimisation1", "Optimisation2"]
        assert [s.name for s in graph.states if s.idle] == ["Resting"]
        assert [s.name for s in graph.states if s.initial] == ["Exploring"]
        assert not [s.name for s in graph.states if s.terminal]


def test_subgoal_controller_has_the_path_formation_states(subgoal):
    assert [s.name for s in subgoal.states] == PATH_FORMATION
    assert {s.name: _settled(s.led) for s in subgoal.states} == {n: TA_STATES[n] for n in PATH_FORMATION}


def test_labels_a_to_l_are_the_papers_transitions(ta, subgoal):
    labels = {tr.label: tr for tr in ta.transitions}
    assert set("abcdefghijkl") <= set(labels)
    for label, (sources, target) in EDGES.items():
        assert (set(labels[label].sources), labels[label].target) == (sources, target), label
    sub = {tr.label: tr for tr in subgoal.transitions}
    assert set("abcdefghi") <= set(sub)
    assert not set("jkl") & set(sub)  # no task allocation without it
    for label in "abcdefghi":
        assert (set(sub[label].sources), sub[label].target) == EDGES[label]


def test_completion_is_checked_before_anything_else(ta):
    """Transitions fire in declared order: `a` (path formed: rest) comes first from Exploring."""
    from_exploring = [tr.label for tr in ta.transitions if "Exploring" in tr.sources]
    assert from_exploring[0] == "a"
    assert from_exploring.index("c") < from_exploring.index("e") < from_exploring.index("b")


def test_message_layout_is_the_papers_data_array(ta):
    msg = ta.message
    assert (msg.name, msg.size) == ("Data", 16)  # the paper's ten bytes, then our goal's place and anchor
    f = {x.name: x for x in msg.fields}
    assert [(f[k].offset, f[k].encoding, f[k].type) for k in ("goal_x", "goal_y")] == [
        (10, "u16", "length"), (12, "u16", "length")]
    assert f["goal_x"].scale == pytest.approx(0.01)  # in cm: 0 .. 655 m
    assert (f["explore_time"].offset, f["explore_time"].encoding, f["explore_time"].size) == (0, "u16", 2)
    assert f["explore_time"].type == "duration" and f["explore_time"].scale == pytest.approx(0.1)
    assert (f["robot_id"].offset, f["robot_id"].encoding, f["robot_id"].size) == (5, "u16", 2)
    assert (f["terminate"].offset, f["terminate"].encoding) == (7, "flag")
    assert (f["ack"].offset, f["ack"].encoding) == (8, "flag")
    assert (f["request"].offset, f["request"].encoding) == (9, "flag")


def test_table_one_parameters(ta):
    p = {x.name: x.default for x in ta.params}
    assert p["max_speed"] == pytest.approx(0.10)
    assert p["hard_turn_angle"] == pytest.approx(math.pi / 2)
    assert p["soft_turn_angle"] == pytest.approx(math.radians(70))
    assert p["no_turn_angle"] == pytest.approx(math.radians(10))
    assert p["go_straight_angle"] == pytest.approx(math.radians(5))
    assert p["diffusion_delta"] == pytest.approx(0.1)
    assert p["min_resting_time"] == pytest.approx(0.1)
    assert p["initial_exploring_time"] == pytest.approx(1.0)
    assert p["subgoal_gap"] == pytest.approx(0.7)
    assert p["goal_detection"] == pytest.approx(0.3)


def test_both_controllers_share_the_fragment(ta, subgoal):
    assert ta.files[1].endswith("common/path_formation.fsm")
    assert subgoal.files[1].endswith("common/path_formation.fsm")
    # the shared states are the same, call-site keys included (their random draws are the same)
    for name in ["ReturnToNest", "Subgoal", "Optimisation1", "Optimisation2", "Recovery", "Resting"]:
        assert ta.state(name).model_dump() == subgoal.state(name).model_dump(), name
    # Exploring moves `outward`, which each behaviour says: every call of the controller without
    # task allocation is in the one with it, at the same site (the same random draws)
    calls = [{(n.name, n.site) for n in walk(g.state("Exploring").motion) if isinstance(n, m.Call)}
             for g in (subgoal, ta)]
    assert calls[0] < calls[1] and "wander" in {name for name, _ in calls[0]}


PAPER_FILES = [ROOT / "behaviors" / p for p in
               ("subgoal.fsm", "subgoal_task_allocation.fsm", "common/path_formation.fsm")]


def _code_lines(path: Path) -> list[tuple[int, str]]:
    """A file's lines of code, comments and blank lines left out, spaces squeezed; a line that
    only closes or opens a block does not count."""
    out = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        code = re.sub(r'("(?:[^"\\]|\\.)*")|#.*', lambda m: m.group(1) or "", line)  # a comment, not a "#"
        code = " ".join(code.split())
        if code and code not in ("}", "{", "} else {"):
            out.append((number, code))
    return out


def test_the_paper_controllers_repeat_no_block_of_three_lines():
    """Shared code is named once (`let`, `action`, the fragment), not pasted: no three lines of
    code in a row appear twice in the paper's files."""
    seen: dict[tuple[str, ...], tuple[str, int]] = {}
    repeats = []
    for path in PAPER_FILES:
        lines = _code_lines(path)
        for k in range(len(lines) - 2):
            block = tuple(code for _, code in lines[k:k + 3])
            where = (str(path.relative_to(ROOT)), lines[k][0])
            if block in seen:
                repeats.append((seen[block], where, block))
            else:
                seen[block] = where
    assert not repeats, repeats
