"""Arena files: the shipped arenas, the loader's errors, sampling, geometry helpers, pictures."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image

from fsmlang.cli import main
from runtime.experiments.paper import PAPER_ASTAR_M
from runtime.sim.arena import (
    ARENAS_DIR,
    DEFAULT_ARENA,
    FOOTBOT_RADIUS,
    Arena,
    ArenaError,
    arena_names,
    load_arena,
    parse_arena,
)
from runtime.view import picture as arena_cmd

BAD_DIR = Path(__file__).parent / "arenas_bad"
ARENA_FILES = sorted(ARENAS_DIR.glob("*.toml"))
PAPER_FILES = [p for p in ARENA_FILES if p.stem in PAPER_ASTAR_M]

# fixture -> (expected field substring, expected message substring)
BAD = {
    "syntax_error": ("toml", "line 4"),
    "items_no_region": ("items[0]", "needs a region"),
    "items_duplicate_name": ("items[1].name", "names items[0] already"),
    "items_in_obstacle": ("items[0].positions[1]", "lies in an obstacle"),
    "items_region_outside": ("items[0].rect", "outside"),
    "items_bad_delivery": ("items[0].on_delivery", "'respawn' or 'gone'"),
    "items_infinite_radius": ("items[0].radius", "finite"),
    "floor_no_shade": ("floor[0]", "grey"),
    "floor_bad_colour": ("floor[0].colour", "unknown colour"),
    "floor_grey_range": ("floor[1].grey", "less than or equal to 1"),
    "floor_circle_outside": ("floor[0].circle", "outside"),
    "light_without_nest": ("light[1].position", "missing"),
    "light_table_unknown_key": ("light.positon", "unknown field"),
    "unknown_key": ("nest.rectt", "unknown field"),
    "unknown_top_key": ("robots", "unknown field"),
    "mistyped_size": ("size[0]", "valid number"),
    "short_size": ("size", "too few"),
    "goal_in_table": ("nest.goal", "unknown field"),
    "rect_and_polygon": ("nest", "exactly one"),
    "self_intersecting": ("obstacle[1].polygon", "Self-intersection"),
    "too_few_points": ("obstacle[0].polygon", "at least 3"),
    "degenerate_polygon": ("obstacle[0].polygon", "at least 3 distinct"),
    "obstacle_outside": ("obstacle[0].rect", "outside"),
    "obstacle_circle_outside": ("obstacle[0].circle", "outside"),
    "obstacle_circle_radius": ("obstacle[1].circle", "radius must be positive"),
    "obstacle_circle_and_rect": ("obstacle[0]", "exactly one"),
    "obstacle_far_outside": ("obstacle[1].rect[1]", "far outside any arena"),
    "nest_outside": ("nest.rect", "outside"),
    "start_outside": ("start.polygon", "outside"),
    "start_overlap": ("start.rect", "overlaps obstacle[0]"),
    "nest_start_overlap": ("nest.rect", "overlaps obstacle[0]"),
    "bad_rect": ("start.rect", "x_max > x_min"),
    "goal_in_obstacle": ("goal", "inside obstacle[0]"),
    "goal_near_obstacle": ("goal", "closer than the foot-bot radius"),
    "goal_near_wall": ("goal", "outer wall"),
    "goal_outside": ("goal", "outside"),
    "unreachable": ("goal", "unreachable"),
    "narrow_gap": ("goal", "unreachable"),
    "enclosed_goal": ("goal", "unreachable"),
    "light_outside": ("light.position", "outside"),
    "bad_intensity": ("light.intensity", "positive"),
}

SMALL = """
name = "small"
size = [8.0, 4.0]
goal = [6.0, 2.0]

