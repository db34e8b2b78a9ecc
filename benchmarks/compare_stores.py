"""Two sweeps of the same spec, before and after a change, paired trial by trial.

    python benchmarks/compare_stores.py BEFORE/trials.sqlite AFTER/trials.sqlite [--changed]

The trials both stores hold (the same controller name, arena, swarm size and trial index: the
same seed in a sweep of one spec) are compared per controller: how many formed, how many formed
paths were intact at the end, how many formed at the same tick, and the ticks run in all;
``--changed`` lists the pairs whose formation tick or intactness differ; ``--fired L`` counts the
AFTER trials in which transition ``L`` fired (a new rule's label: a trial where it never fired
ran as before, tick for tick) and lists them. How a rule was measured in
docs/paper-controller.md ("Which choices were measured where").
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import sys
from pathlib import Path


def trials(store: Path) -> dict[tuple, dict]:
    conn = sqlite3.connect(store)
    conn.row_factory = sqlite3.Row
    return {(r["behavior_name"], r["arena_name"], r["robots"], r["trial"]): dict(r)
            for r in conn.execute("SELECT * FROM trials")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--changed", action="store_true", help="list the pairs that differ")
    p.add_argument("--fired", metavar="LABEL", help="count and list the AFTER trials in which this transition fired")
    args = p.parse_args(argv)
    for store in (args.before, args.after):
        if not Path(store).is_file():
            sys.exit(f"{store}: no such store")
    a, b = trials(Path(args.before)), trials(Path(args.after))
    keys = sorted(set(a) & set(b))
    print(f"{len(keys)} pairs")
    for behavior in sorted({k[0] for k in keys}):
        ks = [k for k in keys if k[0] == behavior]
        formed = [sum(bool(s[k]["formed"]) for k in ks) for s in (a, b)]
        intact = [sum(bool(s[k]["formed"] and s[k]["path_intact"]) for k in ks) for s in (a, b)]
        same = sum(a[k]["formation_tick"] == b[k]["formation_tick"] for k in ks)
        ticks = [sum(s[k]["ticks"] for k in ks) for s in (a, b)]
        print(f"{behavior}: formed {formed[0]}/{len(ks)} -> {formed[1]}/{len(ks)}; "
              f"intact at the end {intact[0]}/{formed[0]} -> {intact[1]}/{formed[1]}; "
              f"same formation tick {same}/{len(ks)}; ticks run {ticks[0]} -> {ticks[1]}")
        if args.changed:
            for k in ks:
                x, y = a[k], b[k]
                if (x["formation_tick"], bool(x["path_intact"])) != (y["formation_tick"], bool(y["path_intact"])):
                    print(f"    {k[1]} trial {k[3]} seed {x['seed']}: formed at {x['formation_tick']}, "
                          f"intact {bool(x['path_intact'])} -> formed at {y['formation_tick']}, "
                          f"intact {bool(y['path_intact'])}")
        if args.fired:
            times = {k: json.loads(b[k]["transition_counts_json"]).get(args.fired, 0) for k in ks}
            fired = [k for k in ks if times[k]]
            print(f"    {args.fired} fired in {len(fired)}/{len(ks)} trials")
            for k in fired:
                x, y = a[k], b[k]
                print(f"    {k[1]} trial {k[3]} seed {x['seed']}: {times[k]} times; formed at "
                      f"{x['formation_tick']} -> {y['formation_tick']}, intact {bool(x['path_intact'])} "
                      f"-> {bool(y['path_intact'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
