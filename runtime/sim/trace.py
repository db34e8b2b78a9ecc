"""Traces: every tick's poses, states and LEDs, in one compressed NumPy ``.npz`` file.

Arrays (T ticks recorded, N robots):

* ``position`` float32 (T, N, 2) metres; ``heading`` float32 (T, N) radians;
* ``state`` int16 (T, N), an index into ``meta.states``; ``led`` int16 (T, N), an index into
  ``meta.colours`` (``fsmlang.palette``); ``alive`` bool (T, N);
* ``fired`` int16 (T, N): the transition fired that tick (index into ``meta.labels``), -1 none;
* ``fired_count`` int32 (T, L): how many times each transition fired in the ticks since the
  previous record, this one's included (with ``every`` > 1, ``fired`` shows only the recorded
  ticks; these counts miss none);
* ``tick`` int64 (T,): the tick of each record (``every`` > 1 keeps one tick in ``every``);
* ``meta``: a JSON string with behaviour, arena (name and file), seed, robots, tick seconds,
  states, labels, each label's declared edge (``transitions``: ``[sources, target]``, the
  sources comma-separated), colours, landmarks and the summary of the run (``fsmlang simulate
  --json``'s).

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
    fired_count: np.ndarray | None = None  # absent from traces written before it existed

    ARRAYS = ("position", "heading", "state", "led", "alive", "fired", "tick", "fired_count")

    def save(self, path: str | Path) -> None:
        arrays = {k: getattr(self, k) for k in self.ARRAYS if getattr(self, k) is not None}
        with open(path, "wb") as out:  # a file object: numpy would otherwise append ".npz"
            np.savez_compressed(out, meta=np.array(json.dumps(self.meta)), **arrays)


class TraceWriter:
    def __init__(self, every: int = 1):
        self.every = max(1, every)
        self.rows: dict[str, list] = {k: [] for k in ("position", "heading", "state", "led", "alive", "fired",
                                                      "fired_count", "tick")}
        self._since = np.zeros(0, np.int64)  # firings per label since the last record

    def record(self, tick: int, position, heading, state, led, alive, fired) -> None:
        fired = np.asarray(fired)
        counts = np.bincount(fired[fired >= 0].astype(np.int64), minlength=len(self._since))
        if len(counts) > len(self._since):
            self._since = np.pad(self._since, (0, len(counts) - len(self._since)))
        self._since += counts
        if tick % self.every:
            return
        self.rows["fired_count"].append(self._since)
        self._since = np.zeros_like(self._since)
        self.rows["position"].append(np.asarray(position, np.float32).copy())
        self.rows["heading"].append(np.asarray(heading, np.float32).copy())
        self.rows["state"].append(np.asarray(state, np.int16).copy())
        self.rows["led"].append(np.asarray(led, np.int16).copy())
        self.rows["alive"].append(np.asarray(alive, bool).copy())
        self.rows["fired"].append(np.asarray(fired, np.int16).copy())
        self.rows["tick"].append(tick)

    def arrays(self, labels: int) -> dict[str, np.ndarray]:
        """The recorded rows as the trace's arrays (``labels``: how many transitions)."""
        counts = np.zeros((len(self.rows["fired_count"]), labels), np.int32)
        for r, c in enumerate(self.rows["fired_count"]):
            counts[r, :min(labels, len(c))] = c[:labels]
        arrays = {k: np.asarray(v) for k, v in self.rows.items() if k != "fired_count"}
        arrays["fired_count"] = counts
        return arrays

    def trace(self, meta: dict) -> Trace:
        """What was recorded, as the :class:`Trace` that :meth:`save` writes."""
        arrays = self.arrays(len(meta.get("labels", ())))
        return Trace(**arrays, meta=meta)

    def save(self, path: str | Path, meta: dict) -> None:
        self.trace(meta).save(path)


def load_trace(path: str | Path) -> Trace:
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        return Trace(**{k: data[k] for k in ("position", "heading", "state", "led", "alive", "fired", "tick")},
                     meta=meta, fired_count=data["fired_count"] if "fired_count" in data.files else None)
