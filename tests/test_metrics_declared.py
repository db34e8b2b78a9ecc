"""Declared swarm metrics (runtime/sim/swarm_metrics.py): each built-in on hand-made swarms,
the declarations (spec tables, --metric texts), and a run's summary, trace and stop hook."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import runtime
from runtime.sim.swarm_metrics import (
    DeclaredMetrics,
    MetricError,
    SwarmView,
    aggregate,
    as_specs,
    largest_cluster,
    metric_spec,
    order_parameter,
    parse_length,
    parse_option,
)

TINY = """
behavior tiny "two states, one of them idle"
state Going initial "drives" {
  led green
  move diffuse
}
state Resting idle "stands" {
  led red
  move hold
}
transition rest "after a second": Going -> Resting when time_in_state > 1s
transition wake "not in these runs": Resting -> Going when time_in_state > 1000s
"""


def fake_world(position, heading=None, alive=None, items=None):
    position = np.asarray(position, dtype=np.float64)
    n = len(position)
    return SimpleNamespace(
        position=position, n=n,
        heading=np.zeros(n) if heading is None else np.asarray(heading, dtype=np.float64),
        alive=np.ones(n, bool) if alive is None else np.asarray(alive, bool), items=items,
        carrying=lambda: np.zeros(n, bool))


def fake_program(states=("A", "B"), variables=()):
    graph = SimpleNamespace(name="fake", variables=[SimpleNamespace(name=v) for v in variables])
    return SimpleNamespace(state_index={s: i for i, s in enumerate(states)}, graph=graph)


def evaluate(table: dict, world, state=None, active=None, variables=None, arena=None):
    program = fake_program(variables=tuple(variables or ()))
    dm = DeclaredMetrics(as_specs(table), program, arena or SimpleNamespace(name="a", items=()))
    run = SimpleNamespace(state=np.zeros(world.n, np.int16) if state is None else np.asarray(state),
                          vars=variables or {})
    act = np.ones(world.n, bool) if active is None else np.asarray(active, bool)
    return dm, dm.update(SwarmView(0, world, run, program, act))


# --------------------------------------------------------------------------- the built-ins


def test_largest_cluster_links_within_the_distance():
    # a chain 0-1-2 with 0.3 m links, a pair 3-4 0.29 m apart, a loner
    pts = [(0, 0), (0.3, 0), (0.6, 0), (5, 5), (5.29, 5), (9, 9)]
    assert largest_cluster(np.array(pts, float), 0.3) == 3
    assert largest_cluster(np.array(pts, float), 0.299) == 2
    assert largest_cluster(np.array(pts, float), 0.1) == 1
    assert largest_cluster(np.zeros((0, 2)), 0.3) == 0
    _, v = evaluate({"largest_cluster": {"within": "30cm"}}, fake_world(pts, alive=[1, 0, 1, 1, 1, 1]))
    assert v == {"largest_cluster": 2}  # robot 1 failed: the chain breaks


def test_nearest_neighbour_distances():
    pts = [(0, 0), (3, 0), (3, 4), (10, 0)]
    # nearest: 0 -> 1 (3), 1 -> 0 (3), 2 -> 1 (4), 3 -> 1 (7)
    _, v = evaluate({"mean_nn_distance": {}, "min_nn_distance": {}}, fake_world(pts))
    assert v["mean_nn_distance"] == pytest.approx((3 + 3 + 4 + 7) / 4)
    assert v["min_nn_distance"] == pytest.approx(3.0)
    _, v = evaluate({"min_nn_distance": {}}, fake_world([(0, 0)]))
    assert v["min_nn_distance"] is None


def test_order_parameter():
    assert order_parameter(np.zeros(5)) == pytest.approx(1.0)
    assert order_parameter(np.array([0.0, math.pi])) == pytest.approx(0.0, abs=1e-12)
    assert order_parameter(np.array([0.0, math.pi / 2])) == pytest.approx(math.sqrt(2) / 2)
    assert order_parameter(np.zeros(0)) is None
    _, v = evaluate({"order": {}}, fake_world([(0, 0)] * 3, heading=[0, math.pi / 2, math.pi],
                                             alive=[1, 1, 0]))
    assert v["order"] == pytest.approx(math.sqrt(2) / 2)


def test_in_state_and_active():
    w = fake_world([(0, 0)] * 4, alive=[1, 1, 1, 0])
    _, v = evaluate({"b": {"metric": "in_state", "state": "B"}, "ab": {"metric": "in_state", "state": ["A", "B"]},
                     "active": {}}, w, state=[0, 1, 1, 1], active=[1, 0, 1, 0])
    assert v == {"b": 2, "ab": 3, "active": 2}
    with pytest.raises(MetricError, match="has no state `C`"):
        evaluate({"c": {"metric": "in_state", "state": "C"}}, w)


def test_aggregates_of_a_function_and_of_a_variable():
    w = fake_world([(1, 0), (2, 0), (3, 0), (4, 0)], alive=[1, 1, 1, 0])
    fn = lambda view: view.world.position[:, 0] ** 2  # noqa: E731 - a plain numpy function
    dm, v = evaluate({"s": {"metric": "sum", "of": fn}, "m": {"metric": "mean", "of": fn},
                      "lo": {"metric": "min", "of": fn}, "hi": {"metric": "max", "of": fn},
                      "c": {"metric": "count", "of": lambda view: view.world.position[:, 0] > 1.5},
                      "mx": {"metric": "mean", "of": "x"}, "budget": {"metric": "max", "of": "budget"}},
                     w, variables={"budget": np.array([5.0, 7.0, 6.0, 99.0])})
    assert v == {"s": 14.0, "m": pytest.approx(14 / 3), "lo": 1.0, "hi": 9.0, "c": 2, "mx": 2.0,
                 "budget": 7.0}
    assert aggregate("mean", np.ones(2), np.zeros(2, bool)) is None
    assert aggregate("count", np.ones(2), np.zeros(2, bool)) == 0
    with pytest.raises(MetricError, match="neither a variable"):
        evaluate({"m": {"metric": "mean", "of": "nope"}}, w)


def test_energy_as_argos_foraging():
    items = SimpleNamespace(delivered=np.array([0, 0]), names=["food", "gem"], kind=np.zeros(0),
                            holder=np.zeros(0))
    w = fake_world([(0, 0)] * 3, items=items)
    program = fake_program()
    arena = SimpleNamespace(name="a", items=[SimpleNamespace(name="food"), SimpleNamespace(name="gem")])
    dm = DeclaredMetrics(as_specs({"energy": {}, "delivered": {}, "food": {"metric": "delivered", "kind": "food"},
                                   "cheap": {"metric": "energy", "per_item": 10, "per_active_tick": 0.5}}),
                         program, arena)
    run = SimpleNamespace(state=np.zeros(3, np.int16), vars={})
    # tick 0: 2 active; tick 1: 3 active, one food delivered; tick 2: 1 active, one gem more
    for active, delivered in (([1, 1, 0], [0, 0]), ([1, 1, 1], [1, 0]), ([0, 1, 0], [1, 1])):
        items.delivered = np.array(delivered)
        v = dm.update(SwarmView(0, w, run, program, np.array(active, bool)))
    assert v["energy"] == 1000 * 2 - (2 + 3 + 1)
    assert v["delivered"] == 2 and v["food"] == 1
    assert v["cheap"] == pytest.approx(10 * 2 - 0.5 * 6)
    assert dm.series()[:, 0].tolist() == [-2, 1000 - 5, 2000 - 6]
    assert dm.summary() == {"energy": 1994, "delivered": 2, "food": 1, "cheap": 17.0}


# --------------------------------------------------------------------------- declarations


def test_declarations_and_their_errors():
    assert parse_length("30cm", "w") == pytest.approx(0.3)
    assert parse_length(0.3, "w") == 0.3 and parse_length("300 mm", "w") == pytest.approx(0.3)
    for bad in ("-1cm", "far", True, "1e9m", float("nan")):
        with pytest.raises(MetricError):
            parse_length(bad, "w")
    s = parse_option("largest_cluster:30cm")
    assert (s.name, s.metric, s.args["within"]) == ("largest_cluster", "largest_cluster", pytest.approx(0.3))
    s = parse_option("resting=in_state:Resting,Sleeping")
    assert (s.name, s.args) == ("resting", {"state": ["Resting", "Sleeping"]})
    assert parse_option("energy").args == {"per_item": 1000.0, "per_active_tick": 1.0}
    with pytest.raises(MetricError, match="takes no argument"):
        parse_option("order:5")
    with pytest.raises(MetricError, match="no metric `clusters`"):
        parse_option("clusters:30cm")
    with pytest.raises(MetricError, match="needs `within`"):
        metric_spec("largest_cluster", {})
    with pytest.raises(MetricError, match="no argument `radius`"):
        metric_spec("largest_cluster", {"radius": "1m"})
    with pytest.raises(MetricError, match="to name one yourself"):
        metric_spec("my_cluster", {"within": "1m"})
    with pytest.raises(MetricError, match="declared twice"):
        as_specs(["order", "order"])
    assert [s.name for s in as_specs({"c30": {"metric": "largest_cluster", "within": 0.3}, "order": {}})] \
        == ["c30", "order"]


# --------------------------------------------------------------------------- in a run


def test_a_run_declares_metrics_stops_on_them_and_traces_them(tmp_path):
    seen = []

    def stop(view):
        seen.append(view.metrics["resting"])
        return view.metrics["resting"] >= 3

    run = runtime.simulate(TINY, "aggregation", robots=5, seed=2, max_ticks=200, trace=True,
                           metrics={"resting": {"metric": "in_state", "state": "Resting"},
                                    "order": {}, "largest_cluster": {"within": "3m"},
                                    "energy": {}},
                           stop=stop, record={"resting": lambda v: v.run.state == 1,
                                              "x": lambda v: v.world.position[:, 0]})
    s = run.summary
    assert "formed" not in s and "path" not in s  # no goal, no path keys
    assert "items" not in s
    assert s["ticks"] == 12  # the stop hook ended it: every robot rested after 1 s (tick 11)
    assert s["metrics"]["resting"] == 5 and seen[-1] == 5 and max(seen[:-1]) < 3
    assert s["metrics"]["energy"] == -5 * 11  # 5 robots active for ticks 0..10
    assert 0 <= s["metrics"]["order"] <= 1
    tr = run.trace
    assert tr.meta["metrics"] == ["resting", "order", "largest_cluster", "energy"]
    assert tr.metrics.shape == (12, 4) and tr.metrics[-1, 0] == 5 and tr.metrics[0, 0] == 0
    assert tr.extra["resting"].dtype == np.bool_ and tr.extra["x"].dtype == np.float32
    assert tr.extra["resting"][-1].all() and not tr.extra["resting"][0].any()
    path = tmp_path / "t.npz"
    tr.save(path)
    back = runtime.load_trace(path)
    assert back.metrics.tobytes() == tr.metrics.tobytes()
    assert back.extra["x"].tobytes() == tr.extra["x"].tobytes()
    assert json.loads(json.dumps(s)) == s


def test_no_declarations_no_new_keys():
    run = runtime.simulate(TINY, "open1", robots=3, seed=1, max_ticks=5, trace=True)
    assert "metrics" not in run.summary and "items" not in run.summary
    assert "formed" not in run.summary  # no `path` state: no path to report, even with a goal
    tr = run.trace
    assert tr.metrics is None and tr.item_position is None and tr.extra == {}
    assert not {"metrics", "items", "extra"} & set(tr.meta)
