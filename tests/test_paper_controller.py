"""The paper's controllers in the simulator: scenario tests (the long ones marked slow; CI runs them all)."""

from dataclasses import replace

import numpy as np
import pytest
import shapely

import runtime
from fsmlang import palette
from fsmlang.builder import load
from runtime.sim import primitives
from runtime.sim.arena import arena_from_dict, load_arena
from runtime.sim.config import WorldConfig
from runtime.sim.interpreter import Program
from runtime.sim.simulate import simulate
from runtime.sim.world import World

TA = "behaviors/subgoal_task_allocation.fsm"
SUBGOAL = "behaviors/subgoal.fsm"


def _rewrote(run, *fields):
    """Fields written by a test rather than by an action: have the run encode them again."""
    for name in fields:
        run.versions[name] = run.versions.get(name, 0) + 1


def _swarm(behavior, n, seed, params=None, positions=None, headings=None, arena="open1", config=None):
    """A behaviour's program running in ``arena`` for ``n`` robots: (program, world, run,
    percepts of tick 0), stepped by hand as ``runtime.sim.simulate`` does."""
    program = Program(load(behavior).graph, params)
    config = replace(config or WorldConfig(), rab_bytes=program.message_size)  # as simulate() does
    arena = arena_from_dict(arena) if isinstance(arena, dict) else load_arena(arena)
    world = World(arena, n, seed=seed, positions=positions, headings=headings, config=config)
    ctx = primitives.Context(percepts=None, tick=0, seed=seed, n=n, config=world.config)
    run = program.start(n, seed, ctx)
    return program, world, run, world.sense(np.full(n, palette.OFF), run.payload())



@pytest.mark.slow
def test_task_allocation_engages_n_robots_and_rests_the_others():
    n = 100
    program, world, run, percepts = _swarm(TA, n, seed=1)
    labels = {label: i for i, label in enumerate(program.labels)}
    founder_state = program.state_index["GoalFounder"]
    founder = None
    rested_by_l = np.zeros(n, bool)  # deciding robots rest (l) as soon as they hear the termination
    engaged_rested_by_l = np.zeros(n, bool)

    def note_rests():
        by_l = run.fired == labels["l"]
        rested_by_l[by_l] = True
        engaged_rested_by_l[by_l & run.vars["engaged"]] = True

    for _ in range(20000):
        wheels, leds, payload = run.step(percepts, world.alive)
        note_rests()
        if founder is None and (run.state == founder_state).any():
            founder = int(np.flatnonzero(run.state == founder_state)[0])
        if founder is not None and run.vars["engaged_count"][founder] >= run.vars["needed"][founder] > 0:
            break
        percepts = world.step(wheels, leds, payload)
    assert founder is not None, "no robot found the goal"
    for _ in range(5):  # the last engaged robot hears its echo a tick later
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
        note_rests()
    counts = run.transition_counts
    needed = int(run.vars["needed"][founder])
    assert counts[labels["j"]] == 1  # one goal founder
    assert needed >= 3  # n = s*t/v + delta, delta = 3
    assert counts[labels["m"]] == needed  # exactly the first n answering robots are engaged
    assert int(run.vars["engaged"].sum()) == needed
    # the others hear the termination and rest (l), wherever they are; no engaged robot rests by l
    # (engaged robots rest only once the path is formed, a)
    for _ in range(1500):
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
        note_rests()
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

    from runtime.sim.arena import arena_from_dict
    from runtime.sim.paths import geodesic_path

    arena = arena_from_dict(BOX)
    result = simulate(load(behavior).graph, arena, 50, seed=1, max_ticks=12000)
    s = result.summary()
    assert s["formed"], s
    assert s["path_length_m"] < 1.25 * geodesic_path(arena).length
    # The chain goes round the box: every link is clear of it.
    links = shapely.linestrings([s["path"][k:k + 2] for k in range(len(s["path"]) - 1)])
    assert not shapely.intersects(links, arena.obstacle_union()).any()


# --- the chain's rules, on a chain laid out by hand ------------------------------------------
# open1: goal (6.2, 2.0), light (1.2, 2.0). Subgoals at 70 cm steps from the goal toward the nest.
GOAL = np.array([6.2, 2.0])


