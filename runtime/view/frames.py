"""Pictures of a run: one frame as PNG, the run as an animated GIF or an MP4.

Every frame is the arena picture of :func:`runtime.view.picture.render_arena` (drawn once, then
copied) with the robots on top, a title band (behaviour, arena, seed, time and tick) and a legend
strip below the arena with the live count of robots per state, each in its state's colour.

Robots are discs of the foot-bot radius in their LED colour (:mod:`fsmlang.palette`), with a
notch towards their heading. Two LED colours are drawn specially, as in the paper's Fig. 5:
``red_yellow`` is a red disc with a yellow ring and ``dashed_magenta`` (the goal founder) a magenta
disc with a dashed rim. A failed robot is a grey disc with a cross. The formed path
(``meta.summary.path``) is a dark green polyline from its formation tick on. Floor patches lie
under everything (:mod:`runtime.view.picture`); items on the floor are discs of their radius in
their kind's colour, a carried item a smaller disc on its robot, gone items are not drawn; the
legend counts each kind's deliveries.

The same style table (:func:`led_style`) drives the HTML replay (:mod:`runtime.view.replay`), so the
three views look alike. GIFs need only Pillow; MP4 needs the ``video`` extra (imageio-ffmpeg,
which ships its own ffmpeg binary).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from fsmlang import palette
from fsmlang.errors import FsmlangError
from runtime.sim.arena import FOOTBOT_RADIUS, Arena, ArenaError, load_arena
from runtime.sim.trace import Trace, TraceError, load_trace
from runtime.view.picture import (
    TEXT,
    _font,
    draw_items,
    draw_landmarks,
    layout,
    render_arena,
    world_to_pixel,
)

ROBOT_RADIUS = FOOTBOT_RADIUS
DISC_EDGE = (60, 60, 60)
DEAD_FILL = (200, 200, 200)
DEAD_MARK = (110, 110, 110)
PATH_COLOUR = (0, 110, 60)
UNSEEN_STATE = (200, 200, 200)
"""Colour of a state that no robot entered in the trace (its LED is unknown)."""
SPECIAL: dict[str, dict] = {
    "red_yellow": {"fill": "red", "ring": "yellow", "dashed": False},
    "dashed_magenta": {"fill": "dashed_magenta", "ring": "white", "dashed": True},
}


class MissingExtraError(FsmlangError, ImportError):
    """An optional dependency is not installed; the message says which ``pip install`` fixes it."""


# --------------------------------------------------------------------------- shared helpers


def as_trace(trace: Trace | str | Path) -> Trace:
    """A :class:`Trace` itself, or loaded from a ``.npz`` path."""
    if isinstance(trace, Trace):
        return trace
    return load_trace(trace)


def trace_arena(trace: Trace) -> Arena:
    """The arena a trace ran in: its ``meta.arena_file`` if that file still exists, else the
    arena named ``meta.arena``."""
    meta = trace.meta
    tried = []
    for key in ("arena_file", "arena"):
        ref = meta.get(key)
        if not ref:
            continue
        if key == "arena_file" and not Path(ref).is_file():
            tried.append(f"{ref} (missing)")
            continue
        try:
            return load_arena(ref)
        except ArenaError as err:
            tried.append(str(err))
    raise TraceError("cannot find the trace's arena: " + ("; ".join(tried) or "meta has no arena"))


def led_style(name: str) -> dict:
    """How a robot with LED ``name`` is drawn: ``fill`` and ``ring`` RGB (ring may be None) and
    whether the ring is ``dashed``."""
    spec = SPECIAL.get(name)
    if spec is None:
        return {"fill": palette.rgb(name), "ring": None, "dashed": False}
    return {"fill": palette.rgb(spec["fill"]), "ring": palette.rgb(spec["ring"]),
            "dashed": spec["dashed"]}


def state_colours(trace: Trace) -> list[str | None]:
    """Each state's colour name: its most frequent LED while alive robots are in it (ties go to
    the lower palette index); None for a state nobody entered."""
    n_states = len(trace.meta["states"])
    n_colours = len(trace.meta.get("colours", palette.COLOURS))
    colours = list(trace.meta.get("colours", palette.COLOURS))
    st = trace.state[trace.alive].astype(np.int64)
    led = trace.led[trace.alive].astype(np.int64)
    ok = (st >= 0) & (st < n_states) & (led >= 0) & (led < n_colours)
    table = np.bincount(st[ok] * n_colours + led[ok], minlength=n_states * n_colours)
    table = table.reshape(n_states, n_colours)
    return [colours[int(row.argmax())] if row.any() else None for row in table]


def label_transitions(trace: Trace) -> list[tuple[str, str] | None]:
    """Each transition label's ``(from, to)``: as the behaviour declares it when the trace's
    meta says (``transitions``), else as seen in the trace (the most frequent pair when the
    label fired; a record's state is the one after its firing, so with ``every`` > 1 a robot
    that fired two transitions between records shows the wrong source); None if it never
    fired in a recorded tick."""
    states = list(trace.meta["states"])
    labels = list(trace.meta.get("labels", []))
    declared = trace.meta.get("transitions")
    if declared is not None and len(declared) == len(labels):
        return [(src, dst) for src, dst in declared]
    out: list[tuple[str, str] | None] = [None] * len(labels)
    if len(trace.tick) < 2 or not labels:
        return out
    f = np.asarray(trace.fired[1:], dtype=np.int64)
    t, r = np.nonzero((f >= 0) & (f < len(labels)))
    if not len(t):
        return out
    lab = f[t, r]
    a = trace.state[t, r].astype(np.int64)
    b = trace.state[t + 1, r].astype(np.int64)
    ns = len(states)
    ok = (a >= 0) & (a < ns) & (b >= 0) & (b < ns)
    key = (lab[ok] * ns + a[ok]) * ns + b[ok]
    table = np.bincount(key, minlength=len(labels) * ns * ns).reshape(len(labels), ns * ns)
    for j, row in enumerate(table):
        if row.any():
            k = int(row.argmax())
            out[j] = (states[k // ns], states[k % ns])
    return out


def item_kinds(trace: Trace) -> list[dict]:
    """The trace's item kinds (``meta.items``): name, radius and RGB each ([] without items)."""
    out = []
    for k in trace.meta.get("items") or []:
        rgb = k.get("rgb")
        if not (isinstance(rgb, list) and len(rgb) == 3):
            g = round(255 * float(k.get("grey", 0.0)))
            rgb = [g, g, g]
        out.append({"name": str(k.get("name", "?")), "radius": float(k.get("radius", 0.05)),
                    "rgb": tuple(int(v) for v in rgb)})
    return out


