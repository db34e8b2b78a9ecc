"""Bug-style navigation along the light's field (`toward_light_around`, `away_from_light_around`)
and toward a point (`go_to_around`): the boundary-following rule on hand-built percepts, and
robots trapped behind an obstacle that get home (or to the point) with it where the plain
potential field (or the straight line) keeps them there."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsmlang.builder import load
from runtime.sim.arena import arena_from_dict
from runtime.sim.primitives import IMPLEMENTATIONS, Context
from runtime.sim.sensors import Percepts

LIGHT_AHEAD = np.zeros((1, 24))
LIGHT_AHEAD[0, [23, 0]] = 0.5  # the light straight ahead (rays at -7.5 and +7.5 deg)
WALL_AHEAD = np.zeros((1, 24))
WALL_AHEAD[0, [23, 0]] = 1.0


def _ctx(tick, proximity, light, messages=(), ticks_in_state=5, state=None):
    p = Percepts.build(1, proximity=proximity, light=light, messages=messages)
    return Context(percepts=p, tick=tick, seed=1, n=1, ticks_in_state=np.array([ticks_in_state]),
                   state={} if state is None else state)


def _around(ctx, side=1.0):
    return IMPLEMENTATIONS["toward_light_around"](ctx, side=side, stream=3)


def test_clear_way_goes_up_the_field():
    v = _around(_ctx(0, np.zeros((1, 24)), LIGHT_AHEAD))
    assert v[0] == pytest.approx([1.0, 0.0])


def test_a_wall_in_the_way_is_followed_until_the_robot_is_better_off():
    state = {}
    # Tick 0: the wall is between the robot and the light: follow it, wall on the left (side > 0),
    # i.e. away from it (backwards) turned left.
    v = _around(_ctx(0, WALL_AHEAD, LIGHT_AHEAD, state=state), side=1.0)
    assert v[0] == pytest.approx([0.0, -1.0], abs=1e-12)
    # Tick 1: the wall is out of sight but the light is no brighter than where it was met: the
    # robot turns toward its side to find the boundary again (it does not head for the light).
    v = _around(_ctx(1, np.zeros((1, 24)), LIGHT_AHEAD, state=state), side=1.0)
    assert v[0, 1] > 0.5 and v[0, 0] < 0.9
    # Tick 2: clear, and the light reads 10 % brighter than where the wall was met: leave it.
    v = _around(_ctx(2, np.zeros((1, 24)), 1.1 * LIGHT_AHEAD, state=state), side=1.0)
    assert v[0] == pytest.approx([1.0, 0.0])


def test_side_zero_follows_the_way_the_field_leans_and_keeps_it():
    lean_left = np.zeros((1, 24))
    lean_left[0, [0, 1]] = 0.5  # the light 15 deg to the left of the wall ahead
    lean_right = np.zeros((1, 24))
    lean_right[0, [22, 23]] = 0.5
    assert _around(_ctx(0, WALL_AHEAD, lean_left), side=0.0)[0] == pytest.approx([0.0, 1.0], abs=1e-12)
    state = {}
    assert _around(_ctx(0, WALL_AHEAD, lean_right, state=state), side=0.0)[0] == pytest.approx(
        [0.0, -1.0], abs=1e-12)
    # Chosen where the wall was met: the field leaning the other way later does not turn it.
    assert _around(_ctx(1, WALL_AHEAD, lean_left, state=state), side=0.0)[0] == pytest.approx(
        [0.0, -1.0], abs=1e-12)


def test_light_lean_names_the_side_that_side_zero_follows():
    lean_left = np.zeros((1, 24))
    lean_left[0, [0, 1]] = 0.5  # the light 15 deg to the left of the wall ahead
    lean_right = np.zeros((1, 24))
    lean_right[0, [22, 23]] = 0.5
    wall_left = np.zeros((1, 24))
    wall_left[0, [5, 6]] = 1.0  # a wall at 90 deg, the light straight ahead along it
    lean = IMPLEMENTATIONS["light_lean"]
    # it leans left: the robot turns left, the wall on its right (side -1)
    assert lean(_ctx(0, WALL_AHEAD, lean_left)).tolist() == [-1.0]
    assert lean(_ctx(0, WALL_AHEAD, lean_right)).tolist() == [1.0]
    assert lean(_ctx(0, np.zeros((1, 24)), lean_left)).tolist() == [0.0]  # no obstacle seen
    assert lean(_ctx(0, wall_left, LIGHT_AHEAD)).tolist() == [1.0]  # ahead, wall on the left
    for light in (lean_left, lean_right):
        side = lean(_ctx(0, WALL_AHEAD, light))
        assert _around(_ctx(0, WALL_AHEAD, light), side=side[0])[0] == pytest.approx(
            _around(_ctx(0, WALL_AHEAD, light), side=0.0)[0])


def test_a_robot_in_the_way_is_not_a_boundary():
    # The same readings, but a robot 20 cm straight ahead explains them (range-and-bearing).
    def two(neighbour_at):
        prox = np.vstack([WALL_AHEAD, np.zeros((1, 24))])
        light = np.vstack([LIGHT_AHEAD, LIGHT_AHEAD])
        p = Percepts.build(2, position=[(0.0, 0.0), neighbour_at], proximity=prox, light=light,
                           messages=[(0, 1, 0.2, math.atan2(neighbour_at[1], neighbour_at[0]))])
        ctx = Context(percepts=p, tick=0, seed=1, n=2, ticks_in_state=np.array([5, 5]), state={})
        return _around(ctx)[0]

    assert two((0.2, 0.0)) == pytest.approx([1.0, 0.0])
    # ... while a robot beside (90 deg) does not hide a wall ahead.
    assert two((0.0, 0.2)) == pytest.approx([0.0, -1.0], abs=1e-12)


def test_entering_a_state_starts_afresh():
    state = {}
    _around(_ctx(0, WALL_AHEAD, LIGHT_AHEAD, state=state))
    v = _around(_ctx(1, np.zeros((1, 24)), LIGHT_AHEAD, state=state, ticks_in_state=0))
    assert v[0] == pytest.approx([1.0, 0.0])


def test_away_from_the_light_around_is_the_mirror():
    v = IMPLEMENTATIONS["away_from_light_around"](_ctx(0, np.zeros((1, 24)), LIGHT_AHEAD), side=1.0)
    assert v[0] == pytest.approx([-1.0, 0.0])


def _to_point(tick, proximity, position, point=(2.0, 0.0), state=None, side=1.0):
    p = Percepts.build(1, position=[position], proximity=proximity, light=np.zeros((1, 24)))
    ctx = Context(percepts=p, tick=tick, seed=1, n=1, ticks_in_state=np.array([5]),
                  state={} if state is None else state)
    return IMPLEMENTATIONS["go_to_around"](ctx, x=point[0], y=point[1], side=side, stream=4)


def test_go_to_around_heads_for_the_point_where_the_way_is_clear_and_stops_at_it():
    clear = np.zeros((1, 24))
    assert _to_point(0, clear, (0.0, 0.0))[0] == pytest.approx([1.0, 0.0])
    assert _to_point(0, clear, (0.0, 0.0), point=(0.0, -3.0))[0] == pytest.approx([0.0, -1.0], abs=1e-12)
    assert _to_point(0, clear, (2.0, 0.0))[0].tolist() == [0.0, 0.0]  # there


def test_go_to_around_follows_a_wall_until_it_is_nearer_the_point_than_where_it_met_it():
    state, clear = {}, np.zeros((1, 24))
    # the wall between the robot (2 m from the point) and the point: along it, wall on the left
    assert _to_point(0, WALL_AHEAD, (0.0, 0.0), state=state)[0] == pytest.approx([0.0, -1.0], abs=1e-12)
    # the wall out of sight, no nearer (it slid sideways): turn toward the side, not the point
    v = _to_point(1, clear, (0.0, -0.5), state=state)[0]
    assert not v == pytest.approx(_to_point(1, clear, (0.0, -0.5))[0])
    # clear, and 10 % nearer than where it met the wall: leave it for the point
    assert _to_point(2, clear, (0.2, 0.0), state=state)[0] == pytest.approx([1.0, 0.0])


# A pocket: a box hangs from the top wall between the robots and the light; the robots start
# in the corner behind it, where the light's field pushes them into the box.
POCKET = {
    "name": "pocket", "description": "robots behind a box hanging from the top wall",
    "size": [8.0, 4.0], "goal": [7.5, 0.5],
    "nest": {"rect": [0.2, 0.5, 2.2, 3.5]},
    "light": {"position": [1.2, 2.0], "intensity": 3.0},
    "obstacle": [{"rect": [3.6, 0.8, 4.4, 4.0]}],
    "start": {"rect": [4.55, 2.6, 5.6, 3.8]},
}

# Six robots in that corner with one motion to a terminal state: how many of them get there,
# over four seeds. `{move}` is the motion; `{done}` the guard of getting there.
BEHIND_THE_BOX = """
behavior behind "from behind an obstacle"
var side = 1
state Go initial "the motion under test" {{
  led cyan
  move {move}
  on entry {{ side = if chance(0.5) then 1 else -1 }}
}}
state There terminal "got there" {{ led white move hold }}
transition a "there": Go -> There when {done}
"""


def _got_there(tmp_path, move: str, done: str, ticks: int) -> int:
    from runtime.sim.simulate import simulate

    path = tmp_path / "behind.fsm"
    path.write_text(BEHIND_THE_BOX.format(move=move, done=done))
    compiled = load(path)
    assert compiled.ok, compiled.diagnostics
    return sum(simulate(compiled.graph, arena_from_dict(POCKET), 6, seed, max_ticks=ticks).summary()
               ["state_counts"]["There"] for seed in (1, 2, 3, 4))


@pytest.mark.slow
def test_robots_behind_an_obstacle_get_home_around_it_far_more_often_than_by_the_plain_field(tmp_path):
    """6,000 ticks. The Bug rule brings most of them home; the plain field with sliding leaves
    most circling behind the box. (The Bug rule is not perfect: with seed 2 three robots stay on
    the box's face near the foot of the light's perpendicular, 1.5-1.9 m up with the light 2 m
    up, where the field's lean along the face turns; the controllers switch side after a stall,
    this bare behaviour does not.)"""
    bug = _got_there(tmp_path, "toward_light_around(side) + 0.3 * diffuse", "on_nest", 6000)
    plain = _got_there(tmp_path, "toward_light + diffuse + 1.5 * slide(side)", "on_nest", 6000)
    assert bug >= 20 and plain <= 14, (bug, plain)  # of 24


@pytest.mark.slow
def test_robots_behind_an_obstacle_reach_a_point_around_it_far_more_often_than_by_the_straight_line(tmp_path):
    """The point on the box's other side (the straight line runs into the box), 2,500 ticks:
    `go_to_around` against `go_to` with sliding (23 against 8 of 24 when written)."""
    at_point = "abs(position.x - 2.5m) < 30cm and abs(position.y - 3m) < 30cm"
    bug = _got_there(tmp_path, "go_to_around(2.5m, 3m, side) + 0.3 * diffuse", at_point, 2500)
    straight = _got_there(tmp_path, "go_to(2.5m, 3m) + diffuse + 1.5 * slide(side)", at_point, 2500)
    assert bug >= 20 and straight <= 14, (bug, straight)  # of 24
