"""The runtime's primitives: the registry matches the catalogue, and values on hand-built
percepts."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from fsmlang import palette
from fsmlang.catalogue import PRIMITIVES
from runtime.sim.primitives import IMPLEMENTATIONS, Context, pose_targets
from runtime.sim.sensors import SENSOR_ANGLES, Percepts

T = palette.TARGET_INDEX
RED, BLUE, WHITE = T["red"], T["blue"], T["white"]
GOAL, NEST = T["goal"], T["nest"]


def bit(*indices):
    return sum(1 << i for i in indices)


def ctx_for(percepts, tick=0, seed=1, **kw):
    return Context(percepts=percepts, tick=tick, seed=seed, n=percepts.n, **kw)


def call(name, ctx, **args):
    out = IMPLEMENTATIONS[name](ctx, **args)
    prim = PRIMITIVES[name]
    if prim.kind == "sender":  # one value per received message
        assert out.shape == (len(ctx.percepts.msg_receiver),), name
    else:
        vector = prim.kind == "motion" or prim.result == "vector"
        assert out.shape == ((ctx.n, 2) if vector else (ctx.n,)), name
    return out


# --------------------------------------------------------------------------- the registry


def test_registry_matches_catalogue_exactly():
    assert set(IMPLEMENTATIONS) == set(PRIMITIVES)


@pytest.mark.parametrize("name", sorted(PRIMITIVES))
def test_signature_matches_catalogue(name):
    params = list(inspect.signature(IMPLEMENTATIONS[name]).parameters.values())
    assert params[0].name == "ctx"
    declared = {p.name: p for p in params[1:] if p.name != "stream"}
    args = PRIMITIVES[name].args
    assert set(declared) == {a.name for a in args}
    for a in args:
        has_default = declared[a.name].default is not inspect.Parameter.empty
        assert has_default == a.optional, (name, a.name)


def test_every_primitive_runs_on_empty_percepts():
    p = Percepts.build(3)
    ctx = ctx_for(p)
    values = {"target": bit(RED), "a": 1.0, "b": 2.0, "x": 1.5, "p": 0.5, "low": 0.0, "high": 1.0,
              "where": np.zeros(0, bool), "of": np.zeros(0), "distance": 0.5, "n": 2.0,
              "spread": 0.1, "within": 0.5, "side": 1.0, "y": 0.5, "v": np.ones((3, 2)),
              "sensor": 2, "kind": "food", "default": 7.0}
    for name, prim in PRIMITIVES.items():
        args = {a.name: values[a.name] for a in prim.args}
        if name == "align":
            args = {"a": bit(RED), "b": bit(BLUE)}
        if name == "midway_senders":
            args = {"a": np.zeros(0, bool), "b": np.zeros(0, bool)}
        call(name, ctx, **args)



def test_primitives_marked_per_site_are_those_that_take_a_stream():
    for name, prim in PRIMITIVES.items():
        takes = "stream" in inspect.signature(IMPLEMENTATIONS[name]).parameters
        assert prim.per_site == takes, name

# --------------------------------------------------------------------------- scalars


def test_time_id_arithmetic():
    p = Percepts.build(3)
    ctx = ctx_for(p, tick=25, time_in_state=np.array([0.0, 1.5, 3.0]),
                  ticks_in_state=np.array([0, 15, 30]))
    assert list(call("time", ctx)) == [2.5, 2.5, 2.5]
    assert list(call("time_in_state", ctx)) == [0.0, 1.5, 3.0]
    assert list(call("ticks_in_state", ctx)) == [0, 15, 30]
    assert list(call("id", ctx)) == [0.0, 1.0, 2.0]
    assert list(call("min", ctx, a=np.array([1.0, 5.0, 3.0]), b=2.0)) == [1.0, 2.0, 2.0]
    assert list(call("max", ctx, a=np.array([1.0, 5.0, 3.0]), b=2.0)) == [2.0, 5.0, 3.0]
    assert list(call("abs", ctx, a=np.array([-1.0, 5.0, -0.5]))) == [1.0, 5.0, 0.5]
    assert list(call("ceil", ctx, x=1.2)) == [2.0, 2.0, 2.0]
    assert list(call("floor", ctx, x=np.array([1.7, -0.2, 3.0]))) == [1.0, -1.0, 3.0]


def test_chance_and_uniform_are_seeded_per_site():
    p = Percepts.build(2000)
    ctx = ctx_for(p, tick=4)
    a = call("chance", ctx, p=0.3, stream=1)
    assert np.array_equal(a, call("chance", ctx, p=0.3, stream=1))
    assert not np.array_equal(a, call("chance", ctx, p=0.3, stream=2))
    assert 0.25 < a.mean() < 0.35
    u = call("uniform", ctx, low=2.0, high=4.0, stream=1)
    assert u.min() >= 2.0 and u.max() < 4.0
    assert not call("chance", ctx, p=0.0, stream=3).any()
    assert call("chance", ctx, p=1.0, stream=3).all()
    # a subset of robots draws the same values (counter-based, independent of the others)
    sub = ctx_for(Percepts.build(3), tick=4, robots=np.array([5, 17, 1999]))
    assert np.array_equal(call("uniform", sub, low=2.0, high=4.0, stream=1), u[[5, 17, 1999]])


# --------------------------------------------------------------------------- proximity, light


def test_diffuse():
    prox = np.zeros((4, 24))
    # robot 0: nothing -> straight; robot 1: obstacle at sensor 2 (37.5 deg left)
    prox[1, 2] = 0.5
    # robot 2: a faint reading within +-5 deg?  sensors sit at +-7.5 deg, so use two symmetric
    # readings whose sum points straight ahead with |acc| < 0.1 -> still straight
    prox[2, 0] = prox[2, 23] = 0.3
    # robot 3: a wall touching the front six rays, |acc| = 2 (cos 7.5 + cos 22.5 + cos 37.5) / 24
    # = 0.226 >= 0.1: head away from it (ARGoS averages over all 24 rays, so two saturated rays
    # alone, |acc| = 0.083, would still go straight)
    prox[3, [21, 22, 23, 0, 1, 2]] = 1.0
    ctx = ctx_for(Percepts.build(4, proximity=prox))
    v = call("diffuse", ctx)
    assert v[0] == pytest.approx([1.0, 0.0])
    a = SENSOR_ANGLES[2]
    assert v[1] == pytest.approx([-math.cos(a), -math.sin(a)])
    acc2 = 0.6 * math.cos(SENSOR_ANGLES[0]) / 24
    assert acc2 < 0.1
    assert v[2] == pytest.approx([1.0, 0.0])
    assert v[3] == pytest.approx([-1.0, 0.0], abs=1e-12)


def test_slide_turns_away_from_the_obstacle_by_90_degrees():
    prox = np.zeros((3, 24))
    prox[1, [23, 0]] = 1.0  # a wall straight ahead: away is backwards (-1, 0)
    prox[2, [23, 0]] = 1.0
    ctx = ctx_for(Percepts.build(3, proximity=prox))
    v = call("slide", ctx, side=np.array([1.0, 1.0, -1.0]))
    assert v[0] == pytest.approx([0.0, 0.0])  # clear: nothing to slide along
    assert v[1] == pytest.approx([0.0, -1.0], abs=1e-12)  # away (-1, 0) turned left
    assert v[2] == pytest.approx([0.0, 1.0], abs=1e-12)  # ... and right


def test_obstacle_near_and_light():
    prox = np.zeros((2, 24))
    prox[1, 5] = 0.0100527 / (0.04 + 0.000163144)  # 4 cm away
    light = np.zeros((2, 24))
    light[0, 6] = 0.5  # sensor 6 at 97.5 deg
    light[0, 5] = 0.25
    ctx = ctx_for(Percepts.build(2, proximity=prox, light=light))
    assert list(call("obstacle_near", ctx)) == [False, True]
    assert list(call("obstacle_near", ctx, within=0.05)) == [False, True]
    assert list(call("obstacle_near", ctx, within=0.03)) == [False, False]
    assert list(call("light", ctx)) == [0.75, 0.0]
    toward = call("toward_light", ctx)
    raw = 0.5 * np.array([math.cos(SENSOR_ANGLES[6]), math.sin(SENSOR_ANGLES[6])]) + \
        0.25 * np.array([math.cos(SENSOR_ANGLES[5]), math.sin(SENSOR_ANGLES[5])])
    assert toward[0] == pytest.approx(raw / np.linalg.norm(raw))
    assert list(toward[1]) == [0.0, 0.0]
    assert call("away_from_light", ctx)[0] == pytest.approx(-raw / np.linalg.norm(raw))


def test_on_nest():
    ctx = ctx_for(Percepts.build(2, on_nest=[True, False]))
    assert list(call("on_nest", ctx)) == [True, False]


# --------------------------------------------------------------------------- camera


def camera_ctx():
    blobs = [
        (0, RED, 0.8, math.pi / 2),  # robot 0: red at 0.8 m to the left
        (0, RED, 0.3, 0.0),  # ... and red 0.3 m ahead (nearest)
        (0, BLUE, 0.5, math.pi),  # blue behind
        (1, GOAL, 0.2, -math.pi / 2),  # robot 1: the goal on its right
        # robot 2 sees nothing
    ]
    return ctx_for(Percepts.build(3, blobs=blobs))


def test_camera_queries():
    ctx = camera_ctx()
    assert list(call("camera.sees", ctx, target=bit(RED))) == [True, False, False]
    assert list(call("camera.sees", ctx, target=bit(RED), within=0.2)) == [False, False, False]
    assert list(call("camera.sees", ctx, target=bit(RED, GOAL), within=0.3)) == [True, True, False]
    assert list(call("camera.count", ctx, target=bit(RED))) == [2, 0, 0]
    assert list(call("camera.count", ctx, target=bit(RED, BLUE), within=0.6)) == [2, 0, 0]
    assert list(call("camera.distance", ctx, target=bit(BLUE, GOAL))) == [0.5, 0.2, np.inf]
    assert list(call("camera.bearing", ctx, target=bit(RED))) == [0.0, 0.0, 0.0]
    assert call("camera.bearing", ctx, target=bit(BLUE, GOAL)) == pytest.approx(
        [math.pi, -math.pi / 2, 0.0])


def test_approach_and_repel():
    ctx = camera_ctx()
    assert call("approach", ctx, target=bit(RED)) == pytest.approx(
        np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]))
    assert call("approach", ctx, target=bit(GOAL))[1] == pytest.approx([0.0, -1.0])
    # repel from both reds (0.3 m ahead, 0.8 m left): (-1, 0) + (0, -1)
    r = call("repel", ctx, target=bit(RED))
    assert r[0] == pytest.approx([-1.0, -1.0])
    assert r[1] == pytest.approx([0.0, 0.0])
    assert call("repel", ctx, target=bit(RED), within=0.5)[0] == pytest.approx([-1.0, 0.0])


def test_keep():
    blobs = [(0, RED, 1.0, math.pi / 2), (1, RED, 0.4, math.pi / 2), (2, RED, 0.7, 0.3)]
    ctx = ctx_for(Percepts.build(4, blobs=blobs))
    v = call("keep", ctx, target=bit(RED), distance=0.7)
    assert v[0] == pytest.approx([0.0, 1.0], abs=1e-12)  # too far: toward
    assert v[1] == pytest.approx([0.0, -1.0], abs=1e-12)  # too close: away
    assert v[2] == pytest.approx([0.0, 0.0])  # at the distance
    assert v[3] == pytest.approx([0.0, 0.0])  # nothing seen
    # distance may be per robot
    v = call("keep", ctx, target=bit(RED), distance=np.array([1.5, 0.2, 0.7, 0.7]))
    assert v[0] == pytest.approx([0.0, -1.0], abs=1e-12)
    assert v[1] == pytest.approx([0.0, 1.0], abs=1e-12)


def test_align():
    # robot 0: red 1 m ahead-left at (1, 1), blue at (1, -1): nearest segment point (1, 0)
    # robot 1: red at (2, 0) and blue at (2, 2): the segment's nearest point is the red end
    # robot 2: on the segment already; robot 3: sees only red
    blobs = [
        (0, RED, math.sqrt(2), math.pi / 4), (0, BLUE, math.sqrt(2), -math.pi / 4),
        (1, RED, 2.0, 0.0), (1, BLUE, math.sqrt(8), math.pi / 4),
        (2, RED, 1.0, math.pi / 2), (2, BLUE, 1.0, -math.pi / 2),
        (3, RED, 1.0, 0.0),
    ]
    ctx = ctx_for(Percepts.build(4, blobs=blobs))
    v = call("align", ctx, a=bit(RED), b=bit(BLUE))
    assert v[0] == pytest.approx([1.0, 0.0], abs=1e-12)
    assert v[1] == pytest.approx([1.0, 0.0], abs=1e-12)
    assert v[2] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert v[3] == pytest.approx([0.0, 0.0])


def test_forward_hold_wander_pose():
    p = Percepts.build(2, position=[(0.0, 0.0), (1.0, 1.0)], heading=[0.0, math.pi / 2])
    ctx = ctx_for(p)
    assert call("forward", ctx) == pytest.approx(np.array([[1.0, 0.0], [1.0, 0.0]]))
    assert call("hold", ctx) == pytest.approx(np.zeros((2, 2)))
    w0 = call("wander", ctx, spread=0.2, stream=4)
    assert w0 == pytest.approx(np.array([[1.0, 0.0], [1.0, 0.0]]))  # starts straight ahead
    ctx.tick = 1
    w1 = call("wander", ctx, spread=0.2, stream=4)
    turn = np.arctan2(w1[:, 1], w1[:, 0])
    assert np.all(np.abs(turn) <= 0.2) and np.any(turn != 0.0)
    assert np.array_equal(w1, call("wander", ctx, spread=0.2, stream=4))  # once per tick
    # pose targets: robot 1 faces +y; the point (1, 3) is straight ahead, (3, 1) to its right
    assert pose_targets(ctx, (1.0, 3.0))[1] == pytest.approx([1.0, 0.0])
    assert pose_targets(ctx, (3.0, 1.0))[1] == pytest.approx([0.0, -1.0])


# --------------------------------------------------------------------------- messages


def message_ctx():
    # robot 0 hears robot 1 (1.0 m) and robot 2 (2.0 m); robot 1 hears robot 0; robot 2 nothing
    messages = [
        (0, 2, 2.0, 0.5, [7, 0, 1]),
        (0, 1, 1.0, -0.5, [3, 0, 0]),
        (1, 0, 1.0, 2.0, [9, 1, 1]),
    ]
    p = Percepts.build(3, messages=messages)
    return ctx_for(p), p


def test_received_queries():
    ctx, p = message_ctx()
    assert list(p.msg_sender) == [1, 2, 0]  # sorted by receiver then range
    field0 = p.msg_data[:, 0].astype(float)
    flag2 = p.msg_data[:, 2] == 1
    assert list(call("received.any", ctx, where=flag2)) == [True, True, False]
    assert list(call("received.any", ctx, where=field0 > 5)) == [True, True, False]
    assert list(call("received.count", ctx, where=np.ones(3, bool))) == [2, 1, 0]
    assert list(call("received.count", ctx, where=field0 < 8)) == [2, 0, 0]
    assert list(call("received.value", ctx, of=field0)) == [3.0, 9.0, 0.0]  # nearest sender
    assert list(call("received.value", ctx, of=field0, where=flag2)) == [7.0, 9.0, 0.0]
    assert list(call("received.max", ctx, of=field0)) == [7.0, 9.0, 0.0]
    assert list(call("received.max", ctx, of=field0, where=field0 < 5)) == [3.0, 0.0, 0.0]
    assert list(call("received.distance", ctx, where=flag2)) == [2.0, 1.0, np.inf]
    assert list(call("received.distance", ctx, where=np.ones(3, bool))) == [1.0, 1.0, np.inf]


def test_received_value_min_max_mean_give_the_default_where_no_message_is_picked():
    ctx, p = message_ctx()
    field0 = p.msg_data[:, 0].astype(float)
    own = np.array([10.0, 20.0, 30.0])  # each robot's default: its own value
    for name in ("received.value", "received.min", "received.max", "received.mean"):
        # robot 2 hears nobody; with `where` robots 1 and 2 pick nothing
        assert call(name, ctx, of=field0, default=own)[2] == 30.0, name
        picked = call(name, ctx, of=field0, where=field0 < 5, default=own)
        assert list(picked[1:]) == [20.0, 30.0], name
        assert picked[0] == 3.0, name  # robot 0 hears field 3 (and 7): the default does not apply
        assert call(name, ctx, of=field0, default=-1.0)[2] == -1.0, name  # one value for all
        assert call(name, ctx, of=field0)[2] == 0.0, name  # without it: 0, as before
    assert list(call("received.min", ctx, of=field0, default=own)) == [3.0, 9.0, 30.0]
    assert list(call("received.max", ctx, of=field0, default=own)) == [7.0, 9.0, 30.0]


def test_a_hop_count_gradient_from_one_robot_settles_to_the_hops_of_the_message_graph(tmp_path):
    """The Kilobot gradient, written with the language alone: robot 0 says 0, every other robot
    one more than the least it hears within 50 cm (`default`: far, where it hears nobody).
    Standing still, the swarm settles to each robot's hops from robot 0 over the links of 50 cm;
    robots cut off from it count up from the first tick's messages (every field starts at 0), one
    hop a tick, to `far` (a distance-vector gradient's counting to infinity, bounded)."""
    from collections import deque

    import runtime
    from fsmlang.builder import load
    from runtime.sim.arena import arena_from_dict

    path = tmp_path / "gradient.fsm"
    path.write_text("""behavior gradient "hop count from robot 0"
param far = 250
var g = 250 "hops from robot 0"
message Data[1] { hops: u8 @ 0 "the sender's hop count" }
every tick {
  g = if id == 0 then 0 else min(far, received.min(hops, within: 50cm, default: far) + 1)
  hops = g
}
state Still initial "stands" { led red move hold }
stop never
record g
""")
    compiled = load(path)
    assert compiled.ok, compiled.diagnostics
    arena = arena_from_dict({"name": "floor", "size": [4.0, 4.0], "start": {"rect": [0.2, 0.2, 3.8, 3.8]}})
    run = runtime.simulate(compiled.graph, arena, robots=40, seed=3, max_ticks=300, trace=True)
    pos = run.trace.position[-1].astype(np.float64)
    near = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1)) <= 0.5
    hops = np.full(40, 250)
    hops[0], todo = 0, deque([0])
    while todo:
        i = todo.popleft()
        for j in np.flatnonzero(near[i]):
            if hops[j] == 250 and j != i:
                hops[j] = hops[i] + 1
                todo.append(j)
    got = run.trace.extra["g"][-1]
    assert (hops > 1).any() and (hops == 250).any()  # a gradient several hops deep, and strays
    assert got.tolist() == hops.tolist()