class Chain:
    """A few robots of the controller without task allocation in open1: robots 0..k-1 placed as
    a chain of subgoals (robot 0 next to the goal), the rest exploring from where they stand.
    With ``state="Optimisation2"`` the chain is a formed path whose robots have done their
    alignment pass (in that state for 100 s, sending `formed`)."""

    def __init__(self, positions, chain: int, params=None, state: str = "Subgoal", arena: str = "open1",
                 config=None):
        n = len(positions)
        self.program, self.world, self.run, self.percepts = _swarm(
            SUBGOAL, n, seed=3, params=params, positions=positions, headings=np.zeros(n), arena=arena,
            config=config)
        self.labels = {label: i for i, label in enumerate(self.program.labels)}
        self.step()  # tick 0: every robot enters the initial state (Exploring)
        run = self.run
        goal_anchor = int(self.program.params["goal_anchor"])
        formed = state == "Optimisation2"
        for k in range(chain):
            run.state[k] = self.program.state_index[state]
            run.entered_tick[k] = run.tick - (1000 if formed else 0)
            run.vars["placed"][k] = True
            run.vars["optimising"][k] = state != "Subgoal"
            run.vars["anchor_id"][k] = run.fields["anchor"][k] = goal_anchor if k == 0 else k - 1
            run.vars["anchor_at"][k] = 0.0  # heard at the start, as a subgoal's `on entry` notes
            run.vars["my_hops"][k] = run.fields["hops"][k] = k + 1
            run.fields["formed"][k] = formed
        if formed:  # the nest end hears `formed` for good, as from a nest end beyond the scene
            run.vars["formed_at"][chain - 1] = 1e9
        run.vars["explore_budget"][chain:] = 100.0  # the others explore for 100 s
        _rewrote(run, "hops", "anchor", "robot_id", "formed")
        leds = np.full(n, palette.OFF)  # what the camera sees this first tick: the chain's colours
        leds[:chain] = palette.COLOUR_INDEX["red_yellow" if formed else "red"]
        self.percepts = self.world.sense(leds, run.payload())

    def step(self, ticks: int = 1):
        for _ in range(ticks):
            wheels, leds, payload = self.run.step(self.percepts, self.world.alive)
            self.percepts = self.world.step(wheels, leds, payload)

    def states(self):
        return [self.program.state_names[s] for s in self.run.state]


def _line(*steps):
    return [GOAL - [0.7 * s, 0.0] for s in steps]


def test_a_broken_link_travels_to_the_chains_nest_end_which_then_is_the_part_still_linked_to_the_goal():
    c = Chain(_line(1, 2, 3, 4, 5), chain=5)
    c.step(20)
    assert c.states() == ["Subgoal"] * 5  # a chain at 70 cm steps stands
    assert c.run.fields["tail"].tolist() == [False, False, False, False, True]
    c.world.fail([2])  # robot 2 stops and falls silent: robots 3 and 4 have lost the goal side
    c.step(30)  # each waits msg_grace (1 s) before it takes its anchor for lost
    states = c.states()
    assert states[3] == states[4] == "Recovery"  # 3 lost its anchor, then 4 (3 left the chain)
    assert states[:2] == ["Subgoal", "Subgoal"] and c.run.vars["placed"][:2].all()
    assert c.run.fields["tail"][:2].tolist() == [False, True]  # robot 1 is the nest end again


def test_a_chain_stands_while_range_and_bearing_drops_a_fifth_of_its_messages():

    c = Chain(_line(1, 2, 3, 4, 5), chain=5, config=WorldConfig(rab_drop=0.2))
    c.step(300)
    assert c.states() == ["Subgoal"] * 5  # no robot took a dropped message for a lost anchor
    assert c.run.transition_counts[c.labels["f"]] == 0
    assert c.run.fields["tail"].tolist() == [False, False, False, False, True]


def test_a_formed_path_that_breaks_withdraws_formed_and_grows_again_from_the_part_linked_to_the_goal():
    c = Chain(_line(1, 2, 3, 4, 5), chain=5, state="Optimisation2")
    c.step(20)
    assert c.run.fields["formed"].tolist() == [True] * 5  # relayed from the nest end (robot 4)
    c.world.fail([2])
    c.step(200)
    states = c.states()
    assert states[3] == states[4] == "Recovery"  # lost their anchor, one after the other
    assert states[0] == "Optimisation2" and states[1] == "Subgoal"  # robot 1 is the nest end again
    assert c.run.fields["formed"][[0, 1]].tolist() == [False, False]  # no longer formed
    assert c.run.vars["placed"][1] and c.run.fields["tail"][1]  # and the chain grows from it


