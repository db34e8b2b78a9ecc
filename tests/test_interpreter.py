"""Interpreter semantics on tiny behaviours and hand-built percepts."""

import numpy as np
import pytest

from fsmlang import palette
from fsmlang.builder import load
from runtime.sim import primitives
from runtime.sim.interpreter import Program
from runtime.sim.sensors import Percepts


def program(src: str, params=None) -> Program:
    compiled = load("t.fsm", 'behavior t "test"\n' + src)
    errors = [d for d in compiled.diagnostics if d.severity == "error"]
    assert not errors, errors
    return Program(compiled.graph, params)


def start(prog: Program, n: int, seed: int = 1):
    ctx = primitives.Context(percepts=None, tick=0, seed=seed, n=n)
    return prog.start(n, seed, ctx)


def quiet(n: int, **kw) -> Percepts:
    return Percepts.build(n, **kw)


ALIVE = np.ones(3, dtype=bool)


def test_first_true_transition_in_declared_order_fires():
    prog = program("""
        state A initial { led black }
        state B terminal { led red }
        state C terminal { led blue }
        transition x: A -> C when id >= 1
        transition y: A -> B
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    assert [prog.state_names[s] for s in run.state] == ["B", "C", "C"]
    assert run.transition_counts.tolist() == [2, 1]


def test_exit_then_transition_then_entry_actions():
    prog = program("""
        var log = 0
        state A initial { led black on exit { log = log * 10 + 1 } }
        state B { led red on entry { log = log * 10 + 3 } on tick { log = log * 10 + 4 } }
        transition go: A -> B then { log = log * 10 + 2 }
        transition back: B -> A when false
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    # exit (1), transition (2), entry (3), then the new state's on-tick (4)
    assert run.vars["log"].tolist() == [1234, 1234, 1234]


def test_time_in_state_counts_ticks_of_0_1_s():
    prog = program("""
        state A initial { led black }
        state B terminal { led red }
        transition wait: A -> B when time_in_state > 0.5s
    """)
    run = start(prog, 1)
    fired_at = None
    for tick in range(20):
        run.step(quiet(1), np.ones(1, bool))
        if run.state[0] == 1 and fired_at is None:
            fired_at = tick
    assert fired_at == 6  # time_in_state at tick t is 0.1 t s; 0.6 s > 0.5 s first at t = 6


def test_variables_are_per_robot_and_keep_units():
    prog = program("""
        param step = 1s
        var budget: duration = 2s
        state A initial { led black }
        state B { led red }
        transition grow: A -> B when id == 1 then { budget += step }
        transition back: B -> A when false
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    assert run.vars["budget"].tolist() == [2.0, 3.0, 2.0]


def test_parameter_override_changes_behaviour():
    src = """
        param limit = 0.3s
        state A initial { led black }
        state B terminal { led red }
        transition t: A -> B when time_in_state >= limit
    """
    for limit, ticks in ((0.3, 3), (0.7, 7)):
        run = start(program(src, {"limit": limit}), 1)
        n = 0
        while run.state[0] == 0:
            run.step(quiet(1), np.ones(1, bool))
            n += 1
        assert n == ticks + 1


MESSAGE = """
    message Data[10] {
      explore_time: u16 in ticks @ 0
      robot_id: u16 @ 5
      terminate: flag @ 7
      level: u8 @ 2
    }
"""


def test_message_fields_encode_big_endian_with_their_unit():
    prog = program(MESSAGE + """
        state A initial {
          led black
          on tick { explore_time = 12.3s; robot_id = 300; terminate = true; level = (id + 1) * 999 }
        }
        transition t: A -> A when received.any(terminate and robot_id == 1 and explore_time > 1s and level > 0)
    """)
    run = start(prog, 2)
    run.step(quiet(2), np.ones(2, bool))
    out = run.payload()
    assert out[0, 0:2].tolist() == [0, 123]  # 12.3 s = 123 ticks
    assert out[0, 5:7].tolist() == [1, 44]  # 300 = 0x012C
    assert out[0, 7] == 1
    assert out[0, 2] == 255  # saturates to the u8 range


def test_a_field_written_every_tick_sends_what_it_holds_each_tick():
    """A field written each tick with the values it held is sent as before; written with new
    ones (robot 1's level from the third tick on, NaN from the fifth), it sends them."""
    prog = program(MESSAGE + """
        state A initial {
          led black
          on tick { level = if id == 1 and time >= 0.2s then (if time >= 0.4s then 0 / 0 else 7) else 3 }
        }
        transition t: A -> A when received.any(level > 5)
    """)
    run = start(prog, 2)
    sent = []
    for _ in range(6):
        run.step(quiet(2), np.ones(2, bool))
        sent.append(run.payload()[:, 2].tolist())
    assert sent == [[3, 3], [3, 3], [3, 7], [3, 7], [3, 0], [3, 0]]


def test_received_fields_decode_and_predicates_see_the_receiver():
    prog = program(MESSAGE + """
        var heard: duration = 0s
        state A initial {
          led black
          on tick {
            robot_id = id
            explore_time = 1s
            terminate = false
            level = 0
            heard = received.value(explore_time, where: robot_id == id + 1)
          }
        }
        transition t: A -> A when received.any(terminate)
    """)
    run = start(prog, 2)
    # robot 0 hears robot 1 (id 1, 7.5 s); robot 1 hears robot 0 (id 0, 2 s)
    msgs = [(0, 1, 0.5, 0.0, [0, 75, 0, 0, 0, 0, 1]), (1, 0, 0.5, 0.0, [0, 20, 0, 0, 0, 0, 0])]
    run.step(quiet(2, messages=msgs), np.ones(2, bool))
    assert run.vars["heard"].tolist() == [7.5, 0.0]  # only robot 0's sender has id receiver+1


def test_flags_in_bits_share_a_byte_and_decode_alone():
    prog = program("""
        message Data[2] {
          low:  flag @ 0 bit 0
          high: flag @ 0 bit 7
          mid:  flag @ 0 bit 3
          n:    u8 @ 1
        }
        var heard_low: bool = false
        var heard_high: bool = false
        var heard_mid: bool = false
        state A initial {
          led black
          on tick {
            low = id == 0; high = id >= 1 and time < 0.05s; mid = id == 2; n = 200
            heard_low = received.any(low); heard_high = received.any(high); heard_mid = received.any(mid)
          }
        }
        transition t: A -> A when received.any(n > 0)
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    out = run.payload()
    assert out[:, 0].tolist() == [0b00000001, 0b10000000, 0b10001000]
    assert out[:, 1].tolist() == [200, 200, 200]
    # robot 0 hears a byte with bits 7 and 3 set; robot 1 one with bit 0 only
    msgs = [(0, 2, 0.5, 0.0, [0b10001000, 1]), (1, 0, 0.5, 0.0, [0b00000001, 1])]
    run.step(quiet(3, messages=msgs), ALIVE)
    # `high` turned off (the second tick) clears its bit only
    assert run.payload()[:, 0].tolist() == [0b00000001, 0, 0b00001000]
    assert run.vars["heard_low"].tolist() == [False, True, False]
    assert run.vars["heard_high"].tolist() == [True, False, False]
    assert run.vars["heard_mid"].tolist() == [True, False, False]


def test_conditional_led_and_failed_robots_stay_dark():
    prog = program("""
        state A initial { led if id == 0 then red else blue  move forward }
        transition t: A -> A when false
    """)
    run = start(prog, 3)
    alive = np.array([True, True, False])
    wheels, leds, payload = run.step(quiet(3), alive)
    assert leds.tolist() == [palette.COLOUR_INDEX["red"], palette.COLOUR_INDEX["blue"], palette.OFF]
    assert wheels[2].tolist() == [0.0, 0.0]
    assert wheels[0, 0] > 0 and wheels[0, 0] == pytest.approx(wheels[0, 1])


def test_if_else_in_actions_splits_robots():
    prog = program("""
        var v = 0
        state A initial { led black on tick { if id > 0 { v = 1 } else { v = 2 } } }
        transition t: A -> A when false
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    assert run.vars["v"].tolist() == [2, 1, 1]


def test_target_variables_select_camera_blobs_per_robot():
    prog = program("""
        var anchor: target = goal
        state A initial { led black }
        state Seen terminal { led red }
        transition pick: A -> A when id == 1 and time_in_state < 0.05s then { anchor = red }
        transition see: A -> Seen when camera.sees(anchor, within: 50cm)
    """)
    run = start(prog, 2)
    red = palette.TARGET_INDEX["red"]
    blobs = [(0, red, 0.3, 0.0), (1, red, 0.3, 0.0)]
    run.step(quiet(2, blobs=blobs), np.ones(2, bool))  # robot 1 now anchors on red
    run.step(quiet(2, blobs=blobs), np.ones(2, bool))
    assert [prog.state_names[s] for s in run.state] == ["A", "Seen"]


def test_initial_state_entry_actions_run_once_at_the_start():
    prog = program("""
        var entered = 0
        state A initial { led black on entry { entered += 1 } }
        transition t: A -> A when false
    """)
    run = start(prog, 2)
    for _ in range(3):
        run.step(quiet(2), np.ones(2, bool))
    assert run.vars["entered"].tolist() == [1, 1]


def test_path_when_puts_robots_on_the_path_only_while_it_holds():
    prog = program("""
        var placed = false
        state A initial path when placed { led red on tick { placed = id > 0 } }
        state B path { led blue }
        transition t: A -> B when id == 2
        transition u: B -> A when false
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    # robot 0 is in A but not placed; robot 1 placed; robot 2 moved to B (unconditional)
    assert run.on_path(ALIVE).tolist() == [False, True, True]
    assert run.on_path(np.array([True, False, True])).tolist() == [False, False, True]


def test_and_or_skip_the_right_side_only_where_the_left_decides_every_robot():
    """`and` / `or` give numpy's logical values whether or not the right side is evaluated."""
    prog = program("""
        var a = false
        var b = true
        var c = false
        var d = false
        state A initial {
          led black
          on tick {
            a = id >= 1 and id <= 1; b = id >= 5 and chance(0.5)
            c = id < 5 or chance(0.5); d = id < 1 or id > 1
          }
        }
        state B terminal { led red }
        transition go: A -> B when id >= 7 or id >= 9
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)
    assert run.vars["a"].tolist() == [False, True, False]
    assert run.vars["b"].tolist() == [False, False, False]
    assert run.vars["c"].tolist() == [True, True, True]
    assert run.vars["d"].tolist() == [True, False, True]
    assert [prog.state_names[s] for s in run.state] == ["A", "A", "A"]


def test_group_by_key_is_a_stable_sort_of_the_kept_indices():
    from runtime.sim import kernels

    rng = np.random.default_rng(3)
    for n, n_states in ((0, 1), (1, 3), (50, 7), (1000, 4)):
        state = rng.integers(0, n_states, n).astype(np.int16)
        alive = rng.random(n) < 0.8
        ordered, bounds = kernels.group_by_key(state, alive, n_states)
        robots = np.flatnonzero(alive)
        order = np.argsort(state[robots], kind="stable")
        want = robots[order]
        assert ordered.dtype == want.dtype and np.array_equal(ordered, want)
        assert np.array_equal(bounds, np.searchsorted(state[robots][order], np.arange(n_states + 1)))


def test_a_value_read_while_a_variable_is_written_is_not_kept_for_its_new_value():
    # `reach` is read (by a call kept under its version) while it is assigned: the value kept
    # is of the old `reach`, and the same call after the write reads the new one
    prog = program("""
        var reach: length = 1m
        var seen_after: bool = false
        every tick {
          reach = if camera.sees(red, within: reach) then 0.1m else 1m
          seen_after = camera.sees(red, within: reach)
        }
        state A initial terminal { led black }
    """)
    run = start(prog, 1)
    red = palette.TARGET_INDEX["red"]
    run.step(quiet(1, blobs=[(0, red, 0.5, 0.0)]), np.ones(1, bool))
    assert run.vars["reach"].tolist() == [0.1]
    assert run.vars["seen_after"].tolist() == [False]  # the red blob is 0.5 m away


def test_predicates_over_every_robots_messages_read_the_receivers_values_as_written():
    # every robot alive: the rows are a slice, and the receivers' `x` over them is kept for
    # the tick, until `x` is written
    prog = program(MESSAGE + """
        var x = 1
        var before = 0
        var after = 0
        every tick {
          level = id + 1
          before = received.count(where: level == x)
          x = x + 1
          after = received.count(where: level == x)
        }
        state A initial terminal { led black }
    """)
    run = start(prog, 3)
    # robot 0 hears robots 1 and 2 (levels 2, 3), robot 2 hears robot 0 (level 1)
    msgs = [(0, 1, 0.5, 0.0, [0, 0, 2]), (0, 2, 0.6, 0.0, [0, 0, 3]), (2, 0, 0.5, 0.0, [0, 0, 1])]
    run.step(quiet(3, messages=msgs), ALIVE)
    assert run.vars["before"].tolist() == [0, 0, 1]
    assert run.vars["after"].tolist() == [1, 0, 0]


def test_a_guard_over_robots_with_others_between_reads_their_own_messages():
    # robots 0 and 2 wait in A, robot 1 in B: their rows span robot 1's message, which the
    # predicate is evaluated on (a slice of rows) but the guard never reads
    prog = program(MESSAGE + """
        var x = 0
        state A initial { led black }
        state B { led red }
        state Heard terminal { led blue }
        transition split: A -> B when id == 1 and time_in_state < 0.05s then { x = 1 }
        transition hear: A -> Heard when received.any(where: level == x + 2)
        transition b_hear: B -> Heard when received.any(where: level == x + 5)
    """)
    run = start(prog, 3)
    run.step(quiet(3), ALIVE)  # robot 1 to B (its x is 1)
    # robots 0 and 2 hear level 2; robot 1 hears level 2 too, which is not x + 5 = 6 for it
    msgs = [(0, 1, 0.5, 0.0, [0, 0, 2]), (1, 0, 0.5, 0.0, [0, 0, 2]), (2, 1, 0.5, 0.0, [0, 0, 3])]
    run.step(quiet(3, messages=msgs), ALIVE)
    assert [prog.state_names[s] for s in run.state] == ["Heard", "B", "A"]
    assert run.message_rows(np.array([0, 2])) == slice(0, 3)  # the guard's rows: a slice
    assert run.message_rows(np.array([1])) == slice(1, 2)


def test_overflow_and_nan_in_a_controllers_arithmetic_are_values_not_warnings():
    import warnings

    prog = program("""
        var v = 1
        var w = 0
        state A initial { led red on tick { v += exp(v); w = v - v } }
        transition done: A -> A when w > 0
    """)
    run = start(prog, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning would raise here
        for _ in range(5):  # 1, 3.7, 45, 3.5e19, inf
            run.step(quiet(3), ALIVE)
            run.on_path(ALIVE)
            run.finished(ALIVE)
    assert np.isinf(run.vars["v"]).all() and np.isnan(run.vars["w"]).all()
    assert run.transition_counts.tolist() == [0]  # NaN > 0 is false


def test_fields_are_decoded_from_each_senders_bytes_as_from_each_messages():
    """The world's percepts carry the bytes each robot sent: a field decoded once per sender
    and spread over its messages is the field decoded message by message."""
    from dataclasses import replace

    prog = program(MESSAGE + "state A initial terminal { led black }")
    payloads = np.zeros((3, 10), dtype=np.uint8)
    payloads[:, 0:2] = [[1, 44], [0, 75], [0, 0]]  # explore_time: 300 ticks, 75 ticks, 0
    payloads[:, 2] = [9, 0, 255]  # level
    payloads[:, 5:7] = [[0, 7], [255, 255], [1, 0]]  # robot_id: 7, 65535, 256
    payloads[:, 7] = [1, 0, 1]  # terminate
    receivers, senders = [0, 0, 1, 2], [1, 2, 0, 2]  # robot 2 hears itself: decoding cares not
    by_message = quiet(3, messages=[(r, s, 0.5, 0.0, payloads[s].tolist()) for r, s in zip(receivers, senders)])
    by_sender = replace(by_message, payloads=payloads, _msg_data=None)
    values = {}
    for percepts in (by_message, by_sender):
        run = start(prog, 3)
        run.step(percepts, ALIVE)
        values[percepts is by_sender] = {f: run.received(f) for f in ("explore_time", "level", "robot_id", "terminate")}
    for f, v in values[True].items():
        assert v.dtype == values[False][f].dtype and np.array_equal(v, values[False][f]), f
    assert values[True]["explore_time"].tolist() == [7.5, 0.0, 30.0, 0.0]
    assert values[True]["robot_id"].tolist() == [65535, 256, 7, 256]
    assert values[True]["terminate"].tolist() == [False, True, True, True]


def test_a_right_side_or_branch_that_reads_messages_per_robot_runs_for_the_robots_it_decides():
    """`or`, `and` and `if ... then ... else` whose other side asks the messages a question
    that depends on the robot (its `k`) evaluate that side for the undecided robots alone, on
    their messages alone, and give the values of evaluating it for every robot."""
    prog = program(MESSAGE + """
        var k = 0
        var any_or = false
        var any_and = false
        var count = 0
        every tick {
          level = id + 1
          k = if id == 0 then 0 else 2
          any_or = k == 0 or received.any(level == k)
          any_and = k > 0 and received.any(level == k + 1)
          count = if k == 0 then -1 else received.count(where: level == k)
        }
        state A initial terminal { led black }
    """)
    run = start(prog, 4)
    # robot 0 hears 1 (level 2); robot 1 hears 0 and 2 (levels 1, 3); robot 2 hears 1 (level 2);
    # robot 3 hears 0 and 1 (levels 1, 2)
    msgs = [(0, 1, 0.5, 0.0, [0, 0, 2]), (1, 0, 0.4, 0.0, [0, 0, 1]), (1, 2, 0.5, 0.0, [0, 0, 3]),
            (2, 1, 0.5, 0.0, [0, 0, 2]), (3, 0, 0.3, 0.0, [0, 0, 1]), (3, 1, 0.6, 0.0, [0, 0, 2])]
    rows_seen = []
    over_rows = run.over_rows

    def counting(fn, kind, rows, text, reads):
        rows_seen.append(rows.stop - rows.start if isinstance(rows, slice) else len(rows))
        return over_rows(fn, kind, rows, text, reads)

    run.over_rows = counting
    run.step(quiet(4, messages=msgs), np.ones(4, bool))
    assert run.vars["any_or"].tolist() == [True, False, True, True]
    assert run.vars["any_and"].tolist() == [False, True, False, False]
    assert run.vars["count"].tolist() == [-1, 0, 1, 1]
    # robot 0 is decided by `k == 0` (or) and `k > 0` (and, if): its one message is never read
    assert rows_seen and max(rows_seen) < len(msgs) and all(n == len(msgs) - 1 for n in rows_seen)


def test_message_predicates_chains_give_the_values_of_evaluating_every_operand_on_every_row():
    """A chain of `and` / `or` in a message predicate takes the operands that read only the
    message first and evaluates the others on the rows still undecided: the counts are those
    of the predicate read row by row, whether few or most rows are decided, with a local bound
    around the chain, a constant operand, and `or`; for robots whose rows are a slice from
    the first row (every robot), a slice from a later one (state High) and a list (Sparse)."""
    prog = program(MESSAGE + """
        var k = 0
        var a = 0
        var b = 0
        var c = 0
        var d = 0
        var e = 0
        action count_all "the counts" {
          k = id % 3
          a = received.count(where: robot_id % 3 == k and terminate)
          b = received.count(where: robot_id % 3 == k and level > 0 and sender.range < 0.5m)
          c = received.count(where: robot_id % 3 == k or terminate or level == 4)
          d = received.count(where: let x = level in robot_id % 3 == k and x > 1)
          e = received.count(where: true and k == 1 and not terminate)
        }
        every tick {
          level = id % 5
          robot_id = id
          terminate = id % 7 == 0
        }
        state A initial { led black on tick { do count_all } }
        state High { led red on tick { do count_all } }
        state Sparse { led blue on tick { do count_all } }
        transition few: A -> Sparse when id % 13 == 5
        transition up: A -> High when id >= 20
        stop never
    """)
    n = 40
    rng = np.random.default_rng(5)
    pairs = [(r, s) for r in range(n) for s in range(n) if r != s and rng.random() < 0.4]
    ranges = rng.uniform(0.05, 1.0, len(pairs))
    run = start(prog, n)
    alive = np.ones(n, bool)
    run.step(quiet(n), alive)  # the fields are sent from the first step on; robots move
    payload = run.payload()
    msgs = [(r, s, float(d), 0.0, payload[s].tolist()) for (r, s), d in zip(pairs, ranges)]
    run.step(quiet(n, messages=msgs), alive)
    state = [prog.state_names[x] for x in run.state]
    assert state[5] == state[18] == state[31] == "Sparse" and state[30] == "High" and state[3] == "A"
    want = {name: np.zeros(n) for name in "abcde"}
    for (r, s), d in zip(pairs, ranges):
        k, level, terminate = r % 3, s % 5, s % 7 == 0
        want["a"][r] += s % 3 == k and terminate
        want["b"][r] += s % 3 == k and level > 0 and d < 0.5
        want["c"][r] += s % 3 == k or terminate or level == 4
        want["d"][r] += s % 3 == k and level > 1
        want["e"][r] += k == 1 and not terminate
    for name, counts in want.items():
        assert run.vars[name].tolist() == counts.tolist(), name
    assert 0 < want["a"].sum() < len(pairs) / 4  # few rows pass the message's own question


def test_arithmetic_primitives_give_each_robot_its_own_value_in_any_group():
    """`abs`, `min`, `max`, `clamp`, `floor` and `ceil` over a state's robots (here 1 and 3 of
    5, then every robot) give each robot the value of its own arguments, constants included."""
    prog = program("""
        var a = 0
        var b = 0
        var c = 0
        var d = 0
        action compute "the values" {
          a = abs(1.5 - id)
          b = min(id, 2) + max(id, 3)
          c = clamp(id * 10, 5, 25)
          d = floor(id / 2) + ceil(-0.5) + abs(-2)
        }
        state A initial { led black on tick { do compute } }
        state B { led red on tick { do compute } }
        transition t: A -> B when id == 1 or id == 3
        stop never
    """)
    run = start(prog, 5)
    run.step(quiet(5), np.ones(5, bool))
    want_a = [abs(1.5 - i) for i in range(5)]
    want_b = [min(i, 2) + max(i, 3) for i in range(5)]
    want_c = [min(max(i * 10, 5), 25) for i in range(5)]
    want_d = [i // 2 + 0 + 2 for i in range(5)]
    assert run.vars["a"].tolist() == want_a and run.vars["b"].tolist() == want_b
    assert run.vars["c"].tolist() == want_c and run.vars["d"].tolist() == want_d
    assert [prog.state_names[s] for s in run.state] == ["A", "B", "A", "B", "A"]
