"""Neighbour pairs: a cell list of the robots (bucketed by :func:`group_by_key`, the counting sort
that also groups robots by state), their distances and flag bits (range-and-bearing, camera,
touch) and the occlusion of each pair by obstacles.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from runtime.sim.kernels.geometry import _blocked, _cell_of
from runtime.sim.kernels.threads import PARALLEL_MIN_PAIRS, _threaded


@numba.njit(cache=True)
def group_by_key(key, keep, n_keys):
    """The indices ``i`` with ``keep[i]``, ordered by ``key[i]`` (in ``0 .. n_keys - 1``) and by
    index within a key (a stable counting sort), and ``bounds`` ``(n_keys + 1,)``: key ``k``'s
    indices are ``ordered[bounds[k]:bounds[k + 1]]``. The interpreter groups robots by state
    with it, the cell list points by cell."""
    bounds = np.zeros(n_keys + 1, dtype=np.int64)
    for i in range(key.shape[0]):
        if keep[i]:
            bounds[key[i] + 1] += 1
    for k in range(n_keys):
        bounds[k + 1] += bounds[k]
    fill = bounds[:n_keys].copy()
    ordered = np.empty(bounds[n_keys], dtype=np.int64)
    for i in range(key.shape[0]):
        if keep[i]:
            ordered[fill[key[i]]] = i
            fill[key[i]] += 1
    return ordered, bounds


_HALF_STENCIL = np.array([[0, 0], [1, 0], [-1, 1], [0, 1], [1, 1]], dtype=np.int64)


@numba.njit(cache=True)
def neighbour_pairs(pos, radius):
    """Every unordered pair ``(i, j)``, ``i < j``, of points at most ``radius`` apart (squared
    distances compared), as an ``(P, 2)`` int64 array in no particular order.

    A cell list: the points are bucketed into square cells of side at least ``radius`` (larger
    when the points spread far, so there are at most about 4 cells per point) and each cell is
    checked against itself and the four cells after it in a half stencil. The consumers of the
    pairs (classification, occlusion, proximity, the message lists, which sort) do not depend
    on the order."""
    n = pos.shape[0]
    if n < 2 or not radius > 0.0:
        return np.zeros((0, 2), dtype=np.int64)
    x0, y0, x1, y1 = pos[0, 0], pos[0, 1], pos[0, 0], pos[0, 1]
    for i in range(1, n):
        x0, x1 = min(x0, pos[i, 0]), max(x1, pos[i, 0])
        y0, y1 = min(y0, pos[i, 1]), max(y1, pos[i, 1])
    cell = radius
    while (int((x1 - x0) / cell) + 1) * (int((y1 - y0) / cell) + 1) > 4 * n + 16:
        cell *= 2.0
    nx, ny = int((x1 - x0) / cell) + 1, int((y1 - y0) / cell) + 1
    of = np.empty(n, dtype=np.int64)
    for i in range(n):
        of[i] = min(int((pos[i, 1] - y0) / cell), ny - 1) * nx + min(int((pos[i, 0] - x0) / cell), nx - 1)
    members, start = group_by_key(of, np.ones(n, dtype=np.bool_), nx * ny)
    px, py = pos[members, 0].copy(), pos[members, 1].copy()  # coordinates in cell order
    r2 = radius * radius
    out = np.empty((64 * n, 2), dtype=np.int64)  # grown below when a dense swarm needs more
    m = 0
    for cy in range(ny):
        for cx in range(nx):
            a0, a1 = start[cy * nx + cx], start[cy * nx + cx + 1]
            for s in range(_HALF_STENCIL.shape[0]):
                qx, qy = cx + _HALF_STENCIL[s, 0], cy + _HALF_STENCIL[s, 1]
                if qx < 0 or qx >= nx or qy >= ny:
                    continue
                b0, b1 = start[qy * nx + qx], start[qy * nx + qx + 1]
                for pa in range(a0, a1):
                    i, xi, yi = members[pa], px[pa], py[pa]
                    if m + b1 - b0 > out.shape[0]:
                        grown = np.empty((2 * out.shape[0] + b1 - b0, 2), dtype=np.int64)
                        for k in range(m):  # a loop: slice assignment costs seconds of compiling
                            grown[k, 0], grown[k, 1] = out[k, 0], out[k, 1]
                        out = grown
                    for pb in range(pa + 1 if s == 0 else b0, b1):
                        # written always, kept when close: no branch to mispredict
                        j = members[pb]
                        dx, dy = px[pb] - xi, py[pb] - yi
                        out[m, 0], out[m, 1] = min(i, j), max(i, j)
                        m += dx * dx + dy * dy <= r2
    return out[:m]


RAB_BIT = np.uint8(1)  # both alive, within range-and-bearing range


SEES_IJ = np.uint8(2)  # robot i's camera sees robot j (j lit, within camera range)


SEES_JI = np.uint8(4)  # robot j's camera sees robot i


TOUCH_BIT = np.uint8(8)  # close enough for the proximity rays to reach the other's disc


OCCLUDABLE = np.uint8(7)


SEES = np.uint8(6)  # SEES_IJ | SEES_JI: the camera needs the pair's angle


@_threaded(1, PARALLEL_MIN_PAIRS)
def classify_pairs(pos, pairs, alive, lit, rab_range, camera_range, touch):
    """Per unordered pair ``pairs[k] = (i, j)``: distance, world-frame angle from i to j (for
    the pairs a camera sees; 0 for the others, whose messages' bearings
    :func:`message_bearings` computes when they are read), and flag bits (``RAB_BIT``,
    ``SEES_IJ``, ``SEES_JI``, ``TOUCH_BIT``)."""
    p_total = pairs.shape[0]
    dist = np.empty(p_total, dtype=np.float64)
    ang = np.zeros(p_total, dtype=np.float64)
    flags = np.zeros(p_total, dtype=np.uint8)
    for k in prange(p_total):
        a, b = pairs[k, 0], pairs[k, 1]
        dx, dy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
        d = math.sqrt(dx * dx + dy * dy)
        dist[k] = d
        f = 0
        if d <= touch:
            f |= TOUCH_BIT
        if alive[a] and alive[b]:
            if d <= rab_range:
                f |= RAB_BIT
            if d <= camera_range:
                if lit[b]:
                    f |= SEES_IJ
                if lit[a]:
                    f |= SEES_JI
        if f & SEES:
            ang[k] = math.atan2(dy, dx)
        flags[k] = f
    return dist, ang, flags


@_threaded(1, PARALLEL_MIN_PAIRS)
def occlude_pairs(pos, pairs, dist, flags, x0, y0, cell, nx, ny, cell_start, cell_edges, edges,
                  wall, clearance):
    """Clear the occludable bits of pairs whose line of sight an obstacle edge blocks (pairs
    shorter than either end's cell clearance are clear without a walk through the grid)."""
    keep = np.uint8(255) ^ OCCLUDABLE
    for k in prange(pairs.shape[0]):
        if flags[k] & OCCLUDABLE:
            a, b = pairs[k, 0], pairs[k, 1]
            ca = _cell_of(pos[a, 1], y0, cell, ny) * nx + _cell_of(pos[a, 0], x0, cell, nx)
            cb = _cell_of(pos[b, 1], y0, cell, ny) * nx + _cell_of(pos[b, 0], x0, cell, nx)
            if dist[k] <= clearance[ca] or dist[k] <= clearance[cb]:
                continue
            if _blocked(pos[a, 0], pos[a, 1], pos[b, 0], pos[b, 1], x0, y0, cell, nx, ny,
                        cell_start, cell_edges, edges, wall):
                flags[k] &= keep
