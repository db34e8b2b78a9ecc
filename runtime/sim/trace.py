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

Optional arrays, present only when the run has what they record (a trace without them is as
before, and loads as before):

* items (an arena with ``[[items]]``; ``meta.items``: each kind's ``name``, ``radius``, ``grey``
  and ``rgb``): ``item_kind`` int16 (M,), an index into ``meta.items``; ``item_position``
  float32 (T, M, 2), a carried item at its carrier's centre; ``item_holder`` int32 (T, M): -1 on
  the floor, -2 gone (delivered, not respawned), else the robot carrying it;
  ``item_delivered`` int32 (T, K): items of each kind delivered so far;
* declared metrics (``meta.metrics``: their names): ``metrics`` float64 (T, K), each metric's
  value at the recorded tick (NaN where undefined);
* recorded per-robot arrays (``meta.extra``: ``[{"name", "dtype"}]``): ``extra.<name>``
  (T, N) float32, int16 or bool, e.g. a behaviour's variables or message fields.

Read with ``load_trace(path) -> Trace``; the replay viewer and the plots use it.
"""

from __future__ import annotations

import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fsmlang import palette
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
    # optional: present when the run had items / declared metrics / recorded arrays
    item_kind: np.ndarray | None = None
    item_position: np.ndarray | None = None
    item_holder: np.ndarray | None = None
    item_delivered: np.ndarray | None = None
    metrics: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    ARRAYS = ("position", "heading", "state", "led", "alive", "fired", "tick", "fired_count")
    ITEM_ARRAYS = ("item_kind", "item_position", "item_holder", "item_delivered")
    OPTIONAL = ("fired_count", *ITEM_ARRAYS, "metrics")

    def save(self, path: str | Path) -> None:
        arrays = {k: getattr(self, k) for k in (*self.ARRAYS, *self.OPTIONAL)
                  if getattr(self, k) is not None}
        arrays.update({EXTRA + name: a for name, a in self.extra.items()})
        with open(path, "wb") as out:  # a file object: numpy would otherwise append ".npz"
            np.savez_compressed(out, meta=np.array(json.dumps(self.meta)), **arrays)


EXTRA = "extra."
"""The prefix of a recorded per-robot array's name in the ``.npz``."""
EXTRA_DTYPES = {"float32": np.float32, "int16": np.int16, "bool": np.bool_}


def extra_dtype(values) -> str:
    """The trace type for a per-robot array: ``bool``, ``int16`` for integers (saturating), else
    ``float32``."""
    kind = np.asarray(values).dtype.kind
    return "bool" if kind == "b" else "int16" if kind in "iu" else "float32"


def _as_extra(values, dtype: str, n: int) -> np.ndarray:
    a = np.broadcast_to(np.asarray(values), (n,))
    if dtype == "int16":
        a = np.clip(a, -32768, 32767)
    return a.astype(EXTRA_DTYPES[dtype])


