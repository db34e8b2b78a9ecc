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
  :func:`around_light`: the per-robot arithmetic of motion primitives (``diffuse``, the Bug-style
  ``toward_light_around``), in the same floating-point operations as their numpy form: the
  transcendental functions and the ray sums (matrix products) stay in numpy, whose SIMD loops
  and BLAS may round differently from a scalar loop.

All kernels are ``numba.njit(cache=True)``: the first call in a fresh checkout compiles (a few
seconds), later processes load the cached machine code. Kernels with a ``prange`` loop exist
twice (see :func:`_threaded`): threads pay off only for big swarms. Parallel loops write
disjoint outputs only, so results do not depend on the thread count.
"""

from __future__ import annotations

import functools
import math
import types

import numba
import numpy as np
from numba import prange

# Loops shorter than these run on one thread: a parallel region costs a wake-up of the thread
# pool, and on a loaded machine a barrier waits for a descheduled thread (milliseconds).
PARALLEL_MIN_ROBOTS = 4096
PARALLEL_MIN_PAIRS = 65536


def _threaded(size_arg: int, min_size: int):
    """Compile a ``prange`` kernel twice, threaded and serial (``prange`` as ``range``), and
    call the threaded one only when ``args[size_arg]`` has at least ``min_size`` rows and numba
    has more than one thread. Both give the same bits."""

    def wrap(fn):
        serial_py = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_serial",
                                       fn.__defaults__, fn.__closure__)
        serial_py.__qualname__ = fn.__qualname__ + "_serial"
        serial_py.__module__ = fn.__module__
        serial = numba.njit(cache=True)(serial_py)
        threaded = numba.njit(cache=True, parallel=True)(fn)

        @functools.wraps(fn)
        def call(*args):
            if args[size_arg].shape[0] >= min_size and numba.get_num_threads() > 1:
                return threaded(*args)
            return serial(*args)

        call.serial, call.threaded = serial, threaded
        return call

    return wrap


N_RAYS = 24
RAY_SPACING = 2.0 * math.pi / N_RAYS
RAY_OFFSET = 0.5 * RAY_SPACING  # ARGoS: sensor 0 sits half a spacing left of straight ahead


# --------------------------------------------------------------------------- the edge grid


class EdgeGrid:
    """Edges ``(E, 4)`` (x0, y0, x1, y1) bucketed in square cells of side ``cell``.

    ``wall[e]`` marks the outer walls: they stop proximity rays but are skipped by line of sight
    (nothing inside the arena can be hidden behind the arena's own boundary)."""

    def __init__(self, edges: np.ndarray, wall: np.ndarray, bounds: tuple[float, float, float, float],
                 cell: float = 0.5):
        # private writable copies: one compiled signature whatever the caller's flags
        edges = np.array(edges, dtype=np.float64, order="C").reshape(-1, 4)
        self.edges = edges
        self.wall = np.array(wall, dtype=np.bool_, order="C")
        self.has_occluders = bool(np.any(~self.wall))
        x0, y0, x1, y1 = bounds
        margin = cell
        self.x0, self.y0 = float(x0 - margin), float(y0 - margin)
        self.cell = float(cell)
        self.nx = max(1, int(math.ceil((x1 - x0 + 2 * margin) / cell)))
        self.ny = max(1, int(math.ceil((y1 - y0 + 2 * margin) / cell)))
        self.cell_start, self.cell_edges = _bucket(edges, self.x0, self.y0, self.cell,
                                                   self.nx, self.ny)
        self.clearance = _clearance(edges, self.wall, self.x0, self.y0, self.cell, self.nx,
                                    self.ny)

    @property
    def args(self):
        """The grid as the line-of-sight kernels take it."""
        return (self.x0, self.y0, self.cell, self.nx, self.ny, self.cell_start, self.cell_edges,
                self.edges, self.wall, self.clearance)


def _bucket(edges, x0, y0, cell, nx, ny):
    """Cells overlapped by each edge's bounding box, as CSR (conservative, exact enough)."""
    if len(edges) == 0:
        return np.zeros(nx * ny + 1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    ex0 = np.minimum(edges[:, 0], edges[:, 2])
    ex1 = np.maximum(edges[:, 0], edges[:, 2])
    ey0 = np.minimum(edges[:, 1], edges[:, 3])
    ey1 = np.maximum(edges[:, 1], edges[:, 3])
    ix0 = np.clip(np.floor((ex0 - x0) / cell).astype(np.int64), 0, nx - 1)
    ix1 = np.clip(np.floor((ex1 - x0) / cell).astype(np.int64), 0, nx - 1)
    iy0 = np.clip(np.floor((ey0 - y0) / cell).astype(np.int64), 0, ny - 1)
    iy1 = np.clip(np.floor((ey1 - y0) / cell).astype(np.int64), 0, ny - 1)
    cells, owners = [], []
    for e in range(len(edges)):
        gx, gy = np.meshgrid(np.arange(ix0[e], ix1[e] + 1), np.arange(iy0[e], iy1[e] + 1))
        c = (gy * nx + gx).ravel()
        cells.append(c)
        owners.append(np.full(len(c), e, dtype=np.int64))
    cells = np.concatenate(cells)
    owners = np.concatenate(owners)
    order = np.argsort(cells, kind="stable")
    cells, owners = cells[order], owners[order]
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.add.at(start, cells + 1, 1)
    return np.cumsum(start), np.ascontiguousarray(owners)


@numba.njit(cache=True)
def _clearance(edges, wall, x0, y0, cell, nx, ny):
    """Per cell, a radius that no occluding edge comes within from any point of the cell
    (distance from the centre to the nearest edge, less half the cell's diagonal). A segment
    that starts in cell ``c`` and is no longer than ``clearance[c]`` cannot be blocked."""
    out = np.full(nx * ny, np.inf)
    half_diag = cell * math.sqrt(0.5)
    for gy in range(ny):
        for gx in range(nx):
            px, py = x0 + (gx + 0.5) * cell, y0 + (gy + 0.5) * cell
            best = np.inf
            for e in range(edges.shape[0]):
                if wall[e]:
                    continue
                ax, ay = edges[e, 0], edges[e, 1]
                sx, sy = edges[e, 2] - ax, edges[e, 3] - ay
                ll = sx * sx + sy * sy
                t = 0.0 if ll == 0.0 else ((px - ax) * sx + (py - ay) * sy) / ll
                t = min(1.0, max(0.0, t))
                qx, qy = ax + t * sx - px, ay + t * sy - py
                best = min(best, math.sqrt(qx * qx + qy * qy))
            out[gy * nx + gx] = max(0.0, best - half_diag)
    return out


# --------------------------------------------------------------------------- line of sight


@numba.njit(cache=True, inline="always")
def _crosses(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether segments AB and CD intersect (touching counts; collinear overlap does not)."""
    rx, ry = bx - ax, by - ay
    sx, sy = dx - cx, dy - cy
    den = rx * sy - ry * sx
    if den == 0.0:
        return False
    qx, qy = cx - ax, cy - ay
    t = (qx * sy - qy * sx) / den
    u = (qx * ry - qy * rx) / den
    return 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0


@numba.njit(cache=True)
def _cell_of(v, origin, cell, n):
    i = int(math.floor((v - origin) / cell))
    if i < 0:
        return 0
    if i >= n:
        return n - 1
    return i


@numba.njit(cache=True)
def _blocked(ax, ay, bx, by, x0, y0, cell, nx, ny, cell_start, cell_edges, edges, wall):
    fx, fy = (ax - x0) / cell, (ay - y0) / cell
    tx, ty = (bx - x0) / cell, (by - y0) / cell
    ix, iy = _cell_of(ax, x0, cell, nx), _cell_of(ay, y0, cell, ny)
    jx, jy = _cell_of(bx, x0, cell, nx), _cell_of(by, y0, cell, ny)
    ddx, ddy = tx - fx, ty - fy
    sx = 1 if ddx > 0 else -1
    sy = 1 if ddy > 0 else -1
    if ddx != 0.0:
        tmx = ((ix + (1 if sx > 0 else 0)) - fx) / ddx
        tdx = abs(1.0 / ddx)
    else:
        tmx, tdx = np.inf, np.inf
    if ddy != 0.0:
        tmy = ((iy + (1 if sy > 0 else 0)) - fy) / ddy
        tdy = abs(1.0 / ddy)
    else:
        tmy, tdy = np.inf, np.inf
    steps = abs(jx - ix) + abs(jy - iy)
    for _ in range(steps + 1):
        c = iy * nx + ix
        for k in range(cell_start[c], cell_start[c + 1]):
            e = cell_edges[k]
            if wall[e]:
                continue
            if _crosses(ax, ay, bx, by, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]):
                return True
        if tmx < tmy:
            ix += sx
            tmx += tdx
        else:
            iy += sy
            tmy += tdy
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            break
    return False


@_threaded(0, PARALLEL_MIN_ROBOTS)
def segments_clear(a, b, x0, y0, cell, nx, ny, cell_start, cell_edges, edges, wall, clearance):
    """For segments ``a[k] -> b[k]`` ``(K, 2)``: True where no obstacle edge crosses it."""
    k_total = a.shape[0]
    out = np.empty(k_total, dtype=np.bool_)
    for k in prange(k_total):
        ax, ay, bx, by = a[k, 0], a[k, 1], b[k, 0], b[k, 1]
        c = _cell_of(ay, y0, cell, ny) * nx + _cell_of(ax, x0, cell, nx)
        if math.hypot(bx - ax, by - ay) <= clearance[c]:
            out[k] = True
        else:
            out[k] = not _blocked(ax, ay, bx, by, x0, y0, cell, nx, ny, cell_start, cell_edges,
                                  edges, wall)
    return out


# --------------------------------------------------------------------------- proximity rays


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


# --------------------------------------------------------------------------- pair classification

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


# A cell's half stencil: itself, the cell to its right and the three above (each pair of
# neighbouring cells is visited once).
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
                        grown[:m] = out[:m]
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


# --------------------------------------------------------------------------- receiver-major CSR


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
    b = int(rr * scale)
    return r * n_buckets + (b if b < n_buckets else n_buckets - 1)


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
            s = sender[p]
            if r < s:
                world = math.atan2(pos[s, 1] - pos[r, 1], pos[s, 0] - pos[r, 0])
            else:
                world = math.atan2(pos[r, 1] - pos[s, 1], pos[r, 0] - pos[s, 0]) + math.pi
            out[p] = _in_frame(world, heading[r])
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


@_threaded(1, 2 * PARALLEL_MIN_PAIRS)
def gather_rows(table, rows):
    """``table[rows]`` for a 2-D table, in parallel."""
    m = rows.shape[0]
    w = table.shape[1]
    out = np.empty((m, w), dtype=table.dtype)
    for p in prange(m):
        r = rows[p]
        for c in range(w):
            out[p, c] = table[r, c]
    return out


@numba.njit(cache=True)
def gather_column(table, column, rows):
    """``table[rows, column]`` for a 2-D table (numpy's fancy indexing casts int32 ``rows``
    to intp first, which costs more than the gather at a few thousand rows)."""
    out = np.empty(rows.shape[0], dtype=table.dtype)
    for p in range(rows.shape[0]):
        out[p] = table[rows[p], column]
    return out


# --------------------------------------------------------------------------- light, readings


@_threaded(0, PARALLEL_MIN_ROBOTS)
def light_kernel(pos, heading, lx, ly, intensity, paper_model, sensor_angles):
    """The 24 light readings per robot (formulas in :mod:`runtime.sensors`)."""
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


# --------------------------------------------------------------------------- segment reductions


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


# --------------------------------------------------------------------------- motion primitives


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


@numba.njit(cache=True, inline="always")
def _lean(tx, ty, fx, fy):
    """+1 where the field ``f`` leans along an obstacle toward ``t`` (the obstacle on the
    robot's left: side > 0 of ``around_light``), -1 the other way."""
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
def around_light(acc_x, acc_y, light_vector, light_sum, sign, side, fresh, update, following,
                 hit, lost, lean, blocked_cos, margin, lost_ticks, turn_x, turn_y):
    """The boundary-following rule of ``runtime.primitives._around_light``, robot by robot.
    ``acc_*``: the static proximity's ray sums; ``fresh``: not a new state; ``following``,
    ``hit``, ``lost``, ``lean`` are the call site's state, moved on in place when ``update``
    (``lean``: the side the field leans toward along the obstacle where it was met, +1 left, -1
    right, followed where ``side`` is 0). ``turn_*``: the heading toward side ``s`` when the
    boundary is lost, at index 0 for ``s < 0`` and 1 for ``s > 0``. Returns the (N, 2)
    robot-frame vectors."""
    n = acc_x.shape[0]
    out = np.empty((n, 2), dtype=np.float64)
    for i in range(n):
        ax, ay = acc_x[i], acc_y[i]
        length = math.hypot(ax, ay)
        near = length > 0.0
        tx, ty = (ax / length, ay / length) if length > 1e-12 else (0.0, 0.0)
        fx, fy = sign * light_vector[i, 0], sign * light_vector[i, 1]
        blocked = near and tx * fx + ty * fy > blocked_cos
        if update:
            progress = sign * light_sum[i]
            f = following[i] and fresh[i]
            if not f and blocked:
                hit[i] = progress
                # the left-hand boundary direction (away from it turned left) along the field
                lean[i] = _lean(tx, ty, fx, fy)
                f = True
            lost[i] = lost[i] + 1 if f and not near else 0
            better = progress > hit[i] + margin * abs(hit[i])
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
