"""A seeded mutation fuzzer for the command line's exit contract (issue 23, item 6).

Every run of ``fsmlang`` must end with exit 0, 1 or 2 and a clear message; exit 3 ("internal
error"), a traceback, a signal or a hang is a bug. This module mutates the shipped and library
controllers (``behaviors/**/*.fsm``, ``tests/golden/check/*.fsm``), arenas (``arenas/*.toml``),
experiment specs (``experiments/*.toml`` and a tiny one) and a trace file (``.npz``, written by
``fsmlang simulate --trace``), runs each mutant through the commands that read it and reports
every run that breaks the contract.

* **Cases** are deterministic: case ``i`` of a kind under master seed ``S`` draws everything from
  ``random.Random(f"{S}:{kind}:{i}")``, and its recipe (source file and ``operator@seed`` list)
  rebuilds it exactly (``--case``).
* **Controllers**: token-level operators (delete, duplicate, swap tokens; numbers replaced by
  extreme values; names by other names of the file; braces and parentheses inserted or deleted;
  truncation; non-ASCII and control characters; a line repeated many times; deep nesting).
  Each mutant is checked (``fsmlang check``); one that checks clean is simulated for 20 ticks
  (``fsmlang simulate FILE --robots 5 --max-ticks 20 --quiet --json``).
* **Arenas**: operators on the TOML values (huge, negative, inf, nan coordinates; empty and
  degenerate polygons; thousands of obstacles; missing, extra and mistyped keys), then
  ``fsmlang arena path|show`` or a 20-tick simulation in the arena.
* **Specs**: trials = 1e8, negative and non-integral values, unknown behaviours and arenas, a
  ``name``/``out`` with ``../``, bad ``[params]``, ``[world]``, ``failures`` and ``[compare]``;
  then ``fsmlang experiment SPEC --workers 1 --quiet --limit N`` (one trial when it is cheap).
* **Traces**: truncated or corrupted zips, wrong array shapes and dtypes, missing keys, meta that
  is not JSON (or JSON of the wrong shape), out-of-range indices, huge declared sizes; then
  ``fsmlang replay`` (HTML, PNG, GIF) or ``fsmlang plot``.

In-process runs go through :func:`fsmlang.cli.main` with stdout and stderr captured,
``FSMLANG_DEBUG=1`` (so a bug's exception reaches us with its traceback: the exit code is the
3 that ``main`` would return), a per-case timeout (SIGALRM) and an address-space guard (a
runaway allocation is a ``MemoryError``, not the machine's OOM killer). A native crash would
kill the process, so ``--subprocess N`` runs each case's commands in a child process instead
(faulthandler on, per-step timeout, memory limit). Command line::

    python tests/fuzz.py --subprocess 200 [--seed S] [--kinds controller,arena] [--timeout 60]
    python tests/fuzz.py --inprocess 2000 [--seed S] [--kinds ...] [--reduce] [--report FILE]
    python tests/fuzz.py --case controller:3:tests/golden/check/011_undefined_state.fsm:truncate@12

Every distinct failure (deduplicated by exception type and the innermost frame of fsmlang's or
runtime's code, or by signal, or by hang) is printed once, smallest reproducer first;
``--reduce`` shrinks each one (operators, then lines, then tokens) before printing it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import random
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
import traceback
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

# isort: off
import fsmlang  # noqa: F401  (before numpy: the command line's loops, fsmlang/__init__.py)
import numpy as np
# isort: on

REPO = Path(__file__).resolve().parents[1]
KINDS = ("controller", "arena", "spec", "trace")
DEFAULT_TIMEOUT = 60.0
"""Seconds one case may run before it counts as a hang."""
MEMORY_HEADROOM = 6 << 30
"""Bytes of address space a case may add to the process before allocations fail."""
SIM_ARGS = ("--robots", "5", "--max-ticks", "20", "--quiet", "--json")
CONTRACT = (0, 1, 2)
TIMEOUT_EXIT = 124
SIGNAL_CODE_BASE = 128


# =========================================================================== cases


@dataclass(frozen=True)
class Step:
    """One command line (``fsmlang`` ARGV, paths relative to the case's folder)."""

    argv: tuple[str, ...]
    only_if_clean: bool = False  # run only when the previous step exited 0


@dataclass(frozen=True)
class Case:
    kind: str
    index: int
    source: str  # the corpus file mutated (relative to the repository), or "tiny" for the spec
    ops: tuple[str, ...]  # "operator@seed", applied in order
    files: dict[str, bytes] = field(compare=False)  # relative path -> content
    steps: tuple[Step, ...] = ()
    target: str = ""  # the mutated file among ``files``

    @property
    def recipe(self) -> str:
        return f"{self.kind}:{self.index}:{self.source}:{','.join(self.ops)}"

    def size(self) -> int:
        return len(self.files.get(self.target, b""))

    def with_target(self, content: bytes) -> Case:
        return replace(self, files={**self.files, self.target: content})


@dataclass
class Outcome:
    code: int
    output: str
    step: Step | None = None  # the step that broke the contract (None: all kept it)
    signature: str | None = None  # what broke it, for deduplication
    message: str = ""  # one line: the exception, signal or hang

    @property
    def failed(self) -> bool:
        return self.signature is not None


# =========================================================================== tokens and values

TOKEN = re.compile(r"""
    (?P<ws>\s+)
  | (?P<comment>\#[^\n]*)
  | (?P<string>"(?:[^"\\\n]|\\.)*")
  | (?P<number>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z_0-9]*)
  | (?P<op>->|\+=|-=|==|!=|<=|>=|.)
""", re.X | re.S)

EXTREME_NUMBERS = (
    "0", "-1", "1e308", "1e-308", "1e309", "5e-324", "nan", "inf", "-inf", "9" * 5000,
    "1" + "0" * 400, "0." + "0" * 400 + "1", "1e99999", "4294967296", "18446744073709551616",
    "2147483648", "65536", "256", "255", "-0", "0.0", "1e-9", "00007", "1.", ".5",
)
JUNK = (
    "\x00", "\x01", "\x07", "\x08", "\x0b", "\x0c", "\x1b[31m", "\x7f", "\r", "\r\n", "\t",
    "\ufeff", "\u200b", "\u202e", "\u2028", "\u00e9", "e\u0301", "\u0130", "\ufb00", "\U0001f916",
    "\uff10", "\u0663", "\ud7ff", "\udcff",  # \udcff: the byte 0xff (invalid UTF-8) when written
)
BRACKETS = "{}()[]"


def tokens(text: str) -> list[tuple[str, str]]:
    """``(kind, text)`` for every token, whitespace and comments included (they join back)."""
    return [(m.lastgroup or "op", m.group()) for m in TOKEN.finditer(text)]


def _join(toks: Iterable[tuple[str, str]]) -> str:
    return "".join(t for _, t in toks)


def _solid(toks) -> list[int]:
    return [i for i, (k, _) in enumerate(toks) if k not in ("ws",)]


def encode(text: str) -> bytes:
    return text.encode("utf-8", "surrogateescape")


def decode(data: bytes) -> str:
    return data.decode("utf-8", "surrogateescape")


# --------------------------------------------------------------------------- text operators
# Each takes (rng, text) and returns the mutated text; the same rng and text give the same result.


def op_delete_token(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    idx = _solid(toks)
    if not idx:
        return text
    i = rng.choice(idx)
    n = rng.choice((1, 1, 1, 2, 3, 8))
    return _join(toks[:i] + toks[i + n:])


def op_duplicate_token(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    idx = _solid(toks)
    if not idx:
        return text
    i = rng.choice(idx)
    n = rng.choice((1, 1, 2, 5))
    chunk = toks[i:i + n]
    sep = [("ws", " ")] if rng.random() < 0.7 else []
    return _join(toks[:i + n] + sep + chunk + toks[i + n:])


def op_swap_tokens(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    idx = _solid(toks)
    if len(idx) < 2:
        return text
    a = rng.randrange(len(idx))
    b = min(len(idx) - 1, a + 1) if rng.random() < 0.5 else rng.randrange(len(idx))
    i, j = idx[a], idx[b]
    toks[i], toks[j] = toks[j], toks[i]
    return _join(toks)


def op_extreme_number(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    idx = [i for i, (k, _) in enumerate(toks) if k == "number"]
    value = rng.choice(EXTREME_NUMBERS)
    if not idx:
        idx = _solid(toks) or [0]
        i = rng.choice(idx)
        return _join(toks[:i] + [("number", value), ("ws", " ")] + toks[i:])
    for i in rng.sample(idx, k=1 if rng.random() < 0.8 else min(len(idx), 4)):
        toks[i] = ("number", value)
    return _join(toks)


def op_replace_name(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    idx = [i for i, (k, _) in enumerate(toks) if k == "name"]
    names = sorted({t for k, t in toks if k == "name"})
    if not idx:
        return text
    for i in rng.sample(idx, k=1 if rng.random() < 0.8 else min(len(idx), 5)):
        toks[i] = ("name", rng.choice(names))
    return _join(toks)


def op_bracket(rng: random.Random, text: str) -> str:
    toks = tokens(text)
    opens = [i for i, (_, t) in enumerate(toks) if t in BRACKETS]
    if opens and rng.random() < 0.5:
        i = rng.choice(opens)
        return _join(toks[:i] + toks[i + 1:])
    i = rng.randrange(len(toks) + 1)
    b = rng.choice(BRACKETS) * rng.choice((1, 1, 1, 2, 50))
    return _join(toks[:i] + [("op", b)] + toks[i:])


def op_truncate(rng: random.Random, text: str) -> str:
    return text[:rng.randrange(len(text) + 1)]


def op_junk(rng: random.Random, text: str) -> str:
    i = rng.randrange(len(text) + 1)
    junk = rng.choice(JUNK) * rng.choice((1, 1, 1, 3, 100))
    return text[:i] + junk + text[i:]


def _repeat_line(rng: random.Random, text: str, counts) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return text
    i = rng.randrange(len(lines))
    line = lines[i] if lines[i].endswith("\n") else lines[i] + "\n"
    return "".join(lines[:i] + [line] * rng.choice(counts) + lines[i + 1:])


def op_repeat_line(rng: random.Random, text: str) -> str:
    return _repeat_line(rng, text, (20, 50, 200))


def op_repeat_line_many(rng: random.Random, text: str) -> str:
    return _repeat_line(rng, text, (1000, 3000, 10000))


def op_delete_line(rng: random.Random, text: str) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return text
    i = rng.randrange(len(lines))
    return "".join(lines[:i] + lines[i + rng.choice((1, 1, 2, 5)):])


def op_duplicate_line(rng: random.Random, text: str) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return text
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines) + 1)
    line = lines[i] if lines[i].endswith("\n") else lines[i] + "\n"
    return "".join(lines[:j] + [line] + lines[j:])


def op_deep_nest(rng: random.Random, text: str) -> str:
    return _deep_nest(rng, text, (30, 100, 300))


def op_deep_nest_huge(rng: random.Random, text: str) -> str:
    return _deep_nest(rng, text, (1000, 10000, 100000))


def _deep_nest(rng: random.Random, text: str, depths) -> str:
    """An operand wrapped in many parentheses, unary minuses or `not`s; or nested blocks."""
    toks = tokens(text)
    idx = [i for i, (k, _) in enumerate(toks) if k in ("number", "name")] or [0]
    i = rng.choice(idx)
    depth = rng.choice(depths)
    kind = rng.choice(("paren", "neg", "not", "block"))
    if not toks:
        toks = [("ws", "")]
    tok = toks[i][1]
    if kind == "paren":
        new = "(" * depth + tok + ")" * depth
    elif kind == "neg":
        new = "- " * depth + tok
    elif kind == "not":
        new = "not " * depth + tok
    else:
        new = "if true { " * depth + tok + " }" * depth
    return _join(toks[:i] + [("op", new)] + toks[i + 1:])


TEXT_OPS: dict[str, Callable[[random.Random, str], str]] = {
    "delete_token": op_delete_token,
    "duplicate_token": op_duplicate_token,
    "swap_tokens": op_swap_tokens,
    "extreme_number": op_extreme_number,
    "replace_name": op_replace_name,
    "bracket": op_bracket,
    "truncate": op_truncate,
    "junk": op_junk,
    "repeat_line": op_repeat_line,
    "repeat_line_many": op_repeat_line_many,
    "delete_line": op_delete_line,
    "duplicate_line": op_duplicate_line,
    "deep_nest": op_deep_nest,
    "deep_nest_huge": op_deep_nest_huge,
}
CONTROLLER_WEIGHTS = {
    "delete_token": 3, "duplicate_token": 2, "swap_tokens": 2, "extreme_number": 5,
    "replace_name": 4, "bracket": 2, "truncate": 2, "junk": 2, "repeat_line": 1,
    "delete_line": 2, "duplicate_line": 2, "deep_nest": 1,
}
GENTLE_WEIGHTS = {"extreme_number": 8, "replace_name": 1, "duplicate_line": 1, "junk": 1}
"""Operators that often leave a controller clean, so that its mutant is simulated: extreme
numbers in parameters, guards and motions above all."""
HEAVY_CONTROLLER_WEIGHTS = {**CONTROLLER_WEIGHTS, "repeat_line_many": 1, "deep_nest_huge": 1}
"""The light operators and those that make inputs of thousands of lines (the slow tier)."""
TOML_TEXT_OPS = ("truncate", "junk", "delete_line", "duplicate_line", "swap_tokens",
                 "delete_token", "bracket", "extreme_number")


def mutate_text(text: str, ops: Iterable[str]) -> str:
    for op in ops:
        name, seed = op.rsplit("@", 1)
        text = TEXT_OPS[name](random.Random(int(seed)), text)
    return text


def _draw_ops(rng: random.Random, weights: dict[str, float], counts=(1, 1, 1, 2, 2, 3),
              prefix: str = "") -> tuple[str, ...]:
    names = list(weights)
    chosen = rng.choices(names, weights=[weights[n] for n in names], k=rng.choice(counts))
    return tuple(f"{prefix}{n}@{rng.randrange(1 << 30)}" for n in chosen)


# =========================================================================== TOML values


class Raw(str):
    """TOML text written as is (a 5000-digit integer, a date, an invalid token)."""


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def toml_value(v: Any) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        if abs(v) >= 10**4000:
            return "9" * 5000
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (\uXXXX escapes included)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(str(v))


def dump_toml(data: dict) -> str:
    """A TOML document: top-level values, then tables, then arrays of tables."""
    head, tables, arrays = [], [], []
    for k, v in data.items():
        if isinstance(v, dict) and v and all(not isinstance(x, dict) for x in v.values()):
            tables.append((k, v))
        elif (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)
              and all(all(not isinstance(y, dict) for y in x.values()) for x in v)):
            arrays.append((k, v))
        else:
            head.append(f"{_key(k)} = {toml_value(v)}")
    out = head[:]
    for k, v in tables:
        out.append(f"\n[{_key(k)}]")
        out.extend(f"{_key(a)} = {toml_value(b)}" for a, b in v.items())
    for k, items in arrays:
        for item in items:
            out.append(f"\n[[{_key(k)}]]")
            out.extend(f"{_key(a)} = {toml_value(b)}" for a, b in item.items())
    return "\n".join(out) + "\n"


NAN, INF = float("nan"), float("inf")
EXTREME_VALUES: tuple[Any, ...] = (
    0, -1, 0.0, -0.0, -1.0, 1e308, -1e308, 1e-308, 5e-324, INF, -INF, NAN, 2**63 - 1, -(2**63),
    Raw("9" * 5000), Raw("1e400"), 1e9, 1e15, 0.5, 8.0, 4.0, 1e-12,
)
WRONG_TYPES: tuple[Any, ...] = (
    "text", "", True, False, {}, {"x": 1}, [], [[]], ["a", "b"], [1, 2, 3, 4, 5], [[1, 2], [3, 4]],
    Raw("1979-05-27T07:32:00Z"), Raw("07:32:00"), 1, 1.5, [NAN, NAN], [[[0, 0]]],
)
HOSTILE_STRINGS = (
    "", " ", "\x00", "\x1b[2J", "../../etc/passwd", "a" * 100000, "\u00e9\U0001f916", "\u202eevil",
    "line\nbreak", "<script>alert(1)</script>", "%s%n", "${HOME}", "name with spaces",
)


def _leaves(obj: Any, path: tuple = ()) -> Iterator[tuple[tuple, Any]]:
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))


def _set(obj: Any, path: tuple, value: Any) -> Any:
    if not path:
        return value
    parent = obj
    for p in path[:-1]:
        parent = parent[p]
    parent[path[-1]] = value
    return obj


def _delete(obj: Any, path: tuple) -> None:
    parent = obj
    for p in path[:-1]:
        parent = parent[p]
    del parent[path[-1]]


def _numeric_paths(d) -> list[tuple]:
    return [p for p, v in _leaves(d) if p and isinstance(v, int | float) and not isinstance(v, bool)]


def _deep(d):
    if isinstance(d, dict):
        return {k: _deep(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deep(v) for v in d]
    return d


# --------------------------------------------------------------------------- generic dict operators


def dop_extreme(rng, d):
    paths = _numeric_paths(d)
    if paths:
        for p in rng.sample(paths, k=1 if rng.random() < 0.7 else min(3, len(paths))):
            _set(d, p, rng.choice(EXTREME_VALUES))
    return d


def dop_drop_key(rng, d):
    paths = [p for p, _ in _leaves(d) if p and isinstance(p[-1], str)]
    if paths:
        _delete(d, rng.choice(paths))
    return d


def dop_extra_key(rng, d):
    dicts = [p for p, v in _leaves(d) if isinstance(v, dict)]
    p = rng.choice(dicts)
    target = d
    for k in p:
        target = target[k]
    key = rng.choice(("nmae", "colour", "z", "goal", "size", "rect", "polygon", "trials",
                      "", " ", "\u00e9", "a.b", "from", "until", "x" * 300))
    target[key] = rng.choice(EXTREME_VALUES + WRONG_TYPES)
    return d


def dop_wrong_type(rng, d):
    paths = [p for p, _ in _leaves(d) if p]
    if paths:
        _set(d, rng.choice(paths), rng.choice(WRONG_TYPES))
    return d


def dop_hostile_string(rng, d):
    paths = [p for p, v in _leaves(d) if p and isinstance(v, str)]
    if paths:
        _set(d, rng.choice(paths), rng.choice(HOSTILE_STRINGS))
    return d


# --------------------------------------------------------------------------- arena operators


def _circle(n: int, cx=5.0, cy=2.0, r=0.5):
    return [[cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)]
            for k in range(n)]


DEGENERATE_REGIONS: tuple[dict, ...] = (
    {"polygon": []}, {"polygon": [[1, 1]]}, {"polygon": [[1, 1], [2, 2]]},
    {"polygon": [[1, 1], [2, 2], [3, 3]]},  # collinear
    {"polygon": [[1, 1], [2, 2], [2, 1], [1, 2]]},  # a bow-tie
    {"polygon": [[1, 1], [1, 1], [1, 1], [1, 1]]},
    {"polygon": [[1, 1], [1 + 1e-7, 1], [1, 1 + 1e-7]]},  # area 5e-15
    {"polygon": [[1, 1], [2, 1], [2, 2], [1, 2], [1, 1], [1, 1]]},
    {"polygon": [[0.5, 0.5], [2, 0.5], [2, 3.5], [0.5, 3.5], [1, 2]]},
    {"polygon": [[INF, INF], [0, 0], [1, 1]]}, {"polygon": [[NAN, 0], [1, 0], [1, 1]]},
    {"polygon": [[1, 1, 1], [2, 1, 1], [2, 2, 1]]}, {"polygon": [[[1, 1]], [[2, 1]], [[2, 2]]]},
    {"polygon": [["a", "b"], ["c", "d"], ["e", "f"]]},
    {"polygon": [[1e308, 1e308], [-1e308, 1e308], [0, -1e308]]},
    {"rect": [1, 1, 1, 1]}, {"rect": [2, 2, 1, 1]}, {"rect": [0, 0, 8, 4]},
    {"rect": [NAN, 0, 1, 1]}, {"rect": [-INF, -INF, INF, INF]}, {"rect": [1, 2, 3]},
    {"rect": [0.3, 0.6, 0.3000001, 0.6000001]}, {"rect": [1, 1, 2, 2, 3]},
    {"rect": [0.2, 0.5, 2.2, 3.5], "polygon": [[0, 0], [1, 0], [1, 1]]}, {},
    {"polygon": [[0.3, 0.6], [2, 0.6], [2, 3.4]], "extra": 1},
)


def aop_region(rng, d):
    keys = ["nest", "start", "obstacle"]
    which = rng.choice(keys)
    if which == "obstacle":
        region = rng.choice(DEGENERATE_REGIONS + ({"polygon": _circle(rng.choice((1000, 20000)))},))
        obstacles = d.setdefault("obstacle", [])
        if obstacles and rng.random() < 0.5:
            obstacles[rng.randrange(len(obstacles))] = _deep(region)
        else:
            obstacles.append(_deep(region))
    else:
        d[which] = _deep(rng.choice(DEGENERATE_REGIONS))
    return d


def aop_many_obstacles(rng, d):
    return _obstacles(rng, d, (20, 50, 200))


def aop_thousands_of_obstacles(rng, d):
    return _obstacles(rng, d, (1000, 2000, 5000))


def _obstacles(rng, d, counts):
    n = rng.choice(counts)
    w, h = (d.get("size") or [8.0, 4.0])[:2] if isinstance(d.get("size"), list) else (8.0, 4.0)
    w = w if isinstance(w, int | float) and 0 < w < 1e6 else 8.0
    h = h if isinstance(h, int | float) and 0 < h < 1e6 else 4.0
    s = rng.choice((0.005, 0.02, 0.1))
    obs = []
    for _ in range(n):
        x, y = rng.uniform(2.6, w - 0.2), rng.uniform(0.0, h - s)
        if rng.random() < 0.8:
            obs.append({"rect": [round(x, 4), round(y, 4), round(x + s, 4), round(y + s, 4)]})
        else:
            obs.append({"polygon": [[round(x, 4), round(y, 4)], [round(x + s, 4), round(y, 4)],
                                    [round(x, 4), round(y + s, 4)]]})
    d["obstacle"] = (d.get("obstacle") if isinstance(d.get("obstacle"), list) else []) + obs
    return d


def aop_size(rng, d):
    d["size"] = _deep(rng.choice((
        [1e308, 1e308], [INF, 4.0], [NAN, 4.0], [8.0, -4.0], [0, 0], [0.3, 0.3], [1e-308, 4.0],
        [8.0], [8.0, 4.0, 2.0], [Raw("9" * 5000), 4], [8, 4], [2.2, 4.0], [6.3, 4.0],
        [8.0, 0.35], [-INF, -INF], [16.0, 8.0],
    )))
    return d


def aop_large_size(rng, d):
    """Large but finite arenas: the A* grid and the pictures grow with them."""
    d["size"] = _deep(rng.choice(([1e6, 1e6], [1e4, 1e4], [100, 100], [1000, 4], [8, 1000],
                                  [1e9, 4], [40, 20])))
    return d


def aop_goal(rng, d):
    d["goal"] = _deep(rng.choice((
        [NAN, NAN], [INF, 2.0], [-1, 2], [8, 4], [0, 0], [6.2], [1.2, 2.0], [1e308, 1e308],
        [3.69, 2.0], [7.95, 2.0], [6.2, 2.0, 0.0], "east",
    )))
    return d


def aop_light(rng, d):
    d["light"] = _deep(rng.choice((
        {"intensity": 0.0}, {"intensity": -1.0}, {"intensity": INF}, {"intensity": NAN},
        {"intensity": 1e308}, {"intensity": 5e-324}, {"position": [NAN, NAN]},
        {"position": [-1, -1]}, {"position": [1e308, 2]}, {"position": [8, 4], "intensity": 1e-300},
        {}, {"colour": "red"},
    )))
    if rng.random() < 0.2:
        d["light"] = rng.choice(WRONG_TYPES)
    return d


ARENA_OPS: dict[str, Callable] = {
    "extreme": dop_extreme, "drop_key": dop_drop_key, "extra_key": dop_extra_key,
    "wrong_type": dop_wrong_type, "hostile_string": dop_hostile_string, "region": aop_region,
    "many_obstacles": aop_many_obstacles, "size": aop_size, "goal": aop_goal, "light": aop_light,
    "thousands_of_obstacles": aop_thousands_of_obstacles, "large_size": aop_large_size,
}
ARENA_WEIGHTS = {"extreme": 5, "drop_key": 2, "extra_key": 2, "wrong_type": 3,
                 "hostile_string": 1, "region": 5, "size": 3, "goal": 2, "light": 2}
HEAVY_ARENA_WEIGHTS = {**ARENA_WEIGHTS, "many_obstacles": 1, "thousands_of_obstacles": 1,
                       "large_size": 1}
"""The light operators and those whose arenas take seconds to minutes to path (the slow tier)."""


# --------------------------------------------------------------------------- spec operators

TINY_SPEC = {
    "name": "tiny", "description": "one trial of 5 robots for 20 ticks",
    "behaviors": ["behaviors/subgoal.fsm"], "arenas": ["open1"], "robots": [5], "trials": 1,
    "seed": 1, "max_ticks": 20, "hold_ticks": 5, "pair_seeds": True,
}
SPEC_NUMBERS: tuple[Any, ...] = (
    1e8, 100000000, 0, -1, -1.0, 0.5, 2.5, 1e308, INF, NAN, 2**63 - 1, 2**64, Raw("9" * 5000),
    "5", True, [], 10**12,
)


def sop_number(rng, d):
    key = rng.choice(("trials", "seed", "max_ticks", "hold_ticks", "robots", "trials"))
    value = rng.choice(SPEC_NUMBERS)
    d[key] = [value] if key == "robots" and rng.random() < 0.7 else value
    return d


def sop_trials(rng, d):
    d["trials"] = rng.choice((1e8, 100000000, 10**9, 10**15, 1e8 + 0.5))
    return d


def sop_paths(rng, d):
    key = rng.choice(("behaviors", "arenas"))
    bad = rng.choice((
        "nope.fsm", "behaviors/common/path_formation.fsm", "", "/dev/null", "arenas/open1.toml",
        "behaviors", "../behaviors/subgoal.fsm", "README.md", "\x00", "open9", "arenas",
        "tests/golden/check/011_undefined_state.fsm", "experiments/paper.toml", "a" * 5000,
        "behaviors/subgoal.fsm\n", "tests/arenas_bad/unreachable.toml", "-",
    ))
    value = d.get(key) if isinstance(d.get(key), list) else []
    mode = rng.random()
    if mode < 0.4:
        d[key] = [bad]
    elif mode < 0.7:
        d[key] = value + [bad]
    elif mode < 0.85:
        d[key] = value + value[:1]  # listed twice
    else:
        d[key] = []
    return d


def sop_escape(rng, d):
    key = rng.choice(("name", "out", "out", "name"))
    d[key] = rng.choice(("../escape", "../../escape", "out/../../escaped", "..", ".", "",
                         "/dev/null/out", "a/../../b", "name/with/slashes", "\x00", "..\\x",
                         "out/\u00e9\U0001f916", "x" * 300))
    if key == "out" and rng.random() < 0.3:
        d.pop("name", None)
    return d


def sop_failures(rng, d):
    d["failures"] = _deep(rng.choice((
        -0.1, 1.5, NAN, INF, 1, 0, True, "10%", {"fraction": NAN}, {"fraction": 0.5, "from": -1},
        {"fraction": 0.5, "from": 10, "until": 5}, {"fraction": 0.5, "until": 10**20},
        {"fraction": 1.0, "from": 0, "until": 1}, {"from": 0}, {"fraction": 0.5, "when": 3},
        {"fraction": 0.5, "from": 2**63 - 1}, [0.1],
    )))
    return d


def sop_params(rng, d):
    beh = d.get("behaviors")  # an earlier operator may have made it anything
    beh = beh if isinstance(beh, list) and beh else ["behaviors/subgoal.fsm"]
    key = rng.choice(("*", str(beh[0]), "nope.fsm", ""))
    name = rng.choice(("subgoal_gap", "nope", "", "max_speed", "hold", "x" * 100))
    value = rng.choice(("60cm", "1e308cm", "-1m", "nan", "inf", "", "60", "60kg", "9" * 5000,
                        NAN, INF, -1, 0, True, 1e308, Raw("9" * 5000), "1e-308s", "60 cm"))
    if rng.random() < 0.15:
        d["params"] = rng.choice(WRONG_TYPES)
    else:
        d["params"] = {key: {name: value}}
    return d


def sop_world(rng, d):
    field_ = rng.choice(("substeps", "tick", "camera_range", "rab_range", "rab_bytes", "rab_noise",
                         "rab_drop", "line_of_sight", "light_model", "proximity_range",
                         "collision_slop", "solver_iterations", "edge_cell", "nope"))
    value = rng.choice((0, -1, 0.0, -1.0, NAN, INF, 1e-9, 1e308, 10**9, "x", "paper", True, [],
                        2**63 - 1, 0.5, 1.5))
    d["world"] = {field_: value} if rng.random() < 0.9 else rng.choice(WRONG_TYPES)
    return d


def sop_compare(rng, d):
    listed = d.get("behaviors")
    beh = [str(b) for b in listed] if isinstance(listed, list) and listed else ["behaviors/subgoal.fsm"]
    d["compare"] = rng.choice((
        {"baseline": beh[0], "treatment": beh[0]}, {"baseline": "nope.fsm", "treatment": beh[0]},
        {"baseline": beh[0]}, {}, {"baseline": beh[0], "treatment": beh[-1], "extra": 1},
        "behaviors/subgoal.fsm", [],
    ))
    return d


SPEC_OPS: dict[str, Callable] = {
    "number": sop_number, "trials": sop_trials, "paths": sop_paths, "escape": sop_escape,
    "failures": sop_failures, "params": sop_params, "world": sop_world, "compare": sop_compare,
    "extreme": dop_extreme, "drop_key": dop_drop_key, "extra_key": dop_extra_key,
    "wrong_type": dop_wrong_type, "hostile_string": dop_hostile_string,
}
SPEC_WEIGHTS = {"number": 4, "trials": 1, "paths": 3, "escape": 3, "failures": 2, "params": 3,
                "world": 3, "compare": 2, "extreme": 2, "drop_key": 2, "extra_key": 1,
                "wrong_type": 2, "hostile_string": 1}


# --------------------------------------------------------------------------- trace operators
# A trace is (arrays: dict[str, np.ndarray], meta: dict | str); byte-level operators come after.

TRACE_ARRAYS = ("position", "heading", "state", "led", "alive", "fired", "tick", "fired_count")


def _pick_array(rng, arrays):
    keys = [k for k in arrays if k != "meta"]
    return rng.choice(keys) if keys else None


def top_drop(rng, arrays, meta):
    keys = list(arrays) + ["meta"]
    k = rng.choice(keys)
    if k == "meta":
        meta = None
    else:
        arrays.pop(k)
    return arrays, meta


def top_extra(rng, arrays, meta):
    arrays[rng.choice(("extra", "position2", "meta2", "allow_pickle"))] = np.zeros(3)
    return arrays, meta


def top_shape(rng, arrays, meta):
    k = _pick_array(rng, arrays)
    if k is None:
        return arrays, meta
    a = arrays[k]
    choice = rng.choice(("scalar", "flat", "extra_dim", "zero_T", "zero_N", "transpose", "short_T",
                         "wide", "one"))
    if choice == "scalar":
        a = np.asarray(a.ravel()[0] if a.size else 0, dtype=a.dtype)
    elif choice == "flat":
        a = a.ravel()
    elif choice == "extra_dim":
        a = a[..., None]
    elif choice == "zero_T":
        a = a[:0]
    elif choice == "zero_N" and a.ndim >= 2:
        a = a[:, :0]
    elif choice == "transpose" and a.ndim >= 2:
        a = np.ascontiguousarray(np.swapaxes(a, 0, 1))
    elif choice == "short_T":
        a = a[: max(1, len(a) // 2)] if a.ndim else a
    elif choice == "wide" and a.ndim >= 1:
        a = np.concatenate([a, a], axis=-1)
    else:
        a = a[:1] if a.ndim else a
    arrays[k] = a
    return arrays, meta


def top_dtype(rng, arrays, meta):
    k = _pick_array(rng, arrays)
    if k is None:
        return arrays, meta
    dtype = rng.choice(("float64", "float16", "int8", "uint64", "complex128", "bool", "<U5", "S3",
                        "datetime64[s]", "object", "int64", "V4"))
    a = arrays[k]
    try:
        arrays[k] = a.astype(dtype)
    except (TypeError, ValueError):
        arrays[k] = np.zeros(a.shape, dtype=dtype) if dtype != "object" else a.astype(object)
    return arrays, meta


def top_values(rng, arrays, meta):
    k = rng.choice([x for x in TRACE_ARRAYS if x in arrays] or [None])
    if k is None:
        return arrays, meta
    a = arrays[k].copy()
    if a.size == 0:
        return arrays, meta
    flat = a.reshape(-1)
    if a.dtype.kind == "f":
        v = rng.choice((np.nan, np.inf, -np.inf, 1e30, -1e30, 3.0e38))
    elif a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        v = rng.choice((info.max, info.min, -1, -2, 10_000, 255))
    elif a.dtype.kind == "b":
        v = False
    else:
        return arrays, meta
    if rng.random() < 0.5:
        flat[rng.randrange(flat.size)] = v
    else:
        flat[:] = v
    arrays[k] = a
    return arrays, meta


def top_tick(rng, arrays, meta):
    t = arrays.get("tick")
    if t is None or t.size == 0:
        return arrays, meta
    arrays["tick"] = rng.choice((
        t[::-1].copy(), np.zeros_like(t), t * 0 + 5, t - 10**6, t * 10**15, t + 2**62,
        np.full_like(t, -1),
    ))
    return arrays, meta


META_VALUES = ("not json", "", "{", "null", "[]", "1", "\"text\"", "{\"states\": 1}", "NaN",
               "{\"a\": NaN}", "\x00", "[" * 100000 + "]" * 100000, "\ud800")


def top_meta_text(rng, arrays, meta):
    return arrays, rng.choice(META_VALUES)


def top_meta_field(rng, arrays, meta):
    if not isinstance(meta, dict):
        return arrays, meta
    meta = _deep(meta)
    key = rng.choice(("states", "labels", "transitions", "colours", "landmarks", "summary",
                      "robots", "tick_seconds", "seed", "arena", "arena_file", "behavior", "format"))
    mode = rng.random()
    if mode < 0.2:
        meta.pop(key, None)
    elif key in ("states", "labels", "colours") and mode < 0.6:
        meta[key] = rng.choice(([], ["x"], ["nope"] * 1000, [None], [1, 2], "ABC", {"a": 1},
                                ["\x00"], ["<script>x</script>"]))
    elif key == "arena_file" and mode < 0.7:
        meta[key] = rng.choice(("", "/", "/dev/null", "/dev/zero", "README.md", "nope.toml",
                                str(REPO / "behaviors" / "subgoal.fsm"), "arena.toml", ".",
                                str(REPO / "tests" / "arenas_bad" / "unreachable.toml")))
        if rng.random() < 0.5:
            meta["arena"] = rng.choice(("open9", "", "../arenas/open1", None))
    elif key == "transitions" and mode < 0.7:
        meta[key] = rng.choice(({}, {"x": 1}, {lbl: None for lbl in meta.get("labels", [])},
                                {lbl: ["", ""] for lbl in meta.get("labels", [])},
                                {lbl: ["Nope", "Nope"] for lbl in meta.get("labels", [])}, []))
    elif key == "summary" and mode < 0.7:
        s = dict(meta.get("summary") or {})
        s.update(rng.choice(({"formed": True, "formation_tick": -1},
                             {"formed": True, "path": [[NAN, NAN]]},
                             {"formed": True, "path": "x"}, {"formed": "yes"},
                             {"path": [[1e308, 1e308], [0, 0]], "formed": True},
                             {"formation_tick": 10**30, "formed": True})))
        meta["summary"] = s
    else:
        meta[key] = rng.choice((None, -1, 0, NAN, INF, 1e308, "x", [], {}, True, 10**30,
                                "9" * 5000))
    return arrays, meta


TRACE_OPS: dict[str, Callable] = {
    "drop": top_drop, "extra": top_extra, "shape": top_shape, "dtype": top_dtype,
    "values": top_values, "tick": top_tick, "meta_text": top_meta_text,
    "meta_field": top_meta_field,
}
TRACE_WEIGHTS = {"drop": 2, "extra": 1, "shape": 4, "dtype": 3, "values": 3, "tick": 2,
                 "meta_text": 2, "meta_field": 5}


def _npy(array: np.ndarray | None, header: dict | None = None, payload: bytes | None = None) -> bytes:
    buf = io.BytesIO()
    if header is None:
        np.lib.format.write_array(buf, array, allow_pickle=True)
        return buf.getvalue()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + (payload or b"")


def write_npz(arrays: dict[str, np.ndarray], meta: dict | str | None, compress: bool,
              raw: dict[str, bytes] | None = None) -> bytes:
    """The ``.npz`` of a trace: ``meta`` (JSON unless a string already), then the arrays;
    ``raw`` entries are written as given (hand-made ``.npy`` bytes)."""
    buf = io.BytesIO()
    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", mode) as z:
        def put(name: str, data: bytes) -> None:  # a fixed date: the same bytes every time
            z.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), data, mode)

        if meta is not None:
            text = meta if isinstance(meta, str) else json.dumps(meta)
            put("meta.npy", _npy(np.array(text)))
        for k, a in arrays.items():
            if not (raw and k in raw):
                put(f"{k}.npy", _npy(a))
        for k, data in (raw or {}).items():
            put(f"{k}.npy", data)
    return buf.getvalue()


def huge_header_entries(rng: random.Random, arrays: dict[str, np.ndarray]) -> dict[str, bytes]:
    """One array whose ``.npy`` header declares a huge (or negative, or odd) shape or dtype."""
    k = rng.choice([x for x in TRACE_ARRAYS if x in arrays] or ["position"])
    a = arrays.get(k, np.zeros((2, 2, 2), np.float32))
    shape = rng.choice(((2**40, 5, 2), (10**6, 10**6, 2), (2**62,), (-1, 5, 2), (10**7, 5, 2),
                        (2**31, 2), (0, 2**40, 2)))
    descr = rng.choice((a.dtype.str, a.dtype.str, "<U999999999", "|V1000000000", "<f8"))
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    try:
        return {k: _npy(None, header, a.tobytes())}
    except (ValueError, TypeError):
        return {k: b"\x93NUMPY\x01\x00\x20\x00{'descr': '<f4', 'shape': (" + b"9" * 20 + b",)}\n"}


def zip_op(rng: random.Random, data: bytes) -> bytes:
    choice = rng.choice(("truncate", "truncate", "flip", "empty", "garbage", "prefix", "gzip",
                         "zeros", "central"))
    if choice == "truncate":
        return data[: rng.randrange(len(data) + 1)]
    if choice == "flip":
        b = bytearray(data)
        for _ in range(rng.choice((1, 3, 30))):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)
    if choice == "empty":
        return b""
    if choice == "garbage":
        return bytes(rng.randrange(256) for _ in range(rng.choice((1, 4, 100, 5000))))
    if choice == "prefix":
        return b"PK\x03\x04" + bytes(rng.randrange(256) for _ in range(200))
    if choice == "gzip":
        import gzip

        return gzip.compress(data)
    if choice == "zeros":
        return b"\x00" * rng.choice((1, 22, 1000))
    # central directory entries that claim huge sizes
    b = bytearray(data)
    at = b.rfind(b"PK\x01\x02")
    if at >= 0:
        b[at + 20:at + 28] = b"\xff\xff\xff\x7f\xff\xff\xff\x7f"
    return bytes(b)


