"""Items on the floor (runtime/sim/items.py) and the World's pick-up / drop: placement from the
seed, pick-up under the centre (nearest, one each), drop in the nest (delivered, respawned or
gone) and anywhere, ARGoS's automatic loop functions, the summary's counts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from runtime.sim import rng
from runtime.sim.arena import parse_arena
from runtime.sim.items import FLOOR, GONE, Items, containing
from runtime.sim.world import World

ARENA = """
name = "items"
size = [4.0, 4.0]

[nest]
rect = [0.0, 0.0, 1.0, 4.0]

[start]
rect = [0.1, 0.1, 0.9, 3.9]

[[obstacle]]
rect = [2.0, 2.0, 2.5, 2.5]

[[items]]
name = "food"
radius = 0.1
count = 30
rect = [1.5, 1.5, 3.0, 3.0]
on_delivery = "respawn"

[[items]]
name = "gem"
radius = 0.2
positions = [[3.0, 1.0], [3.5, 1.0]]
on_delivery = "gone"
colour = "red"
"""


def arena(text: str = ARENA):
    return parse_arena(text, "items.toml")


def world(positions, headings=0.0, text: str = ARENA):
    a = arena(text)
    n = len(positions)
    return World(a, n, seed=5, positions=positions, headings=np.full(n, headings))


def test_placement_is_uniform_in_the_region_clear_of_obstacles_and_from_the_seed():
    a = arena()
    it = Items(a, 3, seed=5)
    food = it.position[it.kind == 0]
    assert food.shape == (30, 2)
    assert np.all((food > 1.5) & (food < 3.0))
    inside_box = np.all((food >= 2.0) & (food <= 2.5), axis=1)
    assert not inside_box.any()  # the obstacle is cut out of the region
    assert it.position[it.kind == 1].tolist() == [[3.0, 1.0], [3.5, 1.0]]
    # item 0's first draw, by hand: a pure function of (seed, stream, attempt, item), so the
    # same in any process (it lands at about (1.62, 2.30), clear of the obstacle: accepted)
    ux = rng.uniform01(5, rng.STREAM_ITEMS, 0, np.array([0], np.uint64), draw=1)[0]
    uy = rng.uniform01(5, rng.STREAM_ITEMS, 0, np.array([0], np.uint64), draw=2)[0]
    assert tuple(it.position[0]) == (1.5 + 1.5 * ux, 1.5 + 1.5 * uy)
    # same seed, same places; another seed, others
    assert Items(a, 3, seed=5).position.tobytes() == it.position.tobytes()
    assert Items(a, 3, seed=6).position.tobytes() != it.position.tobytes()


def test_containing_is_strict_and_picks_the_nearest():
    centres = np.array([[0.0, 0.0], [0.25, 0.0]])
    radii = np.array([0.125, 0.25])  # binary fractions: the distances below are exact
    points = np.array([[0.0625, 0.0], [0.125, 0.0], [0.0, 0.5], [0.4375, 0.0], [0.5, 0.0]])
    # 0.0625: in both, item 0 nearer; 0.125: on item 0's edge (not inside), inside item 1;
    # (0, 0.5): in neither; 0.4375: inside item 1; 0.5: on its edge
    assert containing(points, centres, radii).tolist() == [0, 1, -1, 1, -1]
    # the k-d tree path (many points) gives the same answers
    many = np.repeat(points, 30_000, axis=0)
    assert np.array_equal(containing(many, centres, radii), np.repeat([0, 1, -1, 1, -1], 30_000))


def test_pick_up_under_the_centre_one_each_nearest_wins():
    w = world([(3.0, 1.05), (3.0, 0.88), (3.38, 1.0), (1.2, 0.5)])
    # robot 0 is 0.05 from gem 0, robot 1 0.12 from it (both inside r = 0.2); robot 2 is
    # 0.12 from gem 1 and 0.38 from gem 0; robot 3 stands on nothing
    got = w.pick_up(np.array([True, True, True, True]))
    assert got.tolist() == [True, False, True, False]
    it = w.items
    assert it.carried.tolist() == [30, -1, 31, -1]
    assert it.holder[30] == 0 and it.holder[31] == 2
    assert w.carrying().tolist() == [True, False, True, False]
    assert w.carried_kind().tolist() == [1, -1, 1, -1]
    # a robot carries at most one: robot 0 on a second item takes nothing
    assert not w.pick_up([0]).any()
    # robot 1 now stands on nothing left on the floor
    assert not w.pick_up([1]).any()


def test_pick_up_of_one_kind_and_dead_robots():
    w = world([(3.0, 1.0), (3.5, 1.0)])
    assert not w.pick_up([0, 1], kind="food").any()
    w.fail([1])
    assert w.pick_up([0, 1], kind="gem").tolist() == [True, False]
    with pytest.raises(KeyError):
        w.pick_up([0], kind="nope")


def test_drop_in_the_nest_delivers_and_respawns_or_is_gone():
    w = world([(3.0, 1.0), (3.5, 1.0), (0.5, 2.0)])
    it = w.items
    food0 = it.position[0].copy()
    it.holder[0], it.carried[2] = 2, 0  # robot 2, in the nest, holds food item 0
    assert w.drop([2], where="nest").tolist() == [False, False, True]
    assert it.delivered.tolist() == [1, 0] and it.delivered_by.tolist() == [0, 0, 1]
    assert it.holder[0] == FLOOR and it.placements[0] == 1
    assert not np.array_equal(it.position[0], food0)  # a new place in the region
    assert np.all((it.position[0] > 1.5) & (it.position[0] < 3.0))
    # a gem delivered is gone
    w.pick_up([0])
    w.position[0] = (0.5, 3.0)  # carried into the nest
    assert w.drop([0], where="nest")[0]
    assert it.holder[30] == GONE and it.delivered.tolist() == [1, 1]
    assert w.items.counts() == {"food": {"delivered": 1, "available": 30, "carried": 0},
                                "gem": {"delivered": 1, "available": 1, "carried": 0}}


def test_drop_outside_the_nest():
    w = world([(3.5, 1.0), (1.5, 0.5)])
    w.pick_up([0])
    w.position[0] = (3.2, 0.4)  # moved away with it
    assert not w.drop([0], where="nest").any()  # not in the nest: kept
    assert w.items.holder[31] == 0
    assert w.items.positions(w.position)[31].tolist() == [3.2, 0.4]  # it rides on the robot
    assert w.drop([0]).tolist() == [True, False]  # anywhere: it lies where the robot stands
    assert w.items.holder[31] == FLOOR and w.items.position[31].tolist() == [3.2, 0.4]
    assert w.items.delivered.tolist() == [0, 0]
    assert w.pick_up([0]).tolist() == [True, False]  # and can be picked up again there


def test_drop_respawns_back_home_without_a_region():
    text = ARENA.replace('on_delivery = "gone"', 'on_delivery = "respawn"')
    w = world([(3.5, 1.0)], text=text)
    w.pick_up([0])
    w.position[0] = (0.5, 1.0)
    w.drop([0])
    assert w.items.position[31].tolist() == [3.5, 1.0] and w.items.holder[31] == FLOOR


AUTO = """
name = "auto"
size = [4.0, 2.0]

