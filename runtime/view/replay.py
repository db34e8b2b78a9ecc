"""The replay viewer: a trace as ONE self-contained HTML file (no network, no external scripts).

``write_html(trace, "run.html")`` embeds the run as JSON in the page: positions quantised to
millimetres (little-endian int16, int32 for arenas over 32 m), headings to 1/256 turn, states
and LEDs as bytes (LED 255 = a failed robot), cumulative transition counts as int32, each typed
array base64-encoded; the arena's geometry comes along. The page draws it on a canvas in the
style of :mod:`runtime.view.frames` (discs in LED colours, ``red_yellow`` red with a yellow ring,
``dashed_magenta`` with a dashed rim, the formed path from its formation tick on) with the time,
the tick and a live count of robots per state, and has play/pause, speed, a scrub slider and
step buttons (keys: space, left/right arrows, Home/End). Floor patches are drawn under
everything, every light, the goal and nest where the arena has them; a trace with items shows
them (on the floor: discs in their kind's colour; carried: a small disc on the robot; gone: not
drawn; positions quantised like the robots', holders as int32) and counts them per kind in the
side panel; a trace with declared metrics lists their values at the frame shown.

Runs longer than ``max_frames`` records are subsampled (the page says "showing 1 tick in K").
``run.html?frame=N`` opens paused at frame N (reproducible screenshots); ``&speed=S`` sets the
speed (times real time).

For tests and scripting the page exposes ``window.replay``: ``frame``, ``frames`` (count),
``playing``, ``speed``, ``setFrame(n)``, ``play()``, ``pause()``, ``step(d)``,
``pixelOf(robot) -> [x, y]`` (canvas backing-store pixels, for ``getImageData``),
``worldToPixel(x, y)``, ``radiusPx`` (a robot's radius in those pixels), ``recordOf(frame)``
(the trace record a frame shows) and ``tickOf(frame)``. When a frame has been drawn ``<html>`` carries
``data-rendered="true"`` and ``data-frame="N"``.
"""

from __future__ import annotations

import base64
import functools
import json
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the drawing imports are deferred: `fsmlang --help` stays quick
    import numpy as np

    from runtime.sim.trace import Trace

DEAD_LED = 255