class TraceWriter:
    def __init__(self, every: int = 1):
        self.every = max(1, every)
        self.rows: dict[str, list] = {k: [] for k in ("position", "heading", "state", "led", "alive", "fired",
                                                      "fired_count", "tick")}
        self._since = np.zeros(0, np.int64)  # firings per label since the last record
        self._meta: dict = {}  # what describe() adds to the trace's meta
        self.more: dict[str, list] = {}  # the optional arrays' rows (record_more)
        self.item_kind: np.ndarray | None = None
        self.extra_dtypes: dict[str, str] = {}

    def records(self, tick: int) -> bool:
        """Whether ``tick`` is one this writer records."""
        return tick % self.every == 0

    def describe(self, items: list[dict] | None = None, metrics: list[str] | None = None,
                 extra: dict[str, str] | None = None, item_kind=None) -> None:
        """Declare the optional arrays :meth:`record_more` will fill: the item kinds (their
        ``meta.items`` entries and each item's kind), the metric names, and the recorded
        per-robot arrays with their types (``extra``: name -> ``float32`` | ``int16`` |
        ``bool``)."""
        if items:
            self._meta["items"] = list(items)
            self.item_kind = np.asarray(item_kind, dtype=np.int16)
            for k in ("item_position", "item_holder", "item_delivered"):
                self.more.setdefault(k, [])
        if metrics:
            self._meta["metrics"] = list(metrics)
            self.more.setdefault("metrics", [])
        for name, dtype in (extra or {}).items():
            if dtype not in EXTRA_DTYPES:
                raise ValueError(f"extra {name}: {dtype!r}, not one of {', '.join(EXTRA_DTYPES)}")
            self.extra_dtypes[name] = dtype
            self.more.setdefault(EXTRA + name, [])
        if self.extra_dtypes:
            self._meta["extra"] = [{"name": k, "dtype": v} for k, v in self.extra_dtypes.items()]

    def record_more(self, tick: int, items=None, metrics=None, extra=None) -> None:
        """The optional arrays of one tick (after :meth:`record` for it; ignored on ticks not
        recorded): ``items`` = (positions (M, 2), holder (M,), delivered (K,)), ``metrics``
        (K,), ``extra`` {name: (N,) values}."""
        if not self.records(tick):
            return
        if items is not None:
            pos, holder, delivered = items
            self.more["item_position"].append(np.asarray(pos, np.float32).copy())
            self.more["item_holder"].append(np.asarray(holder, np.int32).copy())
            self.more["item_delivered"].append(np.asarray(delivered, np.int32).copy())
        if metrics is not None:
            self.more["metrics"].append(np.asarray(metrics, np.float64).copy())
        n = len(self.rows["state"][-1]) if self.rows["state"] else 0
        for name, values in (extra or {}).items():
            self.more[EXTRA + name].append(_as_extra(values, self.extra_dtypes[name], n))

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
        """What was recorded, as the :class:`Trace` that :meth:`save` writes (``meta`` with
        what :meth:`describe` declared added)."""
        arrays = self.arrays(len(meta.get("labels", ())))
        if self._meta:
            meta = {**meta, **self._meta}
        t = len(arrays["tick"])
        n = arrays["state"].shape[1] if arrays["state"].ndim == 2 else 0
        more: dict = {}
        extra = {}
        if "items" in self._meta:
            m, k = len(self.item_kind), len(self._meta["items"])
            more["item_kind"] = self.item_kind
            for name, shape, dtype in (("item_position", (t, m, 2), np.float32),
                                       ("item_holder", (t, m), np.int32),
                                       ("item_delivered", (t, k), np.int32)):
                rows = self.more[name]
                more[name] = np.asarray(rows, dtype=dtype).reshape(shape)
        if "metrics" in self._meta:
            more["metrics"] = np.asarray(self.more["metrics"], np.float64).reshape(t, len(self._meta["metrics"]))
        for name, dtype in self.extra_dtypes.items():
            extra[name] = np.asarray(self.more[EXTRA + name], EXTRA_DTYPES[dtype]).reshape(t, n)
        return Trace(**arrays, meta=meta, **more, extra=extra)

    def save(self, path: str | Path, meta: dict) -> None:
        self.trace(meta).save(path)


class TraceError(FsmlangError, ValueError):
    """A trace that cannot be read or drawn: not a trace, damaged, inconsistent, too large."""


MAX_TRACE_BYTES = 4 * 2**30
"""What a trace may inflate to (all arrays together): 10,000 robots for 10,000 records."""
_SHAPES = {"position": 3, "heading": 2, "state": 2, "led": 2, "alive": 2, "fired": 2, "tick": 1,
           "fired_count": 2, "item_kind": 1, "item_position": 3, "item_holder": 2,
           "item_delivered": 2, "metrics": 2}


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
            arrays = {k: data[k] for k in (*Trace.ARRAYS, *Trace.OPTIONAL) if k in data.files}
            extra = {k[len(EXTRA):]: data[k] for k in data.files if k.startswith(EXTRA)}
    except TraceError:
        raise
    except MemoryError:  # an array header claiming more than its compressed data holds
        raise TraceError(f"{path}: a damaged trace: an array claims more memory than there is") from None
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error, RuntimeError) as err:
        raise TraceError(f"{path}: not a readable fsmlang trace ({type(err).__name__}: {err})") from None
    _check(path, meta, arrays)
    _check_optional(path, meta, arrays, extra)
    return Trace(**{k: arrays[k] for k in Trace.ARRAYS[:-1]}, meta=meta,
                 **{k: arrays.get(k) for k in Trace.OPTIONAL}, extra=extra)