def test_a_placed_subgoal_pushed_beyond_hold_range_walks_back_toward_its_anchor():
    hold = 0.85  # hold_range in path_formation.fsm
    c = Chain(_line(1, 2, 2 + 0.97 / 0.7), chain=3)  # robot 2 is 97 cm from its anchor
    c.step(60)
    assert c.states() == ["Subgoal"] * 3
    gap = np.hypot(*(c.world.position[2] - c.world.position[1]))
    assert 0.75 < gap <= hold + 0.01


def test_a_robot_coming_toward_the_chains_end_from_beyond_it_is_placed_where_it_first_sees_it():
    # Robot 2 explores from 1.5 m short of the chain's end (robot 1), on the nest side.
    positions = _line(1, 2) + [GOAL - [1.4 + 1.5, 0.0]]
    c = Chain(positions, chain=2, params={"join_chance": 1.0})
    closest = np.inf
    for _ in range(400):
        c.step()
        closest = min(closest, float(np.hypot(*(c.world.position[2] - c.world.position[1]))))
        if c.states()[2] == "Subgoal" and c.run.vars["placed"][2]:
            break
    assert c.states()[2] == "Subgoal" and c.run.vars["placed"][2], c.states()
    assert c.run.vars["anchor_id"][2] == 1 and c.run.vars["my_hops"][2] == 3
    assert closest >= 0.69  # it never came closer than the subgoal gap: placed on the way in
    assert c.run.transition_counts[c.labels["e"]] == 1



def test_the_nest_end_of_a_formed_path_pushed_out_of_the_nests_sight_walks_back_up_the_light():
    nest = np.array([1.2, 2.0])  # open1's nest beacon
    # a formed path, 65 cm links, its nest end 1.05 m from the beacon: out of the camera's range
    positions = [np.array([5.5 - 0.65 * k, 2.0]) for k in range(6)]
    c = Chain(positions, chain=6, state="Optimisation2")
    assert np.hypot(*(c.world.position[5] - nest)) > 1.0
    c.step(150)
    assert c.states() == ["Optimisation2"] * 6
    to_nest = np.hypot(*(c.world.position[5] - nest))
    assert 0.8 < to_nest <= 0.96  # back within the camera's range, by link_margin, and still
    assert np.hypot(*(c.world.position[5] - c.world.position[4])) < 0.95  # its link held


def _seek_from(c, robot, anchor):
    """Make ``robot`` a seeker (an unplaced subgoal) that has just joined the chain at ``anchor``."""
    run = c.run
    run.state[robot] = c.program.state_index["Subgoal"]
    run.entered_tick[robot] = run.tick
    run.vars["placed"][robot] = False
    run.vars["anchor_id"][robot] = run.fields["anchor"][robot] = anchor
    run.vars["anchor_at"][robot] = run.tick * 0.1
    run.vars["my_hops"][robot] = run.fields["hops"][robot] = run.vars["my_hops"][anchor] + 1
    run.vars["dead_ends"][robot] = 0
    _rewrote(run, "hops", "anchor")


# open1 with a cup open toward the goal, 0.6 m wide and 0.55 m deep inside: a seeker in it
# cannot get 70 cm from a subgoal at its mouth.
CUP = {"name": "cup", "description": "open1 with a dead end", "size": [8.0, 4.0], "goal": [6.2, 2.0],
       "nest": {"rect": [0.2, 0.5, 2.2, 3.5]}, "light": {"position": [1.2, 2.0], "intensity": 3.0},
       "obstacle": [{"rect": [4.15, 1.6, 4.25, 2.4]}, {"rect": [4.15, 1.6, 4.8, 1.7]},
                    {"rect": [4.15, 2.3, 4.8, 2.4]}]}


