"""What a world is made of beyond its arena: the robots' sensor ranges, the radio, physics
substeps. One frozen :class:`WorldConfig` per run (``fsmlang simulate``'s options, a spec's
``[world]`` table), every field checked when it is made: a value out of its range is a
:class:`WorldConfigError` naming the field and the range, never a crash deep in a kernel."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from fsmlang.errors import FsmlangError


class WorldConfigError(FsmlangError):
    """A WorldConfig field out of its range (``field``: its name)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field


# field -> (kind, low, high, what it is): numbers must be finite and within [low, high]
LIMITS: dict[str, tuple[type, float, float, str]] = {
    "substeps": (int, 1, 1000, "physics steps per tick"),
    "tick": (float, 1e-3, 10.0, "seconds per control step"),
    "camera_range": (float, 0.0, 1000.0, "metres"),
    "rab_range": (float, 0.0, 1000.0, "metres"),
    "rab_bytes": (int, 1, 64, "bytes per message"),
    "rab_noise": (float, 0.0, 100.0, "metres (the range noise's standard deviation)"),
    "rab_drop": (float, 0.0, 1.0, "a probability"),
    "proximity_range": (float, 0.0, 10.0, "metres beyond the body's edge"),
    "collision_slop": (float, 0.0, 0.1, "metres"),
    "solver_iterations": (int, 1, 1000, "iterations"),
    "edge_cell": (float, 0.01, 100.0, "metres"),
}
LIGHT_MODELS = ("argos", "paper")


@dataclass(frozen=True)
class WorldConfig:
    substeps: int = 10
    tick: float = 0.1  # s per control step
    camera_range: float = 1.0  # m
    rab_range: float = 3.0  # m
    rab_bytes: int = 10
    rab_noise: float = 0.0  # std of the range noise, m
    rab_drop: float = 0.0  # packet drop probability
    line_of_sight: bool = True  # obstacles occlude the camera and range-and-bearing
    light_model: str = "argos"  # "argos" | "paper" (see runtime.sim.sensors)
    proximity_range: float = 0.1  # m beyond the body's edge
    collision_slop: float = 0.002  # m
    solver_iterations: int = 10
    edge_cell: float = 0.5  # m, cell side of the obstacle-edge grid

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "line_of_sight":
                if not isinstance(value, bool):
                    raise WorldConfigError(f.name, f"{value!r}: true or false")
                continue
            if f.name == "light_model":
                if value not in LIGHT_MODELS:
                    raise WorldConfigError(f.name, f"{value!r}: one of {', '.join(LIGHT_MODELS)}")
                continue
            kind, low, high, what = LIMITS[f.name]
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not number or (kind is int and not isinstance(value, int)):
                raise WorldConfigError(f.name, f"{value!r}: {'a whole number' if kind is int else 'a number'} "
                                                f"({what})")
            if not (math.isfinite(value) and low <= value <= high):
                raise WorldConfigError(f.name, f"{value!r}: {what}, from {low:g} to {high:g}")
