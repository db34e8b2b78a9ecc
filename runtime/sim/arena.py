"""Arenas: the worlds robots run in, described by small TOML files.

Coordinates are metres, origin at the lower-left corner, x to the right, y up. The outer walls
are implicit: they run along the four sides of the ``size`` rectangle.

Arena file reference (``arenas/<name>.toml``)::

    name = "obstacle1"                  # required, a short identifier
    description = "one box mid-arena"   # optional free text
    size = [8.0, 4.0]                   # required: width, height (m)
    goal = [6.6, 3.2]                   # optional: the goal marker (camera-visible; a robot
                                        #   detects it within 30 cm); path metrics need it
    # top-level keys (name, description, size, goal) go before the first [table]

    [nest]                              # optional: the region `on_nest` means
    rect = [0.2, 0.5, 2.2, 3.5]         #   [x_min, y_min, x_max, y_max] ...
    # polygon = [[0.2, 0.5], [2.2, 0.5], [2.2, 3.5], [0.2, 3.5]]   # ... or a polygon
    grey = 0.5                          #   its floor, as the ground sensor reads it (default
                                        #   0.5, ARGoS's GRAY50 nest; the floor is white, 1.0)

    [light]                             # optional table: one light ...
    position = [1.2, 2.0]               #   default: the nest centroid (the light hangs above it)
    intensity = 3.0                     #   default 3.0, must be > 0
    # [[light]] ... or several (an array of tables); readings add up over the lights. With
    # neither, an arena with a nest has one light above the nest centroid, one without none.

    [start]                             # optional: where robots are placed; default: the nest,
    rect = [0.3, 0.6, 2.1, 3.4]         #   or the whole floor without one; rect or polygon

    [[obstacle]]                        # zero or more; each one rect, polygon or circle
    rect = [3.6, 0.8, 4.4, 4.0]
    [[obstacle]]
    polygon = [[5, 0], [6, 0], [6, 2], [5.5, 2], [5.5, 0.5], [5, 0.5]]   # an L
    [[obstacle]]
    circle = [7.0, 3.0, 0.25]           # a cylinder: [x, y, radius] (a 64-gon to every sensor)

    [[floor]]                           # zero or more floor patches, drawn in order (later on
    circle = [2.0, 2.0, 0.5]            #   top, the nest under them all): rect, polygon or
    grey = 0.0                          #   circle = [x, y, radius]; grey 0 (black) .. 1 (white)
    # colour = "red"                    #   or a colour (a palette name or "#rrggbb"), read as
                                        #   its grey level (0.299 R + 0.587 G + 0.114 B) / 255

    [[items]]                           # zero or more kinds of objects on the floor: discs
    name = "food"                       #   required, an identifier (the summary's key)
    radius = 0.1                        #   required (m); a robot picks one up when its centre
                                        #   is on it (closer than the radius to its centre)
    count = 15                          #   this many, placed at random in the region ...
    rect = [1.1, 0.3, 3.7, 3.7]         #   (rect, polygon or circle; clear of obstacles)
    # positions = [[1, 1], [2, 3]]      #   ... or at these points (with a region, respawns
                                        #   go there; without, back to the item's own point)
    on_delivery = "respawn"             #   dropped in the nest: "respawn" in the region, or
                                        #   "gone"; dropped elsewhere it lies where it fell
    grey = 0.0                          #   the floor under an item (default 0, black, as
                                        #   ARGoS draws its food), or colour = ...
    auto = false                        #   true: the world picks up and drops as ARGoS's
                                        #   foraging loop functions do (see runtime.sim.items)

Polygons are lists of ``[x, y]`` vertices in either winding, open or closed (a repeated first
vertex is dropped), at least three distinct points, and must be simple (no self-intersection).
Numbers may be written as integers, and must be finite; coordinates within ±1,000 km (anything
further is refused before the checks that shapes lie inside the arena). Unknown keys are errors.

Errors are :class:`ArenaError` with the file, a dotted field path (arrays counted from 0:
``obstacle[2].polygon`` is the third ``[[obstacle]]``), a message and a hint. Loading checks:
TOML syntax (with line and column), missing/unknown/mistyped keys, polygon validity, nest/start/
obstacles/lights/goal/floor patches/item regions inside the arena, the start area not
overlapping an obstacle, item positions and regions clear of obstacles, item names unique, and,
when there is a goal: the goal at least a foot-bot radius from every obstacle and wall, the
start centroid in the free space of a foot-bot, and the goal reachable from the start centroid
by a foot-bot (the free space eroded by ``FOOTBOT_RADIUS`` connects them).

Inflation (:meth:`Arena.free_space` with ``inflate > 0``) buffers the obstacles with round joins
and ``QUAD_SEGS`` segments per quarter circle; the vertices lie on the true circle, so the
inflated polygon is at most ``inflate * (1 - cos(pi / (4 * QUAD_SEGS)))`` (1.6 mm for a foot-bot)
inside the exact Minkowski sum.
"""

from __future__ import annotations

import difflib
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import shapely
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
    field_validator,
    model_validator,
)
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient

from fsmlang.errors import FsmlangError
from fsmlang.files import read_bytes

FOOTBOT_RADIUS = 0.085036758
"""Foot-bot body radius (m), as in ARGoS."""

