"""The typed catalogue of sensor queries and motion primitives.

The checker reads this table to type calls in guards, actions and motions; the runtime
implements every entry (``runtime.sim.primitives``) and a test proves the two agree. Nothing here
imports the simulator, so ``fsmlang check`` runs without pymunk.

A primitive is written ``name`` when it takes no argument (``time_in_state``, ``diffuse``) and
``name(arg, key: arg)`` otherwise; optional arguments are given by keyword. Argument types:

* a type name from ``fsmlang.types`` (``length``, ``number``, ``target`` ...);
* ``pred`` — a boolean expression over a *received message*: inside it a message field's name is
  the sender's value of that field;
* ``per_message`` — a quantity computed for each received message, like a predicate: a field's
  name (the sender's value), ``sender.range``, ``sender.bearing``, arithmetic over them;
* ``like_of`` — a value of the robot's of the type of the call's ``of`` argument (``default``:
  what a query over the received messages gives when it picks none);
* ``quantity`` — any quantity; all ``quantity`` arguments of one call share one dimension, which
  is also the result's (``min``, ``max``, ``abs``, ``clamp``) unless ``result`` names a unit rule
  (``sqrt``: half the dimension; ``pow``: the dimension times the constant exponent);
* names, written bare and never computed: ``item`` — an item kind of the arena (``food``: the
  arena is not known at check time, so the runtime checks the name when a run starts);
  ``state`` — one of the behaviour's states; ``place`` — ``nest`` or ``anywhere``;
* ``robot`` — (aggregates only) a value of each robot, typed as the robot's own.

Kinds: ``query`` (a value), ``motion`` (a vector for ``move``), ``sender`` (a value of the
sender of a received message, only inside a predicate or a ``per_message`` argument).
Beside ``PRIMITIVES``, in their own namespaces: ``ACTIONS`` (statements that act on the world:
``pick_up``, ``drop``), ``METRICS`` (the swarm's built-in measures, only in a ``metric``
declaration: ``runtime.sim.swarm_metrics``) and ``AGGREGATES`` (``sum`` ... ``count`` of a value
of each robot, in a ``metric`` declaration).
``fold`` computes a pure primitive on constants at check time (parameters may use them).

Sensor ranges (camera, range-and-bearing) are the runtime's; a ``within`` left out means "as far
as the sensor sees".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from fsmlang import types as t


@dataclass(frozen=True)
class Arg:
    name: str
    # a fsmlang.types type name, or "pred" / "per_message" / "quantity" / "item" / "state" /
    # "place" / "robot" (see above)
    type: str
    optional: bool = False
    integer: tuple[int, int] | None = None  # a constant integer in this range (`ground(2)`)


NAME_ARGS = ("item", "state", "place")
"""Argument types written as a bare name, not computed: an item kind, a state, a place."""
PLACES = ("nest", "anywhere")


@dataclass(frozen=True)
class Primitive:
    name: str
    kind: str  # "query" (a value) | "motion" (a vector for `move`) | "sender" (see above)
    args: tuple[Arg, ...]
    # a type name, "quantity" (the dimension of the quantity arguments), "per_message" (the type
    # of that argument), "sqrt" or "pow" (unit rules, see above)
    result: str
    doc: str
    per_site: bool = False  # draws random numbers or keeps state of its own at each call site
    fold: Callable | None = None  # pure: its value on constant arguments, at check time

    @property
    def arity(self) -> tuple[int, int]:
        required = sum(not a.optional for a in self.args)
        return required, len(self.args)


def _p(name, kind, args, result, doc, per_site=False, fold=None):
    return Primitive(name, kind, tuple(a if isinstance(a, Arg) else Arg(*a) for a in args), result, doc,
                     per_site, fold)


def _safe(fn):
    """``fn`` on floats, with IEEE results where Python's math raises (sqrt(-1), log(0), ...)."""
    def folded(*args):
        try:
            return float(fn(*args))
        except ValueError:
            return math.nan
        except (OverflowError, ZeroDivisionError):
            return math.inf
    return folded


def _log(x):
    return -math.inf if x == 0 else math.log(x)