# =========================================================================== the corpus


def controller_corpus() -> list[str]:
    files = sorted(REPO.glob("behaviors/**/*.fsm")) + sorted(REPO.glob("tests/golden/check/*.fsm"))
    return [p.relative_to(REPO).as_posix() for p in files]


def arena_corpus() -> list[str]:
    return [p.relative_to(REPO).as_posix() for p in sorted(REPO.glob("arenas/*.toml"))]


def spec_corpus() -> list[str]:
    return ["tiny"] + [p.relative_to(REPO).as_posix() for p in sorted(REPO.glob("experiments/*.toml"))]


_INCLUDE = re.compile(r'^\s*include\s+"([^"\n]+)"', re.M)


def include_closure(rel: str) -> list[str]:
    """``rel`` and every file it includes (transitively) that exists, relative to the repo."""
    out, todo = [], [rel]
    while todo:
        r = todo.pop()
        if r in out:
            continue
        p = REPO / r
        if not p.is_file():
            continue
        out.append(r)
        for inc in _INCLUDE.findall(p.read_text(encoding="utf-8", errors="replace")):
            q = (p.parent / inc).resolve()
            if q.is_relative_to(REPO):
                todo.append(q.relative_to(REPO).as_posix())
    return out


def _entries_for(rel: str, corpus: list[str]) -> list[str]:
    """The corpus files whose include closure holds ``rel`` (``rel`` first when it is one)."""
    return [e for e in corpus if rel in include_closure(e) and not _is_fragment(e)] or [rel]


