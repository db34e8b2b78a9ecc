"""Experiment specs: what a sweep runs, from a TOML file and command-line overrides.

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

    [metrics]                              # optional swarm metrics, evaluated every tick of
    energy = {}                            #   every trial (runtime.sim.swarm_metrics); each
    delivered = {kind = "food"}            #   trial's last values are columns of trials.csv
    largest_cluster = {within = "30cm"}    #   and of table.md; a name of your own takes
    resting = {metric = "in_state", state = "Resting"}   # the built-in as `metric`
"""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    ValidationError,
    field_validator,
)

from fsmlang.errors import FsmlangError
from fsmlang.files import read_bytes

REPO = Path(__file__).resolve().parents[2]


DEFAULT_BASELINE = "behaviors/subgoal.fsm"


DEFAULT_TREATMENT = "behaviors/subgoal_task_allocation.fsm"


DEFAULT_ARENAS = ["open1", "open2", "open3", "obstacle1", "obstacle2", "obstacle3",
                  "complex1", "complex2"]
"""The paper's environments 1..8, in Table III's order."""


MAX_TRIALS = 100_000
"""Trials per cell, and in a whole plan (a sweep that size would run for weeks)."""
MAX_ROBOTS = 1_000_000
MAX_TICKS = 1_000_000_000
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"
"""A spec's name is a folder name under out/: letters, digits, ``_ . -``, no path."""


class ExperimentError(FsmlangError):
    """A bad spec, option or environment: ``error: <message>``, exit 2."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Tick = Annotated[StrictInt, Field(ge=0, le=MAX_TICKS)]


class FailureSpec(_Model):
    fraction: float = Field(ge=0.0, le=1.0, allow_inf_nan=False)
    from_tick: Tick = Field(0, alias="from")
    until_tick: Tick | None = Field(None, alias="until")


class CompareSpec(_Model):
    baseline: str
    treatment: str


ParamValue = bool | int | float | str


class Spec(_Model):
    name: Annotated[str, Field(pattern=NAME_PATTERN, max_length=100)] | None = None
    description: str | None = None
    behaviors: list[str] = Field(default_factory=lambda: [DEFAULT_BASELINE, DEFAULT_TREATMENT],
                                 min_length=1)
    arenas: list[str] = Field(default_factory=lambda: list(DEFAULT_ARENAS), min_length=1)
    robots: list[Annotated[StrictInt, Field(ge=1, le=MAX_ROBOTS)]] = Field(
        default_factory=lambda: [100], min_length=1)
    trials: Annotated[StrictInt, Field(ge=1, le=MAX_TRIALS)] = 5
    seed: Annotated[StrictInt, Field(ge=0, le=2**63 - 1)] = 1
    max_ticks: Annotated[StrictInt, Field(ge=1, le=MAX_TICKS)] = 30000
    hold_ticks: Annotated[StrictInt, Field(ge=1, le=MAX_TICKS)] = 50
    pair_seeds: bool = True
    failures: float | FailureSpec | None = None
    params: dict[str, dict[str, ParamValue]] = Field(default_factory=dict)
    world: dict[str, Any] = Field(default_factory=dict)
    compare: CompareSpec | None = None
    metrics: dict[str, dict[str, Any]] = Field(default_factory=dict)
    out: str | None = None

    @field_validator("failures")
    @classmethod
    def _fraction(cls, v):
        if isinstance(v, float | int) and not isinstance(v, bool):
            if not 0.0 <= v <= 1.0:
                raise ValueError("a fraction of the swarm, between 0 and 1")
            return FailureSpec(fraction=float(v))
        if v is not None and v.until_tick is not None and v.until_tick <= v.from_tick:
            raise ValueError(f"`until` ({v.until_tick}) must come after `from` ({v.from_tick})")
        return v

    @field_validator("behaviors", "arenas", "robots")
    @classmethod
    def _unique(cls, v):
        seen = [x for i, x in enumerate(v) if x in v[:i]]
        if seen:
            raise ValueError(f"listed twice: {seen[0]}")
        return v

    @field_validator("metrics")
    @classmethod
    def _metrics(cls, v):
        from runtime.sim.swarm_metrics import MetricError, as_specs

        try:
            as_specs(v)
        except MetricError as err:
            raise ValueError(str(err).removeprefix("metrics.")) from None
        return v

    @field_validator("world")
    @classmethod
    def _world(cls, v):
        from runtime.sim.config import WorldConfig, WorldConfigError

        known = {f.name: f for f in fields(WorldConfig)}
        for key in v:
            if key not in known:
                raise ValueError(f"WorldConfig has no field `{key}` (known: {', '.join(known)})")
        try:
            WorldConfig(**v)
        except WorldConfigError as err:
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


def split_list(values) -> list[str]:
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
            raw = read_bytes(spec_path, 1_000_000)
        except FileNotFoundError:
            raise ExperimentError(f"{path}: no such spec file") from None
        except (OSError, ValueError) as err:
            raise ExperimentError(f"{str(path)[:200]}: cannot read: {getattr(err, 'strerror', None) or err}") from None
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as err:
            raise ExperimentError(f"{path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
        except (tomllib.TOMLDecodeError, ValueError) as err:  # ValueError: an integer of 4,300+ digits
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
