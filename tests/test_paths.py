"""A* baseline and geodesic paths: hand-known cases and every shipped arena."""

from __future__ import annotations

import math

import pytest
import shapely

from runtime.experiments.paper import PAPER_ASTAR_M
from runtime.sim.arena import ArenaError, arena_names, load_arena, parse_arena
from runtime.sim.paths import FOOTBOT_RADIUS, astar_path, geodesic_path, polyline_length

R = FOOTBOT_RADIUS


def _arena(tmp_path, goal, obstacles=(), start=(0.5, 1.5, 1.5, 2.5)):
    text = f'name = "t"\nsize = [8.0, 4.0]\ngoal = [{goal[0]}, {goal[1]}]\n\n[nest]\n'
    text += f"rect = {list(start)}\n"
    for o in obstacles:
        text += f"\n[[obstacle]]\nrect = {list(o)}\n"
    path = tmp_path / "t.toml"
    path.write_text(text)
    return load_arena(str(path))


@pytest.mark.parametrize("goal", [(7.0, 2.0), (7.0, 3.2), (4.0, 0.5)])
def test_empty_arena_is_a_straight_line(tmp_path, goal):
    a = _arena(tmp_path, goal)
    d = math.dist(a.start_centroid, goal)
    geo = geodesic_path(a)
    assert geo.length == pytest.approx(d, abs=1e-9)
    assert geo.points == [a.start_centroid, goal]
    ast = astar_path(a)
    assert d <= ast.length <= 1.09 * d  # octile detour is at most 8.2 %
    assert ast.points[0] == a.start_centroid and ast.points[-1] == goal


def _wall_detour(s, g, c1, c2, r):
    """Start -> tangent to the circle of radius r round c1 -> arc -> straight -> arc round c2 ->
    tangent -> goal, for a path passing over the two (equal-height) corners c1, c2."""
    def side(p, c):
        d = math.dist(p, c)
        t = math.sqrt(d * d - r * r)
        alpha = math.atan2(c[1] - p[1], abs(c[0] - p[0]))
        return t + r * (alpha + math.asin(r / d))
    return side(s, c1) + math.dist(c1, c2) + side(g, c2)


def test_single_wall_detour_matches_hand_computation(tmp_path):
    # a wall from the floor to y = 3 at x in [3.9, 4.1]; start centroid (1, 2), goal (7, 2.5)
    a = _arena(tmp_path, (7.0, 2.5), obstacles=[(3.9, 0.0, 4.1, 3.0)])
    want = _wall_detour((1.0, 2.0), (7.0, 2.5), (3.9, 3.0), (4.1, 3.0), R)
    geo = geodesic_path(a)
    # the rounded corners are inscribed polygons: a hair shorter than the exact circles
    assert want - 1e-3 <= geo.length <= want + 1e-9
    assert geo.length == pytest.approx(polyline_length(geo.points))
    ast = astar_path(a)
    assert geo.length <= ast.length <= 1.10 * geo.length
    # the detour passes over the wall top, clear by about a radius
    top = max(y for x, y in geo.points if 3.8 < x < 4.2)
    assert top == pytest.approx(3.0 + R, abs=2e-3)


def test_geodesic_stays_in_free_space(tmp_path):
    a = _arena(tmp_path, (7.0, 1.0), obstacles=[(2.5, 1.0, 3.0, 4.0), (4.5, 0.0, 5.0, 3.0)])
    geo = geodesic_path(a)
    line = shapely.LineString(geo.points)
    assert a.free_space(R).buffer(1e-6).covers(line)
    assert a.obstacle_union().distance(line) >= R * (1 - 0.02)


