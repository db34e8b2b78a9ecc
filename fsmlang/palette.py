"""The LED palette that states light and the camera sees.

A colour is an index into ``COLOURS``; the runtime stores one ``int8`` per robot. ``black`` is an
LED that is off: the omnidirectional camera does not see it (as in ARGoS). The two landmarks the
camera can see besides robots, the arena's goal marker and nest beacon, get indices after the
robot colours so a camera blob's colour is always one small integer.

The names follow the paper's Fig. 5 (exploring black, return-to-nest cyan, subgoal red,
optimisation-1 blue, optimisation-2 red-yellow, goal founder dashed magenta, recovery magenta,
decision making intense magenta, resting white).
"""

from __future__ import annotations

# name -> RGB used for pictures (the replay, graph node fills); order fixes the index.
COLOURS: dict[str, tuple[int, int, int]] = {
    "black": (0, 0, 0),
    "white": (255, 255, 255),
    "red": (230, 30, 30),
    "green": (40, 170, 60),
    "blue": (40, 80, 230),
    "cyan": (0, 200, 220),
    "magenta": (210, 0, 210),
    "yellow": (245, 210, 0),
    "orange": (255, 140, 0),
    "red_yellow": (240, 110, 20),
    "dashed_magenta": (190, 60, 190),
    "intense_magenta": (255, 0, 170),
}

LANDMARKS: dict[str, tuple[int, int, int]] = {
    "goal": (255, 105, 180),  # the pink goal point of the paper's Fig. 3
    "nest": (70, 110, 255),  # the nest beacon; the paper: "the nest (represented by the blue color)"
}

COLOUR_INDEX: dict[str, int] = {name: i for i, name in enumerate(COLOURS)}
TARGET_INDEX: dict[str, int] = {**COLOUR_INDEX, **{n: len(COLOURS) + i for i, n in enumerate(LANDMARKS)}}
OFF = COLOUR_INDEX["black"]
GOAL = TARGET_INDEX["goal"]
NEST = TARGET_INDEX["nest"]


def rgb(name: str) -> tuple[int, int, int]:
    return COLOURS.get(name) or LANDMARKS[name]


def is_dark(name: str) -> bool:
    """Whether white text reads better than black on this colour (perceived luminance)."""
    r, g, b = rgb(name)
    return 0.299 * r + 0.587 * g + 0.114 * b < 128


def hex_colour(name: str) -> str:
    r, g, b = rgb(name)
    return f"#{r:02x}{g:02x}{b:02x}"