ARENAS_DIR = Path(__file__).resolve().parents[2] / "arenas"
DEFAULT_ARENA = "open1"
QUAD_SEGS = 4
"""Segments per quarter circle when inflating obstacles."""

DEFAULT_LIGHT_INTENSITY = 3.0
NEST_GREY = 0.5
"""The nest's floor by default: ARGoS's foraging nest is GRAY50."""
FLOOR_GREY = 1.0
"""The floor under no patch: white."""
ITEM_GREY = 0.0
"""The floor under an item by default: black, as ARGoS's foraging draws its food."""

MAX_SIDE = 1000.0
"""The longest side an arena may have (m): 100,000 robots at the paper's density fit in 253 m."""
MAX_OBSTACLES = 10_000
MAX_FILE_BYTES = 16_000_000
MAX_VERTICES = 10_000
"""Per polygon."""
MAX_PATCHES = 10_000
"""Floor patches."""
MAX_LIGHTS = 100
"""Each light costs every robot a reading per tick."""
MAX_ITEMS = 100_000
"""Items of all kinds together."""
MAX_ITEM_KINDS = 100
CIRCLE_SEGMENTS = 64
"""A circle's outline in pictures and in polygon operations (containment is exact)."""

_AREA_EPS = 1e-9
_NAME = r"^[A-Za-z_][A-Za-z0-9_]*$"

Vertex = tuple[float, float]


class ArenaError(FsmlangError):
    """An arena file (or arena) is not usable. ``str()`` is ``"path: field: message (hint)"``."""

    def __init__(self, path: str | Path | None, field: str, message: str, hint: str = ""):
        super().__init__(None if path is None else str(path), field, message, hint)
        self.path = None if path is None else str(path)
        self.field = field
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        parts = [self.path or "<arena>"]
        if self.field:
            parts.append(self.field)
        parts.append(self.message + (f" ({self.hint})" if self.hint else ""))
        return ": ".join(parts)


# --------------------------------------------------------------------------- file schema