def state_rgb(name: str | None) -> tuple[int, int, int]:
    return UNSEEN_STATE if name is None else palette.rgb(name)


def frame_indices(n_records: int, every: int | None = None,
                  max_frames: int | None = None) -> tuple[np.ndarray, int]:
    """``(indices, K)``: the trace records shown, one in ``K``, plus the last record. ``K`` is
    ``every`` if given, else the smallest stride giving at most ``max_frames`` frames (1 when
    ``max_frames`` is None)."""
    if n_records <= 0:
        raise TraceError("the trace has no records")
    if every is None:
        if not max_frames or n_records <= max_frames:
            every = 1
        else:  # 0, K, 2K, ... <= n - 1 gives at most max_frames records
            every = math.ceil((n_records - 1) / max(1, max_frames - 1))
    every = max(1, int(every))
    idx = np.arange(0, n_records, every)
    if idx[-1] != n_records - 1 and (max_frames is None or len(idx) < max_frames):
        idx = np.append(idx, n_records - 1)
    return idx, every


def tick_stride(trace: Trace) -> int:
    """Ticks between two records of the trace (``--trace-every``), 1 for a single record."""
    t = np.asarray(trace.tick)
    if len(t) < 2:
        return 1
    return max(1, int(np.median(np.diff(t))))


def state_counts(trace: Trace, record: int) -> np.ndarray:
    """Alive robots per state at one record."""
    n = len(trace.meta["states"])
    s = trace.state[record][trace.alive[record]].astype(np.int64)
    return np.bincount(s[(s >= 0) & (s < n)], minlength=n)


def formed_path(trace: Trace) -> tuple[list[list[float]], int | None]:
    """``(points, formation_tick)`` of the formed path, ``([], None)`` if none formed."""
    s = trace.meta.get("summary") or {}
    pts = [list(map(float, p)) for p in (s.get("path") or [])]
    if not s.get("formed") or len(pts) < 2:
        return [], None
    ft = s.get("formation_tick")
    return pts, (None if ft is None else int(ft))


def run_title(trace: Trace) -> str:
    m = trace.meta
    return (f"{m.get('behavior', '?')} @ {m.get('arena', '?')}, seed {m.get('seed', '?')}, "
            f"{trace.position.shape[1]} robots")


# --------------------------------------------------------------------------- Pillow frames


@dataclass
class _Legend:
    rows: list[list[tuple[int, float]]]  # per row: (state index, x offset)
    row_h: int
    height: int