[nest]
rect = [0.5, 1.5, 1.5, 2.5]
"""


# --------------------------------------------------------------------------- shipped arenas


def test_arena_names_match_files():
    assert arena_names() == sorted(p.stem for p in ARENA_FILES)
    assert set(PAPER_ASTAR_M) <= set(arena_names())
    assert {"foraging", "aggregation", "clustering"} <= set(arena_names())
    assert DEFAULT_ARENA in arena_names()


@pytest.mark.parametrize("path", PAPER_FILES, ids=lambda p: p.stem)
def test_shipped_arena_loads(path: Path):
    a = load_arena(str(path))
    assert a.name == path.stem
    assert (a.width, a.height) == (8.0, 4.0)
    assert a.description
    assert a.source_path == str(path)
    # reachable goal: the start centroid and the goal share a free-space component
    free = a.free_space(FOOTBOT_RADIUS)
    comp = [p for p in shapely.get_parts(free) if p.covers(shapely.Point(a.start_centroid))]
    assert len(comp) == 1 and comp[0].covers(shapely.Point(a.goal))
    # the light hangs over the nest, the start area lies in the nest
    assert a.nest_contains(np.array([a.light_position]))[0]
    assert a.nest_polygon.buffer(1e-9).covers(a.start_polygon)
    assert a.light_intensity > 0


@pytest.mark.parametrize("name", ["obstacle1", "complex2"])
def test_corridors_let_a_swarm_through(name):
    # every obstacle gap is at least ~0.5 m: the free space of a disc of radius 0.25 m still
    # connects the start and the goal
    a = load_arena(name)
    free = a.free_space(0.25)
    comp = [p for p in shapely.get_parts(free) if p.covers(shapely.Point(a.start_centroid))]
    assert comp and comp[0].covers(shapely.Point(a.goal))


def test_load_by_name_and_path_agree():
    by_name = load_arena("obstacle2")
    assert load_arena("obstacle2.toml") == by_name
    assert load_arena(str(ARENAS_DIR / "obstacle2.toml")) == by_name
    assert load_arena(ARENAS_DIR / "obstacle2.toml") == by_name


def test_unknown_arena_lists_known_ones():
    with pytest.raises(ArenaError) as ei:
        load_arena("no_such_arena")
    assert "no such arena" in ei.value.message
    assert DEFAULT_ARENA in ei.value.hint


# --------------------------------------------------------------------------- bad files


def test_every_bad_fixture_is_in_the_table():
    assert sorted(p.stem for p in BAD_DIR.glob("*.toml")) == sorted(BAD)


@pytest.mark.parametrize("stem", sorted(BAD))
@pytest.mark.filterwarnings("error::RuntimeWarning")  # refused before any geometry overflows
def test_bad_fixture_raises(stem):
    path = BAD_DIR / f"{stem}.toml"
    field, message = BAD[stem]
    with pytest.raises(ArenaError) as ei:
        load_arena(str(path))
    e = ei.value
    assert e.path == str(path)
    assert field in e.field, (e.field, str(e))
    assert message in e.message, str(e)
    assert str(e).startswith(f"{path}: {e.field}: ")


def test_arena_error_format_and_pickle():
    e = ArenaError("a.toml", "obstacle[2].polygon", "polygon is not valid", "fix it")
    assert str(e) == "a.toml: obstacle[2].polygon: polygon is not valid (fix it)"
    assert str(ArenaError(None, "", "boom")) == "<arena>: boom"
    e2 = pickle.loads(pickle.dumps(e))
    assert (e2.path, e2.field, e2.message, e2.hint) == (e.path, e.field, e.message, e.hint)


def test_parse_arena_string_and_polygons():
    text = SMALL + """
[start]
polygon = [[0.6, 1.6], [1.4, 1.6], [1.4, 2.4], [0.6, 2.4], [0.6, 1.6]]   # closed: fine

