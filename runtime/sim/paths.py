"""Reference paths from the start to the goal: the paper's A* baseline and the geodesic limit.

Both start at the arena's **start-area centroid** (``Arena.start_centroid``; for the shipped
arenas the start area is the nest) and end at the goal, for a disc robot of radius ``radius``.

* :func:`astar_path` - 8-connected grid A* (the paper's baseline, Table III): square cells of
  about ``resolution`` metres; a cell is blocked when its centre is within ``radius`` of an
  obstacle (exact distance) or of an outer wall; diagonal moves may not cut a blocked corner;
  octile heuristic; among equally short grid paths the one hugging the start-goal line wins.
  The exact start joins the free cells within one cell diagonal of it (likewise the goal); the
  path is exact start -> cell centres -> exact goal, and its length is that polyline's;
  ``points`` keeps only its corners (collinear cell centres dropped). Gaps narrower than about
  ``2 * radius + resolution`` may hold no free cell centre: use a finer ``resolution``.
* :func:`geodesic_path` - the shortest path in the plane: a visibility graph over the reflex
  vertices of :meth:`Arena.free_space` ``(inflate=radius)`` (obstacles grown with round joins,
  ``QUAD_SEGS`` segments per quarter circle, vertices on the true circle), a segment being
  usable when the free space (grown by 1e-7 m against round-off) covers it; Dijkstra with
  ``heapq``. Because the rounded corners are inscribed polygons, this is a lower bound, a
  fraction of a millimetre per corner short of the exact geodesic (0.3 mm round a wall's two
  corners for a foot-bot); it is shorter than :func:`astar_path` on every shipped arena (tested).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
import shapely

from runtime.sim.arena import FOOTBOT_RADIUS, Arena, ArenaError

__all__ = ["FOOTBOT_RADIUS", "PlannedPath", "astar_path", "geodesic_path", "polyline_length"]

_SLACK = 1e-7
MAX_CORNERS = 4_000  # reflex corners of the free space: the visibility graph has up to 8M candidate edges
MAX_GRID_CELLS = 16_000_000  # the A* grid's cells (a few hundred MB of work arrays at most)


@dataclass(frozen=True)
class PlannedPath:
    length: float
    """Metres."""
    points: list[tuple[float, float]]
    """Polyline from the start centroid to the goal."""


def polyline_length(points) -> float:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


def _corners(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    if len(points) <= 2:
        return list(points)
    out = [points[0]]
    for k in range(1, len(points) - 1):
        ax, ay = out[-1]
        bx, by = points[k]
        cx, cy = points[k + 1]
        if abs((bx - ax) * (cy - by) - (by - ay) * (cx - bx)) > 1e-12 or (
                (bx - ax) * (cx - bx) + (by - ay) * (cy - by) < 0):
            out.append(points[k])
    out.append(points[-1])
    return out


# --------------------------------------------------------------------------- grid A*


def blocked_grid(arena: Arena, resolution: float = 0.05, radius: float = FOOTBOT_RADIUS):
    """``(blocked, xs, ys)``: a (ny, nx) bool mask and the cell-centre coordinates."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise ArenaError(arena.source_path, "resolution", f"{resolution} m: a grid cell must be a positive length")
    cells = (arena.width / resolution) * (arena.height / resolution)
    if cells > MAX_GRID_CELLS:
        coarsest = math.sqrt(arena.width * arena.height / MAX_GRID_CELLS)
        raise ArenaError(arena.source_path, "resolution",
                         f"a {resolution:g} m grid of {arena.name} has {cells:,.0f} cells, more than "
                         f"{MAX_GRID_CELLS:,}", f"use a resolution of at least {coarsest:.3g} m")
    nx = max(1, int(round(arena.width / resolution)))
    ny = max(1, int(round(arena.height / resolution)))
    xs = (np.arange(nx) + 0.5) * (arena.width / nx)
    ys = (np.arange(ny) + 0.5) * (arena.height / ny)
    gx, gy = np.meshgrid(xs, ys)
    blocked = (gx < radius) | (gx > arena.width - radius) | (gy < radius) | (
        gy > arena.height - radius)
    union = arena.obstacle_union()
    if not union.is_empty:
        free = ~blocked
        pts = shapely.points(gx[free], gy[free])
        near = shapely.dwithin(union, pts, radius)
        idx = np.flatnonzero(free.ravel())
        blocked.ravel()[idx[near]] = True
    return blocked, xs, ys


