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

from runtime.sim.arena import FLOOR_GREY
from runtime.sim.items import containing

GROUND_SENSORS = np.array([[0.063, 0.0116], [-0.063, 0.0116], [-0.063, -0.0116], [0.063, -0.0116]])


class Floor:
    """The grey level of an arena's floor (see the module docstring)."""

    def __init__(self, arena):
        self.patches = arena.floor_patches()

    def grey(self, xy, items=None) -> np.ndarray:
        """The grey level at points ``xy`` (shape (..., 2)); ``items``: the items on the floor as
        :meth:`runtime.sim.items.Items.on_floor` gives them, or None."""
        xy = np.asarray(xy, dtype=np.float64)
        out = np.full(xy.shape[:-1], FLOOR_GREY)
        for patch in self.patches:
            out[patch.shape.contains(xy)] = patch.grey
        if items is not None and len(items[0]):
            centres, radii, grey = items
            flat = out.reshape(-1)
            j = containing(xy.reshape(-1, 2), centres, radii)
            flat[j >= 0] = grey[j[j >= 0]]
            out = flat.reshape(out.shape)
        return out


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