[[obstacle]]
polygon = [[4, 0], [4, 3], [3.8, 3], [3.8, 0]]     # clockwise, integers: fine
"""
    a = parse_arena(text, "inline.toml")
    assert len(a.start) == 4  # the repeated closing vertex was dropped
    assert a.obstacles[0] and Arena.model_fields  # noqa: B015
    assert shapely.Polygon(a.obstacles[0]).exterior.is_ccw
    assert a.light_position == pytest.approx(a.nest_centroid)
    assert a.light_intensity == 3.0


def test_a_cylinder_is_an_obstacle_to_the_physics_the_sensors_and_the_paths():
    """`circle = [x, y, r]`: ARGoS's cylinder, a 64-gon to everything that reads obstacles."""
    from runtime.sim.config import WorldConfig
    from runtime.sim.paths import geodesic_path
    from runtime.sim.sensors import Sensing

    a = parse_arena(SMALL + "\n[[obstacle]]\ncircle = [4.0, 2.0, 0.5]\n", "posts.toml")
    (post,) = a.obstacle_polygons
    assert post.area == pytest.approx(np.pi * 0.25, rel=0.01) and post.exterior.is_ccw
    assert post.centroid.x == pytest.approx(4.0) and post.centroid.y == pytest.approx(2.0)
    # the geodesic from the nest to the goal (6, 2) goes round it: longer than the straight line
    assert geodesic_path(a).length > 5.0 + 0.02
    # a robot 10 cm from its surface, facing it, sees it with its proximity rays; one facing
    # away as well (24 rays all round), and one 1 m off sees nothing
    sensing = Sensing(a, WorldConfig(), seed=1)
    pos = np.array([[4.0 - 0.5 - 0.085 - 0.03, 2.0], [4.0 + 0.5 + 0.085 + 0.03, 2.0], [4.0, 3.6]])
    p = sensing.sense(pos, np.array([0.0, 0.0, 0.0]), np.ones(3, bool), np.zeros(3, np.int16),
                      np.zeros((3, WorldConfig().rab_bytes), np.uint8), tick=0)
    assert p.proximity[0].max() > 0 and p.proximity[1].max() > 0 and p.proximity[2].max() == 0


# --------------------------------------------------------------------------- geometry helpers


def test_edges_and_free_space():
    a = load_arena("obstacle3")
    e, oe = a.edges(), a.obstacle_edges()
    assert e.dtype == np.float64 and e.shape[1] == 4 and oe.shape[1] == 4
    assert len(e) == len(oe) + 4
    assert not e.flags.writeable
    # walls are the last four rows
    assert {tuple(r) for r in e[-4:].tolist()} == {
        (0.0, 0.0, 8.0, 0.0), (8.0, 0.0, 8.0, 4.0), (8.0, 4.0, 0.0, 4.0), (0.0, 4.0, 0.0, 0.0)}
    # edge lengths add up to the obstacles' perimeter
    lengths = np.hypot(oe[:, 2] - oe[:, 0], oe[:, 3] - oe[:, 1]).sum()
    assert lengths == pytest.approx(a.obstacle_union().boundary.length)
    assert a.free_space().area == pytest.approx(32.0 - a.obstacle_union().area)
    assert a.free_space(0.1).area < a.free_space().area
    assert a.free_space(0.1) is a.free_space(0.1)  # cached
    assert load_arena("open1").obstacle_edges().shape == (0, 4)


def test_nest_contains_is_vectorised():
    a = load_arena("open1")
    xy = np.array([a.nest_centroid, a.goal, (0.01, 0.01)])
    assert a.nest_contains(xy).tolist() == [True, False, False]
    assert a.nest_contains(np.zeros((3, 5, 2))).shape == (3, 5)


def test_arena_is_hashable_and_pickles_without_cache():
    a = load_arena("complex1")
    a.free_space(FOOTBOT_RADIUS)
    b = pickle.loads(pickle.dumps(a))
    assert a == b and hash(a) == hash(b)
    assert b.free_space(FOOTBOT_RADIUS).equals(a.free_space(FOOTBOT_RADIUS))
    with pytest.raises(Exception):  # noqa: B017 - frozen
        a.name = "x"  # type: ignore[misc]


# --------------------------------------------------------------------------- sample_start


def _check_discs(a: Arena, pts: np.ndarray, n: int, r: float):
    assert pts.shape == (n, 2)
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    d[np.diag_indices(n)] = np.inf
    assert d.min() >= 2 * r
    discs = shapely.buffer(shapely.points(pts), r * (1 - 1e-6), quad_segs=8)
    assert shapely.covers(a.start_polygon, discs).all()
    union = a.obstacle_union()
    if not union.is_empty:
        assert not shapely.intersects(union, discs).any()
    assert (pts >= r).all() and (pts[:, 0] <= a.width - r).all() and (pts[:, 1] <= a.height - r).all()


