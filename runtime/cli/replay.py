"""`fsmlang replay` and `fsmlang plot`: a trace drawn as a viewer, an animation, a frame or a plot;
and the drawing options `fsmlang simulate --replay` shares."""

from __future__ import annotations

import sys
from pathlib import Path

from fsmlang.errors import UsageError
from fsmlang.options import COUNT, number, output_file, whole

REPLAY_SUFFIXES = (".html", ".htm", ".gif", ".mp4", ".png")


def check_replay_target(out: str | Path) -> str | None:
    """Why ``out`` cannot be written as a replay (a bad suffix, the ``video`` extra missing for
    ``.mp4``), or None. ``fsmlang simulate --replay`` asks before the run, not after it."""
    suffix = Path(out).suffix.lower()
    if suffix not in REPLAY_SUFFIXES:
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
        p.add_argument("--replay", metavar="FILE", type=output_file,
                       help="draw the run to FILE: .html (a self-contained viewer), .gif, .mp4 "
                            "(needs fsmlang[video]) or .png (the last frame)")
    p.add_argument("--max-frames", type=COUNT, metavar="N",
                   help="at most N frames (default: 3000 in HTML, 600 in GIF, 3000 in MP4)")
    p.add_argument("--every", type=COUNT, metavar="K", help="GIF/MP4: draw one trace record in K")
    p.add_argument("--fps", type=number(0.0, 1000.0, above=True), help="GIF/MP4 frames a second (default 10 GIF, 30 MP4)")
    p.add_argument("--scale", type=number(1.0, 1000.0), metavar="PX", help="GIF/MP4/PNG pixels per metre")


def _written(fn, *args, **kw) -> int:
    """Run a writer; a bad trace or option is an error of the user's (exit 2)."""
    from runtime.view.frames import MissingExtraError, TraceError

    try:
        out = fn(*args, **kw)
    except (MissingExtraError, TraceError, ValueError, IndexError, OSError) as err:
        raise UsageError(str(err)) from None
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _drawing(args) -> dict:
    return {"max_frames": args.max_frames, "every": args.every, "fps": args.fps, "scale": args.scale}


def draw(trace, out: str, args) -> int:
    """``fsmlang simulate --replay FILE``: the recorded run drawn to ``out``."""
    from runtime.view.replay import write_replay

    return _written(write_replay, trace, out, **_drawing(args))


def replay_arguments(p) -> None:
    p.add_argument("trace", metavar="TRACE", help="a trace from `fsmlang simulate --trace`")
    p.add_argument("-o", "--output", default="run.html", type=output_file,
                   help="OUT.html, .gif, .mp4 or .png (by suffix; default run.html)")
    p.add_argument("--frame", type=whole(-1, 2**31), default=-1, help="PNG: which trace record (default last)")
    p.add_argument("--screenshot", metavar="PNG", type=output_file,
                   help="also photograph the HTML viewer at --frame in headless chromium (needs playwright)")
    add_replay_options(p)


def replay(args) -> int:
    """``fsmlang replay TRACE -o OUT [--screenshot PNG]``."""
    from runtime.view.replay import screenshot, write_replay

    if args.screenshot and Path(args.output).suffix.lower() != ".html":
        raise UsageError("--screenshot photographs the HTML viewer; give -o OUT.html")
    _written(write_replay, args.trace, args.output, frame=args.frame, **_drawing(args))
    if not args.screenshot:
        return 0
    frame = 10**9 if args.frame < 0 else args.frame  # the page clamps: -1 means the last frame
    return _written(screenshot, args.output, args.screenshot, frame=frame)


def plot_arguments(p) -> None:
    p.add_argument("trace", metavar="TRACE", help="a trace from `fsmlang simulate --trace`")
    p.add_argument("-o", "--output", default="states.png", type=output_file, help="the PNG (default states.png)")
    p.add_argument("--bins", type=whole(1, 10_000), help="time bins for the transition counts (default 50)")
    p.add_argument("--width", type=whole(100, 20_000), default=1000, help="pixels (default 1000)")
    p.add_argument("--height", type=whole(100, 20_000), default=None,
                   help="pixels (default 600, and 140 more per declared metric's panel)")
    p.add_argument("--dpi", type=number(10.0, 1200.0), default=100.0)


def plot(args) -> int:
    """``fsmlang plot TRACE -o OUT.png``."""
    from runtime.view.plots import plot_states

    height = args.height
    if height is None:
        from runtime.sim.trace import load_trace
        from runtime.view.plots import MAX_METRIC_PANELS, METRIC_PANEL_INCHES

        try:
            panels = min(MAX_METRIC_PANELS, len(load_trace(args.trace).meta.get("metrics") or []))
        except Exception:  # noqa: BLE001 - plot_states reports a bad trace below
            panels = 0
        height = 600 + round(100 * METRIC_PANEL_INCHES) * panels
    return _written(plot_states, args.trace, args.output, bins=args.bins,
                    size=(args.width / args.dpi, height / args.dpi), dpi=args.dpi)
