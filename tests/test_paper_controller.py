"""The paper's controllers in the simulator: scenario tests (slow; CI runs them)."""

import numpy as np
import pytest

from fsmlang import palette
from fsmlang.builder import load
from runtime import primitives
from runtime.arena import load_arena
from runtime.interpreter import Program
from runtime.simulate import simulate
from runtime.world import World

TA = "behaviors/subgoal_task_allocation.fsm"
SUBGOAL = "behaviors/subgoal.fsm"


@pytest.mark.slow
def test_task_allocation_engages_n_robots_and_rests_the_others():
    graph = load(TA).graph
    program = Program(graph)
    n = 100
    world = World(load_arena("open1"), n, seed=1)
    ctx = primitives.Context(percepts=None, tick=0, seed=1, n=n, config=world.config)
    run = program.start(n, 1, ctx)
    labels = {label: i for i, label in enumerate(program.labels)}
    founder_state = program.state_index["GoalFounder"]
    percepts = world.sense(np.full(n, palette.OFF), run.payload())
    founder = None
    for _ in range(20000):
        wheels, leds, payload = run.step(percepts, world.alive)
        if founder is None and (run.state == founder_state).any():
            founder = int(np.flatnonzero(run.state == founder_state)[0])
        if founder is not None and run.vars["engaged_count"][founder] >= run.vars["needed"][founder] > 0:
            break
        percepts = world.step(wheels, leds, payload)
    assert founder is not None, "no robot found the goal"
    for _ in range(5):  # the last engaged robot hears its echo a tick later
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
    counts = run.transition_counts
    needed = int(run.vars["needed"][founder])
    assert counts[labels["j"]] == 1  # one goal founder
    assert needed >= 3  # n = s*t/v + delta, delta = 3
    assert counts[labels["m"]] == needed  # exactly the first n answering robots are engaged
    assert int(run.vars["engaged"].sum()) == needed
    # the others hear the termination and rest in the nest (l); no engaged robot rests by l
    # (engaged robots rest only once the path is formed, a)
    rested_by_l = np.zeros(n, bool)
    engaged_rested_by_l = np.zeros(n, bool)
    for _ in range(1500):
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
        by_l = run.fired == labels["l"]
        rested_by_l |= by_l
        engaged_rested_by_l |= by_l & run.vars["engaged"]
    resting = run.state == program.state_index["Resting"]
    assert resting.sum() >= 0.8 * (n - needed - 1)
    assert rested_by_l.sum() >= 0.5 * (n - needed - 1)
    assert not engaged_rested_by_l.any()


@pytest.mark.slow
@pytest.mark.parametrize("behavior", [SUBGOAL, TA])
def test_a_seeded_run_forms_a_path_in_an_open_arena(behavior):
    result = simulate(load(behavior).graph, load_arena("open1"), 100, seed=1, max_ticks=30000)
    s = result.summary()
    assert s["formed"], s
    assert s["path_length_m"] < 1.25 * 5.0  # the open1 geodesic is 5.0 m
