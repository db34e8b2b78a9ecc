"""`fsmlang experiment`: sweeps of behaviours x arenas x swarm sizes x trials, and Table III.

A sweep is described by a TOML spec (``experiments/paper.toml`` reproduces the paper's
evaluation); command-line options override its keys. Spec reference::

    name = "paper"                         # optional, free text
    description = "..."                    # optional
    behaviors = ["behaviors/subgoal.fsm",  # .fsm files; relative paths are tried against the
                 "behaviors/subgoal_task_allocation.fsm"]   # current directory, the spec's, the repo
    arenas = ["open1", "obstacle1"]        # names in arenas/ or .toml files (default: all 8)
    robots = [60, 80, 100]                 # swarm sizes
    trials = 5                             # trials per (behaviour, arena, robots) cell
    seed = 1                               # base seed; each trial's seed derives from it
    max_ticks = 30000                      # time cap, ticks of 0.1 s
    hold_ticks = 50                        # a path must hold this long to count as formed
    pair_seeds = true                      # both behaviours see the same seeds (see below)
    failures = 0.1                         # optional: this fraction of robots fails, at uniform
    # failures = {fraction = 0.1, from = 0, until = 20000}   #  ticks in [from, until)
    out = "out/paper"                      # output folder (default out/<spec name>)

    [params."behaviors/subgoal.fsm"]       # optional parameter overrides, per behaviour (the
    subgoal_gap = "60cm"                   #   path as written in `behaviors`) or "*" for every
                                           #   behaviour that has the parameter; values as
                                           #   `fsmlang simulate --set` takes them
    [world]                                # optional runtime.sim.world.WorldConfig fields
    rab_drop = 0.05                        #   (substeps, rab_noise, rab_drop, light_model, ...)

    [compare]                              # which behaviour is Table III's "Subgoal" column and
    baseline = "behaviors/subgoal.fsm"     #   which is "Subgoal + Task allocation"; default:
    treatment = "behaviors/subgoal_task_allocation.fsm"   # the two shipped files when swept

**Seeds.** A trial's seed is the first 4 bytes (big-endian, so 0 .. 2**32-1) of
``blake2b("fsmlang-trial/1|<base seed>|<behaviour>|<arena>|<robots>|<trial>")``, where
``<behaviour>`` is the literal ``*`` when ``pair_seeds`` is true (the default): then both
controllers start from the same placements and draws in the same (arena, robots, trial) cell,
so they are compared on the same swarms (common random numbers). No Python ``hash()``; the
seed is the same in every process and on every machine, so ``fsmlang simulate --seed S``
replays any trial.

**Storage.** ``<out>/trials.sqlite`` holds one row per finished trial, written and committed
the moment the trial ends (WAL journal), keyed by a digest of everything that decides its
outcome (behaviour path and the sha256 of its sources including fragments, arena file sha256,
robots, trial index, seed, max_ticks, hold_ticks, params, failures, world). Each run of the
command adds a ``sweeps`` row with the resolved spec (JSON), the fsmlang version and every
behaviour source's sha256; trial rows point to it. ``--resume`` skips trials whose key is
already stored, so a killed sweep continues where it stopped; a spec or controller changed since
gives new keys, and the old rows stay in the database but leave the exports. Without
``--resume`` a database that already holds trials is an error (nothing is overwritten).

**Executors.** One ``concurrent.futures`` code path: ``--workers 1`` runs trials in-process
one after another; otherwise a local ``ProcessPoolExecutor(max_workers=K)`` (K defaults to
``os.cpu_count()``); ``--executor dask://HOST:PORT`` sends them to a Dask scheduler through
``distributed.Client(address).get_executor()`` (the ``dask`` extra). Workers run
:func:`run_trial`, a top-level function of plain data; Dask workers need the same checkout
(they read the behaviour and arena files; a worker whose behaviour sources differ is refused).

**Outputs.** ``<out>/trials.csv`` (one line per trial of this spec, in spec order),
``<out>/table.md`` (Table III per arena and swarm size, the paper comparison, the paper's
summary statements, and every behaviour's statistics; also printed), and with ``--figures``
``<out>/figures/*.png`` (see ``runtime.experiments.report``).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import signal
import sqlite3
import sys
import time
import tomllib
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeInt,
    PositiveInt,
    ValidationError,
    field_validator,
)

REPO = Path(__file__).resolve().parents[2]
DEFAULT_BASELINE = "behaviors/subgoal.fsm"
DEFAULT_TREATMENT = "behaviors/subgoal_task_allocation.fsm"
DEFAULT_ARENAS = ["open1", "open2", "open3", "obstacle1", "obstacle2", "obstacle3",
                  "complex1", "complex2"]
"""The paper's environments 1..8, in Table III's order."""
SEED_SCHEME = "fsmlang-trial/1"
DASK_CONNECT_TIMEOUT = 10.0
"""Seconds to wait for a Dask scheduler before giving up."""
DB_NAME, CSV_NAME, TABLE_NAME = "trials.sqlite", "trials.csv", "table.md"


class ExperimentError(Exception):
    """A bad spec, option or environment: ``error: <message>``, exit 2."""


class SweepAborted(Exception):
    """The executor itself failed (a worker process died, the scheduler went away): the sweep
    stops, finished trials stay stored; ``error: <message>``, exit 1."""


# --------------------------------------------------------------------------- the spec


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FailureSpec(_Model):
    fraction: float = Field(ge=0.0, le=1.0)
    from_tick: NonNegativeInt = Field(0, alias="from")
    until_tick: NonNegativeInt | None = Field(None, alias="until")


class CompareSpec(_Model):
    baseline: str
    treatment: str


ParamValue = bool | int | float | str


class Spec(_Model):
    name: str | None = None
    description: str | None = None
    behaviors: list[str] = Field(default_factory=lambda: [DEFAULT_BASELINE, DEFAULT_TREATMENT],
                                 min_length=1)
    arenas: list[str] = Field(default_factory=lambda: list(DEFAULT_ARENAS), min_length=1)
    robots: list[PositiveInt] = Field(default_factory=lambda: [100], min_length=1)
    trials: PositiveInt = 5
    seed: NonNegativeInt = 1
    max_ticks: PositiveInt = 30000
    hold_ticks: PositiveInt = 50
    pair_seeds: bool = True
    failures: float | FailureSpec | None = None
    params: dict[str, dict[str, ParamValue]] = Field(default_factory=dict)
    world: dict[str, Any] = Field(default_factory=dict)
    compare: CompareSpec | None = None
    out: str | None = None

    @field_validator("failures")
    @classmethod
    def _fraction(cls, v):
        if isinstance(v, float | int) and not isinstance(v, bool):
            if not 0.0 <= v <= 1.0:
                raise ValueError("a fraction of the swarm, between 0 and 1")
            return FailureSpec(fraction=float(v))
        return v

    @field_validator("behaviors", "arenas", "robots")
    @classmethod
    def _unique(cls, v):
        seen = [x for i, x in enumerate(v) if x in v[:i]]
        if seen:
            raise ValueError(f"listed twice: {seen[0]}")
        return v

    @field_validator("world")
    @classmethod
    def _world(cls, v):
        from runtime.sim.world import WorldConfig

        known = {f.name: f for f in fields(WorldConfig)}
        for key in v:
            if key not in known:
                raise ValueError(f"WorldConfig has no field `{key}` (known: {', '.join(known)})")
        try:
            WorldConfig(**v)
        except TypeError as err:
            raise ValueError(str(err)) from None
        return v


_UNION_TAGS = {"float": "a number", "int": "an integer", "bool": "true or false",
               "str": "a string (e.g. \"60cm\")", "FailureSpec": "a table {fraction, from, until}"}


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        text = str(part) if str(part).isidentifier() else f'"{part}"'
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + text
    return out or "(top level)"


def _validation_message(err: ValidationError, where: dict[str, str], default_where: str) -> str:
    """One ``file: field: message`` per problem; a union's per-member errors fold into one."""
    groups: dict[tuple, list[tuple[tuple, dict]]] = {}
    for e in err.errors():
        loc = tuple(e["loc"])
        cut = next((i for i, p in enumerate(loc) if isinstance(p, str) and p in _UNION_TAGS), None)
        prefix = loc if cut is None else loc[:cut]
        rest = () if cut is None else loc[cut + 1:]
        groups.setdefault(prefix, []).append((loc[cut] if cut is not None else None, rest, e))
    lines = []
    for prefix, errs in groups.items():
        src = where.get(str(prefix[0]) if prefix else "", default_where)
        tags = [t for t, _, _ in errs if t is not None]
        deeper = [(t, r, e) for t, r, e in errs if r]
        if len(set(tags)) > 1 and not deeper:
            kinds = " or ".join(dict.fromkeys(_UNION_TAGS[t] for t in tags))
            lines.append(f"{src}: {_dotted(prefix)}: expected {kinds}")
            continue
        for _, rest, e in deeper or errs:
            msg = e["msg"].removeprefix("Value error, ")
            if e["type"] == "extra_forbidden":
                model = {(): Spec, ("compare",): CompareSpec}.get(prefix[:-1] if not rest else prefix)
                if rest:
                    model = FailureSpec if prefix == ("failures",) else None
                known = ", ".join(f.alias or n for n, f in model.model_fields.items()) if model else ""
                msg = "unknown key" + (f" (known keys: {known})" if known else "")
            lines.append(f"{src}: {_dotted(prefix + rest)}: {msg}")
    return "; ".join(dict.fromkeys(lines))


