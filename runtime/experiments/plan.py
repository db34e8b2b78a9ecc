"""The plan of a sweep: every behaviour, arena and parameter resolved, the trials listed in run
order, each with its seed and the key it is stored under.

**Seeds.** A trial's seed is the first 4 bytes (big-endian, so 0 .. 2**32-1) of
``blake2b("fsmlang-trial/1|<base seed>|<behaviour>|<arena>|<robots>|<trial>")``, where
``<behaviour>`` is the literal ``*`` when ``pair_seeds`` is true (the default): then both
controllers start from the same placements and draws in the same (arena, robots, trial) cell,
so they are compared on the same swarms (common random numbers). No Python ``hash()``; the
seed is the same in every process and on every machine, so ``fsmlang simulate --seed S``
replays any trial.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from runtime.experiments.spec import (
    DEFAULT_BASELINE,
    DEFAULT_TREATMENT,
    MAX_TRIALS,
    REPO,
    ExperimentError,
    Spec,
)

SEED_SCHEME = "fsmlang-trial/1"

CSV_COLUMNS = ["behavior", "behavior_name", "arena", "arena_name", "robots", "trial", "seed",
               "max_ticks", "ticks", "formed", "formation_tick", "path_length_m", "path_intact", "astar_m",
               "geodesic_m", "path_ratio", "active_robot_seconds", "engaged_robots", "wall_seconds",
               "params", "failures", "state_counts", "transition_counts", "first_fired", "behavior_sha256",
               "arena_sha256", "version", "key", "sweep_id", "finished"]
"""The fixed columns of ``trials.csv`` (runtime.experiments.store); declared metrics follow."""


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
    from fsmlang.builder import load
    from fsmlang.diagnostics import render_text
    from fsmlang.errors import ReadError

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
    metrics: tuple[str, ...] = ()  # the names of its `metric` declarations


@dataclass(frozen=True)
class ArenaInfo:
    id: str  # the name or path as written
    ref: str  # what run_trial loads: a shipped name, or an absolute path
    name: str
    file: str
    sha256: str
    astar_m: float | None  # None: the arena has no goal
    geodesic_m: float | None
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
    metrics: list[dict] = field(default_factory=list)  # declared metrics, as plain data

    @property
    def metric_names(self) -> list[str]:
        """The columns of the declared metrics: the spec's, then the behaviours' own."""
        names = [m["name"] for m in self.metrics]
        for b in self.behaviors:
            names += [n for n in b.metrics if n not in names]
        return names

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
    return next((c for c in cands if os.path.isfile(c)), None)  # False for a name too long or with NUL


def _param_overrides(spec: Spec, graph, bid: str, src: str) -> dict[str, Any]:
    from fsmlang.errors import UsageError
    from fsmlang.overrides import parse_sets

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
        except UsageError as err:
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

    path = resolve_arena_path(aid)  # os.path.isfile: a name the OS refuses (too long, NUL) is no file
    if not os.path.isfile(path) and spec_path is not None and not Path(aid).is_absolute():
        alt = spec_path.resolve().parent / aid
        path = alt if os.path.isfile(alt) else path
    if not os.path.isfile(path):
        raise ExperimentError(f"{src}: arenas: unknown arena `{aid}` (no such file; known arenas: "
                              f"{', '.join(arena_names())})")
    try:
        arena = load_arena(path)
    except ArenaError as err:
        raise ExperimentError(f"{src}: arenas: {err}") from None
    sha = _sha256_file(path)
    shipped = path.resolve().parent == ARENAS_DIR.resolve()
    ref = path.stem if shipped else str(path.resolve())
    if arena.goal is None:  # no goal, no reference paths
        return ArenaInfo(aid, ref, arena.name, str(path), sha, None, None, [], [])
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
    total = len(spec.behaviors) * len(spec.arenas) * len(spec.robots) * spec.trials
    if total > MAX_TRIALS:
        raise ExperimentError(f"{src}: {total:,} trials ({len(spec.behaviors)} behaviours x "
                              f"{len(spec.arenas)} arenas x {len(spec.robots)} swarm sizes x "
                              f"{spec.trials} trials); a sweep holds at most {MAX_TRIALS:,}")
    behaviors = []
    found_at: dict[Path, str] = {}
    for written in spec.behaviors:
        found = _find(written, spec_path)
        if found is None:
            raise ExperimentError(f"{src}: behaviors: {written}: no such file")
        if found.resolve() in found_at:
            raise ExperimentError(f"{src}: behaviors: {written} is {found_at[found.resolve()]} again")
        found_at[found.resolve()] = written
        graph, shas = behavior_sources(found)
        bid = _norm(written)
        declared = tuple(d.name for d in graph.metrics)
        for name in declared:
            if name in CSV_COLUMNS:
                raise ExperimentError(f"{src}: {bid}: its metric `{name}` has the name of a column of "
                                      "trials.csv; rename it in the behaviour")
        behaviors.append(BehaviorInfo(bid, str(found.resolve()), graph.name, shas,
                                      _sources_digest(shas), _param_overrides(spec, graph, bid, src), declared))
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
    from runtime.sim.swarm_metrics import as_specs

    metrics = [m.plain() for m in as_specs(spec.metrics)]
    for m in metrics:
        if m["name"] in CSV_COLUMNS:
            raise ExperimentError(f"{src}: metrics.{m['name']}: trials.csv has a column `{m['name']}` "
                                  f'already; name the metric otherwise (e.g. my_{m["name"]} = '
                                  f'{{metric = "{m["metric"]}"}})')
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
                    # the metrics join the key only when declared: keys of sweeps without
                    # them stay what they were, so their stores resume
                    key = trial_key(behavior=b.id, behavior_sha256=b.sha256, arena=a.id,
                                    arena_sha256=a.sha256, robots=n, trial=t, seed=seed,
                                    max_ticks=spec.max_ticks, hold_ticks=spec.hold_ticks,
                                    params=b.params, failures=failures, world=spec.world,
                                    **({"metrics": metrics} if metrics else {}))
                    trials.append(TrialSpec(key, order[(b.id, a.id, n, t)], b.id, a.id, n, t, seed))
    return Plan(spec, str(spec_path) if spec_path else None, output_dir(spec, spec_path, out), behaviors, arenas, trials,
                baseline, treatment, failures, dict(spec.world), metrics)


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