class _Spec(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


# Every number of an arena file is finite (no inf, no nan): coordinates, sizes, intensities.
Number = Annotated[StrictFloat, Field(allow_inf_nan=False)]


def _near_the_arena(value: float) -> float:
    """A coordinate no arena could hold is refused here, before any geometry is built of it
    (shapely overflows on coordinates near the float range's end)."""
    if abs(value) > MAX_COORDINATE:
        raise ValueError(f"{value:g} m lies far outside any arena (at most {MAX_SIDE:g} m a side): "
                         "coordinates are metres from the arena's lower left corner")
    return value


MAX_COORDINATE = 1000 * MAX_SIDE
"""The largest coordinate (m) read before the checks that a shape lies inside the arena."""
Coordinate = Annotated[Number, AfterValidator(_near_the_arena)]
XY = tuple[Coordinate, Coordinate]
Grey = Annotated[StrictFloat, Field(ge=0.0, le=1.0, allow_inf_nan=False)]


class RegionSpec(_Spec):
    rect: tuple[Coordinate, Coordinate, Coordinate, Coordinate] | None = None
    polygon: Annotated[list[XY], Field(min_length=3, max_length=MAX_VERTICES)] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> RegionSpec:
        if (self.rect is None) == (self.polygon is None):
            raise ValueError("give exactly one of `rect = [x_min, y_min, x_max, y_max]` or "
                             "`polygon = [[x, y], ...]`")
        return self


class _ShapeSpec(_Spec):
    """The shapes a table may give: ``rect``, ``polygon`` or ``circle`` (see _one_shape)."""

    rect: tuple[Coordinate, Coordinate, Coordinate, Coordinate] | None = None
    polygon: Annotated[list[XY], Field(min_length=3, max_length=MAX_VERTICES)] | None = None
    circle: tuple[Coordinate, Coordinate, Coordinate] | None = None


class ObstacleSpec(_ShapeSpec):
    """An ``[[obstacle]]``: a box, a polygon, or a cylinder (``circle``, as ARGoS's)."""

    @model_validator(mode="after")
    def _exactly_one(self) -> ObstacleSpec:
        _one_shape(self)
        return self


class NestSpec(RegionSpec):
    grey: Grey = NEST_GREY


def _one_shape(spec, required: bool = True) -> None:
    given = [k for k in ("rect", "polygon", "circle") if getattr(spec, k) is not None]
    if len(given) > 1 or (required and not given):
        raise ValueError("give exactly one of `rect = [x_min, y_min, x_max, y_max]`, "
                         "`polygon = [[x, y], ...]` or `circle = [x, y, radius]`")


def _one_shade(spec) -> None:
    if spec.grey is not None and spec.colour is not None:
        raise ValueError("give `grey = 0..1` or `colour = \"name\"`, not both")


class PatchSpec(_ShapeSpec):
    """A ``[[floor]]`` patch."""

    grey: Grey | None = None
    colour: StrictStr | None = None

    @model_validator(mode="after")
    def _shape(self) -> PatchSpec:
        _one_shape(self)
        _one_shade(self)
        if self.grey is None and self.colour is None:
            raise ValueError("give the patch's `grey = 0..1` (0 black, 1 white) or `colour = \"name\"`")
        return self


class LightSpec(_Spec):
    position: XY | None = None
    intensity: Number = DEFAULT_LIGHT_INTENSITY


class ItemSpec(_ShapeSpec):
    """An ``[[items]]`` kind."""

    name: Annotated[StrictStr, Field(pattern=_NAME, max_length=64)]
    radius: Annotated[Number, Field(gt=0.0, le=MAX_SIDE)]
    count: Annotated[StrictInt, Field(ge=1, le=MAX_ITEMS)] | None = None
    positions: Annotated[list[XY], Field(min_length=1, max_length=MAX_ITEMS)] | None = None
    on_delivery: Literal["respawn", "gone"] = "respawn"
    grey: Grey | None = None
    colour: StrictStr | None = None
    auto: StrictBool = False

    @model_validator(mode="after")
    def _placement(self) -> ItemSpec:
        _one_shape(self, required=False)
        _one_shade(self)
        region = any(getattr(self, k) is not None for k in ("rect", "polygon", "circle"))
        if (self.count is None) == (self.positions is None):
            raise ValueError("give `count = N` (placed at random in the region) or "
                             "`positions = [[x, y], ...]`")
        if self.count is not None and not region:
            raise ValueError("`count` needs a region to place the items in: `rect`, `polygon` "
                             "or `circle`")
        return self


class ArenaSpec(_Spec):
    name: Annotated[StrictStr, Field(min_length=1)]
    description: StrictStr = ""
    size: tuple[Annotated[Number, Field(gt=0, le=MAX_SIDE)], Annotated[Number, Field(gt=0, le=MAX_SIDE)]]
    nest: NestSpec | None = None
    light: Annotated[list[LightSpec], Field(max_length=MAX_LIGHTS)] | None = None
    goal: XY | None = None
    start: RegionSpec | None = None
    obstacle: Annotated[list[ObstacleSpec], Field(max_length=MAX_OBSTACLES)] = []
    floor: Annotated[list[PatchSpec], Field(max_length=MAX_PATCHES)] = []
    items: Annotated[list[ItemSpec], Field(max_length=MAX_ITEM_KINDS)] = []

    @field_validator("light", mode="before")
    @classmethod
    def _one_or_many(cls, v):
        return [v] if isinstance(v, dict) else v  # `[light]` is a list of one `[[light]]`


_TABLES = {"nest": NestSpec, "start": RegionSpec, "obstacle": ObstacleSpec, "light": LightSpec,
           "floor": PatchSpec, "items": ItemSpec}


def _spec_for(loc: tuple) -> type[BaseModel] | None:
    keys = [k for k in loc if isinstance(k, str)]
    if not keys:
        return ArenaSpec
    if len(keys) == 1:
        return _TABLES.get(keys[0])
    return None


def _dotted(loc: tuple) -> str:
    out = ""
    for k in loc:
        if isinstance(k, int):
            out += f"[{k}]"
        else:
            out += ("." if out else "") + str(k)
    return out


def _short(value: Any, limit: int = 60) -> str:
    s = repr(value)
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _from_validation_error(err: ValidationError, path: str | None, data: dict | None = None) -> ArenaError:
    e = err.errors()[0]
    loc = tuple(e["loc"])
    if (len(loc) > 1 and loc[0] == "light" and loc[1] == 0 and isinstance(data, dict)
            and isinstance(data.get("light"), dict)):
        loc = ("light", *loc[2:])  # a single `[light]` table: no index in its fields' names
    kind = e["type"]
    if kind == "extra_forbidden":
        spec = _spec_for(loc[:-1])
        allowed = list(spec.model_fields) if spec else []
        key = str(loc[-1])
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = (f"did you mean `{close[0]}`? " if close else "") + (
            f"allowed here: {', '.join(allowed)}" if allowed else "")
        if len(loc) > 1 and key in ArenaSpec.model_fields:
            hint = (f"`{key}` is a top-level key: write it before the first [table], or it "
                    f"belongs to the table above it")
        return ArenaError(path, _dotted(loc), f"unknown field `{key}`", hint)
    if kind == "missing" and isinstance(loc[-1], int):
        return ArenaError(path, _dotted(loc[:-1]), f"too few values (item {loc[-1]} is missing)")
    if kind == "too_short" and loc and loc[-1] == "polygon":
        return ArenaError(path, _dotted(loc), "a polygon needs at least 3 vertices "
                          f"(got {_short(e.get('input'))})")
    if kind == "missing":
        return ArenaError(path, _dotted(loc), "missing required field",
                          "see the format reference in runtime/sim/arena.py or docs/runtime.md")
    if kind == "string_pattern_mismatch" and loc and loc[-1] == "name":
        return ArenaError(path, _dotted(loc), f"{_short(e.get('input'))} is not a name",
                          "letters, digits and _, not starting with a digit")
    msg = e["msg"]
    if msg.startswith("Value error, "):
        return ArenaError(path, _dotted(loc), msg[len("Value error, "):])
    return ArenaError(path, _dotted(loc), f"{msg} (got {_short(e.get('input'))})")


# --------------------------------------------------------------------------- the arena


class _Cache(dict):
    """Derived geometry; invisible to equality and dropped on pickling."""

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Cache)

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self):
        return (_Cache, ())


