"""How much task allocation could save at best, per pair of a stored sweep (issue 20, item 1).

    python benchmarks/allocation_bound.py [STORE] [--spec SPEC] [--founder LABEL] [--subgoal LABEL]
                                          [--arenas A,B] [--limit N] [--pairs] [--baseline NAME]
                                          [--treatment NAME]

Paired trials run the two controllers on the same seed, and the controller with task
allocation is the other one plus states and transitions that a robot enters only once the goal
is found: the two runs are the same, robot for robot, until the first robot finds it (its
transition LABEL, `j` in behaviors/subgoal_task_allocation.fsm, fires). Up to that tick every
alive robot is active in both (nothing rests before a goal is known), so whatever allocation
does afterwards, it cannot spend fewer active robot-seconds than ``robots × tick × 0.1 s``;
nor can its path form before that tick. For each pair of the store (both controllers' trials)
this takes the first firing of LABEL stored with the task-allocation trial (stores written
before the summary had `first_fired` lack it: then it reruns the trial up to it), and prints, per
arena and over the arenas: the find tick, the formation ticks, how often allocation formed its
path sooner, and the resource reduction as Table III defines it (``1 - median active
robot-seconds with / without``, formed trials) beside the largest it could be (the same with
``robots × find × 0.1 s`` for the numerator). A second table splits each controller's time
after the find in two: to its first subgoal (the first firing of its transition ``--subgoal``,
`c`) and from there to formation (the chain built), medians over the pairs where both formed.
The store's trials must be of the controllers on disk (every trial's sha256 is checked),
without failures (a failed robot is not active: the bound would not hold). ``--baseline`` and
``--treatment`` name the two controllers (their behaviour names; default the paper's two);
``--spec`` keeps the trials of that sweep spec alone (a store may hold another sweep's too).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fsmlang  # noqa: E402  (before numpy: the pinned loops, docs/install.md)
import runtime  # noqa: E402
from runtime.experiments.plan import _sources_digest, behavior_sources  # noqa: E402

WITHOUT, WITH = "subgoal", "subgoal_task_allocation"


def pairs(store: Path, without: str = WITHOUT, with_: str = WITH, keys: set[str] | None = None):
    """The store's pairs of trials (one of each controller per arena, swarm size and trial
    index), only those whose keys are in ``keys`` when given."""
    conn = sqlite3.connect(store)
    conn.row_factory = sqlite3.Row
    rows = [dict(r) for r in conn.execute("SELECT * FROM trials") if keys is None or r["key"] in keys]
    by_cell: dict[tuple, dict] = {}
    for r in rows:
        by_cell.setdefault((r["arena_name"], r["robots"], r["trial"]), {})[r["behavior_name"]] = r
    return [(cell, d[without], d[with_]) for cell, d in sorted(by_cell.items()) if without in d and with_ in d]


def find_tick(trial: dict, label: str) -> int | None:
    """The tick at which the trial's founder transition first fires (None: never, to its end):
    as stored with the trial (``first_fired_json``), else by rerunning it up to that tick."""
    if trial.get("first_fired_json"):
        return json.loads(trial["first_fired_json"]).get(label)
    graph = fsmlang.load(str(ROOT / trial["behavior"]))
    index = [t.label for t in graph.transitions].index(label)
    stop = lambda view: view.run.transition_counts[index] > 0  # noqa: E731
    run = runtime.simulate(graph, trial["arena"], robots=trial["robots"], seed=trial["seed"],
                           max_ticks=trial["ticks"], params=json.loads(trial["params_json"]) or None,
                           failures=json.loads(trial["failures_json"]) if trial["failures_json"] else None,
                           stop=stop)
    return run.summary["first_fired"][label]


def _first(trial: dict, label: str) -> int | None:
    """The tick the trial's transition ``label`` first fired, as stored (None: never, or a store
    older than `first_fired`)."""
    return json.loads(trial.get("first_fired_json") or "{}").get(label)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("store", nargs="?", default=str(ROOT / "out" / "results-paper100" / "trials.sqlite"))
    p.add_argument("--spec", default=None, help="only the trials of this sweep spec (.toml)")
    p.add_argument("--founder", default="j", help="the transition by which a robot first finds the goal")
    p.add_argument("--subgoal", default="c", help="the transition by which a robot becomes the chain's first subgoal")
    p.add_argument("--limit", type=int, default=None, help="only the first N pairs")
    p.add_argument("--pairs", action="store_true", help="also print each pair (JSON lines)")
    p.add_argument("--arenas", default=None, help="only these arenas (comma-separated names)")
    p.add_argument("--baseline", default=WITHOUT, help="the controller without allocation (its name)")
    p.add_argument("--treatment", default=WITH, help="the controller with allocation (its name)")
    args = p.parse_args(argv)
    if not Path(args.store).is_file():
        sys.exit(f"{args.store}: no such store (run the sweep first, see docs/experiments.md)")
    keys = None
    if args.spec:
        from runtime.experiments.plan import make_plan
        from runtime.experiments.spec import ExperimentError, load_spec

        try:
            keys = {t.key for t in make_plan(*load_spec(args.spec)).trials}
        except ExperimentError as err:
            sys.exit(str(err))
    found = pairs(Path(args.store), args.baseline, args.treatment, keys)
    if not found:
        sys.exit(f"{args.store}: no pair of trials of {args.baseline} and {args.treatment}")
    if args.arenas:
        found = [pair for pair in found if pair[0][0] in args.arenas.split(",")]
    found = found[: args.limit]
    digests: dict[str, str] = {}
    for _, a, b in found:
        for trial in (a, b):
            if trial["behavior"] not in digests:
                digests[trial["behavior"]] = _sources_digest(behavior_sources(ROOT / trial["behavior"])[1])
            if digests[trial["behavior"]] != trial["behavior_sha256"]:
                sys.exit(f"{trial['behavior']} differs from the controller the store's trial "
                         f"{trial['arena_name']} #{trial['trial']} ran")
            if json.loads(trial.get("failures_json") or "null"):
                sys.exit(f"{args.store}: its trials fail robots, and the bound assumes every robot alive")
    per_arena: dict[str, list] = {}
    for (arena, robots, t), without, with_ in found:
        find = find_tick(with_, args.founder)
        spent = robots * (find or 0) * 0.1  # every robot active up to the find (no failures: checked)
        row = {"arena": arena, "trial": t, "seed": with_["seed"], "find": find,
               "formed_without": without["formation_tick"], "formed_with": with_["formation_tick"],
               "active_without": without["active_robot_seconds"] if without["formed"] else None,
               "active_with": with_["active_robot_seconds"] if with_["formed"] else None,
               "spent_before_find": spent,
               "subgoal_without": _first(without, args.subgoal), "subgoal_with": _first(with_, args.subgoal)}
        per_arena.setdefault(arena, []).append(row)
        if args.pairs:
            print(json.dumps(row), flush=True)
    print("| arena | pairs | median find tick | median formed without | median formed with | "
          "sooner with | median ticks from the find to formation without | mean reduction (%) | "
          "mean largest possible (%) |")
    print("| :--- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")

    def median_of(values):
        values = [v for v in values if v is not None]
        return f"{statistics.median(values):.0f}" if values else "–"

    def median(rows, key):
        return median_of(r[key] for r in rows)

    def formed_both(rows):
        return [r for r in rows if r["formed_without"] is not None and r["formed_with"] is not None]

    every, reductions, bounds = [], [], []
    for arena, rows in per_arena.items():
        every += rows
        both = formed_both(rows)
        sooner = sum(r["formed_with"] < r["formed_without"] for r in both)
        lead = median_of(r["formed_without"] - r["find"] for r in both if r["find"] is not None)
        # as Table III: 1 - median active robot-seconds with / without, over formed trials
        base = [r["active_without"] for r in rows if r["active_without"] is not None]
        with_ = [r["active_with"] for r in rows if r["active_with"] is not None]
        spent = [r["spent_before_find"] for r in rows if r["find"] is not None]
        reduction = bound = "–"  # no formed trial of one of them, or no find: undefined
        if base and with_ and spent:
            reductions.append(1 - statistics.median(with_) / statistics.median(base))
            bounds.append(1 - statistics.median(spent) / statistics.median(base))
            reduction, bound = f"{100 * reductions[-1]:.1f}", f"{100 * bounds[-1]:.1f}"
        print(f"| {arena} | {len(rows)} | {median(rows, 'find')} | {median(rows, 'formed_without')} | "
              f"{median(rows, 'formed_with')} | {sooner}/{len(both)} | {lead} | "
              f"{reduction} | {bound} |")
    print("\nAfter the find (medians over the pairs where both formed; ticks of 0.1 s): to the first "
          "subgoal, and from it to formation (the chain built).\n")
    print("| arena | pairs | find to first subgoal without | with | first subgoal to formation without | with |")
    print("| :--- | ---: | ---: | ---: | ---: | ---: |")
    for arena, rows in [*per_arena.items(), ("all", every)]:
        both = [r for r in formed_both(rows) if None not in (r["find"], r["subgoal_without"], r["subgoal_with"])]
        sides = ("without", "with")
        cells = [median_of(r[f"subgoal_{w}"] - r["find"] for r in both) for w in sides]
        cells += [median_of(r[f"formed_{w}"] - r[f"subgoal_{w}"] for r in both) for w in sides]
        print(f"| {arena} | {len(both)} | " + " | ".join(cells) + " |")
    if reductions:
        print(f"\nOver the arenas ({len(every)} pairs): mean resource reduction "
              f"{100 * statistics.mean(reductions):.1f}%, the largest it could be "
              f"{100 * statistics.mean(bounds):.1f}% (means over the {len(reductions)} arenas where "
              f"both formed, as Table III's).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
