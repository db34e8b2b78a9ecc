"""Plots of a run (the ``plots`` extra: matplotlib).

:func:`plot_states` draws two panels sharing the time axis: on top the robots per state over
time, a stacked area in each state's colour (its most frequent LED in the trace; white states get
a grey edge, a state sharing its colour with an earlier one is hatched, failed robots are a grey
band on top); below, the transitions fired per label, counted in time bins. A dashed line marks
the path's formation tick, if it formed. The title names the behaviour, arena, seed and robots.
A trace with declared metrics (``meta.metrics``) gets one more panel per metric below (at most
``MAX_METRIC_PANELS``), its value over time, labelled with its name and last value; the figure
grows by ``METRIC_PANEL_INCHES`` a panel unless a size is given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from runtime.sim.trace import Trace
from runtime.view.frames import (
    DEAD_FILL,
    MissingExtraError,
    as_trace,
    formed_path,
    label_transitions,
    state_colours,
    state_rgb,
)

WHITE_EDGE = "#8c8c8c"
MAX_METRIC_PANELS = 8
METRIC_PANEL_INCHES = 1.4
METRIC_COLOUR = "#1f3a93"
LABEL_CYCLE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
               "#7f7f7f", "#bcbd22", "#17becf"]


def _mpl():
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtraError("plotting needs matplotlib, which is not installed: "
                                "pip install 'fsmlang[plots]'") from None
    return Figure, FigureCanvasAgg


def _rgb01(c) -> tuple[float, float, float]:
    return tuple(v / 255 for v in c)


def _is_light(c) -> bool:
    return sum(c) > 3 * 235


def _sources(text: str) -> str:
    """A transition's sources for a one-line legend entry: the first, and how many more."""
    names = [n.strip() for n in text.split(",")]
    return names[0] if len(names) == 1 else f"{names[0]} +{len(names) - 1}"


def _wrap(names: list[str], width: int = 28) -> str:
    lines, cur = [], ""
    for n in names:
        add = (", " if cur else "") + n
        if cur and len(cur) + len(add) > width:
            lines.append(cur + ",")
            cur = n
        else:
            cur += add
    return "\n".join(lines + [cur])