class Shape(BaseModel):
    """A region of the floor: a polygon (``vertices``, counter-clockwise), or a disc
    (``circle = (x, y, r)``, its ``vertices`` a ``CIRCLE_SEGMENTS``-gon for pictures).
    :meth:`contains` is exact for both, strict inside (a point on the edge is outside)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    vertices: tuple[Vertex, ...]
    circle: tuple[float, float, float] | None = None

    _cache: _Cache = PrivateAttr(default_factory=_Cache)

    @property
    def polygon(self) -> Polygon:
        c = self._cache
        if "poly" not in c:
            c["poly"] = _prepared(Polygon(self.vertices))
        return c["poly"]

    @property
    def rect(self) -> tuple[float, float, float, float] | None:
        """``(x0, y0, x1, y1)`` when the shape is an axis-aligned rectangle."""
        c = self._cache
        if "rect" not in c:
            v = np.asarray(self.vertices)
            x0, y0 = v.min(axis=0)
            x1, y1 = v.max(axis=0)
            square = (self.circle is None and len(v) == 4
                      and np.all((v[:, 0] == x0) | (v[:, 0] == x1))
                      and np.all((v[:, 1] == y0) | (v[:, 1] == y1)))
            c["rect"] = (float(x0), float(y0), float(x1), float(y1)) if square else None
        return c["rect"]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        if self.circle is not None:
            x, y, r = self.circle
            return (x - r, y - r, x + r, y + r)
        return tuple(float(b) for b in self.polygon.bounds)

    def contains(self, xy) -> np.ndarray:
        """Which points ``xy`` (shape (..., 2)) lie inside."""
        xy = np.asarray(xy, dtype=np.float64)
        x, y = xy[..., 0], xy[..., 1]
        if self.circle is not None:
            cx, cy, r = self.circle
            return (x - cx) ** 2 + (y - cy) ** 2 < r * r
        rect = self.rect
        if rect is not None:
            return (x > rect[0]) & (x < rect[2]) & (y > rect[1]) & (y < rect[3])
        return shapely.contains_xy(self.polygon, x, y)


class FloorPatch(BaseModel):
    """A ``[[floor]]`` patch: its shape, the grey level the ground sensor reads there, and the
    colour pictures draw it in."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    shape: Shape
    grey: float
    rgb: tuple[int, int, int]


