"""The runtime's subcommands of `fsmlang`: simulate, bench, arena show / arena path."""

from __future__ import annotations

import json
import sys

from fsmlang.builder import parse_value


class CommandError(Exception):
    """A bad argument or input file: exit 2 with this message."""


def parse_sets(graph, sets: list[str]) -> dict:
    """``--set NAME=VALUE`` overrides, checked against the behaviour's parameters."""
    params = {p.name: p for p in graph.params}
    out = {}
    for item in sets or []:
        if "=" not in item:
            raise CommandError(f"--set {item}: write NAME=VALUE, e.g. --set subgoal_gap=60cm")
        name, text = (x.strip() for x in item.split("=", 1))
        if name not in params:
            close = [p for p in params if p.startswith(name[:3])]
            raise CommandError(f"--set {item}: `{graph.name}` has no parameter `{name}`"
                               + (f" (did you mean {', '.join(close[:3])}?)" if close else ""))
        try:
            type_, value = parse_value(text)
        except ValueError as err:
            raise CommandError(f"--set {item}: {err}") from None
        if type_.name != params[name].type:
            raise CommandError(f"--set {item}: `{name}` is a {params[name].type} "
                               f"(default {params[name].written}), not a {type_.name}")
        out[name] = value
    return out


def _load_arena(name: str):
    from runtime.sim.arena import ArenaError, load_arena

    try:
        return load_arena(name)
    except ArenaError as err:
        raise CommandError(str(err)) from None


def _graph(path: str):
    from fsmlang.cli import load_graph

    graph = load_graph(path)
    if graph is None:
        raise CommandError(f"{path} has errors (listed above); `fsmlang check {path}` shows them all")
    return graph


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="tick", file=sys.stderr, disable=not enabled,
               dynamic_ncols=True, mininterval=0.5)

    def advance(tick):
        bar.update(1)

    return bar, advance


def cmd_simulate(args) -> int:
    from runtime.sim.arena import DEFAULT_ARENA, ArenaError
    from runtime.sim.simulate import failure_schedule, simulate
    from runtime.sim.trace import TraceWriter
    from runtime.sim.world import WorldConfig

    if getattr(args, "replay", None):
        from runtime.view.replay import check_replay_target

        problem = check_replay_target(args.replay)
        if problem:
            raise CommandError(problem)
    graph = _graph(args.behavior)
    arena = _load_arena(args.arena or DEFAULT_ARENA)
    params = parse_sets(graph, args.set)
    if args.robots < 1:
        raise CommandError("--robots must be at least 1")
    config = WorldConfig(substeps=args.substeps, rab_noise=args.rab_noise, rab_drop=args.rab_drop,
                         light_model=args.light_model)
    trace = TraceWriter(args.trace_every) if (args.trace or getattr(args, "replay", None)) else None
    failures = None
    if args.fail:
        failures = failure_schedule(args.robots, args.fail, args.fail_from, args.fail_until or args.max_ticks,
                                    args.seed)
    bar, advance = _progress(args.max_ticks, f"{graph.name} @ {arena.name}", not args.quiet)
    try:
        result = simulate(graph, arena, args.robots, args.seed, args.max_ticks, params, config,
                          trace=trace, progress=advance, failures=failures)
    except ArenaError as err:  # the swarm does not fit the arena's start area
        raise CommandError(f"--robots {args.robots}: {err}") from None
    finally:
        bar.close()
    summary = result.summary()
    rc = 0
    if trace is not None:
        meta = trace_meta(result, graph, arena, config)
        if args.trace:
            trace.save(args.trace, meta)
            print(f"wrote {args.trace}", file=sys.stderr)
        if args.replay:
            from runtime.view.replay import replay_after_simulate

            rc = replay_after_simulate(trace, meta, args)
    if args.json:
        print(json.dumps(summary))
    else:
        print(summary_table(summary))
    return rc


