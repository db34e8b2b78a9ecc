"""`fsmlang simulate`: determinism across runs and processes, summaries, bad input."""

import base64
import json
import subprocess
import sys

import numpy as np
import pytest

from fsmlang.builder import load
from fsmlang.cli import main
from runtime.sim.arena import load_arena
from runtime.sim.simulate import failure_schedule, simulate
from runtime.sim.trace import TraceWriter, load_trace

BEHAVIOR = "behaviors/subgoal.fsm"


def _run(seed: int, tmp_path, name: str):
    from runtime.sim.simulate import trace_meta
    from runtime.sim.world import WorldConfig

    graph, arena = load(BEHAVIOR).graph, load_arena("obstacle1")
    trace = TraceWriter()
    result = simulate(graph, arena, 20, seed, max_ticks=150, trace=trace)
    path = tmp_path / name
    trace.save(path, trace_meta(result, graph, arena, WorldConfig()))
    return load_trace(path)


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k))
               for k in ("position", "heading", "state", "led", "alive", "fired", "tick"))


def test_same_seed_same_trace_bit_for_bit_and_other_seeds_differ(tmp_path):
    a = _run(7, tmp_path, "a.npz")
    b = _run(7, tmp_path, "b.npz")
    c = _run(8, tmp_path, "c.npz")
    assert _same(a, b)
    assert not np.array_equal(a.position, c.position)


