"""The pymunk world: determinism, containment, steering and the failure model."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from fsmlang import palette
from runtime.sim.arena import Arena, load_arena
from runtime.sim.sensors import FOOTBOT_RADIUS as R
from runtime.sim.steering import HARD_TURN, NO_TURN, SOFT_TURN, wheel_speeds
from runtime.sim.world import INTERWHEEL, World, WorldConfig

RED = palette.COLOUR_INDEX["red"]
MAX = 0.1
HARD, SOFT, NOT = math.radians(90), math.radians(70), math.radians(10)


def random_wheels(rng, n):
    return rng.uniform(-MAX, MAX, size=(n, 2))


def payload(w):
    return np.zeros((w.n, w.config.rab_bytes), np.uint8)


def run(seed, ticks, n=30, arena="obstacle3"):
    w = World(load_arena(arena), n, seed=seed)
    commands = np.random.default_rng(seed)
    leds = np.full(n, RED)
    for _ in range(ticks):
        w.step(random_wheels(commands, n), leds, payload(w))
    return w


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_bits():
    a, b = run(11, 200), run(11, 200)
    assert a.position.tobytes() == b.position.tobytes()
    assert a.heading.tobytes() == b.heading.tobytes()
    c = run(12, 200)
    assert a.position.tobytes() != c.position.tobytes()


def test_same_seed_same_percepts():
    def last(seed):
        w = World(load_arena("complex1"), 40, seed=seed, config=WorldConfig(rab_drop=0.3,
                                                                          rab_noise=0.02))
        rng = np.random.default_rng(3)
        p = None
        for _ in range(20):
            data = rng.integers(0, 256, size=(w.n, 10), dtype=np.uint8)
            p = w.step(random_wheels(rng, w.n), rng.integers(0, 12, w.n), data)
        return p

    p, q = last(5), last(5)
    for name in ("proximity", "light", "blob_start", "blob_colour", "blob_distance", "msg_start",
                 "msg_sender", "msg_range", "msg_bearing", "msg_data"):
        assert getattr(p, name).tobytes() == getattr(q, name).tobytes(), name


# --------------------------------------------------------------------------- kinematics


def test_straight_and_arc_motion():
    a = load_arena("open1")
    w = World(a, 1, seed=0, positions=[(4.0, 2.0)], headings=[0.0])
    for _ in range(10):
        w.step([[0.1, 0.1]], [RED], payload(w))
    assert w.position[0] == pytest.approx([4.1, 2.0], abs=1e-9)
    # turn on the spot: w = 2 * 0.05 / 0.14 rad/s for 1 s
    w2 = World(a, 1, seed=0, positions=[(4.0, 2.0)], headings=[0.0])
    for _ in range(10):
        w2.step([[-0.05, 0.05]], [RED], payload(w2))
    assert w2.heading[0] == pytest.approx(0.1 / INTERWHEEL, abs=1e-9)
    assert w2.position[0] == pytest.approx([4.0, 2.0], abs=1e-9)
    # an arc: v = 0.075, w = 0.05/0.14: the exact differential-drive endpoint after 1 s
    w3 = World(a, 1, seed=0, positions=[(4.0, 2.0)], headings=[0.0])
    for _ in range(10):
        w3.step([[0.05, 0.1]], [RED], payload(w3))
    v, om = 0.075, 0.05 / INTERWHEEL
    expected = (4.0 + v / om * math.sin(om), 2.0 + v / om * (1 - math.cos(om)))
    assert w3.position[0] == pytest.approx(expected, abs=1e-9)


# --------------------------------------------------------------------------- containment


def assert_contained(w, arena, tol=0.01):
    x, y = w.position[:, 0], w.position[:, 1]
    assert np.all(x >= R - tol) and np.all(x <= arena.width - R + tol)
    assert np.all(y >= R - tol) and np.all(y <= arena.height - R + tol)
    obstacles = arena.obstacle_union()
    if not obstacles.is_empty:
        d = shapely.distance(obstacles, shapely.points(w.position))
        assert np.all(d >= R - tol), f"a robot entered an obstacle: min clearance {d.min():.4f} m"


def containment(ticks, n=100, seed=3):
    arena = load_arena("obstacle3")
    w = World(arena, n, seed=seed)
    rng = np.random.default_rng(seed)
    # mostly full speed ahead, with a random turn every second: robots pile up on the walls
    wheels = np.full((n, 2), MAX)
    leds = np.full(n, RED)
    for t in range(ticks):
        if t % 10 == 0:
            wheels = np.where(rng.random((n, 1)) < 0.3, random_wheels(rng, n), MAX)
        w.step(wheels, leds, payload(w))
        if t % 25 == 0 or t == ticks - 1:
            assert_contained(w, arena)
    return w


def test_robots_stay_in_free_space_quick():
    w = containment(500)
    assert np.ptp(w.position[:, 0]) > 1.0  # they did move about


@pytest.mark.slow
def test_robots_stay_in_free_space_long():
    containment(10_000)


def test_overlapping_start_is_resolved():
    a = load_arena("open1")
    w = World(a, 2, seed=0, positions=[(3.0, 2.0), (3.05, 2.0)], headings=[0.0, 0.0])
    for _ in range(20):
        w.step(np.zeros((2, 2)), [RED, RED], payload(w))
    assert np.hypot(*(w.position[1] - w.position[0])) >= 2 * R - 0.01


# --------------------------------------------------------------------------- steering


def test_steering_straight():
    m = np.array([NO_TURN], np.int8)
    s = wheel_speeds(np.array([[0.05, 0.0]]), m, HARD, SOFT, NOT, MAX)
    assert s[0, 0] == s[0, 1] == pytest.approx(0.05)
    assert m[0] == NO_TURN
    s = wheel_speeds(np.array([[3.0, 0.0]]), m, HARD, SOFT, NOT, MAX)  # capped at max speed
    assert list(s[0]) == [MAX, MAX]


def test_steering_hard_turn():
    m = np.array([NO_TURN, NO_TURN], np.int8)
    a = math.radians(100)
    v = np.array([[math.cos(a), math.sin(a)], [math.cos(a), -math.sin(a)]])
    s = wheel_speeds(v, m, HARD, SOFT, NOT, MAX)
    assert list(m) == [HARD_TURN, HARD_TURN]
    assert list(s[0]) == [-MAX, MAX]  # turn left on the spot
    assert list(s[1]) == [MAX, -MAX]  # turn right


def test_steering_soft_turn_and_hysteresis():
    m = np.array([NO_TURN], np.int8)
    a = math.radians(30)
    v = 0.08 * np.array([[math.cos(a), math.sin(a)]])
    s = wheel_speeds(v, m, HARD, SOFT, NOT, MAX)
    f = (90 - 30) / 90
    assert m[0] == SOFT_TURN
    assert s[0] == pytest.approx([0.08 * f, 0.08 * (2 - f)])
    # from a hard turn, 80 deg is still hard (soft threshold 70 deg), 60 deg becomes soft
    m = np.array([HARD_TURN], np.int8)
    a80 = np.array([[math.cos(math.radians(80)), math.sin(math.radians(80))]])
    assert list(wheel_speeds(a80, m, HARD, SOFT, NOT, MAX)[0]) == [-MAX, MAX]
    assert m[0] == HARD_TURN
    a60 = np.array([[math.cos(math.radians(60)), math.sin(math.radians(60))]])
    wheel_speeds(a60, m, HARD, SOFT, NOT, MAX)
    assert m[0] == SOFT_TURN
    # and from soft, 5 deg straightens out; a zero vector stops
    a5 = np.array([[math.cos(math.radians(5)), math.sin(math.radians(5))]])
    wheel_speeds(a5, m, HARD, SOFT, NOT, MAX)
    assert m[0] == NO_TURN
    m = np.array([HARD_TURN], np.int8)
    assert list(wheel_speeds(np.zeros((1, 2)), m, HARD, SOFT, NOT, MAX)[0]) == [0.0, 0.0]
    assert m[0] == NO_TURN


# --------------------------------------------------------------------------- failures


def test_failed_robot_stops_goes_dark_and_is_silent():
    a = Arena(name="t", width=4.0, height=4.0, nest=((0, 0), (1, 0), (1, 1), (0, 1)),
              light_position=(0.5, 0.5), goal=(3.5, 3.5), start=((0, 0), (1, 0), (1, 1), (0, 1)))
    w = World(a, 3, seed=0, positions=[(2.0, 2.0), (2.5, 2.0), (1.5, 2.0)],
              headings=[0.0, math.pi, 0.0])
    data = np.tile(np.arange(10, dtype=np.uint8), (3, 1))
    w.fail([0])
    before = w.position[0].copy()
    p = None
    for _ in range(30):  # robot 1 drives into robot 0, which must not budge
        p = w.step(np.full((3, 2), MAX), [RED, RED, RED], data)
    assert w.position[0].tobytes() == before.tobytes()
    assert not w.alive[0] and w.alive[1]
    assert w.leds[0] == palette.OFF
    assert 0 not in p.msg_sender
    assert p.msg_start[1] == p.msg_start[0]  # robot 0 receives nothing either
    for i in (1, 2):
        s = slice(p.blob_start[i], p.blob_start[i + 1])
        assert np.sum(p.blob_colour[s] == RED) == 1  # each sees the other live robot only
    assert np.any(p.proximity[1] > 0)  # but the body is still there
    assert np.hypot(*(w.position[1] - w.position[0])) >= 2 * R - 0.01
