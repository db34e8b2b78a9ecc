"""The floor (runtime/sim/floor.py): the motor-ground sensors where ARGoS puts them, the grey
levels of patches drawn in order over the nest, colours read as grey, items on top."""

from __future__ import annotations

import math

import numpy as np
import pytest

from runtime.sim.arena import parse_arena
from runtime.sim.floor import GROUND_SENSORS, Floor, ground_points, ground_readings
from runtime.sim.world import World

FLOORED = """
name = "floored"
size = [4.0, 4.0]

[nest]
rect = [0.0, 0.0, 1.0, 4.0]

[[floor]]
rect = [2.0, 0.0, 4.0, 4.0]
grey = 0.25

[[floor]]
circle = [3.0, 2.0, 0.5]
grey = 0.0

[[floor]]
polygon = [[0.5, 3.0], [1.5, 3.0], [1.5, 3.5]]
colour = "#ff0000"
"""


def test_sensor_positions_by_hand():
    # ARGoS: (+-0.063, +-0.0116) in the robot frame, order (+,+), (-,+), (-,-), (+,-)
    assert GROUND_SENSORS.tolist() == [[0.063, 0.0116], [-0.063, 0.0116], [-0.063, -0.0116],
                                       [0.063, -0.0116]]
    pts = ground_points([(1.0, 2.0), (1.0, 2.0)], [0.0, math.pi / 2])
    assert np.allclose(pts[0], [[1.063, 2.0116], [0.937, 2.0116], [0.937, 1.9884], [1.063, 1.9884]],
                       rtol=0, atol=1e-12)
    # facing +y: ahead is +y, left is -x
    assert np.allclose(pts[1], [[0.9884, 2.063], [0.9884, 1.937], [1.0116, 1.937], [1.0116, 2.063]],
                       rtol=0, atol=1e-12)


def test_grey_levels_in_order():
    a = parse_arena(FLOORED, "f.toml")
    assert a.nest_grey == 0.5
    f = Floor(a)
    xy = np.array([[0.5, 1.0],   # nest: 0.5
                   [1.5, 1.0],   # plain floor: white
                   [2.5, 1.0],   # the big rect: 0.25
                   [3.0, 2.0],   # the disc, over the rect: black
                   [3.49, 2.0],  # still inside the disc
                   [3.51, 2.0],  # just out of it: the rect again
                   [1.4, 3.3],   # the red triangle, read as grey
                   [0.9, 3.05]])  # the triangle lies over the nest there
    red = 0.299 * 255 / 255
    assert f.grey(xy).tolist() == pytest.approx([0.5, 1.0, 0.25, 0.0, 0.0, 0.25, red, red])
    assert f.grey(xy.reshape(2, 4, 2)).shape == (2, 4)


def test_robot_straddling_an_edge_reads_both_sides():
    a = parse_arena(FLOORED, "f.toml")
    # centre on the nest's edge x = 1, facing +x: the front sensors (x = 1.063) are out on the
    # white floor, the back ones (x = 0.937) in the grey nest
    r = ground_readings(Floor(a), [(1.0, 1.0)], [0.0])
    assert r.tolist() == [[1.0, 0.5, 0.5, 1.0]]
    # ARGoS's InNest test: readings 2 and 3 both in (0.25, 0.75)
    assert not (0.25 < r[0, 2] < 0.75 and 0.25 < r[0, 3] < 0.75)


def test_items_lie_on_top():
    a = parse_arena(FLOORED + """
[[items]]
name = "food"
radius = 0.1
positions = [[1.5, 1.0]]
""", "f.toml")
    w = World(a, 1, seed=0, positions=[(1.5 - 0.063, 1.0)], headings=[0.0])
    # the front sensors sit on the black item (0.0116 from its centre), the back ones 0.126 away
    assert w.ground().tolist() == [[0.0, 1.0, 1.0, 0.0]]
    p = w.sense(np.zeros(1), np.zeros((1, 10), np.uint8))
    assert p.ground.tolist() == [[0.0, 1.0, 1.0, 0.0]]
    assert w.on_nest().tolist() == [False]


def test_default_nest_and_no_floor():
    a = parse_arena('name = "x"\nsize = [4.0, 4.0]\n', "x.toml")
    assert a.nest is None and a.floor_patches() == ()
    assert Floor(a).grey(np.array([[1.0, 1.0]])).tolist() == [1.0]


def test_a_tiled_floor_reads_as_patch_by_patch():
    """Beyond a few patches the floor is looked up through a spatial index: the same grey levels
    as testing every patch in order, on edges, corners, overlaps, discs and polygons alike."""
    rng = np.random.default_rng(7)
    tiles = []
    for i in range(40):  # overlapping rectangles on a 0.25 m grid, then discs and triangles over them
        x, y = rng.integers(0, 14, 2) * 0.25
        tiles.append(f"[[floor]]\nrect = [{x}, {y}, {x + 0.5}, {y + 0.75}]\ngrey = {i / 40}\n")
    for _ in range(10):
        x, y = rng.uniform(0.5, 3.5, 2)
        tiles.append(f"[[floor]]\ncircle = [{x}, {y}, 0.3]\ngrey = 0.9\n")
        tiles.append(f"[[floor]]\npolygon = [[{x}, {y}], [{x + 0.4}, {y}], [{x}, {y + 0.4}]]\ngrey = 0.1\n")
    arena = parse_arena('name = "tiled"\nsize = [4.0, 4.0]\n[nest]\nrect = [0.0, 0.0, 1.0, 4.0]\n'
                        + "\n".join(tiles))
    floor = Floor(arena)
    assert floor.tree is not None
    xy = rng.uniform(-0.1, 4.1, (3000, 4, 2))
    xy[:500] = np.round(xy[:500] * 4) / 4  # on the grid's lines and corners
    indexed = floor.grey(xy)
    floor.tree = None  # patch by patch
    assert np.array_equal(indexed, floor.grey(xy))
    assert len(np.unique(indexed)) > 20
