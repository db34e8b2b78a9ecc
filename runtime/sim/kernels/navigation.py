"""The per-robot arithmetic of motion primitives (``diffuse``, the Bug-style
``toward_light_around`` and ``go_to_around``), in the same floating-point operations as their numpy form: the
transcendental functions and the ray sums (matrix products) stay in numpy, whose SIMD loops and
BLAS may round differently from a scalar loop.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def normalised(v, min_length):
    """Unit vectors along the rows of ``v`` (N, 2); zero where the length is at most
    ``min_length``."""
    n = v.shape[0]
    out = np.zeros((n, 2), dtype=np.float64)
    for i in range(n):
        length = math.hypot(v[i, 0], v[i, 1])
        if length > min_length:
            out[i, 0], out[i, 1] = v[i, 0] / length, v[i, 1] / length
    return out


@numba.njit(cache=True)
def diffuse(acc, angle, straight_angle, delta):
    """``diffuse``'s vectors from the proximity readings' mean vector ``acc`` (N, 2) and its
    ``angle``: straight ahead when the way is clear, else away from the obstacles."""
    n = acc.shape[0]
    out = np.empty((n, 2), dtype=np.float64)
    for i in range(n):
        ax, ay = acc[i, 0], acc[i, 1]
        length = math.hypot(ax, ay)
        if abs(angle[i]) <= straight_angle and length < delta:
            out[i, 0], out[i, 1] = 1.0, 0.0
        else:
            ux, uy = (ax / length, ay / length) if length > 0.0 else (0.0, 0.0)
            out[i, 0], out[i, 1] = -ux, -uy
    return out


@numba.njit(cache=True, inline="always")
def _lean(tx, ty, fx, fy):
    """+1 where the field ``f`` leans along an obstacle toward ``t`` (the obstacle on the
    robot's left: side > 0 of ``around``), -1 the other way."""
    return 1.0 if ty * fx - tx * fy >= 0.0 else -1.0


@numba.njit(cache=True)
def light_lean(acc_x, acc_y, light_vector):
    """Per robot: ``_lean`` along the obstacle whose static proximity ray sums are ``acc_*``,
    for the light's field; 0 where the rays see none."""
    n = acc_x.shape[0]
    out = np.zeros(n, dtype=np.float64)
    for i in range(n):
        if acc_x[i] != 0.0 or acc_y[i] != 0.0:
            out[i] = _lean(acc_x[i], acc_y[i], light_vector[i, 0], light_vector[i, 1])
    return out


@numba.njit(cache=True)
def around(acc_x, acc_y, field, progress, sign, side, fresh, update, following,
           hit, lost, lean, blocked_cos, margin, lost_ticks, turn_x, turn_y):
    """The boundary-following rule of the Bug-style primitives (``runtime.sim.primitives._around``),
    robot by robot, along any field: ``field`` (N, 2), the robot-frame way to go, and
    ``progress`` (N,), how far along it the robot is (the light's sum; minus the distance to a
    point), both taken with ``sign`` (+1 along the field, -1 against it). ``acc_*``: the static
    proximity's ray sums; ``fresh``: not a new state; ``following``, ``hit``, ``lost``, ``lean``
    are the call site's state, moved on in place when ``update`` (``lean``: the side the field
    leans toward along the obstacle where it was met, +1 left, -1 right, followed where
    ``side`` is 0). ``turn_*``: the heading toward side ``s`` when the boundary is lost, at
    index 0 for ``s < 0`` and 1 for ``s > 0``. Returns the (N, 2) robot-frame vectors."""
    n = acc_x.shape[0]
    out = np.empty((n, 2), dtype=np.float64)
    for i in range(n):
        ax, ay = acc_x[i], acc_y[i]
        length = math.hypot(ax, ay)
        near = length > 0.0
        tx, ty = (ax / length, ay / length) if length > 1e-12 else (0.0, 0.0)
        fx, fy = sign * field[i, 0], sign * field[i, 1]
        blocked = near and tx * fx + ty * fy > blocked_cos
        if update:
            ahead = sign * progress[i]
            f = following[i] and fresh[i]
            if not f and blocked:
                hit[i] = ahead
                # the left-hand boundary direction (away from it turned left) along the field
                lean[i] = _lean(tx, ty, fx, fy)
                f = True
            lost[i] = lost[i] + 1 if f and not near else 0
            better = ahead > hit[i] + margin * abs(hit[i])
            if (better and not blocked) or lost[i] > lost_ticks:
                f = False
            following[i] = f
        if not following[i]:
            out[i, 0], out[i, 1] = fx, fy
        else:
            s = -1.0 if side[i] < 0 else (1.0 if side[i] > 0 else lean[i])
            if near:  # along the boundary: away from it, turned toward the side
                awx, awy = -tx, -ty
                out[i, 0], out[i, 1] = -s * awy, s * awx
            else:
                j = 0 if s < 0 else 1
                out[i, 0], out[i, 1] = turn_x[j], turn_y[j]
    return out