def _round(x):
    # half away from zero, as the runtime's numpy rounding of the same (np.round rounds half to
    # even; the runtime uses floor(x + 0.5) on magnitudes, see runtime.sim.primitives)
    return math.copysign(math.floor(abs(x) + 0.5), x) if math.isfinite(x) else x


def _pow(x, n):
    if x == 0 and n < 0:
        return math.inf
    return math.pow(x, n)


WITHIN = ("within", "length", True)
RAB_WITHIN = ("within", "length", True)
WHERE = ("where", "pred", True)
DEFAULT = ("default", "like_of", True)

PRIMITIVES: dict[str, Primitive] = {
    p.name: p
    for p in [
        # --- time, identity, chance -----------------------------------------------------------
        _p("time_in_state", "query", [], "duration", "Time since the robot entered its current state."),
        _p("ticks_in_state", "query", [], "number", "Control steps since the robot entered its current state."),
        _p("time", "query", [], "duration", "Simulated time since the start of the run."),
        _p("id", "query", [], "number", "The robot's identifier (0 .. N-1), as sent in messages."),
        _p("chance", "query", [("p", "number")], "bool",
           "True with probability p, drawn each time from the robot's own seeded stream.", per_site=True),
        _p("uniform", "query", [("low", "number"), ("high", "number")], "number",
           "A number drawn uniformly in [low, high) from the robot's own seeded stream.", per_site=True),
        _p("swarm_size", "query", [], "number", "How many robots the swarm has (failed ones included)."),
        # --- arithmetic ------------------------------------------------------------------------
        _p("min", "query", [("a", "quantity"), ("b", "quantity")], "quantity", "The smaller of a and b.",
           fold=_safe(min)),
        _p("max", "query", [("a", "quantity"), ("b", "quantity")], "quantity", "The larger of a and b.",
           fold=_safe(max)),
        _p("clamp", "query", [("x", "quantity"), ("low", "quantity"), ("high", "quantity")], "quantity",
           "x limited to [low, high]: low below it, high above it.",
           fold=_safe(lambda x, lo, hi: min(max(x, lo), hi))),
        _p("abs", "query", [("a", "quantity")], "quantity", "The magnitude of a.", fold=_safe(abs)),
        _p("sqrt", "query", [("x", "quantity")], "sqrt",
           "The square root; its dimension is half x's (sqrt of an area is a length). NaN below 0.",
           fold=_safe(math.sqrt)),
        _p("pow", "query", [("x", "quantity"), ("n", "number")], "pow",
           "x to the power n. A quantity with a unit takes a constant integer n (pow(2m, 2) is an "
           "area); a plain number any n.", fold=_safe(_pow)),
        _p("exp", "query", [("x", "number")], "number", "e to the power x.", fold=_safe(math.exp)),
        _p("log", "query", [("x", "number")], "number",
           "The natural logarithm (-infinite at 0, NaN below).", fold=_safe(_log)),
        _p("sin", "query", [("a", "angle")], "number", "The sine of an angle.", fold=_safe(math.sin)),
        _p("cos", "query", [("a", "angle")], "number", "The cosine of an angle.", fold=_safe(math.cos)),
        _p("atan2", "query", [("y", "quantity"), ("x", "quantity")], "angle",
           "The angle of the point (x, y) from the x axis, in (-180deg, 180deg]; y and x share a "
           "dimension.", fold=_safe(math.atan2)),
        _p("ceil", "query", [("x", "number")], "number", "The least integer >= x.", fold=_safe(math.ceil)),
        _p("floor", "query", [("x", "number")], "number", "The greatest integer <= x.", fold=_safe(math.floor)),
        _p("round", "query", [("x", "number")], "number", "The nearest integer (halves away from zero).",
           fold=_safe(_round)),
        # --- ground, light, proximity ----------------------------------------------------------
        _p("on_nest", "query", [], "bool", "The ground sensor sees the nest region under the robot."),
        _p("ground", "query", [Arg("sensor", "number", integer=(0, 3))], "number",
           "The grey level (0 black .. 1 white) under motor-ground sensor 0, 1, 2 or 3, at (+,+), "
           "(-,+), (-,-), (+,-) of (6.3 cm, 1.16 cm) in the robot's frame, as ARGoS orders them "
           "(0 and 3 ahead of the wheels, 1 and 2 behind): the floor's patches, the nest's grey, "
           "and the items on the floor."),
        _p("ground.min", "query", [], "number", "The darkest of the four motor-ground readings."),
        _p("ground.max", "query", [], "number", "The lightest of the four motor-ground readings."),
        _p("ground.mean", "query", [], "number", "The mean of the four motor-ground readings."),
        _p("carrying", "query", [("kind", "item", True)], "bool",
           "The robot carries an item (of that kind: `carrying(food)`; kinds are the arena's "
           "`[[items]]` names), as sensed at the start of the tick."),
        _p("collision", "query", [], "bool",
           "ARGoS's diffusion sees an obstacle or robot: the proximity readings' mean vector is "
           "not a faint one within the go-straight range (`go_straight_angle`, "
           "`diffusion_delta`), so `diffuse` heads away from it."),
        _p("light", "query", [], "number", "Total light intensity over the light sensor's 24 readings."),
        _p("position.x", "query", [], "length",
           "The robot's x coordinate in the arena (positioning sensor; metres from the left wall)."),
        _p("position.y", "query", [], "length",
           "The robot's y coordinate in the arena (positioning sensor; metres from the bottom wall)."),
        _p("position.heading", "query", [], "angle",
           "The robot's orientation in the arena (positioning sensor): 0 along +x, counter-clockwise "
           "positive, in (-180deg, 180deg]. Sent in a message as position.heading % 360deg."),
        _p("obstacle_near", "query", [WITHIN], "bool",
           "A proximity ray (24 rays, 10 cm) sees an obstacle or robot closer than `within`."),
        _p("light_lean", "query", [], "number",
           "Which way the light's field leans along the obstacle the proximity rays see (robots "
           "excluded), as a side of `toward_light_around`: +1 along it with the obstacle on the "
           "robot's left, -1 on its right (the side `toward_light_around(0)` takes when it meets "
           "the obstacle there); 0 where the rays see none."),
        # --- omnidirectional camera (LED blobs and the goal / nest landmarks) --------------------
        _p("camera.sees", "query", [("target", "target"), WITHIN], "bool",
           "The camera sees a blob of `target` (colours and/or landmarks) within the distance."),
        _p("camera.count", "query", [("target", "target"), WITHIN], "number",
           "How many blobs of `target` the camera sees within the distance."),
        _p("camera.distance", "query", [("target", "target")], "length",
           "Distance to the nearest blob of `target`; infinite when none is seen."),
        _p("camera.bearing", "query", [("target", "target")], "angle",
           "Bearing of the nearest blob of `target` in the robot's frame (0 ahead, left positive)."),
        # --- range-and-bearing messages received this tick ---------------------------------------
        # `where` and `within` pick the messages: those satisfying the predicate, from senders at
        # a range of at most `within`; left out, every message received.
        _p("sender.range", "sender", [], "length",
           "Inside a message predicate: the sender's range (range-and-bearing, m)."),
        _p("sender.bearing", "sender", [], "angle",
           "Inside a message predicate: the sender's bearing in the receiver's frame (0 ahead, left "
           "positive)."),
        _p("received.any", "query", [WHERE, RAB_WITHIN], "bool",
           "Some message received this tick is picked (satisfies `where`, within `within`)."),
        _p("received.count", "query", [WHERE, RAB_WITHIN], "number",
           "How many messages received this tick are picked."),
        _p("received.value", "query", [("of", "per_message"), WHERE, RAB_WITHIN, DEFAULT], "per_message",
           "`of` (e.g. a field: the sender's value) in the nearest picked sender's message "
           "(`default` if none, 0 if not given)."),
        _p("received.max", "query", [("of", "per_message"), WHERE, RAB_WITHIN, DEFAULT], "per_message",
           "The largest `of` among the picked messages (`default` if none, 0 if not given)."),
        _p("received.min", "query", [("of", "per_message"), WHERE, RAB_WITHIN, DEFAULT], "per_message",
           "The smallest `of` among the picked messages (`default` if none, 0 if not given): a "
           "hop count, `received.min(hops, within: 50cm, default: 255) + 1`, needs the default."),
        _p("received.sum", "query", [("of", "per_message"), WHERE, RAB_WITHIN], "per_message",
           "The sum of `of` over the picked messages (0 if none): received.sum(1m / sender.range) ..."),
        _p("received.mean", "query", [("of", "per_message"), WHERE, RAB_WITHIN, DEFAULT], "per_message",
           "The mean of `of` over the picked messages (`default` if none, 0 if not given): "
           "received.mean(sender.range) ..."),
        _p("received.distance", "query", [WHERE, RAB_WITHIN], "length",
           "Range to the nearest picked sender; infinite if none."),
        # --- motion: each gives a vector in the robot's frame; `move` takes a weighted sum --------
        _p("diffuse", "motion", [], "vector",
           "ARGoS's diffusion: straight ahead unless the proximity rays see something, then away from it."),
        _p("toward_light", "motion", [], "vector", "Up the light's potential field: toward the nest."),
        _p("away_from_light", "motion", [], "vector", "Down the light's potential field: away from the nest."),
        _p("toward_light_around", "motion", [("side", "number")], "vector",
           "Up the light's field, around obstacles: a robot that meets an obstacle in the field's "
           "way follows its boundary (on its left for side > 0, right for side < 0; for side 0 on "
           "the side the field leans toward along the obstacle where it meets it) until it is "
           "2 % further up the field than where it met it (a Bug algorithm; no potential-field traps).", per_site=True),
        _p("away_from_light_around", "motion", [("side", "number")], "vector",
           "Down the light's field, around obstacles (as `toward_light_around`).", per_site=True),
        _p("wander", "motion", [("spread", "angle")], "vector",
           "A unit vector whose direction random-walks by up to `spread` each tick (per-robot seeded).", per_site=True),
        _p("approach", "motion", [("target", "target")], "vector",
           "Toward the nearest blob of `target`; zero when none is seen."),
        _p("keep", "motion", [("target", "target"), ("distance", "length")], "vector",
           "Toward the nearest blob of `target` when farther than `distance`, away when closer; zero at it."),
        _p("approach_sender", "motion", [("where", "pred"), RAB_WITHIN], "vector",
           "Toward the nearest sender (range-and-bearing) whose message satisfies the predicate; "
           "zero when none is heard."),
        _p("keep_sender", "motion", [("where", "pred"), ("distance", "length"), RAB_WITHIN], "vector",
           "Toward the nearest sender whose message satisfies the predicate when farther than "
           "`distance`, away from it when closer; zero at it or when none is heard (`keep` by "
           "range-and-bearing: it follows one robot, named in its message, not the nearest blob "
           "of a colour)."),
        _p("repel", "motion", [("target", "target"), WITHIN], "vector",
           "Away from every blob of `target` closer than the distance (sum of unit vectors)."),
        _p("away_from_senders", "motion", [WHERE, RAB_WITHIN], "vector",
           "Away from every picked sender (range-and-bearing): the sum of unit vectors pointing "
           "away from each; zero when none is heard."),
        _p("toward_senders", "motion", [WHERE, RAB_WITHIN], "vector",
           "Toward the centroid of the picked senders (range-and-bearing; unit length); zero when "
           "none is heard or at it."),
        _p("align_heading", "motion", [("of", "per_message"), WHERE, RAB_WITHIN], "vector",
           "Along the mean direction of an angle the picked senders send (e.g. their `position.heading`, in "
           "the arena's frame), as a unit vector in the robot's frame; zero when none is heard or "
           "the directions cancel out."),
        _p("align", "motion", [("a", "target"), ("b", "target")], "vector",
           "Toward the nearest point of the segment between the nearest `a` and the nearest `b`: "
           "the heuristic optimisation's alignment between sub-nest and subgoal."),
        _p("midway_senders", "motion", [("a", "pred"), ("b", "pred")], "vector",
           "Toward the point midway between the nearest sender whose message satisfies `a` and the "
           "nearest whose message satisfies `b` (range-and-bearing); zero at it or when either is "
           "not heard. Repeated along a chain, it pulls the chain taut and spaces its robots "
           "evenly (at the midpoint a robot is half its two neighbours' distance from each)."),
        _p("slide", "motion", [("side", "number")], "vector",
           "Along the obstacle the proximity rays see: away from it turned 90 degrees to the left "
           "(side > 0) or right (side < 0); zero when clear. Added to a potential field, it lets a "
           "robot round an obstacle instead of stopping against it."),
        _p("go_to", "motion", [("x", "length"), ("y", "length")], "vector",
           "Toward the arena point (x, y), by the positioning sensor; zero at it. With a point the "
           "robot stored (`position.x`, `position.y`), it takes the robot back to where it was."),
        _p("go_to_around", "motion", [("x", "length"), ("y", "length"), ("side", "number")], "vector",
           "Toward the arena point (x, y) as `go_to`, around obstacles: a robot that meets an "
           "obstacle on the way follows its boundary (the sides as `toward_light_around`) until "
           "it is 2 % nearer the point than where it met it (a Bug algorithm). One side kept may "
           "be the long way round: an obstacle that touches the arena's wall is followed along "
           "the wall; change side on a stall, as the paper's controllers do.", per_site=True),
        _p("forward", "motion", [], "vector", "Straight ahead (unit vector)."),
        _p("direction", "query", [("v", "motion")], "vector",
           "v scaled to unit length (zero stays zero): move direction(v) * 5cm/s goes along v at 5 cm/s."),
        _p("hold", "motion", [], "vector", "Stay in place (zero vector)."),
    ]
}


