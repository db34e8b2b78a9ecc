"""Objects on the floor: the items of an arena's ``[[items]]`` kinds, picked up, carried and
dropped, as ARGoS's foraging loop functions handle its food.

Every item is a disc of its kind's radius. It is in one of three conditions (``holder``):

* on the floor (``FLOOR``, -1): robots can pick it up; the ground sensor reads its kind's grey
  over it (black by default, as ARGoS draws its food);
* carried by robot ``r`` (``holder == r``): it moves with the robot; a robot carries at most one;
* gone (``GONE``, -2): delivered, of a kind whose ``on_delivery`` is ``"gone"``.

**Picking up** (:meth:`Items.pick_up`): a robot that carries nothing takes the item on the floor
whose centre is nearest its own centre among those it stands on (its centre closer than the
item's radius: ARGoS's ``SquareLength() < radius^2``). Two robots on one item: the nearer to
its centre takes it (the lower index at equal distances); the other takes nothing this time.

**Dropping** (:meth:`Items.drop`): a robot's item either lands in the nest, where it counts as
**delivered** (per kind, and per robot) and then respawns at random in its kind's region (a new
placement; without a region, back at its own first position) or is gone, per the kind's
``on_delivery``; or, dropped outside the nest (``where="anywhere"``), it lies on the floor where
the robot stands. ``where="nest"`` drops only robots that are in the nest.

**Automatic kinds** (``auto = true``): each tick, after physics and before sensing (ARGoS's
PreStep), every alive robot carrying an item of an automatic kind that is in the nest drops it,
then every alive robot carrying nothing outside the nest picks up an automatic item it stands
on: ARGoS's foraging loop functions, with no action in the controller.

**Placement** is uniform in the kind's region, clear of obstacles (rejection sampling), and
draws from :mod:`runtime.sim.rng`'s stream ``STREAM_ITEMS`` keyed by the item and how many
times it has been placed: the same seed gives the same placements and respawns in any process,
whatever else the run does. Items may overlap one another (as in ARGoS).
"""

from __future__ import annotations

import numpy as np
import shapely

from runtime.sim import rng

FLOOR = -1
GONE = -2
MAX_ATTEMPTS = 1000
"""Rejection-sampling rounds before an item falls back to a point of its region's free floor."""
_BRUTE_FORCE = 1 << 18
"""Point x disc pairs below which lookups compare every pair (else a k-d tree)."""


