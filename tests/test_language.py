"""The constructs of issue 18: reuse (`let`, definitions, `action` blocks, `every tick`),
arithmetic with units, speed, neighbours by range-and-bearing, perpetual runs (`stop`), the order
of transitions, and the bugs and hostile numbers fixed on the way. Each checked by the checker
and run by the interpreter on hand-built percepts (values worked out by hand in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsmlang import model as m
from fsmlang import parser
from fsmlang.builder import load
from fsmlang.errors import UsageError
from fsmlang.overrides import parse_sets, resolve_params
from fsmlang.printer import expr_text
from runtime.sim import primitives
from runtime.sim.interpreter import Program
from runtime.sim.sensors import Percepts
from runtime.sim.steering import wheel_speeds

HEAD = 'behavior t "test"\n'
TWO = "state A initial { led red }\nstate B { led blue }\n"


def compiled(src: str, path: str = "t.fsm"):
    return load(path, HEAD + src)


def codes(src: str) -> list[str]:
    return [d.code for d in compiled(src).diagnostics]


def clean(src: str):
    """The graph of ``src``, which must have no error (unused names may be warned of)."""
    c = compiled(src)
    errors = [d for d in c.diagnostics if d.severity == "error"]
    assert not errors, [f"{d.code} {d.span.line}:{d.span.column} {d.message}" for d in errors]
    return c.graph


def start(src: str, n: int = 3, params=None, seed: int = 1):
    prog = Program(clean(src), params)
    ctx = primitives.Context(percepts=None, tick=0, seed=seed, n=n)
    return prog, prog.start(n, seed, ctx)


def step(run, n: int = 3, **percepts):
    return run.step(Percepts.build(n, **percepts), np.ones(n, bool))


# ---- let -------------------------------------------------------------------------------------


def test_let_in_an_expression_names_a_value_computed_once():
    prog, run = start("""
        var out = 0
        state A initial { led red  on tick { out = let a = id + 1, b = a * 10 in a + b } }
        transition t: A -> A when let k = id in k >= 0 and k < 3
    """)
    step(run)
    assert run.vars["out"].tolist() == [11, 22, 33]
    assert run.transition_counts.tolist() == [3]


def test_let_in_a_block_holds_for_the_actions_after_it_and_inside_ifs():
    prog, run = start("""
        var out = 0
        var twice = 0
        state A initial {
          led red
          on tick {
            let d = id * 2
            if d > 1 { out = d + 1 } else { out = -d }
            twice = d
          }
        }
        transition t: A -> A when false
    """)
    step(run)
    assert run.vars["out"].tolist() == [0, 3, 5]
    assert run.vars["twice"].tolist() == [0, 2, 4]


def test_a_let_read_inside_a_message_predicate_is_the_receivers_value():
    prog, run = start("""
        var heard = 0
        message Data[1] { who: u8 @ 0 }
        state A initial { led red  on tick { who = id; heard = let me = id in received.count(where: who == me + 1) } }
        transition t: A -> A when false
    """)
    # robot 0 hears robots 1 and 2, robot 1 hears robot 2, robot 2 hears robot 0
    msgs = [(0, 1, 0.5, 0.0, [1]), (0, 2, 0.7, 0.0, [2]), (1, 2, 0.5, 0.0, [2]), (2, 0, 0.5, 0.0, [0])]
    step(run, messages=msgs)
    assert run.vars["heard"].tolist() == [1, 1, 0]  # a sender whose id is the receiver's + 1


def test_a_let_inside_a_predicate_is_a_value_of_each_message():
    prog, run = start("""
        var n = 0
        message Data[1] { v: u8 @ 0 }
        state A initial { led red  on tick { v = 1; n = received.count(where: let w = v * 2 in w > 5) } }
        transition t: A -> A when false
    """)
    msgs = [(0, 1, 0.5, 0.0, [2]), (0, 2, 0.7, 0.0, [3]), (1, 0, 0.5, 0.0, [4])]
    step(run, messages=msgs)
    assert run.vars["n"].tolist() == [1, 1, 0]  # 2*3 and 2*4 are over 5, 2*2 is not


def test_let_names_are_checked():
    # a let may not take a declared name, nor rebind one in scope; outside its scope it is unknown
    assert codes("param k = 1\n" + TWO + "transition t: A -> B when let k = 2 in k > 1\n"
                 "transition u: B -> A when k > 0\n") == ["E203"]
    assert codes(TWO + "transition t: A -> B when (let j = 2 in j > 1) and j > 0\n"
                       "transition u: B -> A\n") == ["E204"]
    assert codes(TWO + "transition t: A -> B when let j = 2 in let j = 3 in j > 1\n"
                       "transition u: B -> A\n") == ["E203"]


def test_a_value_bound_in_a_predicate_means_nothing_in_a_call_inside_it():
    src = ("message Data[1] { v: u8 @ 0 }\n" + TWO +
           "transition t: A -> B when received.any(let w = v in camera.sees(red, within: w * 1cm))\n"
           "transition u: B -> A then { v = 1 }\n")
    assert codes(src) == ["E410"]


# ---- definitions -----------------------------------------------------------------------------


def test_a_definition_is_typed_where_it_is_used():
    graph = clean("""
        let colours = red | blue "the path's colours"
        let from_anchor = who == anchor "a message from the anchor"
        let near(d) = received.count(where: from_anchor, within: d) > 0
        var anchor = 3
        message Data[1] { who: u8 @ 0 }
        state A initial { led red  on tick { who = id } }
        state B { led blue }
        transition t: A -> B when camera.sees(colours) and near(50cm)
        transition u: B -> A when not received.any(from_anchor) and anchor > 0
    """)
    t, u = graph.transitions
    assert expr_text(t.guard) == ("camera.sees(red | blue) and "
                                  "(let d = 50cm in received.count(who == anchor, within: d) > 0)")
    # inside the predicate `who` is the sender's field, `anchor` the receiver's variable
    pred = u.guard.left.operand.args["where"]
    assert (pred.left.scope, pred.right.scope) == ("received", "var")


def test_a_definition_with_parameters_binds_each_argument_once():
    prog, run = start("""
        let twice(x) = x + x
        var out = 0
        state A initial { led red  on tick { out = twice(uniform(0, 1)) } }
        transition t: A -> A when false
    """)
    step(run)
    draws = run.vars["out"] / 2
    assert ((draws >= 0) & (draws < 1)).all() and len(set(draws)) == 3  # one draw, used twice


def test_definitions_diagnostics():
    assert codes("let a = b + 1\nlet b = a\n" + TWO + "transition t: A -> B when a > 0\n"
                 "transition u: B -> A\n") == ["E213"]
    assert codes("let f(x) = x\n" + TWO + "transition t: A -> B when f(1, 2) > 0\n"
                 "transition u: B -> A\n") == ["E402"]
    assert codes("let unused = 1\n" + TWO + "transition t: A -> B\ntransition u: B -> A\n") == ["W603"]
    # each level uses the one before twice: 2**20 copies of the first are refused, quickly
    chain = "let d0 = id\n" + "".join(f"let d{i} = d{i - 1} + d{i - 1}\n" for i in range(1, 21))
    found = codes(chain + TWO + "transition t: A -> B when d20 > 0\ntransition u: B -> A\n")
    assert "E214" in found


def test_a_definitions_mistake_is_reported_once_however_often_it_is_used():
    found = codes("let bad = nothere + 1\n" + TWO + "transition t: A -> B when bad > 0\n"
                  "transition u: B -> A when bad > 1\n")
    assert found == ["E204"]


# ---- action blocks ---------------------------------------------------------------------------


def test_an_action_block_runs_where_do_stands_with_its_arguments():
    prog, run = start("""
        var log = 0
        action note(digit) "append a digit" { log = log * 10 + digit }
        action twice { do note(7); do note(7) }
        state A initial { led red  on entry { do note(1) }  on tick { do twice; do note(id) } }
        transition t: A -> A when false
    """)
    step(run)
    assert run.vars["log"].tolist() == [1770, 1771, 1772]


def test_an_action_block_draws_as_if_written_where_it_is_used():
    """Its random draws are keyed by the state that runs it: the same as writing it inline."""
    block = clean("""
        var x = 0
        action draw { x = uniform(0, 1) }
        state A initial { led red  on tick { do draw } }
        state B { led blue  on tick { do draw } }
        transition t: A -> B when false
        transition u: B -> A when false
    """)
    inline = clean("""
        var x = 0
        state A initial { led red  on tick { x = uniform(0, 1) } }
        state B { led blue  on tick { x = uniform(0, 1) } }
        transition t: A -> B when false
        transition u: B -> A when false
    """)
    sites = [s.on_tick[0].value.site for s in block.states]
    assert sites == [s.on_tick[0].value.site for s in inline.states] and len(set(sites)) == 2


def test_action_block_diagnostics():
    base = TWO + "transition t: A -> B then { do %s }\ntransition u: B -> A\n"
    assert codes("action a { do b }\naction b { do a }\n" + base % "a") == ["E213"]
    assert codes("action a(x) { }\n" + base % "a") == ["E402"]
    assert sorted(codes("action a { }\n" + base % "nothing")) == ["E204", "W603"]
    assert sorted(codes("let v = 1\n" + base % "v")) == ["E204", "W603"]


# ---- every tick ------------------------------------------------------------------------------


def test_every_tick_runs_for_every_robot_before_its_transitions():
    prog, run = start("""
        var ticks = 0
        every tick { ticks += 1 }
        state A initial { led red }
        state B { led blue }
        transition t: A -> B when ticks >= 2
        transition u: B -> A when false
    """)
    step(run)
    step(run)
    assert run.vars["ticks"].tolist() == [2, 2, 2]
    assert [prog.state_names[s] for s in run.state] == ["B", "B", "B"]  # saw 2 on the second tick
    assert codes("every tick { }\nevery tick { }\n" + TWO + "transition t: A -> B\ntransition u: B -> A\n") == [
        "E306"]


# ---- stop ------------------------------------------------------------------------------------


def test_stop_when_ends_the_run_once_it_holds_for_every_robot():
    prog, run = start("""
        stop when time_in_state >= 0.1s and id >= 0
        state A initial { led red }
    """)
    alive = np.ones(3, bool)
    step(run)
    assert not run.finished(alive)
    step(run)
    assert run.finished(alive)  # a tick in the state


def test_a_controller_that_runs_for_ever_needs_no_dummy_transition():
    assert codes("state A initial { led red }\n") == ["E303"]
    assert codes("stop never\nstate A initial { led red }\n") == []
    prog, run = start("stop never\nstate A initial terminal { led red }\n")
    step(run)
    assert not run.finished(np.ones(3, bool))  # terminal, but the run goes on to the tick cap
    prog, run = start("state A initial terminal { led red }\n")
    step(run)
    assert run.finished(np.ones(3, bool))  # without `stop`: every robot terminal ends it
    assert codes("stop never\nstop when time > 1s\nstate A initial { led red }\n") == ["E306"]


# ---- transition order ------------------------------------------------------------------------


def test_an_included_files_transitions_come_first_wherever_the_include_stands(tmp_path, monkeypatch):
    (tmp_path / "pyproject.toml").write_text("")
    (tmp_path / "part.fsm").write_text('fragment part\ntransition inc: A -> B when id >= 0\n')
    body = TWO + "transition own: A -> B when id >= 0\ntransition back: B -> A when false\n"
    monkeypatch.chdir(tmp_path)
    for text in (HEAD + 'include "part.fsm"\n' + body, HEAD + body + 'include "part.fsm"\n'):
        (tmp_path / "b.fsm").write_text(text)
        assert [t.label for t in load("b.fsm").graph.transitions] == ["inc", "own", "back"]
    (tmp_path / "b.fsm").write_text(HEAD + body.replace("own: A -> B", "own: A -> B priority 1")
                                    + 'include "part.fsm"\n')
    graph = load("b.fsm").graph
    assert [(t.label, t.priority) for t in graph.transitions] == [("own", 1), ("inc", 0), ("back", 0)]


def test_priority_decides_which_transition_fires():
    prog, run = start(TWO + """
        transition first: A -> A when true
        transition second: A -> B priority 5 when true
        transition back: B -> A when false
    """)
    step(run)
    assert [prog.state_names[s] for s in run.state] == ["B", "B", "B"]
    assert codes(TWO + "transition t: A -> B priority 5000\ntransition u: B -> A\n") == ["E411"]


# ---- arithmetic with units -------------------------------------------------------------------


@pytest.mark.parametrize("expr, value, type_", [
    ("7 % 3", 1.0, "number"), ("-1 % 3", 2.0, "number"), ("370deg % 360deg", math.radians(10), "angle"),
    ("sqrt(50cm * 50cm)", 0.5, "length"), ("pow(2m, 2)", 4.0, "area"), ("pow(4, 0.5)", 2.0, "number"),
    ("exp(0)", 1.0, "number"), ("log(1)", 0.0, "number"), ("sin(90deg)", 1.0, "number"),
    ("cos(0deg)", 1.0, "number"), ("atan2(1m, 1m)", math.pi / 4, "angle"), ("abs(-3cm)", 0.03, "length"),
    ("floor(2.7)", 2.0, "number"), ("ceil(2.1)", 3.0, "number"), ("round(2.5)", 3.0, "number"),
    ("round(-2.5)", -3.0, "number"), ("clamp(5s, 1s, 3s)", 3.0, "duration"),
])
def test_functions_fold_with_their_units(expr, value, type_):
    param = clean(f"param p = {expr}\nstate A initial terminal {{ led red }}\nstop when p == p\n").params[0]
    assert param.type == type_ and param.default == pytest.approx(value)


@pytest.mark.parametrize("expr", ["sqrt(3m)", "sin(1)", "exp(1m)", "pow(2m, 1.5)", "atan2(1m, 1s)",
                                  "clamp(1m, 0s, 2m)", "3m % 2s"])
def test_unit_rules_of_functions(expr):
    found = codes(f"param p = {expr}\nstate A initial terminal {{ led red }}\nstop when p == p\n")
    assert found and found[0] in ("E403", "E400"), found


def test_the_runtime_computes_the_functions_as_the_checker_folds_them():
    prog, run = start("""
        var r = 0
        var s: length = 0m
        var q = 0
        state A initial { led red  on tick { r = round(id - 0.5); s = sqrt((id + 1) * 1m * 1m); q = (id + 5) % 3 } }
        transition t: A -> A when false
    """)
    step(run)
    assert run.vars["r"].tolist() == [-1.0, 1.0, 2.0]  # halves away from zero
    assert run.vars["s"].tolist() == pytest.approx([1.0, math.sqrt(2), math.sqrt(3)])
    assert run.vars["q"].tolist() == [2.0, 0.0, 1.0]


def test_the_swarm_size_and_initial_values_from_expressions_and_draws():
    prog, run = start("""
        param period = 10s
        var phase: duration = uniform(0, 1) * period
        var share = id / swarm_size
        var twice_share = share * 2
        state A initial { led red }
        transition t: A -> A when false
    """, n=4)
    step(run, n=4)
    phase = run.vars["phase"]
    assert ((0 <= phase) & (phase < 10)).all() and len(set(phase)) == 4
    assert run.vars["share"].tolist() == [0, 0.25, 0.5, 0.75]
    assert run.vars["twice_share"].tolist() == [0, 0.5, 1.0, 1.5]  # an earlier variable's value
    _, again = start("""
        param period = 10s
        var phase: duration = uniform(0, 1) * period
        state A initial { led red }
        transition t: A -> A when false
    """, n=4)
    step(again, n=4)
    assert again.vars["phase"].tolist() == phase.tolist()  # seeded, keyed by the variable


def test_an_initial_value_reads_only_earlier_variables():
    assert codes("var a = b + 1\nvar b = 1\n" + TWO + "transition t: A -> B when a > 0\n"
                 "transition u: B -> A\n") == ["E204"]


# ---- speed -----------------------------------------------------------------------------------


@pytest.mark.parametrize("weight, speed", [(1.0, 0.10), (0.5, 0.05), (0.2, 0.02), (3.0, 0.10)])
def test_the_length_of_a_motion_is_the_fraction_of_max_speed(weight, speed):
    prog, run = start(f"state A initial {{ led red  move {weight} * forward }}\nstop never\n")
    wheels, _, _ = step(run)
    assert wheels.ravel().tolist() == pytest.approx([speed] * 6)


def test_a_velocity_moves_at_its_length_up_to_max_speed():
    for motion, speed in (("forward * 4cm/s", 0.04), ("forward * 1m/s", 0.10),
                          ("direction(3 * forward) * 6cm/s", 0.06), ("forward * 2cm/s + forward * 1cm/s", 0.03)):
        prog, run = start(f"state A initial {{ led red  move {motion} }}\nstop never\n")
        wheels, _, _ = step(run)
        assert wheels.ravel().tolist() == pytest.approx([speed] * 6), motion
    assert codes("state A initial { led red  move forward * 2cm }\nstop never\n") == ["E405"]
    assert codes("state A initial { led red  move forward * 2cm/s + forward }\nstop never\n") == ["E400"]


def test_an_undefined_motion_stands_still():
    mechanism = np.zeros(2, np.int8)
    wheels = wheel_speeds(np.array([[math.nan, 1.0], [1.0, 0.0]]), mechanism)
    assert wheels.tolist() == [[0.0, 0.0], [0.1, 0.1]]


# ---- neighbours by range-and-bearing ---------------------------------------------------------

# Robot 0 hears robot 1 at 0.2 m, bearing 90 deg (field v = 4), and robot 2 at 0.5 m, bearing
# 180 deg (v = 6); robot 1 hears robot 0 at 0.2 m, bearing -90 deg (v = 2); robot 2 hears none.
MESSAGES = [(0, 1, 0.2, math.pi / 2, [4]), (0, 2, 0.5, math.pi, [6]), (1, 0, 0.2, -math.pi / 2, [2])]
NEIGHBOURS = "message Data[1] { v: u8 @ 0 }\n"


def values(expr: str, type_: str = "number"):
    unit = {"number": "0", "length": "0m", "angle": "0deg", "bool": "false"}[type_]
    prog, run = start(NEIGHBOURS + f"""
        var out: {type_} = {unit}
        state A initial {{ led red  on tick {{ v = 1; out = {expr} }} }}
        stop never
    """)
    step(run, messages=MESSAGES)
    return run.vars["out"].tolist()


def test_the_senders_range_and_bearing_in_predicates():
    assert values("received.count(where: sender.range < 30cm)") == [1, 1, 0]
    assert values("received.any(where: sender.bearing > 100deg)", "bool") == [True, False, False]
    assert values("received.count(within: 30cm)") == [1, 1, 0]
    assert values("received.count(where: v > 3, within: 1m)") == [2, 0, 0]


def test_aggregates_over_received_messages():
    assert values("received.sum(v)") == [10, 2, 0]
    assert values("received.mean(v)") == [5, 2, 0]
    assert values("received.min(v)") == [4, 2, 0]
    assert values("received.max(v, within: 30cm)") == [4, 2, 0]
    assert values("received.mean(sender.range)", "length") == pytest.approx([0.35, 0.2, 0.0])
    assert values("received.sum(1m / sender.range)") == pytest.approx([5 + 2, 5, 0])
    assert values("received.value(v * 10, where: sender.range > 30cm)") == [60, 0, 0]


def motion(expr: str, n: int = 3, messages=MESSAGES, **percepts):
    prog, run = start(NEIGHBOURS + f"state A initial {{ led red  move {expr}  on tick {{ v = 1 }} }}\nstop never\n")
    run.step(Percepts.build(n, messages=messages, **percepts), np.ones(n, bool))
    return prog.states[0].motion(run, run.everyone)


def test_motions_over_all_picked_senders():
    # away from a sender at 90 deg (0, -1) and one at 180 deg (1, 0): their sum (1, -1)
    away = motion("away_from_senders")
    assert away[0] == pytest.approx([1.0, -1.0]) and away[1] == pytest.approx([0.0, 1.0])
    assert away[2].tolist() == [0.0, 0.0]
    assert motion("away_from_senders(within: 30cm)")[0] == pytest.approx([0.0, -1.0])
    # the centroid of (0, 0.2) and (-0.5, 0): (-0.25, 0.1), as a unit vector
    toward = motion("toward_senders")
    assert toward[0] == pytest.approx(np.array([-0.25, 0.1]) / math.hypot(0.25, 0.1))
    assert toward[1] == pytest.approx([0.0, -1.0]) and toward[2].tolist() == [0.0, 0.0]
    assert motion("toward_senders(where: v > 5)")[0] == pytest.approx([-1.0, 0.0])


def test_align_heading_follows_the_mean_of_the_sent_headings():
    prog, run = start("""
        message Data[2] { h: u16 in deg @ 0 }
        state A initial { led red  move align_heading(h)  on tick { h = position.heading % 360deg } }
        stop never
    """, n=3)
    # robot 0 (facing 90 deg) hears headings 0 and 90 deg: their mean, 45 deg in the arena, is
    # -45 deg in its frame; robot 1 (facing 0) hears 90 deg: +90 deg; robot 2 hears 0 and 180
    # deg, which cancel out
    messages = [(0, 1, 0.5, 0.0, [0, 0]), (0, 2, 0.6, 0.0, [0, 90]), (1, 0, 0.5, 0.0, [0, 90]),
                (2, 0, 0.5, 0.0, [0, 0]), (2, 1, 0.5, 0.0, [0, 180])]
    run.step(Percepts.build(3, messages=messages, heading=[math.pi / 2, 0.0, -math.pi / 2]), np.ones(3, bool))
    v = prog.states[0].motion(run, run.everyone)
    half = math.sqrt(0.5)
    assert v[0] == pytest.approx([half, -half]) and v[1] == pytest.approx([0.0, 1.0], abs=1e-12)
    assert v[2].tolist() == pytest.approx([0.0, 0.0], abs=1e-12)
    assert run.payload()[:, :2].tolist() == [[0, 90], [0, 0], [1, 14]]  # heading % 360deg: 270 deg


# ---- bugs ------------------------------------------------------------------------------------


@pytest.mark.parametrize("guard", ["received.any(true)", "received.distance(where: true) < 1m",
                                   "received.count(false) == 0", "received.sum(1) > 0",
                                   "received.value(2, where: true) > 1"])
def test_a_constant_predicate_runs(guard):
    prog, run = start(NEIGHBOURS + TWO + f"transition t: A -> B when {guard}\ntransition u: B -> A\n")
    step(run, messages=MESSAGES)
    step(run)  # and without any message
    assert run.transition_counts.sum() >= 1


def test_an_override_reaches_the_parameters_computed_from_it():
    graph = clean("param gap = 70cm\nparam half = gap / 2\nparam area = gap * gap\n"
                  "state A initial terminal { led red  on tick { } }\nstop when half > 0m and area > 0m * 1m\n")
    values = resolve_params(graph, parse_sets(graph, ["gap=60cm"]))
    assert values["half"] == pytest.approx(0.3) and values["area"] == pytest.approx(0.36)
    values = resolve_params(graph, parse_sets(graph, ["half=10cm"]))  # set itself: its expression goes
    assert values["half"] == pytest.approx(0.1) and values["gap"] == pytest.approx(0.7)
    assert Program(graph, {"gap": 0.6}).params["half"] == pytest.approx(0.3)


def test_every_type_of_parameter_can_be_set():
    graph = clean("param area = 1m * 1m\nparam k = 2m / 1s / 1s\nparam on = true\n"
                  "state A initial terminal { led red }\nstop when area > 0m * 1m and k > 0m / 1s / 1s and on\n")
    assert parse_sets(graph, ["area=50cm*50cm", "k=3m/1s/1s", "on=false"]) == pytest.approx(
        {"area": 0.25, "k": 3.0, "on": False})
    with pytest.raises(UsageError, match=r"area.*e\.g\. --set area=50cm\*50cm"):
        parse_sets(graph, ["area=0.5"])


def test_an_override_that_puts_a_robot_parameter_out_of_range_is_refused():
    graph = clean("param base = 5cm/s\nparam max_speed = base * 2\nstate A initial terminal { led red }\n"
                  "stop when base > 0cm/s\n")
    with pytest.raises(UsageError, match="max_speed"):
        parse_sets(graph, ["base=1e300m/s"])
    with pytest.raises(UsageError, match="max_speed"):
        parse_sets(graph, ["max_speed=2m/s"])


# ---- hostile numbers -------------------------------------------------------------------------


@pytest.mark.parametrize("decl", ["param max_speed = 1e308m/s", "param p = 1e999", "param p = 0 / 0",
                                  "param hard_turn_angle = 0deg", "param diffusion_delta = -1"])
def test_numbers_out_of_range_are_refused_by_the_checker(decl):
    found = codes(decl + "\nstate A initial { led red }\nstop never\n")
    assert "E411" in found, found


def test_an_undefined_constant_sent_in_a_field_is_e502():
    for value in ("0 / 0", "1e999"):
        found = codes("message Data[2] { robot_id: u16 @ 0 }\n" + TWO +
                      f"transition t: A -> B then {{ robot_id = {value} }}\ntransition u: B -> A\n")
        assert "E502" in found


def test_an_integer_of_thousands_of_digits_in_a_layout_is_out_of_range():
    huge = "9" * 5000
    found = codes(f"message Data[{huge}] {{ a: u8 @ {huge} bit {huge} }}\n" + TWO +
                  "transition t: A -> B\ntransition u: B -> A\n")
    assert {"E503", "E501", "E506"} <= set(found)


@pytest.mark.parametrize("deep", [
    "state A initial { on tick { " + "if true { " * 30000 + "}" * 30000 + " } }",
    "param p = " + "if true then " * 30000 + "1" + " else 2" * 30000,
    "param p = " + "not " * 100000 + "true",
    "param p = " + "let a = 1 in " * 30000 + "1",
])
def test_deep_nesting_of_any_construct_is_refused_before_parsing(deep, monkeypatch):
    monkeypatch.setattr(parser, "_parser", _no_parser)
    assert codes(deep + "\n")[:1] == ["E104"]


def test_a_long_else_if_chain_is_refused_before_parsing(monkeypatch):
    monkeypatch.setattr(parser, "_parser", _no_parser)
    chain = "state A initial { on tick { if true { }" + " else if true { }" * 30000 + " } }\n"
    assert codes(chain)[:1] == ["E104"]


def _no_parser():
    raise AssertionError("the parser ran: the nesting should have been refused before")


def test_real_controllers_are_far_from_the_nesting_limit():
    for path in ("behaviors/subgoal.fsm", "behaviors/subgoal_task_allocation.fsm"):
        assert not [d for d in load(path).diagnostics if d.code == "E104"]


def test_the_model_keeps_lets_and_their_slots():
    graph = clean(TWO + "transition t: A -> B when let d = received.distance() in d < 1m and d > 0m\n"
                        "transition u: B -> A\n")
    guard = graph.transitions[0].guard
    assert isinstance(guard, m.Let) and guard.body.left.left.slot == guard.slot