def state_series(trace: Trace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(seconds, counts (T, S), failed (T,))``: alive robots per state and failed robots at
    every record."""
    n_states = len(trace.meta["states"])
    T = len(trace.tick)
    st = trace.state.astype(np.int64)
    alive = trace.alive
    ok = alive & (st >= 0) & (st < n_states)
    rows = np.broadcast_to(np.arange(T)[:, None], st.shape)
    counts = np.zeros((T, n_states), dtype=np.int64)
    np.add.at(counts, (rows[ok], st[ok]), 1)
    secs = np.asarray(trace.tick, dtype=np.float64) * float(trace.meta.get("tick_seconds", 0.1))
    return secs, counts, (~alive).sum(axis=1)


def firing_bins(trace: Trace, bins: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(edges_seconds (B+1,), counts (B, L))``: transitions fired per label in ``bins`` equal
    time bins (default: about one bin per 2 % of the run, at least one tick wide)."""
    labels = list(trace.meta.get("labels", []))
    ts = float(trace.meta.get("tick_seconds", 0.1))
    ticks = np.asarray(trace.tick, dtype=np.int64)
    t0, t1 = int(ticks[0]), int(ticks[-1]) + 1
    if bins is None:
        bins = max(1, min(50, t1 - t0))
    edges_t = np.linspace(t0, t1, int(bins) + 1)
    fired = np.asarray(trace.fired, dtype=np.int64)
    r, c = np.nonzero((fired >= 0) & (fired < len(labels)))
    b = np.clip(np.searchsorted(edges_t, ticks[r], side="right") - 1, 0, int(bins) - 1)
    counts = np.zeros((int(bins), max(1, len(labels))), dtype=np.int64)
    np.add.at(counts, (b, fired[r, c]), 1)
    return edges_t * ts, counts[:, : len(labels)]


def metric_series(trace: Trace) -> tuple[np.ndarray, list[str], np.ndarray]:
    """``(seconds (T,), names, values (T, K))`` of the trace's declared metrics (K = 0 without)."""
    names = list(trace.meta.get("metrics") or [])
    secs = np.asarray(trace.tick, dtype=np.float64) * float(trace.meta.get("tick_seconds", 0.1))
    if trace.metrics is None or not names:
        return secs, [], np.zeros((len(secs), 0))
    return secs, names, np.asarray(trace.metrics, dtype=np.float64)


def state_figure(trace: Trace | str | Path, size: tuple[float, float] | None = None,
                 dpi: float = 100.0, bins: int | None = None, title: str | None = None):
    """The matplotlib ``Figure`` that :func:`plot_states` saves (``fig.axes[0]`` is the state
    panel, ``fig.axes[1]`` the transitions panel, then one panel per declared metric). No
    pyplot, no global state. ``size`` (inches): default 10 x 6, taller by
    ``METRIC_PANEL_INCHES`` per metric panel."""
    Figure, FigureCanvasAgg = _mpl()
    tr = as_trace(trace)
    m_secs, m_names, m_values = metric_series(tr)
    m_names = m_names[:MAX_METRIC_PANELS]
    if size is None:
        size = (10.0, 6.0 + METRIC_PANEL_INCHES * len(m_names))
    meta = tr.meta
    states = list(meta["states"])
    labels = list(meta.get("labels", []))
    secs, counts, failed = state_series(tr)
    cnames = state_colours(tr)
    path, formation_tick = formed_path(tr)
    ts = float(meta.get("tick_seconds", 0.1))

    fig = Figure(figsize=size, dpi=dpi)
    FigureCanvasAgg(fig)
    k = len(m_names)
    inches = float(size[1])
    gs = fig.add_gridspec(2 + k, 1, height_ratios=[3, 2] + [1.4] * k, hspace=0.12 if not k else 0.18,
                          left=0.07, right=0.74, top=1 - 0.6 / inches if k else 0.90,
                          bottom=0.54 / inches if k else 0.09)
    ax = fig.add_subplot(gs[0])
    bx = fig.add_subplot(gs[1], sharex=ax)
    mxs = [fig.add_subplot(gs[2 + i], sharex=ax) for i in range(k)]

    # -- top: robots per state, stacked -----------------------------------------------------
    seen_colours: dict[tuple, int] = {}
    layers, handles = [], []
    from matplotlib.patches import Patch

    unseen = []
    for i, name in enumerate(states):
        if cnames[i] is None:
            unseen.append(name)
            continue
        rgb = state_rgb(cnames[i])
        dup = seen_colours.get(rgb, 0)
        seen_colours[rgb] = dup + 1
        hatch = [None, "///", "\\\\\\", "xxx", "..."][min(dup, 4)]
        edge = WHITE_EDGE if _is_light(rgb) else _rgb01(rgb)
        hatch_colour = WHITE_EDGE if (sum(rgb) > 380) else "#ffffff"
        layers.append((counts[:, i], _rgb01(rgb), edge, hatch, hatch_colour, name))
    if failed.any():
        layers.append((failed, _rgb01(DEAD_FILL), "#6e6e6e", "xx", "#6e6e6e", "failed"))
    base = np.zeros(len(secs), dtype=np.float64)
    for values, face, edge, hatch, hcol, label in layers:
        top = base + values
        poly = ax.fill_between(secs, base, top, step="post" if len(secs) < 3 else None,
                               facecolor=face, edgecolor=edge, linewidth=0.8, hatch=hatch)
        if hatch and hasattr(poly, "set_hatchcolor"):  # matplotlib >= 3.10
            poly.set_hatchcolor(hcol)
        handles.append(Patch(facecolor=face, edgecolor=edge if edge != face else "#3c3c3c",
                             hatch=hatch, linewidth=0.8, label=label))
        base = top
    if unseen:
        handles.append(Patch(facecolor="none", edgecolor="none",
                             label="not entered:\n" + _wrap(unseen)))
    n_robots = tr.position.shape[1]
    ax.set_ylim(0, max(1, n_robots))
    # one record, or a fuzzed trace's ticks too large for a tick to show: a span matplotlib keeps
    span = max(abs(ts), 1e-6 * max(1.0, abs(float(secs[0]))))
    ax.set_xlim(secs[0], secs[-1] if secs[-1] > secs[0] else secs[0] + span)
    ax.set_ylabel("robots")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
              title="state (LED colour)", fontsize=9, title_fontsize=9)
    ax.tick_params(labelbottom=False)
    ax.margins(x=0)

    # -- bottom: transitions fired ---------------------------------------------------------
    edges, fb = firing_bins(tr, bins)
    trans = label_transitions(tr)
    any_fired = False
    width_s = edges[1] - edges[0] if len(edges) > 1 else ts
    for j, lab in enumerate(labels):
        if not fb[:, j].any():
            continue
        any_fired = True
        desc = f"{lab}: {_sources(trans[j][0])} \u2192 {trans[j][1]}" if trans[j] else lab
        bx.stairs(fb[:, j], edges, color=LABEL_CYCLE[j % len(LABEL_CYCLE)], linewidth=1.6,
                  label=desc, baseline=None)
    if any_fired:
        bx.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=9,
                  title="transition", title_fontsize=9)
    else:
        bx.text(0.5, 0.5, "no transitions fired", transform=bx.transAxes, ha="center",
                va="center", color="#777777")
    bx.set_ylim(bottom=0)
    bx.set_ylabel(f"fired per {width_s:.3g} s")
    # -- below: the declared metrics, one panel each ------------------------------------------
    for i, (mx, name) in enumerate(zip(mxs, m_names, strict=True)):
        v = m_values[:, i]
        mx.plot(m_secs, v, color=METRIC_COLOUR, linewidth=1.4,
                drawstyle="steps-post" if len(m_secs) < 3 else "default")
        last = v[np.isfinite(v)]
        shown = "undefined" if not len(last) else (
            f"{last[-1]:.0f}" if float(last[-1]).is_integer() else f"{last[-1]:.3g}")
        mx.text(1.01, 0.5, f"{name}\nlast: {shown}", transform=mx.transAxes, va="center",
                ha="left", fontsize=9)
        mx.set_ylabel(name if len(name) <= 12 else name[:11] + "\u2026", fontsize=9)
        mx.grid(True, alpha=0.3)
    for a in [bx, *mxs][:-1]:
        a.tick_params(labelbottom=False)
    [bx, *mxs][-1].set_xlabel("time (s)")

    if path and formation_tick is not None:
        for a in (ax, bx, *mxs):
            a.axvline(formation_tick * ts, color="#00552e", linestyle="--", linewidth=1.2)
        ax.annotate("path formed", (formation_tick * ts, n_robots), xytext=(3, -12),
                    textcoords="offset points", color="#00552e", fontsize=9)

    if title is None:
        s = meta.get("summary") or {}
        outcome = (f"path formed at {formation_tick * ts:.1f} s, {s.get('path_length_m') or 0:.2f} m"
                   if path and formation_tick is not None else "no path formed")
        if "formed" not in s and "summary" in meta:  # an arena without a goal: no path to form
            items = s.get("items") or {}
            outcome = ", ".join(f"{c.get('delivered', 0)} {name} delivered" for name, c in items.items()) \
                or f"{s.get('ticks', len(secs))} ticks"
        title = (f"{meta.get('behavior', '?')} on {meta.get('arena', '?')}, seed "
                 f"{meta.get('seed', '?')}, {n_robots} robots: {outcome}")
    fig.suptitle(title, fontsize=12, x=0.07, ha="left", y=0.965)
    return fig


def plot_states(trace: Trace | str | Path, out_png: str | Path,
                size: tuple[float, float] | None = None, dpi: float = 100.0,
                bins: int | None = None, title: str | None = None) -> Path:
    """Write the states-and-transitions figure of ``trace`` to ``out_png`` (``size`` inches at
    ``dpi``: 1000 x 600 px by default, taller with declared metrics). Raises
    :class:`MissingExtraError` without matplotlib."""
    fig = state_figure(trace, size, dpi, bins, title)
    fig.savefig(out_png, format="png", dpi=dpi)
    return Path(out_png)
