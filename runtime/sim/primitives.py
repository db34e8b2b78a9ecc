"""The runtime side of ``fsmlang.catalogue``: every sensor query and motion primitive, over all
robots at once.

``IMPLEMENTATIONS[name](ctx, **args)`` returns an ``(N,)`` array for a query (bool for ``bool``
results, float64 otherwise) or ``(N, 2)`` robot-frame vectors (x ahead, y left) for a motion;
``move`` sums weighted motions and :func:`runtime.sim.steering.wheel_speeds` turns the sum into wheel
speeds (a plain motion's length is the fraction of the maximum speed; a velocity's, a motion
times a speed, is the speed in m/s; both capped at the maximum).

Argument conventions (what the interpreter passes):

* quantities and numbers: float scalars or ``(N,)`` arrays, SI units;
* ``target``: a Python ``int`` bit mask over palette indices (bit ``i`` is
  ``palette.TARGET_INDEX`` value ``i``; colours and the goal / nest landmarks);
* ``where`` (a ``pred``): a bool array ``(M,)`` over ``ctx.percepts``' received messages, or
  one bool for all of them (a constant predicate);
* ``of`` (a ``per_message`` value): a float array ``(M,)``, its value in each received message
  (a field's decoded value, ``range``, ...), or one float for all of them;
* an optional argument left out is simply not passed (``within`` then means the sensor's range);
* ``sender.range`` and ``sender.bearing`` (kind ``sender``) give ``(M,)`` arrays over the received messages
  (the interpreter reads them per message row inside predicates).
* ``chance`` / ``uniform`` / ``wander`` also take ``stream``, the call site's key (31 bits, see
  ``fsmlang.builder.Builder._site``), so two call sites draw independently (see :mod:`runtime.sim.rng`).

Motion semantics: unit vectors unless the doc says otherwise; zero when the target is not seen.
``keep`` and ``align`` stop (zero) within ``ctx.arrival`` (5 mm) of their goal, which keeps a
robot that has arrived from dithering.

Diffusion is ARGoS's ``footbot_diffusion`` example as a vector: with the proximity readings'
mean vector ``acc = (1/24) sum_k R_k (cos a_k, sin a_k)``, go straight ``(1, 0)`` when
``angle(acc)`` lies within the go-straight range (Table I: +-5 deg) and ``|acc| < delta``
(Table I: 0.1); otherwise head away from the obstacles, ``-acc / |acc|`` (ARGoS turns on the spot
toward the side away from them).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fsmlang.catalogue import PRIMITIVES
from runtime.sim import kernels, rng
from runtime.sim.kernels.segments import seg_sum, seg_sum_vectors
from runtime.sim.sensors import SENSOR_ANGLES, Percepts, proximity_distance
from runtime.sim.world import WorldConfig

GO_STRAIGHT_ANGLE = math.radians(5.0)  # Table I: go straight angle range -5 .. +5 deg
DIFFUSION_DELTA = 0.1  # Table I
ARRIVAL = 0.005  # m

_COS = np.cos(SENSOR_ANGLES)
_SIN = np.sin(SENSOR_ANGLES)


@dataclass
class Context:
    """Everything a primitive may read for one tick. The interpreter owns it: it sets
    ``percepts``, ``tick``, ``time_in_state`` and ``ticks_in_state`` each tick; ``state`` keeps
    per-robot primitive state between ticks (e.g. each ``wander`` call site's direction).
    ``world`` is the :class:`~runtime.sim.world.World` the robots act on (``pick_up``,
    ``drop``; item kinds by name), set by ``runtime.sim.simulate``; None where there is none
    (percepts made by hand): the robots' actions then change nothing."""

    percepts: Percepts
    tick: int
    seed: int
    n: int
    config: WorldConfig = field(default_factory=WorldConfig)
    time_in_state: np.ndarray | None = None  # (N,) s
    ticks_in_state: np.ndarray | None = None  # (N,) int
    robots: np.ndarray | None = None  # (N,) robot ids, as sent in messages
    state: dict = field(default_factory=dict)
    go_straight_angle: float = GO_STRAIGHT_ANGLE
    diffusion_delta: float = DIFFUSION_DELTA
    arrival: float = ARRIVAL
    world: object | None = None

    def __post_init__(self):
        if self.robots is None:
            self.robots = np.arange(self.n, dtype=np.int64)
        if self.time_in_state is None:
            self.time_in_state = np.zeros(self.n)
        if self.ticks_in_state is None:
            self.ticks_in_state = np.zeros(self.n, dtype=np.int64)


IMPLEMENTATIONS: dict[str, Callable[..., np.ndarray]] = {}


def _impl(name: str):
    def register(fn):
        if name not in PRIMITIVES:
            raise KeyError(f"{name!r} is not in fsmlang.catalogue.PRIMITIVES")
        IMPLEMENTATIONS[name] = fn
        return fn

    return register


def _full(ctx: Context, x, dtype=np.float64) -> np.ndarray:
    """A fresh ``(N,)`` array of ``x`` (a scalar or an ``(N,)`` array)."""
    a = np.asarray(x, dtype=dtype)
    return a.copy() if a.shape == (ctx.n,) else np.full(ctx.n, a, dtype=dtype)


def _scalar(x) -> bool:
    """Whether ``x`` is one value for every robot (``np.ndim(x) == 0``, at less cost)."""
    return not isinstance(x, np.ndarray) or x.ndim == 0


def _per_robot(x, n: int, dtype=np.float64) -> np.ndarray:
    """``x`` as an ``(n,)`` array (a view where it is one already)."""
    a = np.asarray(x, dtype=dtype)
    return a if a.shape == (n,) else np.broadcast_to(a, (n,))


def _columns(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float64 from two ``(N,)`` columns (``np.stack``'s values, at a fraction of its
    cost on small arrays)."""
    out = np.empty((len(x), 2))
    out[:, 0] = x
    out[:, 1] = y
    return out


def _unit(angle: np.ndarray) -> np.ndarray:
    return _columns(np.cos(angle), np.sin(angle))


def _normalised(v: np.ndarray, min_length: float = 0.0) -> np.ndarray:
    """Unit vectors along ``v`` (N, 2); zero where ``|v|`` is at most ``min_length``."""
    return kernels.normalised(np.ascontiguousarray(v, dtype=np.float64), float(min_length))


def _per_percepts(ctx: Context, name: str, compute):
    """``compute(ctx)``, kept for this tick's percepts: what several primitives read."""
    kept = ctx.state.get(name)
    if kept is None or kept[0] is not ctx.percepts:
        kept = (ctx.percepts, compute(ctx))
        ctx.state[name] = kept
    return kept[1]


# --------------------------------------------------------------------------- time, id, chance


@_impl("time_in_state")
def time_in_state(ctx: Context) -> np.ndarray:
    return _full(ctx, ctx.time_in_state)


@_impl("ticks_in_state")
def ticks_in_state(ctx: Context) -> np.ndarray:
    return _full(ctx, ctx.ticks_in_state)


@_impl("time")
def time(ctx: Context) -> np.ndarray:
    return np.full(ctx.n, ctx.tick * ctx.config.tick)


@_impl("id")
def robot_id(ctx: Context) -> np.ndarray:
    return np.asarray(ctx.robots, dtype=np.float64)


@_impl("swarm_size")
def swarm_size(ctx: Context) -> np.ndarray:
    return np.full(ctx.n, float(ctx.n))


@_impl("chance")
def chance(ctx: Context, p, stream: int = 0) -> np.ndarray:
    return rng.uniform01(ctx.seed, stream, ctx.tick, ctx.robots) < np.asarray(p, dtype=np.float64)


@_impl("uniform")
def uniform(ctx: Context, low, high, stream: int = 0) -> np.ndarray:
    u = rng.uniform01(ctx.seed, stream, ctx.tick, ctx.robots)
    low = np.asarray(low, dtype=np.float64)
    return low + (np.asarray(high, dtype=np.float64) - low) * u


# --------------------------------------------------------------------------- arithmetic


@_impl("min")
def minimum(ctx: Context, a, b) -> np.ndarray:
    return _full(ctx, np.minimum(a, b))


@_impl("max")
def maximum(ctx: Context, a, b) -> np.ndarray:
    return _full(ctx, np.maximum(a, b))


@_impl("clamp")
def clamp(ctx: Context, x, low, high) -> np.ndarray:
    return _full(ctx, np.minimum(np.maximum(x, low), high))


@_impl("abs")
def absolute(ctx: Context, a) -> np.ndarray:
    return _full(ctx, np.abs(a))


def _quiet(fn, *args) -> np.ndarray:
    """``fn(*args)`` with IEEE results (NaN, infinities) and no warnings: sqrt(-1), log(0) ..."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return fn(*(np.asarray(a, dtype=np.float64) for a in args))


@_impl("sqrt")
def sqrt(ctx: Context, x) -> np.ndarray:
    return _full(ctx, _quiet(np.sqrt, x))


@_impl("pow")
def power(ctx: Context, x, n) -> np.ndarray:
    return _full(ctx, _quiet(np.power, x, n))


@_impl("exp")
def exp(ctx: Context, x) -> np.ndarray:
    return _full(ctx, _quiet(np.exp, x))


@_impl("log")
def log(ctx: Context, x) -> np.ndarray:
    return _full(ctx, _quiet(np.log, x))


@_impl("sin")
def sin(ctx: Context, a) -> np.ndarray:
    return _full(ctx, _quiet(np.sin, a))


@_impl("cos")
def cos(ctx: Context, a) -> np.ndarray:
    return _full(ctx, _quiet(np.cos, a))


@_impl("atan2")
def atan2(ctx: Context, y, x) -> np.ndarray:
    return _full(ctx, _quiet(np.arctan2, y, x))


@_impl("ceil")
def ceil(ctx: Context, x) -> np.ndarray:
    return _full(ctx, np.ceil(x))


@_impl("floor")
def floor(ctx: Context, x) -> np.ndarray:
    return _full(ctx, np.floor(x))


@_impl("round")
def round_(ctx: Context, x) -> np.ndarray:
    """Halves away from zero (numpy's own rounds them to even), as the checker folds it."""
    x = np.asarray(x, dtype=np.float64)
    return _full(ctx, np.copysign(np.floor(np.abs(x) + 0.5), x))


# --------------------------------------------------------------------------- ground, light, proximity


@_impl("on_nest")
def on_nest(ctx: Context) -> np.ndarray:
    return np.asarray(ctx.percepts.on_nest, dtype=bool).copy()


@_impl("ground")
def ground(ctx: Context, sensor) -> np.ndarray:
    """One motor-ground reading, ``sensor`` a constant 0 .. 3 (the checker's)."""
    return np.asarray(ctx.percepts.ground[:, int(sensor)], dtype=np.float64).copy()


@_impl("ground.min")
def ground_min(ctx: Context) -> np.ndarray:
    return ctx.percepts.ground.min(axis=1)


@_impl("ground.max")
def ground_max(ctx: Context) -> np.ndarray:
    return ctx.percepts.ground.max(axis=1)


@_impl("ground.mean")
def ground_mean(ctx: Context) -> np.ndarray:
    return ctx.percepts.ground.mean(axis=1)


def item_index(ctx: Context, kind: str) -> int:
    """The index of item kind ``kind`` in the world's arena (-2, matching nothing, where it has
    no such kind: a run checks the names first, ``Program.check_arena``)."""
    items = getattr(ctx.world, "items", None)
    names = list(items.names) if items is not None else []
    return names.index(kind) if kind in names else -2


@_impl("carrying")
def carrying(ctx: Context, kind=None) -> np.ndarray:
    """What the robot carries, as sensed at the start of the tick (``percepts.carried_kind``)."""
    carried = ctx.percepts.carried_kind
    if carried is None:
        return np.zeros(ctx.n, dtype=bool)
    if kind is None:
        return np.asarray(carried >= 0)
    return np.asarray(carried == item_index(ctx, kind))


@_impl("collision")
def collision(ctx: Context) -> np.ndarray:
    """Where ``diffuse`` turns away: not (the readings' mean vector within the go-straight range
    and shorter than the diffusion delta), ARGoS's ``b_collision``."""
    acc = _per_percepts(ctx, "proximity_sum", _proximity_sum) / ctx.percepts.proximity.shape[1]
    angle = np.arctan2(acc[:, 1], acc[:, 0])
    clear = (np.abs(angle) <= ctx.go_straight_angle) & (np.hypot(acc[:, 0], acc[:, 1]) < ctx.diffusion_delta)
    return ~clear


@_impl("light")
def light(ctx: Context) -> np.ndarray:
    return _per_percepts(ctx, "light_sum", _light_sum).copy()


def _light_sum(ctx: Context) -> np.ndarray:
    return ctx.percepts.light.sum(axis=1)


@_impl("position.x")
def position_x(ctx: Context) -> np.ndarray:
    return ctx.percepts.position[:, 0].copy()


@_impl("position.y")
def position_y(ctx: Context) -> np.ndarray:
    return ctx.percepts.position[:, 1].copy()


@_impl("position.heading")
def heading(ctx: Context) -> np.ndarray:
    return np.asarray(ctx.percepts.heading, dtype=np.float64).copy()


@_impl("obstacle_near")
def obstacle_near(ctx: Context, within=None) -> np.ndarray:
    readings = ctx.percepts.proximity
    if within is None:
        return (readings > 0.0).any(axis=1)
    d = proximity_distance(readings).min(axis=1)
    return d < np.asarray(within, dtype=np.float64)


# --------------------------------------------------------------------------- camera


def _blob_mask(ctx: Context, target, within=None) -> np.ndarray:
    """Blobs of ``target``: one bit mask for every robot, or (N,) masks (a target variable)."""
    p = ctx.percepts
    t = np.asarray(target, dtype=np.int64)
    if t.ndim:
        t = t[p.blob_receiver]
    mask = (_per_percepts(ctx, "blob_bit", _blob_bit) & t) != 0
    if within is not None:
        w = np.asarray(within, dtype=np.float64)
        if w.ndim:
            w = w[p.blob_receiver]
        mask &= p.blob_distance <= w
    return mask


def _blob_bit(ctx: Context) -> np.ndarray:
    """(B,) int64: each blob's colour as a target bit (``1 << colour``)."""
    return np.left_shift(1, ctx.percepts.blob_colour.astype(np.int64))


def _nearest_blob(ctx: Context, target: int) -> np.ndarray:
    return kernels.seg_first(ctx.percepts.blob_start, _blob_mask(ctx, target))


@_impl("camera.sees")
def camera_sees(ctx: Context, target, within=None) -> np.ndarray:
    if _scalar(target) and _scalar(within):  # one target and range for every robot
        p = ctx.percepts
        return kernels.seg_any_bits(p.blob_start, _per_percepts(ctx, "blob_bit", _blob_bit),
                                    int(target), p.blob_distance,
                                    np.inf if within is None else float(within))
    return kernels.seg_count(ctx.percepts.blob_start, _blob_mask(ctx, target, within)) > 0


@_impl("camera.count")
def camera_count(ctx: Context, target, within=None) -> np.ndarray:
    counts = kernels.seg_count(ctx.percepts.blob_start, _blob_mask(ctx, target, within))
    return counts.astype(np.float64)


@_impl("camera.distance")
def camera_distance(ctx: Context, target) -> np.ndarray:
    k = _nearest_blob(ctx, target)
    if not len(ctx.percepts.blob_distance):
        return np.full(ctx.n, np.inf)
    return np.where(k >= 0, ctx.percepts.blob_distance[np.maximum(k, 0)], np.inf)


@_impl("camera.bearing")
def camera_bearing(ctx: Context, target) -> np.ndarray:
    """Bearing of the nearest blob; 0 when none is seen (test ``camera.sees`` first)."""
    k = _nearest_blob(ctx, target)
    if not len(ctx.percepts.blob_angle):
        return np.zeros(ctx.n)
    return np.where(k >= 0, ctx.percepts.blob_angle[np.maximum(k, 0)], 0.0)


def _picked_points(ctx: Context, k: np.ndarray, distance: np.ndarray, angle_at):
    """(found (N,), robot-frame position (N, 2)): each robot's entry ``k`` (-1 for none) of the
    percepts' ``distance`` array and ``angle_at(entries)`` as a point; (0, 0) where there is none."""
    found = k >= 0
    xy = np.zeros((ctx.n, 2))
    if found.any():
        kk = k[found]
        xy[found] = distance[kk, None] * _unit(angle_at(kk))
    return found, xy


def _nearest_point(ctx: Context, target) -> tuple[np.ndarray, np.ndarray]:
    """(found (N,), robot-frame position (N, 2)) of each robot's nearest blob of ``target``."""
    p = ctx.percepts
    return _picked_points(ctx, _nearest_blob(ctx, target), p.blob_distance, p.blob_angle.__getitem__)


# --------------------------------------------------------------------------- messages


def _msg_mask(ctx: Context, where=None, within=None) -> np.ndarray:
    """(M,) bool: the messages picked by ``where`` (None: all; one bool: all or none) and sent
    from a range of at most ``within`` (one length, or one per receiving robot)."""
    p = ctx.percepts
    m = len(p.msg_receiver)
    if where is None:
        mask = np.ones(m, dtype=bool)
    else:
        mask = np.asarray(where, dtype=bool)
        mask = np.full(m, bool(mask)) if mask.ndim == 0 else mask.reshape(m)
    if within is not None:
        w = np.asarray(within, dtype=np.float64)
        if w.ndim:
            w = w[p.receiver_index]
        mask = mask & (p.msg_range <= w)
    return mask


def _msg_values(ctx: Context, of) -> np.ndarray:
    """(M,) float64: a per-message value (one value for all messages broadcast)."""
    m = len(ctx.percepts.msg_receiver)
    values = np.asarray(of, dtype=np.float64)
    return np.full(m, float(values)) if values.ndim == 0 else np.ascontiguousarray(values.reshape(m))


@_impl("sender.range")
def sender_range(ctx: Context) -> np.ndarray:
    return ctx.percepts.msg_range


@_impl("sender.bearing")
def sender_bearing(ctx: Context) -> np.ndarray:
    return ctx.percepts.msg_bearing


@_impl("received.any")
def received_any(ctx: Context, where=None, within=None) -> np.ndarray:
    return kernels.seg_count(ctx.percepts.msg_start, _msg_mask(ctx, where, within)) > 0


@_impl("received.count")
def received_count(ctx: Context, where=None, within=None) -> np.ndarray:
    return kernels.seg_count(ctx.percepts.msg_start, _msg_mask(ctx, where, within)).astype(np.float64)


def _or_default(ctx: Context, value: np.ndarray, mask: np.ndarray, default) -> np.ndarray:
    """``value`` where a robot's query picked a message, ``default`` (its own) where none."""
    if default is None:
        return value
    return np.where(kernels.seg_count(ctx.percepts.msg_start, mask) > 0, value, default)


@_impl("received.value")
def received_value(ctx: Context, of, where=None, within=None, default=None) -> np.ndarray:
    k = kernels.seg_first(ctx.percepts.msg_start, _msg_mask(ctx, where, within))
    values = _msg_values(ctx, of)
    if not len(values):
        return _full(ctx, 0.0 if default is None else default)
    return np.where(k >= 0, values[np.maximum(k, 0)], 0.0 if default is None else default)


@_impl("received.max")
def received_max(ctx: Context, of, where=None, within=None, default=None) -> np.ndarray:
    mask = _msg_mask(ctx, where, within)
    return _or_default(ctx, kernels.seg_max(ctx.percepts.msg_start, _msg_values(ctx, of), mask, 0.0), mask, default)


@_impl("received.min")
def received_min(ctx: Context, of, where=None, within=None, default=None) -> np.ndarray:
    mask = _msg_mask(ctx, where, within)
    return _or_default(ctx, -kernels.seg_max(ctx.percepts.msg_start, -_msg_values(ctx, of), mask, -0.0), mask, default)


@_impl("received.sum")
def received_sum(ctx: Context, of, where=None, within=None) -> np.ndarray:
    return seg_sum(ctx.percepts.msg_start, _msg_values(ctx, of), _msg_mask(ctx, where, within))


@_impl("received.mean")
def received_mean(ctx: Context, of, where=None, within=None, default=None) -> np.ndarray:
    p = ctx.percepts
    mask = _msg_mask(ctx, where, within)
    total = seg_sum(p.msg_start, _msg_values(ctx, of), mask)
    count = kernels.seg_count(p.msg_start, mask)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0 if default is None else default)


@_impl("received.distance")
def received_distance(ctx: Context, where=None, within=None) -> np.ndarray:
    p = ctx.percepts
    return kernels.seg_first_value(p.msg_start, _msg_mask(ctx, where, within), p.msg_range, np.inf)


# --------------------------------------------------------------------------- motions


def _ray_sum(readings: np.ndarray) -> np.ndarray:
    """(N, 2): the sum of 24 readings (proximity or light) as vectors along their rays."""
    return _columns(readings @ _COS, readings @ _SIN)


def _proximity_sum(ctx: Context) -> np.ndarray:
    return _ray_sum(ctx.percepts.proximity)


def _along(away: np.ndarray, side) -> np.ndarray:
    """``away`` (N, 2) turned 90 degrees to the left where ``side`` > 0, right where < 0."""
    s = np.sign(_per_robot(side, len(away)))
    return _columns(-s * away[:, 1], s * away[:, 0])


@_impl("diffuse")
def diffuse(ctx: Context) -> np.ndarray:
    acc = _per_percepts(ctx, "proximity_sum", _proximity_sum) / ctx.percepts.proximity.shape[1]
    angle = np.arctan2(acc[:, 1], acc[:, 0])
    return kernels.diffuse(acc, angle, float(ctx.go_straight_angle), float(ctx.diffusion_delta))


@_impl("slide")
def slide(ctx: Context, side) -> np.ndarray:
    acc = _per_percepts(ctx, "proximity_sum", _proximity_sum)
    return _along(-_normalised(acc, 1e-9), side)


def _light_vector(ctx: Context) -> np.ndarray:
    return _per_percepts(ctx, "light_vector", _toward_light)


def _toward_light(ctx: Context) -> np.ndarray:
    return _normalised(_ray_sum(ctx.percepts.light))


@_impl("toward_light")
def toward_light(ctx: Context) -> np.ndarray:
    return _light_vector(ctx).copy()


@_impl("away_from_light")
def away_from_light(ctx: Context) -> np.ndarray:
    return -_light_vector(ctx)


# Bug-style navigation (after Lumelsky and Stepanov's Bug algorithms), up or down the light's
# field or toward a point of the arena. Each robot keeps, per call site, whether it is following
# an obstacle's boundary and how far along the field it was when it met the obstacle (the
# light's sum; its distance to the point): it leaves the boundary only once it is better off than
# there, so it cannot circle in a potential-field trap. A robot that has lost the boundary
# (rounding a convex corner) turns toward its side for at most LOST_TICKS ticks. The side is the
# caller's (side > 0 left, < 0 right); side 0 takes the side the field leans toward along the
# obstacle where the robot meets it (the less-bad way, as a plain potential field would slide),
# kept until it leaves the boundary.
AROUND_MARGIN = 0.02  # leave the boundary 2 % up (or down) the field from where it was met
AROUND_BLOCKED = 0.5  # the field points into the obstacle: cos(angle) above this
AROUND_TURN = math.radians(60.0)  # heading toward the boundary's side when it is lost
LOST_TICKS = 30
NEIGHBOUR_RANGE = 0.35  # m: a robot this close (range-and-bearing) is not a boundary to follow
NEIGHBOUR_RAYS = 2  # rays on each side of a neighbour's bearing that see it (+-37.5 deg)


def _static_proximity(ctx: Context) -> np.ndarray:
    """The proximity readings without the rays that look at a robot nearby, as ranged by the
    range-and-bearing sensor (a robot is an obstacle to avoid, not a boundary to follow)."""
    p = ctx.percepts
    rows, d = kernels.near_messages(p.msg_range, p.msg_receiver, p.msg_sender, p.position,
                                    NEIGHBOUR_RANGE)
    if not len(rows):
        return p.proximity
    # The bearings of these few messages (the sensor's, from the poses; computing every
    # message's bearing would cost more than the rest of the tick's control).
    angle = np.arctan2(d[:, 1], d[:, 0])
    return kernels.static_proximity(p.proximity, rows, angle, p.heading, NEIGHBOUR_RAYS)


def _static_sums(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """The static proximity's ray sums (x, y), computed once a tick for the Bug navigation's
    call sites and ``light_lean``."""
    return _per_percepts(ctx, "static_sums", _ray_sums_of_static)


def _ray_sums_of_static(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    static = _static_proximity(ctx)
    return static @ _COS, static @ _SIN


# The heading toward the boundary's side when it is lost: x and y for side < 0, side > 0.
_TURN_X, _TURN_Y = (np.ascontiguousarray(c) for c in _unit(np.array([-AROUND_TURN, AROUND_TURN])).T)


def _around(ctx: Context, field: np.ndarray, progress: np.ndarray, sign: float, side, stream: int) -> np.ndarray:
    """The Bug rule (``kernels.around``) along ``field`` (N, 2, robot frame), with ``progress``
    (N,) how far along it each robot is, both taken with ``sign``."""
    key = ("around", stream)
    st = ctx.state.get(key)
    if st is None or len(st["following"]) != ctx.n:
        st = {"following": np.zeros(ctx.n, bool), "hit": np.zeros(ctx.n),
              "lost": np.zeros(ctx.n, np.int64), "lean": np.ones(ctx.n), "tick": -1}
        ctx.state[key] = st
    update = st["tick"] != ctx.tick  # the boundary-following state moves on once per tick
    st["tick"] = ctx.tick
    side = np.ascontiguousarray(_per_robot(side, ctx.n))
    return kernels.around(
        *_static_sums(ctx), field, progress, float(sign), side,
        ctx.ticks_in_state > 0,  # a new state starts afresh
        update, st["following"], st["hit"], st["lost"], st["lean"], AROUND_BLOCKED, AROUND_MARGIN,
        LOST_TICKS, _TURN_X, _TURN_Y)


def _around_light(ctx: Context, sign: float, side, stream: int) -> np.ndarray:
    return _around(ctx, _light_vector(ctx), _per_percepts(ctx, "light_sum", _light_sum), sign, side, stream)


@_impl("light_lean")
def light_lean(ctx: Context) -> np.ndarray:
    """+1 or -1: the side toward which the light's field leans along the obstacle the proximity
    rays see (robots excluded), the side ``toward_light_around(0)`` follows when it meets the
    obstacle there (the kernel's sign, ``kernels.around``); 0 where they see none."""
    return kernels.light_lean(*_static_sums(ctx), _light_vector(ctx))


@_impl("toward_light_around")
def toward_light_around(ctx: Context, side, stream: int = 0) -> np.ndarray:
    return _around_light(ctx, 1.0, side, stream)


@_impl("away_from_light_around")
def away_from_light_around(ctx: Context, side, stream: int = 0) -> np.ndarray:
    return _around_light(ctx, -1.0, side, stream)


@_impl("go_to_around")
def go_to_around(ctx: Context, x, y, side, stream: int = 0) -> np.ndarray:
    """Toward the arena point (x, y) as ``go_to``, around the obstacles in the way: progress is
    nearness to the point (minus the distance), so a robot leaves an obstacle's boundary 2 %
    nearer the point than where it met it."""
    points = _arena_points(ctx, x, y)
    offset = points - ctx.percepts.position
    distance = np.hypot(offset[:, 0], offset[:, 1])
    return _around(ctx, pose_targets(ctx, points), -distance, 1.0, side, stream)


@_impl("wander")
def wander(ctx: Context, spread, stream: int = 0) -> np.ndarray:
    """A world-frame direction per robot (starting at its heading) that turns by a uniform
    amount in [-spread, spread] once per tick; returned in the robot's frame."""
    key = ("wander", stream)
    st = ctx.state.get(key)
    heading = ctx.percepts.heading
    if st is None or len(st["direction"]) != ctx.n:
        st = {"direction": np.array(heading, dtype=np.float64), "tick": ctx.tick}
        ctx.state[key] = st
    elif st["tick"] != ctx.tick:
        u = rng.uniform01(ctx.seed, stream, ctx.tick, ctx.robots)
        st["direction"] = st["direction"] + (2.0 * u - 1.0) * np.asarray(spread, dtype=np.float64)
        st["tick"] = ctx.tick
    return _unit(st["direction"] - heading)


@_impl("approach")
def approach(ctx: Context, target) -> np.ndarray:
    return _normalised(_nearest_point(ctx, target)[1])


def _keep(ctx: Context, found: np.ndarray, xy: np.ndarray, distance) -> np.ndarray:
    """Toward ``xy`` (robot frame) when farther than ``distance``, away when closer."""
    d = np.hypot(xy[:, 0], xy[:, 1])
    want = np.asarray(distance, dtype=np.float64)
    sign = np.where(d > want + ctx.arrival, 1.0, np.where(d < want - ctx.arrival, -1.0, 0.0))
    sign = np.where(found, sign, 0.0)
    return _normalised(xy) * sign[:, None]


@_impl("keep")
def keep(ctx: Context, target, distance) -> np.ndarray:
    return _keep(ctx, *_nearest_point(ctx, target), distance)


def _nearest_sender(ctx: Context, where, within=None) -> tuple[np.ndarray, np.ndarray]:
    """(heard (N,), robot-frame position (N, 2)) of each robot's nearest sender whose message
    satisfies ``where`` (messages are ordered by range within each receiver)."""
    p = ctx.percepts
    k = kernels.seg_first(p.msg_start, _msg_mask(ctx, where, within))
    return _picked_points(ctx, k, p.msg_range, p.bearing_at)  # the picked messages' bearings alone


@_impl("approach_sender")
def approach_sender(ctx: Context, where, within=None) -> np.ndarray:
    return _normalised(_nearest_sender(ctx, where, within)[1])


@_impl("keep_sender")
def keep_sender(ctx: Context, where, distance, within=None) -> np.ndarray:
    return _keep(ctx, *_nearest_sender(ctx, where, within), distance)


def _sender_sums(ctx: Context, mask: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Per robot, the sums of ``x`` and ``y`` over its picked messages, and their count."""
    p = ctx.percepts
    sums = seg_sum_vectors(p.msg_start, np.ascontiguousarray(x), np.ascontiguousarray(y), mask)
    return sums, kernels.seg_count(p.msg_start, mask)


@_impl("away_from_senders")
def away_from_senders(ctx: Context, where=None, within=None) -> np.ndarray:
    mask = _msg_mask(ctx, where, within)
    if not mask.any():
        return np.zeros((ctx.n, 2))
    b = _bearings_of(ctx, mask)
    sums, _ = _sender_sums(ctx, mask, -np.cos(b), -np.sin(b))
    return sums


def _bearings_of(ctx: Context, mask: np.ndarray) -> np.ndarray:
    """(M,) the bearings of the messages ``mask`` picks (0 for the others, which no sum reads)."""
    rows = np.flatnonzero(mask)
    b = np.zeros(len(mask))
    b[rows] = ctx.percepts.bearing_at(rows)
    return b


@_impl("toward_senders")
def toward_senders(ctx: Context, where=None, within=None) -> np.ndarray:
    mask = _msg_mask(ctx, where, within)
    if not mask.any():
        return np.zeros((ctx.n, 2))
    b, r = _bearings_of(ctx, mask), ctx.percepts.msg_range
    sums, count = _sender_sums(ctx, mask, r * np.cos(b), r * np.sin(b))
    centroid = sums / np.maximum(count, 1)[:, None]
    return _normalised(centroid, ctx.arrival)


@_impl("align_heading")
def align_heading(ctx: Context, of, where=None, within=None) -> np.ndarray:
    mask = _msg_mask(ctx, where, within)
    if not mask.any():
        return np.zeros((ctx.n, 2))
    angle = _msg_values(ctx, of)
    sums, count = _sender_sums(ctx, mask, np.cos(angle), np.sin(angle))
    mean = sums / np.maximum(count, 1)[:, None]  # the mean direction, in the arena's frame
    return _normalised(to_robot_frame(ctx, mean), 1e-9)


@_impl("direction")
def direction(ctx: Context, v) -> np.ndarray:
    return _normalised(np.broadcast_to(np.asarray(v, dtype=np.float64), (ctx.n, 2)))


@_impl("repel")
def repel(ctx: Context, target, within=None) -> np.ndarray:
    p = ctx.percepts
    mask = _blob_mask(ctx, target)
    if within is not None:
        w = np.asarray(within, dtype=np.float64)
        if w.ndim:
            w = w[p.blob_receiver]
        mask &= p.blob_distance < w
    return kernels.seg_repel(p.blob_start, mask, np.ascontiguousarray(p.blob_angle))


@_impl("align")
def align(ctx: Context, a, b) -> np.ndarray:
    fa, pa = _nearest_point(ctx, a)
    fb, pb = _nearest_point(ctx, b)
    seg = pb - pa
    ll = (seg * seg).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(ll > 0.0, -(pa * seg).sum(axis=1) / ll, 0.0)
    t = np.clip(t, 0.0, 1.0)
    q = pa + t[:, None] * seg
    out = _normalised(q, ctx.arrival)
    out[~(fa & fb)] = 0.0
    return out


@_impl("midway_senders")
def midway_senders(ctx: Context, a, b) -> np.ndarray:
    fa, pa = _nearest_sender(ctx, a)
    fb, pb = _nearest_sender(ctx, b)
    out = _normalised(0.5 * (pa + pb), ctx.arrival)
    out[~(fa & fb)] = 0.0
    return out


def _arena_points(ctx: Context, x, y) -> np.ndarray:
    """(N, 2): the arena points (x, y), one for all robots or one each."""
    points = np.stack(np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64)), axis=-1)
    return np.broadcast_to(points, (ctx.n, 2))


@_impl("go_to")
def go_to(ctx: Context, x, y) -> np.ndarray:
    return pose_targets(ctx, _arena_points(ctx, x, y))


@_impl("forward")
def forward(ctx: Context) -> np.ndarray:
    out = np.zeros((ctx.n, 2))
    out[:, 0] = 1.0
    return out


@_impl("hold")
def hold(ctx: Context) -> np.ndarray:
    return np.zeros((ctx.n, 2))


# --------------------------------------------------------------------------- pose helpers


def to_robot_frame(ctx: Context, vectors_world) -> np.ndarray:
    """World-frame vectors ``(N, 2)`` (or one ``(2,)``) expressed in each robot's frame."""
    v = np.broadcast_to(np.asarray(vectors_world, dtype=np.float64), (ctx.n, 2))
    c, s = np.cos(ctx.percepts.heading), np.sin(ctx.percepts.heading)
    return _columns(c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1])


def pose_targets(ctx: Context, points_world, arrival: float | None = None) -> np.ndarray:
    """Robot-frame unit vectors toward world points ``(N, 2)`` (or one ``(2,)``) from the
    positioning sensor; zero within ``arrival`` (default ``ctx.arrival``) of the point. For
    robots that navigate by position (e.g. resting robots returning to their start point)."""
    pts = np.broadcast_to(np.asarray(points_world, dtype=np.float64), (ctx.n, 2))
    rel = to_robot_frame(ctx, pts - ctx.percepts.position)
    return _normalised(rel, ctx.arrival if arrival is None else arrival)


missing = sorted(set(PRIMITIVES) - set(IMPLEMENTATIONS))
if missing:  # pragma: no cover - caught by tests/test_primitives.py as well
    raise RuntimeError(f"catalogue primitives without an implementation: {missing}")
del missing
