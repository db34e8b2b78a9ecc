"""The arena picture: drawn by ``fsmlang arena show``, and under every replay frame.

Floor patches are drawn in their grey (``round(255 * grey)``) or colour, over the nest; the nest
itself stays light blue (the region ``on_nest`` means; the ground sensor reads its grey, 0.5 by
default). Items are discs in their kind's colour.

Picture layout: a title band on top, then the arena at ``scale`` px/m with a margin on every
side; :func:`world_to_pixel` maps metres to pixels (y flipped) for that layout.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fsmlang.palette import LANDMARKS
from runtime.sim.arena import Arena
from runtime.sim.paths import PlannedPath, astar_path, geodesic_path

FLOOR = (250, 250, 250)
OUTSIDE = (255, 255, 255)
WALL = (40, 40, 40)
OBSTACLE = (150, 150, 150)
OBSTACLE_EDGE = (90, 90, 90)
NEST = (170, 210, 250)
START_EDGE = (40, 80, 200)
LIGHT = (255, 220, 0)
LIGHT_EDGE = (200, 140, 0)
GOAL = LANDMARKS["goal"]
ASTAR = (220, 30, 30)
GEODESIC = (0, 0, 0)
TEXT = (20, 20, 20)


def layout(scale: float = 100.0) -> tuple[int, int]:
    """``(margin_px, title_px)`` used by :func:`render_arena` at ``scale`` px/m."""
    return max(4, round(0.15 * scale)), max(12, round(0.26 * scale))


def image_size(arena: Arena, scale: float = 100.0) -> tuple[int, int]:
    margin, title = layout(scale)
    return (round(arena.width * scale) + 2 * margin,
            round(arena.height * scale) + 2 * margin + title)


def world_to_pixel(arena: Arena, xy, scale: float = 100.0) -> np.ndarray:
    """Pixel coordinates (float, (..., 2)) of world points ``xy`` (m) in a :func:`render_arena`
    picture drawn at ``scale`` px/m."""
    margin, title = layout(scale)
    xy = np.asarray(xy, dtype=np.float64)
    px = margin + xy[..., 0] * scale
    py = title + margin + (arena.height - xy[..., 1]) * scale
    return np.stack([px, py], axis=-1)


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


def _poly(arena: Arena, verts, scale: float) -> list[tuple[float, float]]:
    return [tuple(p) for p in world_to_pixel(arena, verts, scale).tolist()]


def _disc(draw: ImageDraw.ImageDraw, c, r_px: float, fill, outline=None, width: int = 1) -> None:
    x, y = c
    draw.ellipse([x - r_px, y - r_px, x + r_px, y + r_px], fill=fill, outline=outline, width=width)


def render_arena(arena: Arena, size_px_per_m: float = 100, title: str | None = None) -> Image.Image:
    """The arena as an RGB picture: walls, obstacles (grey), nest (light blue), floor patches
    (in their grey or colour, in order, over the nest), start-area outline, lights (yellow
    dots), goal (pink disc, with a faint 30 cm detection ring). Nest, goal and lights only where
    the arena has them."""
    s = float(size_px_per_m)
    img = Image.new("RGB", image_size(arena, s), OUTSIDE)
    d = ImageDraw.Draw(img)
    corners = [(0, 0), (arena.width, 0), (arena.width, arena.height), (0, arena.height)]
    d.polygon(_poly(arena, corners, s), fill=FLOOR)
    if arena.nest is not None:
        d.polygon(_poly(arena, arena.nest, s), fill=NEST)
    for patch in arena.floor:
        d.polygon(_poly(arena, patch.shape.vertices, s), fill=tuple(patch.rgb))
    start = _poly(arena, arena.start, s)
    _dashed(d, start + start[:1], START_EDGE, width=max(1, round(s / 60)), dash=max(3, s / 12))
    for o in arena.obstacles:
        d.polygon(_poly(arena, o, s), fill=OBSTACLE, outline=OBSTACLE_EDGE)
    d.line(_poly(arena, corners + corners[:1], s), fill=WALL, width=max(2, round(s / 30)))
    draw_landmarks(img, arena, s)
    margin, band = layout(s)
    text = arena.name if title is None else title
    d.text((margin, band / 2), text, fill=TEXT, font=_font(max(10, round(0.17 * s))), anchor="lm")
    return img


def draw_landmarks(img: Image.Image, arena: Arena, scale: float) -> None:
    """The lights (yellow dots) and the goal (pink disc, faint 30 cm detection ring)."""
    d = ImageDraw.Draw(img)
    for (x, y), _ in arena.lights:
        light = world_to_pixel(arena, (x, y), scale)
        _disc(d, light, max(3, 0.08 * scale), LIGHT, LIGHT_EDGE, max(1, round(scale / 80)))
    if arena.goal is not None:
        goal = world_to_pixel(arena, arena.goal, scale)
        _disc(d, goal, 0.30 * scale, None, (255, 190, 220), 1)
        _disc(d, goal, max(3, 0.09 * scale), GOAL, None)


ITEM_EDGE = (255, 255, 255)


def draw_items(img: Image.Image, arena: Arena, positions, radii, colours, scale: float,
               outline=ITEM_EDGE) -> None:
    """Item discs at ``positions`` (m) with ``radii`` (m) in ``colours`` (RGB each), with a thin
    light rim so a black item shows on a dark floor."""
    d = ImageDraw.Draw(img)
    px = world_to_pixel(arena, np.asarray(positions, dtype=np.float64).reshape(-1, 2), scale)
    for (x, y), r, c in zip(px.tolist(), radii, colours, strict=True):
        _disc(d, (x, y), max(2.0, float(r) * scale), tuple(c), outline, 1)


def draw_item_regions(img: Image.Image, arena: Arena, scale: float) -> None:
    """Each item kind's region, dashed in its colour."""
    d = ImageDraw.Draw(img)
    for kind in arena.items:
        if kind.region is not None:
            pts = _poly(arena, kind.region.vertices, scale)
            colour = tuple(kind.rgb) if sum(kind.rgb) < 600 else (120, 120, 120)
            _dashed(d, pts + pts[:1], colour, width=max(1, round(scale / 100)), dash=max(3, scale / 16))