class ItemKind(BaseModel):
    """An ``[[items]]`` kind (see the module docstring): ``count`` items, at ``positions`` or
    at random in ``region``; what a delivery does; the floor's grey under one."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    radius: float
    count: int
    positions: tuple[Vertex, ...] = ()  # explicit places, () when placed at random
    region: Shape | None = None  # where random placements and respawns go
    on_delivery: Literal["respawn", "gone"] = "respawn"
    grey: float = ITEM_GREY
    rgb: tuple[int, int, int] = (0, 0, 0)
    auto: bool = False


class Arena(BaseModel):
    """A validated arena. Vertex sequences are tuples of ``(x, y)`` (counter-clockwise).

    Build one with :func:`load_arena` or :func:`parse_arena` (they run the geometric checks);
    constructing ``Arena(...)`` directly only checks types. ``nest``, ``goal`` and the lights
    are optional; ``lights`` holds every light as ``((x, y), intensity)``, and
    ``light_position`` / ``light_intensity`` are the first one's (None: no light).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    description: str = ""
    width: float
    height: float
    nest: tuple[Vertex, ...] | None = None
    nest_grey: float = NEST_GREY
    light_position: Vertex | None = None
    light_intensity: float = DEFAULT_LIGHT_INTENSITY
    lights: tuple[tuple[Vertex, float], ...] = ()
    goal: Vertex | None = None
    start: tuple[Vertex, ...]
    obstacles: tuple[tuple[Vertex, ...], ...] = ()
    floor: tuple[FloorPatch, ...] = ()
    items: tuple[ItemKind, ...] = ()
    source_path: str | None = None

    _cache: _Cache = PrivateAttr(default_factory=_Cache)

    @model_validator(mode="before")
    @classmethod
    def _first_light(cls, data):
        """``lights`` and the first light's ``light_position`` / ``light_intensity`` agree,
        whichever was given."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        if data.get("lights"):
            (x, y), intensity = data["lights"][0]
            data["light_position"] = (x, y)
            data["light_intensity"] = intensity
        elif data.get("light_position") is not None:
            data["lights"] = ((tuple(data["light_position"]),
                               data.get("light_intensity", DEFAULT_LIGHT_INTENSITY)),)
        return data

    def _cached(self, key: Any, make):
        c = self._cache
        if key not in c:
            c[key] = make()
        return c[key]

    # -- what the arena has --------------------------------------------------------------
    @property
    def has_goal(self) -> bool:
        return self.goal is not None

    @property
    def has_nest(self) -> bool:
        return self.nest is not None

    # -- shapely views -------------------------------------------------------------------
    @property
    def nest_polygon(self) -> Polygon | None:
        if self.nest is None:
            return None
        return self._cached("nest", lambda: _prepared(Polygon(self.nest)))

    @property
    def start_polygon(self) -> Polygon:
        return self._cached("start", lambda: _prepared(Polygon(self.start)))

    @property
    def obstacle_polygons(self) -> tuple[Polygon, ...]:
        return self._cached("obstacle_polys", lambda: tuple(Polygon(o) for o in self.obstacles))

    @property
    def nest_centroid(self) -> Vertex | None:
        if self.nest is None:
            return None
        c = self.nest_polygon.centroid
        return (c.x, c.y)

    @property
    def start_centroid(self) -> Vertex:
        """The point paths start from (the start area's centroid)."""
        c = self.start_polygon.centroid
        return (c.x, c.y)

    def floor_patches(self) -> tuple[FloorPatch, ...]:
        """What the ground sensor reads, bottom to top: the nest (its ``nest_grey``), then the
        ``[[floor]]`` patches in order; the floor under none of them is white (1.0)."""

        def make():
            out = []
            if self.nest is not None:
                g = round(255 * self.nest_grey)
                out.append(FloorPatch(shape=Shape(vertices=self.nest), grey=self.nest_grey,
                                      rgb=(g, g, g)))
            return tuple(out) + self.floor

        return self._cached("floor_patches", make)

    def obstacle_union(self):
        """Union of all obstacles (an empty geometry when there are none)."""
        return self._cached("union", lambda: _prepared(shapely.union_all(self.obstacle_polygons)))

    def free_space(self, inflate: float = 0.0):
        """Where a disc of radius ``inflate`` may have its centre: the arena rectangle shrunk by
        ``inflate`` minus the obstacles grown by ``inflate`` (round joins, ``QUAD_SEGS``).
        A Polygon or MultiPolygon (possibly empty)."""
        inflate = float(inflate)
        key = ("free", round(inflate, 12))

        def make():
            w, h = self.width, self.height
            if 2 * inflate >= min(w, h):
                return Polygon()
            inner = box(inflate, inflate, w - inflate, h - inflate)
            obs = self.obstacle_union()
            if obs.is_empty:
                return _prepared(inner)
            if inflate > 0:
                obs = obs.buffer(inflate, quad_segs=QUAD_SEGS)
            return _prepared(orient_geometry(inner.difference(obs)))

        return self._cached(key, make)

    # -- line-of-sight support -------------------------------------------------------------
    def obstacle_edges(self) -> np.ndarray:
        """(E, 4) float64 rows ``x0, y0, x1, y1``: every edge of the obstacles' union."""

        def make():
            rows = []
            for ring in _rings(self.obstacle_union()):
                c = np.asarray(ring.coords, dtype=np.float64)
                rows.append(np.hstack([c[:-1], c[1:]]))
            out = np.vstack(rows) if rows else np.zeros((0, 4), dtype=np.float64)
            out = np.ascontiguousarray(out, dtype=np.float64)
            out.flags.writeable = False
            return out

        return self._cached("obstacle_edges", make)

    def edges(self) -> np.ndarray:
        """(E, 4) float64: :meth:`obstacle_edges` followed by the four outer walls."""

        def make():
            w, h = self.width, self.height
            walls = np.array([[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]],
                             dtype=np.float64)
            out = np.ascontiguousarray(np.vstack([self.obstacle_edges(), walls]))
            out.flags.writeable = False
            return out

        return self._cached("edges", make)

    # -- queries -------------------------------------------------------------------------
    def nest_contains(self, xy) -> np.ndarray:
        """Boolean array: which points ``xy`` (shape (..., 2)) are inside the nest (none, in an
        arena without one)."""
        xy = np.asarray(xy, dtype=np.float64)
        if self.nest is None:
            return np.zeros(xy.shape[:-1], dtype=bool)
        return shapely.contains_xy(self.nest_polygon, xy[..., 0], xy[..., 1])

    def sample_start(self, n: int, radius: float = FOOTBOT_RADIUS,
                     rng: np.random.Generator | None = None) -> np.ndarray:
        """``n`` disc centres, pairwise at least ``2 * radius`` apart, with each disc inside the
        start area and clear of obstacles and walls. Random sequential addition; when that jams,
        a randomly placed hexagonal lattice. Raises :class:`ArenaError` when they cannot fit."""
        rng = np.random.default_rng() if rng is None else rng
        if n <= 0:
            return np.zeros((0, 2), dtype=np.float64)
        region = self.start_polygon.buffer(-radius).intersection(self.free_space(radius))
        if region.is_empty or region.area <= 0:
            raise ArenaError(self.source_path, "start",
                             f"no room for a robot of radius {radius:g} m in the start area")
        shapely.prepare(region)
        sep = 2.0 * radius * (1.0 + 1e-9)
        pts = _random_sequential(region, n, sep, rng)
        if pts is None:
            pts, room = _lattice(region, n, sep * (1.0 + 1e-6), rng)
            if pts is None:
                raise ArenaError(self.source_path, "start",
                                 f"cannot place {n} robots of radius {radius:g} m in the start "
                                 f"area (room for about {room})", "use fewer robots or enlarge the start area")
        return pts


def _prepared(geom):
    shapely.prepare(geom)
    return geom


def orient_geometry(geom):
    """Polygons with counter-clockwise exteriors and clockwise holes (interior on the left)."""
    parts = [orient(p, 1.0) for p in shapely.get_parts(geom) if isinstance(p, Polygon)]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)


def _rings(geom):
    for p in shapely.get_parts(geom):
        if isinstance(p, Polygon) and not p.is_empty:
            yield p.exterior
            yield from p.interiors