def _split(values) -> list[str]:
    out = []
    for v in values if isinstance(values, list | tuple) else [values]:
        out.extend(x.strip() for x in str(v).split(",") if x.strip())
    return out


def load_spec(path: str | None, overrides: dict[str, Any] | None = None) -> tuple[Spec, Path | None]:
    """The validated spec: the TOML file (if any) with ``overrides`` (CLI options) on top."""
    data: dict[str, Any] = {}
    spec_path = None
    if path is not None:
        spec_path = Path(path)
        try:
            raw = spec_path.read_bytes()
        except FileNotFoundError:
            raise ExperimentError(f"{path}: no such spec file") from None
        except OSError as err:
            raise ExperimentError(f"{path}: cannot read: {err.strerror or err}") from None
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as err:
            raise ExperimentError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
        except tomllib.TOMLDecodeError as err:
            raise ExperimentError(f"{path}: TOML: {err}") from None
    where = {}
    for key, value in (overrides or {}).items():
        if value is not None:
            data[key] = value
            where[key] = f"--{key.replace('_', '-')}"
    try:
        spec = Spec.model_validate(data)
    except ValidationError as err:
        raise ExperimentError(_validation_message(err, where, path or "spec")) from None
    return spec, spec_path


# --------------------------------------------------------------------------- the plan


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _sources_digest(sources: dict[str, str]) -> str:
    """One digest of a behaviour's source files, independent of how their paths are spelled:
    the main file's sha256, then its fragments' sorted."""
    shas = list(sources.values())
    return hashlib.sha256(json.dumps([shas[0], sorted(shas[1:])]).encode()).hexdigest()