def _endpoint_cells(blocked: np.ndarray, xs, ys, p, reach: float) -> list[tuple[int, float]]:
    """Free cells whose centres lie within ``reach`` of ``p`` (else the nearest free cell),
    with their distances to ``p``."""
    free = np.flatnonzero(~blocked.ravel())
    if free.size == 0:
        return []
    nx = len(xs)
    d = np.hypot(xs[free % nx] - p[0], ys[free // nx] - p[1])
    near = d <= reach
    if not near.any():
        near = d == d.min()
    return list(zip(free[near].tolist(), d[near].tolist(), strict=True))


def astar_path(arena: Arena, resolution: float = 0.05, radius: float = FOOTBOT_RADIUS) -> PlannedPath:
    """8-connected grid A* from the start centroid to the goal (see the module docstring).

    The exact start joins every free cell whose centre is within one cell diagonal of it (at
    their Euclidean distance), and likewise the goal, so the endpoints never double back."""
    if not resolution > 0:
        raise ValueError("resolution must be positive")
    blocked, xs, ys = blocked_grid(arena, resolution, radius)
    ny, nx = blocked.shape
    cx, cy = arena.width / nx, arena.height / ny
    cd = math.hypot(cx, cy)
    start = tuple(map(float, arena.start_centroid))
    goal = tuple(map(float, arena.goal))
    sources = _endpoint_cells(blocked, xs, ys, start, cd)
    sinks = dict(_endpoint_cells(blocked, xs, ys, goal, cd))
    if not sources or not sinks:
        raise ArenaError(arena.source_path, "goal", f"A* grid at {resolution:g} m has no free cell")
    flat = blocked.ravel().tolist()
    gx, gy = goal
    # octile distance to the goal point (Euclidean if the cells are not square), less the most
    # that the final straight leg from a sink cell can save: admissible and consistent
    slack = 0.0824 * max(sinks.values())
    square = abs(cx - cy) < 1e-9 * cx
    k = math.sqrt(2.0) - 1.0

    def h(i: int, j: int) -> float:
        dx, dy = abs(xs[i] - gx), abs(ys[j] - gy)
        if not square:
            return math.hypot(dx, dy)
        return max(0.0, (dx + k * dy if dx >= dy else dy + k * dx) - slack)

    # among equally short paths prefer cells near the start-goal line (straighter pictures)
    lx, ly = gx - start[0], gy - start[1]
    norm = math.hypot(lx, ly) or 1.0

    def tie(c: int) -> float:
        return abs((xs[c % nx] - start[0]) * ly - (ys[c // nx] - start[1]) * lx) / norm

    target = nx * ny  # the virtual goal node
    g: dict[int, float] = {}
    parent: dict[int, int] = {}
    heap = []
    for c, d in sources:
        if d < g.get(c, math.inf):
            g[c] = d
            parent[c] = -1
            heapq.heappush(heap, (round(d + h(c % nx, c // nx), 9), tie(c), d, c))
    closed = bytearray(nx * ny + 1)
    moves = [(1, 0, cx), (-1, 0, cx), (0, 1, cy), (0, -1, cy),
             (1, 1, cd), (1, -1, cd), (-1, 1, cd), (-1, -1, cd)]
    found = False
    while heap:
        _, _, gc, c = heapq.heappop(heap)
        if closed[c]:
            continue
        if c == target:
            found = True
            break
        closed[c] = 1
        if c in sinks:
            ng = gc + sinks[c]
            if ng < g.get(target, math.inf):
                g[target] = ng
                parent[target] = c
                heapq.heappush(heap, (round(ng, 9), 0.0, ng, target))
        i, j = c % nx, c // nx
        for di, dj, cost in moves:
            ii, jj = i + di, j + dj
            if not (0 <= ii < nx and 0 <= jj < ny):
                continue
            n = jj * nx + ii
            if flat[n] or closed[n]:
                continue
            if di and dj and (flat[j * nx + ii] or flat[jj * nx + i]):
                continue  # no corner cutting
            ng = gc + cost
            if ng < g.get(n, math.inf):
                g[n] = ng
                parent[n] = c
                heapq.heappush(heap, (round(ng + h(ii, jj), 9), tie(n), ng, n))
    if not found:
        raise ArenaError(arena.source_path, "goal",
                         f"A* at {resolution:g} m finds no path from the start to the goal",
                         "try a finer resolution; gaps may be narrower than the grid resolves")
    cells = []
    c = parent[target]
    while c >= 0:
        cells.append((float(xs[c % nx]), float(ys[c // nx])))
        c = parent[c]
    cells.reverse()
    pts = [start, *cells, goal]
    pts = [p for k, p in enumerate(pts) if k == 0 or p != pts[k - 1]]
    return PlannedPath(length=polyline_length(pts), points=_corners(pts))


# --------------------------------------------------------------------------- geodesic


def _reflex_vertices(geom) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices where the free space (interior on the left of every ring) turns right, with
    the vertex before and after each on its ring."""
    out, before, after = [], [], []
    for p in shapely.get_parts(geom):
        for ring in [p.exterior, *p.interiors]:
            c = np.asarray(ring.coords, dtype=np.float64)[:-1]
            if len(c) < 3:
                continue
            prev, nxt = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
            a, b = c - prev, nxt - c
            reflex = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < -1e-12
            out.append(c[reflex])
            before.append(prev[reflex])
            after.append(nxt[reflex])
    if not out:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(out), np.vstack(before), np.vstack(after)


def _tangent(at: np.ndarray, before: np.ndarray, after: np.ndarray, to: np.ndarray) -> np.ndarray:
    """Whether the line from each reflex vertex ``at`` towards ``to`` leaves both its ring
    neighbours on one side: only such (tangent) edges can lie on a shortest path, which bends
    round a corner and never cuts into it."""
    d = to - at
    side_b = d[:, 0] * (before[:, 1] - at[:, 1]) - d[:, 1] * (before[:, 0] - at[:, 0])
    side_a = d[:, 0] * (after[:, 1] - at[:, 1]) - d[:, 1] * (after[:, 0] - at[:, 0])
    return side_b * side_a >= 0.0


def geodesic_path(arena: Arena, radius: float = FOOTBOT_RADIUS) -> PlannedPath:
    """Shortest start-centroid-to-goal path for a disc of ``radius`` (see the module docstring)."""
    free = arena.free_space(radius)
    start = tuple(map(float, arena.start_centroid))
    goal = tuple(map(float, arena.goal))
    comp = next((p for p in shapely.get_parts(free) if p.covers(shapely.Point(start))), None)
    if comp is None or not comp.covers(shapely.Point(goal)):
        raise ArenaError(arena.source_path, "goal", "goal is unreachable from the start for a "
                         f"robot of radius {radius:g} m")
    region = comp.buffer(_SLACK, quad_segs=1, join_style="mitre")
    shapely.prepare(region)
    if region.covers(shapely.LineString([start, goal])):
        return PlannedPath(length=math.dist(start, goal), points=[start, goal])

    corners, before, after = _reflex_vertices(comp)
    if len(corners) > MAX_CORNERS:
        raise ArenaError(arena.source_path, "obstacle", f"{len(corners):,} obstacle corners; the "
                         f"geodesic is computed for at most {MAX_CORNERS:,}",
                         "use fewer, simpler obstacles (or no goal, if no path is measured)")
    nodes = np.vstack([np.array([start, goal]), corners])
    n = len(nodes)
    iu, ju = np.triu_indices(n, k=1)
    # start and goal (nodes 0 and 1) are free ends; a corner takes only edges tangent at it
    ends = np.vstack([np.full((2, 2), np.nan), corners])
    prev = np.vstack([np.full((2, 2), np.nan), before])
    nxt = np.vstack([np.full((2, 2), np.nan), after])
    keep = np.ones(len(iu), dtype=bool)
    for here, there in ((iu, ju), (ju, iu)):
        corner = here >= 2
        keep[corner] &= _tangent(ends[here[corner]], prev[here[corner]], nxt[here[corner]],
                                 nodes[there[corner]])
    iu, ju = iu[keep], ju[keep]
    segs = np.stack([nodes[iu], nodes[ju]], axis=1)
    ok = shapely.covers(region, shapely.linestrings(segs))
    iu, ju = iu[ok], ju[ok]
    w = np.hypot(*(nodes[iu] - nodes[ju]).T)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for a, b, d in zip(iu.tolist(), ju.tolist(), w.tolist(), strict=True):
        adj[a].append((b, d))
        adj[b].append((a, d))

    dist = [math.inf] * n
    prev = [-1] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        if u == 1:
            break
        for v, wv in adj[u]:
            nd = d + wv
            if nd < dist[v]:
                dist[v] = nd
                prev[v] = u
                heapq.heappush(heap, (nd, v))
    if not math.isfinite(dist[1]):
        raise ArenaError(arena.source_path, "goal", "no geodesic found (visibility graph is "
                         "disconnected)")
    path = []
    u = 1
    while u >= 0:
        path.append((float(nodes[u, 0]), float(nodes[u, 1])))
        u = prev[u]
    path.reverse()
    return PlannedPath(length=float(dist[1]), points=path)
