"""The foot-bot's 24 proximity rays: against the edges near each robot, against neighbouring
robot discs, and the readings they give.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from runtime.sim.kernels.geometry import _cell_of
from runtime.sim.kernels.pairs import TOUCH_BIT
from runtime.sim.kernels.threads import PARALLEL_MIN_ROBOTS, _threaded

N_RAYS = 24


RAY_SPACING = 2.0 * math.pi / N_RAYS


RAY_OFFSET = 0.5 * RAY_SPACING  # ARGoS: sensor 0 sits half a spacing left of straight ahead


@_threaded(0, PARALLEL_MIN_ROBOTS)
def proximity_edges(pos, heading, radius, reach, x0, y0, cell, nx, ny, cell_start, cell_edges,
                    edges, out):
    """Each robot's 24 rays (cast from its centre, angles ``heading + RAY_OFFSET + k *
    RAY_SPACING``) against the edges within ``radius + reach``; ``out[i, k]`` is lowered to
    the distance from the body's edge to the nearest hit (0 when the edge cuts the body)."""
    n = pos.shape[0]
    lim = radius + reach
    for i in prange(n):
        cx, cy = pos[i, 0], pos[i, 1]
        gx0 = _cell_of(cx - lim, x0, cell, nx)
        gx1 = _cell_of(cx + lim, x0, cell, nx)
        gy0 = _cell_of(cy - lim, y0, cell, ny)
        gy1 = _cell_of(cy + lim, y0, cell, ny)
        for gy in range(gy0, gy1 + 1):
            for gx in range(gx0, gx1 + 1):
                c = gy * nx + gx
                for kk in range(cell_start[c], cell_start[c + 1]):
                    e = cell_edges[kk]
                    ax, ay, bx, by = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
                    # reject edges farther than the rays reach
                    sx, sy = bx - ax, by - ay
                    ll = sx * sx + sy * sy
                    t = 0.0 if ll == 0.0 else ((cx - ax) * sx + (cy - ay) * sy) / ll
                    t = min(1.0, max(0.0, t))
                    qx, qy = ax + t * sx - cx, ay + t * sy - cy
                    if qx * qx + qy * qy > lim * lim:
                        continue
                    for r in range(N_RAYS):
                        ang = heading[i] + RAY_OFFSET + r * RAY_SPACING
                        ux, uy = math.cos(ang), math.sin(ang)
                        den = ux * sy - uy * sx
                        if den == 0.0:
                            continue
                        wx, wy = ax - cx, ay - cy
                        tr = (wx * sy - wy * sx) / den   # along the ray, from the centre
                        te = (wx * uy - wy * ux) / den   # along the edge
                        if 0.0 <= te <= 1.0 and 0.0 <= tr <= lim:
                            d = max(0.0, tr - radius)
                            if d < out[i, r]:
                                out[i, r] = d


@numba.njit(cache=True)
def proximity_robots(pos, heading, pairs, flags, radius, reach, out):
    """The rays of both robots of each close pair (``flags & TOUCH_BIT``) against the other's
    disc (same convention as :func:`proximity_edges`). A robot's ray directions are computed
    once, on first use."""
    lim = radius + reach
    ray_x = np.empty((pos.shape[0], N_RAYS), dtype=np.float64)
    ray_y = np.empty((pos.shape[0], N_RAYS), dtype=np.float64)
    known = np.zeros(pos.shape[0], dtype=np.bool_)
    for k in range(pairs.shape[0]):
        if not flags[k] & TOUCH_BIT:
            continue
        for side in range(2):
            a = pairs[k, 0] if side == 0 else pairs[k, 1]
            b = pairs[k, 1] if side == 0 else pairs[k, 0]
            if not known[a]:
                for r in range(N_RAYS):
                    ang = heading[a] + RAY_OFFSET + r * RAY_SPACING
                    ray_x[a, r], ray_y[a, r] = math.cos(ang), math.sin(ang)
                known[a] = True
            wx, wy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
            cc = wx * wx + wy * wy - radius * radius
            for r in range(N_RAYS):
                ux, uy = ray_x[a, r], ray_y[a, r]
                bb = wx * ux + wy * uy
                disc = bb * bb - cc
                if disc < 0.0:
                    continue
                sq = math.sqrt(disc)
                t = bb - sq
                if t < 0.0:
                    if bb + sq < 0.0:
                        continue
                    t = 0.0
                if t <= lim:
                    d = max(0.0, t - radius)
                    if d < out[a, r]:
                        out[a, r] = d


@_threaded(0, PARALLEL_MIN_ROBOTS)
def proximity_readings(ray, saturation, a, b):
    """ARGoS's foot-bot reading for each ray distance (``inf``: nothing hit -> 0)."""
    n, k_total = ray.shape
    out = np.empty((n, k_total), dtype=np.float64)
    for r in prange(n):
        for k in range(k_total):
            d = ray[r, k]
            if d == np.inf:
                out[r, k] = 0.0
            elif d < saturation:
                out[r, k] = 1.0
            else:
                out[r, k] = min(1.0, a / (d + b))
    return out


@numba.njit(cache=True)
def static_proximity(readings, rows, angle, heading, n_side):
    """A copy of ``readings`` with the rays within ``n_side`` rays of each bearing ``angle[m] -
    heading[rows[m]]`` (a neighbour's: world-frame angle, robot ``rows[m]``) set to 0."""
    out = readings.copy()
    k_total = readings.shape[1]
    for m in range(rows.shape[0]):
        bearing = angle[m] - heading[rows[m]]
        k = int(np.rint((bearing - RAY_OFFSET) / RAY_SPACING))
        for d in range(-n_side, n_side + 1):
            out[rows[m], (k + d) % k_total] = 0.0
    return out