[nest]
rect = [0.0, 0.0, 1.0, 2.0]

[[items]]
name = "food"
radius = 0.1
positions = [[2.0, 1.0], [0.5, 1.0]]
rect = [3.0, 0.5, 3.5, 1.5]
auto = true
"""


def test_auto_kinds_follow_argos_loop_functions():
    a = parse_arena(AUTO, "auto.toml")
    # robot 0 drives +x over food 0 at (2, 1); robot 1 sits on food 1, in the nest; robot 2
    # stands on nothing
    w = World(a, 3, seed=1, positions=[(1.8, 1.0), (0.5, 1.0), (2.5, 0.3)], headings=[0.0, 0.0, 0.0])
    pay = np.zeros((3, 10), np.uint8)
    p = w.sense(np.zeros(3), pay)
    assert p.carrying.tolist() == [False, False, False]
    for _ in range(25):  # 0.1 m/s: 0.25 m on, the centre crosses into food 0
        p = w.step(np.array([[0.1, 0.1], [0.0, 0.0], [0.0, 0.0]]), np.zeros(3), pay)
    assert p.carrying.tolist() == [True, False, False]  # not in the nest: robot 1 takes nothing
    assert p.carried_kind.tolist() == [0, -1, -1]
    for _ in range(120):  # back into the nest (x < 1): dropped, delivered, respawned in its region
        p = w.step(np.array([[-0.1, -0.1], [0.0, 0.0], [0.0, 0.0]]), np.zeros(3), pay)
    assert w.position[0, 0] < 1.0
    assert not p.carrying.any() and w.items.delivered.tolist() == [1]
    x, y = w.items.position[0]
    assert 3.0 < x < 3.5 and 0.5 < y < 1.5
    assert w.items.holder[1] == FLOOR  # food 1 still lies under robot 1, in the nest


def test_percepts_are_a_snapshot_of_the_sensing_time():
    w = world([(3.0, 1.0)])
    p = w.sense(np.zeros(1), np.zeros((1, 10), np.uint8))
    w.pick_up([0])
    assert p.carrying.tolist() == [False]  # seen next tick
    assert p.ground[0].tolist() == pytest.approx([0.299 * 230 / 255 + 0.587 * 30 / 255 + 0.114 * 30 / 255] * 4)
    assert w.ground()[0].tolist() == [1.0] * 4  # the gem has left the floor


def test_no_items_no_actions():
    a = parse_arena(ARENA.split("[[items]]")[0], "x.toml")
    w = World(a, 2, seed=1)
    assert w.items is None
    assert not w.pick_up([0, 1]).any() and not w.drop([0, 1]).any()
    assert w.carried_kind().tolist() == [-1, -1] and not w.carrying().any()
    p = w.sense(np.zeros(2), np.zeros((2, 10), np.uint8))
    assert p.carried_kind is None and not p.carrying.any()
    assert "items" not in w.timings


def test_positions_and_floor_items():
    w = world([(3.0, 1.0), (1.5, 0.5)], headings=math.pi / 2)
    w.pick_up([0])
    centres, radii, grey = w.items.on_floor()
    assert len(centres) == 31 and radii[-1] == 0.2 and grey[-1] == pytest.approx(0.299 * 230 / 255 + 0.587 * 30 / 255 + 0.114 * 30 / 255)


WALKER = """behavior walker "wanders; the foraging arena's automatic food does the rest"
state Walking initial "diffusion and a random turn now and then" {
  led green
  move diffuse + 0.5 * wander(40deg)
}
transition never "not in these runs": Walking -> Walking when time_in_state > 100000s
"""


@pytest.mark.slow
def test_random_walkers_forage_in_argos_arena():
    import runtime

    run = runtime.simulate(WALKER, "foraging", robots=20, seed=1, max_ticks=3000, trace=True,
                           trace_every=10, metrics=["energy", "delivered:food"])
    s = run.summary
    food = s["items"]["food"]
    assert food["available"] + food["carried"] == 15  # respawned, never lost
    assert food["delivered"] >= 3  # walkers stumble on food and into the nest now and then
    assert s["metrics"]["delivered"] == food["delivered"]
    assert s["metrics"]["energy"] == 1000 * food["delivered"] - 20 * 3000  # nobody rests
    tr = run.trace
    assert tr.item_delivered[-1, 0] <= food["delivered"] and np.all(np.diff(tr.item_delivered[:, 0]) >= 0)
    held = tr.item_holder[tr.item_holder >= 0]
    assert len(held) and held.max() < 20


def test_an_arena_without_the_items_a_behaviour_names_is_refused_at_its_first_use(tmp_path):
    import runtime
    from fsmlang.errors import FsmlangError

    source = Path(__file__).resolve().parent.parent / "docs" / "examples" / "gather.fsm"
    with pytest.raises(FsmlangError) as ei:
        runtime.simulate(source, "open1", robots=5, max_ticks=5)
    first = next(i for i, line in enumerate(source.read_text().splitlines(), 1) if "(food)" in line)
    message = str(ei.value)
    assert "names items `food`" in message and f"gather.fsm:{first})" in message
    assert "arena `open1` has none" in message and '[[items]] name = "food"' in message