def test_a_chain_backs_off_a_dead_end_one_subgoal_for_every_two_seekers_that_found_no_place():
    # A chain of two subgoals from the goal to the cup's mouth (robot 1 its nest end); robots 2
    # and 3 in the cup, 3 resting until it is made a seeker in its turn. Seekers give up after 20 s.
    positions = [GOAL - [0.65, 0.0], np.array([4.9, 2.0]), np.array([4.5, 1.9]), np.array([4.5, 2.1])]
    c = Chain(positions, chain=2, arena=CUP, params={"seek_patience": 20.0})
    c.run.vars["turn"][1] = 1
    c.run.state[3] = c.program.state_index["Resting"]
    c.run.vars["rest_for"][3] = 1e5
    _seek_from(c, 2, anchor=1)
    for _ in range(600):
        c.step()
        if c.states()[2] != "Subgoal":
            break
    assert c.states()[2] == "Recovery" and c.run.fields["dead_end"][2], c.states()  # gave up, says so
    assert not c.run.vars["placed"][2] and c.run.tick >= 200  # after its patience, placed nowhere
    assert c.run.transition_counts[c.labels["x"]] == 1
    c.step(30)
    # its anchor heard it, once: the next seeker rounds the other side; it is the nest end still
    assert c.run.vars["dead_ends"][1] == 1 and c.run.vars["turn"][1] == -1
    assert c.states()[1] == "Subgoal" and c.run.fields["tail"][1]
    c.world.fail([2])  # out of the way (silent)
    _seek_from(c, 3, anchor=1)
    for _ in range(600):
        c.step()
        if c.states()[1] != "Subgoal":
            break
    states = c.states()
    assert states[3] == "Recovery" and states[1] == "Recovery", states  # robot 1 gives up too
    assert c.run.fields["dead_end"][1] and c.run.fields["hops"][1] == 0
    c.step(15)
    assert c.run.vars["dead_ends"][0] == 1  # heard by its own anchor
    assert c.states()[0] == "Subgoal" and c.run.fields["tail"][0]  # robot 0 is the nest end again


def test_a_robot_resting_near_the_nest_end_of_a_broken_path_is_recruited_to_close_the_gap():
    # A chain of two subgoals (robot 1 its nest end, `tail`), and four robots resting 1 m beyond
    # it toward the nest: 2 and 3 rested when a path formed (they heard `formed`), 4 and 5 never
    # heard one.
    positions = _line(1, 2) + [GOAL - [2.4, dy] for dy in (-0.3, -0.1, 0.1, 0.3)]
    c = Chain(positions, chain=2, params={"repair_chance": 1.0})
    resting = c.program.state_index["Resting"]
    for k in range(2, 6):
        c.run.state[k] = resting
        c.run.entered_tick[k] = c.run.tick
        c.run.vars["rest_for"][k] = 1e5
    c.run.vars["any_formed_at"][[2, 3]] = 0.0
    c.step(40)
    assert c.run.fields["tail"][:2].tolist() == [False, True]
    states = c.states()
    assert states[4] == states[5] == "Resting"  # no path formed that could have broken
    assert states[2] != "Resting" and states[3] != "Resting", states  # recruited by w
    assert c.run.transition_counts[c.labels["w"]] == 2


def test_an_optimising_robot_keeps_no_safe_point_where_a_link_is_at_the_edge_of_sight():
    # A formed path of six robots from the goal to 80 cm short of the nest beacon; robot 1's link
    # to robot 0 is 97 cm, inside the camera's range but not link_margin (5 cm) inside it.
    offsets = [0.7, 1.67, 2.3, 2.95, 3.6, 4.2]
    c = Chain([GOAL - [d, 0.0] for d in offsets], chain=6, state="Optimisation2")
    v = c.run.vars
    v["safe_at"][:] = -10.0  # every robot is due to store its point
    stored = 0
    for _ in range(100):
        before, pos = v["safe_at"].copy(), c.world.position.copy()  # what this tick's percepts saw
        c.step()
        for k in np.flatnonzero(v["safe_at"] != before):
            stored += 1
            here = np.array([v["safe_x"][k], v["safe_y"][k]])
            assert np.allclose(here, pos[k])  # where it stands
            anchor = GOAL if k == 0 else pos[k - 1]
            links = [np.hypot(*(here - anchor))] + ([np.hypot(*(here - pos[k + 1]))] if k < 5 else [])
            assert max(links) <= 0.95, (k, links)
    assert c.states() == ["Optimisation2"] * 6
    assert v["safe_at"][1] > 0  # robot 1 stored one once it had moved in (midway)
    assert stored > 6