def test_motions_toward_a_sender():
    ctx, p = message_ctx()
    flag2 = p.msg_data[:, 2] == 1
    everyone = np.ones(3, bool)
    # robot 0: nearest sender robot 1 at bearing -0.5; with flag2 robot 2 at bearing 0.5
    v = call("approach_sender", ctx, where=everyone)
    assert v[0] == pytest.approx([math.cos(-0.5), math.sin(-0.5)])
    assert v[1] == pytest.approx([math.cos(2.0), math.sin(2.0)])
    assert v[2] == pytest.approx([0.0, 0.0])  # hears nobody
    assert call("approach_sender", ctx, where=flag2)[0] == pytest.approx([math.cos(0.5), math.sin(0.5)])
    # keep 1.5 m: robot 0 is 1.0 m from robot 1 (too close: away), robot 1 too (away from 0);
    # keep 1.5 m from the flag2 sender (robot 2, 2.0 m away): toward it
    v = call("keep_sender", ctx, where=everyone, distance=1.5)
    assert v[0] == pytest.approx([-math.cos(-0.5), -math.sin(-0.5)])
    assert v[1] == pytest.approx([-math.cos(2.0), -math.sin(2.0)])
    assert v[2] == pytest.approx([0.0, 0.0])
    assert call("keep_sender", ctx, where=flag2, distance=1.5)[0] == pytest.approx(
        [math.cos(0.5), math.sin(0.5)])
    assert call("keep_sender", ctx, where=everyone, distance=1.0)[0] == pytest.approx([0.0, 0.0])