def test_unreachable_goal_fails_on_load(tmp_path):
    with pytest.raises(ArenaError) as ei:
        _arena(tmp_path, (7.0, 2.0), obstacles=[(3.0, 0.0, 3.2, 4.0)])
    assert ei.value.field == "goal" and "unreachable" in ei.value.message
    # a 16 cm gap is too narrow for a 17 cm foot-bot, a 20 cm gap is fine
    with pytest.raises(ArenaError):
        _arena(tmp_path, (7.0, 2.0), obstacles=[(3.0, 0.0, 3.2, 1.9), (3.0, 2.06, 3.2, 4.0)])
    a = _arena(tmp_path, (7.0, 2.0), obstacles=[(3.0, 0.0, 3.2, 1.9), (3.0, 2.1, 3.2, 4.0)])
    assert geodesic_path(a).length == pytest.approx(6.0, abs=1e-3)  # through the gap
    # a 0.05 m grid may resolve no cell centre in a gap that narrow; a 0.3 m gap it does
    a = _arena(tmp_path, (7.0, 2.5), obstacles=[(3.0, 0.0, 3.2, 1.85), (3.0, 2.15, 3.2, 4.0)])
    assert geodesic_path(a).length <= astar_path(a).length


@pytest.mark.parametrize("name", [n for n in arena_names() if n in PAPER_ASTAR_M])  # with a goal
def test_shipped_arena_paths(name):
    a = load_arena(name)
    ast = astar_path(a)
    geo = geodesic_path(a)
    assert geo.length <= ast.length
    assert ast.length == pytest.approx(polyline_length(ast.points))
    assert geo.points[0] == a.start_centroid and geo.points[-1] == a.goal
    # the A* lengths follow the paper's Table III within 10 %
    assert ast.length == pytest.approx(PAPER_ASTAR_M[name], rel=0.10)


def test_astar_resolution_and_radius():
    a = load_arena("obstacle2")
    geo = geodesic_path(a)
    fine = astar_path(a, resolution=0.025)
    assert geo.length <= fine.length
    # a thinner robot has a shorter (or equal) path
    assert geodesic_path(a, radius=0.02).length <= geo.length
    with pytest.raises(ValueError):
        astar_path(a, resolution=0)


def test_parse_arena_string_paths():
    a = parse_arena('name = "s"\nsize = [4.0, 2.0]\ngoal = [3.5, 1.0]\n[nest]\n'
                    'rect = [0.2, 0.5, 1.0, 1.5]\n')
    assert geodesic_path(a).length == pytest.approx(3.5 - 0.6)


@pytest.mark.parametrize("name", ["obstacle3", "complex2"])
def test_astar_is_optimal_on_its_grid(name):
    # Dijkstra (scipy) on the same 8-connected grid, with the same endpoint joins
    import numpy as np
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from runtime.sim.paths import _endpoint_cells, blocked_grid

    a = load_arena(name)
    blocked, xs, ys = blocked_grid(a)
    ny, nx = blocked.shape
    c = xs[1] - xs[0]
    free = ~blocked
    rows, cols, w = [], [], []
    idx = np.arange(nx * ny).reshape(ny, nx)
    for di, dj in [(1, 0), (0, 1), (1, 1), (1, -1)]:
        j0, j1 = max(0, -dj), ny - max(0, dj)
        i0, i1 = 0, nx - di
        a_ = idx[j0:j1, i0:i1]
        b_ = idx[j0 + dj:j1 + dj, i0 + di:i1 + di]
        ok = free[j0:j1, i0:i1] & free[j0 + dj:j1 + dj, i0 + di:i1 + di]
        if di and dj:  # no corner cutting
            ok &= free[j0:j1, i0 + di:i1 + di] & free[j0 + dj:j1 + dj, i0:i1]
        rows += a_[ok].tolist()
        cols += b_[ok].tolist()
        w += [c * math.hypot(di, dj)] * int(ok.sum())
    s, t = nx * ny, nx * ny + 1
    for cell, d in _endpoint_cells(blocked, xs, ys, a.start_centroid, c * math.sqrt(2)):
        rows.append(s), cols.append(cell), w.append(d)
    for cell, d in _endpoint_cells(blocked, xs, ys, a.goal, c * math.sqrt(2)):
        rows.append(cell), cols.append(t), w.append(d)
    graph = coo_matrix((w, (rows, cols)), shape=(t + 1, t + 1)).tocsr()
    best = dijkstra(graph, directed=False, indices=s)[t]
    assert astar_path(a).length == pytest.approx(best, abs=1e-9)
