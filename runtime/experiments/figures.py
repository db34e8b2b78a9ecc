"""Figures of an experiment (matplotlib, the ``plots`` extra; drawn with the object API, no pyplot, no display):
``paths.png`` - per arena, the A* path (red), the baseline's path (blue) and the treatment's
(green), each from the trial with the median path length at the comparison swarm size, over the
arena (the paper's Fig. 7; dashed grey: geodesic); ``box_formation_time.png`` and
``box_path_ratio.png`` - per arena and swarm size, the formed trials of every behaviour.
"""

from __future__ import annotations

import math
from pathlib import Path

from runtime.experiments.report import cells, comparison_robots


def require_matplotlib() -> None:
    from runtime.experiments.spec import ExperimentError

    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ExperimentError("--figures needs matplotlib: pip install 'fsmlang[plots]'") from None


BASELINE_COLOUR, TREATMENT_COLOUR, ASTAR_COLOUR = "tab:blue", "tab:green", "tab:red"


OTHER_COLOURS = ["tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]


def _colours(plan) -> dict[str, str]:
    out, others = {}, iter(OTHER_COLOURS * 4)
    for b in plan.behaviors:
        out[b.id] = (BASELINE_COLOUR if b.id == plan.baseline else
                     TREATMENT_COLOUR if b.id == plan.treatment else next(others))
    return out


def _label(plan, bid: str) -> str:
    if bid == plan.baseline:
        return "Subgoal"
    if bid == plan.treatment:
        return "Subgoal + TA"
    return plan.behavior(bid).name


def median_trial(group: list[dict]) -> dict | None:
    """The formed trial with the median path length (the lower median for an even count)."""
    formed = sorted((r for r in group if r["formed"] and r["path"]),
                    key=lambda r: (r["path_length_m"], r["trial"]))
    return formed[(len(formed) - 1) // 2] if formed else None


def _draw_arena(ax, arena) -> None:
    from matplotlib.patches import Circle, Polygon, Rectangle

    ax.add_patch(Rectangle((0, 0), arena.width, arena.height, facecolor="#fafafa",
                           edgecolor="#282828", linewidth=2, zorder=0))
    if arena.nest is not None:
        ax.add_patch(Polygon(arena.nest, closed=True, facecolor="#aad2fa", edgecolor="none", zorder=1))
    for patch in arena.floor:
        ax.add_patch(Polygon(patch.shape.vertices, closed=True,
                             facecolor=tuple(v / 255 for v in patch.rgb), edgecolor="none", zorder=1))
    for o in arena.obstacles:
        ax.add_patch(Polygon(o, closed=True, facecolor="#969696", edgecolor="#5a5a5a", zorder=2))
    for xy, _ in arena.lights:
        ax.add_patch(Circle(xy, 0.08, facecolor="#ffdc00", edgecolor="#c88c00", zorder=6))
    if arena.goal is not None:
        ax.add_patch(Circle(arena.goal, 0.30, facecolor="none", edgecolor="#ffbedc", zorder=6))
        ax.add_patch(Circle(arena.goal, 0.09, facecolor="#ff5fa0", edgecolor="none", zorder=6))
    ax.set_xlim(-0.05, arena.width + 0.05)
    ax.set_ylim(-0.05, arena.height + 0.05)
    ax.set_aspect("equal")
    ax.set_axis_off()


def _line(ax, points, **kw):
    if points:
        xs, ys = zip(*points, strict=True)
        ax.plot(xs, ys, **kw)


def paths_figure(rows: list[dict], plan, path: Path, robots: int | None = None) -> Path:
    """Fig. 7: one panel per arena with A* (red), each behaviour's median-trial path."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from runtime.sim.arena import load_arena

    n = robots or comparison_robots(plan)
    colours = _colours(plan)
    k = len(plan.arenas)
    ncols = 2 if k > 1 else 1
    nrows = math.ceil(k / ncols)
    fig = Figure(figsize=(6.4 * ncols, 3.6 * nrows + 0.6), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    by = cells(rows)
    for ax, a in zip(axes, plan.arenas, strict=False):
        arena = load_arena(a.ref)
        _draw_arena(ax, arena)
        _line(ax, a.geodesic_points, color="0.45", linestyle="--", linewidth=0.9, zorder=3)
        _line(ax, a.astar_points, color=ASTAR_COLOUR, linewidth=2.0, zorder=4)
        notes = [f"A* {a.astar_m:.2f} m" if a.astar_m is not None else "no goal"]
        for i, b in enumerate(plan.behaviors):
            r = median_trial(by.get((b.id, a.id, n), []))
            if r is None:
                notes.append(f"{_label(plan, b.id)} –")
                continue
            # earlier behaviours drawn wider, so a path another one repeats still shows
            _line(ax, r["path"], color=colours[b.id], linewidth=max(1.5, 3.4 - 1.0 * i), marker="o",
                  markersize=max(3.0, 5.0 - 1.0 * i), zorder=5 + i)
            notes.append(f"{_label(plan, b.id)} {r['path_length_m']:.2f} m")
        ax.set_title(f"{a.id}: " + ", ".join(notes), fontsize=9)
    for ax in axes[k:]:
        ax.set_visible(False)
    handles = [Line2D([], [], color=ASTAR_COLOUR, linewidth=2, label="A*"),
               Line2D([], [], color="0.45", linestyle="--", label="geodesic")]
    handles += [Line2D([], [], color=colours[b.id], linewidth=2, marker="o", markersize=3.5,
                       label=f"{_label(plan, b.id)} (median trial)") for b in plan.behaviors]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    fig.suptitle(f"Formed paths, {n} robots", fontsize=11)
    fig.savefig(path, dpi=110)
    return path


def box_figure(rows: list[dict], plan, path: Path, value: str, ylabel: str, title: str,
               reference=None) -> Path:
    """Box plots of ``value`` over formed trials (a row's key), or over every trial where it is
    defined (a function of the row): per arena (x), per behaviour (boxes), one panel per swarm
    size. ``reference(arena_info)`` draws a red tick per arena (e.g. A*)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    colours = _colours(plan)
    robots = plan.spec.robots
    nb = len(plan.behaviors)
    fig = Figure(figsize=(max(6.0, 1.1 * len(plan.arenas) * max(1, nb) / 1.6), 2.9 * len(robots) + 0.6),
                 layout="constrained")
    axes = fig.subplots(len(robots), 1, squeeze=False).ravel()
    by = cells(rows)
    width = 0.8 / max(1, nb)
    for ax, n in zip(axes, robots, strict=True):
        anything = False
        for bi, b in enumerate(plan.behaviors):
            for ai, a in enumerate(plan.arenas):
                group = by.get((b.id, a.id, n), [])
                vals = [value(r) for r in group] if callable(value) else \
                    [r[value] for r in group if r["formed"] and r[value] is not None]
                vals = [v for v in vals if v is not None]
                if not vals:
                    continue
                anything = True
                pos = ai + (bi - (nb - 1) / 2) * width
                bp = ax.boxplot([vals], positions=[pos], widths=width * 0.85, patch_artist=True,
                                manage_ticks=False)
                for patch in bp["boxes"]:
                    patch.set_facecolor(colours[b.id])
                    patch.set_alpha(0.6)
                for med in bp["medians"]:
                    med.set_color("black")
        if reference is not None:
            for ai, a in enumerate(plan.arenas):
                ref = reference(a)
                if ref is not None:
                    ax.hlines(ref, ai - 0.45, ai + 0.45, colors=ASTAR_COLOUR, linewidth=1.2)
        if not anything:
            ax.text(0.5, 0.5, "no trials with a value" if callable(value) else "no formed trials",
                    transform=ax.transAxes, ha="center", va="center",
                    color="0.4")
        ax.set_xticks(range(len(plan.arenas)), [a.id for a in plan.arenas], fontsize=8)
        ax.set_xlim(-0.6, len(plan.arenas) - 0.4)
        ax.set_ylabel(ylabel)
        ax.set_title(f"{n} robots", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    handles = [Patch(facecolor=colours[b.id], alpha=0.6, label=_label(plan, b.id)) for b in plan.behaviors]
    if reference is not None:
        handles.append(Patch(facecolor=ASTAR_COLOUR, label="A*"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=110)
    return path


def write_figures(rows: list[dict], plan, folder: Path) -> list[Path]:
    """``paths.png``, ``box_formation_time.png``, ``box_path_ratio.png`` in ``folder``, and
    ``box_metric_<name>.png`` per declared metric (its last value, every trial)."""
    require_matplotlib()
    folder.mkdir(parents=True, exist_ok=True)
    per_metric = [
        box_figure(rows, plan, folder / f"box_metric_{name}.png",
                   lambda r, name=name: (r.get("metrics") or {}).get(name), name,
                   f"{name} at the end of each trial")
        for name in getattr(plan, "metric_names", [])]
    return per_metric + [
        paths_figure(rows, plan, folder / "paths.png"),
        box_figure(rows, plan, folder / "box_formation_time.png", "formation_tick",
                   "formation time (ticks)", "Formation time, formed trials"),
        box_figure(rows, plan, folder / "box_path_ratio.png", "path_ratio", "path / geodesic",
                   "Path length over the geodesic, formed trials (red: A*)",
                   reference=lambda a: a.astar_m / a.geodesic_m if a.geodesic_m else None),
    ]
