"""What a world is made of beyond its arena: the robots' sensor ranges, the radio, physics
substeps. One frozen :class:`WorldConfig` per run (``fsmlang simulate``'s options, a spec's
``[world]`` table)."""

from __future__ import annotations

from dataclasses import dataclass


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