class FrameRenderer:
    """Draws frames of one trace at ``scale`` px/m; the arena background is drawn once."""

    def __init__(self, trace: Trace | str | Path, scale: float = 100.0):
        self.trace = as_trace(trace)
        if len(self.trace.tick) == 0:
            raise TraceError("the trace has no records")
        self.scale = float(scale)
        self.arena = trace_arena(self.trace)
        self.colour_names = list(self.trace.meta.get("colours", palette.COLOURS))
        self.styles = [led_style(c) for c in self.colour_names]
        self.states = list(self.trace.meta["states"])
        self.state_colours = state_colours(self.trace)
        self.path, self.formation_tick = formed_path(self.trace)
        self.tick_seconds = float(self.trace.meta.get("tick_seconds", 0.1))
        self.font = _font(max(11, round(0.15 * self.scale)))
        self.small = _font(max(11, round(0.13 * self.scale)))
        arena_img = render_arena(self.arena, self.scale, title=" ")
        self.margin, self.band = layout(self.scale)
        self.item_kinds = item_kinds(self.trace) if self.trace.item_position is not None else []
        self.legend = self._legend_layout(arena_img.width)
        self.background = Image.new("RGB", (arena_img.width, arena_img.height + self.legend.height),
                                    (255, 255, 255))
        self.background.paste(arena_img, (0, 0))
        self.arena_height = arena_img.height
        self._draw_legend_swatches(ImageDraw.Draw(self.background))
        self.r_px = ROBOT_RADIUS * self.scale

    @property
    def size(self) -> tuple[int, int]:
        return self.background.size

    def pixel_of(self, record: int, robot: int) -> tuple[float, float]:
        """Pixel (x, y) of a robot's centre in the frame of ``record``."""
        p = world_to_pixel(self.arena, self.trace.position[record, robot], self.scale)
        return float(p[0]), float(p[1])

    # -- legend ----------------------------------------------------------------------------
    def _legend_layout(self, width: int) -> _Legend:
        d = ImageDraw.Draw(Image.new("RGB", (1, 1)))
        sw = self.small.size if hasattr(self.small, "size") else 11
        row_h = round(max(sw, 10) * 1.7)
        x0 = self.margin
        rows: list[list[tuple[int, float]]] = [[]]
        x = x0
        digits = len(str(self.trace.position.shape[1]))
        most = int(self.trace.item_delivered.max(initial=0)) if self.item_kinds else 0
        # states, then each item kind's deliveries
        entries = [f"{name}: {'8' * digits}" for name in self.states] + [
            f"{k['name']} delivered: {'8' * len(str(most))}" for k in self.item_kinds]
        for i, text in enumerate(entries):
            w = row_h + d.textlength(text, font=self.small) + row_h * 0.8
            if rows[-1] and x + w > width - self.margin:
                rows.append([])
                x = x0
            rows[-1].append((i, x))
            x += w
        return _Legend(rows, row_h, row_h * len(rows) + self.margin // 2)

    def _draw_legend_swatches(self, d: ImageDraw.ImageDraw) -> None:
        r = self.legend.row_h * 0.32
        for k, row in enumerate(self.legend.rows):
            cy = self.arena_height + k * self.legend.row_h + self.legend.row_h / 2
            for i, x in row:
                if i >= len(self.states):  # an item kind: a disc of its colour
                    fill = self.item_kinds[i - len(self.states)]["rgb"]
                    d.ellipse([x + r / 2, cy - r / 2, x + 1.5 * r, cy + r / 2], fill=fill, outline=DISC_EDGE)
                    continue
                name = self.state_colours[i]
                fill = state_rgb(name)
                d.ellipse([x, cy - r, x + 2 * r, cy + r], fill=fill, outline=DISC_EDGE)

    # -- one frame -------------------------------------------------------------------------
    def render(self, record: int) -> Image.Image:
        tr = self.trace
        img = self.background.copy()
        d = ImageDraw.Draw(img)
        tick = int(tr.tick[record])
        if self.path and (self.formation_tick is None or tick >= self.formation_tick):
            pts = [tuple(p) for p in world_to_pixel(self.arena, self.path, self.scale).tolist()]
            d.line(pts, fill=PATH_COLOUR, width=max(2, round(self.scale / 30)), joint="curve")
            draw_landmarks(img, self.arena, self.scale)
        has_items = tr.item_position is not None and len(self.item_kinds)
        if has_items:
            holder, kind = tr.item_holder[record], tr.item_kind.astype(np.int64)
            lying = holder == -1
            draw_items(img, self.arena, tr.item_position[record][lying],
                       [self.item_kinds[k]["radius"] for k in kind[lying]],
                       [self.item_kinds[k]["rgb"] for k in kind[lying]], self.scale)
        pos = world_to_pixel(self.arena, tr.position[record], self.scale)
        heading = tr.heading[record]
        alive = tr.alive[record]
        led = tr.led[record]
        order = np.concatenate([np.flatnonzero(~alive), np.flatnonzero(alive)])
        for i in order:
            self._robot(d, pos[i], float(heading[i]), int(led[i]), bool(alive[i]))
        if has_items:  # a carried item rides on its robot
            held = holder >= 0
            draw_items(img, self.arena, tr.item_position[record][held],
                       [min(self.item_kinds[k]["radius"], 0.45 * ROBOT_RADIUS) for k in kind[held]],
                       [self.item_kinds[k]["rgb"] for k in kind[held]], self.scale)
        # title band: run, time and tick
        t = tick * self.tick_seconds
        text = f"{run_title(tr)}  |  t = {t:.1f} s, tick {tick}"
        d.text((self.margin, self.band / 2), text, fill=TEXT, font=self.font, anchor="lm")
        # legend counts
        counts = state_counts(tr, record)
        for k, row in enumerate(self.legend.rows):
            cy = self.arena_height + k * self.legend.row_h + self.legend.row_h / 2
            for i, x in row:
                if i >= len(self.states):
                    k = i - len(self.states)
                    label = f"{self.item_kinds[k]['name']} delivered: {int(tr.item_delivered[record, k])}"
                else:
                    label = f"{self.states[i]}: {counts[i]}"
                d.text((x + self.legend.row_h * 0.85, cy), label, fill=TEXT, font=self.small, anchor="lm")
        return img

    def _robot(self, d: ImageDraw.ImageDraw, c, heading: float, led: int, alive: bool) -> None:
        x, y = float(c[0]), float(c[1])
        r = self.r_px
        box = [x - r, y - r, x + r, y + r]
        if not alive:
            d.ellipse(box, fill=DEAD_FILL, outline=DEAD_MARK)
            k = r * 0.55
            d.line([x - k, y - k, x + k, y + k], fill=DEAD_MARK, width=max(1, round(r / 5)))
            d.line([x - k, y + k, x + k, y - k], fill=DEAD_MARK, width=max(1, round(r / 5)))
            return
        st = self.styles[led] if 0 <= led < len(self.styles) else led_style("black")
        ring = st["ring"]
        if ring is not None and not st["dashed"]:
            d.ellipse(box, fill=ring, outline=DISC_EDGE)
            ri = r * 0.6
            d.ellipse([x - ri, y - ri, x + ri, y + ri], fill=st["fill"])
        else:
            d.ellipse(box, fill=st["fill"], outline=DISC_EDGE)
            if ring is not None:  # dashed rim: light gaps every 45 degrees
                w = max(1, round(r * 0.28))
                for a in range(0, 360, 45):
                    d.arc(box, a, a + 20, fill=ring, width=w)
        dark = sum(st["fill"]) < 300
        ux, uy = math.cos(heading), -math.sin(heading)
        d.line([x + 0.45 * r * ux, y + 0.45 * r * uy, x + 0.95 * r * ux, y + 0.95 * r * uy],
               fill=(235, 235, 235) if dark else (30, 30, 30), width=max(1, round(r / 5)))

    def frames(self, records: Sequence[int]) -> Iterator[Image.Image]:
        for i in records:
            yield self.render(int(i))


def render_frame(trace: Trace | str | Path, frame: int, scale: float = 100.0) -> Image.Image:
    """Record ``frame`` of the trace (negative counts from the end) as an RGB picture."""
    r = FrameRenderer(trace, scale)
    n = len(r.trace.tick)
    if not -n <= frame < n:
        raise IndexError(f"frame {frame} out of range: the trace has {n} records")
    return r.render(frame % n)


def save_frame_png(trace: Trace | str | Path, frame: int, out: str | Path,
                   scale: float = 100.0) -> Path:
    """Write record ``frame`` of the trace to the PNG ``out``."""
    render_frame(trace, frame, scale).save(out, format="PNG")
    return Path(out)


class _Quantiser:
    """RGB -> palette image with exact colours where the palette has them, else the nearest
    (Pillow's own quantize approximates, e.g. maps white onto the 250-grey floor). A lazily
    filled 24-bit lookup table keeps it at a few milliseconds a frame."""

    def __init__(self, pal: Image.Image):
        flat = pal.getpalette()[: 256 * 3]
        self.palette_flat = flat
        self.colours = np.asarray(flat, dtype=np.int64).reshape(-1, 3)
        self.lut = np.full(1 << 24, -1, dtype=np.int16)

    def __call__(self, img: Image.Image) -> Image.Image:
        a = np.asarray(img.convert("RGB"), dtype=np.int32)
        keys = (a[..., 0] << 16) | (a[..., 1] << 8) | a[..., 2]
        idx = self.lut[keys]
        missing = idx < 0
        if missing.any():
            k = np.unique(keys[missing]).astype(np.int64)
            rgb = np.stack([(k >> 16) & 255, (k >> 8) & 255, k & 255], axis=-1)
            d = ((rgb[:, None, :] - self.colours[None, :, :]) ** 2).sum(axis=-1)
            self.lut[k] = d.argmin(axis=1)
            idx = self.lut[keys]
        out = Image.frombytes("P", img.size, idx.astype(np.uint8).tobytes())
        out.putpalette(self.palette_flat)
        return out


def _gif_palette(renderer: FrameRenderer) -> Image.Image:
    cols: list[tuple[int, int, int]] = []
    seen = set()

    def add(c):
        c = tuple(int(v) for v in c)
        if c not in seen and len(cols) < 256:
            seen.add(c)
            cols.append(c)

    for st in renderer.styles:
        add(st["fill"])
        if st["ring"] is not None:
            add(st["ring"])
    for c in (DISC_EDGE, DEAD_FILL, DEAD_MARK, PATH_COLOUR, UNSEEN_STATE, TEXT, (235, 235, 235),
              (30, 30, 30), (255, 255, 255), (0, 0, 0)):
        add(c)
    for c in palette.LANDMARKS.values():
        add(c)
    for k in renderer.item_kinds:
        add(k["rgb"])
    bg = renderer.background.getcolors(1 << 20) or []
    for _, c in sorted(bg, reverse=True)[:160]:
        add(c)
    for g in range(0, 256, 8):
        add((g, g, g))
    flat = [v for c in cols for v in c]
    flat += flat[:3] * (256 - len(cols))
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat)
    return pal