def test_midway_between_senders():
    # robot 0 hears robot 1 at (1, 1) (field 0 = 1) and robot 2 at (3, -1) (field 0 = 2): toward
    # the midpoint (2, 0); robot 1 hears only robot 0 (field 0 = 1): zero; robot 2 nothing
    messages = [
        (0, 1, math.sqrt(2), math.pi / 4, [1, 0, 0]),
        (0, 2, math.sqrt(10), math.atan2(-1, 3), [2, 0, 0]),
        (1, 0, 1.0, 0.0, [1, 0, 0]),
    ]
    p = Percepts.build(3, messages=messages)
    ctx = ctx_for(p)
    field0 = p.msg_data[:, 0]
    v = call("midway_senders", ctx, a=field0 == 1, b=field0 == 2)
    assert v[0] == pytest.approx([1.0, 0.0], abs=1e-12)
    assert v[1] == pytest.approx([0.0, 0.0])
    assert v[2] == pytest.approx([0.0, 0.0])
    # the two senders the other way round: the same point; at the midpoint itself: zero
    assert call("midway_senders", ctx, a=field0 == 2, b=field0 == 1)[0] == pytest.approx([1.0, 0.0], abs=1e-12)
    at = Percepts.build(1, messages=[(0, 1, 1.0, 0.0, [1, 0, 0]), (0, 2, 1.0, math.pi, [2, 0, 0])])
    f = at.msg_data[:, 0]
    assert call("midway_senders", ctx_for(at), a=f == 1, b=f == 2)[0] == pytest.approx([0.0, 0.0])


