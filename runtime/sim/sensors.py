"""The foot-bot's sensors, after ARGoS's models, computed for every robot at once.

Angles are radians in the robot's frame: 0 straight ahead, counter-clockwise (left) positive,
in (-pi, pi]. Distances are metres (ARGoS reports the camera's and range-and-bearing's in cm).

Proximity (ARGoS ``footbot_proximity``, ``footbot_proximity_default_sensor.cpp``)
    24 rays at angles ``pi/24 + k * pi/12`` (``k = 0..23``), from the body's edge (radius
    0.085036758 m) out to 0.1 m beyond it; they hit walls, obstacles and other robots. With
    ``d`` the distance from the body's edge to the nearest hit, ARGoS's foot-bot calibration
    gives the reading::

        R(d) = 1                              if d < 0.009889556
        R(d) = 0.0100527 / (d + 0.000163144)  otherwise, and 0 when the ray hits nothing

    clamped to [0, 1] (about 0.1 at the 10 cm limit, 1 at contact). An edge or robot that
    overlaps the body (a contact inside the collision slop) reads 1.

Light (ARGoS ``footbot_light`` ``rot_z_only``), two switchable models (``light_model``)
    Each light of the arena (``arena.lights``: position and intensity ``I``; not occluded, as it
    hangs above the arena) gives a raw value ``v`` from the distance ``x`` between the robot's
    centre and the light:

    * ``"argos"`` (what ARGoS's code computes): ``v = exp(-2 x / I)`` for ``x / I <= 2.5``,
      else 0;
    * ``"paper"`` (ARGoS's documentation and the paper's Eq. 1): ``v = (I / x)^2``.

    As in ARGoS's code, ``v`` is spread over the sensors (at the proximity rays' angles) within
    90 degrees of the light's bearing ``b``, scaled linearly by the angular distance: sensor ``k``
    reads ``v * max(0, 1 - 2 |b - a_k| / pi)`` (13 of the 24 sensors see a light). As in
    ARGoS, every light's contribution is added up and the sum clamped to [0, 1]; an arena
    without lights reads 0 everywhere.

Omnidirectional camera (ARGoS ``colored_blob_omnidirectional_camera``)
    One blob per other robot whose LED is not black (``palette.OFF``), at the robot's centre,
    plus two landmarks, where the arena has them: the goal marker at ``arena.goal``
    (``palette.GOAL``) and the nest beacon (``palette.NEST``) at the nest's centroid (where the
    arena's light hangs by default), each within ``camera_range`` of the robot's centre. Obstacles occlude blobs; robots do not (the
    camera looks down on the LED rings from above the robots). ARGoS sees each of a robot's
    LEDs; a controller here sees one blob per robot.

Range and bearing (ARGoS ``range_and_bearing`` medium)
    Every alive robot's payload (``rab_bytes`` bytes) reaches every other alive robot within
    ``rab_range`` with line of sight (obstacles block it, robots do not), unless dropped with
    probability ``rab_drop``; ``rab_noise`` adds gaussian noise of that standard deviation (m)
    to the range only (ARGoS also perturbs the direction). Draws come from
    :mod:`runtime.sim.rng`, keyed by (seed, tick, sender, receiver).

Ground: ``on_nest`` from ``arena.nest_contains`` (the robot's centre in the nest); ``ground``,
the four motor-ground readings of :mod:`runtime.sim.floor`, computed when first read.
Positioning: exact pose.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from time import perf_counter
from typing import TYPE_CHECKING

import numpy as np

from fsmlang import palette
from runtime.sim import kernels, rng
from runtime.sim.kernels import N_RAYS, RAY_OFFSET, RAY_SPACING, EdgeGrid

if TYPE_CHECKING:
    from runtime.sim.config import WorldConfig

FOOTBOT_RADIUS = 0.085036758
SENSOR_ANGLES = RAY_OFFSET + RAY_SPACING * np.arange(N_RAYS)
"""Angles (robot frame) of the 24 proximity rays and of the 24 light sensors."""

_PROX_SATURATION = 0.009889556
_PROX_A = 0.0100527
_PROX_B = 0.000163144
_ARGOS_LIGHT_LIMIT = 2.5


def proximity_reading(distance: np.ndarray) -> np.ndarray:
    """ARGoS foot-bot proximity reading for distances from the body's edge (``inf``: no hit)."""
    d = np.asarray(distance, dtype=np.float64)
    with np.errstate(divide="ignore"):
        r = np.where(d < _PROX_SATURATION, 1.0, _PROX_A / (d + _PROX_B))
    r[~np.isfinite(d)] = 0.0
    return np.clip(r, 0.0, 1.0)