def write_gif(trace: Trace | str | Path, out: str | Path, fps: float = 10, every: int | None = None,
              scale: float = 60.0, max_frames: int = 600) -> Path:
    """An animated GIF of the run: one record in ``every`` (default: as few as keep at most
    ``max_frames`` frames), ``fps`` frames a second, ``scale`` px/m. Returns ``out``."""
    r = FrameRenderer(trace, scale)
    idx, _ = frame_indices(len(r.trace.tick), every, None if every else max_frames)
    quantise = _Quantiser(_gif_palette(r))
    frames = [quantise(f) for f in r.frames(idx)]
    duration = max(20, round(1000 / float(fps)))
    frames[0].save(out, format="GIF", save_all=True, append_images=frames[1:], duration=duration,
                   loop=0, optimize=False)
    return Path(out)


def _ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError:
        raise MissingExtraError("writing MP4 needs imageio-ffmpeg, which is not installed: "
                                "pip install 'fsmlang[video]'") from None
    return imageio_ffmpeg


def write_mp4(trace: Trace | str | Path, out: str | Path, fps: float = 30, every: int | None = None,
              scale: float = 100.0, max_frames: int = 3000, quality: int = 23) -> Path:
    """An H.264 MP4 of the run (needs the ``video`` extra). ``every``/``max_frames`` as for
    :func:`write_gif`; ``quality`` is x264's CRF (lower is better). Frames are padded with white
    to a multiple of 16 pixels, never scaled, so pixel positions match :class:`FrameRenderer`."""
    ffmpeg = _ffmpeg()
    r = FrameRenderer(trace, scale)
    idx, _ = frame_indices(len(r.trace.tick), every, None if every else max_frames)
    w, h = r.size
    W, H = -(-w // 16) * 16, -(-h // 16) * 16
    writer = ffmpeg.write_frames(str(out), (W, H), fps=float(fps), codec="libx264",
                                 pix_fmt_in="rgb24", pix_fmt_out="yuv420p", macro_block_size=16,
                                 ffmpeg_log_level="error",
                                 output_params=["-crf", str(int(quality)), "-movflags", "+faststart"])
    writer.send(None)
    canvas = Image.new("RGB", (W, H), (255, 255, 255))
    try:
        for f in r.frames(idx):
            canvas.paste(f, (0, 0))
            writer.send(canvas.tobytes())
    finally:
        writer.close()
    return Path(out)