@pytest.mark.parametrize("name", ["open1", "complex2"])
def test_sample_start_100_robots(name):
    a = load_arena(name)
    pts = a.sample_start(100, FOOTBOT_RADIUS, np.random.default_rng(0))
    _check_discs(a, pts, 100, FOOTBOT_RADIUS)
    again = a.sample_start(100, FOOTBOT_RADIUS, np.random.default_rng(0))
    assert np.array_equal(pts, again)


def test_sample_start_dense_uses_lattice_and_fails_when_full():
    # a 1 m x 1 m start area: random addition jams near 25 foot-bots, a lattice holds ~30
    a = parse_arena(SMALL, "small.toml")
    pts = a.sample_start(28, FOOTBOT_RADIUS, np.random.default_rng(3))
    _check_discs(a, pts, 28, FOOTBOT_RADIUS)
    with pytest.raises(ArenaError) as ei:
        a.sample_start(60, FOOTBOT_RADIUS, np.random.default_rng(3))
    assert ei.value.field == "start" and "cannot place 60" in ei.value.message
    assert a.sample_start(0, FOOTBOT_RADIUS, np.random.default_rng(3)).shape == (0, 2)


def test_sample_start_avoids_obstacles_in_polygon_start():
    text = SMALL.replace('rect = [0.5, 1.5, 1.5, 2.5]', 'rect = [0.2, 0.2, 2.5, 3.8]') + """
[start]
polygon = [[0.2, 0.2], [2.5, 0.2], [2.5, 3.8], [1.5, 3.8], [1.5, 1.5], [0.2, 1.5]]
[[obstacle]]
rect = [0.2, 2.0, 1.2, 3.0]
"""
    a = parse_arena(text, "l.toml")
    pts = a.sample_start(40, FOOTBOT_RADIUS, np.random.default_rng(1))
    _check_discs(a, pts, 40, FOOTBOT_RADIUS)


# --------------------------------------------------------------------------- commands


def test_show_writes_png_with_pink_goal(tmp_path):
    out = tmp_path / "a.png"
    assert main(["arena", "show", "obstacle1", "-o", str(out)]) == 0
    a = load_arena("obstacle1")
    img = Image.open(out).convert("RGB")
    assert img.size == arena_cmd.image_size(a, 100)
    assert img.size[0] >= 800 and img.size[1] >= 400
    px, py = arena_cmd.world_to_pixel(a, a.goal, 100)
    r, g, b = img.getpixel((round(px), round(py)))
    assert r > 200 and b > 120 and g < 160, (r, g, b)
    # the nest is light blue, an obstacle is grey
    nx, ny = arena_cmd.world_to_pixel(a, (0.5, 1.0), 100)
    assert img.getpixel((round(nx), round(ny))) == arena_cmd.NEST
    ox, oy = arena_cmd.world_to_pixel(a, (4.0, 3.5), 100)
    assert img.getpixel((round(ox), round(oy))) == arena_cmd.OBSTACLE


def test_render_arena_scale():
    a = load_arena("open2")
    img = arena_cmd.render_arena(a, size_px_per_m=20)
    assert img.size == arena_cmd.image_size(a, 20) and img.mode == "RGB"