def _dashed(d: ImageDraw.ImageDraw, pts, fill, width: int = 1, dash: float = 8.0) -> None:
    on, carry = True, dash
    for (x0, y0), (x1, y1) in zip(pts[:-1], pts[1:], strict=True):
        seg = math.hypot(x1 - x0, y1 - y0)
        t = 0.0
        while t < seg:
            step = min(carry, seg - t)
            if on:
                a, b = t / seg, (t + step) / seg
                d.line([(x0 + a * (x1 - x0), y0 + a * (y1 - y0)),
                        (x0 + b * (x1 - x0), y0 + b * (y1 - y0))], fill=fill, width=width)
            t += step
            carry -= step
            if carry <= 1e-9:
                on, carry = not on, dash


def draw_path(img: Image.Image, arena: Arena, path: PlannedPath, scale: float, fill,
              width: int = 2, dashed: bool = False) -> None:
    d = ImageDraw.Draw(img)
    pts = [tuple(p) for p in world_to_pixel(arena, path.points, scale).tolist()]
    if dashed:
        _dashed(d, pts, fill, width=width, dash=max(4, scale / 12))
    else:
        d.line(pts, fill=fill, width=width, joint="curve")


def arena_picture(arena: Arena, with_paths: bool = True, scale: float = 100) -> Image.Image:
    """The arena drawn, with the A* path (red) and the geodesic (dashed black) unless not
    ``with_paths`` or the arena has no goal; the title gives their lengths. Items are drawn
    where a run with seed 1 places them, their regions dashed."""
    if not with_paths or arena.goal is None:
        img = render_arena(arena, scale, title=arena.name + ("" if arena.goal is not None
                                                             else "   (no goal)"))
        _sample_items(img, arena, scale)
        return img
    astar, geo = astar_path(arena), geodesic_path(arena)
    title = f"{arena.name}   A* {astar.length:.2f} m (red)   geodesic {geo.length:.2f} m (dashed)"
    img = render_arena(arena, scale, title=title)
    draw_path(img, arena, astar, scale, ASTAR, width=max(2, round(scale / 40)))
    draw_path(img, arena, geo, scale, GEODESIC, width=max(1, round(scale / 60)), dashed=True)
    draw_landmarks(img, arena, scale)  # markers on top of the paths
    _sample_items(img, arena, scale)
    return img


def _sample_items(img: Image.Image, arena: Arena, scale: float) -> None:
    if not arena.items:
        return
    from runtime.sim.items import Items

    items = Items(arena, 0, seed=1)
    draw_item_regions(img, arena, scale)
    draw_items(img, arena, items.position, items.radius,
               [arena.items[k].rgb for k in items.kind], scale)