def behavior_sources(path: str | Path) -> tuple[Any, dict[str, str]]:
    """The compiled behaviour and the sha256 of each of its source files (fragments too), the
    main file first. Raises ExperimentError when it does not build."""
    from fsmlang.builder import ReadError, load
    from fsmlang.diagnostics import render_text

    try:
        compiled = load(str(path))
    except ReadError as err:
        raise ExperimentError(str(err)) from None
    if compiled.fragment:
        raise ExperimentError(f"{path} is a fragment; give the behaviour that includes it")
    if not compiled.ok:
        errors = [d for d in compiled.diagnostics if d.severity == "error"]
        raise ExperimentError(f"{path} has errors:\n{render_text(errors, compiled.sources)}")
    shas = {}
    for name, text in compiled.sources.items():
        p = Path(name)
        shas[name] = _sha256_file(p) if p.is_file() else hashlib.sha256(text.encode()).hexdigest()
    main = next((k for k in shas if Path(k).resolve() == Path(path).resolve()), None)
    if main is not None:
        shas = {main: shas[main], **{k: v for k, v in shas.items() if k != main}}
    return compiled.graph, shas


@dataclass(frozen=True)
class BehaviorInfo:
    id: str  # the path as written (normalised); the key in tables and the database
    path: str  # absolute
    name: str  # the behaviour's declared name
    sources: dict[str, str]  # source path -> sha256
    sha256: str  # digest of the sources (see _sources_digest)
    params: dict[str, Any]  # overrides, folded to SI


@dataclass(frozen=True)
class ArenaInfo:
    id: str  # the name or path as written
    ref: str  # what run_trial loads: a shipped name, or an absolute path
    name: str
    file: str
    sha256: str
    astar_m: float
    geodesic_m: float
    astar_points: list
    geodesic_points: list


@dataclass(frozen=True)
class TrialSpec:
    key: str
    order: int
    behavior: str
    arena: str
    robots: int
    trial: int
    seed: int


@dataclass
class Plan:
    spec: Spec
    spec_path: str | None
    out: Path
    behaviors: list[BehaviorInfo]
    arenas: list[ArenaInfo]
    trials: list[TrialSpec]
    baseline: str | None
    treatment: str | None
    failures: dict | None
    world: dict = field(default_factory=dict)

    def behavior(self, bid: str) -> BehaviorInfo:
        return next(b for b in self.behaviors if b.id == bid)

    def arena(self, aid: str) -> ArenaInfo:
        return next(a for a in self.arenas if a.id == aid)

    def resolved(self) -> dict:
        """The spec as run (JSON-able), with the chosen comparison and the output folder."""
        doc = self.spec.model_dump(mode="json", by_alias=True)
        doc.update(out=str(self.out), spec_file=self.spec_path,
                   compare={"baseline": self.baseline, "treatment": self.treatment}
                   if self.baseline else None)
        return doc


def trial_seed(base: int, behavior: str, arena: str, robots: int, trial: int) -> int:
    """The seed of one trial (see the module docstring): stable across processes and machines."""
    text = f"{SEED_SCHEME}|{base}|{behavior}|{arena}|{robots}|{trial}"
    return int.from_bytes(hashlib.blake2b(text.encode(), digest_size=4).digest(), "big")


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def trial_key(**parts) -> str:
    return hashlib.blake2b(_canonical(parts).encode(), digest_size=16).hexdigest()


def _norm(p: str) -> str:
    return Path(os.path.normpath(p)).as_posix()


def _find(p: str, spec_path: Path | None) -> Path | None:
    cands = [Path(p)]
    if not Path(p).is_absolute():
        if spec_path is not None:
            cands.append(spec_path.resolve().parent / p)
        cands.append(REPO / p)  # the shipped behaviours, from anywhere
    return next((c for c in cands if c.is_file()), None)


def _param_overrides(spec: Spec, graph, bid: str, src: str) -> dict[str, Any]:
    from runtime.cli.simulate import CommandError, parse_sets

    have = {p.name for p in graph.params}
    sets = []
    for key, table in spec.params.items():
        if key != "*" and _norm(key) != bid:
            continue
        for name, value in table.items():
            if key == "*" and name not in have:
                continue
            text = ("true" if value else "false") if isinstance(value, bool) else str(value)
            sets.append((key, name, f"{name}={text}"))
    out = {}
    for key, name, item in sets:
        try:
            out.update(parse_sets(graph, [item]))
        except CommandError as err:
            detail = str(err).split(": ", 1)[-1]
            raise ExperimentError(f'{src}: params."{key}".{name}: {detail}') from None
    return out


def _arena_info(aid: str, spec_path: Path | None, cache: dict, src: str) -> ArenaInfo:
    from runtime.sim.arena import (
        ARENAS_DIR,
        ArenaError,
        arena_names,
        load_arena,
        resolve_arena_path,
    )
    from runtime.sim.paths import astar_path, geodesic_path

    path = resolve_arena_path(aid)
    if not path.is_file() and spec_path is not None and not Path(aid).is_absolute():
        alt = spec_path.resolve().parent / aid
        path = alt if alt.is_file() else path
    if not path.is_file():
        raise ExperimentError(f"{src}: arenas: unknown arena `{aid}` (no such file; known arenas: "
                              f"{', '.join(arena_names())})")
    try:
        arena = load_arena(path)
    except ArenaError as err:
        raise ExperimentError(f"{src}: arenas: {err}") from None
    sha = _sha256_file(path)
    shipped = path.resolve().parent == ARENAS_DIR.resolve()
    ref = path.stem if shipped else str(path.resolve())
    if sha in cache:
        a = cache[sha]
        return ArenaInfo(aid, ref, arena.name, str(path), sha, a["astar_m"], a["geodesic_m"],
                         a["astar_points"], a["geodesic_points"])
    astar, geo = astar_path(arena), geodesic_path(arena)
    return ArenaInfo(aid, ref, arena.name, str(path), sha, round(astar.length, 6), round(geo.length, 6),
                     [[round(x, 4), round(y, 4)] for x, y in astar.points],
                     [[round(x, 4), round(y, 4)] for x, y in geo.points])


