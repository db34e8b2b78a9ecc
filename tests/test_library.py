"""The library of classic controllers (behaviors/library/): each checks clean, has its arena and
its page, and, run as its page says, shows the behaviour it is known for. The slow tests measure
that from the run's trace (positions, headings, states, items), not from the controller's own
metrics or stop rule, which they only cross-check."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import runtime
from fsmlang import load
from fsmlang.format import format_text

ROOT = Path(__file__).resolve().parent.parent
LIBRARY = sorted((ROOT / "behaviors" / "library").glob("*.fsm"))
DOCS = ROOT / "docs" / "library"


def test_the_library_is_there():
    assert {p.stem for p in LIBRARY} >= {"foraging", "aggregation", "dispersion", "flocking", "perception"}


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.stem)
def test_each_controller_checks_clean_and_is_formatted(path):
    text = path.read_text()
    graph = load(path)  # raises with the diagnostics on an error
    assert graph.states
    from fsmlang.builder import load as build

    assert build(str(path), text).diagnostics == []  # not even a warning
    assert format_text(text) == text


@pytest.mark.parametrize("path", LIBRARY, ids=lambda p: p.stem)
def test_each_controller_has_a_page_with_a_picture_and_its_command(path):
    page = DOCS / f"{path.stem}.md"
    assert page.is_file(), f"{page} is missing"
    text = page.read_text()
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert pictures, f"{page} shows no picture"
    for picture in pictures:
        assert (page.parent / picture).is_file(), picture
    assert f"behaviors/library/{path.name}" in text  # the command that runs it
    arena = re.search(r"--arena (\w+)", text)
    assert arena and (ROOT / "arenas" / f"{arena.group(1)}.toml").is_file()
    assert str(path.relative_to(ROOT)) in (DOCS / "README.md").read_text()


# ---- the behaviours emerge ----------------------------------------------------------------------


def _run(name: str, arena: str, robots: int, seed: int, max_ticks: int):
    run = runtime.simulate(ROOT / "behaviors" / "library" / f"{name}.fsm", arena, robots=robots, seed=seed,
                           max_ticks=max_ticks, trace=True)
    return run.summary, run.trace


def _largest_cluster(xy: np.ndarray, within: float) -> int:
    pairs = cKDTree(xy).query_pairs(within, output_type="ndarray")
    from scipy.sparse import coo_matrix

    n = len(xy)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return int(np.bincount(labels).max())


def _nearest(xy: np.ndarray) -> np.ndarray:
    distance, _ = cKDTree(xy).query(xy, k=2)
    return distance[:, 1]


def _order(heading: np.ndarray) -> float:
    return float(np.hypot(np.cos(heading).mean(), np.sin(heading).mean()))


@pytest.mark.slow
def test_foraging_brings_food_home_and_rests_more_when_food_is_scarce():
    summary, trace = _run("foraging", "foraging", 20, 123, 6000)
    scarce_summary, scarce = _run("foraging", "foraging_scarce", 20, 123, 6000)
    resting = trace.meta["states"].index("Resting")
    for s, t in ((summary, trace), (scarce_summary, scarce)):
        # Items reach the nest: each time a robot lets its item go, it stands in the nest
        # (x < 1 m), read from the trace's holders and positions.
        before, after = t.item_holder[:-1], t.item_holder[1:]
        let_go = (before >= 0) & (after != before)
        tick, item = np.nonzero(let_go)
        in_nest = t.position[tick + 1, before[tick, item], 0] < 1.0
        assert in_nest.all()  # ARGoS's loop functions drop food in the nest only
        assert s["items"]["food"]["delivered"] == len(tick) > 0
        # ARGoS's energy: +1000 an item, -1 a robot-tick out of Resting, from the trace's states.
        active_ticks = int(((t.state != resting) & t.alive).sum())
        assert s["metrics"]["energy"] == 1000 * len(tick) - active_ticks
    assert summary["items"]["food"]["delivered"] >= 40  # 15 disks: a steady flow home
    assert summary["items"]["food"]["delivered"] > 3 * scarce_summary["items"]["food"]["delivered"]
    # The adaptation: with 3 disks instead of 15 the swarm spends far more of its time resting.
    half = len(trace.tick) // 2
    share = float((trace.state[half:] == resting).mean())
    scarce_share = float((scarce.state[half:] == resting).mean())
    assert scarce_share > share + 0.3, (share, scarce_share)


@pytest.mark.slow
def test_aggregation_gathers_half_the_swarm_in_one_cluster():
    summary, trace = _run("aggregation", "aggregation", 30, 1, 9000)
    near = 0.30  # the controller's cluster_gap
    first = _largest_cluster(trace.position[0], near)
    last = _largest_cluster(trace.position[-1], near)
    assert first <= 5 and last >= 15, (first, last)
    assert summary["ticks"] < 9000  # its stop rule (half the swarm clustered) ended the run
    assert summary["metrics"]["clustered"] == last


@pytest.mark.slow
def test_dispersion_spreads_the_swarm_to_its_spacing():
    summary, trace = _run("dispersion", "dispersion", 30, 1, 3000)
    spacing = 0.60
    assert _nearest(trace.position[0]).min() < spacing / 2  # packed at the start
    final = _nearest(trace.position[-1])
    assert final.min() >= spacing, final.min()
    assert summary["ticks"] < 3000 and summary["metrics"]["closest"] == pytest.approx(final.min(), abs=1e-4)


@pytest.mark.slow
def test_flocking_aligns_the_headings():
    summary, trace = _run("flocking", "flocking", 30, 1, 600)
    assert _order(trace.heading[0]) < 0.5  # random headings at the start
    settled = [_order(h) for h in trace.heading[-100:]]  # the last 10 s
    assert min(settled) >= 0.9, min(settled)
    assert _largest_cluster(trace.position[-1], 1.0) == 30  # one flock, not several
    assert summary["metrics"]["polarisation"] == pytest.approx(settled[-1], abs=1e-4)


@pytest.mark.slow
def test_collective_perception_finds_the_colour_that_covers_more():
    summary, trace = _run("perception", "perception", 30, 1, 6000)
    opinion = trace.extra["opinion"]  # recorded: 0 white_tiles, 1 black_tiles (its enum)
    black = 1
    assert 0.3 <= float((opinion[0] == black).mean()) <= 0.7  # a random start
    final = float((opinion[-1] == black).mean())
    assert final >= 0.9, final  # black covers 66 % of the floor
