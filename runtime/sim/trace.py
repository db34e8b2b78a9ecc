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
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsmlang.errors import FsmlangError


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


class TraceError(FsmlangError, ValueError):
    """A trace that cannot be read or drawn: not a trace, damaged, inconsistent, too large."""


MAX_TRACE_BYTES = 4 * 2**30
"""What a trace may inflate to (all arrays together): 10,000 robots for 10,000 records."""
_SHAPES = {"position": 3, "heading": 2, "state": 2, "led": 2, "alive": 2, "fired": 2, "tick": 1,
           "fired_count": 2}


def load_trace(path: str | Path) -> Trace:
    """The trace in ``path``, checked whole: every array present with the shape and kind the
    format gives, indices within the names of ``meta``, positions finite, at most
    :data:`MAX_TRACE_BYTES` inflated (checked before inflating). TraceError otherwise."""
    try:
        with zipfile.ZipFile(path) as z:
            inflated = sum(i.file_size for i in z.infolist())
        if inflated > MAX_TRACE_BYTES:
            raise TraceError(f"{path}: its arrays inflate to {inflated:,} bytes, more than "
                             f"{MAX_TRACE_BYTES:,}; record fewer ticks (--trace-every)")
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("meta", *Trace.ARRAYS[:-1]) if k not in data.files]
            if missing:
                raise TraceError(f"{path}: not an fsmlang trace (no {', '.join(missing)})")
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in Trace.ARRAYS if k in data.files}
    except TraceError:
        raise
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, RuntimeError) as err:
        raise TraceError(f"{path}: not a readable fsmlang trace ({type(err).__name__}: {err})") from None
    _check(path, meta, arrays)
    return Trace(**{k: arrays[k] for k in Trace.ARRAYS[:-1]}, meta=meta,
                 fired_count=arrays.get("fired_count"))


def _check(path, meta, arrays: dict[str, np.ndarray]) -> None:
    def bad(why: str):
        raise TraceError(f"{path}: a damaged trace: {why}")

    if not isinstance(meta, dict):
        bad("meta is not a JSON object")
    for key in ("states", "labels", "colours"):
        if not (isinstance(meta.get(key), list) and all(isinstance(x, str) for x in meta[key])):
            bad(f"meta.{key} is not a list of names")
    for name, a in arrays.items():
        if a.ndim != _SHAPES[name] or a.dtype.kind not in "biuf":
            bad(f"`{name}` is a {a.dtype} array of shape {a.shape}")
    t, n = arrays["state"].shape
    shapes = {"position": (t, n, 2), "heading": (t, n), "led": (t, n), "alive": (t, n), "fired": (t, n),
              "tick": (t,)}
    if "fired_count" in arrays:
        shapes["fired_count"] = (t, len(meta["labels"]))
    for name, shape in shapes.items():
        if arrays[name].shape != shape:
            bad(f"`{name}` has shape {arrays[name].shape}, not {shape}")
    for name, top, low in (("state", len(meta["states"]), 0), ("led", len(meta["colours"]), 0),
                           ("fired", len(meta["labels"]), -1)):
        a = arrays[name]
        if a.size and not (a.dtype.kind in "iub" and low <= a.min() and a.max() < top):
            bad(f"`{name}` holds values outside {low}..{top - 1}")
    if not (np.isfinite(arrays["position"]).all() and np.isfinite(arrays["heading"]).all()):
        bad("positions or headings that are not finite")