def output_dir(spec: Spec, spec_path: Path | None, out: str | None = None) -> Path:
    """``--out``, else the spec's ``out``, else ``out/<spec name or file stem>``."""
    return Path(out or spec.out or f"out/{spec.name or (spec_path.stem if spec_path else 'experiment')}")


def make_plan(spec: Spec, spec_path: Path | None, out: str | None = None,
              arena_cache: dict | None = None) -> Plan:
    """Resolve every behaviour, arena and parameter, and list the trials in run order."""
    src = str(spec_path) if spec_path else "spec"
    behaviors = []
    for written in spec.behaviors:
        found = _find(written, spec_path)
        if found is None:
            raise ExperimentError(f"{src}: behaviors: {written}: no such file")
        graph, shas = behavior_sources(found)
        bid = _norm(written)
        behaviors.append(BehaviorInfo(bid, str(found.resolve()), graph.name, shas,
                                      _sources_digest(shas), _param_overrides(spec, graph, bid, src)))
    ids = {b.id for b in behaviors}
    for key in spec.params:
        if key != "*" and _norm(key) not in ids:
            raise ExperimentError(f'{src}: params."{key}": not one of the behaviors '
                                  f"({', '.join(sorted(ids))}) nor \"*\"")
    if "*" in spec.params:
        for name in spec.params["*"]:
            if not any(name in b.params for b in behaviors):
                raise ExperimentError(f'{src}: params."*".{name}: no behaviour has this parameter')

    baseline = treatment = None
    if spec.compare is not None:
        baseline, treatment = _norm(spec.compare.baseline), _norm(spec.compare.treatment)
        for role, bid in (("baseline", baseline), ("treatment", treatment)):
            if bid not in ids:
                raise ExperimentError(f"{src}: compare.{role}: {bid} is not one of the behaviors "
                                      f"({', '.join(sorted(ids))})")
        if baseline == treatment:
            raise ExperimentError(f"{src}: compare: baseline and treatment are the same behaviour")
    else:
        by_path = {Path(b.path): b.id for b in behaviors}
        pair = [by_path.get((REPO / p).resolve()) for p in (DEFAULT_BASELINE, DEFAULT_TREATMENT)]
        if all(pair):
            baseline, treatment = pair

    cache = arena_cache or {}
    arenas = [_arena_info(a, spec_path, cache, src) for a in spec.arenas]
    for a in arenas:  # a swarm too large for an arena fails here, not in every one of its trials
        for n in sorted(set(spec.robots)):
            _check_room(a, n, src)
    failures = None
    if spec.failures is not None and spec.failures.fraction > 0:
        f = spec.failures
        failures = {"fraction": f.fraction, "from": f.from_tick,
                    "until": f.until_tick if f.until_tick is not None else spec.max_ticks}

    trials = []
    order = {}
    for bi, b in enumerate(behaviors):
        for ai, a in enumerate(arenas):
            for ri, n in enumerate(spec.robots):
                for t in range(spec.trials):
                    order[(b.id, a.id, n, t)] = ((bi * len(arenas) + ai) * len(spec.robots) + ri) * spec.trials + t
    # run order: one trial of every cell first, so a partial sweep already covers the table
    for t in range(spec.trials):
        for n in spec.robots:
            for a in arenas:
                for b in behaviors:
                    seed = trial_seed(spec.seed, "*" if spec.pair_seeds else b.id, a.id, n, t)
                    key = trial_key(behavior=b.id, behavior_sha256=b.sha256, arena=a.id,
                                    arena_sha256=a.sha256, robots=n, trial=t, seed=seed,
                                    max_ticks=spec.max_ticks, hold_ticks=spec.hold_ticks,
                                    params=b.params, failures=failures, world=spec.world)
                    trials.append(TrialSpec(key, order[(b.id, a.id, n, t)], b.id, a.id, n, t, seed))
    return Plan(spec, str(spec_path) if spec_path else None, output_dir(spec, spec_path, out), behaviors, arenas, trials,
                baseline, treatment, failures, dict(spec.world))


# --------------------------------------------------------------------------- one trial


@lru_cache(maxsize=16)
def _graph_cached(path: str, mtime_ns: int):
    return behavior_sources(path)


def _check_room(a: ArenaInfo, robots: int, src: str) -> None:
    """Raise ExperimentError when ``robots`` robots do not fit the arena's start area."""
    import numpy as np

    from runtime.sim.arena import ArenaError

    try:
        _arena_cached(a.ref).sample_start(robots, rng=np.random.default_rng(0))
    except ArenaError as err:
        raise ExperimentError(f"{src}: robots: {robots} robots do not fit arena `{a.id}`: "
                              f"{err}") from None


@lru_cache(maxsize=16)
def _arena_cached(ref: str):
    from runtime.sim.arena import load_arena

    return load_arena(ref)