def _is_fragment(rel: str) -> bool:
    text = (REPO / rel).read_text(encoding="utf-8", errors="replace")
    return re.search(r"^\s*fragment\s", text, re.M) is not None


# =========================================================================== building cases


def _mutated_toml(data: dict, muts, ops: dict) -> str:
    """``data`` with the structural mutations of ``muts`` applied in order (``ops[name]``), dumped
    as TOML, then the text ones (``text.NAME@seed``)."""
    text_ops = []
    for op in muts:
        name, seed = op.rsplit("@", 1)
        if name.startswith("text."):
            text_ops.append(f"{name[5:]}@{seed}")
        else:
            data = ops[name](random.Random(int(seed)), data)
    return mutate_text(dump_toml(data), text_ops)


class Fuzzer:
    """Makes and runs cases; ``workdir`` holds every file it writes (the base trace, the cases)."""

    def __init__(self, workdir: str | Path, seed: int = 0, timeout: float = DEFAULT_TIMEOUT,
                 memory_headroom: int | None = MEMORY_HEADROOM, heavy: bool = False):
        self.workdir = Path(workdir)
        self.heavy = heavy  # also the operators that make huge inputs (thousands of lines, obstacles)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.seed = seed
        self.timeout = timeout
        self.memory_headroom = memory_headroom
        self._base_trace: tuple[dict, dict] | None = None
        self.controllers = controller_corpus()

    # -- the base trace ----------------------------------------------------------------------
    def base_trace(self) -> tuple[dict[str, np.ndarray], dict]:
        """A real 20-tick trace of 5 robots (arrays, meta), written once by `fsmlang simulate`."""
        if self._base_trace is None:
            where = self.workdir / "base-trace"
            where.mkdir(exist_ok=True)
            path = where / "base.npz"
            if not path.is_file():
                code, out, _, _ = _call_main(["simulate", str(REPO / "behaviors/subgoal.fsm"),
                                              *SIM_ARGS, "--trace", str(path)])
                if code != 0:
                    raise RuntimeError(f"cannot write the base trace:\n{out}")
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files if k != "meta"}
                meta = json.loads(str(data["meta"]))
            if isinstance(meta.get("summary"), dict):  # the one field that differs between runs
                meta["summary"]["wall_seconds"] = 0.0
            self._base_trace = (arrays, meta)
        arrays, meta = self._base_trace
        return {k: v.copy() for k, v in arrays.items()}, _deep(meta)

    # -- cases -------------------------------------------------------------------------------
    def rng(self, kind: str, index: int) -> random.Random:
        return random.Random(f"{self.seed}:{kind}:{index}")

    def case(self, kind: str, index: int, sources: list[str] | None = None,
             weights: dict[str, float] | None = None) -> Case:
        """Case ``index`` of ``kind`` (``sources``: draw the mutated file from these only;
        ``weights``: one controller operator drawn from these, e.g. :data:`GENTLE_WEIGHTS`)."""
        rng = self.rng(kind, index)
        if kind == "controller":  # half the cases mutate a shipped behaviour: those check clean
            shipped = [c for c in self.controllers if c.startswith("behaviors/")]
            pool = sources or (shipped if rng.random() < 0.5 else self.controllers)
            source = rng.choice(pool)
            if weights:
                ops = _draw_ops(rng, weights, counts=(1,))
            else:
                ops = _draw_ops(rng, HEAVY_CONTROLLER_WEIGHTS if self.heavy else CONTROLLER_WEIGHTS)
        elif kind == "arena":
            source = rng.choice(sources or arena_corpus())
            ops = _draw_ops(rng, HEAVY_ARENA_WEIGHTS if self.heavy else ARENA_WEIGHTS,
                            counts=(1, 1, 1, 2, 2))
            if rng.random() < 0.2:
                ops += _draw_ops(rng, {n: 1 for n in TOML_TEXT_OPS}, counts=(1,), prefix="text.")
        elif kind == "spec":
            source = rng.choice(sources or ["tiny"] * 4 + spec_corpus()[1:])
            ops = _draw_ops(rng, SPEC_WEIGHTS, counts=(1, 1, 1, 2))
            if rng.random() < 0.15:
                ops += _draw_ops(rng, {n: 1 for n in TOML_TEXT_OPS}, counts=(1,), prefix="text.")
        elif kind == "trace":
            source = "trace"
            r = rng.random()
            if r < 0.2:
                ops = (f"zip.op@{rng.randrange(1 << 30)}",)
            elif r < 0.3:
                ops = (f"zip.huge_header@{rng.randrange(1 << 30)}",)
            else:
                ops = _draw_ops(rng, TRACE_WEIGHTS, counts=(1, 1, 1, 2))
            ops += (f"cmd@{rng.randrange(1 << 30)}",)
        else:
            raise ValueError(f"unknown kind {kind!r}")
        if kind != "trace":
            ops += (f"cmd@{rng.randrange(1 << 30)}",)
        return self.build(kind, index, source, ops)

    def cases(self, kind: str, n: int, start: int = 0, sources: list[str] | None = None,
              weights: dict[str, float] | None = None) -> Iterator[Case]:
        for i in range(start, start + n):
            yield self.case(kind, i, sources, weights)

    def build(self, kind: str, index: int, source: str, ops: tuple[str, ...]) -> Case:
        """The case that ``ops`` make of ``source``: deterministic, so a recipe replays it."""
        cmd_seed = next((int(o.split("@")[1]) for o in ops if o.startswith("cmd@")), 0)
        crng = random.Random(cmd_seed)
        muts = tuple(o for o in ops if not o.startswith("cmd@"))
        if kind == "controller":
            return self._controller(index, source, ops, muts, crng)
        if kind == "arena":
            return self._arena(index, source, ops, muts, crng)
        if kind == "spec":
            return self._spec(index, source, ops, muts, crng)
        return self._trace(index, ops, muts, crng)

    def _controller(self, index, source, ops, muts, crng) -> Case:
        entries = _entries_for(source, self.controllers)
        entry = crng.choice(entries)
        files = {r: (REPO / r).read_bytes() for f in entries for r in include_closure(f)}
        files.setdefault(source, (REPO / source).read_bytes())
        files[source] = encode(mutate_text(decode(files[source]), muts))
        fmt = crng.choice(("text",) * 6 + ("json", "sarif", "github"))
        steps = []
        if entry != source:  # a fragment: checked alone, then through the behaviour that includes it
            steps.append(Step(("check", source)))
        steps.append(Step(("check", entry) + (("--format", fmt) if fmt != "text" else ())))
        stem = Path(entry).stem  # a library behaviour made for one arena runs in it
        arena = ("--arena", stem) if (REPO / "arenas" / f"{stem}.toml").is_file() else ()
        steps.append(Step(("simulate", entry, *arena, *SIM_ARGS), only_if_clean=True))
        return Case("controller", index, source, ops, files, tuple(steps), source)

    def _arena(self, index, source, ops, muts, crng) -> Case:
        data = tomllib.loads((REPO / source).read_text(encoding="utf-8"))
        text = _mutated_toml(data, muts, ARENA_OPS)
        cmd = crng.choices(("path", "show", "show-no-paths", "simulate"), weights=(5, 2, 1, 2))[0]
        if cmd == "path":
            argv = ("arena", "path", "arena.toml", "--json")
        elif cmd == "show":
            argv = ("arena", "show", "arena.toml", "-o", "arena.png")
        elif cmd == "show-no-paths":
            argv = ("arena", "show", "arena.toml", "-o", "arena.png", "--no-paths")
        else:
            argv = ("simulate", str(REPO / "behaviors/subgoal.fsm"), "--arena", "arena.toml", *SIM_ARGS)
        return Case("arena", index, source, ops, {"arena.toml": encode(text)}, (Step(argv),),
                    "arena.toml")

    def _spec(self, index, source, ops, muts, crng) -> Case:
        if source == "tiny":
            data = _deep(TINY_SPEC)
        else:
            data = tomllib.loads((REPO / source).read_text(encoding="utf-8"))
            # a shipped sweep is hundreds of 100-robot trials: keep one arena and one size
            data["arenas"] = [crng.choice(data.get("arenas") or ["open1"])]
            data["robots"] = [min(data.get("robots") or [100])]
        text = _mutated_toml(data, muts, SPEC_OPS)
        limit = "1" if _cheap_spec(text) else "0"
        argv = ("experiment", "spec.toml", "--workers", "1", "--quiet", "--limit", limit)
        return Case("spec", index, source, ops, {"spec.toml": encode(text)}, (Step(argv),),
                    "spec.toml")

    def _trace(self, index, ops, muts, crng) -> Case:
        arrays, meta = self.base_trace()
        raw: dict[str, bytes] = {}
        zip_ops = []
        extra_files: dict[str, bytes] = {}
        for op in muts:
            name, seed = op.rsplit("@", 1)
            r = random.Random(int(seed))
            if name == "zip.op":
                zip_ops.append(r)
            elif name == "zip.huge_header":
                raw.update(huge_header_entries(r, arrays))
            else:
                arrays, meta = TRACE_OPS[name](r, arrays, meta)
        if isinstance(meta, dict) and meta.get("arena_file") == "arena.toml":
            arena = dump_toml(ARENA_OPS["extreme"](random.Random(index), tomllib.loads(
                (REPO / "arenas/open1.toml").read_text(encoding="utf-8"))))
            extra_files["arena.toml"] = encode(arena)
        data = write_npz(arrays, meta, compress=crng.random() < 0.5, raw=raw)
        for r in zip_ops:
            data = zip_op(r, data)
        cmd = crng.choices(("html", "png", "gif", "plot", "mp4", "frame"),
                           weights=(4, 3, 1, 2, 0.3, 1))[0]
        argv = {
            "html": ("replay", "trace.npz", "-o", "out.html"),
            "png": ("replay", "trace.npz", "-o", "out.png"),
            "frame": ("replay", "trace.npz", "-o", "out.png", "--frame",
                      str(crng.choice((0, 5, -2, 10**6, -(10**6))))),
            "gif": ("replay", "trace.npz", "-o", "out.gif", "--max-frames", "4"),
            "mp4": ("replay", "trace.npz", "-o", "out.mp4", "--max-frames", "4"),
            "plot": ("plot", "trace.npz", "-o", "out.png"),
        }[cmd]
        return Case("trace", index, "trace", ops, {"trace.npz": data, **extra_files},
                    (Step(argv),), "trace.npz")

    # -- running -----------------------------------------------------------------------------
    def case_dir(self, case: Case) -> Path:
        """A fresh folder three levels deep (a spec's `../../x` stays inside ``workdir``)."""
        root = self.workdir / "cases"
        root.mkdir(exist_ok=True)
        d = Path(tempfile.mkdtemp(prefix=f"{case.kind}-{case.index}-", dir=root)) / "a" / "b"
        d.mkdir(parents=True)
        return d

    def execute(self, case: Case) -> Outcome:
        return execute(case, self.case_dir(case), timeout=self.timeout,
                       memory_headroom=self.memory_headroom)

    def failures(self, kind: str, n: int, start: int = 0, sources: list[str] | None = None,
                 stats: dict | None = None, weights: dict[str, float] | None = None,
                 ) -> dict[str, tuple[Case, Outcome]]:
        """Run ``n`` cases; the smallest failing case of each distinct signature."""
        found: dict[str, tuple[Case, Outcome]] = {}
        for case in self.cases(kind, n, start, sources, weights):
            out = self.execute(case)
            if stats is not None:
                stats["cases"] = stats.get("cases", 0) + 1
                if any(s.argv[0] == "simulate" for s in case.steps) and kind == "controller" \
                        and "$ fsmlang simulate" in out.output:
                    stats["simulated"] = stats.get("simulated", 0) + 1
                stats.setdefault("codes", {}).setdefault(out.code, 0)
                stats["codes"][out.code] += 1
            if out.failed:
                old = found.get(out.signature)
                if old is None or case.size() < old[0].size():
                    found[out.signature] = (case, out)
        return found


