"""The floor as the foot-bot's motor-ground sensors read it (ARGoS ``footbot_motor_ground``).

The floor's grey level at a point (0 black .. 1 white): white (1.0) where nothing is drawn; the
arena's floor patches bottom to top (:meth:`runtime.sim.arena.Arena.floor_patches`: the nest,
0.5 by default like ARGoS's GRAY50 nest, then the ``[[floor]]`` patches in order, a later one
over an earlier one); on top, the items lying on the floor, each in its kind's grey (black by
default, as ARGoS draws its food; where several overlap, the one whose centre is nearest).

Four sensors sit under the robot at ``GROUND_SENSORS`` in its frame (x ahead, y left; metres),
in ARGoS's order: (+0.063, +0.0116), (-0.063, +0.0116), (-0.063, -0.0116), (+0.063, -0.0116),
that is front-left, back-left, back-right, front-right. Each reads the grey level under it (ARGoS
reads the floor's colour as grey, ``0.299 R + 0.587 G + 0.114 B``, over 255; no noise).
"""

from __future__ import annotations

import numpy as np
import shapely

from runtime.sim.arena import FLOOR_GREY
from runtime.sim.items import containing

MANY = 16  # patches beyond which the floor is looked up through an STRtree
GROUND_SENSORS = np.array([[0.063, 0.0116], [-0.063, 0.0116], [-0.063, -0.0116], [0.063, -0.0116]])


class Floor:
    """The grey level of an arena's floor (see the module docstring)."""

    def __init__(self, arena):
        self.patches = arena.floor_patches()
        self.greys = np.array([patch.grey for patch in self.patches], dtype=np.float64)
        self.tree = None
        if len(self.patches) > MANY:  # a tiled floor: the patches' boxes in a spatial index
            shapes = [patch.shape for patch in self.patches]
            self.tree = shapely.STRtree([shapely.box(*shape.bounds) for shape in shapes])
            self.rects = np.array([shape.rect or (np.nan,) * 4 for shape in shapes], dtype=np.float64)
            self.circles = np.array([shape.circle or (np.nan,) * 3 for shape in shapes], dtype=np.float64)

    def grey(self, xy, items=None) -> np.ndarray:
        """The grey level at points ``xy`` (shape (..., 2)); ``items``: the items on the floor as
        :meth:`runtime.sim.items.Items.on_floor` gives them, or None."""
        xy = np.asarray(xy, dtype=np.float64)
        out = np.full(xy.shape[:-1], FLOOR_GREY)
        if self.tree is not None:
            flat, top = out.reshape(-1), self._top(xy.reshape(-1, 2))
            flat[top >= 0] = self.greys[top[top >= 0]]
            out = flat.reshape(out.shape)
        else:
            for patch in self.patches:
                out[patch.shape.contains(xy)] = patch.grey
        if items is not None and len(items[0]):
            centres, radii, grey = items
            flat = out.reshape(-1)
            j = containing(xy.reshape(-1, 2), centres, radii)
            flat[j >= 0] = grey[j[j >= 0]]
            out = flat.reshape(out.shape)
        return out


    def _top(self, xy: np.ndarray) -> np.ndarray:
        """For each point, the index of the topmost patch that holds it (-1: none), exactly as
        :meth:`Shape.contains` decides: the index narrows the candidates to the patches whose
        box holds the point; rectangles and discs are then tested at once, polygons each."""
        point, patch = self.tree.query(shapely.points(xy), predicate="intersects")
        x, y = xy[point, 0], xy[point, 1]
        inside = np.zeros(len(point), dtype=bool)
        r = self.rects[patch]
        is_rect = ~np.isnan(r[:, 0])
        inside[is_rect] = ((x > r[:, 0]) & (x < r[:, 2]) & (y > r[:, 1]) & (y < r[:, 3]))[is_rect]
        c = self.circles[patch]
        is_disc = ~np.isnan(c[:, 0])
        inside[is_disc] = ((x - c[:, 0]) ** 2 + (y - c[:, 1]) ** 2 < c[:, 2] * c[:, 2])[is_disc]
        other = ~(is_rect | is_disc)
        for j in np.unique(patch[other]):
            sel = other & (patch == j)
            inside[sel] = self.patches[j].shape.contains(xy[point[sel]])
        top = np.full(len(xy), -1)
        np.maximum.at(top, point[inside], patch[inside])  # a later patch lies over an earlier one
        return top


def ground_points(position, heading) -> np.ndarray:
    """``(N, 4, 2)``: where each robot's four ground sensors are, in the world frame."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    hd = np.asarray(heading, dtype=np.float64).reshape(-1)
    c, s = np.cos(hd)[:, None], np.sin(hd)[:, None]
    gx, gy = GROUND_SENSORS[:, 0][None, :], GROUND_SENSORS[:, 1][None, :]
    return np.stack([pos[:, 0:1] + c * gx - s * gy, pos[:, 1:2] + s * gx + c * gy], axis=-1)


def ground_readings(floor: Floor, position, heading, items=None) -> np.ndarray:
    """``(N, 4)``: each robot's four motor-ground readings (see the module docstring)."""
    return floor.grey(ground_points(position, heading), items)


__all__ = ["GROUND_SENSORS", "Floor", "ground_points", "ground_readings"]
