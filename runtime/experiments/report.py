r"""Tables and figures of an experiment (``runtime.experiments``): Table III, its comparison with
the paper, and the paper's Fig. 7-style path pictures and box plots.

Definitions (the trials are ``runtime.experiments.store.load_rows`` rows; medians are over formed
trials unless said otherwise; "baseline" is Table III's *Subgoal* column, "treatment" its
*Subgoal + Task allocation*, as the spec's ``[compare]`` chooses):

* **time**: median formation tick (ticks of 0.1 s; ARGoS steps). The paper's header says "(s)"
  but its text says "in the default Argos step size"; its values (2389 .. 20123) are steps.
* **path**: median path length (m) of the formed chain nest -> subgoals -> goal; **A\***: our
  grid A* (``runtime.sim.paths.astar_path``); **path/geodesic**: path length over the geodesic
  shortest path, the limit no path beats (1.00 = optimal).
* **resource reduction**: ``1 - median(active robot-seconds, treatment) /
  median(active robot-seconds, baseline)``, over formed trials (a trial stops 5 s after its
  path forms, so this is the cost of forming the path); the "all trials" column uses every
  trial, the unformed ones running to the time cap.
* **success**: formed trials / trials.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict

from runtime.experiments.paper import PAPER_SUMMARY, PAPER_TABLE_III

TABLE_III_ROBOTS = 100
"""Table III does not say its swarm size; the evaluation ran 60..100 robots. We compare at 100
(the largest), or at the sweep's largest size when 100 is not swept."""


DASH = "–"


def median(values) -> float | None:
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def _fmt(v, digits: int = 2, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return DASH
    if pct:
        return f"{100 * v:.1f}"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and digits == 0):
        return f"{int(v)}"
    return f"{v:.{digits}f}"


def _rate(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.0f}%)" if n else DASH


def _intact(k: int | None, n: int) -> str:
    return DASH if k is None or not n else f"{k}/{n}"


def _reduction(ta: list[float], base: list[float]) -> float | None:
    mb, mt = median(base), median(ta)
    if mb is None or mt is None or mb <= 0:
        return None
    return 1.0 - mt / mb


def cells(rows: list[dict]) -> dict[tuple, list[dict]]:
    """Rows grouped by (behavior, arena, robots)."""
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        out[(r["behavior"], r["arena"], r["robots"])].append(r)
    return out


def cell_stats(group: list[dict]) -> dict:
    formed = [r for r in group if r["formed"]]
    return {
        "trials": len(group),
        "formed": len(formed),
        # formed trials whose path still existed at the last tick; None where the database
        # predates the column (a formed path can break for good after formation)
        "intact": (None if any(r.get("path_intact") is None for r in formed)
                   else sum(bool(r["path_intact"]) for r in formed)),
        "time": median(r["formation_tick"] for r in formed),
        "path_m": median(r["path_length_m"] for r in formed),
        "path_ratio": median(r["path_ratio"] for r in formed),
        "active_formed": [r["active_robot_seconds"] for r in formed],
        "active_all": [r["active_robot_seconds"] for r in group],
        "engaged": median(r["engaged_robots"] for r in group),
        "ticks": median(r["ticks"] for r in group),
    }


def table_iii(rows: list[dict], plan) -> list[dict]:
    """One dict per (arena, robots) with Table III's columns (plus success and ratios)."""
    by = cells(rows)
    out = []
    for a in plan.arenas:
        for n in plan.spec.robots:
            b = cell_stats(by.get((plan.baseline, a.id, n), []))
            t = cell_stats(by.get((plan.treatment, a.id, n), []))
            out.append({
                "arena": a.id, "arena_name": a.name, "robots": n,
                "time_baseline": b["time"], "time_treatment": t["time"],
                "astar_m": a.astar_m, "geodesic_m": a.geodesic_m,
                "path_baseline_m": b["path_m"], "path_treatment_m": t["path_m"],
                "reduction": _reduction(t["active_formed"], b["active_formed"]),
                "reduction_all": _reduction(t["active_all"], b["active_all"]),
                "success_baseline": (b["formed"], b["trials"]),
                "success_treatment": (t["formed"], t["trials"]),
                "ratio_baseline": b["path_ratio"], "ratio_treatment": t["path_ratio"],
                "intact_baseline": (b["intact"], b["formed"]),
                "intact_treatment": (t["intact"], t["formed"]),
            })
    return out


def comparison_robots(plan) -> int:
    return TABLE_III_ROBOTS if TABLE_III_ROBOTS in plan.spec.robots else max(plan.spec.robots)