def _cheap_spec(text: str) -> bool:
    """Whether one trial of this spec is a few seconds at most (then it runs with --limit 1)."""
    try:
        d = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError):
        return False
    robots, ticks, world = d.get("robots", [100]), d.get("max_ticks", 30000), d.get("world", {})
    try:
        small = all(isinstance(r, int) and r <= 10 for r in robots) and isinstance(ticks, int) and ticks <= 50
        if isinstance(world, dict):
            small = small and all(not (isinstance(v, int | float) and not isinstance(v, bool) and v > 100)
                                  for k, v in world.items() if k in ("substeps", "solver_iterations"))
        return bool(small)
    except TypeError:
        return False


# =========================================================================== running one case


class CaseTimeout(BaseException):
    """Raised by SIGALRM in a case that runs too long (not an Exception: `main` lets it through)."""


@contextlib.contextmanager
def _alarm(seconds: float | None):
    usable = (seconds and hasattr(signal, "setitimer")
              and __import__("threading").current_thread() is __import__("threading").main_thread())
    if not usable:
        yield
        return

    def fire(signum, frame):
        raise CaseTimeout(f"no result after {seconds:g} s")

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _vm_size() -> int | None:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return None


@contextlib.contextmanager
def _memory_guard(headroom: int | None):
    try:
        import resource
    except ImportError:  # not POSIX
        yield
        return
    now = _vm_size()
    if not headroom or now is None:
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = now + headroom
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    if soft != resource.RLIM_INFINITY:
        limit = min(limit, soft)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