def proximity_distance(reading: np.ndarray) -> np.ndarray:
    """Inverse of :func:`proximity_reading`: distance from the body's edge (0 for a saturated
    reading, ``inf`` for 0)."""
    r = np.asarray(reading, dtype=np.float64)
    with np.errstate(divide="ignore"):
        d = np.where(r >= 1.0, 0.0, _PROX_A / r - _PROX_B)
    d[r <= 0.0] = np.inf
    return np.maximum(d, 0.0)


def light_readings(position: np.ndarray, heading: np.ndarray, light_position, intensity: float,
                   model: str = "argos") -> np.ndarray:
    """The 24 light readings ``(N, 24)`` for one light (see the module docstring)."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    return np.clip(_light_contribution(pos, heading, light_position, intensity, model), 0.0, 1.0)


def _light_contribution(pos, heading, light_position, intensity: float, model: str) -> np.ndarray:
    to_light = np.asarray(light_position, dtype=np.float64) - pos
    x = np.hypot(to_light[:, 0], to_light[:, 1])
    if model == "argos":
        scaled = x / intensity
        value = np.where(scaled > _ARGOS_LIGHT_LIMIT, 0.0, np.exp(-2.0 * scaled))
    elif model == "paper":
        with np.errstate(divide="ignore"):
            value = np.minimum((intensity / x) ** 2, 1e300)
    else:
        raise ValueError(f"unknown light model {model!r} (use 'argos' or 'paper')")
    bearing = np.arctan2(to_light[:, 1], to_light[:, 0]) - np.asarray(heading, dtype=np.float64)
    delta = np.abs(wrap(bearing[:, None] - SENSOR_ANGLES[None, :]))
    return value[:, None] * np.maximum(0.0, 1.0 - 2.0 * delta / np.pi)


def wrap(angle):
    """Angles wrapped to (-pi, pi]."""
    a = np.asarray(angle, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


# --------------------------------------------------------------------------- percepts


@dataclass
class Percepts:
    """What every robot senses in one tick (arrays over robots; blobs and messages as CSR by
    receiver: receiver ``i``'s entries are ``blob_start[i]:blob_start[i+1]``, nearest first)."""

    position: np.ndarray  # (N, 2) m, world frame
    heading: np.ndarray  # (N,) rad, world frame
    proximity: np.ndarray  # (N, 24) in [0, 1]
    light: np.ndarray  # (N, 24) in [0, 1]
    on_nest: np.ndarray  # (N,) bool
    blob_start: np.ndarray  # (N+1,) int64
    blob_colour: np.ndarray  # (B,) int16, palette.TARGET_INDEX values
    blob_distance: np.ndarray  # (B,) m
    blob_angle: np.ndarray  # (B,) rad, robot frame
    msg_start: np.ndarray  # (N+1,) int64
    msg_receiver: np.ndarray  # (M,) int32
    msg_sender: np.ndarray  # (M,) int32
    msg_range: np.ndarray  # (M,) m
    # msg_data, (M, nbytes) uint8: given, or gathered from the senders' payloads (N, nbytes)
    # on first use (a controller reads a few bytes of each message, see msg_byte)
    payloads: np.ndarray | None = field(default=None, repr=False)
    _msg_data: np.ndarray | None = field(default=None, repr=False)
    # msg_bearing, (M,) rad in the receiver's frame: given, or made by this on first use;
    # bearings_at(rows) makes those of some rows only (see bearing_at)
    bearings: Callable[[], np.ndarray] | None = field(default=None, repr=False)
    bearings_at: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    _msg_bearing: np.ndarray | None = field(default=None, repr=False)
    # carried_kind, (N,) int16: the kind of item each robot carries (-1 none) when sensed; None
    # in an arena without items
    carried_kind: np.ndarray | None = field(default=None, repr=False)
    # ground, (N, 4) grey levels: given, or made by this on first use (None: a white floor)
    grounds: Callable[[], np.ndarray] | None = field(default=None, repr=False)
    _ground: np.ndarray | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.position)

    @property
    def msg_bearing(self) -> np.ndarray:
        """(M,) rad: each message's sender in the receiver's frame."""
        if self._msg_bearing is None:
            self._msg_bearing = self.bearings()
        return self._msg_bearing

    def bearing_at(self, rows: np.ndarray) -> np.ndarray:
        """The bearings of the messages ``rows`` (indices): ``msg_bearing[rows]``, without
        making every message's bearing when only a few are read."""
        if self._msg_bearing is None and self.bearings_at is not None:
            return self.bearings_at(np.asarray(rows, dtype=np.int64))
        return self.msg_bearing[rows]

    @property
    def ground(self) -> np.ndarray:
        """(N, 4) grey levels under the four motor-ground sensors (see runtime.sim.floor)."""
        if self._ground is None:
            self._ground = self.grounds() if self.grounds is not None else np.ones((self.n, 4))
        return self._ground

    @property
    def carrying(self) -> np.ndarray:
        """(N,) bool: which robots carried an item when sensed."""
        if self.carried_kind is None:
            return np.zeros(self.n, dtype=bool)
        return self.carried_kind >= 0

    @property
    def msg_data(self) -> np.ndarray:
        """(M, nbytes) uint8: each message's bytes."""
        if self._msg_data is None:
            self._msg_data = self.payloads[self.sender_index]
        return self._msg_data

    def msg_byte(self, offset: int) -> np.ndarray:
        """(M,) uint8: byte ``offset`` of each message."""
        if self._msg_data is None:
            return self.payloads[self.sender_index, offset]
        return self._msg_data[:, offset]

    @cached_property
    def sender_index(self) -> np.ndarray:
        """(M,) intp: ``msg_sender`` as numpy indexes with (it casts int32 ones at every use)."""
        return self.msg_sender.astype(np.intp)

    @cached_property
    def receiver_index(self) -> np.ndarray:
        """(M,) intp: ``msg_receiver`` as numpy indexes with (a gather by int32 indexes casts
        them first, and costs several times as much)."""
        return self.msg_receiver.astype(np.intp)

    @cached_property
    def blob_receiver(self) -> np.ndarray:
        """(B,) intp: the receiver of each blob (an index, see receiver_index)."""
        return np.repeat(np.arange(self.n, dtype=np.intp), np.diff(self.blob_start))

    @classmethod
    def build(cls, n: int, *, position=None, heading=None, proximity=None, light=None,
              on_nest=None, blobs=(), messages=(), nbytes: int = 10, ground=None,
              carried_kind=None) -> Percepts:
        """Percepts from plain lists, for tests and tools: ``blobs`` of ``(receiver, colour,
        distance, angle)``, ``messages`` of ``(receiver, sender, range, bearing, data)`` (data:
        up to ``nbytes`` ints), ``ground`` (N, 4), ``carried_kind`` (N,) (-1 none). Missing
        arrays are zeros (no proximity, no light, off nest), a white floor, nothing carried."""
        pos = np.zeros((n, 2)) if position is None else np.asarray(position, np.float64).reshape(n, 2)
        hd = np.zeros(n) if heading is None else np.broadcast_to(np.asarray(heading, np.float64), (n,)).copy()
        prox = np.zeros((n, N_RAYS)) if proximity is None else np.asarray(proximity, np.float64)
        lt = np.zeros((n, N_RAYS)) if light is None else np.asarray(light, np.float64)
        nest = np.zeros(n, bool) if on_nest is None else np.broadcast_to(np.asarray(on_nest, bool), (n,)).copy()

        b = sorted(blobs, key=lambda e: (e[0], e[2]))
        b_recv = np.array([e[0] for e in b], dtype=np.int64)
        blob_start = np.searchsorted(b_recv, np.arange(n + 1)).astype(np.int64)

        m = sorted(messages, key=lambda e: (e[0], e[2]))
        m_recv = np.array([e[0] for e in m], dtype=np.int64)
        data = np.zeros((len(m), nbytes), dtype=np.uint8)
        for k, e in enumerate(m):
            row = list(e[4]) if len(e) > 4 else []
            data[k, :len(row)] = row
        return cls(
            position=pos, heading=hd, proximity=prox, light=lt, on_nest=nest,
            blob_start=blob_start,
            blob_colour=np.array([e[1] for e in b], dtype=np.int16),
            blob_distance=np.array([e[2] for e in b], dtype=np.float64),
            blob_angle=np.array([e[3] for e in b], dtype=np.float64),
            msg_start=np.searchsorted(m_recv, np.arange(n + 1)).astype(np.int64),
            msg_receiver=m_recv.astype(np.int32),
            msg_sender=np.array([e[1] for e in m], dtype=np.int32),
            msg_range=np.array([e[2] for e in m], dtype=np.float64),
            _msg_data=data, _msg_bearing=np.array([e[3] for e in m], dtype=np.float64),
            carried_kind=None if carried_kind is None else np.asarray(carried_kind, np.int16).reshape(n),
            _ground=None if ground is None else np.asarray(ground, np.float64).reshape(n, 4),
        )