def test_show_reports_bad_arena(tmp_path, capsys):
    out = tmp_path / "bad.png"
    assert main(["arena", "show", str(BAD_DIR / "unreachable.toml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "unreachable" in err
    assert not out.exists()


def test_path_command_json_and_text(capsys):
    assert main(["arena", "path", "complex1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["arena"] == "complex1"
    assert doc["geodesic"]["length_m"] <= doc["astar"]["length_m"]
    assert doc["astar"]["points"][0] == pytest.approx(doc["start"])
    assert doc["astar"]["points"][-1] == pytest.approx(doc["goal"])
    assert main(["arena", "path", "complex1"]) == 0
    out = capsys.readouterr().out
    assert "A* (grid 0.05 m):" in out and "geodesic:" in out
    assert main(["arena", "path", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_format_reference_in_docstring_is_a_valid_arena():
    import runtime.sim.arena as ra

    block = ra.__doc__.split("::\n\n", 1)[1].split("\nPolygons are")[0]
    a = parse_arena("\n".join(line[4:] for line in block.splitlines()), "<docstring>")
    assert a.name == "obstacle1" and len(a.obstacles) == 3


# --------------------------------------------------------------------------- beyond the paper


@pytest.mark.parametrize("path", ARENA_FILES, ids=lambda p: p.stem)
def test_every_shipped_arena_loads_and_draws(path: Path):
    a = load_arena(str(path))
    assert a.name == path.stem and a.description
    img = arena_cmd.arena_picture(a, with_paths=False, scale=20)
    assert img.size == arena_cmd.image_size(a, 20)


def test_foraging_is_argos_shifted_by_two_metres():
    a = load_arena("foraging")
    assert (a.width, a.height) == (4.0, 4.0) and a.goal is None
    assert a.nest_grey == 0.5 and a.nest_contains(np.array([[0.99, 2.0], [1.01, 2.0]])).tolist() == [True, False]
    assert [xy for xy, _ in a.lights] == [(0.0, 0.5), (0.0, 1.5), (0.0, 2.5), (0.0, 3.5)]
    assert {i for _, i in a.lights} == {3.0} and a.light_position == (0.0, 0.5)
    (food,) = a.items
    assert (food.name, food.radius, food.count, food.on_delivery, food.grey, food.auto) == \
        ("food", 0.1, 15, "respawn", 0.0, True)
    assert food.region.rect == (1.1, 0.3, 3.7, 3.7)  # ARGoS x in [-0.9, 1.7], y in [-1.7, 1.7]
    # ARGoS's 0.1 m walls centred on the sides leave 3.9 m of floor
    assert a.free_space().bounds == pytest.approx((0.05, 0.05, 3.95, 3.95))


def test_no_nest_no_goal_no_light():
    a = parse_arena('name = "bare"\nsize = [4.0, 4.0]\n', "bare.toml")
    assert a.nest is None and a.goal is None and a.lights == () and a.light_position is None
    assert a.start_polygon.area == pytest.approx(16.0)  # robots anywhere on the floor
    assert a.nest_contains(np.array([[1.0, 1.0]])).tolist() == [False]
    assert a.nest_centroid is None
    pts = a.sample_start(50, FOOTBOT_RADIUS, np.random.default_rng(0))
    assert pts.shape == (50, 2)
    # obstacles in a whole-floor start area are fine: robots are placed around them
    b = parse_arena('name = "bare"\nsize = [4.0, 4.0]\n[[obstacle]]\nrect = [1, 1, 3, 3]\n', "b.toml")
    inside = shapely.contains_xy(b.obstacle_union(), *b.sample_start(30, FOOTBOT_RADIUS, np.random.default_rng(0)).T)
    assert not inside.any()


def test_lights_table_array_and_default():
    one = parse_arena(SMALL + "[light]\nposition = [1.0, 2.0]\nintensity = 2.0\n", "one.toml")
    assert one.lights == (((1.0, 2.0), 2.0),) and one.light_intensity == 2.0
    many = parse_arena(SMALL + "[[light]]\nposition = [1.0, 2.0]\n[[light]]\nintensity = 5.0\n", "m.toml")
    assert many.lights == (((1.0, 2.0), 3.0), (many.nest_centroid, 5.0))
    default = parse_arena(SMALL, "d.toml")
    assert default.lights == ((default.nest_centroid, 3.0),)


def test_arena_built_directly_keeps_one_light_fields():
    a = Arena(name="t", width=4.0, height=4.0, nest=((0, 0), (1, 0), (1, 1), (0, 1)),
              light_position=(0.5, 0.5), light_intensity=2.0, goal=(3.5, 3.5),
              start=((0, 0), (1, 0), (1, 1), (0, 1)))
    assert a.lights == (((0.5, 0.5), 2.0),)
    b = Arena(name="t", width=4.0, height=4.0, start=((0, 0), (1, 0), (1, 1), (0, 1)),
              lights=(((1.0, 1.0), 3.0), ((2.0, 2.0), 1.0)))
    assert b.light_position == (1.0, 1.0) and b.light_intensity == 3.0 and b.goal is None


def test_floor_patches_and_item_kinds():
    a = parse_arena(SMALL + """
[[floor]]
circle = [4.0, 2.0, 0.5]
colour = "blue"
[[floor]]
polygon = [[5, 1], [6, 1], [6, 2]]
grey = 0.2
[[items]]
name = "puck"
radius = 0.05
count = 4
circle = [4.0, 2.0, 0.5]
on_delivery = "gone"
""", "f.toml")
    nest, disc, tri = a.floor_patches()
    assert nest.grey == 0.5 and nest.rgb == (128, 128, 128)
    assert disc.shape.circle == (4.0, 2.0, 0.5) and disc.rgb == (40, 80, 230)
    assert disc.grey == pytest.approx((0.299 * 40 + 0.587 * 80 + 0.114 * 230) / 255)
    assert tri.grey == 0.2 and len(tri.shape.vertices) == 3
    assert disc.shape.contains(np.array([[4.49, 2.0], [4.5, 2.0]])).tolist() == [True, False]
    (puck,) = a.items
    assert puck.count == 4 and puck.region.circle == (4.0, 2.0, 0.5) and puck.on_delivery == "gone"
    assert pickle.loads(pickle.dumps(a)) == a


def test_goalless_arena_commands(tmp_path, capsys):
    assert main(["arena", "path", "foraging"]) == 0
    said = capsys.readouterr().out
    assert "has no goal" in said and "no path" in said
    assert main(["arena", "path", "foraging", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["astar"] is None
    out = tmp_path / "f.png"
    assert main(["arena", "show", "foraging", "-o", str(out)]) == 0
    a = load_arena("foraging")
    img = Image.open(out).convert("RGB")
    # a food disk where seed 1 places it is black; the nest strip light blue
    from runtime.sim.items import Items

    fx, fy = arena_cmd.world_to_pixel(a, Items(a, 0, seed=1).position[0], 100)
    assert img.getpixel((round(fx), round(fy))) == (0, 0, 0)
    nx, ny = arena_cmd.world_to_pixel(a, (0.5, 1.0), 100)
    assert img.getpixel((round(nx), round(ny))) == arena_cmd.NEST
    assert main(["arena", "list"]) == 0
    listing = capsys.readouterr().out
    assert "foraging" in listing and "nest, items" in listing and "obstacle1" in listing


def test_start_placement_is_the_all_pairs_random_sequential_addition():
    """The placement buckets accepted centres in cells: the same centres, in the same order, as
    comparing each candidate with every centre placed before it."""
    import shapely

    from runtime.sim import arena as A

    def all_pairs(region, n, sep, rng, patience=2000):
        x0, y0, x1, y1 = region.bounds
        accepted, misses = [], 0
        for _ in range(10000):
            cand = rng.uniform((x0, y0), (x1, y1), size=(512, 2))
            for p in cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])]:
                if accepted and np.min(np.sum((np.array(accepted) - p) ** 2, axis=1)) < sep * sep:
                    misses += 1
                    if misses > patience:
                        return None
                    continue
                accepted.append(p)
                misses = 0
                if len(accepted) == n:
                    return np.array(accepted)
        return None

    for name, n in (("open1", 100), ("obstacle3", 60), ("complex2", 250)):
        a = A.load_arena(name)
        region = a.start_polygon.buffer(-0.085).intersection(a.free_space(0.085))
        for seed in (1, 2):
            want = all_pairs(region, n, 0.17, np.random.default_rng(seed))
            got = A._random_sequential(region, n, 0.17, np.random.default_rng(seed))
            assert (want is None) == (got is None) and (want is None or np.array_equal(want, got)), (name, seed)