def paper_statements(rows: list[dict], plan) -> dict:
    """The paper's summary statements, measured on this sweep (fractions, None when undefined)."""
    base = [r for r in rows if r["behavior"] == plan.baseline]
    ta = [r for r in rows if r["behavior"] == plan.treatment]

    def share(group, test):
        group = list(group)
        return (sum(bool(test(r)) for r in group) / len(group)) if group else None

    fb, ft = [r for r in base if r["formed"]], [r for r in ta if r["formed"]]
    paired = {}
    for r in fb:
        paired[(r["arena"], r["robots"], r["trial"])] = r
    pairs = [(paired[(r["arena"], r["robots"], r["trial"])], r) for r in ft
             if (r["arena"], r["robots"], r["trial"]) in paired]
    reductions = [c["reduction"] for c in table_iii(rows, plan) if c["reduction"] is not None]
    return {
        "trials_baseline": len(base), "trials_treatment": len(ta), "pairs": len(pairs),
        "baseline_success": share(base, lambda r: r["formed"]),
        "ta_success": share(ta, lambda r: r["formed"]),
        "baseline_shorter_than_astar": share(fb, lambda r: r["path_length_m"] < r["astar_m"]),
        "ta_shorter_than_astar": share(ft, lambda r: r["path_length_m"] < r["astar_m"]),
        "ta_shorter_than_baseline": share(pairs, lambda p: p[1]["path_length_m"] < p[0]["path_length_m"]),
        "ta_faster": share(pairs, lambda p: p[1]["formation_tick"] < p[0]["formation_tick"]),
        "mean_reduction": (sum(reductions) / len(reductions)) if reductions else None,
    }


def markdown(headers: list[str], body: list[list[str]], align: str | None = None) -> str:
    align = align or "l" + "r" * (len(headers) - 1)
    sep = ["---:" if a == "r" else ":---" for a in align]
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