class _Capture(io.TextIOWrapper):
    def __init__(self):
        super().__init__(io.BytesIO(), encoding="utf-8", errors="strict", write_through=True)

    def text(self) -> str:
        self.flush()
        return self.buffer.getvalue().decode("utf-8", "replace")


def _project_frame(tb) -> str:
    """``file:line in function`` of the innermost frame in fsmlang's or runtime's code."""
    frames = traceback.extract_tb(tb)
    ours = [f for f in frames if Path(f.filename).resolve().is_relative_to(REPO)
            and Path(f.filename).resolve().relative_to(REPO).parts[0] in ("fsmlang", "runtime")]
    f = (ours or frames or [None])[-1]
    if f is None:
        return "?"
    name = Path(f.filename)
    where = name.resolve().relative_to(REPO).as_posix() if name.resolve().is_relative_to(REPO) else name.name
    return f"{where}:{f.lineno} in {f.name}"


def _type_name(exc: BaseException) -> str:
    """The exception's type by its public name (numpy's ``_ArrayMemoryError`` is a MemoryError)."""
    t = next((c for c in type(exc).__mro__ if not c.__qualname__.startswith("_")), type(exc))
    return t.__qualname__ if t.__module__ == "builtins" else f"{t.__module__}.{t.__qualname__}"


