"""ARGoS's wheel-turning mechanism: a heading vector in the robot's frame -> wheel speeds.

This is the controller-side steering of ARGoS's foot-bot examples (``SetWheelSpeedsFromVector``
in footbot_flocking / footbot_foraging), vectorised over robots. Each robot keeps a turning
mechanism, ``NO_TURN``, ``SOFT_TURN`` or ``HARD_TURN``, updated with hysteresis from the angle
``a = |angle(vector)|`` (in (-pi, pi]) in this order, each test seeing the previous one's result:

* ``HARD_TURN`` -> ``SOFT_TURN`` when ``a <= soft``;
* ``SOFT_TURN`` -> ``HARD_TURN`` when ``a > hard``, else -> ``NO_TURN`` when ``a <= no_turn``;
* ``NO_TURN`` -> ``HARD_TURN`` when ``a > hard``, else -> ``SOFT_TURN`` when ``a > no_turn``.

With ``base = min(|vector|, max_speed)`` (the vector a velocity in m/s, as ARGoS reads a heading
vector), or ``base = max_speed * min(|vector|, 1)`` for the robots marked in ``fraction`` (the
vector a plain motion, whose length is the fraction of the maximum speed), the two speeds are ``NO_TURN``: ``(base, base)``;
``SOFT_TURN``: ``f = (hard - a) / hard``, ``(base * f, base * (2 - f))`` (ARGoS writes it
``base -/+ base * (1 - f)``); ``HARD_TURN``: ``(-max_speed, max_speed)``. The first speed goes to
the inner wheel: for a positive (leftward) angle ``left, right = s1, s2``, otherwise
``s2, s1``. The paper's Table I: hard 90 deg, soft 70 deg, no turn 10 deg, max speed 10 cm/s.

Speeds here are m/s (ARGoS's controllers use cm/s).
"""

from __future__ import annotations

import math

import numba
import numpy as np

NO_TURN, SOFT_TURN, HARD_TURN = 0, 1, 2

# The paper's Table I, in SI units.
HARD_TURN_ANGLE = math.radians(90.0)
SOFT_TURN_ANGLE = math.radians(70.0)
NO_TURN_ANGLE = math.radians(10.0)
MAX_SPEED = 0.10  # m/s (the table's "10 m/s" is ARGoS's 10 cm/s)


def wheel_speeds(vectors: np.ndarray, mechanism: np.ndarray, hard: float = HARD_TURN_ANGLE,
                 soft: float = SOFT_TURN_ANGLE, no_turn: float = NO_TURN_ANGLE,
                 max_speed: float = MAX_SPEED, fraction: np.ndarray | None = None) -> np.ndarray:
    """Left and right wheel speeds ``(N, 2)`` in m/s for heading ``vectors`` ``(N, 2)`` given in
    each robot's frame (x ahead, y left). ``mechanism`` ``(N,)`` int8 holds each robot's turning
    state and is updated in place (start robots at ``NO_TURN``). ``fraction`` ``(N,)`` bool marks
    the robots whose vector's length is a fraction of ``max_speed`` (None: none is). A vector
    with an undefined (NaN) component stands still."""
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 2)
    if mechanism.shape != (len(v),):
        raise ValueError(f"mechanism has shape {mechanism.shape}, expected ({len(v)},)")
    undefined = np.isnan(v).any(axis=1)
    if undefined.any():
        v = np.where(undefined[:, None], 0.0, v)
    angle = np.arctan2(v[:, 1], v[:, 0])
    length = np.hypot(v[:, 0], v[:, 1])
    base = np.minimum(length, max_speed)
    if fraction is not None:
        base = np.where(fraction, max_speed * np.minimum(length, 1.0), base)

    out = np.empty((len(v), 2), dtype=np.float64)
    _turn(angle, np.abs(angle), base, mechanism, hard, soft, no_turn, max_speed, out)
    return out


@numba.njit(cache=True)
def _turn(angle, a, base, mechanism, hard, soft, no_turn, max_speed, out):
    """The mechanism's update and the wheel speeds, robot by robot (see the module doc)."""
    for i in range(a.shape[0]):
        m = mechanism[i]
        if m == HARD_TURN and a[i] <= soft:
            m = SOFT_TURN
        if m == SOFT_TURN:
            if a[i] > hard:
                m = HARD_TURN
            elif a[i] <= no_turn:
                m = NO_TURN
        elif m == NO_TURN:
            if a[i] > hard:
                m = HARD_TURN
            elif a[i] > no_turn:
                m = SOFT_TURN
        mechanism[i] = m
        if m == HARD_TURN:
            s1, s2 = -max_speed, max_speed
        elif m == SOFT_TURN:
            factor = (hard - a[i]) / hard
            s1, s2 = base[i] * factor, base[i] * (2.0 - factor)
        else:
            s1, s2 = base[i], base[i]
        if angle[i] > 0.0:  # the first speed goes to the inner wheel
            out[i, 0], out[i, 1] = s1, s2
        else:
            out[i, 0], out[i, 1] = s2, s1
