"""Line of sight: obstacle edges bucketed in a uniform grid, segments walked through it.

:class:`EdgeGrid` buckets line segments (obstacle edges and outer walls) into a uniform grid;
:func:`segments_clear` walks each query segment through the grid cells it crosses (Amanatides &
Woo's traversal) and tests only the edges listed there.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from runtime.sim.kernels.threads import PARALLEL_MIN_ROBOTS, _threaded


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