ACTIONS: dict[str, Primitive] = {
    p.name: p
    for p in [
        _p("pick_up", "action", [("kind", "item", True)], "none",
           "A robot that carries nothing takes the item under its centre (the nearest to it, of "
           "that kind with `pick_up(food)`); it carries it from the next tick."),
        _p("drop", "action", [("in", "place", True)], "none",
           "A robot that carries an item puts it down: in the nest it is delivered (and respawns "
           "or is gone, as its kind says), elsewhere it lies where the robot stands. "
           "`drop(in: nest)`: only robots in the nest drop."),
    ]
}
"""Actions on the world, written as statements (``pick_up``, ``drop(in: nest)``). The robots
that run one in a tick act together after the control step (``runtime.sim.interpreter``)."""


METRICS: dict[str, Primitive] = {
    p.name: p
    for p in [
        _p("delivered", "metric", [("kind", "item", True)], "number",
           "Items (of that kind) delivered to the nest so far."),
        _p("available", "metric", [("kind", "item", True)], "number", "Items (of that kind) on the floor now."),
        _p("carried", "metric", [("kind", "item", True)], "number", "Items (of that kind) being carried now."),
        _p("energy", "metric", [("per_item", "number", True), ("per_active_tick", "number", True)], "number",
           "ARGoS foraging's score: per_item (1000) x items delivered - per_active_tick (1) x "
           "robot-ticks spent active (alive, in a state not marked `idle`), so far."),
        _p("largest_cluster", "metric", [("within", "length")], "number",
           "Robots in the largest group when robots whose centres are at most `within` apart are linked."),
        _p("mean_nn_distance", "metric", [], "length", "The mean distance from a robot to its nearest neighbour."),
        _p("min_nn_distance", "metric", [], "length", "The smallest distance between two robots."),
        _p("order", "metric", [], "number",
           "The polarisation order parameter: |mean of the robots' unit heading vectors| (1: all aligned)."),
        _p("in_state", "metric", [("state", "state")], "number", "Robots in that state."),
        _p("active", "metric", [], "number", "Alive robots in states not marked `idle`."),
    ]
}
"""The swarm's built-in measures, for ``metric`` declarations: the names and arguments of
``runtime.sim.swarm_metrics.BUILTINS``. Failed robots leave every one of them."""