def run_trial(behavior: str, arena: str, robots: int, seed: int, max_ticks: int,
              params: dict | None = None, failures: dict | None = None, world: dict | None = None,
              hold_ticks: int = 50) -> dict:
    """One trial, from plain data: a behaviour file, an arena (name or file), a swarm size, a
    seed, a time cap, parameter overrides (folded to SI, as ``parse_sets`` returns them), an
    optional failure model ``{"fraction", "from", "until"}`` and WorldConfig fields. Returns
    ``Result.summary()`` with ``sources_sha256`` (the behaviour's source digest, as the worker
    saw it) and ``version`` added. Top-level and picklable, for process pools and Dask."""
    import fsmlang
    from runtime.sim.simulate import failure_schedule, simulate
    from runtime.sim.world import WorldConfig

    graph, shas = _graph_cached(behavior, os.stat(behavior).st_mtime_ns)
    schedule = None
    if failures:
        schedule = failure_schedule(robots, failures["fraction"], failures["from"], failures["until"], seed)
    result = simulate(graph, _arena_cached(arena), robots, seed, max_ticks, params or None,
                      WorldConfig(**(world or {})), failures=schedule, hold_ticks=hold_ticks)
    summary = result.summary()
    summary["sources_sha256"] = _sources_digest(shas)
    summary["version"] = fsmlang.__version__
    return summary


# --------------------------------------------------------------------------- executors


class SerialExecutor(Executor):
    """Runs each call in-process when it is submitted (``--workers 1``): the same
    ``concurrent.futures`` path as the pools (the sweep submits one trial at a time to it), with
    no pickling and no processes."""

    def submit(self, fn, /, *args, **kwargs):
        fut: Future = Future()
        fut.set_running_or_notify_cancel()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as err:
            fut.set_exception(err)
        return fut


