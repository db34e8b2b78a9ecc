"""The typed catalogue of sensor queries and motion primitives.

The checker reads this table to type calls in guards, actions and motions; the runtime
implements every entry (``runtime.sim.primitives``) and a test proves the two agree. Nothing here
imports the simulator, so ``fsmlang check`` runs without pymunk.

A primitive is written ``name`` when it takes no argument (``time_in_state``, ``diffuse``) and
``name(arg, key: arg)`` otherwise; optional arguments are given by keyword. Argument types:

* a type name from ``fsmlang.types`` (``length``, ``number``, ``target`` ...);
* ``pred`` — a boolean expression over a *received message*: inside it a message field's name is
  the sender's value of that field;
* ``field`` — the name of a message field (its value is read from the chosen received message);
* ``quantity`` — any quantity; all ``quantity`` arguments of one call share one dimension, which
  is also the result's (``min``, ``max``, ``abs``).

Sensor ranges (camera, range-and-bearing) are the runtime's; a ``within`` left out means "as far
as the sensor sees".
"""

from __future__ import annotations

from dataclasses import dataclass

from fsmlang import types as t


@dataclass(frozen=True)
class Arg:
    name: str
    type: str  # a fsmlang.types type name, or "pred" / "field" / "quantity"
    optional: bool = False


@dataclass(frozen=True)
class Primitive:
    name: str
    kind: str  # "query" (a value) | "motion" (a vector for `move`)
    args: tuple[Arg, ...]
    result: str  # a type name, or "quantity" (the dimension of the quantity arguments)
    doc: str
    per_site: bool = False  # draws random numbers or keeps state of its own at each call site

    @property
    def arity(self) -> tuple[int, int]:
        required = sum(not a.optional for a in self.args)
        return required, len(self.args)


def _p(name, kind, args, result, doc, per_site=False):
    return Primitive(name, kind, tuple(Arg(*a) for a in args), result, doc, per_site)


WITHIN = ("within", "length", True)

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
        # --- arithmetic helpers ------------------------------------------------------------------
        _p("min", "query", [("a", "quantity"), ("b", "quantity")], "quantity", "The smaller of a and b."),
        _p("max", "query", [("a", "quantity"), ("b", "quantity")], "quantity", "The larger of a and b."),
        _p("abs", "query", [("a", "quantity")], "quantity", "The magnitude of a."),
        _p("ceil", "query", [("x", "number")], "number", "The least integer >= x."),
        _p("floor", "query", [("x", "number")], "number", "The greatest integer <= x."),
        # --- ground, light, proximity ----------------------------------------------------------
        _p("on_nest", "query", [], "bool", "The ground sensor sees the nest region under the robot."),
        _p("light", "query", [], "number", "Total light intensity over the light sensor's 24 readings."),
        _p("position.x", "query", [], "length",
           "The robot's x coordinate in the arena (positioning sensor; metres from the left wall)."),
        _p("position.y", "query", [], "length",
           "The robot's y coordinate in the arena (positioning sensor; metres from the bottom wall)."),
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
        _p("received.any", "query", [("where", "pred")], "bool",
           "Some message received this tick satisfies the predicate."),
        _p("received.count", "query", [("where", "pred")], "number",
           "How many messages received this tick satisfy the predicate."),
        _p("received.value", "query", [("field", "field"), ("where", "pred", True)], "field",
           "The field's value in the nearest sender's message that satisfies the predicate (0 if none)."),
        _p("received.max", "query", [("field", "field"), ("where", "pred", True)], "field",
           "The largest value of the field among messages satisfying the predicate (0 if none)."),
        _p("received.distance", "query", [("where", "pred")], "length",
           "Range to the nearest sender whose message satisfies the predicate; infinite if none."),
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
        _p("approach_sender", "motion", [("where", "pred")], "vector",
           "Toward the nearest sender (range-and-bearing) whose message satisfies the predicate; "
           "zero when none is heard."),
        _p("keep_sender", "motion", [("where", "pred"), ("distance", "length")], "vector",
           "Toward the nearest sender whose message satisfies the predicate when farther than "
           "`distance`, away from it when closer; zero at it or when none is heard (`keep` by "
           "range-and-bearing: it follows one robot, named in its message, not the nearest blob "
           "of a colour)."),
        _p("repel", "motion", [("target", "target"), WITHIN], "vector",
           "Away from every blob of `target` closer than the distance (sum of unit vectors)."),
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
        _p("forward", "motion", [], "vector", "Straight ahead (unit vector)."),
        _p("hold", "motion", [], "vector", "Stay in place (zero vector)."),
    ]
}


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


def type_of(name: str) -> t.Type:
    """The fsmlang type named in the catalogue (not the pseudo-types pred/field/quantity)."""
    return t.TYPE_NAMES.get(name) or {"vector": t.VECTOR}[name]