AGGREGATES: dict[str, Primitive] = {
    p.name: p
    for p in [
        _p("sum", "aggregate", [("of", "robot")], "robot", "The sum over the alive robots of a value of each."),
        _p("mean", "aggregate", [("of", "robot")], "robot", "The mean over the alive robots of a value of each."),
        _p("min", "aggregate", [("of", "robot")], "robot", "The smallest value of a robot's among the alive ones."),
        _p("max", "aggregate", [("of", "robot")], "robot", "The largest value of a robot's among the alive ones."),
        _p("count", "aggregate", [("of", "robot")], "number", "How many alive robots a condition holds for."),
    ]
}
"""Aggregates of a value of each robot, for ``metric`` declarations: ``mean(clock)``,
``count(carrying)``. ``min`` and ``max`` with one argument are these; with two, the
primitives."""


# Parameters the runtime itself reads, by name, when a behaviour declares them: the robot's
# configuration (ARGoS's wheel-turning and diffusion settings). Defaults are Table I's.
ROBOT_PARAMETERS: dict[str, tuple[str, float, str]] = {
    "max_speed": ("speed", 0.10, "wheel speed limit of the wheel-turning mechanism"),
    "hard_turn_angle": ("angle", 1.5707963267948966, "above it the robot turns on the spot"),
    "soft_turn_angle": ("angle", 1.2217304763960306, "above it the robot turns while moving"),
    "no_turn_angle": ("angle", 0.17453292519943295, "below it the robot goes straight"),
    "go_straight_angle": ("angle", 0.08726646259971647, "diffusion: half-width of the go-straight range"),
    "diffusion_delta": ("number", 0.1, "diffusion: proximity length below which the way is clear"),
}


