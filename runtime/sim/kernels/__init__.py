"""Compiled kernels: the per-pair and per-ray loops numpy cannot express without Python.

* :class:`EdgeGrid` buckets line segments (obstacle edges and outer walls) into a uniform grid;
  :func:`segments_clear` walks each query segment through the grid cells it crosses
  (Amanatides & Woo's traversal) and tests only the edges listed there: line of sight.
* :func:`proximity_edges` / :func:`proximity_robots`: the foot-bot's 24 proximity rays against
  the edges near each robot and against neighbouring robot discs.
* :func:`neighbour_pairs`: the robots' neighbour pairs from a cell list (its points bucketed
  by :func:`group_by_key`, the counting sort that also groups robots by state);
  :func:`classify_pairs` / :func:`occlude_pairs`: their distances and flag bits;
  :func:`pair_csr` turns them into receiver-major arrays sorted by range within each receiver
  (camera blobs and range-and-bearing messages), bearings included;
  :func:`camera_from_messages` picks the camera's blobs out of the messages when those hold them.
* :func:`light_kernel`, :func:`proximity_readings`: the light and proximity sensor models.
* ``seg_*``: reductions over those receiver segments, for the primitives.
* :func:`normalised`, :func:`diffuse`, :func:`near_messages`, :func:`static_proximity`,
  :func:`around`: the per-robot arithmetic of motion primitives (``diffuse``, the Bug-style
  ``toward_light_around``), in the same floating-point operations as their numpy form: the
  transcendental functions and the ray sums (matrix products) stay in numpy, whose SIMD loops
  and BLAS may round differently from a scalar loop.

All kernels are ``numba.njit(cache=True)``: the first call in a fresh checkout compiles (a few
seconds), later processes load the cached machine code. Kernels with a ``prange`` loop exist
twice (see :func:`_threaded`): threads pay off only for big swarms. Parallel loops write
disjoint outputs only, so results do not depend on the thread count.

One module per subject: ``threads``, ``geometry``, ``proximity``, ``pairs``, ``messages``, ``light``, ``segments``, ``navigation``.
"""

from __future__ import annotations

from runtime.sim.kernels.geometry import EdgeGrid, segments_clear
from runtime.sim.kernels.light import light_kernel
from runtime.sim.kernels.messages import (
    CsrBuffers,
    buckets_for,
    camera_from_messages,
    message_bearings,
    message_bearings_at,
    near_messages,
    pair_csr,
)
from runtime.sim.kernels.navigation import around, diffuse, light_lean, normalised
from runtime.sim.kernels.pairs import (
    OCCLUDABLE,
    RAB_BIT,
    SEES,
    SEES_IJ,
    SEES_JI,
    TOUCH_BIT,
    classify_pairs,
    group_by_key,
    neighbour_pairs,
    occlude_pairs,
)
from runtime.sim.kernels.proximity import (
    N_RAYS,
    RAY_OFFSET,
    RAY_SPACING,
    proximity_edges,
    proximity_readings,
    proximity_robots,
    static_proximity,
)
from runtime.sim.kernels.segments import (
    seg_any_bits,
    seg_count,
    seg_first,
    seg_first_value,
    seg_max,
    seg_repel,
)
from runtime.sim.kernels.threads import PARALLEL_MIN_PAIRS, PARALLEL_MIN_ROBOTS

__all__ = ["CsrBuffers", "EdgeGrid", "N_RAYS", "OCCLUDABLE", "PARALLEL_MIN_PAIRS", "PARALLEL_MIN_ROBOTS", "RAB_BIT", "RAY_OFFSET", "RAY_SPACING", "SEES", "SEES_IJ", "SEES_JI", "TOUCH_BIT", "around", "buckets_for", "camera_from_messages", "classify_pairs", "diffuse", "group_by_key", "light_kernel", "light_lean", "message_bearings", "message_bearings_at", "near_messages", "neighbour_pairs", "normalised", "occlude_pairs", "pair_csr", "proximity_edges", "proximity_readings", "proximity_robots", "seg_any_bits", "seg_count", "seg_first", "seg_first_value", "seg_max", "seg_repel", "segments_clear", "static_proximity"]
