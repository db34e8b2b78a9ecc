"""Three classic swarm controllers written with the language alone (tests/controllers/):
aggregation by neighbour count, dispersion and pulse-coupled synchronisation. Each checks clean
and runs; what it is for is measured on the run's trace."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import runtime
from fsmlang.builder import load

HERE = Path(__file__).resolve().parent / "controllers"
SCATTERED = str(HERE / "scattered.toml")  # a 4 m square, robots anywhere in it
CONTROLLERS = sorted(HERE.glob("*.fsm"))


def _distances(points: np.ndarray) -> np.ndarray:
    d = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return d


@pytest.mark.parametrize("path", CONTROLLERS, ids=[p.stem for p in CONTROLLERS])
def test_the_controllers_check_clean(path):
    compiled = load(str(path))
    assert compiled.ok and not compiled.diagnostics, [d.message for d in compiled.diagnostics]


def test_dispersion_ends_once_no_robot_has_another_within_spacing():
    run = runtime.simulate(HERE / "dispersion.fsm", "open1", robots=10, seed=1, max_ticks=2000,
                           trace=True, trace_every=1)
    assert run.summary["ticks"] < 2000  # its `stop when` ended it, not the cap
    nearest = _distances(run.trace.position[-1].astype(np.float64)).min(axis=1)
    start = _distances(run.trace.position[0].astype(np.float64)).min(axis=1)
    # every robot hears none within 60 cm: the range-and-bearing range, within the sensor's
    # noise-free geometry (centre to centre)
    assert nearest.min() > 0.6 and start.mean() < 0.6


def test_aggregation_rests_robots_among_neighbours():
    run = runtime.simulate(HERE / "aggregation.fsm", SCATTERED, robots=30, seed=2, max_ticks=400,
                           trace=True, trace_every=100)
    trace = run.trace
    near = (_distances(trace.position[-1].astype(np.float64)) < 0.3).sum(axis=1)
    resting = trace.state[-1] == trace.meta["states"].index("Resting")
    assert resting.any() and (~resting).any()
    assert near[resting].mean() > near[~resting].mean() + 0.5  # they stopped where robots are


@pytest.mark.slow
def test_aggregation_grows_clusters_from_a_scattered_start():
    from scipy.sparse.csgraph import connected_components

    run = runtime.simulate(HERE / "aggregation.fsm", SCATTERED, robots=40, seed=1, max_ticks=3000,
                           trace=True, trace_every=100)

    def largest(points):
        _, labels = connected_components(_distances(points.astype(np.float64)) < 0.3)
        return np.bincount(labels).max()

    assert largest(run.trace.position[-1]) >= 2 * largest(run.trace.position[0])


def test_pulse_coupled_clocks_end_up_flashing_together():
    run = runtime.simulate(HERE / "synchronisation.fsm", "open1", robots=12, seed=1, max_ticks=1300,
                           trace=True, trace_every=1)
    assert run.summary["ticks"] == 1201  # `stop when time >= 30 * period`: tick 1200 is at 120 s
    fire = run.trace.meta["labels"].index("fire")
    flashes = (run.trace.fired == fire).sum(axis=1)  # robots starting a flash, tick by tick
    first, last = flashes[:40], flashes[-40:]  # the first and the last period (4 s)
    assert np.count_nonzero(first) >= 8  # at first they flash at different ticks
    assert last.max() >= 10  # at the end nearly all of them flash in the same tick