def _random_sequential(region, n: int, sep: float, rng: np.random.Generator, patience: int = 2000):
    """Random sequential addition; ``None`` once ``patience`` in-region draws in a row fail.

    The accepted centres are bucketed in square cells of side ``sep``, so a candidate is
    compared only with those of the 3 x 3 cells around it (every centre closer than ``sep``
    is there): the same decisions as comparing it with all of them, in O(1) instead of O(n)."""
    x0, y0, x1, y1 = region.bounds
    accepted = np.empty((n, 2))
    cells: dict[tuple[int, int], list[tuple[float, float]]] = {}
    k = 0
    misses = 0
    sep2 = sep * sep
    for _ in range(10000):
        cand = rng.uniform((x0, y0), (x1, y1), size=(512, 2))
        for px, py in cand[shapely.contains_xy(region, cand[:, 0], cand[:, 1])].tolist():
            cx, cy = math.floor((px - x0) / sep), math.floor((py - y0) / sep)
            if any((qx - px) ** 2 + (qy - py) ** 2 < sep2
                   for i in (cx - 1, cx, cx + 1) for j in (cy - 1, cy, cy + 1)
                   for qx, qy in cells.get((i, j), ())):
                misses += 1
                if misses > patience:
                    return None
                continue
            accepted[k] = (px, py)
            cells.setdefault((cx, cy), []).append((px, py))
            k += 1
            misses = 0
            if k == n:
                return accepted
    return None


def _lattice(region, n: int, sep: float, rng: np.random.Generator):
    x0, y0, x1, y1 = region.bounds
    diag = math.hypot(x1 - x0, y1 - y0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    m = int(diag / sep) + 2
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1))
    base = np.stack([(i + 0.5 * (j % 2)) * sep, j * sep * math.sqrt(3) / 2], axis=-1).reshape(-1, 2)
    best = 0
    for _ in range(24):
        a = rng.uniform(0, math.pi / 3)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        pts = base @ rot.T + (cx, cy) + rng.uniform(-sep, sep, size=2)
        pts = pts[shapely.contains_xy(region, pts[:, 0], pts[:, 1])]
        best = max(best, len(pts))
        if len(pts) >= n:
            return pts[rng.choice(len(pts), size=n, replace=False)], best
    return None, best


# --------------------------------------------------------------------------- loading


def arena_names() -> list[str]:
    """Names of the arenas shipped in the repository's ``arenas/`` folder, sorted."""
    return sorted(p.stem for p in ARENAS_DIR.glob("*.toml"))


def resolve_arena_path(name_or_path: str | Path) -> Path:
    """A path to a ``.toml`` file, or a bare name (with or without ``.toml``) in ``arenas/``."""
    s = str(name_or_path)
    p = Path(s)
    if os.path.exists(p) or "/" in s or "\\" in s:
        return p
    stem = s[:-5] if s.endswith(".toml") else s
    return ARENAS_DIR / f"{stem}.toml"