# Robot parameters' allowed values (SI): outside them the robot cannot move sensibly (a speed of
# 1e308 m/s puts robots at infinity), so the checker refuses them (E411) and so does `--set`.
ROBOT_RANGES: dict[str, tuple[float, float]] = {  # (low, high); hard_turn_angle above 0 (it divides)
    "max_speed": (0.0, 1.0),
    "hard_turn_angle": (0.0, math.pi),
    "soft_turn_angle": (0.0, math.pi),
    "no_turn_angle": (0.0, math.pi),
    "go_straight_angle": (0.0, math.pi),
    "diffusion_delta": (0.0, 1.0),
}


def written_positionally(prim: Primitive, index: int) -> bool:
    """Whether argument ``index`` of ``prim`` is written without its name: a required one, and a
    `where` or an item kind that comes first (``received.any(formed)``, ``carrying(food)``);
    other optional ones are named."""
    arg = prim.args[index]
    return not arg.optional or (index == 0 and (arg.name == "where" or arg.type == "item"))


def reserved(name: str) -> bool:
    """Whether ``name`` is a primitive's and cannot be declared: one written as a bare name. A
    primitive that needs arguments is only ever called (``round(x)``), so its name stays free
    for the behaviour's own (a `var round` is read as ``round``)."""
    prim = PRIMITIVES.get(name) or ACTIONS.get(name)
    return prim is not None and prim.arity[0] == 0


