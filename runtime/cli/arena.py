"""`fsmlang arena list | show ARENA -o PNG | path ARENA`: the shipped arenas, a picture of one,
and its reference paths (the paper's A* baseline and the geodesic limit)."""

from __future__ import annotations

import json
import sys

from fsmlang.errors import UsageError
from fsmlang.options import number, output_file


def arena_arguments(p) -> None:
    sub = p.add_subparsers(dest="arena_command", required=True, metavar="ARENA_COMMAND")
    q = sub.add_parser("show", help="draw an arena to PNG")
    q.add_argument("arena")
    q.add_argument("-o", "--output", default="arena.png", type=output_file)
    q.add_argument("--no-paths", action="store_true", help="leave out the A* and geodesic paths")
    q = sub.add_parser("path", help="A* (the paper's baseline) and the geodesic shortest path")
    q.add_argument("arena")
    q.add_argument("--json", action="store_true")
    q.add_argument("--resolution", type=number(0.001, 10.0), default=0.05, metavar="M")
    sub.add_parser("list", help="the arenas shipped in arenas/")


def arena(args) -> int:
    if args.arena_command == "show":
        return show(args.arena, args.output, with_paths=not args.no_paths)
    if args.arena_command == "path":
        return path(args.arena, as_json=args.json, resolution=args.resolution)
    from runtime.sim.arena import arena_names, load_arena

    for name in arena_names():
        a = load_arena(name)
        has = [what for what, there in (("goal", a.goal is not None), ("nest", a.nest is not None),
                                        ("items", bool(a.items)), ("floor", bool(a.floor)))
               if there]
        print(f"{name:<12} {a.width:g} x {a.height:g} m  {', '.join(has) or 'open':<22} {a.description}")
    return 0


def show(arena: str, out: str, with_paths: bool = True, scale: float = 100) -> int:
    """Draw ``arena`` (a name or path) to the PNG ``out``."""
    from runtime.sim.arena import load_arena
    from runtime.view.picture import arena_picture

    img = arena_picture(load_arena(arena), with_paths, scale)
    try:
        img.save(out, format="PNG")
    except (OSError, ValueError) as err:
        raise UsageError(f"cannot write {out}: {err}") from None
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _points(path) -> list[list[float]]:
    return [[round(x, 4), round(y, 4)] for x, y in path.points]


def path(arena: str, as_json: bool = False, resolution: float = 0.05) -> int:
    """Print the A* (grid ``resolution``) and geodesic lengths and polylines of ``arena``."""
    from runtime.sim.arena import FOOTBOT_RADIUS, load_arena
    from runtime.sim.paths import astar_path, geodesic_path

    a = load_arena(arena)
    if a.goal is None:  # an answer, not an error: there is no path to plan
        if as_json:
            print(json.dumps({"arena": a.name, "source": a.source_path, "goal": None, "astar": None,
                              "geodesic": None}))
        else:
            print(f"arena {a.name} ({a.source_path}) has no goal, so there is no path to plan "
                  "(an arena's `goal = [x, y]` gives one)")
        return 0
    astar, geo = astar_path(a, resolution=resolution), geodesic_path(a)
    if as_json:
        print(json.dumps({
            "arena": a.name,
            "source": a.source_path,
            "start": [round(v, 4) for v in a.start_centroid],
            "goal": [round(v, 4) for v in a.goal],
            "robot_radius_m": FOOTBOT_RADIUS,
            "astar": {"length_m": round(astar.length, 4), "resolution_m": resolution,
                      "points": _points(astar)},
            "geodesic": {"length_m": round(geo.length, 4), "points": _points(geo)},
        }))
        return 0
    print(f"arena {a.name} ({a.source_path}); start centroid ({a.start_centroid[0]:.3f}, "
          f"{a.start_centroid[1]:.3f}) -> goal ({a.goal[0]:.3f}, {a.goal[1]:.3f}); "
          f"robot radius {FOOTBOT_RADIUS:.3f} m")
    for label, p in ((f"A* (grid {resolution:g} m)", astar), ("geodesic", geo)):
        print(f"{label}: {p.length:.3f} m, {len(p.points)} points")
        print("  " + " ".join(f"({x:.3f}, {y:.3f})" for x, y in p.points))
    return 0