def load_arena(name_or_path: str | Path) -> Arena:
    """Load and validate an arena file (a path, or a name from ``arenas/``)."""
    path = resolve_arena_path(name_or_path)
    try:
        raw = read_bytes(path, MAX_FILE_BYTES)
    except FileNotFoundError:
        names = ", ".join(arena_names())
        raise ArenaError(str(name_or_path), "", "no such arena file",
                         f"known arenas: {names}" if names else "") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the name
        raise ArenaError(str(path)[:200], "", f"cannot read: {getattr(e, 'strerror', None) or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ArenaError(str(path), "toml", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    return parse_arena(text, str(path))


_TOML_POS = re.compile(r"^(.*?)\s*\(at (?:line (\d+), column (\d+)|end of document)\)\s*$")


def parse_arena(text: str, path: str | None = None) -> Arena:
    """Parse and validate arena TOML text; ``path`` is used in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = _TOML_POS.match(msg)
        if m and m.group(2):
            where = f"line {m.group(2)}, column {m.group(3)}"
        elif m:
            where = "end of file"
        else:
            where = ""
        what = m.group(1) if m else msg
        raise ArenaError(path, "toml", f"syntax error at {where}: {what}" if where else
                         f"syntax error: {what}", "check quotes, brackets and `key = value`") from None
    except ValueError as e:  # tomllib's own limits (an integer of thousands of digits)
        raise ArenaError(path, "toml", f"a value TOML cannot read: {e}") from None
    return arena_from_dict(data, path)


def arena_from_dict(data: dict, path: str | None = None) -> Arena:
    """Validate already-parsed arena data (the TOML document as a dict)."""
    try:
        spec = ArenaSpec.model_validate(data)
    except ValidationError as e:
        raise _from_validation_error(e, path, data) from None
    return _build(spec, path, light_table=isinstance(data.get("light"), dict))


def _region(spec, field: str, path: str | None) -> tuple[Polygon, str]:
    if spec.rect is not None:
        x0, y0, x1, y1 = spec.rect
        f = f"{field}.rect"
        if not (x1 > x0 and y1 > y0):
            raise ArenaError(path, f, "need x_max > x_min and y_max > y_min",
                             "rect is [x_min, y_min, x_max, y_max]")
        return orient(box(x0, y0, x1, y1), 1.0), f
    f = f"{field}.polygon"
    pts = [tuple(map(float, p)) for p in spec.polygon]
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    dedup = [p for k, p in enumerate(pts) if p != pts[k - 1]] if len(pts) > 1 else pts
    if len(set(dedup)) < 3:
        raise ArenaError(path, f, "a polygon needs at least 3 distinct vertices")
    poly = Polygon(dedup)
    if not poly.is_valid:
        why = shapely.is_valid_reason(poly)
        why = re.sub(r"\[([-\d.e]+) ([-\d.e]+)\]", r" near (\1, \2)", why)
        raise ArenaError(path, f, f"polygon is not valid: {why}",
                         "vertices must go around the outline without crossing")
    if poly.area <= _AREA_EPS:
        raise ArenaError(path, f, "polygon has no area")
    return orient(poly, 1.0), f


def _shape(spec, field: str, path: str | None, dims: str, w: float, h: float) -> tuple[Shape, Polygon, str]:
    """A patch's or an item region's shape (rect, polygon or circle), inside the arena."""
    if spec.circle is not None:
        x, y, r = spec.circle
        f = f"{field}.circle"
        if not r > 0:
            raise ArenaError(path, f, f"the radius must be positive (got {r:g})",
                             "circle is [x, y, radius]")
        if x - r < -_AREA_EPS or y - r < -_AREA_EPS or x + r > w + _AREA_EPS or y + r > h + _AREA_EPS:
            raise ArenaError(path, f, f"circle extends outside {dims}")
        poly = orient(Point(x, y).buffer(r, quad_segs=CIRCLE_SEGMENTS // 4), 1.0)
        return Shape(vertices=_verts(poly), circle=(float(x), float(y), float(r))), poly, f
    poly, f = _region(spec, field, path)
    if _outside(poly, box(0, 0, w, h)):
        raise ArenaError(path, f, f"extends outside {dims}")
    return Shape(vertices=_verts(poly)), poly, f


def _shade(spec, field: str, path: str | None, default: float) -> tuple[float, tuple[int, int, int]]:
    """``(grey, rgb)`` of a patch or an item kind from its ``grey`` or ``colour``."""
    if spec.colour is not None:
        rgb = _colour(spec.colour)
        if rgb is None:
            from fsmlang import palette

            names = ", ".join(palette.COLOURS)
            raise ArenaError(path, f"{field}.colour", f"unknown colour {spec.colour!r}",
                             f"a palette name ({names}) or \"#rrggbb\"")
        r, g, b = rgb
        return (0.299 * r + 0.587 * g + 0.114 * b) / 255.0, rgb
    grey = default if spec.grey is None else float(spec.grey)
    level = round(255 * grey)
    return grey, (level, level, level)


def _colour(text: str) -> tuple[int, int, int] | None:
    from fsmlang import palette

    if text in palette.COLOURS:
        return tuple(palette.COLOURS[text])
    if re.fullmatch(r"#[0-9a-fA-F]{6}", text):
        return (int(text[1:3], 16), int(text[3:5], 16), int(text[5:7], 16))
    return None


def _verts(poly: Polygon) -> tuple[Vertex, ...]:
    return tuple((float(x), float(y)) for x, y in poly.exterior.coords[:-1])


def _outside(poly: Polygon, arena_box: Polygon) -> bool:
    return poly.difference(arena_box).area > _AREA_EPS


def _build(spec: ArenaSpec, path: str | None, light_table: bool = True) -> Arena:
    w, h = spec.size
    r = FOOTBOT_RADIUS
    if not (w > 0 and h > 0):
        raise ArenaError(path, "size", f"width and height must be positive (got {w:g} x {h:g})")
    if min(w, h) <= 4 * r:
        raise ArenaError(path, "size", f"{w:g} x {h:g} m is too small for a foot-bot")
    abox = box(0, 0, w, h)
    dims = f"the {w:g} x {h:g} m arena"

    nest = nest_f = None
    if spec.nest is not None:
        nest, nest_f = _region(spec.nest, "nest", path)
        if _outside(nest, abox):
            raise ArenaError(path, nest_f, f"nest extends outside {dims}",
                             "coordinates start at (0, 0) in the lower-left corner")
    whole_floor = False
    if spec.start is not None:
        start, start_f = _region(spec.start, "start", path)
        if _outside(start, abox):
            raise ArenaError(path, start_f, f"start area extends outside {dims}")
    elif nest is not None:
        start, start_f = nest, nest_f
    else:  # no nest, no start: robots are placed anywhere on the free floor
        start, start_f, whole_floor = orient(abox, 1.0), "start", True

    obstacles: list[Polygon] = []
    for i, o in enumerate(spec.obstacle):
        if o.circle is not None:  # a CIRCLE_SEGMENTS-gon, in the physics, the sensors and A* alike
            _, poly, f = _shape(o, f"obstacle[{i}]", path, dims, w, h)
        else:
            poly, f = _region(o, f"obstacle[{i}]", path)
            if _outside(poly, abox):
                raise ArenaError(path, f, f"obstacle extends outside {dims}",
                                 "outer walls are implicit; obstacles must lie inside")
        obstacles.append(poly)

    if not whole_floor:
        for i, poly in enumerate(obstacles):
            if start.intersection(poly).area > _AREA_EPS:
                what = "start area" if spec.start is not None else "start area (the nest)"
                raise ArenaError(path, start_f, f"{what} overlaps obstacle[{i}]",
                                 "robots are placed there; move the obstacle or shrink the area")

    lights = _lights(spec, nest, path, dims, w, h, light_table)

    goal = None
    if spec.goal is not None:
        goal = _goal(spec.goal, obstacles, path, dims, w, h)

    floor = []
    for i, p in enumerate(spec.floor):
        shape, _, _ = _shape(p, f"floor[{i}]", path, dims, w, h)
        grey, rgb = _shade(p, f"floor[{i}]", path, FLOOR_GREY)
        floor.append(FloorPatch(shape=shape, grey=grey, rgb=rgb))

    items = _items(spec, obstacles, path, dims, w, h)

    arena = Arena(
        name=spec.name, description=spec.description, width=w, height=h,
        nest=None if nest is None else _verts(nest),
        nest_grey=NEST_GREY if spec.nest is None else float(spec.nest.grey),
        lights=lights, goal=goal, start=_verts(start),
        obstacles=tuple(_verts(p) for p in obstacles), floor=tuple(floor), items=items,
        source_path=path,
    )
    if goal is None:
        return arena

    free = arena.free_space(r)
    sx, sy = arena.start_centroid
    s = Point(sx, sy)
    comp = next((p for p in shapely.get_parts(free) if p.covers(s)), None)
    if comp is None:
        raise ArenaError(path, start_f, f"the start centroid ({sx:.2f}, {sy:.2f}) is within a "
                         f"foot-bot radius of a wall or obstacle (or outside the start area's "
                         f"free space)", "paths start there; make the start area convex and clear")
    gx, gy = goal
    if not comp.covers(Point(gx, gy)):
        raise ArenaError(path, "goal", f"goal ({gx:g}, {gy:g}) is unreachable from the start "
                         f"({sx:.2f}, {sy:.2f}) for a foot-bot of radius {r:.3f} m",
                         f"gaps between obstacles must be wider than {2 * r:.2f} m")
    return arena


def _lights(spec: ArenaSpec, nest, path, dims, w, h, light_table: bool) -> tuple:
    if spec.light is None:  # no light given: one above the nest, if there is a nest
        if nest is None:
            return ()
        return (((nest.centroid.x, nest.centroid.y), DEFAULT_LIGHT_INTENSITY),)
    out = []
    for i, light in enumerate(spec.light):
        f = "light" if light_table else f"light[{i}]"
        if light.position is not None:
            lx, ly = light.position
        elif nest is not None:
            lx, ly = nest.centroid.x, nest.centroid.y
        else:
            raise ArenaError(path, f"{f}.position", "missing required field",
                             "there is no nest for the light to hang above: give its position")
        if not (0 <= lx <= w and 0 <= ly <= h):
            raise ArenaError(path, f"{f}.position", f"light ({lx:g}, {ly:g}) is outside {dims}")
        if not light.intensity > 0:
            raise ArenaError(path, f"{f}.intensity", "intensity must be positive")
        out.append(((float(lx), float(ly)), float(light.intensity)))
    return tuple(out)


def _goal(xy, obstacles, path, dims, w, h) -> Vertex:
    r = FOOTBOT_RADIUS
    gx, gy = xy
    if not (0 < gx < w and 0 < gy < h):
        raise ArenaError(path, "goal", f"goal ({gx:g}, {gy:g}) is outside {dims}")
    wall_d = min(gx, gy, w - gx, h - gy)
    if wall_d < r:
        raise ArenaError(path, "goal", f"goal is {wall_d:.3f} m from the outer wall, closer than "
                         f"the foot-bot radius {r:.3f} m")
    g = Point(gx, gy)
    for i, poly in enumerate(obstacles):
        d = poly.distance(g)
        if d == 0:
            raise ArenaError(path, "goal", f"goal ({gx:g}, {gy:g}) lies inside obstacle[{i}]")
        if d < r:
            raise ArenaError(path, "goal", f"goal is {d:.3f} m from obstacle[{i}], closer than "
                             f"the foot-bot radius {r:.3f} m", "a robot could never reach it")
    return (float(gx), float(gy))


def _items(spec: ArenaSpec, obstacles, path, dims, w, h) -> tuple[ItemKind, ...]:
    union = shapely.union_all(obstacles) if obstacles else Polygon()
    seen: dict[str, int] = {}
    total = 0
    out = []
    for i, it in enumerate(spec.items):
        f = f"items[{i}]"
        if it.name in seen:
            raise ArenaError(path, f"{f}.name", f"`{it.name}` names items[{seen[it.name]}] already",
                             "each kind of item needs its own name")
        seen[it.name] = i
        region = None
        if any(getattr(it, k) is not None for k in ("rect", "polygon", "circle")):
            region, poly, rf = _shape(it, f, path, dims, w, h)
            if poly.difference(union).area <= _AREA_EPS:
                raise ArenaError(path, rf, "the region lies under obstacles: no floor to place "
                                 "items on")
        positions: tuple[Vertex, ...] = ()
        if it.positions is not None:
            for j, (x, y) in enumerate(it.positions):
                pf = f"{f}.positions[{j}]"
                if not (0 < x < w and 0 < y < h):
                    raise ArenaError(path, pf, f"({x:g}, {y:g}) is outside {dims}")
                if not union.is_empty and union.covers(Point(x, y)):
                    raise ArenaError(path, pf, f"({x:g}, {y:g}) lies in an obstacle")
            positions = tuple((float(x), float(y)) for x, y in it.positions)
        count = it.count if it.count is not None else len(positions)
        total += count
        if total > MAX_ITEMS:
            raise ArenaError(path, f, f"more than {MAX_ITEMS:,} items in all")
        grey, rgb = _shade(it, f, path, ITEM_GREY)
        out.append(ItemKind(name=it.name, radius=float(it.radius), count=count, positions=positions,
                            region=region, on_delivery=it.on_delivery, grey=grey, rgb=rgb,
                            auto=it.auto))
    return tuple(out)