@pytest.mark.slow
def test_same_seed_same_trace_in_another_process(tmp_path):
    here = _run(11, tmp_path, "here.npz")
    out = tmp_path / "there.npz"
    rc = main(["simulate", BEHAVIOR, "--arena", "obstacle1", "--robots", "20", "--seed", "11",
               "--max-ticks", "150", "--trace", str(out), "--quiet", "--json"])
    assert rc == 0
    code = (f"import sys; sys.exit(__import__('fsmlang.cli').cli.main(['simulate', '{BEHAVIOR}', "
            f"'--arena', 'obstacle1', '--robots', '20', '--seed', '11', '--max-ticks', '150', "
            f"'--trace', r'{tmp_path / 'sub.npz'}', '--quiet', '--json']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={"PYTHONHASHSEED": "123", "PATH": ""}, cwd=".")
    assert done.returncode == 0, done.stderr
    there = load_trace(tmp_path / "sub.npz")
    assert _same(here, load_trace(out))
    assert _same(here, there)


def test_json_summary_has_the_documented_keys(capsys):
    rc = main(["simulate", BEHAVIOR, "--robots", "10", "--max-ticks", "30", "--quiet", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("behavior", "arena", "robots", "seed", "ticks", "formed", "formation_tick", "path_length_m",
                "path", "active_robot_seconds", "engaged_robots", "state_counts", "transition_counts",
                "first_fired", "wall_seconds"):
        assert key in summary
    assert summary["robots"] == 10 and summary["ticks"] == 30
    assert sum(summary["state_counts"].values()) == 10
    assert summary["active_robot_seconds"] == pytest.approx(10 * 30 * 0.1)


def test_a_behaviour_without_path_states_reports_no_path(capsys, tmp_path):
    """A flocking or gradient controller in an arena with a goal forms no path: its summary
    says nothing of one (no `formed: no`, no engaged robots), as in an arena without a goal."""
    path = tmp_path / "walk.fsm"
    path.write_text('behavior walk "walks"\nstate Walking initial "walks" {\n  led green\n  move diffuse\n}\n'
                    "stop never\n")
    assert main(["simulate", str(path), "--robots", "5", "--max-ticks", "20", "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "final states" in table and "formed" not in table and "engaged" not in table
    assert main(["simulate", str(path), "--robots", "5", "--max-ticks", "20", "--quiet", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert "formed" not in summary and "path" not in summary and summary["engaged_robots"] == 0
    assert main(["simulate", BEHAVIOR, "--robots", "5", "--max-ticks", "20", "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "formed" in table and "engaged robots" in table  # the paper's: path states and a goal


@pytest.mark.parametrize("argv, words", [
    (["--set", "subgoal_gap=60"], "is a length"),
    (["--set", "nope=1"], "no parameter"),
    (["--set", "subgoal_gap"], "NAME=VALUE"),
    (["--set", "subgoal_gap=sixty"], "subgoal_gap"),
    (["--arena", "nowhere"], "no such arena"),
    (["--robots", "0"], "from 1 to 1000000"),
    (["--robots", "1000"], "cannot place 1000 robots"),
])
def test_bad_simulate_input_is_exit_2_with_a_clear_message(argv, words, capsys):
    rc = main(["simulate", BEHAVIOR, "--max-ticks", "5", "--quiet", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert words in err and "Traceback" not in err


def test_failed_robots_stop_and_go_dark():
    graph = load(BEHAVIOR).graph
    failures = failure_schedule(20, 0.25, 10, 20, seed=3)
    assert sum(len(v) for v in failures.values()) == 5
    trace = TraceWriter()
    simulate(graph, load_arena("open1"), 20, 3, max_ticks=60, trace=trace, failures=failures)
    alive = np.asarray(trace.rows["alive"])
    pos = np.asarray(trace.rows["position"])
    led = np.asarray(trace.rows["led"])
    dead = ~alive[-1]
    assert dead.sum() == 5
    assert np.array_equal(pos[-1, dead], pos[25, dead])  # failed by tick 20: no move since
    assert (led[-1, dead] == 0).all()


@pytest.mark.parametrize("value", ["abc", "0", ""])
def test_bad_bench_sizes_are_exit_2(value, capsys):
    assert main(["bench", "--robots", value]) == 2
    assert "--robots" in capsys.readouterr().err


def test_bench_reports_its_machine_and_memory(capsys):
    import json

    assert main(["bench", "--robots", "10,40", "--ticks", "3", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["robots"] for r in rows] == [10, 40] and all(r["ticks"] == 3 for r in rows)
    for r in rows:
        assert r["cpus"] >= 1 and r["threads"] >= 1
        assert r["peak_memory_mb"] > 10 and r["kb_per_robot"] >= 0
        assert r["real_time_factor"] > 0 and set(r["ms_per_tick"]) >= {"physics", "sensing", "interpreter"}


def test_bench_reports_the_steady_rate_and_says_what_ticks_to_give(capsys):
    import json

    assert main(["bench", "--robots", "20", "--ticks", "40", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["steady_from_tick"] == 20 and row["steady_real_time_factor"] > 0
    assert main(["bench", "--robots", "20", "--ticks", "40"]) == 0
    out = capsys.readouterr().out
    assert "last half" in out and "give --ticks 600 or more" in out


def test_bench_guidance_names_the_sizes_whose_rate_still_falls():
    from runtime.cli.bench import ticks_guidance

    steady = {"robots": 100, "real_time_factor": 30.0, "steady_real_time_factor": 29.0, "steady_from_tick": 300}
    falling = {"robots": 1000, "real_time_factor": 4.0, "steady_real_time_factor": 3.0, "steady_from_tick": 300}
    assert "'last half' is the steady rate (ticks 300 on)" in ticks_guidance([steady], 600)
    said = ticks_guidance([steady, falling], 600)
    assert "fell over the run at 1,000 robots" in said and "100 robots" not in said


@pytest.mark.parametrize("stop, total, says", [
    ("", None, "until the path settles or every robot is done, at most 30,000 ticks"),
    ("stop when time > 5s\n", None, "until its stop rule holds, at most 30,000 ticks"),
    ("stop never\n", 30000, "stop never: 30,000 ticks"),
])
def test_the_progress_bar_counts_to_the_cap_only_when_the_run_goes_there(stop, total, says):
    import fsmlang
    from runtime.cli.simulate import expected_work

    graph = fsmlang.load(f"behavior t\n{stop}state A initial terminal {{ led red }}\n", "t.fsm")
    assert expected_work(graph, 30000) == (total, says)


def test_a_sparse_trace_still_counts_every_firing(tmp_path):
    from runtime.sim.simulate import trace_meta
    from runtime.sim.world import WorldConfig
    from runtime.view.replay import replay_data

    graph, arena = load(BEHAVIOR).graph, load_arena("open1")
    trace = TraceWriter(every=5)
    result = simulate(graph, arena, 30, 3, max_ticks=201, trace=trace, stop_when_formed=False)
    path = tmp_path / "sparse.npz"
    trace.save(path, trace_meta(result, graph, arena, WorldConfig()))
    tr = load_trace(path)
    assert len(tr.tick) == 41 and tr.tick[-1] == 200
    # the records' own `fired` see only one tick in five; the counts see them all
    assert tr.fired_count.sum() == result.transition_counts.sum() > (tr.fired >= 0).sum()
    assert tr.fired_count.sum(axis=0).tolist() == result.transition_counts.tolist()
    # the summary's first firing of each label: the first record whose count of it is not zero
    first = result.summary()["first_fired"]
    assert set(first) == set(result.labels) and None in first.values()  # some never fire
    for j, label in enumerate(result.labels):
        seen = np.flatnonzero(tr.fired_count[:, j])
        if seen.size == 0:
            assert first[label] is None
        else:  # a record counts the ticks since the one before it
            assert tr.tick[seen[0]] - 5 < first[label] <= tr.tick[seen[0]]
    # ... and so do the replay's "transitions fired so far"
    d = replay_data(tr)
    cum = np.frombuffer(base64.b64decode(d["fired_cum"]), "<i4").reshape(d["frames"], -1)
    assert cum[-1].tolist() == result.transition_counts.tolist()


def test_the_first_run_says_which_kernel_it_is_compiling():
    import numba

    from runtime.sim.kernels.threads import compile_notices

    def probe(x):
        return x + 1

    probe.__module__ = "runtime.sim.probe"  # one of the simulator's (numba's own are not named)
    kernel = numba.njit(probe)  # not cached: it compiles on its first call
    seen = []
    with compile_notices(seen.append):
        assert kernel(1) == 2
        kernel(2)  # compiled already: no notice
    assert seen == ["0 done, now probe", None]
    kernel(2.5)  # outside: nothing
    assert len(seen) == 2


@pytest.mark.parametrize("preset, pinned", [(None, True), ("", False)])
def test_importing_the_runtime_pins_numpy_to_its_baseline_loops(preset, pinned):
    """numpy's AVX2/AVX-512 loops round exp, log, arctan2 ... differently (docs/install.md): the
    runtime keeps numpy to its baseline ones, unless the environment says otherwise."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    if preset is not None:
        env["NPY_DISABLE_CPU_FEATURES"] = preset
    probe = ("import runtime, numpy, os\n"
             "from numpy._core import _multiarray_umath as m\n"
             "f = m.__cpu_features__\n"
             "print(os.environ.get('NPY_DISABLE_CPU_FEATURES'), f.get('X86_V3', False), f.get('AVX2'), sep='|')")
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True).stdout
    setting, v3, avx2 = out.strip().split("|")
    if pinned:
        assert setting == "X86_V3 X86_V4" and v3 == "False"
    else:
        assert setting == "" and v3 == avx2  # the CPU's own loops, as the user asked


def test_a_script_that_imports_numpy_first_is_warned_that_its_runs_differ():
    """numpy reads NPY_DISABLE_CPU_FEATURES once, at its first import: imported before
    fsmlang, it keeps the CPU's own loops, and the user is told so instead of getting other
    bits than the command line's without a word."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    probe = ("import numpy\nfrom numpy._core import _multiarray_umath as m\n"
             "print(m.__cpu_features__.get('X86_V3', False))\nimport fsmlang")
    first = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    if first.stdout.strip() != "True":
        pytest.skip("this CPU has no AVX2 loops: numpy's are the baseline ones either way")
    assert "RuntimeWarning: numpy was imported before fsmlang" in first.stderr
    after = subprocess.run([sys.executable, "-c", "import fsmlang, numpy"], env=env, capture_output=True,
                           text=True, check=True)
    chosen = subprocess.run([sys.executable, "-c", "import numpy, fsmlang"], capture_output=True, text=True,
                            check=True, env=dict(env, NPY_DISABLE_CPU_FEATURES=""))
    assert after.stderr == "" and chosen.stderr == ""  # pinned; or the user's own choice