def test_position_and_go_to():
    # robot 0 at (1, 2) facing +y, robot 1 at (3, 1) facing -x, robot 2 at (0.5, 0.5) facing +x
    p = Percepts.build(3, position=[[1.0, 2.0], [3.0, 1.0], [0.5, 0.5]], heading=[math.pi / 2, math.pi, 0.0])
    ctx = ctx_for(p)
    assert list(call("position.x", ctx)) == [1.0, 3.0, 0.5]
    assert list(call("position.y", ctx)) == [2.0, 1.0, 0.5]
    # toward (2, 2): for robot 0 the point is 1 m along world +x, to its right (robot frame -y);
    # for robot 1 it is at (-1, 1) in the world, ahead and to the right; for robot 2 (facing +x)
    # at (1.5, 1.5), ahead and 45 degrees to the left
    v = call("go_to", ctx, x=2.0, y=2.0)
    assert v[0] == pytest.approx([0.0, -1.0], abs=1e-12)
    assert v[1] == pytest.approx([math.sqrt(0.5), -math.sqrt(0.5)])
    assert v[2] == pytest.approx([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    # per-robot points (stored variables): each robot back to where it was is zero
    back = call("go_to", ctx, x=np.array([1.0, 3.0, 0.5]), y=np.array([2.0, 1.0, 0.504]))
    assert back == pytest.approx(np.zeros((3, 2)))


# --------------------------------------------------------------------------- rng


def test_counter_based_rng():
    from runtime.sim import rng

    ids = np.arange(10_000)
    u = rng.uniform01(9, 3, 17, ids)
    assert u.dtype == np.float64 and u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01
    assert np.array_equal(u, rng.uniform01(9, 3, 17, ids))  # same inputs, same bits
    assert np.array_equal(u[[7, 3, 9000]], rng.uniform01(9, 3, 17, np.array([7, 3, 9000])))
    for other in (rng.uniform01(10, 3, 17, ids), rng.uniform01(9, 4, 17, ids),
                  rng.uniform01(9, 3, 18, ids)):
        assert np.mean(other == u) < 0.001
        assert abs(np.corrcoef(other, u)[0, 1]) < 0.05
    z = rng.normal(9, 3, 17, ids)
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1.0) < 0.05
    big = np.array([2**40 + 5, 2**62], dtype=np.uint64)  # pair keys are wide
    assert np.array_equal(rng.uniform01(1, 2, 3, big), rng.uniform01(1, 2, 3, big))
