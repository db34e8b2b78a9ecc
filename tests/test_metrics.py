"""The run's metrics (runtime.sim.metrics): the path chain, formation and settling."""

import numpy as np
import pytest
import shapely

from runtime.sim.metrics import Metrics, chain

NEST, GOAL = (0.0, 0.0), (2.7, 0.0)


def _metrics(**kw) -> Metrics:
    return Metrics(n=4, tick_seconds=0.1, link_range=1.0, nest=NEST, goal=GOAL, obstacles=None,
                   hold_ticks=5, **kw)


def _line(jitter: float = 0.0) -> np.ndarray:
    """Two robots on the nest-goal line (links of 0.9 m), pushed ``jitter`` off it, and two far
    off it."""
    return np.array([[0.9, jitter], [1.8, -jitter], [0.0, 3.0], [3.0, 3.0]])


ON = np.array([True, True, False, False])


def test_chain_needs_every_link_within_range_and_in_sight():
    length, route = chain(_line()[:2], NEST, GOAL, 1.0, None)
    assert length == pytest.approx(2.7)
    assert route == [NEST, (0.9, 0.0), (1.8, 0.0), GOAL]
    assert chain(_line()[:1], NEST, GOAL, 1.0, None) is None  # a 1.8 m gap
    wall = shapely.box(1.3, -1.0, 1.4, 1.0)
    assert chain(_line()[:2], NEST, GOAL, 1.0, wall) is None  # the middle link is blocked


def test_the_quick_refusal_of_a_chain_agrees_with_the_full_search(monkeypatch):
    """chain() turns away scenes with no robot in range of the nest or of the goal before it
    searches; on random scenes (links at exactly the range included) it answers as the search."""
    import runtime.sim.metrics as metrics_module

    rng = np.random.default_rng(4)
    wall = shapely.box(1.3, -0.2, 1.4, 0.2)
    scenes = []
    for _ in range(300):
        k = int(rng.integers(1, 7))
        pts = rng.uniform((-0.3, -0.4), (3.0, 0.4), (k, 2))
        if rng.random() < 0.5:  # a chain-like line from nest to goal, some links too long
            xs = np.arange(1, k + 1) * 2.7 / (k + 1) + rng.uniform(-0.15, 0.15, k)
            pts = np.column_stack([xs, rng.uniform(-0.3, 0.3, k)])
        if rng.random() < 0.3:  # a robot exactly one range from the nest
            a = rng.uniform(-1.0, 1.0)
            pts[0] = np.asarray(NEST) + [np.cos(a), np.sin(a)]
        scenes.append((pts, None if rng.random() < 0.5 else wall))
    quick = [chain(p, NEST, GOAL, 1.0, w) for p, w in scenes]
    monkeypatch.setattr(metrics_module, "no_end_links", lambda *a: False)
    full = [chain(p, NEST, GOAL, 1.0, w) for p, w in scenes]  # the search alone
    assert quick == full
    assert sum(q is None for q in quick) > 50 and sum(q is not None for q in quick) > 50


def test_formation_needs_the_path_for_hold_ticks():
    mt = _metrics()
    for tick in range(4):
        mt.update(tick, _line(), ON, ON)
    assert not mt.formed
    mt.update(4, _line(), np.zeros(4, bool), ON)  # broken: the streak starts again
    for tick in range(5, 10):
        mt.update(tick, _line(), ON, ON)
    assert mt.formation_tick == 5
    assert mt.active_robot_seconds == pytest.approx(10 * 2 * 0.1)
    assert mt.engaged_robots == 2


def test_a_still_path_settles_after_settle_ticks():
    mt = _metrics(settle_ticks=10)
    for tick in range(40):
        mt.update(tick, _line(), ON, ON)
    assert mt.formation_tick == 0 and mt.settled_tick == 4 + 10 + 1


def test_a_jostled_path_settles_at_the_limit():
    mt = _metrics(settle_ticks=10, settle_limit=100)
    rng = np.random.default_rng(1)
    for tick in range(300):
        mt.update(tick, _line(rng.uniform(0.0, 0.2)), ON, ON)  # its length moves by centimetres
        if mt.settled:
            break
    assert mt.formation_tick == 0 and mt.settled_tick == 100


def test_a_path_broken_after_formation_still_stops_at_the_limit():
    mt = _metrics(settle_ticks=10, settle_limit=100)
    for tick in range(5):
        mt.update(tick, _line(), ON, ON)
    assert mt.formed and mt.intact
    broken = np.array([True, False, False, False])  # the second link is gone for good
    for tick in range(5, 300):
        mt.update(tick, _line(), broken, ON)
        if mt.settled:
            break
    assert mt.settled_tick == 100 and not mt.intact
    assert mt.path_length == pytest.approx(2.7)  # the last path found is the one reported