def _call_main(argv: list[str], timeout: float | None = None,
               memory_headroom: int | None = None) -> tuple[int, str, str | None, str]:
    """``fsmlang.cli.main(argv)`` with output captured: (code, output, signature, message)."""
    from fsmlang.cli import main

    out, err = _Capture(), _Capture()
    sig = None
    message = ""
    old_env = os.environ.get("FSMLANG_DEBUG")
    os.environ["FSMLANG_DEBUG"] = "1"
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                _memory_guard(memory_headroom), _alarm(timeout):
            code = main(list(argv))
    except CaseTimeout as exc:
        code = TIMEOUT_EXIT
        where = _project_frame(exc.__traceback__).split(":", 1)[0]  # the file: lines vary
        sig = f"hang in {argv[0]} ({where})"
        message = f"hang: {exc}"
        err.write(f"fsmlang-fuzz: {message}\n" + "".join(traceback.format_exception(exc)))
    except SystemExit as exc:  # nothing below main should exit, but report it faithfully
        code = exc.code if isinstance(exc.code, int) else 1
        message = f"SystemExit({exc.code!r}) escaped main"
        sig = f"SystemExit at {_project_frame(exc.__traceback__)}"
    except BaseException as exc:  # main re-raises bugs under FSMLANG_DEBUG: it would return 3
        if isinstance(exc, KeyboardInterrupt):
            raise
        code = 3
        first = " ".join(str(exc).split())  # lark's VisitError puts the cause on a second line
        message = f"{_type_name(exc)}: {first[:300]}"
        sig = f"{_type_name(exc)} at {_project_frame(exc.__traceback__)}"
        err.write(f"fsmlang: internal error: {message}\n" + "".join(traceback.format_exception(exc)))
    finally:
        if old_env is None:
            os.environ.pop("FSMLANG_DEBUG", None)
        else:
            os.environ["FSMLANG_DEBUG"] = old_env
    text = out.text() + err.text()
    if sig is None:
        sig, message = _contract(code, text, argv)
    return code, text, sig, message