# --------------------------------------------------------------------------- sensing

_GRIDS: dict[tuple, EdgeGrid] = {}


def edge_grid(arena, cell: float = 0.5) -> EdgeGrid:
    """The arena's edges (obstacles, then the 4 outer walls) in a uniform grid; cached per
    arena geometry."""
    edges = np.ascontiguousarray(arena.edges(), dtype=np.float64)
    n_obstacle = len(arena.obstacle_edges())
    key = (hashlib.sha1(edges.tobytes()).hexdigest(), n_obstacle, float(arena.width),
           float(arena.height), float(cell))
    grid = _GRIDS.get(key)
    if grid is None:
        wall = np.zeros(len(edges), dtype=bool)
        wall[n_obstacle:] = True
        grid = EdgeGrid(edges, wall, (0.0, 0.0, float(arena.width), float(arena.height)), cell)
        if len(_GRIDS) > 64:
            _GRIDS.clear()
        _GRIDS[key] = grid
    return grid


def occludes(arena, config) -> bool:
    """Whether obstacles can hide robots and landmarks from each other here: line of sight on,
    and the arena has obstacles (its outer walls hide nothing inside it). Sensing tests line of
    sight only then; :func:`kernels_unused` leaves its kernels out otherwise."""
    return bool(config.line_of_sight and len(arena.obstacle_edges()))