@pytest.mark.slow
def test_a_formed_path_goes_on_straightening_between_its_fixed_ends():
    # Six path robots 70 cm apart on the line y = 2 from the goal to 80 cm short of the nest
    # beacon (in its sight), the third one 30 cm off the line.
    positions = _line(1, 2, 3, 4, 5, 6)
    positions[2] = positions[2] + [0.0, 0.3]
    c = Chain(positions, chain=6, state="Optimisation2")
    start = c.world.position.copy()
    c.step(600)
    assert c.states() == ["Optimisation2"] * 6
    assert np.abs(c.world.position[:, 1] - 2.0).max() < 0.03  # taut along the line
    assert np.hypot(*(c.world.position[0] - start[0])) < 0.01  # the goal end holds
    assert np.hypot(*(c.world.position[5] - start[5])) < 0.01  # the nest end (no follower) holds


@pytest.mark.slow
def test_a_path_bent_round_a_corner_keeps_its_links_while_it_straightens():
    # obstacle1: a box x 3.6-4.4 m, y 0.8-4.0 m; goal (6.6, 3.2). A formed path comes down the
    # box's right side and passes under it; the straight line between robot 3's neighbours
    # crosses the box, so the midpoint robot 3 heads for lies behind the corner (4.4, 0.8).
    # It goes on to the nest, its nest end in the nest beacon's sight (1.2, 2.0).
    positions = np.array([[5.85, 2.75], [5.25, 2.2], [4.75, 1.45], [4.7, 0.55], [3.95, 0.4],
                          [3.3, 0.7], [2.7, 1.1], [2.1, 1.5], [1.6, 1.8]])
    c = Chain(positions, chain=9, state="Optimisation2", arena="obstacle1")
    start = c.world.position.copy()
    box = shapely.box(3.6, 0.8, 4.4, 4.0)
    c.step(600)
    assert c.states() == ["Optimisation2"] * 9
    assert np.hypot(*(c.world.position[3] - start[3])) > 0.05  # robot 3 did move toward the corner
    for k in range(1, 9):  # and every link of the chain is whole at the end
        link = shapely.LineString([c.world.position[k], c.world.position[k - 1]])
        assert not link.intersects(box) and link.length < 1.0, k


def test_a_deciding_robot_that_lost_patience_rests_without_relaying_a_termination():
    # Robots 0 and 1 in open1's nest have been deciding for 100 s (past decision_patience, 60 s);
    # robot 1 hears resting robot 2, which heard the termination and relays it; robot 0, at the
    # nest's far corner, is beyond range-and-bearing reach (3 m) of both.
    n = 3
    program, world, run, percepts = _swarm(TA, n, seed=5, positions=[(0.3, 0.6), (1.9, 3.2), (2.1, 3.4)],
                                           headings=np.zeros(n))
    assert min(np.hypot(*(world.position[0] - world.position[k])) for k in (1, 2)) > 3.0
    wheels, leds, payload = run.step(percepts, world.alive)  # tick 0: everyone enters Exploring
    percepts = world.step(wheels, leds, payload)
    deciding, resting = program.state_index["DecisionMaking"], program.state_index["Resting"]
    run.state[:] = [deciding, deciding, resting]
    run.entered_tick[:] = [run.tick - 1000, run.tick - 1000, run.tick]
    run.vars["rest_for"][2] = 1e5
    run.fields["terminate"][2] = True
    _rewrote(run, "terminate")
    percepts = world.sense(np.full(n, palette.OFF), run.payload())
    run.step(percepts, world.alive)
    labels = program.labels
    assert [labels[f] for f in run.fired[:2]] == ["l", "l"]  # both rest in the nest
    assert run.fields["terminate"].tolist() == [False, True, True]  # only robot 1 relays it