def _contract(code: int, text: str, argv) -> tuple[str | None, str]:
    """A signature when exit code and output break the contract (no exception was seen)."""
    if code not in CONTRACT:
        return f"exit {code} from {argv[0]}", f"exit {code}"
    if "internal error" in text:
        line = next(ln for ln in text.splitlines() if "internal error" in ln)
        return f"'internal error' printed by {argv[0]}", line
    if "Traceback (most recent call last)" in text:
        last = [ln for ln in text.splitlines() if ln.strip()][-1]
        return f"traceback printed by {argv[0]}: {last[:80]}", last
    return None, ""


def execute(case: Case, workdir: str | Path, timeout: float | None = DEFAULT_TIMEOUT,
            memory_headroom: int | None = MEMORY_HEADROOM) -> Outcome:
    """Run ``case`` in-process in ``workdir`` (its files written there, the current directory
    while it runs); stop at the first step that breaks the contract."""
    workdir = Path(workdir)
    for rel, data in case.files.items():
        p = workdir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    here = os.getcwd()
    os.chdir(workdir)
    log = []
    code = 0
    try:
        for step in case.steps:
            if step.only_if_clean and code != 0:
                continue
            start = time.monotonic()
            code, text, sig, message = _call_main(list(step.argv), timeout, memory_headroom)
            log.append(f"$ fsmlang {shlex.join(step.argv)}\n{text}[exit {code}, "
                       f"{time.monotonic() - start:.2f} s]\n")
            if sig is not None:
                return Outcome(code, "".join(log), step, f"{sig} [{case.kind}]", message)
    finally:
        os.chdir(here)
    return Outcome(code, "".join(log))


def run_case(case: Case, workdir: str | Path, timeout: float | None = DEFAULT_TIMEOUT) -> tuple[int, str]:
    """Run one case in-process: (the exit code of the step that broke the contract, else of the
    last step run; every step's command line and output)."""
    out = execute(case, workdir, timeout)
    return out.code, out.output


# =========================================================================== subprocesses

_CHILD = "import sys; from fsmlang.cli import main; sys.exit(main(sys.argv[1:]))"


def _limit_child(memory: int | None):
    def pre():
        if memory:
            import resource

            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    return pre


def _child(argv, cwd: Path, env: dict, timeout: float, memory: int | None) -> tuple[int, str, bool]:
    """One command in a child process of its own session: (exit code, output, hung)."""
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, *argv], cwd=cwd, env=env,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, start_new_session=True,
                            preexec_fn=_limit_child(memory))
    try:
        raw, _ = proc.communicate(timeout=timeout)
        return proc.returncode, raw.decode("utf-8", "replace"), False
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        raw, _ = proc.communicate()
        return TIMEOUT_EXIT, raw.decode("utf-8", "replace"), True


def _traceback_site(text: str) -> str | None:
    """``Type at file:line in function`` from a Python traceback in ``text`` (innermost frame of
    fsmlang's or runtime's code), or None."""
    frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', text)
    last = [ln for ln in text.splitlines() if re.match(r"^[A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt|error)\b", ln)]
    if not frames or not last:
        return None
    ours = [(f, n, fn) for f, n, fn in frames
            if Path(f).is_relative_to(REPO) and Path(f).relative_to(REPO).parts[0] in ("fsmlang", "runtime")]
    f, n, fn = (ours or frames)[-1]
    where = Path(f).relative_to(REPO).as_posix() if Path(f).is_relative_to(REPO) else Path(f).name
    kind = last[-1].split(":", 1)[0]
    return f"{kind} at {where}:{n} in {fn}"


def execute_subprocess(case: Case, workdir: str | Path, timeout: float = DEFAULT_TIMEOUT,
                       memory: int | None = 8 << 30) -> Outcome:
    """Run ``case`` with each step in its own process (what the console script runs): a
    segfault or abort is a signal here, not the end of the fuzzer. An internal error is run once
    more with FSMLANG_DEBUG=1, for the place it was raised."""
    workdir = Path(workdir)
    for rel, data in case.files.items():
        p = workdir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    env = {k: v for k, v in os.environ.items() if k != "FSMLANG_DEBUG"}
    env["PYTHONFAULTHANDLER"] = "1"
    log, code = [], 0
    for step in case.steps:
        if step.only_if_clean and code != 0:
            continue
        start = time.monotonic()
        code, text, hung = _child(step.argv, workdir, env, timeout, memory)
        log.append(f"$ fsmlang {shlex.join(step.argv)}\n{text}[exit {code}, "
                   f"{time.monotonic() - start:.2f} s]\n")
        if hung:
            return Outcome(code, "".join(log), step, f"hang in {step.argv[0]} [{case.kind}]",
                           f"hang: no result after {timeout:g} s")
        if code < 0:
            name = signal.Signals(-code).name
            where = re.findall(r'File "([^"]+)", line (\d+) in (\w+)', text)  # faulthandler's
            loc = next((f"{Path(f).name}:{n} in {fn}" for f, n, fn in where
                        if "/fsmlang/" in f or "/runtime/" in f), where[0][2] if where else "?")
            return Outcome(SIGNAL_CODE_BASE - code, "".join(log), step,
                           f"signal {name} at {loc} [{case.kind}]", f"killed by {name}")
        sig, message = _contract(code, text, step.argv)
        if sig is not None:
            m = re.search(r"internal error: ([\w.]+).*", text)
            if m:
                sig, message = f"exit {code}: {m.group(1)} in {step.argv[0]}", m.group(0)
                _, debug, _ = _child(step.argv, workdir, {**env, "FSMLANG_DEBUG": "1"}, timeout, memory)
                site = _traceback_site(debug)
                if site:
                    sig = site
                    log.append(f"(again with FSMLANG_DEBUG=1)\n{debug}")
            return Outcome(code, "".join(log), step, f"{sig} [{case.kind}]", message)
    return Outcome(code, "".join(log))


# =========================================================================== reduction


def ddmin(items: list, fails: Callable[[list], bool], budget: list[int]) -> list:
    """The classic delta-debugging minimiser: a 1-minimal sublist that still fails (within
    ``budget[0]`` tests)."""
    n = 2
    while len(items) >= 2 and budget[0] > 0:
        chunk = math.ceil(len(items) / n)
        parts = [items[i:i + chunk] for i in range(0, len(items), chunk)]
        reduced = False
        for i in range(len(parts)):
            if budget[0] <= 0:
                break
            rest = [x for j, p in enumerate(parts) if j != i for x in p]
            budget[0] -= 1
            if rest and fails(rest):
                items, n, reduced = rest, max(n - 1, 2), True
                break
        if not reduced:
            if n >= len(items):
                break
            n = min(len(items), n * 2)
    return items


