"""``seg_*``: reductions over the receiver segments of the message arrays, for the primitives.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def seg_first(start, mask):
    """Per segment, the index of the first entry where ``mask`` holds (-1 when none)."""
    n = start.shape[0] - 1
    out = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                out[i] = p
                break
    return out


@numba.njit(cache=True)
def seg_first_value(start, mask, values, empty):
    """Per segment, ``values`` at the first entry where ``mask`` holds (``empty`` when none)."""
    n = start.shape[0] - 1
    out = np.full(n, empty, dtype=np.float64)
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                out[i] = values[p]
                break
    return out


@numba.njit(cache=True)
def seg_count(start, mask):
    n = start.shape[0] - 1
    out = np.zeros(n, dtype=np.int64)
    for i in range(n):
        c = 0
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                c += 1
        out[i] = c
    return out


@numba.njit(cache=True)
def seg_any_bits(start, bits, target, distance, within):
    """Per segment, whether an entry's ``bits`` share a bit with ``target`` at a ``distance``
    of at most ``within``."""
    n = start.shape[0] - 1
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if bits[p] & target and distance[p] <= within:
                out[i] = True
                break
    return out


@numba.njit(cache=True)
def seg_max(start, values, mask, empty):
    """Per segment, the largest ``values[p]`` where ``mask[p]`` (``empty`` when none)."""
    n = start.shape[0] - 1
    out = np.full(n, empty, dtype=np.float64)
    for i in range(n):
        found = False
        best = -np.inf
        for p in range(start[i], start[i + 1]):
            if mask[p] and (not found or values[p] > best):
                best = values[p]
                found = True
        if found:
            out[i] = best
    return out


@numba.njit(cache=True)
def seg_repel(start, mask, bearing):
    """Per segment, the sum of unit vectors pointing away from each masked entry's bearing."""
    n = start.shape[0] - 1
    out = np.zeros((n, 2), dtype=np.float64)
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                out[i, 0] -= math.cos(bearing[p])
                out[i, 1] -= math.sin(bearing[p])
    return out


@numba.njit(cache=True)
def seg_sum(start, values, mask):
    """Per segment, the sum of ``values[p]`` where ``mask[p]`` (0 when none), in entry order."""
    n = start.shape[0] - 1
    out = np.zeros(n, dtype=np.float64)
    for i in range(n):
        total = 0.0
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                total += values[p]
        out[i] = total
    return out


@numba.njit(cache=True)
def seg_sum_vectors(start, x, y, mask):
    """Per segment, the sums of ``x[p]`` and ``y[p]`` where ``mask[p]``: (N, 2)."""
    n = start.shape[0] - 1
    out = np.zeros((n, 2), dtype=np.float64)
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            if mask[p]:
                out[i, 0] += x[p]
                out[i, 1] += y[p]
    return out