def trace_meta(result, graph, arena, config) -> dict:
    from fsmlang import palette

    return {
        "format": "fsmlang-trace/1",
        "behavior": graph.name,
        "arena": arena.name,
        "arena_file": arena.source_path,
        "seed": result.seed,
        "robots": result.robots,
        "tick_seconds": config.tick,
        "states": result.state_names,
        "labels": result.labels,
        # each label's declared edge: its source states (comma-separated) and its target
        "transitions": [[", ".join(t.sources), t.target] for t in graph.transitions],
        "colours": list(palette.COLOURS),
        "landmarks": list(palette.LANDMARKS),
        "summary": result.summary(),
    }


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


def cmd_arena(args) -> int:
    from runtime.view import picture as arena_cmd

    if args.arena_command == "show":
        return arena_cmd.show(args.arena, args.output, with_paths=not args.no_paths)
    if args.arena_command == "path":
        return arena_cmd.path(args.arena, as_json=args.json, resolution=args.resolution)
    if args.arena_command == "list":
        from runtime.sim.arena import arena_names

        for name in arena_names():
            a = _load_arena(name)
            print(f"{name:<12} {a.description}")
        return 0
    raise CommandError("choose: fsmlang arena show|path|list")


def cmd_bench(args) -> int:
    from runtime.cli.bench import run_bench

    return run_bench(args)


def _guard(fn):
    def run(args):
        try:
            return fn(args)
        except CommandError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2

    return run


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run one trial of a behaviour")
    p.add_argument("behavior", metavar="BEHAVIOR", help="a .fsm behaviour")
    p.add_argument("--arena", help="an arena name (see `fsmlang arena list`) or .toml file; default open1")
    p.add_argument("--robots", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--max-ticks", type=int, default=30000, help="time cap in ticks of 0.1 s")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter (e.g. subgoal_gap=60cm)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--trace", metavar="FILE", help="write every tick to FILE (.npz, see runtime/trace.py)")
    p.add_argument("--trace-every", type=int, default=1, metavar="K", help="keep one tick in K in the trace")
    from runtime.view.replay import add_replay_options
    from runtime.view.replay import register as register_replay

    add_replay_options(p, simulate=True)
    p.add_argument("--substeps", type=int, default=10, help="physics substeps per tick (ARGoS: 10)")
    p.add_argument("--rab-noise", type=float, default=0.0, metavar="M", help="range-and-bearing range noise (std, m)")
    p.add_argument("--rab-drop", type=float, default=0.0, metavar="P", help="packet drop probability")
    p.add_argument("--light-model", choices=["argos", "paper"], default="argos")
    p.add_argument("--fail", type=float, default=0.0, metavar="FRACTION", help="fraction of robots that fail")
    p.add_argument("--fail-from", type=int, default=0, metavar="TICK")
    p.add_argument("--fail-until", type=int, default=0, metavar="TICK", help="default: --max-ticks")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_guard(cmd_simulate))
    register_replay(sub)

    p = sub.add_parser("arena", help="arenas: list, show (draw), path (A* and geodesic)")
    asub = p.add_subparsers(dest="arena_command", required=True, metavar="ARENA_COMMAND")
    q = asub.add_parser("show", help="draw an arena to PNG")
    q.add_argument("arena")
    q.add_argument("-o", "--output", default="arena.png")
    q.add_argument("--no-paths", action="store_true", help="leave out the A* and geodesic paths")
    q = asub.add_parser("path", help="A* (the paper's baseline) and the geodesic shortest path")
    q.add_argument("arena")
    q.add_argument("--json", action="store_true")
    q.add_argument("--resolution", type=float, default=0.05, metavar="M")
    asub.add_parser("list", help="the arenas shipped in arenas/")
    p.set_defaults(run=_guard(cmd_arena))

    from runtime.experiments import sweep as experiment

    p = sub.add_parser("experiment", help="sweeps: behaviours x arenas x robots x trials; Table III")
    experiment.add_arguments(p)
    p.set_defaults(run=experiment.experiment_main)

    p = sub.add_parser("bench", help="robot-steps per second and real-time factor per swarm size")
    p.add_argument("--robots", default="100,1000,10000", help="comma-separated swarm sizes")
    p.add_argument("--ticks", type=int, default=100)
    p.add_argument("--behavior", default=None, help="default: behaviors/subgoal.fsm")
    p.add_argument("--json", action="store_true")
    p.set_defaults(run=_guard(cmd_bench))


__all__ = ["register", "parse_sets"]
