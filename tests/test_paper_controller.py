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


# An obstacle arena small enough that a seeded run forms its path quickly whatever the machine:
# a box between nest and goal (6 m x 3 m, 50 robots: the paper's density). In the eight 8 m x 4 m
# arenas with obstacles paths form in only some trials, and runs are chaotic (numpy's SIMD paths
# differ between CPUs), so none of their seeds makes a test that holds on every machine. Both
# controllers formed a path here with each of seeds 1-4 (the 12,000-tick cap below).
BOX = {
    "name": "box", "description": "a box between nest and goal", "size": [6.0, 3.0],
    "goal": [5.0, 1.5], "nest": {"rect": [0.2, 0.3, 1.4, 2.7]},
    "light": {"position": [0.8, 1.5], "intensity": 3.0},
    "obstacle": [{"rect": [2.7, 0.9, 3.3, 2.1]}],
}


@pytest.mark.slow
@pytest.mark.parametrize("behavior", [SUBGOAL, TA])
def test_a_seeded_run_forms_a_path_around_an_obstacle(behavior):
    import shapely

    from runtime.arena import arena_from_dict
    from runtime.paths import geodesic_path

    arena = arena_from_dict(BOX)
    result = simulate(load(behavior).graph, arena, 50, seed=1, max_ticks=12000)
    s = result.summary()
    assert s["formed"], s
    assert s["path_length_m"] < 1.25 * geodesic_path(arena).length
    # The chain goes round the box: every link is clear of it.
    links = shapely.linestrings([s["path"][k:k + 2] for k in range(len(s["path"]) - 1)])
    assert not shapely.intersects(links, arena.obstacle_union()).any()