def render_tables(rows: list[dict], plan) -> str:
    """``table.md``: Table III (ours), the paper comparison, the summary statements and every
    behaviour's per-cell statistics."""
    spec = plan.spec
    parts = [f"# Experiment{': ' + spec.name if spec.name else ''}", ""]
    parts.append(f"{len(rows)}/{len(plan.trials)} trials stored; {spec.trials} trial(s) per cell; "
                 f"robots {', '.join(map(str, spec.robots))}; max_ticks {spec.max_ticks}; "
                 f"base seed {spec.seed}" + ("; paired seeds" if spec.pair_seeds else "")
                 + (f"; failures {plan.failures['fraction']:g}" if plan.failures else "") + ".")
    if plan.baseline and plan.treatment:
        b, t = plan.baseline, plan.treatment
        parts += ["", "## Table III (this sweep)", "",
                  f"Subgoal = `{b}`, Subgoal + TA = `{t}`. Times: median formation tick "
                  "(0.1 s) over formed trials; paths: median length (m) over formed trials; "
                  "resource reduction: 1 − median active robot-seconds with TA / without "
                  "(formed trials; and all trials); path/geo: path length / geodesic; intact: "
                  "formed trials whose path still existed at the end (the others' length is "
                  "their last intact path's).", ""]
        head = ["arena", "robots", "time subgoal", "time subgoal+TA", "path A* (m)",
                "path subgoal (m)", "path subgoal+TA (m)", "resource reduction (%)",
                "reduction, all trials (%)", "success subgoal", "success subgoal+TA",
                "path/geo subgoal", "path/geo subgoal+TA", "intact subgoal", "intact subgoal+TA"]
        body = []
        for c in table_iii(rows, plan):
            body.append([c["arena"], str(c["robots"]), _fmt(c["time_baseline"], 0),
                         _fmt(c["time_treatment"], 0), _fmt(c["astar_m"], 3),
                         _fmt(c["path_baseline_m"], 3), _fmt(c["path_treatment_m"], 3),
                         _fmt(c["reduction"], pct=True), _fmt(c["reduction_all"], pct=True),
                         _rate(*c["success_baseline"]), _rate(*c["success_treatment"]),
                         _fmt(c["ratio_baseline"], 3), _fmt(c["ratio_treatment"], 3),
                         _intact(*c["intact_baseline"]), _intact(*c["intact_treatment"])])
        parts.append(markdown(head, body))

        n = comparison_robots(plan)
        parts += ["", f"## Beside the paper's Table III ({n} robots)", "",
                  "Ours | paper. Paper times are ARGoS steps (its header says s, its text "
                  "steps); its swarm size for Table III is not stated (the evaluation used 60–100).",
                  ""]
        head = ["env", "arena", "time subgoal", "paper", "time subgoal+TA", "paper", "A* (m)",
                "paper", "path subgoal (m)", "paper", "path subgoal+TA (m)", "paper",
                "resource reduction (%)", "paper"]
        body = []
        for c in (c for c in table_iii(rows, plan) if c["robots"] == n):
            p = PAPER_TABLE_III.get(c["arena_name"]) or PAPER_TABLE_III.get(c["arena"]) or {}
            body.append([str(p.get("env", DASH)), c["arena"],
                         _fmt(c["time_baseline"], 0), _fmt(p.get("time_subgoal"), 0),
                         _fmt(c["time_treatment"], 0), _fmt(p.get("time_ta"), 0),
                         _fmt(c["astar_m"], 3), _fmt(p.get("astar_m"), 3),
                         _fmt(c["path_baseline_m"], 3), _fmt(p.get("path_subgoal_m"), 3),
                         _fmt(c["path_treatment_m"], 3), _fmt(p.get("path_ta_m"), 3),
                         _fmt(c["reduction"], pct=True), _fmt(p.get("resource_reduction_pct"), 1)])
        parts.append(markdown(head, body, "rl" + "r" * 12))

        s = paper_statements(rows, plan)
        ps = PAPER_SUMMARY
        parts += ["", "## The paper's summary statements", "",
                  f"Over all {s['trials_baseline']} + {s['trials_treatment']} trials of this sweep "
                  f"(the paper: {ps['test_cases']:.0f} test cases); \"paired\" compares the two "
                  f"controllers in the same arena, swarm size and trial index ({s['pairs']} pairs "
                  "where both formed).", ""]
        body = [
            ["success rate, subgoal", _fmt(s["baseline_success"], pct=True), _fmt(ps["baseline_success_pct"], 1)],
            ["success rate, subgoal+TA", _fmt(s["ta_success"], pct=True), DASH],
            ["subgoal paths shorter than A*", _fmt(s["baseline_shorter_than_astar"], pct=True),
             _fmt(ps["baseline_shorter_than_astar_pct"], 1)],
            ["subgoal+TA paths shorter than A*", _fmt(s["ta_shorter_than_astar"], pct=True),
             _fmt(ps["ta_shorter_than_astar_pct"], 1)],
            ["subgoal+TA path shorter than subgoal's (paired)", _fmt(s["ta_shorter_than_baseline"], pct=True),
             _fmt(ps["ta_shorter_than_baseline_pct"], 1)],
            ["subgoal+TA formed faster (paired)", _fmt(s["ta_faster"], pct=True), _fmt(ps["ta_faster_pct"], 1)],
            ["mean resource reduction over cells", _fmt(s["mean_reduction"], pct=True),
             _fmt(ps["mean_resource_reduction_pct"], 2)],
        ]
        parts.append(markdown(["statement (%)", "ours", "paper"], body))

    parts += ["", "## Every behaviour, per cell", "",
              "Medians; time, path and path/geo over formed trials, the rest over all trials.", ""]
    head = ["behavior", "arena", "robots", "formed", "time (ticks)", "path (m)", "path/geo",
            "active robot-s", "engaged robots", "ticks run"]
    body = []
    by = cells(rows)
    for b in plan.behaviors:
        for a in plan.arenas:
            for n in spec.robots:
                st = cell_stats(by.get((b.id, a.id, n), []))
                body.append([b.id, a.id, str(n), _rate(st["formed"], st["trials"]),
                             _fmt(st["time"], 0), _fmt(st["path_m"], 3), _fmt(st["path_ratio"], 3),
                             _fmt(median(st["active_all"]), 1), _fmt(st["engaged"], 1),
                             _fmt(st["ticks"], 0)])
    parts.append(markdown(head, body, "llr" + "r" * 7))
    if getattr(plan, "metric_names", None):
        parts += ["", "## Declared metrics, per cell", "",
                  "Each metric's value at the last tick of a trial: the median over the cell's "
                  "trials (min – max); – where a trial's value is undefined.", ""]
        names = plan.metric_names
        body = []
        for b in plan.behaviors:
            for a in plan.arenas:
                for n in spec.robots:
                    group = by.get((b.id, a.id, n), [])
                    row = [b.id, a.id, str(n), str(len(group))]
                    for name in names:
                        vals = [(r.get("metrics") or {}).get(name) for r in group]
                        vals = [v for v in vals if v is not None]
                        if not vals:
                            row.append(DASH)
                            continue
                        digits = 0 if all(float(v).is_integer() for v in vals) else 3
                        row.append(f"{_fmt(float(median(vals)), digits)} ({_fmt(float(min(vals)), digits)} "
                                   f"{DASH} {_fmt(float(max(vals)), digits)})")
                    body.append(row)
        parts.append(markdown(["behavior", "arena", "robots", "trials", *names], body,
                              "llrr" + "r" * len(names)))
    return "\n".join(parts) + "\n"
