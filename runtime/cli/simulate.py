"""`fsmlang simulate`: one trial, with a progress bar, then its summary (a table or JSON)."""

from __future__ import annotations

import json
import sys

from fsmlang.errors import UsageError
from fsmlang.options import COUNT, FRACTION, PROBABILITY, SEED, number, output_file, whole

MAX_ROBOTS = 1_000_000
MAX_TICKS = 1_000_000_000


def progress_bar(total: int, desc: str, enabled: bool):
    """A tqdm bar on stderr and the per-tick callback that advances it."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="tick", file=sys.stderr, disable=not enabled,
               dynamic_ncols=True, mininterval=0.5)

    def advance(tick):
        bar.update(1)

    return bar, advance


def expected_work(graph, max_ticks: int) -> tuple[int | None, str]:
    """The progress bar's total (None: unknown, the run may end before the cap) and what ends
    the run, in words."""
    cap = f"at most {max_ticks:,} ticks"
    if graph.stop is None:
        return None, f"until the path settles or every robot is done, {cap}"
    if graph.stop.when is None:
        return max_ticks, f"stop never: {max_ticks:,} ticks"
    return None, f"until its stop rule holds, {cap}"


def simulate_arguments(p) -> None:
    from runtime.cli.replay import add_replay_options

    p.add_argument("behavior", metavar="BEHAVIOR", help="a .fsm behaviour")
    p.add_argument("--arena", help="an arena name (see `fsmlang arena list`) or .toml file; default open1")
    p.add_argument("--robots", type=whole(1, MAX_ROBOTS), default=100)
    p.add_argument("--seed", type=SEED, default=1, help="0 to 2**63-1")
    p.add_argument("--max-ticks", type=whole(1, MAX_TICKS), default=30000, help="time cap in ticks of 0.1 s")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter (e.g. subgoal_gap=60cm)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--trace", metavar="FILE", type=output_file, help="write every tick to FILE (.npz, see docs/runtime.md)")
    p.add_argument("--trace-every", type=COUNT, default=1, metavar="K", help="keep one tick in K in the trace")
    add_replay_options(p, simulate=True)
    p.add_argument("--substeps", type=whole(1, 1000), default=10, help="physics substeps per tick (ARGoS: 10)")
    p.add_argument("--rab-noise", type=number(0.0, 100.0), default=0.0, metavar="M", help="range-and-bearing range noise (std, m)")
    p.add_argument("--rab-drop", type=PROBABILITY, default=0.0, metavar="P", help="packet drop probability")
    p.add_argument("--light-model", choices=["argos", "paper"], default="argos")
    p.add_argument("--fail", type=FRACTION, default=0.0, metavar="FRACTION", help="fraction of robots that fail")
    p.add_argument("--fail-from", type=whole(0), default=0, metavar="TICK")
    p.add_argument("--fail-until", type=whole(0), default=0, metavar="TICK", help="default: --max-ticks")
    p.add_argument("--metric", action="append", metavar="[LABEL=]NAME[:ARG]",
                   help="declare a swarm metric, evaluated every tick (repeatable): e.g. energy, "
                        "delivered:food, largest_cluster:30cm, order, resting=in_state:Resting; "
                        "its last value is in the summary, its series in the trace "
                        "(docs/runtime.md#declared-metrics)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def simulate(args) -> int:
    import fsmlang
    import runtime
    from fsmlang.overrides import parse_sets
    from runtime.sim.arena import DEFAULT_ARENA, ArenaError, load_arena
    from runtime.sim.kernels.prebuild import begin
    from runtime.sim.kernels.threads import compile_notices
    from runtime.sim.sensors import kernels_unused
    from runtime.sim.world import WorldConfig

    if args.replay:
        from runtime.cli.replay import check_replay_target

        problem = check_replay_target(args.replay)
        if problem:
            raise UsageError(problem)
    from runtime.sim.swarm_metrics import MetricError, as_specs

    try:
        metrics = as_specs(args.metric or [])
    except MetricError as err:
        raise UsageError(str(err)) from None
    arena = load_arena(args.arena or DEFAULT_ARENA)
    # a fresh machine: the kernels this run will call start compiling on the other cores now,
    # while this process reads the behaviour and builds its program
    begin(skip=kernels_unused(arena, WorldConfig()))
    graph = fsmlang.load(args.behavior)
    params = parse_sets(graph, args.set)
    if args.fail_until and args.fail_until <= args.fail_from:
        raise UsageError(f"--fail-until {args.fail_until} is not after --fail-from {args.fail_from}")
    world = {"substeps": args.substeps, "rab_noise": args.rab_noise, "rab_drop": args.rab_drop,
             "light_model": args.light_model}  # each checked by its option's type
    failures = {"fraction": args.fail, "from": args.fail_from, "until": args.fail_until} if args.fail else None
    desc = f"{graph.name} @ {arena.name}"
    # A run that may end early has no known length: the bar counts ticks and says what ends it
    # (an estimate from the tick cap would read as hours to go); `stop never` runs to the cap.
    total, ends = expected_work(graph, args.max_ticks)
    desc = f"{desc} ({ends})"
    bar, advance = progress_bar(total, desc, not args.quiet)

    def compiling(status):
        bar.set_description(desc if status is None else
                            f"{desc}: compiling the simulator's kernels, first run only ({status})")

    try:
        with compile_notices(compiling):
            run = runtime.simulate(graph, arena, robots=args.robots, seed=args.seed, max_ticks=args.max_ticks,
                                   params=params, world=world, failures=failures,
                                   trace=bool(args.trace or args.replay), trace_every=args.trace_every,
                                   progress=advance, metrics=metrics or None)
    except ArenaError as err:  # the swarm does not fit the arena's start area
        raise UsageError(f"--robots {args.robots}: {err}") from None
    except MetricError as err:  # a metric naming a state or an item kind that is not there
        raise UsageError(f"--metric: {err}") from None
    finally:
        bar.close()
    # the summary first: an output that fails to be written after the run loses nothing else
    print(json.dumps(run.summary) if args.json else summary_table(run.summary), flush=True)
    if args.trace:
        try:
            run.trace.save(args.trace)
        except OSError as err:
            raise UsageError(f"cannot write {args.trace}: {err.strerror or err}") from None
        print(f"wrote {args.trace}", file=sys.stderr)
    if args.replay:
        from runtime.cli.replay import draw

        return draw(run.trace, args.replay, args)
    return 0


def summary_table(s: dict) -> str:
    rows = [("behavior", s["behavior"]), ("arena", s["arena"]), ("robots", s["robots"]), ("seed", s["seed"]),
            ("ticks", s["ticks"])]
    if "formed" in s:  # a goal to reach, and `path` states to reach it
        rows += [("formed", "yes" if s["formed"] else "no"),
                 ("formation tick", s["formation_tick"] if s["formed"] else "-"),
                 ("path length", f"{s['path_length_m']:.3f} m" if s["formed"] else "-")]
    rows.append(("active robot-seconds", f"{s['active_robot_seconds']:.1f}"))
    if "formed" in s or s["engaged_robots"]:  # robots ever in a `path` state
        rows.append(("engaged robots", s["engaged_robots"]))
    rows += [
        ("final states", ", ".join(f"{k} {v}" for k, v in s["state_counts"].items() if v)),
        ("transitions fired", ", ".join(f"{k}:{v}" for k, v in s["transition_counts"].items() if v) or "none"),
    ]
    for name, c in (s.get("items") or {}).items():
        rows.append((f"items {name}", f"{c['delivered']} delivered, {c['available']} on the floor, "
                                      f"{c['carried']} carried"))
    for name, v in (s.get("metrics") or {}).items():
        rows.append((f"metric {name}", "-" if v is None else v))
    rows.append(("wall time", f"{s['wall_seconds']:.1f} s"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
