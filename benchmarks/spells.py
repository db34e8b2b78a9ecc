"""How long robots stay in a state, from a trace: the spells (a robot's consecutive recorded frames
in the state, optionally showing one LED colour), as percentiles of their durations.

    python benchmarks/spells.py TRACE.npz STATE [--led COLOUR] [--over SECONDS]

A spell still going at the trace's last frame counts with the time seen so far; the durations'
resolution is the trace's ``--trace-every``. ``--over S`` also counts the spells at least S
long. docs/paper-controller.md cites it for seekers (``Subgoal --led white``: not yet placed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# isort: off
import fsmlang  # noqa: E402, F401  (before numpy: the pinned loops, docs/install.md)
import numpy as np  # noqa: E402
from fsmlang import palette  # noqa: E402
from runtime.sim.trace import load_trace  # noqa: E402
# isort: on


def spells(inside: np.ndarray, frame_seconds: float) -> np.ndarray:
    """Durations (s) of the runs of True down each column of ``inside`` (frames x robots)."""
    padded = np.zeros((inside.shape[0] + 2, inside.shape[1]), dtype=np.int8)
    padded[1:-1] = inside
    edges = np.diff(padded, axis=0)
    starts = np.argwhere(edges.T == 1)  # (robot, frame) in robot order, frames ascending
    ends = np.argwhere(edges.T == -1)
    return (ends[:, 1] - starts[:, 1]) * frame_seconds


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("trace")
    p.add_argument("state")
    p.add_argument("--led", help="only the frames where the robot shows this colour")
    p.add_argument("--over", type=float, help="also count the spells at least this long (s)")
    args = p.parse_args(argv)
    tr = load_trace(args.trace)
    states = tr.meta["states"]
    if args.state not in states:
        sys.exit(f"{args.trace}: no state {args.state!r} (its states: {', '.join(states)})")
    inside = tr.state == states.index(args.state)
    if args.led is not None:
        if args.led not in palette.COLOUR_INDEX:
            sys.exit(f"no colour {args.led!r} (colours: {', '.join(palette.COLOUR_INDEX)})")
        inside &= tr.led == palette.COLOUR_INDEX[args.led]
    frame = float(tr.tick[1] - tr.tick[0]) * tr.meta["tick_seconds"] if len(tr.tick) > 1 else 0.0
    d = spells(inside, frame)
    what = args.state + (f" showing {args.led}" if args.led else "")
    if d.size == 0:
        print(f"{what}: no spells")
        return 0
    q = np.percentile(d, [50, 90, 99])
    print(f"{what}: {d.size} spells; median {q[0]:.0f} s, 90th percentile {q[1]:.0f} s, "
          f"99th {q[2]:.0f} s, longest {d.max():.0f} s (frames of {frame:g} s)")
    if args.over is not None:
        print(f"  {int((d >= args.over).sum())} at least {args.over:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
