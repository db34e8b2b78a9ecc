"""The simulated world: foot-bots on pymunk (Chipmunk 2D, as ARGoS's dynamics2d) plus sensors.

One :meth:`World.step` is one control tick (0.1 s), in ARGoS's order: actuators (wheel speeds
become body velocities), physics (``substeps`` Chipmunk steps), communication (the payloads
given to this step are what neighbours receive) and sensing. Robot state lives in numpy arrays;
poses and velocities cross into pymunk through ``pymunk.batch`` once per tick (a write buffer for
velocities, a separate read buffer for poses).

Actuation: a differential drive with wheel speeds ``l, r`` (m/s) moves at ``v = (l + r) / 2``
and turns at ``w = (r - l) / INTERWHEEL``. Chipmunk holds a body's velocity fixed during a step,
so each tick the body is given the *chord* of the arc the drive would trace in that tick:
speed ``v * sin(w T / 2) / (w T / 2)`` along ``heading + w T / 2``, and angular velocity ``w``.
An unobstructed robot thus lands exactly on the differential-drive arc at the end of every tick;
contacts change velocities only within the tick (the next tick's command overwrites them), which
is the role of ARGoS's wheel constraints. Space units are metres, ``collision_slop`` is 2 mm,
there is no gravity and no damping; outer walls are 1 m thick boxes and concave obstacles are
split into convex pieces, so a robot cannot tunnel.

Failure model (:meth:`World.fail`): the robot stops for good (its body becomes kinematic with
zero velocity: an immovable obstacle for the others), its LED goes dark and it neither sends nor
receives messages nor sees blobs. It keeps an item it carries.

Robots act on the world (an arena with ``[[items]]``, see :mod:`runtime.sim.items`):
:meth:`World.pick_up` and :meth:`World.drop` for a mask of robots, at once; the percepts of the
tick (``carried_kind``, ``ground``) were sensed before, so a controller sees the change the next
tick, as it sees its own commands act. Items of ``auto`` kinds are picked up and dropped by the
world itself after physics and before sensing (ARGoS's loop functions' PreStep). Per-robot
queries: :meth:`carrying`, :meth:`carried_kind`, :meth:`ground` (the four motor-ground readings,
:mod:`runtime.sim.floor`) and :meth:`on_nest`.
"""

from __future__ import annotations

import math
from time import perf_counter

import numpy as np
import pymunk
import pymunk.batch as pb

from fsmlang import palette
from fsmlang.errors import FsmlangError
from runtime.sim import rng
from runtime.sim.config import WorldConfig
from runtime.sim.floor import Floor, ground_readings
from runtime.sim.items import Items
from runtime.sim.sensors import FOOTBOT_RADIUS, Percepts, Sensing, wrap


class SimulationError(FsmlangError):
    """A run that cannot go on for what its input made of it (exit 1)."""

    exit_code = 1


INTERWHEEL = 0.14
FOOTBOT_MASS = 1.6  # kg (ARGoS's dynamics2d foot-bot)
WALL_THICKNESS = 1.0


_READ = pb.BodyFields.BODY_ID | pb.BodyFields.POSITION | pb.BodyFields.ANGLE
_WRITE = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY


def _convex_pieces(vertices) -> list[list[tuple[float, float]]]:
    """Convex pieces whose union is the polygon (Chipmunk polygons must be convex)."""
    import shapely
    from shapely.geometry import Polygon
    from shapely.geometry.polygon import orient

    poly = orient(Polygon(vertices), 1.0)
    ring = [tuple(map(float, p)) for p in poly.exterior.coords]
    if poly.convex_hull.area - poly.area <= 1e-12:
        return [ring[:-1]]
    try:
        pieces = pymunk.autogeometry.convex_decomposition(ring, 0.0)
        parts = [[(float(p.x), float(p.y)) for p in piece] for piece in pieces]
        if abs(sum(Polygon(p).area for p in parts) - poly.area) <= 1e-9 * max(1.0, poly.area):
            return parts
    except Exception:  # noqa: BLE001 - fall back to triangles below
        pass
    tris = shapely.constrained_delaunay_triangles(poly)
    return [list(t.exterior.coords)[:-1] for t in shapely.get_parts(tris)]