def reduce_case(fz: Fuzzer, case: Case, signature: str, budget: int = 300,
                seconds: float = 300.0) -> Case:
    """A smaller case with the same failure signature: fewer operators, then fewer lines and
    tokens of the mutated file (text files only); at most ``budget`` runs and about ``seconds``."""
    left = [budget]
    deadline = time.monotonic() + seconds

    def same(c: Case) -> bool:
        if time.monotonic() > deadline:
            left[0] = 0
            return False
        return fz.execute(c).signature == signature

    # 1. the fewest operators (the command's seed stays)
    muts = [o for o in case.ops if not o.startswith("cmd@")]
    cmd = [o for o in case.ops if o.startswith("cmd@")]
    for k in range(1, len(muts)):
        done = False
        for i in range(len(muts) - k + 1):
            trial = fz.build(case.kind, case.index, case.source, tuple(muts[i:i + k] + cmd))
            left[0] -= 1
            if same(trial):
                case, done = trial, True
                break
        if done:
            break
    if case.kind == "trace" or signature.startswith("hang"):  # a hang costs a timeout a test
        return case
    # 2. lines, then tokens, of the mutated file
    text = decode(case.files[case.target])
    lines = text.splitlines(keepends=True)
    lines = ddmin(lines, lambda ls: same(case.with_target(encode("".join(ls)))), left)
    case = case.with_target(encode("".join(lines)))
    toks = [t for _, t in tokens("".join(lines))]
    toks = ddmin(toks, lambda ts: same(case.with_target(encode("".join(ts)))), left)
    case = case.with_target(encode("".join(toks)))
    # 3. long tokens (a 5000-digit number, a repeated character) cut in half while they fail
    for _ in range(40):
        if left[0] <= 0:
            break
        toks = [t for _, t in tokens(decode(case.files[case.target]))]
        longest = max(range(len(toks)), key=lambda i: len(toks[i]), default=None)
        if longest is None or len(toks[longest]) < 16:
            break
        t = toks[longest]
        trial = case.with_target(encode("".join(toks[:longest] + [t[: len(t) // 2]] + toks[longest + 1:])))
        left[0] -= 1
        if not same(trial):
            break
        case = trial
    return case


# =========================================================================== reporting


def _show_bytes(data: bytes, limit: int = 1500) -> str:
    text = decode(data)
    lines = text.splitlines(keepends=True)
    out = []
    k = 0
    while k < len(lines):  # runs of a repeated line are folded
        j = k
        while j + 1 < len(lines) and lines[j + 1] == lines[k]:
            j += 1
        line = lines[k].rstrip("\n")
        shown = line if line.isprintable() or line == "" else repr(line)[1:-1]
        if len(shown) > 200:
            shown = shown[:120] + f"... ({len(line)} characters)"
        out.append(shown + (f"    [this line {j - k + 1} times]" if j > k else ""))
        k = j + 1
    s = "\n".join(out)
    return s if len(s) <= limit else s[:limit] + f"\n... ({len(data)} bytes in all)"


def _npy_header(z: zipfile.ZipFile, name: str) -> tuple[tuple, str] | str:
    """(shape, dtype) from a ``.npy`` entry's header, without reading its data; or why not."""
    try:
        with z.open(name) as f:
            version = np.lib.format.read_magic(f)
            read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                    else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read(f)
        return tuple(shape), dtype.str
    except Exception as err:  # a damaged entry: say so
        return f"unreadable ({type(err).__name__}: {str(err)[:80]})"


def trace_changes(data: bytes, base: tuple[dict[str, np.ndarray], dict]) -> str:
    """What a trace mutant changed in the base trace, in words."""
    arrays, meta = base
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
        names = z.namelist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        return f"not a readable zip ({type(err).__name__}: {err}); first bytes {data[:24]!r}"
    out = []
    keys = {n[:-4] for n in names if n.endswith(".npy")}
    for k in sorted((set(arrays) | {"meta"}) - keys):
        out.append(f"`{k}` missing")
    for k in sorted(keys - set(arrays) - {"meta"}):
        out.append(f"extra array `{k}`")
    for k in sorted(keys & set(arrays)):
        head = _npy_header(z, f"{k}.npy")
        if isinstance(head, str):
            out.append(f"`{k}` {head}")
            continue
        shape, dtype = head
        a = arrays[k]
        if shape != a.shape or dtype != a.dtype.str:
            out.append(f"`{k}` declared {dtype} {shape} (base {a.dtype.str} {a.shape})")
            continue
        try:
            with z.open(f"{k}.npy") as f:
                b = np.lib.format.read_array(f, allow_pickle=False)
            if not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                diff = np.flatnonzero(a.reshape(-1) != b.reshape(-1))
                vals = sorted({repr(v) for v in b.reshape(-1)[diff[:50]].tolist()})[:4]
                out.append(f"`{k}`: {len(diff)} of {a.size} values changed, to {', '.join(vals)}")
        except Exception as err:  # a damaged entry
            out.append(f"`{k}` data unreadable ({type(err).__name__}: {str(err)[:80]})")
    if "meta" in keys:
        try:
            with z.open("meta.npy") as f:
                text = str(np.lib.format.read_array(f, allow_pickle=False))
            try:
                new = json.loads(text)
            except ValueError:
                out.append(f"meta is not JSON: {text[:60]!r}")
            else:
                if not isinstance(new, dict):
                    out.append(f"meta is JSON {type(new).__name__}: {text[:60]!r}")
                else:
                    for k in sorted(set(meta) | set(new)):
                        if k not in new:
                            out.append(f"meta.{k} missing")
                        elif meta.get(k) != new[k]:
                            out.append(f"meta.{k} = {json.dumps(new[k])[:100]}")
        except Exception as err:  # a damaged entry
            out.append(f"meta unreadable ({type(err).__name__}: {str(err)[:80]})")
    return "; ".join(out) or "no change to the arrays or meta (the zip's bytes differ)"


def describe(case: Case, outcome: Outcome, base: tuple | None = None) -> str:
    """A reproducer: the input, the command and what it did."""
    step = outcome.step or case.steps[-1]
    prior = [s for s in case.steps if s is not step and case.steps.index(s) < case.steps.index(step)]
    lines = [f"### {outcome.signature}", "", f"- recipe: `{case.recipe}`",
             f"- observed: exit {outcome.code}: {outcome.message}"]
    cmd = " && ".join(f"fsmlang {shlex.join(s.argv)}" for s in [*prior, step])
    lines.append(f"- command (in a folder holding the input): `{cmd}`")
    if case.kind == "trace":
        lines.append(f"- input: the base trace (`fsmlang simulate behaviors/subgoal.fsm "
                     f"{' '.join(SIM_ARGS)} --trace trace.npz`) mutated by "
                     f"{', '.join(o for o in case.ops if not o.startswith('cmd@'))} "
                     f"({len(case.files['trace.npz'])} bytes)")
        if base is not None:
            lines.append(f"- what changed: {trace_changes(case.files['trace.npz'], base)}")
    else:
        lines += ["", f"`{case.target}` ({case.size()} bytes):", "", "```",
                  _show_bytes(case.files[case.target]), "```"]
    tail = [ln for ln in outcome.output.splitlines() if ln.strip()]
    excerpt = tail[-8:] if len(tail) > 8 else tail
    lines += ["", "output (last lines):", "", "```", *[ln[:300] for ln in excerpt], "```", ""]
    return "\n".join(lines)


def render_report(found: dict[str, tuple[Case, Outcome]], base: tuple | None = None) -> str:
    """Markdown: every distinct failure, smallest reproducer first (``base``: the base trace,
    to say what each trace mutant changed)."""
    items = sorted(found.values(), key=lambda co: (co[0].size(), co[1].signature))
    head = f"{len(items)} distinct failure(s), smallest reproducer first\n\n"
    return head + "\n".join(describe(c, o, base) for c, o in items)


def failure_message(found: dict[str, tuple[Case, Outcome]]) -> str:
    """For an assertion: one line per distinct failure, with its recipe."""
    items = sorted(found.values(), key=lambda co: (co[0].size(), co[1].signature))
    return f"{len(items)} distinct contract failure(s):\n" + "\n".join(
        f"  {o.signature}\n    {o.message}\n    {c.recipe}\n    "
        f"{' ; '.join('fsmlang ' + shlex.join(s.argv) for s in c.steps)}" for c, o in items)


# =========================================================================== command line


def _parse_recipe(text: str) -> tuple[str, int, str, tuple[str, ...]]:
    kind, index, rest = text.split(":", 2)
    source, ops = rest.rsplit(":", 1)
    return kind, int(index), source, tuple(o for o in ops.split(",") if o)


def cli(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python tests/fuzz.py", description=__doc__.split("\n\n")[0])
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--subprocess", type=int, metavar="N", help="N cases per kind, each command in a child process")
    mode.add_argument("--inprocess", type=int, metavar="N", help="N cases per kind, in this process")
    mode.add_argument("--case", metavar="RECIPE", help="rerun one case (its recipe) and show its output")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start", type=int, default=0, help="first case index")
    p.add_argument("--kinds", default=",".join(KINDS))
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds per case (step)")
    p.add_argument("--workdir", help="where cases are written (default: a new temporary folder)")
    p.add_argument("--reduce", action="store_true", help="shrink each distinct failure before printing")
    p.add_argument("--report", metavar="FILE", help="also write the report (Markdown) to FILE")
    p.add_argument("--keep", action="store_true", help="keep the work folder")
    args = p.parse_args(argv)

    work = Path(args.workdir) if args.workdir else Path(tempfile.mkdtemp(prefix="fsmlang-fuzz-"))
    fz = Fuzzer(work, seed=args.seed, timeout=args.timeout)
    try:
        if args.case:
            kind, index, source, ops = _parse_recipe(args.case)
            case = fz.build(kind, index, source, ops)
            out = fz.execute(case)
            print(out.output)
            base = fz.base_trace() if kind == "trace" else None
            print(describe(case, out, base) if out.failed else "kept the contract")
            return 1 if out.failed else 0
        found: dict[str, tuple[Case, Outcome]] = {}
        kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
        n = args.subprocess if args.subprocess is not None else args.inprocess
        for kind in kinds:
            start = time.monotonic()
            count = 0
            for case in fz.cases(kind, n, args.start):
                if args.subprocess is not None:
                    out = execute_subprocess(case, fz.case_dir(case), timeout=args.timeout)
                else:
                    out = fz.execute(case)
                count += 1
                if out.failed:
                    old = found.get(out.signature)
                    if old is None or case.size() < old[0].size():
                        if old is None:
                            print(f"[{kind} {case.index}] {out.signature}: {out.message}", file=sys.stderr)
                        found[out.signature] = (case, out)
            print(f"{kind}: {count} cases in {time.monotonic() - start:.1f} s", file=sys.stderr)
        if args.reduce:
            reduced = {}
            for sig, (case, out) in found.items():
                small = reduce_case(fz, case, sig)
                res = fz.execute(small)
                reduced[sig] = (small, res) if res.signature == sig else (case, out)
                print(f"reduced {sig}: {case.size()} -> {reduced[sig][0].size()} bytes", file=sys.stderr)
            found = reduced
        base = fz.base_trace() if any(c.kind == "trace" for c, _ in found.values()) else None
        report = render_report(found, base)
        print(report)
        if args.report:
            Path(args.report).write_text(report, encoding="utf-8")
        return 1 if found else 0
    finally:
        if not args.keep and not args.workdir:
            import shutil

            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(cli())