def containing(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """For each point ``(P, 2)``, the index of the disc (``centres`` ``(D, 2)``, ``radii``
    ``(D,)``) containing it whose centre is nearest (strictly inside: squared distance below
    the squared radius), or -1."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p, d = len(points), len(centres)
    out = np.full(p, -1, dtype=np.int64)
    if p == 0 or d == 0:
        return out
    r2 = radii * radii
    if p * d <= _BRUTE_FORCE:
        d2 = ((points[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1)
        d2 = np.where(d2 < r2[None, :], d2, np.inf)
        j = np.argmin(d2, axis=1)
        ok = np.isfinite(d2[np.arange(p), j])
        out[ok] = j[ok]
        return out
    from scipy.spatial import cKDTree

    k = min(8, d)
    _, j = cKDTree(centres).query(points, k=k, distance_upper_bound=float(radii.max()))
    j = j.reshape(p, k)
    valid = j < d
    jc = np.where(valid, j, 0)
    d2 = ((points[:, None, :] - centres[jc]) ** 2).sum(axis=-1)  # exact, as the brute force
    d2 = np.where(valid & (d2 < r2[jc]), d2, np.inf)
    col = np.argmin(d2, axis=1)
    ok = np.isfinite(d2[np.arange(p), col])
    out[ok] = jc[np.arange(p), col][ok]
    return out


class Items:
    """The items of one run: ``kind`` ``(M,)`` (index into ``kinds``), ``position`` ``(M, 2)``
    (a carried item's is its carrier's, see :meth:`positions`), ``holder`` ``(M,)``,
    ``carried`` ``(N,)`` (each robot's item, -1 none), ``delivered`` ``(K,)`` per kind and
    ``delivered_by`` ``(N,)`` per robot. See the module docstring for the rules."""

    def __init__(self, arena, n_robots: int, seed: int):
        self.arena = arena
        self.kinds = tuple(arena.items)
        self.names = [k.name for k in self.kinds]
        self.seed = int(seed)
        counts = [k.count for k in self.kinds]
        self.kind = np.repeat(np.arange(len(self.kinds)), counts).astype(np.int16)
        self.radius = np.array([k.radius for k in self.kinds], dtype=np.float64)[self.kind] \
            if self.kinds else np.zeros(0)
        self.grey = np.array([k.grey for k in self.kinds], dtype=np.float64)
        self.auto_kind = np.array([k.auto for k in self.kinds], dtype=bool)
        self.has_auto = bool(self.auto_kind.any())
        m = len(self.kind)
        self.holder = np.full(m, FLOOR, dtype=np.int32)
        self.placements = np.zeros(m, dtype=np.int64)  # times each item has been placed
        self.carried = np.full(int(n_robots), -1, dtype=np.int32)
        self.delivered = np.zeros(len(self.kinds), dtype=np.int64)
        self.delivered_by = np.zeros(int(n_robots), dtype=np.int64)
        self.first = np.searchsorted(self.kind, np.arange(len(self.kinds)))  # each kind's first item
        self._free = [self._free_region(k) for k in self.kinds]
        self.position = np.zeros((m, 2), dtype=np.float64)
        for ki, k in enumerate(self.kinds):
            ids = np.arange(self.first[ki], self.first[ki] + k.count)
            if k.positions:
                self.position[ids] = np.asarray(k.positions, dtype=np.float64)
            else:
                self.position[ids] = self._sample(ki, ids)
        self.home = self.position.copy()

    # -- placement -------------------------------------------------------------------------
    def _free_region(self, kind):
        """The kind's region with the obstacles cut out (None: no region)."""
        if kind.region is None:
            return None
        region = kind.region.polygon  # a circle's polygon is only for the fallback below
        obstacles = self.arena.obstacle_union()
        blocked = not obstacles.is_empty and region.intersects(obstacles)
        free = region.difference(obstacles) if blocked else region
        shapely.prepare(free)
        return kind.region, (obstacles if blocked else None), free

    def _sample(self, ki: int, ids: np.ndarray) -> np.ndarray:
        """Places for items ``ids`` of kind ``ki`` (see the module docstring: the draws are keyed
        by item and placement count, so they do not depend on what else happens in the run)."""
        shape, obstacles, free = self._free[ki]
        x0, y0, x1, y1 = shape.bounds
        keys = (self.placements[ids].astype(np.uint64) << np.uint64(32)) | ids.astype(np.uint64)
        out = np.empty((len(ids), 2), dtype=np.float64)
        todo = np.arange(len(ids))
        for attempt in range(MAX_ATTEMPTS):
            ux = rng.uniform01(self.seed, rng.STREAM_ITEMS, attempt, keys[todo], draw=1)
            uy = rng.uniform01(self.seed, rng.STREAM_ITEMS, attempt, keys[todo], draw=2)
            xy = np.stack([x0 + ux * (x1 - x0), y0 + uy * (y1 - y0)], axis=1)
            ok = shape.contains(xy)
            if obstacles is not None and ok.any():
                ok &= ~shapely.intersects_xy(obstacles, xy[:, 0], xy[:, 1])
            out[todo[ok]] = xy[ok]
            todo = todo[~ok]
            if not len(todo):
                return out
        p = free.representative_point()  # a sliver of free floor the draws keep missing
        out[todo] = (p.x, p.y)
        return out

    def _place_again(self, items: np.ndarray) -> None:
        """Respawn ``items``: a new placement in their kind's region, or back home without one."""
        self.placements[items] += 1
        for ki in np.unique(self.kind[items]):
            these = items[self.kind[items] == ki]
            if self._free[ki] is None:
                self.position[these] = self.home[these]
            else:
                self.position[these] = self._sample(int(ki), these)

    # -- what robots do ---------------------------------------------------------------------
    def _robots(self, robots) -> np.ndarray:
        a = np.asarray(robots)
        if a.dtype == bool:
            return np.flatnonzero(a)
        return np.unique(a.astype(np.int64))

    def pick_up(self, position: np.ndarray, robots, kinds=None) -> np.ndarray:
        """Robots ``robots`` (a bool mask or indices) that carry nothing pick up the item they
        stand on (see the module docstring); ``kinds``: a bool mask over the kinds they may take
        (default all). Returns the ``(N,)`` bool mask of robots that picked one up."""
        picked = np.zeros(len(self.carried), dtype=bool)
        r = self._robots(robots)
        r = r[self.carried[r] < 0]
        avail = self.holder == FLOOR
        if kinds is not None:
            avail &= np.asarray(kinds, dtype=bool)[self.kind]
        avail = np.flatnonzero(avail)
        if not len(r) or not len(avail):
            return picked
        pos = np.asarray(position, dtype=np.float64)[r]
        j = containing(pos, self.position[avail], self.radius[avail])
        has = j >= 0
        r, item = r[has], avail[j[has]]
        if not len(r):
            return picked
        d2 = ((pos[has] - self.position[item]) ** 2).sum(axis=1)
        order = np.lexsort((r, d2, item))  # by item, then distance, then robot
        first = np.ones(len(order), dtype=bool)
        first[1:] = item[order][1:] != item[order][:-1]
        r, item = r[order][first], item[order][first]
        self.holder[item] = r
        self.carried[r] = item
        picked[r] = True
        return picked

    def drop(self, position: np.ndarray, robots, in_nest: np.ndarray, where: str = "anywhere") -> np.ndarray:
        """Robots ``robots`` that carry an item drop it (``where="nest"``: only those in the
        nest, ``in_nest`` ``(N,)``): in the nest it is delivered, elsewhere it lies where the
        robot stands. Returns the ``(N,)`` bool mask of robots that dropped one."""
        if where not in ("anywhere", "nest"):
            raise ValueError(f"drop where={where!r}: 'anywhere' or 'nest'")
        dropped = np.zeros(len(self.carried), dtype=bool)
        r = self._robots(robots)
        r = r[self.carried[r] >= 0]
        in_nest = np.asarray(in_nest, dtype=bool)
        if where == "nest":
            r = r[in_nest[r]]
        if not len(r):
            return dropped
        item = self.carried[r].astype(np.int64)
        home = in_nest[r]
        self.carried[r] = -1
        dropped[r] = True
        lying = item[~home]
        self.position[lying] = np.asarray(position, dtype=np.float64)[r[~home]]
        self.holder[lying] = FLOOR
        delivered = item[home]
        if len(delivered):
            np.add.at(self.delivered, self.kind[delivered], 1)
            np.add.at(self.delivered_by, r[home], 1)
            gone = np.array([self.kinds[k].on_delivery == "gone" for k in self.kind[delivered]])
            self.holder[delivered[gone]] = GONE
            again = delivered[~gone]
            if len(again):
                self._place_again(again)
                self.holder[again] = FLOOR
        return dropped

    def auto_step(self, position: np.ndarray, alive: np.ndarray, in_nest: np.ndarray) -> None:
        """ARGoS's foraging loop functions for the automatic kinds (see the module docstring)."""
        carrying_auto = self.carried >= 0
        carrying_auto[carrying_auto] = self.auto_kind[self.kind[self.carried[carrying_auto]]]
        self.drop(position, alive & carrying_auto & in_nest, in_nest, where="nest")
        self.pick_up(position, alive & (self.carried < 0) & ~in_nest, kinds=self.auto_kind)

    # -- what can be read -------------------------------------------------------------------
    def carried_kind(self) -> np.ndarray:
        """``(N,)`` int16: the kind of each robot's item, -1 when it carries none."""
        out = np.full(len(self.carried), -1, dtype=np.int16)
        has = self.carried >= 0
        out[has] = self.kind[self.carried[has]]
        return out

    def positions(self, robot_position: np.ndarray) -> np.ndarray:
        """``(M, 2)``: every item's position, a carried one's at its carrier's centre."""
        out = self.position.copy()
        held = self.holder >= 0
        out[held] = np.asarray(robot_position, dtype=np.float64)[self.holder[held]]
        return out

    def on_floor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(centres (A, 2), radii (A,), grey (A,))`` of the items on the floor (copies)."""
        a = self.holder == FLOOR
        return self.position[a].copy(), self.radius[a].copy(), self.grey[self.kind[a]]

    def counts(self) -> dict[str, dict[str, int]]:
        """Per kind: ``delivered`` so far, ``available`` (on the floor) and ``carried`` now."""
        out = {}
        for ki, name in enumerate(self.names):
            mine = self.kind == ki
            out[name] = {"delivered": int(self.delivered[ki]),
                         "available": int(np.count_nonzero(mine & (self.holder == FLOOR))),
                         "carried": int(np.count_nonzero(mine & (self.holder >= 0)))}
        return out


__all__ = ["FLOOR", "GONE", "Items", "containing"]