class World:
    """``n`` foot-bots in ``arena``; see the module docstring for the tick's order."""

    def __init__(self, arena, n_robots: int, *, seed: int, config: WorldConfig | None = None,
                 positions=None, headings=None):
        self.arena = arena
        self.n = n = int(n_robots)
        self.seed = int(seed)
        self.config = config = config or WorldConfig()
        self.tick = 0
        if positions is None:
            positions = arena.sample_start(n, FOOTBOT_RADIUS, np.random.default_rng(self.seed))
        if headings is None:
            u = rng.uniform01(self.seed, rng.STREAM_HEADING, 0, np.arange(n))
            headings = (2.0 * u - 1.0) * math.pi
        self.position = np.array(positions, dtype=np.float64).reshape(n, 2)
        self._angle = np.array(np.broadcast_to(headings, (n,)), dtype=np.float64)
        self.heading = wrap(self._angle)
        self.alive = np.ones(n, dtype=bool)
        self.leds = np.full(n, palette.OFF, dtype=np.int16)
        self.timings: dict[str, float] = {"physics": 0.0, "pairs": 0.0, "line_of_sight": 0.0,
                                          "sensing": 0.0}
        self._build_space()
        self.sensing = Sensing(arena, config, self.seed)
        self.items = Items(arena, n, self.seed) if getattr(arena, "items", ()) else None
        self._floor: Floor | None = None
        if self.items is not None:
            self.timings["items"] = 0.0

    # -- physics setup --------------------------------------------------------------------
    def _build_space(self):
        cfg, a = self.config, self.arena
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        space.collision_slop = cfg.collision_slop
        space.iterations = cfg.solver_iterations
        static = space.static_body
        w, h, t = float(a.width), float(a.height), WALL_THICKNESS
        shapes = [
            pymunk.Poly(static, [(-t, -t), (w + t, -t), (w + t, 0.0), (-t, 0.0)]),
            pymunk.Poly(static, [(-t, h), (w + t, h), (w + t, h + t), (-t, h + t)]),
            pymunk.Poly(static, [(-t, 0.0), (0.0, 0.0), (0.0, h), (-t, h)]),
            pymunk.Poly(static, [(w, 0.0), (w + t, 0.0), (w + t, h), (w, h)]),
        ]
        for obstacle in a.obstacles:
            for piece in _convex_pieces(obstacle):
                shapes.append(pymunk.Poly(static, piece))
        for s in shapes:
            s.friction = 0.0
            s.elasticity = 0.0
        space.add(*shapes)

        moment = pymunk.moment_for_circle(FOOTBOT_MASS, 0.0, FOOTBOT_RADIUS)
        self._bodies = []
        for i in range(self.n):
            b = pymunk.Body(FOOTBOT_MASS, moment)
            b.position = (float(self.position[i, 0]), float(self.position[i, 1]))
            b.angle = float(self._angle[i])
            c = pymunk.Circle(b, FOOTBOT_RADIUS)
            c.friction = 0.0
            c.elasticity = 0.0
            space.add(b, c)
            self._bodies.append(b)
        self.space = space
        self._read = pb.Buffer()
        self._write = pb.Buffer()
        self._map_records()

    def _map_records(self):
        """Which batch record (native body order, statics included) holds which robot."""
        self._read.clear()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, self._read)
        ids = np.frombuffer(self._read.int_buf(), dtype=np.uintp).copy()
        index = {b.id: i for i, b in enumerate(self._bodies)}
        rec_robot = np.array([index.get(int(x), -1) for x in ids], dtype=np.int64)
        self._rec_is_robot = rec_robot >= 0
        self._robot_rec = np.empty(self.n, dtype=np.int64)
        self._robot_rec[rec_robot[self._rec_is_robot]] = np.flatnonzero(self._rec_is_robot)
        self._identity = bool(np.array_equal(rec_robot[: self.n], np.arange(self.n)))
        lay_w = pb.get_body_layout(_WRITE)
        self._w_vel = lay_w[pb.BodyFields.VELOCITY][0]
        self._w_ang = lay_w[pb.BodyFields.ANGULAR_VELOCITY][0]
        self._wbuf = np.zeros((len(ids), lay_w.float_stride), dtype=np.float64)
        self._write.set_float_buf(self._wbuf)
        lay_r = pb.get_body_layout(_READ)
        self._r_pos = lay_r[pb.BodyFields.POSITION][0]
        self._r_ang = lay_r[pb.BodyFields.ANGLE][0]
        self._r_stride = lay_r.float_stride

    # -- the tick -------------------------------------------------------------------------
    def step(self, wheels, leds, payload) -> Percepts:
        """Advance one tick with these wheel speeds ``(N, 2)`` (left, right; m/s), LEDs ``(N,)``
        (palette indices) and payloads ``(N, rab_bytes)`` uint8; return what robots sense."""
        cfg = self.config
        t0 = perf_counter()
        wheels = np.asarray(wheels, dtype=np.float64).reshape(self.n, 2)
        v = 0.5 * (wheels[:, 0] + wheels[:, 1])
        w = (wheels[:, 1] - wheels[:, 0]) / INTERWHEEL
        v = np.where(self.alive, v, 0.0)
        w = np.where(self.alive, w, 0.0)
        half = 0.5 * w * cfg.tick
        chord = v * np.sinc(half / np.pi)  # sin(half) / half
        direction = self._angle + half
        vel = self._wbuf
        rows = slice(0, self.n) if self._identity else self._robot_rec
        vel[rows, self._w_vel] = chord * np.cos(direction)
        vel[rows, self._w_vel + 1] = chord * np.sin(direction)
        vel[rows, self._w_ang] = w
        pb.set_space_bodies(self.space, _WRITE, self._write)
        dt = cfg.tick / cfg.substeps
        for _ in range(cfg.substeps):
            self.space.step(dt)
        self._read.clear()
        pb.get_space_bodies(self.space, _READ, self._read)
        rec = np.frombuffer(self._read.float_buf(), dtype=np.float64).reshape(-1, self._r_stride)
        rec = rec[:self.n] if self._identity else rec[self._robot_rec]
        self.position = rec[:, self._r_pos:self._r_pos + 2].copy()
        self._angle = rec[:, self._r_ang].copy()
        self.heading = wrap(self._angle)
        self.tick += 1
        if not (np.isfinite(self.position).all() and np.isfinite(self._angle).all()):
            # only wheel speeds past any robot's reach do this; stop before a kernel indexes by it
            raise SimulationError(f"tick {self.tick}: a robot's pose is no longer finite (wheel speeds "
                                  f"of up to {np.abs(wheels).max():.3g} m/s); check the speeds the "
                                  "behaviour sets")
        self.timings["physics"] += perf_counter() - t0
        if self.items is not None and self.items.has_auto:  # ARGoS's PreStep
            t1 = perf_counter()
            self.items.auto_step(self.position, self.alive, self.on_nest())
            self.timings["items"] += perf_counter() - t1
        return self.sense(leds, payload)

    def sense(self, leds, payload) -> Percepts:
        """Sense at the current poses without moving (the percepts of tick 0)."""
        leds = np.asarray(leds).astype(np.int16).reshape(self.n)
        leds = np.where(self.alive, leds, palette.OFF).astype(np.int16)
        self.leds = leds
        percepts = self.sensing.sense(self.position, self.heading, self.alive, leds, payload,
                                      self.tick, self.timings)
        # the ground as it is now: items picked up or dropped later this tick do not change it
        on_floor = self.items.on_floor() if self.items is not None else None
        if on_floor is not None:
            percepts.carried_kind = self.items.carried_kind()
        percepts.grounds = lambda: ground_readings(self.floor, percepts.position, percepts.heading,
                                                   on_floor)
        return percepts

    # -- acting on the world and reading it ------------------------------------------------
    @property
    def floor(self) -> Floor:
        """The arena's floor (made on first use)."""
        if self._floor is None:
            self._floor = Floor(self.arena)
        return self._floor

    def pick_up(self, robots, kind: str | None = None) -> np.ndarray:
        """The given robots (a bool mask ``(N,)`` or indices) that are alive and carry nothing
        pick up the item under their centre, the nearest if several (see runtime.sim.items);
        ``kind``: only items of that kind. Returns the ``(N,)`` mask of those that took one."""
        if self.items is None:
            return np.zeros(self.n, dtype=bool)
        kinds = None
        if kind is not None:
            if kind not in self.items.names:
                raise KeyError(f"arena {self.arena.name} has no items named {kind!r}")
            kinds = np.array([name == kind for name in self.items.names])
        return self.items.pick_up(self.position, self._alive_of(robots), kinds)

    def drop(self, robots, where: str = "anywhere") -> np.ndarray:
        """The given robots that are alive and carry an item drop it: in the nest it is
        delivered (and respawns or is gone, per its kind), elsewhere it lies where the robot
        stands; ``where="nest"`` drops only the robots in the nest. Returns the ``(N,)`` mask
        of those that dropped one."""
        if self.items is None:
            return np.zeros(self.n, dtype=bool)
        return self.items.drop(self.position, self._alive_of(robots), self.on_nest(), where)

    def _alive_of(self, robots) -> np.ndarray:
        a = np.asarray(robots)
        mask = np.zeros(self.n, dtype=bool)
        if a.dtype == bool:
            mask[:] = a.reshape(self.n)
        else:
            mask[a.astype(np.int64)] = True
        return mask & self.alive

    def carrying(self) -> np.ndarray:
        """``(N,)`` bool: which robots carry an item now."""
        if self.items is None:
            return np.zeros(self.n, dtype=bool)
        return self.items.carried >= 0

    def carried_kind(self) -> np.ndarray:
        """``(N,)`` int16: the kind (index into ``arena.items``) of each robot's item, -1 none."""
        if self.items is None:
            return np.full(self.n, -1, dtype=np.int16)
        return self.items.carried_kind()

    def ground(self) -> np.ndarray:
        """``(N, 4)``: the four motor-ground readings at the current poses (runtime.sim.floor)."""
        items = self.items.on_floor() if self.items is not None else None
        return ground_readings(self.floor, self.position, self.heading, items)

    def on_nest(self) -> np.ndarray:
        """``(N,)`` bool: which robots have their centre in the nest."""
        return np.asarray(self.arena.nest_contains(self.position), dtype=bool)

    def fail(self, robots) -> None:
        """Robot failure: the given robots stop for good and go dark (see the module doc)."""
        idx = np.atleast_1d(np.asarray(robots, dtype=np.int64))
        for i in idx:
            i = int(i)
            if not self.alive[i]:
                continue
            b = self._bodies[i]
            b.velocity = (0.0, 0.0)
            b.angular_velocity = 0.0
            b.body_type = pymunk.Body.KINEMATIC
            self.alive[i] = False
        self.leds[idx] = palette.OFF
        self._map_records()
