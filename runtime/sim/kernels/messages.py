"""Receiver-major messages: :func:`pair_csr` turns the pairs into arrays sorted by range within
each receiver (camera blobs and range-and-bearing messages), bearings included;
:func:`camera_from_messages` picks the camera's blobs out of the messages when those hold them.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from runtime.sim.kernels.threads import PARALLEL_MIN_PAIRS, PARALLEL_MIN_ROBOTS, _threaded


@numba.njit(cache=True, inline="always")
def _before(ra, sa, rb, sb):
    return ra < rb or (ra == rb and sa < sb)


@numba.njit(cache=True)
def _sort_segment(rng_, snd, ang, a, b, with_angles):
    """Insertion sort of entries ``a:b`` by (range, sender), moving the arrays together (``ang``
    too when ``with_angles``): near-linear on the distance-bucketed segments :func:`pair_csr`
    fills."""
    g = 0.0
    for q in range(a + 1, b):
        r, s = rng_[q], snd[q]
        if not _before(r, s, rng_[q - 1], snd[q - 1]):
            continue  # in place already (most entries, one per range bucket)
        if with_angles:
            g = ang[q]
        p = q
        while p > a and _before(r, s, rng_[p - 1], snd[p - 1]):
            rng_[p] = rng_[p - 1]
            snd[p] = snd[p - 1]
            if with_angles:
                ang[p] = ang[p - 1]
            p -= 1
        rng_[p], snd[p] = r, s
        if with_angles:
            ang[p] = g


@numba.njit(cache=True, inline="always")
def _range(dist, noise, q, use_noise):
    return max(0.0, dist + noise[q]) if use_noise else dist


@numba.njit(cache=True, inline="always")
def _slot(r, rr, n_buckets, scale):
    # a range past the last bucket, infinite or NaN lands in the last bucket: never an index
    # out of bounds, whatever the value
    x = rr * scale
    b = int(x) if 0.0 <= x < n_buckets else n_buckets - 1
    return r * n_buckets + b


@_threaded(0, PARALLEL_MIN_PAIRS)
def pair_csr(pairs, dist, ang, flags, bit_ij, bit_ji, drop, noise, x_recv, x_send, x_dist,
             x_ang, n, heading, n_buckets, limit, buf):
    """Directed entries grouped by receiver and sorted by (range, sender) within each.

    From each unordered pair ``k = (i, j)``: ``i <- j`` when ``flags[k] & bit_ij`` and
    ``j <- i`` when ``flags[k] & bit_ji``, unless ``drop[2k]`` / ``drop[2k+1]`` (when ``drop``
    is not empty); ``noise`` (empty or ``(2P,)``, same indexing) is added to the range, clipped
    at 0. ``x_*`` are extra entries (the camera's landmarks). Ranges are ``<= limit``.

    With ``ang`` empty no bearings are made (the returned bearing array is empty).

    A counting sort by (receiver, range bucket) -- ``n_buckets`` buckets of ``limit /
    n_buckets`` -- places the entries in pair order (the cell list's, which keeps the writes
    local), leaving an insertion sort little to do. Returns ``start (n+1)``, ``receiver``,
    ``sender`` (int32), ``range`` and ``bearing`` (receiver's frame, (-pi, pi]): views of the
    arrays ``buf`` (:meth:`CsrBuffers.get`) lends, which must be large enough."""
    p_total = pairs.shape[0]
    use_drop = drop.shape[0] > 0
    use_noise = noise.shape[0] > 0
    with_angles = ang.shape[0] > 0
    nb = n * n_buckets
    scale = n_buckets / limit
    cnt = buf[0][:nb + 1]
    cnt[:] = 0
    # each directed entry's (receiver, bucket) slot, -1 for none: counted here, filled below
    slot = buf[1][:2 * p_total]
    for k in range(p_total):
        f = flags[k]
        q = -1
        if f & bit_ij and not (use_drop and drop[2 * k]):
            q = _slot(pairs[k, 0], _range(dist[k], noise, 2 * k, use_noise), n_buckets, scale)
            cnt[q + 1] += 1
        slot[2 * k] = q
        q = -1
        if f & bit_ji and not (use_drop and drop[2 * k + 1]):
            q = _slot(pairs[k, 1], _range(dist[k], noise, 2 * k + 1, use_noise), n_buckets,
                      scale)
            cnt[q + 1] += 1
        slot[2 * k + 1] = q
    for k in range(x_recv.shape[0]):
        cnt[_slot(x_recv[k], x_dist[k], n_buckets, scale) + 1] += 1
    for q in range(nb):
        cnt[q + 1] += cnt[q]
    m = cnt[nb]
    start = buf[2][:n + 1]
    for r in range(n):
        start[r] = cnt[r * n_buckets]
    start[n] = m
    o_send = buf[4][:m]
    o_range = buf[5][:m]
    o_ang = buf[6][:m if with_angles else 0]
    for k in range(p_total):
        q = slot[2 * k]
        if q >= 0:
            rr = _range(dist[k], noise, 2 * k, use_noise)
            p = cnt[q]
            cnt[q] += 1
            o_send[p] = pairs[k, 1]
            o_range[p] = rr
            if with_angles:
                o_ang[p] = ang[k]
        q = slot[2 * k + 1]
        if q >= 0:
            rr = _range(dist[k], noise, 2 * k + 1, use_noise)
            p = cnt[q]
            cnt[q] += 1
            o_send[p] = pairs[k, 0]
            o_range[p] = rr
            if with_angles:
                o_ang[p] = ang[k] + math.pi
    for k in range(x_recv.shape[0]):
        q = _slot(x_recv[k], x_dist[k], n_buckets, scale)
        p = cnt[q]
        cnt[q] += 1
        o_send[p] = x_send[k]
        o_range[p] = x_dist[k]
        if with_angles:
            o_ang[p] = x_ang[k]
    o_recv = buf[3][:m]
    for r in prange(n):
        a, b = start[r], start[r + 1]
        if b - a > 1:
            _sort_segment(o_range, o_send, o_ang, a, b, with_angles)
        h = heading[r]
        for p in range(a, b):
            o_recv[p] = r
            if with_angles:
                o_ang[p] = _in_frame(o_ang[p], h)
    return start, o_recv, o_send, o_range, o_ang


@numba.njit(cache=True, inline="always")
def _in_frame(world_angle, heading):
    """A world-frame angle within (-2 pi, 2 pi) in the frame of a robot with ``heading``,
    wrapped to (-pi, pi]."""
    x = world_angle - heading  # within (-3 pi, 3 pi)
    while x > math.pi:
        x -= 2.0 * math.pi
    while x <= -math.pi:
        x += 2.0 * math.pi
    return x


@_threaded(0, PARALLEL_MIN_ROBOTS)
def message_bearings(pos, heading, start, sender):
    """Each message's bearing in its receiver's frame: the same bits :func:`pair_csr` gives
    from :func:`classify_pairs`' angle of the pair (lower index first, so the angle is from
    the lower-numbered robot to the other, plus pi for the message that robot receives)."""
    n = start.shape[0] - 1
    out = np.empty(sender.shape[0], dtype=np.float64)
    for r in prange(n):
        for p in range(start[r], start[r + 1]):
            out[p] = _bearing(pos, heading, r, sender[p])
    return out


@numba.njit(cache=True, inline="always")
def _bearing(pos, heading, r, s):
    """Robot ``s``'s bearing in robot ``r``'s frame, as :func:`message_bearings` makes it."""
    if r < s:
        world = math.atan2(pos[s, 1] - pos[r, 1], pos[s, 0] - pos[r, 0])
    else:
        world = math.atan2(pos[r, 1] - pos[s, 1], pos[r, 0] - pos[s, 0]) + math.pi
    return _in_frame(world, heading[r])


@numba.njit(cache=True)
def message_bearings_at(pos, heading, receiver, sender, rows):
    """The bearings of the messages ``rows`` alone (the same bits as :func:`message_bearings`):
    a primitive that reads the bearing of one message per robot needs no more."""
    out = np.empty(rows.shape[0], dtype=np.float64)
    for q in range(rows.shape[0]):
        p = rows[q]
        out[q] = _bearing(pos, heading, receiver[p], sender[p])
    return out


@numba.njit(cache=True)
def camera_from_messages(m_start, m_send, m_range, lit, camera_range, pos, heading, x_recv,
                         x_send, x_dist, x_ang):
    """The camera's blobs as :func:`pair_csr` makes them, from the range-and-bearing messages
    when every pair the camera sees also sends (no drops, no range noise, the camera's range
    within the messages'): the lit senders within ``camera_range`` (a prefix of each
    receiver's messages, nearest first) in the messages' (range, sender) order, merged with
    the extra entries ``x_*`` (the landmarks). The robots' bearings are those of
    :func:`message_bearings`. Returns ``start``, ``sender``, ``range``, ``bearing``."""
    n = m_start.shape[0] - 1
    x_start = np.zeros(n + 1, dtype=np.int64)
    for k in range(x_recv.shape[0]):
        x_start[x_recv[k] + 1] += 1
    for r in range(n):
        x_start[r + 1] += x_start[r]
    x_order = np.empty(x_recv.shape[0], dtype=np.int64)
    fill = x_start[:n].copy()
    for k in range(x_recv.shape[0]):
        x_order[fill[x_recv[k]]] = k
        fill[x_recv[k]] += 1
    start = np.empty(n + 1, dtype=np.int64)
    total = 0
    for r in range(n):
        start[r] = total
        for p in range(m_start[r], m_start[r + 1]):
            if not m_range[p] <= camera_range:  # nearest first: the rest are farther
                break
            if lit[m_send[p]]:
                total += 1
        total += x_start[r + 1] - x_start[r]
    start[n] = total
    o_send = np.empty(total, dtype=np.int32)
    o_range = np.empty(total, dtype=np.float64)
    o_ang = np.empty(total, dtype=np.float64)
    for r in range(n):
        a, b = x_start[r], x_start[r + 1]
        for q in range(a + 1, b):  # the receiver's few extra entries, by (range, sender)
            k = x_order[q]
            j = q
            while j > a and _before(x_dist[k], x_send[k], x_dist[x_order[j - 1]],
                                    x_send[x_order[j - 1]]):
                x_order[j] = x_order[j - 1]
                j -= 1
            x_order[j] = k
        h = heading[r]
        o = start[r]
        q = a
        for p in range(m_start[r], m_start[r + 1]):
            s = m_send[p]
            if not m_range[p] <= camera_range:
                break
            if not lit[s]:
                continue
            while q < b and _before(x_dist[x_order[q]], x_send[x_order[q]], m_range[p], s):
                k = x_order[q]
                o_send[o], o_range[o], o_ang[o] = x_send[k], x_dist[k], _in_frame(x_ang[k], h)
                o += 1
                q += 1
            o_send[o], o_range[o] = s, m_range[p]
            o += 1
        while q < b:
            k = x_order[q]
            o_send[o], o_range[o], o_ang[o] = x_send[k], x_dist[k], _in_frame(x_ang[k], h)
            o += 1
            q += 1
    # The robots' bearings: one atan2 per pair, for the entry of its lower-numbered robot and
    # (plus pi) for the other's, found by (range, sender) in that robot's sorted entries.
    done = np.zeros(total, dtype=np.bool_)
    for r in range(n):
        for o in range(start[r], start[r + 1]):
            s = o_send[o]
            if s >= n or done[o]:  # a landmark, or the other end of a pair already done
                continue
            if r < s:
                world = math.atan2(pos[s, 1] - pos[r, 1], pos[s, 0] - pos[r, 0])
                o_ang[o] = _in_frame(world, heading[r])
                q = _find(o_range, o_send, start[s], start[s + 1], o_range[o], r)
                if q >= 0:
                    o_ang[q] = _in_frame(world + math.pi, heading[s])
                    done[q] = True
            else:
                world = math.atan2(pos[r, 1] - pos[s, 1], pos[r, 0] - pos[s, 0]) + math.pi
                o_ang[o] = _in_frame(world, heading[r])
    return start, o_send, o_range, o_ang


@numba.njit(cache=True, inline="always")
def _find(rng_, snd, a, b, r, s):
    """The index of entry (range ``r``, sender ``s``) in ``a:b``, sorted by (range, sender);
    -1 when it is not there."""
    lo, hi = a, b
    while lo < hi:
        mid = (lo + hi) // 2
        if _before(rng_[mid], snd[mid], r, s):
            lo = mid + 1
        else:
            hi = mid
    return lo if lo < b and rng_[lo] == r and snd[lo] == s else -1


class CsrBuffers:
    """The arrays :func:`pair_csr` counts in and writes to, kept from tick to tick and grown
    by a quarter when too small. Fresh arrays cost a page fault per 4 KiB page every tick
    (about 4,600 a tick at 10,000 robots). Two sets alternate (``get`` hands out the other one
    each call): one tick's percepts still hold the views of the last."""

    _DTYPES = (np.int64, np.int32, np.int64, np.int32, np.int32, np.float64, np.float64)

    def __init__(self):
        self._sets = [[np.zeros(0, dt) for dt in self._DTYPES] for _ in range(2)]
        self._next = 0

    def get(self, n: int, n_buckets: int, pairs: int, extra: int, with_angles: bool) -> tuple:
        """Arrays for ``pairs`` unordered pairs and ``extra`` extra entries to ``n`` receivers."""
        arrays = self._sets[self._next]
        self._next ^= 1
        m = 2 * pairs + extra
        need = (n * n_buckets + 1, 2 * pairs, n + 1, m, m, m, m if with_angles else 0)
        for k, size in enumerate(need):
            if len(arrays[k]) < size:
                arrays[k] = np.empty(size + size // 4, self._DTYPES[k])
        return tuple(arrays)


def buckets_for(entries: int, n: int) -> int:
    """Range buckets per receiver for :func:`pair_csr`: about one entry per bucket (at most 64),
    which leaves the insertion sort hardly a move to make."""
    return int(min(64, max(1, entries // max(1, n))))


@numba.njit(cache=True)
def near_messages(msg_range, msg_receiver, msg_sender, pos, limit):
    """The messages ranged closer than ``limit``: their receivers (int64) and the offsets
    ``(K, 2)`` from receiver to sender."""
    k_total = 0
    for p in range(msg_range.shape[0]):
        if msg_range[p] < limit:
            k_total += 1
    rows = np.empty(k_total, dtype=np.int64)
    offset = np.empty((k_total, 2), dtype=np.float64)
    k = 0
    for p in range(msg_range.shape[0]):
        if msg_range[p] < limit:
            r, s = msg_receiver[p], msg_sender[p]
            rows[k] = r
            offset[k, 0] = pos[s, 0] - pos[r, 0]
            offset[k, 1] = pos[s, 1] - pos[r, 1]
            k += 1
    return rows, offset
