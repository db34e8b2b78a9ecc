"""Counter-based randomness: a draw is a pure function of (seed, stream, tick, key).

Nothing here holds state, so a robot's draws do not depend on which other robots were evaluated,
in which order, or in which process: the same ``(seed, stream, tick, robot)`` always gives the
same bits. Keys are chained through splitmix64's finaliser (Steele, Lea & Flood, "Fast
splittable pseudorandom number generators", OOPSLA 2014): the prefix (seed, stream, tick) on
Python ints, the keys in one compiled loop.

``stream`` separates independent uses (each ``chance``/``uniform``/``wander`` call site, packet
drops, range noise, start headings); ``key`` is usually a robot id, but any non-negative integer
works (the range-and-bearing model keys a draw by the ordered pair ``sender << 32 | receiver``).
"""

from __future__ import annotations

import numba
import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53
_MASK = 0xFFFFFFFFFFFFFFFF

# Streams the runtime itself uses; call sites in controllers get 31-bit keys from the builder,
# so the runtime's own streams sit far above them.
STREAM_HEADING = 1 << 40
STREAM_RAB_DROP = (1 << 40) + 1
STREAM_RAB_NOISE = (1 << 40) + 2
STREAM_ITEMS = (1 << 40) + 3  # item placements and respawns (runtime.sim.items)


def _u64(x) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype != np.uint64:
        # int64 -> uint64 keeps the bits (two's complement) for negative keys as well
        a = a.astype(np.int64, copy=False).astype(np.uint64) if a.dtype.kind in "iub" \
            else a.astype(np.uint64)
    return np.atleast_1d(a)


def _mix_int(z: int) -> int:
    """splitmix64's output function (bijective on uint64) on one Python int: the same bits as
    the compiled loop of :func:`_unit_draws` (which wraps modulo 2**64 by design)."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def _chain(h: int, x: int) -> int:
    return _mix_int(h ^ ((x + 0x9E3779B97F4A7C15) & _MASK))


def _prefix(seed: int, stream: int, tick: int, draw: int) -> int:
    """The hash of (seed, stream, tick, draw) that every key of a draw is mixed with."""
    h = _mix_int(((seed & _MASK) + 0x9E3779B97F4A7C15) & _MASK)
    h = _chain(h, stream & _MASK)
    h = _chain(h, tick & _MASK)
    if draw:
        h = _chain(h, draw & _MASK)
    return h


@numba.njit(cache=True)
def _unit_draws(h, keys):
    """Each key mixed with the prefix ``h`` (splitmix64's output function on uint64, wrapping),
    its top 53 bits as a float in [0, 1)."""
    out = np.empty(keys.shape[0], dtype=np.float64)
    for i in range(keys.shape[0]):
        z = h ^ (keys[i] * _GOLDEN + _GOLDEN)
        z = (z ^ (z >> _S30)) * _M1
        z = (z ^ (z >> _S27)) * _M2
        z = z ^ (z >> _S31)
        out[i] = np.float64(z >> _S11) * _TO_UNIT
    return out


def uniform01(seed: int, stream: int, tick: int, robots, draw: int = 0) -> np.ndarray:
    """Uniform ``float64`` in [0, 1) for each key, shaped like ``robots``."""
    k = _u64(robots)
    u = _unit_draws(np.uint64(_prefix(seed, stream, tick, draw)), np.ascontiguousarray(k).ravel())
    return u.reshape(k.shape)


def normal(seed: int, stream: int, tick: int, robots) -> np.ndarray:
    """Standard normal ``float64`` for each key (Box-Muller on two independent draws)."""
    u1 = uniform01(seed, stream, tick, robots, draw=1)
    u2 = uniform01(seed, stream, tick, robots, draw=2)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)