def test_the_founder_sends_where_the_goal_is_and_the_robot_it_engages_heads_there():
    # Robot 0 explores toward open1's goal from 1.3 m short of it, 60 s into its trip; robot 1 is
    # deciding below it, where the light's field (from the nest, at the left) points down and
    # right: only the goal's place takes it up toward the goal.
    goal = np.array(load_arena("open1").goal)
    n = 2
    program, world, run, percepts = _swarm(TA, n, seed=3, positions=[tuple(goal - [1.3, 0.0]), (4.6, 0.8)],
                                           headings=np.array([0.0, np.pi / 2]))
    labels = program.labels
    wheels, leds, payload = run.step(percepts, world.alive)  # tick 0: both enter Exploring
    run.vars["trip_start"][0] = -60.0
    run.vars["explore_budget"][0] = 100.0
    run.state[1] = program.state_index["DecisionMaking"]
    fired = []
    for _ in range(300):
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
        fired += [(i, labels[f]) for i, f in enumerate(run.fired) if f >= 0]
        if (1, "m") in fired:
            break
    assert fired[:2] == [(0, "j"), (1, "m")], fired  # robot 0 founds the goal, engages robot 1
    sent = np.array([run.fields["goal_x"][0], run.fields["goal_y"][0]])
    assert np.hypot(*(sent - goal)) < 0.05  # its position plus the camera's range and bearing
    assert run.vars["goal_known"][1]
    noted = np.array([run.fields["goal_x"][1], run.fields["goal_y"][1]])
    assert np.hypot(*(noted - sent)) < 0.015  # as sent: in whole centimetres
    start = world.position[1].copy()
    for _ in range(100):  # 10 s at up to 10 cm/s
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
    assert run.state[1] == program.state_index["Exploring"]
    assert np.hypot(*(world.position[1] - goal)) < np.hypot(*(start - goal)) - 0.5
    assert world.position[1][1] > start[1] + 0.15  # up: the light's field would take it down


def test_a_deciding_robot_that_hears_the_termination_off_the_nest_rests_at_once_and_goes_home():
    arena = load_arena("open1")
    n = 2  # robot 0 deciding mid-arena; robot 1 beside it, resting, relays a termination
    program, world, run, percepts = _swarm(TA, n, seed=4, positions=[(4.0, 2.0), (4.6, 2.0)],
                                           headings=np.array([np.pi, 0.0]))
    wheels, leds, payload = run.step(percepts, world.alive)
    percepts = world.step(wheels, leds, payload)
    run.state[:] = [program.state_index["DecisionMaking"], program.state_index["Resting"]]
    run.entered_tick[:] = run.tick
    run.vars["rest_for"][1] = 1e5
    run.fields["terminate"][1] = True
    _rewrote(run, "terminate")
    percepts = world.sense(np.full(n, palette.OFF), run.payload())
    assert not arena.nest_contains(world.position[0])
    wheels, leds, payload = run.step(percepts, world.alive)
    assert program.labels[run.fired[0]] == "l"
    light = np.array(arena.light_position)
    before = np.hypot(*(world.position[0] - light))
    for _ in range(150):
        percepts = world.step(wheels, leds, payload)
        wheels, leds, payload = run.step(percepts, world.alive)
    assert run.state[0] == program.state_index["Resting"]
    assert np.hypot(*(world.position[0] - light)) < before - 0.5  # resting, it walks up the light


SMALL_ARENA = """
name = "near_goal"
size = [4.0, 2.0]
goal = [3.0, 1.0]

[nest]
rect = [0.2, 0.4, 1.2, 1.6]

[light]
position = [0.7, 1.0]
intensity = 3.0
"""


def test_the_two_controllers_run_alike_until_the_goal_is_first_found(tmp_path):
    """Paired seeds compare the controllers on the same swarms: task allocation only adds what
    robots do once a robot has found the goal (transition j), and call sites key their
    randomness by their text (not by their place in the file), so until then both controllers
    move every robot alike, drawing the same numbers, and none rests. This is also what bounds
    the resource reduction allocation can reach (benchmarks/allocation_bound.py)."""
    arena = tmp_path / "near_goal.toml"
    arena.write_text(SMALL_ARENA)
    ta, sg = load(TA).graph, load(SUBGOAL).graph
    j = [t.label for t in ta.transitions].index("j")
    founded = runtime.simulate(ta, arena, robots=20, seed=3, max_ticks=3000, trace=True,
                               stop=lambda view: view.run.transition_counts[j] > 0)
    find = founded.summary["ticks"]
    assert founded.summary["transition_counts"]["j"] == 1 and find < 3000
    alike = runtime.simulate(sg, arena, robots=20, seed=3, max_ticks=find, trace=True)
    a, b = founded.trace, alike.trace
    before = a.tick < find - 1  # the tick j fired on moved the founder differently
    assert before.sum() > 100
    np.testing.assert_array_equal(a.position[before], b.position[: before.sum()])
    idle = [i for i, s in enumerate(sg.states) if s.idle]
    assert not np.isin(b.state[: before.sum()], idle).any()  # nobody rests before the find
    trips = alike.summary["transition_counts"]
    assert trips["b"] >= 20 and trips["d"] > 0  # trips ended and began again (with their draws)
