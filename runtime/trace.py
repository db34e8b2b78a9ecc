"""Traces: every tick's poses, states and LEDs, in one compressed NumPy ``.npz`` file.

Arrays (T ticks recorded, N robots):

* ``position`` float32 (T, N, 2) metres; ``heading`` float32 (T, N) radians;
* ``state`` int16 (T, N), an index into ``meta.states``; ``led`` int16 (T, N), an index into
  ``meta.colours`` (``fsmlang.palette``); ``alive`` bool (T, N);
* ``fired`` int16 (T, N): the transition fired that tick (index into ``meta.labels``), -1 none;
* ``tick`` int64 (T,): the tick of each record (``every`` > 1 keeps one tick in ``every``);
* ``meta``: a JSON string with behaviour, arena (name and file), seed, robots, tick seconds,
  states, labels, colours, landmarks and the summary of the run (``fsmlang simulate --json``'s).

Read with ``load_trace(path) -> Trace``; the replay viewer and the plots use it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Trace:
    position: np.ndarray
    heading: np.ndarray
    state: np.ndarray
    led: np.ndarray
    alive: np.ndarray
    fired: np.ndarray
    tick: np.ndarray
    meta: dict


class TraceWriter:
    def __init__(self, every: int = 1):
        self.every = max(1, every)
        self.rows: dict[str, list] = {k: [] for k in ("position", "heading", "state", "led", "alive", "fired", "tick")}

    def record(self, tick: int, position, heading, state, led, alive, fired) -> None:
        if tick % self.every:
            return
        self.rows["position"].append(np.asarray(position, np.float32).copy())
        self.rows["heading"].append(np.asarray(heading, np.float32).copy())
        self.rows["state"].append(np.asarray(state, np.int16).copy())
        self.rows["led"].append(np.asarray(led, np.int16).copy())
        self.rows["alive"].append(np.asarray(alive, bool).copy())
        self.rows["fired"].append(np.asarray(fired, np.int16).copy())
        self.rows["tick"].append(tick)

    def save(self, path: str | Path, meta: dict) -> None:
        arrays = {k: np.asarray(v) for k, v in self.rows.items()}
        with open(path, "wb") as out:  # a file object: numpy would otherwise append ".npz"
            np.savez_compressed(out, meta=np.array(json.dumps(meta)), **arrays)


def load_trace(path: str | Path) -> Trace:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        return Trace(**{k: data[k] for k in ("position", "heading", "state", "led", "alive", "fired", "tick")},
                     meta=meta)
