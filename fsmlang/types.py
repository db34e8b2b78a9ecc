"""Types and units of the expression language.

A quantity's type is its dimension: exponents of length, time and angle. Values are held in SI
(metres, seconds, radians) from the moment a literal is read; the units users write (``70cm``,
``10cm/s``, ``90deg``, ``5ticks``) exist only at the edge. ``tick`` is a duration of
``TICK_SECONDS`` (ARGoS's default control step, 10 ticks per simulated second).

Besides quantities there are booleans, LED colours, camera targets (sets of colours and
landmarks; a colour is a target) and motion vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TICK_SECONDS = 0.1


@dataclass(frozen=True, slots=True)
class Type:
    kind: str  # "quantity" | "bool" | "colour" | "target" | "vector" | "error"
    dim: tuple[int, int, int] = (0, 0, 0)  # exponents of (length, time, angle) for quantities

    @property
    def name(self) -> str:
        if self.kind == "vector":  # a motion: a direction (no unit), or a velocity (× a speed)
            return VECTOR_NAMES.get(self.dim) or f"vector of {quantity(self.dim).name}"
        if self.kind != "quantity":
            return self.kind
        named = DIM_NAMES.get(self.dim)
        if named:
            return named
        parts = [f"{sym}^{e}" if e != 1 else sym for sym, e in zip(("m", "s", "rad"), self.dim) if e]
        return "·".join(parts)

    def __str__(self) -> str:
        return self.name

    @property
    def is_quantity(self) -> bool:
        return self.kind == "quantity"

    def accepts(self, other: Type) -> bool:
        """Whether a value of type ``other`` may stand where ``self`` is expected."""
        if self.kind == "error" or other.kind == "error":
            return True
        if self.kind == "target" and other.kind == "colour":
            return True
        return self == other

    def times(self, other: Type) -> Type:
        kind = "vector" if "vector" in (self.kind, other.kind) else "quantity"
        return Type(kind, tuple(a + b for a, b in zip(self.dim, other.dim)))

    def over(self, other: Type) -> Type:
        return Type(self.kind, tuple(a - b for a, b in zip(self.dim, other.dim)))


def quantity(dim) -> Type:
    return Type("quantity", tuple(dim))


NUMBER = quantity((0, 0, 0))
LENGTH = quantity((1, 0, 0))
DURATION = quantity((0, 1, 0))
SPEED = quantity((1, -1, 0))
ANGLE = quantity((0, 0, 1))
ANGULAR_SPEED = quantity((0, -1, 1))
FREQUENCY = quantity((0, -1, 0))
AREA = quantity((2, 0, 0))
BOOL = Type("bool")
COLOUR = Type("colour")
TARGET = Type("target")
VECTOR = Type("vector")  # a motion's direction, whose length is the fraction of max_speed
VELOCITY = Type("vector", SPEED.dim)  # a motion times a speed: its length is the wheel speed
ERROR = Type("error")

VECTOR_NAMES = {VECTOR.dim: "vector", VELOCITY.dim: "velocity"}

DIM_NAMES = {
    NUMBER.dim: "number",
    LENGTH.dim: "length",
    DURATION.dim: "duration",
    SPEED.dim: "speed",
    ANGLE.dim: "angle",
    ANGULAR_SPEED.dim: "angular_speed",
    FREQUENCY.dim: "frequency",
    AREA.dim: "area",
}

# Type names a variable may be declared with.
TYPE_NAMES: dict[str, Type] = {
    "number": NUMBER,
    "length": LENGTH,
    "duration": DURATION,
    "speed": SPEED,
    "angle": ANGLE,
    "angular_speed": ANGULAR_SPEED,
    "bool": BOOL,
    "colour": COLOUR,
    "target": TARGET,
}



def type_named(name: str) -> Type:
    """The type a StateGraph names (``Expr.type``): a declarable type, or any quantity by its
    dimension's name (``area``); a plain number otherwise."""
    if name in ("vector", "velocity"):
        return VECTOR if name == "vector" else VELOCITY
    return TYPE_NAMES.get(name) or next((quantity(d) for d, n in DIM_NAMES.items() if n == name), NUMBER)


# unit as written -> (type, factor to SI)
UNITS: dict[str, tuple[Type, float]] = {
    "mm": (LENGTH, 0.001),
    "cm": (LENGTH, 0.01),
    "m": (LENGTH, 1.0),
    "ms": (DURATION, 0.001),
    "s": (DURATION, 1.0),
    "tick": (DURATION, TICK_SECONDS),
    "ticks": (DURATION, TICK_SECONDS),
    "deg": (ANGLE, math.pi / 180.0),
    "rad": (ANGLE, 1.0),
    "mm/s": (SPEED, 0.001),
    "cm/s": (SPEED, 0.01),
    "m/s": (SPEED, 1.0),
    "deg/s": (ANGULAR_SPEED, math.pi / 180.0),
    "rad/s": (ANGULAR_SPEED, 1.0),
    "%": (NUMBER, 0.01),
}

# How a value of each type is shown back to users (the unit they most likely wrote).
DISPLAY_UNIT: dict[tuple[int, int, int], tuple[str, float]] = {
    LENGTH.dim: ("cm", 0.01),
    DURATION.dim: ("s", 1.0),
    SPEED.dim: ("cm/s", 0.01),
    ANGLE.dim: ("deg", math.pi / 180.0),
    ANGULAR_SPEED.dim: ("deg/s", math.pi / 180.0),
}


SI_UNIT: dict[tuple[int, int, int], str] = {
    LENGTH.dim: "m", DURATION.dim: "s", SPEED.dim: "m/s", ANGLE.dim: "rad", ANGULAR_SPEED.dim: "rad/s",
}


def format_quantity(value: float, type_: Type) -> str:
    unit, factor = DISPLAY_UNIT.get(type_.dim, ("", 1.0))
    shown = value / factor
    if math.isinf(shown) and math.isfinite(value):  # too large for the display unit: SI
        unit, shown = SI_UNIT.get(type_.dim, ""), value
    text = f"{shown:.6g}"
    return f"{text}{unit}"
