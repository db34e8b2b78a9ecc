"""The replay viewer: a trace as ONE self-contained HTML file (no network, no external scripts).

``write_html(trace, "run.html")`` embeds the run as JSON in the page: positions quantised to
millimetres (little-endian int16, int32 for arenas over 32 m), headings to 1/256 turn, states
and LEDs as bytes (LED 255 = a failed robot), cumulative transition counts as int32, each typed
array base64-encoded; the arena's geometry comes along. The page draws it on a canvas in the
style of :mod:`runtime.view.frames` (discs in LED colours, ``red_yellow`` red with a yellow ring,
``dashed_magenta`` with a dashed rim, the formed path from its formation tick on) with the time,
the tick and a live count of robots per state, and has play/pause, speed, a scrub slider and
step buttons (keys: space, left/right arrows, Home/End).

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
import json
import sys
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
            "nest": _pts(arena.nest), "start": _pts(arena.start),
            "obstacles": [_pts(o) for o in arena.obstacles],
            "light": _pts([arena.light_position])[0], "goal": _pts([arena.goal])[0],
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
    }


def _json_for_script(doc: dict) -> str:
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render_html(trace: Trace | str | Path, max_frames: int = 3000) -> str:
    """The replay page as a string."""
    doc = replay_data(trace, max_frames)
    m = doc["meta"]
    title = f"replay: {m['behavior']} @ {m['arena']}, seed {m['seed']}"
    esc = (title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
    head, _, tail = TEMPLATE.partition("__DATA__")
    return head.replace("__TITLE__", esc) + _json_for_script(doc) + tail


def write_html(trace: Trace | str | Path, out_html: str | Path, max_frames: int = 3000) -> Path:
    """Write the replay page of ``trace`` (a :class:`Trace` or a ``.npz`` path) to ``out_html``;
    at most ``max_frames`` frames (longer runs show one tick in K). Returns ``out_html``."""
    out = Path(out_html)
    out.write_text(render_html(trace, max_frames), encoding="utf-8")
    return out


REPLAY_SUFFIXES = (".html", ".gif", ".mp4", ".png")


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


# --------------------------------------------------------------------------- CLI glue


def check_replay_target(out: str | Path) -> str | None:
    """Why ``out`` cannot be written as a replay (a bad suffix, the ``video`` extra missing for
    ``.mp4``), or None. ``fsmlang simulate --replay`` asks before the run, not after it."""
    suffix = Path(out).suffix.lower()
    if suffix not in REPLAY_SUFFIXES + (".htm",):
        return f"--replay {out}: write .html, .gif, .mp4 or .png"
    if suffix == ".mp4":
        import importlib.util

        if importlib.util.find_spec("imageio_ffmpeg") is None:
            return (f"--replay {out}: writing MP4 needs imageio-ffmpeg, which is not installed: "
                    "pip install 'fsmlang[video]'")
    return None


def add_replay_options(p, simulate: bool = False) -> None:
    """The drawing options of ``fsmlang replay`` (and, with ``simulate``, ``--replay FILE`` for
    ``fsmlang simulate``)."""
    if simulate:
        p.add_argument("--replay", metavar="FILE",
                       help="draw the run to FILE: .html (a self-contained viewer), .gif, .mp4 "
                            "(needs fsmlang[video]) or .png (the last frame)")
    p.add_argument("--max-frames", type=int, metavar="N",
                   help="at most N frames (default: 3000 in HTML, 600 in GIF, 3000 in MP4)")
    p.add_argument("--every", type=int, metavar="K", help="GIF/MP4: draw one trace record in K")
    p.add_argument("--fps", type=float, help="GIF/MP4 frames a second (default 10 GIF, 30 MP4)")
    p.add_argument("--scale", type=float, metavar="PX", help="GIF/MP4/PNG pixels per metre")


def _report(fn, *args, **kw) -> int:
    from runtime.view.frames import MissingExtraError, TraceError

    try:
        out = fn(*args, **kw)
    except (MissingExtraError, TraceError, ValueError, IndexError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _replay_kw(args) -> dict:
    return {"max_frames": args.max_frames, "every": args.every, "fps": args.fps,
            "scale": args.scale}


def replay_after_simulate(writer, meta: dict, args) -> int:
    """``fsmlang simulate --replay FILE``: draw the recorded run (``writer``, a TraceWriter) to
    ``args.replay``. 0, or 2 with ``error: ...`` on stderr."""
    from runtime.view.frames import trace_from_writer

    return _report(lambda: write_replay(trace_from_writer(writer, meta), args.replay,
                                        **_replay_kw(args)))


def cmd_replay(args) -> int:
    """``fsmlang replay TRACE -o OUT [--screenshot PNG]``."""
    rc = _report(write_replay, args.trace, args.output, frame=args.frame, **_replay_kw(args))
    if rc or not args.screenshot:
        return rc
    if Path(args.output).suffix.lower() != ".html":
        print("error: --screenshot photographs the HTML viewer; give -o OUT.html", file=sys.stderr)
        return 2
    frame = 10**9 if args.frame < 0 else args.frame  # the page clamps: -1 means the last frame
    return _report(screenshot, args.output, args.screenshot, frame=frame)


def cmd_plot(args) -> int:
    """``fsmlang plot TRACE -o OUT.png``."""
    from runtime.view.plots import plot_states

    return _report(plot_states, args.trace, args.output, bins=args.bins,
                   size=(args.width / args.dpi, args.height / args.dpi), dpi=args.dpi)


def register(sub) -> None:
    """Add ``fsmlang replay`` and ``fsmlang plot`` to an argparse subparsers object."""
    p = sub.add_parser("replay", help="draw a trace: an HTML viewer, a GIF, an MP4 or a PNG frame")
    p.add_argument("trace", metavar="TRACE", help="a trace from `fsmlang simulate --trace`")
    p.add_argument("-o", "--output", default="run.html",
                   help="OUT.html, .gif, .mp4 or .png (by suffix; default run.html)")
    p.add_argument("--frame", type=int, default=-1, help="PNG: which trace record (default last)")
    p.add_argument("--screenshot", metavar="PNG",
                   help="also photograph the HTML viewer at --frame in headless chromium (needs playwright)")
    add_replay_options(p)
    p.set_defaults(run=cmd_replay)

    p = sub.add_parser("plot", help="plot robots per state and transitions fired over time")
    p.add_argument("trace", metavar="TRACE", help="a trace from `fsmlang simulate --trace`")
    p.add_argument("-o", "--output", default="states.png", help="the PNG (default states.png)")
    p.add_argument("--bins", type=int, help="time bins for the transition counts (default 50)")
    p.add_argument("--width", type=int, default=1000, help="pixels (default 1000)")
    p.add_argument("--height", type=int, default=600, help="pixels (default 600)")
    p.add_argument("--dpi", type=float, default=100.0)
    p.set_defaults(run=cmd_plot)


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


TEMPLATE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>__TITLE__</title>
<style>
  :root { --fg: #141414; --muted: #666; --line: #ddd; --bg: #fff; --panel: #f6f6f6; }
  * { box-sizing: border-box; }
  html, body { margin: 0; background: var(--bg); color: var(--fg);
    font: 14px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; }
  header { padding: 8px 14px 4px; display: flex; gap: 14px; align-items: baseline; flex-wrap: wrap; }
  header h1 { font-size: 17px; margin: 0; font-weight: 600; }
  header .sub { color: var(--muted); }
  .note { color: #8a4b00; background: #fff3df; border: 1px solid #f1d4a3; border-radius: 4px;
    padding: 0 6px; }
  main { display: flex; gap: 12px; padding: 0 14px 10px; align-items: flex-start; }
  #stage { flex: 0 0 auto; }
  canvas { display: block; border-radius: 3px; }
  #controls { display: flex; gap: 6px; align-items: center; margin-top: 6px; }
  #controls button { font: inherit; min-width: 34px; height: 28px; border: 1px solid #bbb;
    background: #fafafa; border-radius: 4px; cursor: pointer; }
  #controls button:hover { background: #eee; }
  #scrub { flex: 1 1 auto; min-width: 120px; }
  #readout { font-variant-numeric: tabular-nums; color: var(--fg); white-space: nowrap; }
  select { font: inherit; height: 28px; }
  aside { flex: 1 1 240px; min-width: 220px; max-width: 320px; background: var(--panel);
    border: 1px solid var(--line); border-radius: 6px; padding: 8px 10px; }
  aside h2 { font-size: 13px; text-transform: uppercase; letter-spacing: .04em; color: var(--muted);
    margin: 6px 0 4px; font-weight: 600; }
  table { border-collapse: collapse; width: 100%; }
  td { padding: 1px 2px; vertical-align: middle; }
  td.n { text-align: right; font-variant-numeric: tabular-nums; width: 3.5em; }
  tr.zero td { color: #999; }
  .sw { display: inline-block; width: 13px; height: 13px; border-radius: 50%;
    border: 1px solid #3c3c3c; vertical-align: -2px; }
  .muted { color: var(--muted); }
  kbd { font: 11px monospace; border: 1px solid #ccc; border-radius: 3px; padding: 0 3px; background: #fff; }
</style>
</head>
<body>
<header>
  <h1 id="title"></h1><span class="sub" id="subtitle"></span><span class="note" id="note" hidden></span>
</header>
<main>
  <div id="stage">
    <canvas id="view" aria-label="arena and robots"></canvas>
    <div id="controls">
      <button id="back" title="step back (left arrow)">&#9664;&#9646;</button>
      <button id="playpause" title="play / pause (space)">&#9654;</button>
      <button id="fwd" title="step forward (right arrow)">&#9646;&#9654;</button>
      <input id="scrub" type="range" min="0" value="0" step="1" aria-label="frame">
      <label>speed <select id="speed"></select></label>
      <span id="readout"></span>
    </div>
  </div>
  <aside>
    <h2>Robots per state</h2>
    <table id="states"></table>
    <h2>Transitions fired so far</h2>
    <table id="labels"></table>
    <h2>Path</h2>
    <div id="pathinfo"></div>
    <p class="muted" style="margin:10px 0 0;font-size:12px">
      <kbd>space</kbd> play/pause &nbsp;<kbd>&larr;</kbd><kbd>&rarr;</kbd> step
      (<kbd>shift</kbd> 10) &nbsp;<kbd>Home</kbd><kbd>End</kbd><br>
      <code>?frame=N</code> in the address opens frame N, paused.</p>
  </aside>
</main>
<script type="application/json" id="trace-data">__DATA__</script>
<script>
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("trace-data").textContent);
  const M = D.meta, A = D.arena, S = D.style;
  const F = D.frames, N = M.robots, L = M.labels.length, NS = M.states.length;

  function bytes(b64) {
    const s = atob(b64), out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out;
  }
  const posBuf = bytes(D.pos).buffer;
  const POS = D.pos_type === "i4" ? new Int32Array(posBuf) : new Int16Array(posBuf);
  const HEAD = bytes(D.heading), STATE = bytes(D.state), LED = bytes(D.led);
  const TICKS = new Int32Array(bytes(D.ticks).buffer), RECS = new Int32Array(bytes(D.records).buffer);
  const FIRED = new Int32Array(bytes(D.fired_cum).buffer);
  const DEAD = 255;

  // ---------------------------------------------------------------- layout
  const canvas = document.getElementById("view");
  const ctx = canvas.getContext("2d");
  const BAND = 30, MARGIN = 14;
  let scale = 100, dpr = 1, cssW = 0, cssH = 0, bg = null;

  function fitScale() {
    const aside = document.querySelector("aside");
    const availW = Math.max(300, window.innerWidth - 28 - 12 - Math.max(220, Math.min(320, aside.offsetWidth || 240)));
    const head = document.querySelector("header").offsetHeight;
    const availH = Math.max(200, window.innerHeight - head - 50);
    const s = Math.min((availW - 2 * MARGIN) / A.width, (availH - 2 * MARGIN - BAND) / A.height);
    return Math.max(30, Math.min(260, Math.floor(s)));
  }
  function X(x) { return (MARGIN + x * scale) * dpr; }
  function Y(y) { return (BAND + MARGIN + (A.height - y) * scale) * dpr; }

  function resize() {
    scale = fitScale();
    dpr = window.devicePixelRatio || 1;
    cssW = Math.round(A.width * scale + 2 * MARGIN);
    cssH = Math.round(A.height * scale + 2 * MARGIN + BAND);
    canvas.style.width = cssW + "px"; canvas.style.height = cssH + "px";
    canvas.width = Math.round(cssW * dpr); canvas.height = Math.round(cssH * dpr);
    document.getElementById("controls").style.width = cssW + "px";
    bg = drawBackground();
    draw();
  }

  function poly(c, pts) {
    c.beginPath();
    pts.forEach((p, i) => (i ? c.lineTo(X(p[0]), Y(p[1])) : c.moveTo(X(p[0]), Y(p[1]))));
    c.closePath();
  }
  function disc(c, x, y, r, fill, stroke, lw) {
    c.beginPath(); c.arc(x, y, r, 0, 2 * Math.PI);
    if (fill) { c.fillStyle = fill; c.fill(); }
    if (stroke) { c.strokeStyle = stroke; c.lineWidth = lw || dpr; c.stroke(); }
  }
  function drawBackground() {
    const off = document.createElement("canvas");
    off.width = canvas.width; off.height = canvas.height;
    const c = off.getContext("2d");
    c.fillStyle = S.outside; c.fillRect(0, 0, off.width, off.height);
    const box = [[0, 0], [A.width, 0], [A.width, A.height], [0, A.height]];
    poly(c, box); c.fillStyle = S.floor; c.fill();
    poly(c, A.nest); c.fillStyle = S.nest; c.fill();
    poly(c, A.start); c.setLineDash([6 * dpr, 5 * dpr]); c.strokeStyle = S.start_edge;
    c.lineWidth = 1.5 * dpr; c.stroke(); c.setLineDash([]);
    for (const o of A.obstacles) {
      poly(c, o); c.fillStyle = S.obstacle; c.fill(); c.strokeStyle = S.obstacle_edge;
      c.lineWidth = dpr; c.stroke();
    }
    poly(c, box); c.strokeStyle = S.wall; c.lineWidth = Math.max(2, scale / 30) * dpr; c.stroke();
    drawLandmarks(c);
    return off;
  }
  function drawLandmarks(c) {
    disc(c, X(A.light[0]), Y(A.light[1]), Math.max(3, 0.08 * scale) * dpr, S.light, S.light_edge,
         Math.max(1, scale / 80) * dpr);
    disc(c, X(A.goal[0]), Y(A.goal[1]), 0.30 * scale * dpr, null, "#ffbedc", dpr);
    disc(c, X(A.goal[0]), Y(A.goal[1]), Math.max(3, 0.09 * scale) * dpr, S.goal, null);
  }

  // ---------------------------------------------------------------- drawing a frame
  let frame = 0, playing = false, speed = 1;
  function px(f, i) {
    const o = (f * N + i) * 2;
    return [X(POS[o] / 1000), Y(POS[o + 1] / 1000)];
  }
  function drawRobot(f, i) {
    const k = f * N + i, led = LED[k];
    const [x, y] = px(f, i);
    const r = S.robot_radius * scale * dpr;
    if (led === DEAD) {
      disc(ctx, x, y, r, S.dead, S.dead_mark, dpr);
      const q = r * 0.55;
      ctx.beginPath(); ctx.moveTo(x - q, y - q); ctx.lineTo(x + q, y + q);
      ctx.moveTo(x - q, y + q); ctx.lineTo(x + q, y - q);
      ctx.strokeStyle = S.dead_mark; ctx.lineWidth = Math.max(1, r / 5); ctx.stroke();
      return;
    }
    const st = S.leds[led] || S.leds[0];
    if (st.ring && !st.dashed) {
      disc(ctx, x, y, r, st.ring, S.edge, dpr);
      disc(ctx, x, y, r * 0.6, st.fill, null);
    } else {
      disc(ctx, x, y, r, st.fill, S.edge, dpr);
      if (st.ring) {               // dashed rim
        ctx.beginPath(); ctx.arc(x, y, r * 0.84, 0, 2 * Math.PI);
        ctx.setLineDash([r * 0.5, r * 0.5]); ctx.strokeStyle = st.ring;
        ctx.lineWidth = r * 0.26; ctx.stroke(); ctx.setLineDash([]);
      }
    }
    const h = HEAD[k] / 256 * 2 * Math.PI, ux = Math.cos(h), uy = -Math.sin(h);
    const fill = st.fill, dark = parseInt(fill.slice(1, 3), 16) + parseInt(fill.slice(3, 5), 16) + parseInt(fill.slice(5, 7), 16) < 300;
    ctx.beginPath(); ctx.moveTo(x + 0.45 * r * ux, y + 0.45 * r * uy);
    ctx.lineTo(x + 0.95 * r * ux, y + 0.95 * r * uy);
    ctx.strokeStyle = dark ? "#ebebeb" : "#1e1e1e"; ctx.lineWidth = Math.max(1, r / 5);
    ctx.lineCap = "round"; ctx.stroke(); ctx.lineCap = "butt";
  }
  function fmtTime(sec) {
    if (sec < 60) return sec.toFixed(1) + " s";
    const m = Math.floor(sec / 60), s = sec - 60 * m;
    return m + " min " + s.toFixed(1).padStart(4, "0") + " s";
  }
  function draw() {
    if (!bg) return;
    const f = frame, tick = TICKS[f];
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.drawImage(bg, 0, 0);
    if (D.path.length > 1 && (M.formation_tick === null || tick >= M.formation_tick)) {
      ctx.beginPath();
      D.path.forEach((p, i) => (i ? ctx.lineTo(X(p[0]), Y(p[1])) : ctx.moveTo(X(p[0]), Y(p[1]))));
      ctx.strokeStyle = S.path; ctx.globalAlpha = 0.85; ctx.lineJoin = "round";
      ctx.lineWidth = Math.max(2, scale / 30) * dpr; ctx.stroke(); ctx.globalAlpha = 1;
      drawLandmarks(ctx);
    }
    for (let i = 0; i < N; i++) if (LED[f * N + i] === DEAD) drawRobot(f, i);
    for (let i = 0; i < N; i++) if (LED[f * N + i] !== DEAD) drawRobot(f, i);
    // title band
    const t = tick * M.tick_seconds;
    ctx.fillStyle = S.text; ctx.textBaseline = "middle";
    ctx.font = (15 * dpr) + "px system-ui, 'DejaVu Sans', sans-serif";
    ctx.fillText("t = " + fmtTime(t) + "    tick " + tick, MARGIN * dpr, BAND / 2 * dpr + 2 * dpr);
    ctx.textAlign = "right"; ctx.fillStyle = "#666";
    ctx.fillText("frame " + f + " / " + (F - 1), canvas.width - MARGIN * dpr, BAND / 2 * dpr + 2 * dpr);
    ctx.textAlign = "left";
    updatePanel(f);
    slider.value = String(f);
    readout.textContent = "t = " + fmtTime(t) + ", tick " + tick;
    const root = document.documentElement;
    root.dataset.frame = String(f); root.dataset.rendered = "true";
  }

  // ---------------------------------------------------------------- side panel
  const stateRows = [], labelRows = [];
  function swatch(colour, name) {
    const s = document.createElement("span");
    s.className = "sw";
    const led = S.leds.find(l => l.name === name);
    if (led && led.ring && !led.dashed) {
      s.style.background = led.fill; s.style.boxShadow = "inset 0 0 0 3px " + led.ring;
    } else if (led && led.dashed) {
      s.style.background = led.fill; s.style.border = "2px dashed " + led.fill;
      s.style.outline = "1px solid #fff"; s.style.outlineOffset = "-3px";
    } else s.style.background = colour;
    if (!name) { s.style.borderStyle = "dotted"; s.title = "not entered in this run"; }
    else if (name === "white") s.style.borderColor = "#888";
    return s;
  }
  function buildPanel() {
    const st = document.getElementById("states");
    M.states.forEach((name, i) => {
      const tr = st.insertRow(); const c0 = tr.insertCell(), c1 = tr.insertCell(), c2 = tr.insertCell();
      const cname = S.state_colour_names[i];
      c0.appendChild(swatch(S.state_colours[i] || S.unseen, cname)); c0.style.width = "18px";
      c1.textContent = name; c1.title = cname ? ("LED " + cname) : "not entered in this run";
      c2.className = "n"; stateRows.push([tr, c2]);
    });
    let anyDead = false;
    for (let k = 0; k < LED.length && !anyDead; k++) anyDead = LED[k] === DEAD;
    if (anyDead) {
      const tr = st.insertRow(); const c0 = tr.insertCell(), c1 = tr.insertCell(), c2 = tr.insertCell();
      const s = document.createElement("span"); s.className = "sw"; s.style.background = S.dead;
      c0.appendChild(s); c1.textContent = "failed"; c2.className = "n"; stateRows.push([tr, c2]);
    }
    const lt = document.getElementById("labels");
    if (!L) lt.insertRow().insertCell().textContent = "none";
    M.labels.forEach((name, j) => {
      const tr = lt.insertRow(); const c1 = tr.insertCell(), c2 = tr.insertCell();
      const ft = M.label_transitions[j];
      c1.textContent = name;
      if (ft) {
        const span = document.createElement("span"); span.className = "muted";
        span.textContent = "  " + ft[0] + " \u2192 " + ft[1]; c1.appendChild(span);
      }
      c2.className = "n"; labelRows.push([tr, c2]);
    });
    const p = document.getElementById("pathinfo");
    if (D.path.length > 1) {
      const len = M.path_length_m === null || M.path_length_m === undefined ? "" : M.path_length_m.toFixed(2) + " m, ";
      p.innerHTML = "";
      const sw = document.createElement("span"); sw.className = "sw";
      sw.style.borderRadius = "2px"; sw.style.height = "5px"; sw.style.background = S.path; sw.style.border = "none";
      p.appendChild(sw);
      const k = D.path.length - 2;
      p.appendChild(document.createTextNode(" formed at tick " + M.formation_tick + " (" +
        fmtTime(M.formation_tick * M.tick_seconds) + "): " + len + "through " + k +
        (k === 1 ? " robot" : " robots")));
    } else {
      p.textContent = "no path formed in this run"; p.className = "muted";
    }
  }
  function updatePanel(f) {
    const counts = new Array(NS + 1).fill(0);
    for (let i = 0; i < N; i++) {
      const k = f * N + i;
      if (LED[k] === DEAD) counts[NS]++; else if (STATE[k] < NS) counts[STATE[k]]++;
    }
    stateRows.forEach(([tr, cell], i) => {
      cell.textContent = counts[i]; tr.className = counts[i] ? "" : "zero";
    });
    labelRows.forEach(([tr, cell], j) => {
      const v = FIRED[f * L + j]; cell.textContent = v; tr.className = v ? "" : "zero";
    });
  }

  // ---------------------------------------------------------------- controls
  const slider = document.getElementById("scrub"), readout = document.getElementById("readout");
  const btn = document.getElementById("playpause"), speedSel = document.getElementById("speed");
  slider.max = String(F - 1);
  const SPEEDS = [0.1, 0.25, 0.5, 1, 2, 5, 10, 20, 50, 100, 200];
  const ticksRun = M.ticks_run || (TICKS[F - 1] + 1);
  const total = Math.max(1, ticksRun - TICKS[0]) * M.tick_seconds;
  let defaultSpeed = SPEEDS.find(s => total / s <= 60) || SPEEDS[SPEEDS.length - 1];
  if (defaultSpeed < 1) defaultSpeed = 1;
  for (const s of SPEEDS) {
    const o = document.createElement("option"); o.value = String(s); o.textContent = s + "\u00d7";
    speedSel.appendChild(o);
  }
  function setSpeed(s) {
    s = Number(s);
    if (!(s > 0)) return;
    speed = s;
    if (!SPEEDS.includes(s)) {
      const o = document.createElement("option"); o.value = String(s); o.textContent = s + "\u00d7";
      speedSel.appendChild(o);
    }
    speedSel.value = String(s);
  }
  speedSel.addEventListener("change", () => setSpeed(speedSel.value));

  function setFrame(n) {
    n = Math.round(Number(n));
    if (!Number.isFinite(n)) return frame;
    frame = Math.max(0, Math.min(F - 1, n));
    draw();
    return frame;
  }
  let last = null, acc = 0;
  function loop(now) {
    if (!playing) return;
    if (last !== null) {
      acc += (now - last) / 1000 * speed;
      const per = D.tick_stride * M.tick_seconds;   // seconds of run per frame
      const adv = Math.floor(acc / per);
      if (adv > 0) {
        acc -= adv * per;
        if (frame + adv >= F - 1) { setFrame(F - 1); pause(); return; }
        setFrame(frame + adv);
      }
    }
    last = now;
    requestAnimationFrame(loop);
  }
  function play() {
    if (playing) return;
    if (frame >= F - 1) setFrame(0);
    playing = true; last = null; acc = 0; btn.innerHTML = "&#10074;&#10074;"; btn.title = "pause (space)";
    requestAnimationFrame(loop);
  }
  function pause() {
    playing = false; btn.innerHTML = "&#9654;"; btn.title = "play (space)";
  }
  btn.addEventListener("click", () => (playing ? pause() : play()));
  document.getElementById("back").addEventListener("click", () => { pause(); setFrame(frame - 1); });
  document.getElementById("fwd").addEventListener("click", () => { pause(); setFrame(frame + 1); });
  slider.addEventListener("input", () => setFrame(slider.value));
  document.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.key === " ") { e.preventDefault(); playing ? pause() : play(); }
    else if (e.key === "ArrowRight" && e.target !== slider) { pause(); setFrame(frame + (e.shiftKey ? 10 : 1)); }
    else if (e.key === "ArrowLeft" && e.target !== slider) { pause(); setFrame(frame - (e.shiftKey ? 10 : 1)); }
    else if (e.key === "Home") { setFrame(0); }
    else if (e.key === "End") { setFrame(F - 1); }
  });

  // ---------------------------------------------------------------- header, start
  document.getElementById("title").textContent = M.behavior + " @ " + A.name;
  document.getElementById("subtitle").textContent = "seed " + M.seed + ", " + N + " robots, " +
    fmtTime(ticksRun * M.tick_seconds) + " (" + ticksRun + " ticks)";
  if (D.tick_stride > 1) {
    const note = document.getElementById("note");
    note.hidden = false;
    note.textContent = "showing 1 tick in " + D.tick_stride + " (" + F + " frames)";
  }
  buildPanel();
  window.replay = {
    get frame() { return frame; },
    get frames() { return F; },
    get playing() { return playing; },
    get speed() { return speed; },
    set speed(s) { setSpeed(s); },
    setFrame, play, pause,
    step(d) { pause(); return setFrame(frame + (d === undefined ? 1 : d)); },
    pixelOf(i) { return px(frame, i); },
    worldToPixel(x, y) { return [X(x), Y(y)]; },
    get radiusPx() { return S.robot_radius * scale * dpr; },
    recordOf(f) { return RECS[f === undefined ? frame : f]; },
    tickOf(f) { return TICKS[f === undefined ? frame : f]; },
    data: D,
  };
  const q = new URLSearchParams(window.location.search);
  setSpeed(q.has("speed") ? q.get("speed") : defaultSpeed);
  if (q.has("frame")) frame = Math.max(0, Math.min(F - 1, Math.round(Number(q.get("frame")) || 0)));
  window.addEventListener("resize", resize);
  resize();
  if (q.get("play") === "1" && !q.has("frame")) play();
})();
</script>
</body>
</html>
"""