def _check(path, meta, arrays: dict[str, np.ndarray]) -> None:
    def bad(why: str):
        raise TraceError(f"{path}: a damaged trace: {why}")

    if not isinstance(meta, dict):
        bad("meta is not a JSON object")
    for key in ("states", "labels", "colours"):
        if not (isinstance(meta.get(key), list) and all(isinstance(x, str) for x in meta[key])):
            bad(f"meta.{key} is not a list of names")
    unknown = [c for c in meta["colours"] if c not in palette.COLOURS]
    if unknown:
        bad(f"meta.colours names {unknown[0]!r}, not a colour of fsmlang.palette")
    transitions = meta.get("transitions", [])
    if not (isinstance(transitions, list) and all(
            isinstance(e, list) and len(e) == 2 and all(isinstance(x, str) for x in e) for e in transitions)):
        bad("meta.transitions is not a list of [sources, target] names")
    for key in ("arena_file", "behavior", "arena"):
        if meta.get(key) is not None and not isinstance(meta[key], str):
            bad(f"meta.{key} is not a string")
    if not isinstance(meta.get("summary", {}), dict):
        bad("meta.summary is not a JSON object")
    ts = meta.get("tick_seconds", 0.1)
    if not (_number(ts) and 0 < ts <= 1e6):
        bad(f"meta.tick_seconds is {ts!r}, not a positive number of seconds")
    for name, a in arrays.items():
        if a.ndim != _SHAPES[name] or a.dtype.kind not in "biuf":
            bad(f"`{name}` is a {a.dtype} array of shape {a.shape}")
    if arrays["alive"].dtype.kind != "b":
        bad(f"`alive` is a {arrays['alive'].dtype} array, not bool")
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
    if arrays["position"].size and np.abs(arrays["position"]).max() > 1e6:
        bad("positions more than 1,000 km from the origin")


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_optional(path, meta, arrays: dict[str, np.ndarray], extra: dict[str, np.ndarray]) -> None:
    """The optional arrays: all of a group or none, shapes and kinds, names in ``meta``."""
    def bad(why: str):
        raise TraceError(f"{path}: a damaged trace: {why}")

    t, n = arrays["state"].shape
    have = [k for k in Trace.ITEM_ARRAYS if k in arrays]
    if have or "items" in meta:
        kinds = meta.get("items")
        if not (isinstance(kinds, list) and kinds and all(
                isinstance(k, dict) and isinstance(k.get("name"), str) for k in kinds)):
            bad("item arrays without meta.items (a list of kinds with names)")
        for k in kinds:
            rgb = k.get("rgb", [0, 0, 0])
            if not (_number(k.get("radius", 0.05)) and 0 < k.get("radius", 0.05) <= 1e3
                    and _number(k.get("grey", 0.0)) and 0 <= k.get("grey", 0.0) <= 1
                    and isinstance(rgb, list) and len(rgb) == 3
                    and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in rgb)):
                bad(f"meta.items: kind {k['name']!r} has no usable radius, grey or rgb")
        if len(have) != len(Trace.ITEM_ARRAYS):
            lacking = sorted(set(Trace.ITEM_ARRAYS) - set(have))
            bad(f"items without {', '.join(lacking)}")
        m = len(arrays["item_kind"])
        for name, shape in (("item_position", (t, m, 2)), ("item_holder", (t, m)),
                            ("item_delivered", (t, len(kinds)))):
            if arrays[name].shape != shape:
                bad(f"`{name}` has shape {arrays[name].shape}, not {shape}")
        for name, low, top in (("item_kind", 0, len(kinds)), ("item_holder", -2, n),
                               ("item_delivered", 0, 2**31 - 1)):
            a = arrays[name]
            if a.size and not (a.dtype.kind in "iu" and low <= a.min() and a.max() < top):
                bad(f"`{name}` holds values outside {low}..{top - 1}")
        if not np.isfinite(arrays["item_position"]).all():
            bad("item positions that are not finite")
    names = meta.get("metrics")
    if "metrics" in arrays or names is not None:
        if not (isinstance(names, list) and all(isinstance(x, str) for x in names)):
            bad("meta.metrics is not a list of names")
        if "metrics" not in arrays:
            bad("meta.metrics without the `metrics` array")
        if arrays["metrics"].shape != (t, len(names)) or arrays["metrics"].dtype.kind != "f":
            bad(f"`metrics` is a {arrays['metrics'].dtype} array of shape {arrays['metrics'].shape}, "
                f"not float of shape {(t, len(names))}")
    declared = meta.get("extra", [])
    if not (isinstance(declared, list) and all(
            isinstance(d, dict) and isinstance(d.get("name"), str) and d.get("dtype") in EXTRA_DTYPES
            for d in declared)):
        bad("meta.extra is not a list of {name, dtype}")
    types = {d["name"]: d["dtype"] for d in declared}
    if len(types) != len(declared) or set(types) != set(extra):
        bad(f"recorded arrays {sorted(extra)} do not match meta.extra {sorted(types)}")
    for name, a in extra.items():
        if a.shape != (t, n) or a.dtype != EXTRA_DTYPES[types[name]]:
            bad(f"`{EXTRA}{name}` is a {a.dtype} array of shape {a.shape}, not {types[name]} "
                f"of shape {(t, n)}")
