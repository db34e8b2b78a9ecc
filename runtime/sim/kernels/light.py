"""The light sensor model (formulas in :mod:`runtime.sim.sensors`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from runtime.sim.kernels.threads import PARALLEL_MIN_ROBOTS, _threaded


@_threaded(0, PARALLEL_MIN_ROBOTS)
def light_kernel(pos, heading, lx, ly, intensity, paper_model, sensor_angles):
    """The 24 light readings per robot (formulas in :mod:`runtime.sim.sensors`)."""
    n = pos.shape[0]
    k_total = sensor_angles.shape[0]
    out = np.empty((n, k_total), dtype=np.float64)
    two_pi = 2.0 * math.pi
    for r in prange(n):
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
            v = value * scale if scale > 0.0 else 0.0
            out[r, k] = 1.0 if v > 1.0 else v
    return out
