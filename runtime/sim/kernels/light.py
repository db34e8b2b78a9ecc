"""The light sensor model (formulas in :mod:`runtime.sim.sensors`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from runtime.sim.kernels.threads import PARALLEL_MIN_ROBOTS, _threaded


@_threaded(0, PARALLEL_MIN_ROBOTS)
def light_kernel(pos, heading, lights, paper_model, sensor_angles):
    """The 24 light readings per robot for the lights ``(L, 3)`` (rows x, y, intensity): each
    light's contribution added up, then clamped to at most 1, as ARGoS does (formulas in
    :mod:`runtime.sim.sensors`). No lights: zeros."""
    n = pos.shape[0]
    k_total = sensor_angles.shape[0]
    out = np.zeros((n, k_total), dtype=np.float64)
    two_pi = 2.0 * math.pi
    for r in prange(n):
        for light in range(lights.shape[0]):
            lx, ly, intensity = lights[light, 0], lights[light, 1], lights[light, 2]
            dx, dy = lx - pos[r, 0], ly - pos[r, 1]
            x = math.sqrt(dx * dx + dy * dy)
            if paper_model:
                value = 1e300 if x == 0.0 else min(1e300, (intensity / x) ** 2)
            else:
                s = x / intensity
                value = 0.0 if s > 2.5 else math.exp(-2.0 * s)
            bearing = math.atan2(dy, dx) - heading[r]
            for k in range(k_total):
                delta = abs(math.pi - ((math.pi - (bearing - sensor_angles[k])) % two_pi))
                scale = 1.0 - 2.0 * delta / math.pi
                if scale > 0.0:
                    out[r, k] += value * scale
        for k in range(k_total):
            if out[r, k] > 1.0:
                out[r, k] = 1.0
    return out