def _init_worker():
    """Pool workers: Ctrl-C goes to the parent only; one numba thread each unless
    NUMBA_NUM_THREADS says otherwise (K processes x K threads would oversubscribe the CPUs)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def _dask_address(executor: str) -> str:
    for prefix in ("dask://", "tcp://"):
        if executor.startswith(prefix):
            rest = executor[len(prefix):]
            if not rest or ":" not in rest:
                raise ExperimentError(f"--executor {executor}: write dask://HOST:PORT")
            return "tcp://" + rest
    raise ExperimentError(f"--executor {executor}: choose local or dask://HOST:PORT")


@contextmanager
def open_executor(executor: str | None, workers: int | None, timeout: float | None = None):
    """Yields ``(executor, description, window)``: serial, a process pool, or a Dask client's
    executor; ``window`` is how many trials to keep in flight."""
    executor = executor or "local"
    if workers is not None and workers < 1:
        raise ExperimentError("--workers must be at least 1")
    if executor == "local":
        if workers == 1:
            yield SerialExecutor(), "serial (in-process)", 1
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        k = workers or os.cpu_count() or 1
        # spawn, never fork: numba's OpenMP threading layer aborts a forked child
        ex = ProcessPoolExecutor(max_workers=k, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_init_worker)
        try:
            yield ex, f"process pool, {k} workers", 2 * k
        except BaseException:
            _kill_pool(ex)
            raise
        else:
            ex.shutdown(wait=True)
        return
    address = _dask_address(executor)
    try:
        from distributed import Client
    except ImportError:
        raise ExperimentError(f"--executor {executor} needs Dask: pip install 'fsmlang[dask]' "
                              "(dask and distributed)") from None
    try:
        client = Client(address, timeout=timeout or DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as err:
        raise ExperimentError(f"cannot reach the Dask scheduler at {address}: {err}") from None
    try:
        ex = client.get_executor()
        try:
            info = client.scheduler_info().get("workers", {})
            threads = sum(w.get("nthreads", 1) for w in info.values())
            yield ex, f"dask {address}, {len(info)} workers", max(4, 2 * threads)
        finally:
            ex.shutdown(wait=False)
    finally:
        client.close()


def _kill_pool(ex) -> None:
    ex.shutdown(wait=False, cancel_futures=True)
    for proc in list((getattr(ex, "_processes", None) or {}).values()):  # stop trials in flight now
        if proc.is_alive():
            proc.terminate()


# --------------------------------------------------------------------------- storage

SCHEMA = """
CREATE TABLE IF NOT EXISTS sweeps (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started TEXT NOT NULL,
    version TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    behaviors_json TEXT NOT NULL,
    executor TEXT
);
CREATE TABLE IF NOT EXISTS arenas (
    sha256 TEXT PRIMARY KEY,
    arena TEXT NOT NULL,
    name TEXT NOT NULL,
    file TEXT NOT NULL,
    astar_m REAL NOT NULL,
    geodesic_m REAL NOT NULL,
    astar_points TEXT NOT NULL,
    geodesic_points TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS trials (
    key TEXT PRIMARY KEY,
    sweep_id INTEGER NOT NULL REFERENCES sweeps(id),
    behavior TEXT NOT NULL,
    behavior_name TEXT NOT NULL,
    behavior_sha256 TEXT NOT NULL,
    arena TEXT NOT NULL,
    arena_name TEXT NOT NULL,
    arena_sha256 TEXT NOT NULL,
    robots INTEGER NOT NULL,
    trial INTEGER NOT NULL,
    seed INTEGER NOT NULL,
    max_ticks INTEGER NOT NULL,
    params_json TEXT NOT NULL,
    failures_json TEXT,
    ticks INTEGER NOT NULL,
    formed INTEGER NOT NULL,
    formation_tick INTEGER,
    path_length_m REAL,
    path_intact INTEGER,
    path_json TEXT NOT NULL,
    active_robot_seconds REAL NOT NULL,
    engaged_robots INTEGER NOT NULL,
    state_counts_json TEXT NOT NULL,
    transition_counts_json TEXT NOT NULL,
    astar_m REAL NOT NULL,
    geodesic_m REAL NOT NULL,
    wall_seconds REAL NOT NULL,
    version TEXT NOT NULL,
    finished TEXT NOT NULL
);
"""

TRIAL_COLUMNS = ["key", "sweep_id", "behavior", "behavior_name", "behavior_sha256", "arena",
                 "arena_name", "arena_sha256", "robots", "trial", "seed", "max_ticks", "params_json",
                 "failures_json", "ticks", "formed", "formation_tick", "path_length_m", "path_intact",
                 "path_json",
                 "active_robot_seconds", "engaged_robots", "state_counts_json",
                 "transition_counts_json", "astar_m", "geodesic_m", "wall_seconds", "version",
                 "finished"]


def connect(path: Path) -> sqlite3.Connection:
    path.parent.mkdir(parents=True, exist_ok=True)
    conn = sqlite3.connect(str(path), timeout=30)
    conn.row_factory = sqlite3.Row
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("PRAGMA synchronous=NORMAL")
    conn.executescript(SCHEMA)
    have = {r[1] for r in conn.execute("PRAGMA table_info(trials)")}
    if "path_intact" not in have:  # a database from before the column: its trials say NULL
        conn.execute("ALTER TABLE trials ADD COLUMN path_intact INTEGER")
    conn.commit()
    return conn


def arena_cache(conn: sqlite3.Connection) -> dict:
    out = {}
    for r in conn.execute("SELECT * FROM arenas"):
        out[r["sha256"]] = {"astar_m": r["astar_m"], "geodesic_m": r["geodesic_m"],
                            "astar_points": json.loads(r["astar_points"]),
                            "geodesic_points": json.loads(r["geodesic_points"])}
    return out


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def store_trial(conn, sweep_id: int, plan: Plan, t: TrialSpec, summary: dict) -> None:
    b, a = plan.behavior(t.behavior), plan.arena(t.arena)
    row = {
        "key": t.key, "sweep_id": sweep_id, "behavior": b.id, "behavior_name": summary["behavior"],
        "behavior_sha256": b.sha256, "arena": a.id, "arena_name": summary["arena"],
        "arena_sha256": a.sha256, "robots": t.robots, "trial": t.trial, "seed": t.seed,
        "max_ticks": plan.spec.max_ticks, "params_json": _canonical(b.params),
        "failures_json": _canonical(plan.failures) if plan.failures else None,
        "ticks": summary["ticks"], "formed": int(bool(summary["formed"])),
        "formation_tick": summary["formation_tick"], "path_length_m": summary["path_length_m"],
        "path_intact": None if summary.get("path_intact") is None else int(bool(summary["path_intact"])),
        "path_json": json.dumps(summary["path"]),
        "active_robot_seconds": summary["active_robot_seconds"],
        "engaged_robots": summary["engaged_robots"],
        "state_counts_json": json.dumps(summary["state_counts"]),
        "transition_counts_json": json.dumps(summary["transition_counts"]),
        "astar_m": a.astar_m, "geodesic_m": a.geodesic_m,
        "wall_seconds": summary["wall_seconds"], "version": summary["version"], "finished": _now(),
    }
    conn.execute(f"INSERT OR IGNORE INTO trials ({', '.join(TRIAL_COLUMNS)}) VALUES "
                 f"({', '.join('?' * len(TRIAL_COLUMNS))})", [row[c] for c in TRIAL_COLUMNS])
    conn.commit()


def stored_keys(conn) -> set[str]:
    return {r[0] for r in conn.execute("SELECT key FROM trials")}


def load_rows(conn, plan: Plan) -> list[dict]:
    """This plan's stored trials, in spec order, as dicts (JSON columns decoded, plus
    ``path_ratio`` = path length / geodesic)."""
    order = {t.key: t.order for t in plan.trials}
    rows = []
    for r in conn.execute("SELECT * FROM trials"):
        if r["key"] not in order:
            continue
        d = dict(r)
        d["formed"] = bool(d["formed"])
        d["path_intact"] = None if d["path_intact"] is None else bool(d["path_intact"])
        for col in ("params_json", "failures_json", "path_json", "state_counts_json",
                    "transition_counts_json"):
            d[col[:-5]] = json.loads(d.pop(col)) if d[col] is not None else None
        d["path_ratio"] = (round(d["path_length_m"] / d["geodesic_m"], 6)
                           if d["path_length_m"] is not None and d["geodesic_m"] else None)
        d["_order"] = order[d["key"]]
        rows.append(d)
    rows.sort(key=lambda d: d["_order"])
    for d in rows:
        del d["_order"]
    return rows


CSV_COLUMNS = ["behavior", "behavior_name", "arena", "arena_name", "robots", "trial", "seed",
               "max_ticks", "ticks", "formed", "formation_tick", "path_length_m", "path_intact", "astar_m",
               "geodesic_m", "path_ratio", "active_robot_seconds", "engaged_robots", "wall_seconds",
               "params", "failures", "state_counts", "transition_counts", "behavior_sha256",
               "arena_sha256", "version", "key", "sweep_id", "finished"]


def export_csv(rows: list[dict], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            out = []
            for c in CSV_COLUMNS:
                v = r[c]
                if isinstance(v, dict | list):
                    v = _canonical(v)
                elif isinstance(v, bool):
                    v = int(v)
                out.append("" if v is None else v)
            w.writerow(out)


# --------------------------------------------------------------------------- the sweep


@dataclass
class SweepResult:
    plan: Plan
    rows: list[dict]
    ran: int
    skipped: int
    failed: list[tuple[TrialSpec, str]]
    table: str
    figures: list[Path] = field(default_factory=list)


def _record(conn, plan: Plan, executor: str) -> int:
    import fsmlang

    behaviors = {b.id: {"name": b.name, "sha256": b.sha256, "sources": b.sources, "params": b.params}
                 for b in plan.behaviors}
    cur = conn.execute("INSERT INTO sweeps (started, version, spec_json, behaviors_json, executor) "
                       "VALUES (?,?,?,?,?)", (_now(), fsmlang.__version__, json.dumps(plan.resolved()),
                                              json.dumps(behaviors), executor))
    for a in plan.arenas:
        conn.execute("INSERT OR IGNORE INTO arenas VALUES (?,?,?,?,?,?,?,?)",
                     (a.sha256, a.id, a.name, a.file, a.astar_m, a.geodesic_m,
                      json.dumps(a.astar_points), json.dumps(a.geodesic_points)))
    conn.commit()
    return int(cur.lastrowid)


def _args_for(plan: Plan, t: TrialSpec) -> tuple:
    b, a = plan.behavior(t.behavior), plan.arena(t.arena)
    return (b.path, a.ref, t.robots, t.seed, plan.spec.max_ticks, dict(b.params), plan.failures,
            dict(plan.world), plan.spec.hold_ticks)


def run_sweep(plan: Plan, *, workers: int | None = None, executor: str | None = None,
              resume: bool = False, limit: int | None = None, progress: bool = True,
              figures: bool = False, log=None, trial_fn=None) -> SweepResult:
    """Run the plan's trials not yet stored, storing each as it finishes; then export.
    ``trial_fn`` (default :func:`run_trial`, same signature) is for tests."""
    from runtime.experiments import report

    log = log or (lambda msg: print(msg, file=sys.stderr))
    if figures:
        report.require_matplotlib()
    plan.out.mkdir(parents=True, exist_ok=True)
    conn = connect(plan.out / DB_NAME)
    try:
        done = stored_keys(conn)
        if done and not resume:
            raise ExperimentError(f"{plan.out / DB_NAME} already holds {len(done)} trials; "
                                  "pass --resume to continue that sweep, or choose another --out")
        pending = [t for t in plan.trials if t.key not in done]
        skipped = len(plan.trials) - len(pending)
        if limit is not None:
            pending = pending[:max(0, limit)]
        failed: list[tuple[TrialSpec, str]] = []
        ran = 0
        if pending:
            ran, failed = _execute(conn, plan, pending, skipped, workers, executor,
                                   progress, log, trial_fn or run_trial)
        rows = load_rows(conn, plan)
    finally:
        conn.close()
    export_csv(rows, plan.out / CSV_NAME)
    table = report.render_tables(rows, plan)
    (plan.out / TABLE_NAME).write_text(table)
    pictures = report.write_figures(rows, plan, plan.out / "figures") if figures else []
    return SweepResult(plan, rows, ran, skipped, failed, table, pictures)


def _execute(conn, plan, pending, skipped, workers, executor, progress, log, trial_fn):
    from tqdm import tqdm

    failed: list[tuple[TrialSpec, str]] = []
    ran = formed = 0
    with open_executor(executor, workers) as (ex, desc, window):
        sweep_id = _record(conn, plan, desc)
        log(f"{len(pending)} trials to run ({skipped} already stored) on {desc}; "
            f"results in {plan.out / DB_NAME}")
        bar = tqdm(total=len(plan.trials), initial=skipped, unit="trial", file=sys.stderr,
                   dynamic_ncols=True, disable=not progress, smoothing=0.1, desc="trials")
        queue = list(reversed(pending))
        inflight: dict[Future, TrialSpec] = {}
        previous = _stop_handlers()
        try:
            while queue or inflight:
                # keep `window` trials in flight, in run order; an interrupt cancels only those
                while queue and len(inflight) < window:
                    t = queue.pop()
                    try:
                        inflight[ex.submit(trial_fn, *_args_for(plan, t))] = t
                    except BrokenExecutor as err:
                        raise SweepAborted(f"the worker pool broke ({err}); {ran} trials of this "
                                           "run are stored, rerun with --resume to continue") from None
                finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
                for fut in sorted(finished, key=lambda f: inflight[f].order):
                    t = inflight.pop(fut)
                    try:
                        summary = fut.result()
                        _check_worker(plan, summary, t)
                    except BrokenExecutor as err:
                        raise SweepAborted(f"a worker process died ({err}); out of memory? "
                                           f"{ran} trials of this run are stored, rerun with "
                                           "--resume to continue") from None
                    except Exception as err:  # reported, not stored: --resume retries it
                        if _STOP["requested"]:
                            raise KeyboardInterrupt from None
                        msg = f"{type(err).__name__}: {err}"
                        failed.append((t, msg))
                        bar.write(f"trial failed: {t.behavior} @ {t.arena}, {t.robots} robots, "
                                  f"trial {t.trial}, seed {t.seed}: {msg}", file=sys.stderr)
                    else:
                        store_trial(conn, sweep_id, plan, t, summary)
                        ran += 1
                        formed += bool(summary["formed"])
                    bar.update(1)
                    bar.set_postfix(formed=f"{formed}/{ran}", refresh=False)
        finally:
            for fut in inflight:
                fut.cancel()
            bar.close()
            _restore(previous)
    return ran, failed


def _check_worker(plan: Plan, summary: dict, t: TrialSpec) -> None:
    b = plan.behavior(t.behavior)
    if summary.get("sources_sha256") != b.sha256:
        raise ExperimentError(f"the worker's copy of {b.id} differs from this one (sources sha256 "
                              f"{str(summary.get('sources_sha256'))[:12]} vs {b.sha256[:12]}); "
                              "workers need the same checkout")


_STOP = {"requested": False}


def _raise_interrupt(signum, frame):
    _STOP["requested"] = True
    raise KeyboardInterrupt


def _stop_handlers() -> dict | None:
    """SIGINT and SIGTERM stop the sweep (stored trials stay; --resume continues). The flag
    matters when the signal lands inside compiled (numba) code, which turns the
    KeyboardInterrupt into a SystemError: that trial's error is then taken as the interrupt."""
    _STOP["requested"] = False
    try:
        return {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        return None


def _restore(previous: dict | None) -> None:
    for sig, handler in (previous or {}).items():
        signal.signal(sig, handler)


# --------------------------------------------------------------------------- the command


def _robots_list(text: str) -> list[int]:
    out = []
    for part in _split(text):
        try:
            out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"`{part}` is not a whole number (write e.g. 60,80,100)") from None
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``fsmlang experiment`` (``experiment_main`` reads them)."""
    parser.add_argument("spec", nargs="?", metavar="SPEC.toml",
                        help="sweep spec (e.g. experiments/paper.toml); options below override it")
    parser.add_argument("--behaviors", action="append", metavar="A.fsm,B.fsm",
                        help="comma-separated behaviour files (default: the two shipped controllers)")
    parser.add_argument("--arenas", action="append", metavar="NAME,...",
                        help="comma-separated arena names or .toml files (default: all 8)")
    parser.add_argument("--robots", type=_robots_list, action="append", metavar="N,...",
                        help="comma-separated swarm sizes, e.g. 60,80,100 (default 100)")
    parser.add_argument("--trials", type=int, metavar="N", help="trials per cell (default 5)")
    parser.add_argument("--seed", type=int, metavar="S", help="base seed (default 1)")
    parser.add_argument("--max-ticks", type=int, metavar="T", help="time cap in ticks of 0.1 s (default 30000)")
    parser.add_argument("--workers", type=int, metavar="K",
                        help="local worker processes (default: all CPUs; 1 = serial, in-process)")
    parser.add_argument("--executor", default="local", metavar="local|dask://HOST:PORT",
                        help="where trials run (default local)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default: the spec's `out`, "
                        "else out/<spec name>)")
    parser.add_argument("--resume", action="store_true", help="skip trials already stored in DIR")
    parser.add_argument("--figures", action="store_true",
                        help="also draw DIR/figures/*.png (needs matplotlib: the `plots` extra)")
    parser.add_argument("--limit", type=int, metavar="N", help="run at most N new trials, then export")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _overrides(args) -> dict[str, Any]:
    get = lambda name: getattr(args, name, None)  # noqa: E731
    robots = get("robots")
    if robots and isinstance(robots[0], list):
        robots = [n for part in robots for n in part]
    elif isinstance(robots, str):
        robots = _robots_list(robots)
    return {
        "behaviors": _split(get("behaviors")) if get("behaviors") else None,
        "arenas": _split(get("arenas")) if get("arenas") else None,
        "robots": robots or None,
        "trials": get("trials"),
        "seed": get("seed"),
        "max_ticks": get("max_ticks"),
    }


def experiment_main(args) -> int:
    """``fsmlang experiment``: 0 all trials done, 1 some trials failed, 2 bad input, 130 stopped."""
    try:
        spec, spec_path = load_spec(getattr(args, "spec", None), _overrides(args))
        out = getattr(args, "out", None)
        db = output_dir(spec, spec_path, out) / DB_NAME
        cache = {}
        if db.is_file():  # reuse the A*/geodesic paths computed by an earlier run
            conn = connect(db)
            cache = arena_cache(conn)
            conn.close()
        plan = make_plan(spec, spec_path, out, arena_cache=cache)
        result = run_sweep(plan, workers=getattr(args, "workers", None),
                           executor=getattr(args, "executor", None),
                           resume=bool(getattr(args, "resume", False)),
                           limit=getattr(args, "limit", None),
                           progress=not getattr(args, "quiet", False),
                           figures=bool(getattr(args, "figures", False)))
    except ExperimentError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SweepAborted as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted: finished trials are stored; rerun with --resume to continue",
              file=sys.stderr)
        return 130
    print(result.table)
    stored = len(result.rows)
    print(f"{result.ran} trials run, {result.skipped} already stored, {stored}/{len(plan.trials)} "
          f"in {plan.out / CSV_NAME}; table in {plan.out / TABLE_NAME}", file=sys.stderr)
    for p in result.figures:
        print(f"wrote {p}", file=sys.stderr)
    if result.failed:
        print(f"error: {len(result.failed)} trials failed (not stored; --resume retries them)",
              file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m runtime.experiments.sweep ...``: the same command before the CLI wires it."""
    parser = argparse.ArgumentParser(prog="fsmlang experiment",
                                     description="sweeps of behaviours x arenas x robots x trials")
    add_arguments(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return 0 if exit_.code == 0 else 2
    return experiment_main(args)


__all__ = ["ExperimentError", "Spec", "Plan", "add_arguments", "experiment_main", "load_spec",
           "make_plan", "run_sweep", "run_trial", "trial_seed", "open_executor"]

if __name__ == "__main__":
    sys.exit(main())
