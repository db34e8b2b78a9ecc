"""`fsmlang simulate`: one trial, with a progress bar, then its summary (a table or JSON)."""

from __future__ import annotations

import json
import sys

from fsmlang.errors import UsageError


def progress_bar(total: int, desc: str, enabled: bool):
    """A tqdm bar on stderr and the per-tick callback that advances it."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="tick", file=sys.stderr, disable=not enabled,
               dynamic_ncols=True, mininterval=0.5)

    def advance(tick):
        bar.update(1)

    return bar, advance


def simulate_arguments(p) -> None:
    from runtime.cli.replay import add_replay_options

    p.add_argument("behavior", metavar="BEHAVIOR", help="a .fsm behaviour")
    p.add_argument("--arena", help="an arena name (see `fsmlang arena list`) or .toml file; default open1")
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--max-ticks", type=int, default=30000, help="time cap in ticks of 0.1 s")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter (e.g. subgoal_gap=60cm)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--trace", metavar="FILE", help="write every tick to FILE (.npz, see docs/runtime.md)")
    p.add_argument("--trace-every", type=int, default=1, metavar="K", help="keep one tick in K in the trace")
    add_replay_options(p, simulate=True)
    p.add_argument("--substeps", type=int, default=10, help="physics substeps per tick (ARGoS: 10)")
    p.add_argument("--rab-noise", type=float, default=0.0, metavar="M", help="range-and-bearing range noise (std, m)")
    p.add_argument("--rab-drop", type=float, default=0.0, metavar="P", help="packet drop probability")
    p.add_argument("--light-model", choices=["argos", "paper"], default="argos")
    p.add_argument("--fail", type=float, default=0.0, metavar="FRACTION", help="fraction of robots that fail")
    p.add_argument("--fail-from", type=int, default=0, metavar="TICK")
    p.add_argument("--fail-until", type=int, default=0, metavar="TICK", help="default: --max-ticks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def simulate(args) -> int:
    import fsmlang
    import runtime
    from fsmlang.overrides import parse_sets
    from runtime.sim.arena import DEFAULT_ARENA, ArenaError, load_arena

    if args.replay:
        from runtime.cli.replay import check_replay_target

        problem = check_replay_target(args.replay)
        if problem:
            raise UsageError(problem)
    graph = fsmlang.load(args.behavior)
    arena = load_arena(args.arena or DEFAULT_ARENA)
    params = parse_sets(graph, args.set)
    if args.robots < 1:
        raise UsageError("--robots must be at least 1")
    world = {"substeps": args.substeps, "rab_noise": args.rab_noise, "rab_drop": args.rab_drop,
             "light_model": args.light_model}
    failures = {"fraction": args.fail, "from": args.fail_from, "until": args.fail_until} if args.fail else None
    bar, advance = progress_bar(args.max_ticks, f"{graph.name} @ {arena.name}", not args.quiet)
    try:
        run = runtime.simulate(graph, arena, robots=args.robots, seed=args.seed, max_ticks=args.max_ticks,
                               params=params, world=world, failures=failures,
                               trace=bool(args.trace or args.replay), trace_every=args.trace_every,
                               progress=advance)
    except ArenaError as err:  # the swarm does not fit the arena's start area
        raise UsageError(f"--robots {args.robots}: {err}") from None
    finally:
        bar.close()
    rc = 0
    if args.trace:
        run.trace.save(args.trace)
        print(f"wrote {args.trace}", file=sys.stderr)
    if args.replay:
        from runtime.cli.replay import draw

        rc = draw(run.trace, args.replay, args)
    print(json.dumps(run.summary) if args.json else summary_table(run.summary))
    return rc


def summary_table(s: dict) -> str:
    rows = [
        ("behavior", s["behavior"]), ("arena", s["arena"]), ("robots", s["robots"]), ("seed", s["seed"]),
        ("ticks", s["ticks"]), ("formed", "yes" if s["formed"] else "no"),
        ("formation tick", s["formation_tick"] if s["formed"] else "-"),
        ("path length", f"{s['path_length_m']:.3f} m" if s["formed"] else "-"),
        ("active robot-seconds", f"{s['active_robot_seconds']:.1f}"),
        ("engaged robots", s["engaged_robots"]),
        ("final states", ", ".join(f"{k} {v}" for k, v in s["state_counts"].items() if v)),
        ("transitions fired", ", ".join(f"{k}:{v}" for k, v in s["transition_counts"].items() if v) or "none"),
        ("wall time", f"{s['wall_seconds']:.1f} s"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