def type_of(name: str) -> t.Type:
    """The fsmlang type named in the catalogue (not the pseudo-types pred/per_message/quantity);
    ``motion`` is a vector of any unit."""
    return t.TYPE_NAMES.get(name) or {"vector": t.VECTOR, "motion": t.VECTOR}[name]


def value_problem(name: str, type_: t.Type, value) -> tuple[str, str] | None:
    """Why ``value`` cannot be parameter ``name``'s (message, hint), or None: parameters are
    finite, and the robot's own lie within ``ROBOT_RANGES``."""
    if isinstance(value, bool):
        return None
    if not math.isfinite(value):
        return (f"parameter `{name}` is {value}: parameters must be finite",
                "an infinite or undefined value (1/0, 0/0, 1e999) would reach the robots' sensors "
                "and wheels; write a finite value")
    if name in ROBOT_RANGES and type_.name == ROBOT_PARAMETERS[name][0]:
        low, high = ROBOT_RANGES[name]
        above = value > low if name == "hard_turn_angle" else value >= low
        if not (above and value <= high):
            shown = [t.format_quantity(v, type_) for v in (value, low, high)]
            lower = f"more than {shown[1]}" if name == "hard_turn_angle" else f"at least {shown[1]}"
            return (f"`{name}` is {shown[0]}: it must be {lower} and at most {shown[2]}",
                    f"it is the {ROBOT_PARAMETERS[name][2]}")
    return None
