"""Each sensor against values computed by hand from its documented formula."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsmlang import palette
from runtime.sim import kernels
from runtime.sim.arena import Arena
from runtime.sim.sensors import FOOTBOT_RADIUS as R
from runtime.sim.sensors import (
    SENSOR_ANGLES,
    Percepts,
    light_readings,
    proximity_distance,
    proximity_reading,
)
from runtime.sim.world import World, WorldConfig

RED = palette.COLOUR_INDEX["red"]
OFF = palette.OFF


def rect(x0, y0, x1, y1):
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def arena(width=8.0, height=4.0, obstacles=(), light=(7.5, 3.5), intensity=3.0,
          goal=(7.5, 0.5), nest=((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))):
    return Arena(name="test", width=width, height=height, nest=nest, light_position=light,
                 light_intensity=intensity, goal=goal, start=nest, obstacles=tuple(obstacles))


def world(a, positions, headings, **cfg):
    pos = np.asarray(positions, dtype=float)
    return World(a, len(pos), seed=7, config=WorldConfig(**cfg), positions=pos,
                 headings=np.asarray(headings, dtype=float))


def sense(w, leds=None, payload=None):
    leds = np.full(w.n, RED) if leds is None else np.asarray(leds)
    payload = np.zeros((w.n, w.config.rab_bytes), np.uint8) if payload is None else payload
    return w.sense(leds, payload)


def blobs_of(p, i):
    s = slice(p.blob_start[i], p.blob_start[i + 1])
    return p.blob_colour[s], p.blob_distance[s], p.blob_angle[s]


def messages_of(p, i):
    s = slice(p.msg_start[i], p.msg_start[i + 1])
    return p.msg_sender[s], p.msg_range[s], p.msg_bearing[s], p.msg_data[s]


# --------------------------------------------------------------------------- proximity


def argos_prox(d):
    return 1.0 if d < 0.009889556 else min(1.0, 0.0100527 / (d + 0.000163144))


def test_proximity_formula_by_hand():
    assert proximity_reading(np.array([np.inf]))[0] == 0.0
    assert proximity_reading(np.array([0.0]))[0] == 1.0
    assert proximity_reading(np.array([0.05]))[0] == pytest.approx(0.0100527 / 0.050163144)
    assert proximity_reading(np.array([0.1]))[0] == pytest.approx(0.100363, abs=1e-6)
    d = np.array([0.02, 0.05, 0.09])
    assert np.allclose(proximity_distance(proximity_reading(d)), d)


def test_proximity_wall_ahead():
    # Ray 0 points at +7.5 deg; turn the robot by -7.5 deg so ray 0 looks straight along +x at
    # an obstacle face 5 cm beyond the body's edge.
    gap = 0.05
    x = 2.0
    face = x + R + gap
    a = arena(obstacles=[rect(face, 1.0, face + 0.5, 3.0)])
    w = world(a, [(x, 2.0)], [-math.pi / 24])
    prox = sense(w).proximity[0]
    assert prox[0] == pytest.approx(argos_prox(gap), rel=1e-9)
    assert prox[0] == pytest.approx(0.0100527 / (0.05 + 0.000163144), rel=1e-9)
    # rays 1 and 23 are 15 deg off the normal: they travel (R + gap) / cos(15 deg) from the centre
    side = (R + gap) / math.cos(math.radians(15)) - R
    assert prox[1] == pytest.approx(argos_prox(side), rel=1e-9)
    assert prox[23] == pytest.approx(argos_prox(side), rel=1e-9)
    # at 30 deg the ray would need (R + gap) / cos(30) - R = 0.071 m: still within 10 cm
    assert prox[2] == pytest.approx(argos_prox((R + gap) / math.cos(math.radians(30)) - R))
    # rays pointing away see nothing
    assert np.all(prox[6:19] == 0.0)
    assert int(np.argmax(prox)) == 0


def test_proximity_nothing_in_range():
    a = arena(obstacles=[rect(2.0 + R + 0.11, 1.0, 3.0, 3.0)])
    w = world(a, [(2.0, 2.0)], [-math.pi / 24])
    assert np.all(sense(w).proximity == 0.0)


def test_proximity_other_robot():
    # two robots 25 cm apart along robot 0's ray 0: its surface is 25 - 2R cm from the edge
    a = arena()
    w = world(a, [(2.0, 2.0), (2.25, 2.0)], [-math.pi / 24, 0.0])
    p = sense(w)
    assert p.proximity[0, 0] == pytest.approx(argos_prox(0.25 - 2 * R), rel=1e-9)
    assert p.proximity[0, 12] == 0.0


def test_proximity_outer_wall():
    # the outer wall at x = 0 is seen too; robot faces -x with ray 0 (heading pi - pi/24)
    a = arena()
    w = world(a, [(R + 0.03, 2.0)], [math.pi - math.pi / 24])
    assert sense(w).proximity[0, 0] == pytest.approx(argos_prox(0.03), rel=1e-9)


# --------------------------------------------------------------------------- light


@pytest.mark.parametrize("d", [1.0, 1.5, 4.0])
def test_light_argos_model(d):
    # light straight along sensor 0 (bearing pi/24 in the robot frame) at distance d
    a = arena(light=(1.0 + d, 2.0))
    w = world(a, [(1.0, 2.0)], [-math.pi / 24], light_model="argos")
    light = sense(w).light[0]
    value = math.exp(-2.0 * d / 3.0)
    assert light[0] == pytest.approx(value, rel=1e-12)
    # neighbours 15 deg away get (1 - 2 * 15/180) = 5/6 of it; 90 deg away: 0; behind: 0
    assert light[1] == pytest.approx(value * 5 / 6, rel=1e-12)
    assert light[23] == pytest.approx(value * 5 / 6, rel=1e-12)
    assert light[6] == pytest.approx(0.0, abs=1e-12)
    assert np.all(light[7:18] == 0.0)
    assert (light > 0).sum() == 11  # 13 sensors in ARGoS's window, the two at 90 deg read 0


def test_light_argos_out_of_range():
    a = arena(width=10.0, light=(9.0, 2.0))
    w = world(a, [(1.0, 2.0)], [0.0], light_model="argos")  # 8 m > 2.5 * I = 7.5 m
    assert np.all(sense(w).light == 0.0)


@pytest.mark.parametrize("d,expected", [(4.0, (3.0 / 4.0) ** 2), (6.0, 0.25), (2.0, 1.0)])
def test_light_paper_model(d, expected):
    a = arena(light=(1.0 + d, 2.0))
    w = world(a, [(1.0, 2.0)], [-math.pi / 24], light_model="paper")
    light = sense(w).light[0]
    assert light[0] == pytest.approx(expected, rel=1e-12)  # (I/x)^2, clamped to 1
    assert light[1] == pytest.approx(min(1.0, (3.0 / d) ** 2 * 5 / 6), rel=1e-12)


def test_light_function_matches_sensor_angles():
    r = light_readings(np.array([[0.0, 0.0]]), np.array([0.0]), (0.0, 2.0), 3.0, "argos")[0]
    k = int(np.argmax(r))
    assert abs(SENSOR_ANGLES[k] - math.pi / 2) <= math.pi / 24 + 1e-12
    with pytest.raises(ValueError):
        light_readings(np.zeros((1, 2)), np.zeros(1), (1.0, 1.0), 3.0, "nope")


def test_several_lights_add_up_then_clamp():
    # two lights of intensity 3 straight ahead of sensor 0 at 2 m and behind it at 3 m, and a
    # third far out of range: sensor 0 reads the first's exp(-4/3) plus nothing of the second
    # (behind); the sensor facing the second reads only it; ARGoS adds before it clamps
    lights = (((3.0, 2.0), 3.0), ((-2.0, 2.0), 3.0), ((7.9, 3.9), 0.5))
    a = Arena(name="three", width=8.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)),
              lights=lights)
    w = world(a, [(1.0, 2.0)], [-math.pi / 24])
    light = sense(w).light[0]
    assert light[0] == pytest.approx(math.exp(-2.0 * 2.0 / 3.0), rel=1e-12)
    # sensor 12 (at pi/24 + pi in the robot frame) faces the light behind, at 3 m, exactly
    assert light[12] == pytest.approx(math.exp(-2.0 * 3.0 / 3.0), rel=1e-12)
    each = sum(light_readings(w.position, w.heading, xy, i, "argos") for xy, i in lights)
    assert np.allclose(light, np.clip(each, 0, 1), atol=1e-12)
    # two bright lights on one side: each alone reads below 1 at sensor 0, together clamped at 1
    near = (((1.6, 2.0), 3.0), ((1.7, 2.0), 3.0))
    b = Arena(name="two", width=8.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)), lights=near)
    v = sense(world(b, [(1.0, 2.0)], [-math.pi / 24])).light[0]
    assert math.exp(-2 * 0.6 / 3) < 1 and v[0] == 1.0


def test_no_light_reads_zero_and_one_light_is_the_kernel():
    a = Arena(name="dark", width=8.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)))
    assert np.all(sense(world(a, [(1.0, 2.0)], [0.0])).light == 0.0)
    # one light, given as `lights` or as the old fields: the same bits as the compiled kernel
    rng = np.random.default_rng(4)
    pos, hd = rng.uniform((0.5, 0.5), (7.5, 3.5), (30, 2)), rng.uniform(-3, 3, 30)
    one = Arena(name="one", width=8.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)),
                lights=(((3.0, 2.0), 3.0),))
    w = World(one, 30, seed=0, positions=pos, headings=hd)
    got = sense(w).light
    want = kernels.light_kernel(np.ascontiguousarray(w.position), np.ascontiguousarray(w.heading),
                                np.array([[3.0, 2.0, 3.0]]), False, SENSOR_ANGLES)
    assert got.tobytes() == want.tobytes()
    old = sense(World(arena(light=(3.0, 2.0)), 30, seed=0, positions=pos, headings=hd)).light
    assert old.tobytes() == want.tobytes()


def test_landmarks_only_where_the_arena_has_them():
    a = Arena(name="bare", width=4.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)))
    w = world(a, [(1.0, 1.0), (1.5, 1.0)], [0.0, 0.0])
    p = sense(w)
    assert sorted(p.blob_colour.tolist()) == [RED, RED]  # each sees the other, no landmark
    nest_only = Arena(name="n", width=4.0, height=4.0, nest=((0, 0), (2, 0), (2, 2), (0, 2)),
                      start=((0, 0), (1, 0), (1, 1), (0, 1)))
    p = sense(world(nest_only, [(1.0, 1.5)], [0.0]))
    assert p.blob_colour.tolist() == [palette.NEST]


# --------------------------------------------------------------------------- camera


def test_camera_sees_red_robot_left():
    a = arena()
    h = 0.3
    obs = np.array([3.0, 2.0])
    other = obs + 0.5 * np.array([math.cos(h + math.pi / 2), math.sin(h + math.pi / 2)])
    w = world(a, [obs, other], [h, 0.0])
    p = sense(w, leds=[OFF, RED])
    colour, dist, angle = blobs_of(p, 0)
    assert list(colour) == [RED]
    assert dist[0] == pytest.approx(0.5, abs=1e-12)
    assert angle[0] == pytest.approx(math.pi / 2, abs=1e-6)
    # robot 1 does not see robot 0, whose LED is black
    assert len(blobs_of(p, 1)[0]) == 0


def test_camera_occluded_by_obstacle():
    a = arena(obstacles=[rect(2.9, 2.2, 3.1, 2.3)])
    w = world(a, [(3.0, 2.0), (3.0, 2.5)], [0.0, 0.0])
    p = sense(w)
    assert len(blobs_of(p, 0)[0]) == 0
    assert len(blobs_of(p, 1)[0]) == 0
    # without line of sight modelling the obstacle does not hide it
    w2 = world(a, [(3.0, 2.0), (3.0, 2.5)], [0.0, 0.0], line_of_sight=False)
    assert list(blobs_of(sense(w2), 0)[0]) == [RED]


def test_camera_range_and_black_led():
    a = arena()
    w = world(a, [(3.0, 2.0), (4.2, 2.0), (3.0, 2.9)], [0.0, 0.0, 0.0], camera_range=1.0)
    p = sense(w, leds=[RED, RED, OFF])
    assert len(blobs_of(p, 0)[0]) == 0  # 1.2 m away: beyond range; 0.9 m but black: unseen
    p = sense(w, leds=[RED, RED, RED])
    colour, dist, angle = blobs_of(p, 0)
    assert list(colour) == [RED]
    assert dist[0] == pytest.approx(0.9)
    assert angle[0] == pytest.approx(math.pi / 2, abs=1e-9)


def test_camera_landmarks_and_order():
    a = arena(goal=(3.6, 2.0), nest=rect(2.0, 1.0, 3.0, 3.0))  # nest centroid (2.5, 2.0)
    w = world(a, [(3.0, 2.0), (3.0, 2.3)], [0.0, 0.0])
    p = sense(w)
    colour, dist, angle = blobs_of(p, 0)
    # sorted by distance: the robot (0.3 m), the nest beacon (0.5 m), the goal (0.6 m)
    assert list(colour) == [RED, palette.NEST, palette.GOAL]
    assert np.allclose(dist, [0.3, 0.5, 0.6])
    assert np.allclose(angle, [math.pi / 2, math.pi, 0.0])
    # a landmark behind an obstacle is hidden
    a2 = arena(goal=(3.6, 2.0), nest=rect(0.0, 0.0, 1.0, 1.0),
               obstacles=[rect(3.3, 1.5, 3.4, 2.5)])
    p2 = sense(world(a2, [(3.0, 2.0)], [0.0]))
    assert palette.GOAL not in blobs_of(p2, 0)[0]


# --------------------------------------------------------------------------- range and bearing


def payloads(n, nbytes=10):
    return (np.arange(n * nbytes, dtype=np.uint8).reshape(n, nbytes) + 1)


def test_rab_delivery_and_order():
    a = arena()
    # robot 1 at 2.9 m from robot 0 (within 3 m), robot 2 at 1.0 m from robot 1 and 3.9 m from
    # robot 0 (out of range)
    w = world(a, [(0.5, 2.0), (3.4, 2.0), (4.4, 2.0)], [math.pi / 2, 0.0, 0.0])
    data = payloads(3)
    p = sense(w, payload=data)
    sender, rng_, bearing, msg = messages_of(p, 0)
    assert list(sender) == [1]
    assert rng_[0] == pytest.approx(2.9)
    assert bearing[0] == pytest.approx(-math.pi / 2, abs=1e-9)  # robot 0 faces +y: +x is right
    assert np.array_equal(msg[0], data[1])
    sender, rng_, bearing, msg = messages_of(p, 1)
    assert list(sender) == [2, 0]  # nearest first
    assert np.allclose(rng_, [1.0, 2.9])
    assert np.allclose(bearing, [0.0, math.pi])
    assert np.array_equal(msg, data[[2, 0]])
    assert list(p.msg_receiver) == [0, 1, 1, 2]
    assert list(messages_of(p, 2)[0]) == [1]


def test_rab_blocked_by_obstacle():
    a = arena(obstacles=[rect(1.9, 1.0, 2.1, 3.0)])
    w = world(a, [(1.0, 2.0), (3.0, 2.0), (1.0, 3.5)], [0.0, 0.0, 0.0])
    p = sense(w, payload=payloads(3))
    assert 1 not in messages_of(p, 0)[0]
    assert list(messages_of(p, 0)[0]) == [2]  # robot 2 is in plain sight
    assert list(messages_of(p, 1)[0]) == []   # robot 0 and robot 2 are behind the wall


def test_rab_drop_all():
    a = arena()
    w = world(a, [(1.0, 2.0), (2.0, 2.0)], [0.0, 0.0], rab_drop=1.0)
    p = sense(w, payload=payloads(2))
    assert len(p.msg_sender) == 0
    assert np.array_equal(p.msg_start, [0, 0, 0])


def test_rab_drop_half_is_seeded():
    a = arena()
    pos = [(0.5 + 0.3 * i, 2.0) for i in range(10)]
    w1 = world(a, pos, np.zeros(10), rab_drop=0.5)
    w2 = world(a, pos, np.zeros(10), rab_drop=0.5)
    p1, p2 = sense(w1, payload=payloads(10)), sense(w2, payload=payloads(10))
    assert 0 < len(p1.msg_sender) < 90
    assert np.array_equal(p1.msg_sender, p2.msg_sender)


def test_rab_noise_changes_range_only():
    a = arena()
    pos = [(1.0, 2.0), (3.0, 2.0)]
    clean = sense(world(a, pos, [0.0, 0.0]), payload=payloads(2))
    noisy = sense(world(a, pos, [0.0, 0.0], rab_noise=0.05), payload=payloads(2))
    assert np.array_equal(clean.msg_sender, noisy.msg_sender)
    assert np.array_equal(clean.msg_data, noisy.msg_data)
    assert np.array_equal(clean.msg_bearing, noisy.msg_bearing)
    assert not np.array_equal(clean.msg_range, noisy.msg_range)
    assert np.all(np.abs(noisy.msg_range - 2.0) < 0.5)


# --------------------------------------------------------------------------- ground


def test_ground_sensor_nest():
    a = arena(nest=rect(0.0, 0.0, 1.5, 4.0))
    w = world(a, [(0.7, 2.0), (2.5, 2.0)], [0.0, 0.0])
    assert list(sense(w).on_nest) == [True, False]


# --------------------------------------------------------------------------- against brute force


def test_messages_and_blobs_match_brute_force():
    import shapely
    from shapely.geometry import LineString

    from runtime.sim.arena import load_arena

    a = load_arena("complex1")
    rng = np.random.default_rng(0)
    free = a.free_space(R * 1.05)
    spots = []
    while len(spots) < 120:  # spread over the whole arena, walls and gaps included
        q = rng.uniform((0, 0), (a.width, a.height))
        if shapely.contains_xy(free, *q) and all(np.hypot(*(q - s)) > 2.1 * R for s in spots):
            spots.append(q)
    w = World(a, len(spots), seed=3, positions=np.array(spots),
              headings=rng.uniform(-math.pi, math.pi, len(spots)))
    leds = rng.integers(0, 12, w.n)
    data = rng.integers(0, 256, (w.n, 10), dtype=np.uint8)
    p = w.sense(leds, data)
    pos, hd = w.position, w.heading
    obstacles = a.obstacle_union()

    def visible(x, y):
        return not LineString([tuple(x), tuple(y)]).intersects(obstacles)

    def bearing(i, target):
        v = np.asarray(target) - pos[i]
        return (math.atan2(v[1], v[0]) - hd[i] + math.pi) % (2 * math.pi) - math.pi

    blocked_pairs = sum(
        not visible(pos[i], pos[j]) for i in range(w.n) for j in range(i + 1, w.n)
        if np.hypot(*(pos[j] - pos[i])) <= 3.0)
    landmarks = [(palette.GOAL, np.array(a.goal)), (palette.NEST, np.array(a.nest_centroid))]
    for i in range(w.n):
        want_msgs = sorted(
            (float(np.hypot(*(pos[j] - pos[i]))), j) for j in range(w.n)
            if j != i and np.hypot(*(pos[j] - pos[i])) <= 3.0 and visible(pos[i], pos[j]))
        sender, rng_, brg, msg = messages_of(p, i)
        assert list(sender) == [j for _, j in want_msgs]
        assert np.allclose(rng_, [d for d, _ in want_msgs])
        assert np.allclose(np.cos(brg), [math.cos(bearing(i, pos[j])) for j in sender])
        assert np.allclose(np.sin(brg), [math.sin(bearing(i, pos[j])) for j in sender])
        assert np.array_equal(msg, data[sender])
        want_blobs = sorted(
            [(float(np.hypot(*(pos[j] - pos[i]))), int(leds[j])) for j in range(w.n)
             if j != i and leds[j] != OFF and np.hypot(*(pos[j] - pos[i])) <= 1.0
             and visible(pos[i], pos[j])]
            + [(float(np.hypot(*(xy - pos[i]))), c) for c, xy in landmarks
               if np.hypot(*(xy - pos[i])) <= 1.0 and visible(pos[i], xy)])
        colour, dist, _ = blobs_of(p, i)
        assert np.allclose(dist, [d for d, _ in want_blobs])
        assert sorted(colour) == sorted(c for _, c in want_blobs)
    assert blocked_pairs > 50  # the walls did hide some pairs


def test_bearings_of_some_messages_are_those_of_all():
    """A primitive that reads one message per robot asks for those rows' bearings alone: the
    same bits as the bearings of every message (which the percepts then need not make)."""
    rng = np.random.default_rng(5)
    pos = rng.uniform((0.3, 0.3), (7.7, 3.7), (60, 2))
    w = world(arena(), pos, rng.uniform(-math.pi, math.pi, 60))
    rows = rng.choice(len(sense(w).msg_sender), 200)
    some = sense(w).bearing_at(rows)
    assert np.array_equal(some, sense(w).msg_bearing[rows])
    assert some.size == 200 and np.unique(some).size > 100


def test_light_kernel_matches_reference():
    a = arena(light=(3.0, 2.0))
    rng = np.random.default_rng(1)
    pos = rng.uniform((0.5, 0.5), (7.5, 3.5), (40, 2))
    hd = rng.uniform(-math.pi, math.pi, 40)
    for model in ("argos", "paper"):
        w = World(a, 40, seed=0, config=WorldConfig(light_model=model), positions=pos,
                  headings=hd)
        got = sense(w).light
        assert np.allclose(got, light_readings(w.position, w.heading, (3.0, 2.0), 3.0, model),
                           atol=1e-12)


def test_threaded_and_serial_kernels_agree():
    rng = np.random.default_rng(2)
    n = 400
    pos = rng.uniform(0, 8, (n, 2))
    hd = rng.uniform(-math.pi, math.pi, n)
    pairs = kernels.neighbour_pairs(pos, 3.0)
    alive, lit = np.ones(n, bool), rng.random(n) < 0.5
    args = (pos, pairs, alive, lit, 3.0, 1.0, 0.27)
    a, b = kernels.classify_pairs.serial(*args), kernels.classify_pairs.threaded(*args)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))
    d, ang, flags = a
    e, ef = np.zeros(0, np.int64), np.zeros(0)
    noise = rng.normal(0, 0.05, 2 * len(pairs))
    csr = (pairs, d, ang, flags, kernels.RAB_BIT, kernels.RAB_BIT, np.zeros(0, bool), noise,
           e, e, ef, ef, n, hd, 8, 3.0)
    buffers = kernels.CsrBuffers()
    a = kernels.pair_csr.serial(*csr, buffers.get(n, 8, len(pairs), 0, True))
    b = kernels.pair_csr.threaded(*csr, buffers.get(n, 8, len(pairs), 0, True))
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))
    start, recv, send, rng_, _ = a
    for i in range(n):  # sorted by (range, sender) within each receiver
        seg = list(zip(rng_[start[i]:start[i + 1]], send[start[i]:start[i + 1]], strict=True))
        assert seg == sorted(seg)
    sa = SENSOR_ANGLES
    lights = np.array([[1.0, 2.0, 3.0], [6.0, 1.0, 2.0]])
    assert np.array_equal(kernels.light_kernel.serial(pos, hd, lights, False, sa),
                          kernels.light_kernel.threaded(pos, hd, lights, False, sa))


def test_message_lists_on_reused_buffers_are_those_on_fresh_ones():
    """pair_csr writes into buffers kept across ticks: a smaller swarm after a larger one (stale
    bytes beyond the new sizes), and the set handed out two calls before, give fresh bits."""
    rng = np.random.default_rng(4)
    buffers = kernels.CsrBuffers()
    ef = np.zeros(0)
    results = []
    for n in (500, 200, 300):
        pos = rng.uniform(0, 6, (n, 2))
        hd = rng.uniform(-math.pi, math.pi, n)
        pairs = kernels.neighbour_pairs(pos, 3.0)
        d, ang, flags = kernels.classify_pairs(pos, pairs, np.ones(n, bool), np.ones(n, bool), 3.0, 1.0, 0.27)
        x_recv = np.arange(0, n, 7, dtype=np.int64)
        buckets = kernels.buckets_for(2 * len(pairs), n)
        csr = (pairs, d, ang, flags, kernels.SEES_IJ, kernels.SEES_JI, np.zeros(0, bool), ef,
               x_recv, np.full(len(x_recv), n, np.int64), np.full(len(x_recv), 0.5),
               np.zeros(len(x_recv)), n, hd, buckets, 1.0)
        sizes = (n, buckets, len(pairs), len(x_recv), True)
        fresh = kernels.pair_csr(*csr, kernels.CsrBuffers().get(*sizes))
        got = kernels.pair_csr(*csr, buffers.get(*sizes))
        assert all(x.tobytes() == y.tobytes() for x, y in zip(fresh, got, strict=True))
        results.append((fresh, got))
    # the two sets alternate: the second call's arrays were not written by the third
    fresh, got = results[1]
    assert all(x.tobytes() == y.tobytes() for x, y in zip(fresh, got, strict=True))


def test_message_bytes_from_the_senders_payloads():
    """Percepts that carry each sender's payload give each message its sender's bytes."""
    from dataclasses import replace

    rng = np.random.default_rng(6)
    p = Percepts.build(3, messages=[(0, 1, 0.5, 0.0), (0, 2, 0.7, 0.0), (2, 1, 0.4, 0.0)])
    payloads = rng.integers(0, 256, (3, 10)).astype(np.uint8)
    by_sender = replace(p, payloads=payloads, _msg_data=None)
    assert [by_sender.msg_byte(c).tolist() for c in (0, 9)] == \
        [[payloads[s, c] for s in (1, 2, 1)] for c in (0, 9)]
    assert by_sender.msg_data.dtype == np.uint8
    assert np.array_equal(by_sender.msg_data, payloads[[1, 2, 1]])


def test_blobs_from_the_messages_are_the_camera_pairs_blobs(monkeypatch):
    from runtime.sim.arena import load_arena
    from runtime.sim.sensors import Sensing

    a = load_arena("complex1")
    rng = np.random.default_rng(4)
    n = 150
    pos = np.column_stack([rng.uniform(0, a.width, n), rng.uniform(0, a.height, n)])
    pos[:50] = pos[:50] * 0.3 + 1.0  # a crowd: many blobs per robot
    hd = rng.uniform(-math.pi, math.pi, n)
    alive = rng.random(n) > 0.1
    leds = rng.integers(0, 8, n).astype(np.int16)  # some unlit
    payload = rng.integers(0, 256, (n, 10)).astype(np.uint8)
    fields = ("blob_start", "blob_colour", "blob_distance", "blob_angle")
    got = Sensing(a, WorldConfig(), 5).sense(pos, hd, alive, leds, payload, 0)
    monkeypatch.setattr(Sensing, "blobs_from_messages", False)
    want = Sensing(a, WorldConfig(), 5).sense(pos, hd, alive, leds, payload, 0)
    assert len(got.blob_colour) > 3 * n
    for f in fields:
        x, y = getattr(got, f), getattr(want, f)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f


@pytest.mark.parametrize("case", ["swarm", "clustered", "spread", "coincident", "pair", "one"])
def test_neighbour_pairs_are_every_pair_within_the_radius(case):
    """The cell list finds exactly the pairs a brute-force check finds, each once, lower index
    first -- in a uniform swarm, a dense cluster (its output buffer must grow), points spread
    far apart (its cells must grow), coincident points, and the smallest swarms."""
    rng_ = np.random.default_rng(5)
    pos = {
        "swarm": rng_.uniform([0, 0], [8, 4], (300, 2)),
        "clustered": rng_.normal(0.0, 0.3, (400, 2)),
        "spread": np.vstack([rng_.uniform(0, 1, (50, 2)), rng_.uniform(1e4, 1e4 + 1, (50, 2))]),
        "coincident": np.zeros((6, 2)),
        "pair": np.array([[0.0, 0.0], [1.0, 0.0]]),
        "one": np.zeros((1, 2)),
    }[case].astype(np.float64)
    got = kernels.neighbour_pairs(np.ascontiguousarray(pos), 1.0)
    diff = pos[:, None, :] - pos[None, :, :]
    close = np.triu((diff ** 2).sum(-1) <= 1.0, k=1)
    want = set(zip(*np.nonzero(close), strict=True))
    assert got.dtype == np.int64 and got.shape[1] == 2
    assert (got[:, 0] < got[:, 1]).all()
    assert len(got) == len(want) and set(map(tuple, got.tolist())) == want