def kernels_unused(arena, config) -> tuple[str, ...]:
    """The kernels sensing never calls in this arena with this configuration: line of sight's,
    where nothing :func:`occludes`. A fresh machine's first run does not wait for them to
    compile (runtime.sim.kernels.prebuild)."""
    return () if occludes(arena, config) else ("occlude_pairs", "segments_clear")


def nest_beacon(arena) -> tuple[float, float] | None:
    """Where the camera sees the nest: the nest polygon's centroid (None: no nest)."""
    if getattr(arena, "nest", None) is None:
        return None
    c = getattr(arena, "nest_centroid", None)
    if c is not None:
        return (float(c[0]), float(c[1]))
    v = np.asarray(arena.nest, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    a = cross.sum() / 2.0
    return (float(((x + xs) * cross).sum() / (6 * a)), float(((y + ys) * cross).sum() / (6 * a)))


class Sensing:
    """All sensors of a swarm in one arena; :meth:`sense` fills a :class:`Percepts`."""

    # Pick the camera's blobs out of the messages where they hold them (the same blobs as
    # pairing robots for the camera separately, faster; a test compares the two).
    blobs_from_messages = True

    def __init__(self, arena, config: WorldConfig, seed: int):
        self.arena = arena
        self.config = config
        self.seed = int(seed)
        self.grid = edge_grid(arena, config.edge_cell)
        self.occludes = occludes(arena, config)
        marks = [(xy, colour) for xy, colour in ((arena.goal, palette.GOAL),
                                                  (nest_beacon(arena), palette.NEST))
                 if xy is not None]
        self.landmarks = np.array([xy for xy, _ in marks], dtype=np.float64).reshape(-1, 2)
        self.landmark_colours = np.array([c for _, c in marks], dtype=np.int16)
        lights = getattr(arena, "lights", None)
        if lights is None:  # an arena-like object with the one light's fields only
            lights = () if arena.light_position is None else \
                ((arena.light_position, arena.light_intensity),)
        self.lights = np.array([(x, y, i) for (x, y), i in lights], dtype=np.float64).reshape(-1, 3)
        self._rab_buffers, self._camera_buffers = kernels.CsrBuffers(), kernels.CsrBuffers()

    def sense(self, position, heading, alive, leds, payload, tick: int,
              timings: dict[str, float] | None = None) -> Percepts:
        cfg = self.config
        timings = {} if timings is None else timings
        pos = np.ascontiguousarray(position, dtype=np.float64)
        hd = np.ascontiguousarray(heading, dtype=np.float64)
        n = len(pos)
        alive = np.asarray(alive, dtype=bool)
        leds = np.asarray(leds).astype(np.int16, copy=True)
        leds[~alive] = palette.OFF
        payload = np.ascontiguousarray(payload, dtype=np.uint8).reshape(n, cfg.rab_bytes)
        reach = FOOTBOT_RADIUS + cfg.proximity_range
        touch = FOOTBOT_RADIUS + reach

        # -- neighbour pairs from a cell list ----------------------------------------------
        t0 = perf_counter()
        r_pair = max(cfg.rab_range, cfg.camera_range, touch)
        pairs = kernels.neighbour_pairs(pos, float(r_pair))
        lit = leds != palette.OFF
        # Without drops or range noise, the camera sees a subset of the messages (its range is
        # the shorter): its blobs are then picked from them (see camera_from_messages), and the
        # pairs need no camera bits.
        blobs_from_messages = (self.blobs_from_messages and cfg.rab_drop == 0.0
                               and cfg.rab_noise == 0.0 and cfg.camera_range <= cfg.rab_range)
        d, ang, flags = kernels.classify_pairs(
            pos, pairs, alive, lit, float(cfg.rab_range),
            -1.0 if blobs_from_messages else float(cfg.camera_range), touch)
        to_lm = self.landmarks[None, :, :] - pos[:, None, :]  # (N, 2 landmarks, 2)
        lm_d = np.hypot(to_lm[..., 0], to_lm[..., 1])
        lm_seen = alive[:, None] & (lm_d <= cfg.camera_range)
        t1 = perf_counter()
        timings["pairs"] = timings.get("pairs", 0.0) + t1 - t0

        # -- line of sight through the obstacle-edge grid ---------------------------------
        if self.occludes:
            kernels.occlude_pairs(pos, pairs, d, flags, *self.grid.args)
            for g in range(len(self.landmarks)):
                idx = np.flatnonzero(lm_seen[:, g])
                if len(idx):
                    ends = np.repeat(self.landmarks[g:g + 1], len(idx), axis=0)
                    ok = kernels.segments_clear(np.ascontiguousarray(pos[idx]), ends,
                                                *self.grid.args)
                    lm_seen[idx[~ok], g] = False
        t2 = perf_counter()
        timings["line_of_sight"] = timings.get("line_of_sight", 0.0) + t2 - t1

        # -- range and bearing ------------------------------------------------------------
        none_i, none_f = np.zeros(0, np.int64), np.zeros(0)
        drop = np.zeros(0, dtype=bool)
        noise = none_f
        if cfg.rab_drop > 0.0 or cfg.rab_noise > 0.0:
            # draws keyed by the directed pair: entry 2k is i <- j, entry 2k+1 is j <- i
            ui, uj = pairs[:, 0].astype(np.uint64), pairs[:, 1].astype(np.uint64)
            keys = np.empty(2 * len(pairs), dtype=np.uint64)
            keys[0::2] = (uj << np.uint64(32)) | ui
            keys[1::2] = (ui << np.uint64(32)) | uj
            if cfg.rab_drop > 0.0:
                drop = rng.uniform01(self.seed, rng.STREAM_RAB_DROP, tick, keys) < cfg.rab_drop
            if cfg.rab_noise > 0.0:
                noise = rng.normal(self.seed, rng.STREAM_RAB_NOISE, tick, keys) * cfg.rab_noise
        rab_limit = float(cfg.rab_range) + (8.0 * cfg.rab_noise if cfg.rab_noise > 0 else 0.0)
        # no bearings here: most controllers read none (see Percepts.msg_bearing)
        buckets = kernels.buckets_for(2 * len(pairs), n)
        m_start, m_recv, m_send, m_range, _ = kernels.pair_csr(
            pairs, d, none_f, flags, kernels.RAB_BIT, kernels.RAB_BIT, drop, noise,
            none_i, none_i, none_f, none_f, n, hd, buckets, max(rab_limit, 1e-9),
            self._rab_buffers.get(n, buckets, len(pairs), 0, False))

        # -- camera blobs (robots, then the landmarks as senders n, n+1) --------------------
        lm_r, lm_g = np.nonzero(lm_seen)
        x_recv, x_send = lm_r.astype(np.int64), (n + lm_g).astype(np.int64)
        x_dist = np.ascontiguousarray(lm_d[lm_r, lm_g])
        x_ang = np.ascontiguousarray(np.arctan2(to_lm[lm_r, lm_g, 1], to_lm[lm_r, lm_g, 0]))
        if blobs_from_messages:
            b_start, b_src, b_dist, b_angle = kernels.camera_from_messages(
                m_start, m_send, m_range, lit, float(cfg.camera_range), pos, hd, x_recv, x_send,
                x_dist, x_ang)
        else:
            cam_share = min(1.0, (cfg.camera_range / r_pair) ** 2) if r_pair > 0 else 1.0
            buckets = kernels.buckets_for(int(2 * len(pairs) * cam_share), n)
            b_start, _, b_src, b_dist, b_angle = kernels.pair_csr(
                pairs, d, ang, flags, kernels.SEES_IJ, kernels.SEES_JI, np.zeros(0, dtype=bool),
                none_f, x_recv, x_send, x_dist, x_ang, n, hd, buckets,
                max(float(cfg.camera_range), 1e-9),
                self._camera_buffers.get(n, buckets, len(pairs), len(x_recv), True))
        b_colour = np.concatenate([leds, self.landmark_colours])[b_src]

        # -- proximity, light, ground -----------------------------------------------------
        ray = np.full((n, N_RAYS), np.inf)
        g = self.grid
        kernels.proximity_edges(pos, hd, FOOTBOT_RADIUS, cfg.proximity_range, g.x0, g.y0, g.cell,
                                g.nx, g.ny, g.cell_start, g.cell_edges, g.edges, ray)
        kernels.proximity_robots(pos, hd, pairs, flags, FOOTBOT_RADIUS, cfg.proximity_range, ray)
        proximity = kernels.proximity_readings(ray, _PROX_SATURATION, _PROX_A, _PROX_B)
        if cfg.light_model not in ("argos", "paper"):
            raise ValueError(f"unknown light model {cfg.light_model!r} (use 'argos' or 'paper')")
        light = kernels.light_kernel(pos, hd, self.lights, cfg.light_model == "paper", SENSOR_ANGLES)
        on_nest = np.asarray(self.arena.nest_contains(pos), dtype=bool)
        timings["sensing"] = timings.get("sensing", 0.0) + perf_counter() - t2

        percepts = Percepts(
            position=pos.copy(), heading=hd.copy(), proximity=proximity, light=light,
            on_nest=on_nest, blob_start=b_start, blob_colour=b_colour, blob_distance=b_dist,
            blob_angle=b_angle, msg_start=m_start, msg_receiver=m_recv, msg_sender=m_send,
            msg_range=m_range, payloads=payload.copy())
        percepts.bearings = lambda: kernels.message_bearings(percepts.position, percepts.heading,
                                                             m_start, m_send)
        percepts.bearings_at = lambda rows: kernels.message_bearings_at(
            percepts.position, percepts.heading, m_recv, m_send, rows)
        return percepts


__all__ = [
    "FOOTBOT_RADIUS", "SENSOR_ANGLES", "Percepts", "Sensing", "edge_grid", "light_readings",
    "nest_beacon", "proximity_distance", "proximity_reading", "wrap",
]
