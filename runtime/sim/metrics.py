"""The paper's metrics, defined once (the README repeats these definitions).

* **path**: the shortest chain nest -> path robots -> goal in which each link is at most the
  camera's range (the visual range, 1 m) and has line of sight (no obstacle between). Path
  robots are the alive robots in states marked ``path``. The nest end is the nest beacon (the
  nest's centroid, where the camera sees the nest); the goal end is the goal marker.
* **path length**: that chain's polyline length, in metres.
* **formed / formation tick**: the path exists at every tick from the formation tick on for
  ``hold_ticks`` ticks (5 s by default); the formation tick is the first tick of that streak.
* **settled**: after formation the path keeps improving (the heuristic optimisations move its
  robots); it is settled once its length has stayed within ``settle_tolerance`` (1 cm) for
  ``settle_ticks`` ticks (10 s), or at the latest ``settle_limit`` ticks (300 s) after the
  formation tick, whether or not the path exists then: robots jostled by others can keep a
  formed path's length moving by more than a centimetre for ever, and a path can break for good
  after formation (a robot moved out of its neighbours' sight); such runs would otherwise go on
  to the time cap. A run stops when the path is settled; the reported path and path length are
  the last ones found (the settled path, or the path at the time cap), and **intact** says
  whether the path existed at the last tick.
* **active robot-seconds**: the sum over ticks of the alive robots in states not marked ``idle``,
  times the tick length. **engaged robots**: robots that were ever in a ``path`` state.

An arena without a goal has no path: nothing forms, and the run's summary leaves the path's keys
out. (Without a nest, the chain would start at the start area's centroid.) The swarm-level
metrics a run declares (items delivered, energy, clusters, ...) are in
:mod:`runtime.sim.swarm_metrics`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree


def chain(points: np.ndarray, nest: tuple[float, float], goal: tuple[float, float], link_range: float,
          obstacles) -> tuple[float, list[tuple[float, float]]] | None:
    """Shortest nest -> points -> goal chain with links <= ``link_range`` and line of sight."""
    points = np.asarray(points, float).reshape(-1, 2)
    nest_xy, goal_xy = np.asarray(nest, float), np.asarray(goal, float)
    if no_end_links(points, nest_xy, goal_xy, link_range):
        return None  # most ticks before a path forms
    nodes = np.vstack([nest_xy[None], points, goal_xy[None]])
    k = len(nodes)
    pairs = cKDTree(nodes).query_pairs(link_range, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.hypot(*(nodes[i] - nodes[j]).T)
    if obstacles is not None and not obstacles.is_empty and len(i):
        lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
        clear = ~shapely.intersects(lines, obstacles)
        i, j, d = i[clear], j[clear], d[clear]
    if not len(i):
        return None
    graph = csr_matrix((d, (i, j)), shape=(k, k))
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[k - 1]):
        return None
    route, at = [], k - 1
    while at >= 0:
        route.append(tuple(float(c) for c in nodes[at]))
        at = pred[at]
    return float(dist[k - 1]), route[::-1]


def no_end_links(points: np.ndarray, nest: np.ndarray, goal: np.ndarray, link_range: float) -> bool:
    """Whether no chain can start or end: no point within ``link_range`` of the nest, or none
    of the goal (and the two farther apart than that). A necessary condition for :func:`chain`
    to find none, with a margin so that rounding never turns away a link the search would take."""
    reach = link_range * (1.0 + 1e-9)
    return bool(np.hypot(*(goal - nest)) > reach and not (
        (np.hypot(*(points - nest).T) <= reach).any() and (np.hypot(*(points - goal).T) <= reach).any()))


@dataclass
class Metrics:
    """Accumulates the run's metrics tick by tick."""

    n: int
    tick_seconds: float
    link_range: float
    nest: tuple[float, float]
    goal: tuple[float, float] | None  # None: no path can form
    obstacles: object
    hold_ticks: int = 50
    settle_ticks: int = 100
    settle_tolerance: float = 0.01
    settle_limit: int = 3000
    active_ticks: int = 0
    streak_start: int | None = None
    formation_tick: int | None = None
    path_length: float | None = None
    path: list = field(default_factory=list)
    ever_path: np.ndarray | None = None
    formation_length: float | None = None
    recent: list = field(default_factory=list)  # path lengths of the last settle_ticks ticks
    settled_tick: int | None = None
    intact: bool = False  # the path existed at the last update

    def __post_init__(self):
        self.ever_path = np.zeros(self.n, dtype=bool)

    def update(self, tick: int, positions: np.ndarray, on_path: np.ndarray, active: np.ndarray) -> None:
        self.active_ticks += int(active.sum())
        self.ever_path |= on_path
        if not on_path.any() or self.goal is None:  # no goal: no path to form
            found = None
        else:
            found = chain(positions[on_path], self.nest, self.goal, self.link_range, self.obstacles)
        self.intact = found is not None
        if self.intact:
            self.path_length, self.path = found
        if self.formation_tick is None:
            self._track_formation(tick)
        elif self.settled_tick is None:
            self._track_settling(tick)

    def _track_formation(self, tick: int) -> None:
        """A streak of ``hold_ticks`` ticks with the path forms it."""
        if not self.intact:
            self.streak_start = None
            return
        if self.streak_start is None:
            self.streak_start = tick
        if tick - self.streak_start + 1 >= self.hold_ticks:
            self.formation_tick = self.streak_start
            self.formation_length = self.path_length

    def _track_settling(self, tick: int) -> None:
        """Settled when the length has stayed still, or at the limit whatever the path does."""
        if self.intact:
            self.recent.append(self.path_length)
            if len(self.recent) > self.settle_ticks:
                self.recent.pop(0)
                if max(self.recent) - min(self.recent) <= self.settle_tolerance:
                    self.settled_tick = tick
                    return
        else:
            self.recent.clear()
        if tick - self.formation_tick >= self.settle_limit:
            self.settled_tick = tick

    @property
    def settled(self) -> bool:
        return self.settled_tick is not None

    @property
    def formed(self) -> bool:
        return self.formation_tick is not None

    @property
    def active_robot_seconds(self) -> float:
        return self.active_ticks * self.tick_seconds

    @property
    def engaged_robots(self) -> int:
        return int(self.ever_path.sum())
