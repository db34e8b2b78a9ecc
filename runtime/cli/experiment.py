"""`fsmlang experiment`: sweeps of behaviours x arenas x swarm sizes x trials, and Table III
(the pipeline behind it is ``runtime.experiments``: spec -> plan -> executors -> store -> report)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from fsmlang.options import SEED, output_folder, whole

MAX_TRIALS = 100_000


def _split(values) -> list[str]:
    from runtime.experiments.spec import split_list

    return split_list(values)


def _robots_list(text: str) -> list[int]:
    out = []
    for part in _split(text):
        try:
            out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"`{part}` is not a whole number (write e.g. 60,80,100)") from None
    return out


def experiment_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``fsmlang experiment``."""
    parser.add_argument("spec", nargs="?", metavar="SPEC.toml",
                        help="sweep spec (e.g. experiments/paper.toml); options below override it")
    parser.add_argument("--behaviors", action="append", metavar="A.fsm,B.fsm",
                        help="comma-separated behaviour files (default: the two shipped controllers)")
    parser.add_argument("--arenas", action="append", metavar="NAME,...",
                        help="comma-separated arena names or .toml files (default: all 8)")
    parser.add_argument("--robots", type=_robots_list, action="append", metavar="N,...",
                        help="comma-separated swarm sizes, e.g. 60,80,100 (default 100)")
    parser.add_argument("--trials", type=whole(1, MAX_TRIALS), metavar="N", help="trials per cell (default 5)")
    parser.add_argument("--seed", type=SEED, metavar="S", help="base seed (default 1)")
    parser.add_argument("--max-ticks", type=whole(1, 1_000_000_000), metavar="T", help="time cap in ticks of 0.1 s (default 30000)")
    parser.add_argument("--workers", type=whole(1, 1024), metavar="K",
                        help="local worker processes (default: all CPUs; 1 = serial, in-process)")
    parser.add_argument("--executor", default="local", metavar="local|dask://HOST:PORT",
                        help="where trials run (default local)")
    parser.add_argument("--out", metavar="DIR", type=output_folder, help="output folder (default: the spec's `out`, "
                        "else out/<spec name>)")
    parser.add_argument("--resume", action="store_true", help="skip trials already stored in DIR")
    parser.add_argument("--figures", action="store_true",
                        help="also draw DIR/figures/*.png (needs matplotlib: the `plots` extra)")
    parser.add_argument("--limit", type=whole(0), metavar="N", help="run at most N new trials, then export")
    parser.add_argument("--metric", action="append", metavar="[LABEL=]NAME[:ARG]",
                        help="a swarm metric for every trial, a column of trials.csv (repeatable; "
                             "replaces the spec's [metrics]): e.g. energy, delivered:food, "
                             "largest_cluster:30cm")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _overrides(args) -> dict[str, Any]:
    get = lambda name: getattr(args, name, None)  # noqa: E731
    robots = get("robots")
    if robots and isinstance(robots[0], list):
        robots = [n for part in robots for n in part]
    elif isinstance(robots, str):
        robots = _robots_list(robots)
    metrics = None
    if get("metric"):
        from fsmlang.errors import UsageError
        from runtime.sim.swarm_metrics import MetricError, parse_option

        metrics = {}
        for text in get("metric"):
            try:
                m = parse_option(text)
            except MetricError as err:
                raise UsageError(str(err)) from None
            metrics[m.name] = {"metric": m.metric, **m.args}
    return {
        "metrics": metrics,
        "behaviors": _split(get("behaviors")) if get("behaviors") else None,
        "arenas": _split(get("arenas")) if get("arenas") else None,
        "robots": robots or None,
        "trials": get("trials"),
        "seed": get("seed"),
        "max_ticks": get("max_ticks"),
    }


def experiment(args) -> int:
    """``fsmlang experiment``: 0 all trials done, 1 some trials failed, 2 bad input, 130 stopped."""
    from runtime.experiments.plan import make_plan, output_dir
    from runtime.experiments.spec import ExperimentError, load_spec
    from runtime.experiments.store import CSV_NAME, DB_NAME, TABLE_NAME, arena_cache, connect
    from runtime.experiments.sweep import run_sweep

    spec, spec_path = load_spec(getattr(args, "spec", None), _overrides(args))
    out = getattr(args, "out", None)
    folder = output_dir(spec, spec_path, out)
    try:
        output_folder(str(folder))
    except argparse.ArgumentTypeError as err:
        raise ExperimentError(f"out: {err}") from None
    db = folder / DB_NAME
    cache = {}
    if os.path.isfile(db):  # reuse the A*/geodesic paths computed by an earlier run
        conn = connect(db)
        cache = arena_cache(conn)
        conn.close()
    plan = make_plan(spec, spec_path, out, arena_cache=cache)
    try:
        result = run_sweep(plan, workers=getattr(args, "workers", None),
                           executor=getattr(args, "executor", None),
                           resume=bool(getattr(args, "resume", False)),
                           limit=getattr(args, "limit", None),
                           progress=not getattr(args, "quiet", False),
                           figures=bool(getattr(args, "figures", False)))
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