def _hex(rgb) -> str | None:
    if rgb is None:
        return None
    r, g, b = (int(v) for v in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def _b64(a: np.ndarray, dtype: str) -> str:
    import numpy as np

    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _pts(verts) -> list[list[float]]:
    return [[round(float(x), 4), round(float(y), 4)] for x, y in verts]


def replay_data(trace: Trace | str | Path, max_frames: int = 3000) -> dict:
    """The JSON document the page embeds (see the module docstring)."""
    import numpy as np

    from fsmlang import palette
    from runtime.sim.arena import FOOTBOT_RADIUS
    from runtime.view import picture as ac
    from runtime.view.frames import (
        DEAD_FILL,
        DEAD_MARK,
        DISC_EDGE,
        PATH_COLOUR,
        UNSEEN_STATE,
        as_trace,
        formed_path,
        frame_indices,
        item_kinds,
        label_transitions,
        led_style,
        state_colours,
        tick_stride,
        trace_arena,
    )

    tr = as_trace(trace)
    arena = trace_arena(tr)
    meta = tr.meta
    n_rec, n = tr.position.shape[:2]
    idx, k = frame_indices(n_rec, None, max(2, int(max_frames)))
    stride = tick_stride(tr)
    colours = list(meta.get("colours", palette.COLOURS))
    states = list(meta["states"])
    labels = list(meta.get("labels", []))

    pos = np.nan_to_num(tr.position[idx].astype(np.float64)) * 1000.0
    big = max(arena.width, arena.height) * 1000 > 32000 or np.abs(pos).max(initial=0) > 32000
    pos_type = "i4" if big else "i2"
    heading = np.round(np.mod(tr.heading[idx].astype(np.float64), 2 * np.pi) / (2 * np.pi) * 256)
    heading = np.mod(heading, 256).astype(np.uint8)
    led = np.clip(tr.led[idx], 0, 254).astype(np.uint8)
    led[~tr.alive[idx]] = DEAD_LED
    state = np.clip(tr.state[idx], 0, 255).astype(np.uint8)
    n_lab = max(1, len(labels))
    per_rec = np.zeros((n_rec, n_lab), dtype=np.int64)
    if tr.fired_count is not None:  # every firing, recorded tick or not
        per_rec[:, :len(labels)] = tr.fired_count[:, :len(labels)]
    else:  # an older trace: the firings of the recorded ticks
        fired = np.asarray(tr.fired)
        rr, cc = np.nonzero((fired >= 0) & (fired < len(labels)))
        np.add.at(per_rec, (rr, fired[rr, cc].astype(np.int64)), 1)
    fired_cum = np.cumsum(per_rec, axis=0)[idx][:, : len(labels)]

    path, formation_tick = formed_path(tr)
    s = meta.get("summary") or {}
    items = None
    kinds = item_kinds(tr)
    if tr.item_position is not None and kinds:
        ipos = np.round(np.nan_to_num(tr.item_position[idx].astype(np.float64)) * 1000.0)
        items = {
            "kinds": [{"name": k["name"], "radius": k["radius"], "fill": _hex(k["rgb"])} for k in kinds],
            "count": int(tr.item_kind.shape[0]),
            "kind": _b64(tr.item_kind, "u1" if len(kinds) < 256 else "<u2"),
            "kind_type": "u1" if len(kinds) < 256 else "u2",
            "pos": _b64(ipos, "<" + pos_type),
            "holder": _b64(tr.item_holder[idx], "<i4"),
            "delivered": _b64(tr.item_delivered[idx], "<i4"),
        }
    metrics = None
    if tr.metrics is not None and meta.get("metrics"):
        metrics = {"names": list(meta["metrics"]), "values": _b64(tr.metrics[idx], "<f8")}
    return {
        "format": "fsmlang-replay/1",
        "meta": {
            "behavior": meta.get("behavior", "?"), "arena": meta.get("arena", arena.name),
            "seed": meta.get("seed"), "robots": int(n), "tick_seconds": float(meta.get("tick_seconds", 0.1)),
            "states": states, "labels": labels, "colours": colours,
            "label_transitions": [None if p is None else list(p) for p in label_transitions(tr)],
            "formed": bool(path), "formation_tick": formation_tick,
            "path_length_m": s.get("path_length_m") if path else None,
            "ticks_run": s.get("ticks"), "records": int(n_rec),
        },
        "arena": {
            "name": arena.name, "width": arena.width, "height": arena.height,
            "nest": None if arena.nest is None else _pts(arena.nest), "start": _pts(arena.start),
            "obstacles": [_pts(o) for o in arena.obstacles],
            "light": None if arena.light_position is None else _pts([arena.light_position])[0],
            "lights": _pts([xy for xy, _ in arena.lights]),
            "goal": None if arena.goal is None else _pts([arena.goal])[0],
            "floor": [{"pts": _pts(p.shape.vertices), "fill": _hex(p.rgb)} for p in arena.floor],
        },
        "style": {
            "robot_radius": FOOTBOT_RADIUS,
            "leds": [{"name": c, "fill": _hex(st["fill"]), "ring": _hex(st["ring"]),
                      "dashed": st["dashed"]} for c, st in ((c, led_style(c)) for c in colours)],
            "state_colours": [None if c is None else _hex(palette.rgb(c)) for c in state_colours(tr)],
            "state_colour_names": state_colours(tr),
            "unseen": _hex(UNSEEN_STATE), "edge": _hex(DISC_EDGE), "dead": _hex(DEAD_FILL),
            "dead_mark": _hex(DEAD_MARK), "path": _hex(PATH_COLOUR),
            "floor": _hex(ac.FLOOR), "outside": _hex(ac.OUTSIDE), "wall": _hex(ac.WALL),
            "obstacle": _hex(ac.OBSTACLE), "obstacle_edge": _hex(ac.OBSTACLE_EDGE),
            "nest": _hex(ac.NEST), "start_edge": _hex(ac.START_EDGE), "light": _hex(ac.LIGHT),
            "light_edge": _hex(ac.LIGHT_EDGE), "goal": _hex(ac.GOAL), "text": _hex(ac.TEXT),
        },
        "path": _pts(path),
        "frames": int(len(idx)),
        "record_stride": int(k),
        "tick_stride": int(k * stride),
        "records": _b64(idx, "<i4"),
        "ticks": _b64(np.asarray(tr.tick)[idx], "<i4"),
        "pos_type": pos_type,
        "pos": _b64(np.round(pos), "<" + pos_type),
        "heading": _b64(heading, "u1"),
        "state": _b64(state, "u1"),
        "led": _b64(led, "u1"),
        "fired_cum": _b64(fired_cum, "<i4"),
        "items": items,
        "metrics": metrics,
    }


def _json_for_script(doc: dict) -> str:
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


@functools.cache
def _page() -> str:
    """The page (``replay.html``) with its script (``replay.js``) inlined: one file, no network."""
    here = resources.files("runtime.view")
    html = here.joinpath("replay.html").read_text(encoding="utf-8")
    return html.replace("__SCRIPT__", here.joinpath("replay.js").read_text(encoding="utf-8"))


def render_html(trace: Trace | str | Path, max_frames: int = 3000) -> str:
    """The replay page as a string."""
    doc = replay_data(trace, max_frames)
    m = doc["meta"]
    title = f"replay: {m['behavior']} @ {m['arena']}, seed {m['seed']}"
    esc = (title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
    head, _, tail = _page().partition("__DATA__")
    return head.replace("__TITLE__", esc) + _json_for_script(doc) + tail


def write_html(trace: Trace | str | Path, out_html: str | Path, max_frames: int = 3000) -> Path:
    """Write the replay page of ``trace`` (a :class:`Trace` or a ``.npz`` path) to ``out_html``;
    at most ``max_frames`` frames (longer runs show one tick in K). Returns ``out_html``."""
    out = Path(out_html)
    out.write_text(render_html(trace, max_frames), encoding="utf-8")
    return out


def write_replay(trace: Trace | str | Path, out: str | Path, *, max_frames: int | None = None,
                 every: int | None = None, fps: float | None = None, scale: float | None = None,
                 frame: int = -1) -> Path:
    """Write ``trace`` by ``out``'s suffix: ``.html`` the replay page (:func:`write_html`),
    ``.gif`` / ``.mp4`` an animation (:func:`runtime.view.frames.write_gif` / ``write_mp4``), ``.png``
    one frame (default the last). Options left None take each writer's default."""
    from runtime.view import frames

    suffix = Path(out).suffix.lower()
    kw = {k: v for k, v in (("every", every), ("fps", fps), ("scale", scale),
                            ("max_frames", max_frames)) if v is not None}
    if suffix in (".html", ".htm"):
        return write_html(trace, out, max_frames=max_frames or 3000)
    if suffix == ".gif":
        return frames.write_gif(trace, out, **kw)
    if suffix == ".mp4":
        return frames.write_mp4(trace, out, **kw)
    if suffix == ".png":
        return frames.save_frame_png(trace, frame, out, **({"scale": scale} if scale else {}))
    raise ValueError(f"{out}: the replay is written by suffix: .html, .gif, .mp4 or .png")


def find_chromium() -> str | None:
    """A Chromium binary: ``$FSMLANG_CHROMIUM``, else Debian's ``chromium`` on the PATH."""
    import os
    import shutil

    for c in (os.environ.get("FSMLANG_CHROMIUM"), shutil.which("chromium"),
              shutil.which("chromium-browser"), "/usr/bin/chromium"):
        if c and Path(c).is_file():
            return c
    return None


def screenshot(html: str | Path, out_png: str | Path, frame: int | None = None,
               width: int = 1200, height: int = 700, crop: bool = True) -> Path:
    """A PNG of the replay page ``html`` at ``frame`` (paused; None: the first), in headless
    Chromium driven by Playwright (``pip install playwright``, ``apt-get install chromium``;
    Playwright's own browser download is not used). ``crop`` trims the empty space below the
    page. Raises :class:`MissingExtraError` when either is missing."""
    from runtime.view.frames import MissingExtraError

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise MissingExtraError("screenshots need playwright: pip install playwright") from None
    exe = find_chromium()
    if exe is None:
        raise MissingExtraError("screenshots need Chromium: apt-get install chromium "
                                "(or set FSMLANG_CHROMIUM to a Chromium binary)")
    url = Path(html).resolve().as_uri() + ("" if frame is None else f"?frame={int(frame)}")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": width, "height": height},
                                    device_scale_factor=1)
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            page.wait_for_selector("html[data-rendered=true]", state="attached", timeout=15000)
            if errors:
                raise RuntimeError(f"{html}: the page failed: {errors[0]}")
            h = height
            if crop:
                h = min(height, int(page.evaluate(
                    "Math.ceil(document.querySelector('main').getBoundingClientRect().bottom) + 4")))
            page.screenshot(path=str(out_png), clip={"x": 0, "y": 0, "width": width, "height": h})
        finally:
            browser.close()
    return Path(out_png)
