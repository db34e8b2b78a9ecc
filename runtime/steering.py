"""ARGoS's wheel-turning mechanism: a heading vector in the robot's frame -> wheel speeds.

This is the controller-side steering of ARGoS's foot-bot examples (``SetWheelSpeedsFromVector``
in footbot_flocking / footbot_foraging), vectorised over robots. Each robot keeps a turning
mechanism, ``NO_TURN``, ``SOFT_TURN`` or ``HARD_TURN``, updated with hysteresis from the angle
``a = |angle(vector)|`` (in (-pi, pi]) in this order, each test seeing the previous one's result:

* ``HARD_TURN`` -> ``SOFT_TURN`` when ``a <= soft``;
* ``SOFT_TURN`` -> ``HARD_TURN`` when ``a > hard``, else -> ``NO_TURN`` when ``a <= no_turn``;
* ``NO_TURN`` -> ``HARD_TURN`` when ``a > hard``, else -> ``SOFT_TURN`` when ``a > no_turn``.

With ``base = min(|vector|, max_speed)``, the two speeds are ``NO_TURN``: ``(base, base)``;
``SOFT_TURN``: ``f = (hard - a) / hard``, ``(base * f, base * (2 - f))`` (ARGoS writes it
``base -/+ base * (1 - f)``); ``HARD_TURN``: ``(-max_speed, max_speed)``. The first speed goes to
the inner wheel: for a positive (leftward) angle ``left, right = s1, s2``, otherwise
``s2, s1``. The paper's Table I: hard 90 deg, soft 70 deg, no turn 10 deg, max speed 10 cm/s.

Speeds here are m/s (ARGoS's controllers use cm/s).
"""

from __future__ import annotations

import math

import numpy as np

NO_TURN, SOFT_TURN, HARD_TURN = 0, 1, 2

# The paper's Table I, in SI units.
HARD_TURN_ANGLE = math.radians(90.0)
SOFT_TURN_ANGLE = math.radians(70.0)
NO_TURN_ANGLE = math.radians(10.0)
MAX_SPEED = 0.10  # m/s (the table's "10 m/s" is ARGoS's 10 cm/s)


def wheel_speeds(vectors: np.ndarray, mechanism: np.ndarray, hard: float = HARD_TURN_ANGLE,
                 soft: float = SOFT_TURN_ANGLE, no_turn: float = NO_TURN_ANGLE,
                 max_speed: float = MAX_SPEED) -> np.ndarray:
    """Left and right wheel speeds ``(N, 2)`` in m/s for heading ``vectors`` ``(N, 2)`` given in
    each robot's frame (x ahead, y left). ``mechanism`` ``(N,)`` int8 holds each robot's turning
    state and is updated in place (start robots at ``NO_TURN``)."""
    v = np.asarray(vectors, dtype=np.float64).reshape(-1, 2)
    if mechanism.shape != (len(v),):
        raise ValueError(f"mechanism has shape {mechanism.shape}, expected ({len(v)},)")
    angle = np.arctan2(v[:, 1], v[:, 0])
    a = np.abs(angle)
    base = np.minimum(np.hypot(v[:, 0], v[:, 1]), max_speed)

    m = mechanism.astype(np.int8, copy=True)
    m[(m == HARD_TURN) & (a <= soft)] = SOFT_TURN
    s = m == SOFT_TURN
    m[s & (a > hard)] = HARD_TURN
    m[s & (a <= hard) & (a <= no_turn)] = NO_TURN
    z = m == NO_TURN
    m[z & (a > hard)] = HARD_TURN
    m[z & (a <= hard) & (a > no_turn)] = SOFT_TURN
    mechanism[...] = m

    factor = (hard - a) / hard
    s1 = np.where(m == SOFT_TURN, base * factor, base)
    s2 = np.where(m == SOFT_TURN, base * (2.0 - factor), base)
    hard_now = m == HARD_TURN
    s1[hard_now] = -max_speed
    s2[hard_now] = max_speed

    out = np.empty((len(v), 2), dtype=np.float64)
    left = angle > 0.0
    out[:, 0] = np.where(left, s1, s2)
    out[:, 1] = np.where(left, s2, s1)
    return out
