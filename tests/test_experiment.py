"""Experiments: specs, seeds, storage and resume, the three executors, tables and figures.

Trials are tiny (10 robots, 100 ticks): the controllers are still being tuned, so "formed" is
data here. The table and figure tests use a stand-in trial function with formed paths.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import signal
import socket
import sqlite3
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fsmlang
from fsmlang.cli import run as experiment_main
from runtime.cli.experiment import _overrides, experiment, experiment_arguments
from runtime.experiments import executors, figures, paper, report
from runtime.experiments.plan import Plan, _sources_digest, behavior_sources, make_plan, trial_seed
from runtime.experiments.spec import DEFAULT_ARENAS, ExperimentError, load_spec
from runtime.experiments.store import SCHEMA, connect
from runtime.experiments.sweep import run_sweep
from runtime.sim import simulate as sim
from runtime.sim.arena import arena_names, load_arena

REPO = Path(__file__).resolve().parent.parent
SUBGOAL = str(REPO / "behaviors" / "subgoal.fsm")
TA = str(REPO / "behaviors" / "subgoal_task_allocation.fsm")
HAVE_DASK = all(importlib.util.find_spec(m) for m in ("dask", "distributed"))
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None
VOLATILE = {"wall_seconds", "finished", "sweep_id"}


def write_spec(tmp_path: Path, trials: int = 2, arenas=("open1", "obstacle1"), extra: str = "",
               behaviors=(SUBGOAL, TA), max_ticks: int = 100) -> Path:
    text = (f"behaviors = {list(behaviors)!r}\narenas = {list(arenas)!r}\nrobots = [10]\n"
            f"trials = {trials}\nseed = 3\nmax_ticks = {max_ticks}\n{extra}").replace("'", '"')
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def plan_for(spec_path: Path, out: Path) -> Plan:
    spec, sp = load_spec(str(spec_path))
    return make_plan(spec, sp, str(out))


def stable(rows):
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def parse(argv):
    p = argparse.ArgumentParser()
    experiment_arguments(p)
    p.set_defaults(run=experiment)
    return p.parse_args(argv)


# --------------------------------------------------------------------------- seeds and spec


def test_trial_seeds_are_fixed_digests():
    # blake2b of a canonical string: the same in every process, machine and Python version
    assert trial_seed(1, "*", "open1", 100, 0) == 3141263051
    assert trial_seed(1, "*", "open1", 100, 1) == 3326542623
    assert trial_seed(7, "behaviors/subgoal.fsm", "obstacle1", 60, 3) == 701481191
    code = "from runtime.experiments.plan import trial_seed; print(trial_seed(1, '*', 'open1', 100, 0))"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         env={**os.environ, "PYTHONHASHSEED": "12345"}, check=True)
    assert out.stdout.strip() == "3141263051"


def test_plan_pairs_seeds_and_keys(tmp_path):
    plan = plan_for(write_spec(tmp_path), tmp_path / "out")
    assert len(plan.trials) == 2 * 2 * 1 * 2
    assert len({t.key for t in plan.trials}) == len(plan.trials)
    by_cell = {}
    for t in plan.trials:
        by_cell.setdefault((t.arena, t.robots, t.trial), set()).add(t.seed)
    assert all(len(seeds) == 1 for seeds in by_cell.values())  # both controllers, same swarm
    assert len({next(iter(s)) for s in by_cell.values()}) == len(by_cell)
    assert plan.baseline == SUBGOAL and plan.treatment == TA  # the shipped pair by default
    unpaired = plan_for(write_spec(tmp_path, extra="pair_seeds = false\n"), tmp_path / "o2")
    assert len({t.seed for t in unpaired.trials}) == len(unpaired.trials)
    b = plan.behaviors[1]
    assert len(b.sources) == 2 and all(len(v) == 64 for v in b.sources.values())  # + fragment
    assert plan.arenas[1].astar_m == pytest.approx(7.229, abs=1e-3)


def test_paper_spec_is_table_iii():
    spec, path = load_spec(str(REPO / "experiments" / "paper.toml"))
    assert set(spec.arenas) <= set(arena_names()) and spec.arenas == DEFAULT_ARENAS
    assert spec.robots == [60, 80, 100] and spec.trials == 5 and spec.max_ticks == 30000
    assert spec.compare.baseline.endswith("subgoal.fsm")
    assert spec.compare.treatment.endswith("subgoal_task_allocation.fsm")
    assert {k: v["astar_m"] for k, v in paper.PAPER_TABLE_III.items()} == paper.PAPER_ASTAR_M
    assert [v["env"] for v in paper.PAPER_TABLE_III.values()] == list(range(1, 9))


@pytest.mark.parametrize("text, needle", [
    ("robots = [60, \"x\"]", "robots[1]"),
    ("trails = 3", "trails: unknown key"),
    ("failures = 2.0", "failures: a fraction"),
    ("failures = {fraction = 0.1, frm = 3}", "failures.frm: unknown key"),
    ("world = {subsetps = 3}", "WorldConfig has no field `subsetps`"),
    ("arenas = [\"nowhere\"]", "arenas: unknown arena `nowhere`"),
    ("behaviors = [\"nope.fsm\"]", "behaviors: nope.fsm: no such file"),
    ("compare = {baseline = \"behaviors/subgoal.fsm\", treatment = \"x.fsm\"}", "compare.treatment"),
    ("[params.\"behaviors/subgoal.fsm\"]\nsubgoal_gap = \"3s\"", "subgoal_gap` is a length"),
    ("[params.\"*\"]\nnosuch = 1", 'params."*".nosuch'),
    ("robots = = 3", "TOML"),
    ("robots = [1000]\narenas = [\"open1\"]", "robots: 1000 robots do not fit arena `open1`"),
])
def test_bad_specs_name_the_file_and_field(tmp_path, capsys, monkeypatch, text, needle):
    monkeypatch.chdir(REPO)
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    assert experiment_main(parse([str(path), "--out", str(tmp_path / "o"), "--quiet"])) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err
    assert str(path) in err or "unknown arena" in err


def test_cli_options_override_the_spec(tmp_path):
    args = parse([str(write_spec(tmp_path)), "--robots", "6,8", "--robots", "12", "--arenas",
                  "open2", "--trials", "4", "--seed", "9", "--max-ticks", "50"])
    spec, _ = load_spec(args.spec, _overrides(args))
    assert (spec.robots, spec.arenas, spec.trials, spec.seed, spec.max_ticks) == ([6, 8, 12], ["open2"], 4, 9, 50)
    with pytest.raises(ExperimentError, match="--trials: trials"):
        load_spec(args.spec, {"trials": 0})


# --------------------------------------------------------------------------- executors


def test_a_fresh_machines_sweep_compiles_the_kernels_first_and_says_so(monkeypatch):
    from runtime.experiments.sweep import compile_kernels_first
    from runtime.sim.kernels import prebuild

    missing, compiled, said = [27], [], []
    monkeypatch.setattr(prebuild, "begin", lambda *a, **k: missing[0])
    monkeypatch.setattr(prebuild, "prebuild", lambda *a, **k: compiled.append(1) or missing[0])
    compile_kernels_first(said.append)
    assert compiled == [1] and said == ["compiling the simulator's kernels first (a fresh machine's first run only)"]
    missing[0] = 0  # the cache holds them all: nothing said, nothing to wait for
    compile_kernels_first(said.append)
    assert compiled == [1] and len(said) == 1


@pytest.mark.slow
def test_same_rows_serial_and_pool(tmp_path, monkeypatch):
    from runtime.experiments import sweep

    first = []  # a pool's kernels compile once, before its workers start
    monkeypatch.setattr(sweep, "compile_kernels_first", lambda log: first.append(log))
    spec = write_spec(tmp_path, behaviors=(TA,))  # 2 arenas x 1 robot count x 2 trials
    serial = run_sweep(plan_for(spec, tmp_path / "serial"), workers=1, progress=False)
    assert serial.ran == 4 and not serial.failed
    assert first == []  # in-process: its first trial compiles, as any run does
    pool = run_sweep(plan_for(spec, tmp_path / "pool"), workers=2, progress=False)
    assert len(first) == 1
    assert stable(pool.rows) == stable(serial.rows)
    assert {r["seed"] for r in serial.rows} == {t.seed for t in serial.plan.trials}
    assert all(r["astar_m"] > r["geodesic_m"] > 0 for r in serial.rows)
    # whether the path still existed at the end is stored (a formed path may break later)
    assert all(isinstance(r["path_intact"], bool) for r in serial.rows)
    csv_lines = (tmp_path / "serial" / "trials.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and csv_lines[0].startswith("behavior,")
    assert "path_intact" in csv_lines[0].split(",")


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_DASK, reason="dask/distributed not installed")
def test_same_rows_on_a_dask_cluster(tmp_path):
    from distributed import LocalCluster

    spec = write_spec(tmp_path, behaviors=(TA,))
    serial = run_sweep(plan_for(spec, tmp_path / "serial"), workers=1, progress=False)
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        address = "dask://" + cluster.scheduler_address.removeprefix("tcp://")
        dask = run_sweep(plan_for(spec, tmp_path / "dask"), executor=address, progress=False)
    assert stable(dask.rows) == stable(serial.rows)


@pytest.mark.slow
def test_unreachable_dask_and_missing_dask(tmp_path, capsys, monkeypatch):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = parse([str(write_spec(tmp_path)), "--out", str(tmp_path / "o"), "--executor",
                  f"dask://127.0.0.1:{port}", "--quiet"])
    if HAVE_DASK:
        monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT", 1.0)
        assert experiment_main(args) == 2
        assert "error: cannot reach the Dask scheduler" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    assert experiment_main(args) == 2
    assert "fsmlang[dask]" in capsys.readouterr().err
    args.executor = "dask://nowhere"
    assert experiment_main(args) == 2
    assert "dask://HOST:PORT" in capsys.readouterr().err


# --------------------------------------------------------------------------- storage and resume


def _count(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        conn = sqlite3.connect(db, timeout=1)
        try:
            return conn.execute("SELECT count(*) FROM trials").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.OperationalError:
        return 0


@pytest.mark.slow
def test_killed_sweep_resumes_without_duplicates(tmp_path, capsys):
    spec, out = write_spec(tmp_path, max_ticks=60), tmp_path / "out"  # 8 trials
    db = out / "trials.sqlite"
    proc = subprocess.Popen([sys.executable, "-m", "fsmlang.cli", "experiment", str(spec), "--workers", "1",
                             "--out", str(out), "--quiet"], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 40
    while _count(db) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err
    stored = _count(db)
    assert 2 <= stored < 8

    args = parse([str(spec), "--out", str(out), "--workers", "1", "--quiet"])
    assert experiment_main(args) == 2  # no --resume: nothing is overwritten
    assert "already holds" in capsys.readouterr().err
    args.resume = True
    assert experiment_main(args) == 0
    captured = capsys.readouterr()
    assert f"{8 - stored} trials run, {stored} already stored" in captured.err
    assert "## Table III (this sweep)" in captured.out
    with sqlite3.connect(db) as conn:
        keys = [k for (k,) in conn.execute("SELECT key FROM trials")]
        sweeps = conn.execute("SELECT version, spec_json, behaviors_json FROM sweeps").fetchall()
    plan = plan_for(spec, out)
    assert len(keys) == len(set(keys)) == 8 and set(keys) == {t.key for t in plan.trials}
    assert len(sweeps) == 2 and sweeps[0][0] == fsmlang.__version__
    assert '"robots": [10]' in sweeps[0][1] and "path_formation.fsm" in sweeps[0][2]
    assert experiment_main(args) == 0  # all stored: runs nothing, exports again
    assert "0 trials run, 8 already stored" in capsys.readouterr().err


# --------------------------------------------------------------------------- tables and figures


def fake_trial(behavior, arena, robots, seed, max_ticks, params=None, failures=None, world=None,
               hold_ticks=50):
    """A stand-in for run_trial with formed paths, a pure function of its arguments."""
    _, shas = behavior_sources(behavior)
    ta = "task_allocation" in behavior
    formed = seed % 5 != 0
    length = 5.0 + (seed % 97) / 50 - (0.4 if ta else 0.0)
    tick = 1000 + seed % 3000 - (200 if ta else 0)
    path = [[1.2, 2.0], [3.0, 2.0 + (seed % 7) / 10], [6.2, 2.0]]
    return {"behavior": Path(behavior).stem, "arena": arena, "robots": robots, "seed": seed,
            "ticks": tick + hold_ticks if formed else max_ticks, "formed": formed,
            "formation_tick": tick if formed else None, "path_length_m": length if formed else None,
            "path_intact": formed and seed % 3 != 1, "path": path if formed else [], "active_robot_seconds": (300.0 if ta else 900.0) + seed % 11,
            "engaged_robots": 5, "state_counts": {"Exploring": robots}, "transition_counts": {"a": 1},
            "wall_seconds": 0.0, "sources_sha256": _sources_digest(shas), "version": "test"}


def broken_trial(*args, **kwargs):
    if args[3] % 2:
        raise TypeError("boom")
    return fake_trial(*args, **kwargs)


def test_failed_trials_are_reported_and_retried(tmp_path):
    plan = plan_for(write_spec(tmp_path, trials=3), tmp_path / "out")
    first = run_sweep(plan, workers=1, progress=False, trial_fn=broken_trial)
    odd = sum(t.seed % 2 for t in plan.trials)
    assert 0 < odd < 12 and len(first.failed) == odd and len(first.rows) == 12 - odd
    assert "TypeError: boom" in first.failed[0][1]
    again = run_sweep(plan, workers=1, progress=False, resume=True, trial_fn=fake_trial)
    assert again.ran == odd and len(again.rows) == 12


@pytest.mark.slow
def test_table_iii_and_figures(tmp_path):
    plan = plan_for(write_spec(tmp_path, trials=5), tmp_path / "out")
    res = run_sweep(plan, workers=1, progress=False, trial_fn=fake_trial, figures=HAVE_MPL)
    rows = res.rows
    cell = report.table_iii(rows, plan)[1]  # obstacle1, 10 robots
    base = [r for r in rows if r["behavior"] == SUBGOAL and r["arena"] == "obstacle1"]
    ta = [r for r in rows if r["behavior"] == TA and r["arena"] == "obstacle1"]
    fb, ft = [r for r in base if r["formed"]], [r for r in ta if r["formed"]]
    assert cell["time_baseline"] == statistics.median(r["formation_tick"] for r in fb)
    assert cell["path_treatment_m"] == statistics.median(r["path_length_m"] for r in ft)
    expect = 1 - (statistics.median(r["active_robot_seconds"] for r in ft)
                  / statistics.median(r["active_robot_seconds"] for r in fb))
    assert cell["reduction"] == pytest.approx(expect)
    assert cell["success_baseline"] == (len(fb), 5)
    assert cell["intact_treatment"] == (sum(r["path_intact"] for r in ft), len(ft))
    assert cell["ratio_baseline"] == pytest.approx(statistics.median(
        r["path_length_m"] / r["geodesic_m"] for r in fb), abs=1e-6)
    med = figures.median_trial(fb)
    assert med["path_length_m"] == sorted(r["path_length_m"] for r in fb)[(len(fb) - 1) // 2]
    assert med["path"] and isinstance(med["path"][0], list)  # the polyline came back from SQLite

    table = (plan.out / "table.md").read_text()
    assert table == res.table
    for heading in ("## Table III (this sweep)", "## Beside the paper's Table III (10 robots)",
                    "## The paper's summary statements", "## Every behaviour, per cell"):
        assert heading in table
    assert "| 4 | obstacle1 |" in table and "| 9754 |" in table and "| 52.5 |" in table
    assert "intact subgoal+TA" in table and f"| {cell['intact_treatment'][0]}/{len(ft)} |" in table
    s = report.paper_statements(rows, plan)
    assert s["ta_faster"] == 1.0 and s["ta_shorter_than_baseline"] == 1.0  # by construction
    assert not math.isnan(s["mean_reduction"])
    if HAVE_MPL:
        names = sorted(p.name for p in res.figures)
        assert names == ["box_formation_time.png", "box_path_ratio.png", "paths.png"]
        assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in res.figures)


def test_a_database_from_before_path_intact_gains_the_column(tmp_path):
    import sqlite3

    db = tmp_path / "trials.sqlite"
    old = sqlite3.connect(str(db))
    old.executescript(SCHEMA.replace("    path_intact INTEGER,\n", ""))
    old.close()
    conn = connect(db)
    assert "path_intact" in {r[1] for r in conn.execute("PRAGMA table_info(trials)")}


# --------------------------------------------------------------------------- declared metrics

WALKER = """behavior walker "wanders"
state Walking initial "diffusion" {
  led green
  move diffuse
}
transition never "not in these runs": Walking -> Walking when time_in_state > 100000s
"""


def metric_trial(*args, metrics=None):
    s = fake_trial(*args[:9])
    names = [m["name"] for m in args[9]] if len(args) > 9 else []
    s["metrics"] = {name: (args[3] % 7 if name == "delivered" else None) for name in names}
    return s


def test_spec_metrics_are_columns_of_the_csv_and_the_table(tmp_path):
    walker = tmp_path / "walker.fsm"
    walker.write_text(WALKER)
    extra = '[metrics]\nenergy = {}\ndelivered = {kind = "food"}\nc30 = {metric = "largest_cluster", within = "30cm"}\n'
    plan = plan_for(write_spec(tmp_path, trials=2, behaviors=(str(walker),), extra=extra), tmp_path / "out")
    assert plan.metric_names == ["energy", "delivered", "c30"]
    assert plan.metrics[2] == {"name": "c30", "metric": "largest_cluster", "within": pytest.approx(0.3)}
    plain = plan_for(write_spec(tmp_path, trials=2, behaviors=(str(walker),)), tmp_path / "o2")
    # declaring metrics gives new keys; a spec without them keeps the keys it always had
    assert not {t.key for t in plan.trials} & {t.key for t in plain.trials}
    from runtime.experiments.plan import trial_key

    t, b, a = plain.trials[0], plain.behavior(plain.trials[0].behavior), plain.arena(plain.trials[0].arena)
    assert t.key == trial_key(behavior=b.id, behavior_sha256=b.sha256, arena=a.id, arena_sha256=a.sha256,
                              robots=t.robots, trial=t.trial, seed=t.seed, max_ticks=100, hold_ticks=50,
                              params=b.params, failures=None, world={})
    res = run_sweep(plan, workers=1, progress=False, trial_fn=metric_trial)
    header, *lines = (plan.out / "trials.csv").read_text().splitlines()
    assert header.endswith(",finished,energy,delivered,c30")
    assert all(line.endswith(f",,{r['seed'] % 7},") for line, r in zip(lines, res.rows, strict=True))
    assert res.rows[0]["metrics"] == {"energy": None, "delivered": res.rows[0]["seed"] % 7, "c30": None}
    assert "## Declared metrics, per cell" in res.table and "| energy | delivered | c30 |" in res.table
    # without metrics the CSV is as it was
    run_sweep(plain, workers=1, progress=False, trial_fn=fake_trial)
    assert (plain.out / "trials.csv").read_text().splitlines()[0].endswith(",sweep_id,finished")


@pytest.mark.parametrize("extra, needle", [
    ('[metrics]\nlargest_cluster = {}\n', "metrics: largest_cluster: `largest_cluster` needs `within`"),
    ('[metrics]\nlargest_cluster = {within = "far"}\n', "largest_cluster.within: 'far' is not a distance"),
    ('[metrics]\nmine = {within = "1m"}\n', "no metric `mine`"),
    ('[metrics]\nticks = {metric = "energy"}\n', "trials.csv has a column `ticks`"),
    ('[metrics]\norder = 3\n', "metrics.order"),
])
def test_bad_metric_declarations_name_the_field(tmp_path, extra, needle):
    with pytest.raises(ExperimentError) as ei:
        plan_for(write_spec(tmp_path, extra=extra), tmp_path / "out")
    assert needle in str(ei.value) and str(ei.value).startswith(str(tmp_path / "tiny.toml"))


def test_a_sweep_in_an_arena_without_a_goal(tmp_path):
    walker = tmp_path / "walker.fsm"
    walker.write_text(WALKER)
    extra = '[metrics]\ndelivered = {}\nenergy = {}\n'
    plan = plan_for(write_spec(tmp_path, trials=1, arenas=("foraging",), behaviors=(str(walker),),
                               max_ticks=30, extra=extra), tmp_path / "out")
    assert plan.arenas[0].astar_m is None and plan.baseline is None
    res = run_sweep(plan, workers=1, progress=False)
    (row,) = res.rows
    assert row["formed"] is False and row["astar_m"] is None and row["path"] == []
    assert row["metrics"] == {"delivered": 0, "energy": -10 * 30}
    line = (plan.out / "trials.csv").read_text().splitlines()[1]
    assert line.endswith(",0,-300")
    assert "| walker.fsm | foraging | 10 | 1 | 0 (0 – 0) | -300 (-300 – -300) |" in res.table.replace(
        str(tmp_path) + "/", "")


def test_a_behaviours_own_metrics_are_columns_too(tmp_path):
    counter = tmp_path / "counter.fsm"
    counter.write_text(WALKER.replace('state Walking', 'metric walkers = in_state(Walking) "robots walking"\n'
                                      'metric half = walkers / swarm_size\n\nstate Walking', 1))
    extra = '[metrics]\nenergy = {}\n'
    plan = plan_for(write_spec(tmp_path, trials=1, arenas=("foraging",), behaviors=(str(counter),),
                               max_ticks=20, extra=extra), tmp_path / "out")
    assert plan.metric_names == ["energy", "walkers", "half"]  # the spec's, then the behaviour's
    res = run_sweep(plan, workers=1, progress=False)
    (row,) = res.rows
    assert row["metrics"]["walkers"] == 10 and row["metrics"]["half"] == 1
    header, line = (plan.out / "trials.csv").read_text().splitlines()
    assert header.endswith(",energy,walkers,half") and line.endswith(",-200,10,1.0")
    assert "| energy | walkers | half |" in res.table
    # a metric named like a column of trials.csv is refused before anything runs
    counter.write_text(WALKER.replace('state Walking', 'metric ticks = in_state(Walking)\n\nstate Walking', 1))
    with pytest.raises(ExperimentError, match="its metric `ticks` has the name of a column"):
        plan_for(write_spec(tmp_path, trials=1, behaviors=(str(counter),)), tmp_path / "o2")


def test_a_database_from_before_metrics_is_migrated_keeping_its_trials(tmp_path):
    import sqlite3

    db = tmp_path / "trials.sqlite"
    old_schema = (SCHEMA.replace("    astar_m REAL,\n    geodesic_m REAL,\n",
                                 "    astar_m REAL NOT NULL,\n    geodesic_m REAL NOT NULL,\n")
                  .replace(",\n    metrics_json TEXT,\n    first_fired_json TEXT\n);", "\n);"))
    assert "metrics_json" not in old_schema.split("CREATE TABLE IF NOT EXISTS trials")[1]
    old = sqlite3.connect(str(db))
    old.executescript(old_schema)
    old.execute("INSERT INTO sweeps (started, version, spec_json, behaviors_json) VALUES ('t', 'v', '{}', '{}')")
    cols = ["key", "sweep_id", "behavior", "behavior_name", "behavior_sha256", "arena", "arena_name",
            "arena_sha256", "robots", "trial", "seed", "max_ticks", "params_json", "ticks", "formed",
            "path_json", "active_robot_seconds", "engaged_robots", "state_counts_json",
            "transition_counts_json", "astar_m", "geodesic_m", "wall_seconds", "version", "finished"]
    vals = ["k1", 1, "b", "b", "s", "open1", "open1", "a", 10, 0, 3, 100, "{}", 100, 0, "[]", 1.0, 0,
            "{}", "{}", 5.0, 4.9, 0.1, "v", "t"]
    old.execute(f"INSERT INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})", vals)
    old.commit()
    old.close()
    conn = connect(db)
    info = {r[1]: r[3] for r in conn.execute("PRAGMA table_info(trials)")}
    assert "metrics_json" in info and "first_fired_json" in info
    assert info["astar_m"] == 0 and info["geodesic_m"] == 0
    row = dict(conn.execute("SELECT * FROM trials").fetchone())
    assert row["key"] == "k1" and row["astar_m"] == 5.0 and row["metrics_json"] is None
    assert row["first_fired_json"] is None  # not known for a trial stored before it
    conn.close()
    connect(db).close()  # a second open finds nothing to do


def test_metric_options_replace_the_specs_metrics(tmp_path):
    path = write_spec(tmp_path, extra="[metrics]\norder = {}\n")
    args = parse([str(path), "--metric", "energy", "--metric", "c=largest_cluster:30cm"])
    spec, _ = load_spec(str(path), _overrides(args))
    assert list(spec.metrics) == ["energy", "c"] and spec.metrics["c"]["within"] == pytest.approx(0.3)
    spec, _ = load_spec(str(path), _overrides(parse([str(path)])))
    assert list(spec.metrics) == ["order"]


def test_what_docs_say_of_the_papers_own_table_iii():
    """docs/experiments.md: in Table III task allocation is sooner in six environments of eight
    (not 1 and 6), though the text says 87.5%; its reduction column's mean is the text's 61.93%."""
    table = paper.PAPER_TABLE_III
    sooner = sorted(row["env"] for row in table.values() if row["time_ta"] < row["time_subgoal"])
    assert sooner == [2, 3, 4, 5, 7, 8] and paper.PAPER_SUMMARY["ta_faster_pct"] == 87.5
    mean = statistics.mean(row["resource_reduction_pct"] for row in table.values())
    assert mean == pytest.approx(paper.PAPER_SUMMARY["mean_resource_reduction_pct"], abs=0.05)
    text = (Path(__file__).resolve().parents[1] / "docs" / "experiments.md").read_text()
    assert "six of its eight environments (not in 1 and 6), 75%" in text


def test_an_interrupted_pool_stops_the_trials_in_flight():
    """Ctrl-C in a pool sweep: the workers running trials are stopped, not waited for (the
    process would otherwise hang until they finish, after saying it was interrupted)."""
    processes = []
    with pytest.raises(KeyboardInterrupt):
        with executors.open_executor("local", 2) as (ex, _, _):
            running = [ex.submit(time.sleep, 120) for _ in range(2)]
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (
                    all(f.running() for f in running) and len(ex._processes) == 2
                    and all(p.is_alive() for p in ex._processes.values())):
                time.sleep(0.05)
            processes = list(ex._processes.values())
            raise KeyboardInterrupt
    assert len(processes) == 2
    deadline = time.monotonic() + 20
    while not all(_gone(proc.pid) for proc in processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(_gone(proc.pid) for proc in processes)


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has exited (a zombie not yet reaped counts). Not is_alive(): the
    pool's own thread reaps its workers, and a Process that lost that race reads alive."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True
    except OSError:  # no /proc: ask the kernel whether the pid is there
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False


def test_the_allocation_bound_reads_the_stored_first_find_and_computes_table_iiis_reduction(tmp_path, capsys, bench_script):
    """benchmarks/allocation_bound.py on a store of two pairs whose trials carry `first_fired`:
    no trial is rerun, and the reduction and its bound are Table III's (1 - median active
    robot-seconds with / without), the bound with robots x find tick x 0.1 s for the numerator;
    the time after the find is split at each controller's first subgoal (its `c`)."""
    bound = bench_script("allocation_bound")
    conn = connect(tmp_path / "trials.sqlite")
    conn.execute("INSERT INTO sweeps (started, version, spec_json, behaviors_json) VALUES ('t', 'v', '{}', '{}')")
    cols = ["key", "sweep_id", "behavior", "behavior_name", "behavior_sha256", "arena", "arena_name",
            "arena_sha256", "robots", "trial", "seed", "max_ticks", "params_json", "ticks", "formed",
            "formation_tick", "path_json", "active_robot_seconds", "engaged_robots", "state_counts_json",
            "transition_counts_json", "wall_seconds", "version", "finished", "first_fired_json"]
    # (arena, active without, active with, find tick with, formed without, formed with)
    # open3: allocation formed no path, so its reduction is undefined and the means leave it out
    for arena, base, treated, find, formed_sg, formed_ta in [("open1", 1000.0, 400.0, 200, 900, 800),
                                                              ("open2", 2000.0, 1500.0, 500, 1000, 1200),
                                                              ("open3", 1500.0, 3000.0, 300, 1000, None)]:
        # the first subgoal: without allocation 300 ticks after the find, with it 50
        for name, active, formed, first in [(bound.WITHOUT, base, formed_sg, {"c": find + 300}),
                                            (bound.WITH, treated, formed_ta, {"j": find, "c": find + 50})]:
            path = f"behaviors/{name}.fsm"
            sha = _sources_digest(behavior_sources(REPO / path)[1])
            conn.execute(f"INSERT INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                         [f"{arena}-{name}", 1, path, name, sha, arena, arena, "a", 10, 0, 7, 30000, "{}",
                          (formed or 29900) + 100, formed is not None, formed, "[]", active, 5, "{}", "{}",
                          1.0, "v", "t", json.dumps(first)])
    conn.commit()
    assert bound.main([str(tmp_path / "trials.sqlite")]) == 0
    out = capsys.readouterr().out
    assert "| open3 | 1 | 300 | 1000 | – | 0/0 | – | – | – |" in out
    # open1: 1 - 400/1000 = 60%, at best 1 - 10*200*0.1/1000 = 80%; open2: 25%, 75%; sooner 1/1, 0/1
    assert "| open1 | 1 | 200 | 900 | 800 | 1/1 | 700 | 60.0 | 80.0 |" in out
    assert "| open2 | 1 | 500 | 1000 | 1200 | 0/1 | 500 | 25.0 | 75.0 |" in out
    assert "mean resource reduction 42.5%, the largest it could be 77.5%" in out
    # after the find: open1 chains built in 900 - 500 and 800 - 250 ticks, open2 in 1000 - 800
    # and 1200 - 550; open3 (no formation with) has no pair, and all is their medians
    assert "| open1 | 1 | 300 | 50 | 400 | 550 |" in out and "| open2 | 1 | 300 | 50 | 200 | 650 |" in out
    assert "| open3 | 0 | – | – | – | – |" in out and "| all | 2 | 300 | 50 | 300 | 600 |" in out
    # --spec: the pairs of that spec's trials alone (here open1's, its keys given to those rows)
    spec = tmp_path / "one.toml"
    spec.write_text('behaviors = ["behaviors/subgoal.fsm", "behaviors/subgoal_task_allocation.fsm"]\n'
                    'arenas = ["open1"]\nrobots = [10]\ntrials = 1\n')
    from runtime.experiments.plan import make_plan
    from runtime.experiments.spec import load_spec
    for t in make_plan(*load_spec(str(spec))).trials:
        conn.execute("UPDATE trials SET key = ? WHERE key = ?", (t.key, f"open1-{Path(t.behavior).stem}"))
    conn.commit()
    assert bound.main([str(tmp_path / "trials.sqlite"), "--spec", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "| open1 | 1 | 200 | 900 | 800 | 1/1 | 700 | 60.0 | 80.0 |" in out and "| open2 |" not in out
    with pytest.raises(SystemExit, match="no such spec file"):
        bound.main([str(tmp_path / "trials.sqlite"), "--spec", str(tmp_path / "none.toml")])
    # a trial of another version of a controller than the one on disk: refused
    conn.execute("UPDATE trials SET behavior_sha256 = 'old' WHERE arena_name = 'open3' AND formed = 0")
    conn.commit()
    conn.close()
    with pytest.raises(SystemExit, match="differs from the controller the store's trial open3"):
        bound.main([str(tmp_path / "trials.sqlite")])


def test_compare_stores_pairs_two_sweeps_trial_by_trial(tmp_path, capsys, bench_script):
    """benchmarks/compare_stores.py: only the trials both stores hold are paired, per controller."""
    compare = bench_script("compare_stores")
    cols = ["key", "sweep_id", "behavior", "behavior_name", "behavior_sha256", "arena", "arena_name",
            "arena_sha256", "robots", "trial", "seed", "max_ticks", "params_json", "ticks", "formed",
            "formation_tick", "path_intact", "path_json", "active_robot_seconds", "engaged_robots",
            "state_counts_json", "transition_counts_json", "wall_seconds", "version", "finished"]
    # (trial, formed at, intact at the end, ticks run, transitions fired) per store; trial 2
    # only before: unpaired
    stores = {"before": [(0, 500, 0, 900, "{}"), (1, None, 0, 3000, "{}"), (2, 400, 1, 800, "{}")],
              "after": [(0, 500, 1, 700, '{"a": 4}'), (1, None, 0, 3000, '{"a": 1, "x": 3}')]}
    for name, rows in stores.items():
        conn = connect(tmp_path / f"{name}.sqlite")
        conn.execute("INSERT INTO sweeps (started, version, spec_json, behaviors_json) VALUES ('t', 'v', '{}', '{}')")
        for trial, formed, intact, ticks, fired in rows:
            conn.execute(f"INSERT INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                         [f"k{trial}", 1, "b.fsm", "b", "s", "open1", "open1", "a", 10, trial, 7 + trial, 3000,
                          "{}", ticks, formed is not None, formed, intact, "[]", 1.0, 1, "{}", fired, 1.0, "v", "t"])
        conn.commit()
        conn.close()
    assert compare.main([str(tmp_path / "before.sqlite"), str(tmp_path / "after.sqlite"), "--changed"]) == 0
    out = capsys.readouterr().out
    assert "2 pairs" in out
    assert "b: formed 1/2 -> 1/2; intact at the end 0/1 -> 1/1; same formation tick 2/2; ticks run 3900 -> 3700" in out
    assert "open1 trial 0 seed 7: formed at 500, intact False -> formed at 500, intact True" in out
    assert "trial 1" not in out
    assert compare.main([str(tmp_path / "before.sqlite"), str(tmp_path / "after.sqlite"), "--fired", "x"]) == 0
    out = capsys.readouterr().out
    assert "x fired in 1/2 trials" in out
    assert "open1 trial 1 seed 8: 3 times; formed at None -> None, intact False -> False" in out
    assert "trial 0" not in out


def test_spells_are_the_runs_of_frames_in_a_state_per_robot(bench_script):
    """benchmarks/spells.py: a robot's consecutive frames in the state, each run one spell."""
    spells = bench_script("spells")
    inside = np.array([[1, 0, 1],
                       [1, 0, 0],
                       [0, 0, 1],
                       [1, 1, 1]], dtype=bool)  # frames x robots
    # robot 0: 2 frames, then 1 still going; robot 1: 1 at the end; robot 2: 1, then 2
    assert spells.spells(inside, 5.0).tolist() == [10.0, 5.0, 5.0, 5.0, 10.0]
    assert spells.spells(np.zeros((3, 2), dtype=bool), 5.0).size == 0


def test_the_controller_profile_times_every_part_of_the_step_and_leaves_the_run_as_it_was(bench_script):
    """benchmarks/controller_profile.py: the parts it lists are the states' guards, hooks, LEDs
    and motions and `every tick`, they (and the primitives) add up to no more than the steps,
    and the trial is the one `simulate` runs without the clock (the same final states and
    transitions)."""
    profiler = bench_script("controller_profile")
    graph = fsmlang.load(REPO / "behaviors" / "subgoal.fsm")
    arena = load_arena("open1")
    result, clock, step_seconds = profiler.profile(graph, arena, 20, seed=3, ticks=60)
    plain = sim.simulate(graph, arena, 20, seed=3, max_ticks=60)
    assert result.ticks == plain.ticks == 60
    assert result.final_states.tolist() == plain.final_states.tolist()
    assert result.transition_counts.tolist() == plain.transition_counts.tolist()
    assert {"every tick", "Exploring: move", "Exploring: guard b", "Exploring: on tick"} <= set(clock.seconds)
    assert clock.calls["every tick"] == 60
    assert 0 < sum(clock.seconds.values()) <= step_seconds
    text = profiler.report(result, clock, step_seconds, top=3)
    assert "subgoal @ open1, 20 robots, seed 3: 60 ticks" in text
    assert "more parts)" in text and "rest of the step" in text
    assert clock.messages > 0 and "messages received: " in text
    # the primitives' clock: outermost calls only, so they too add up to no more than the steps
    assert {"received.any", "diffuse", "wander"} <= set(clock.primitive_seconds)
    assert 0 < sum(clock.primitive_seconds.values()) <= step_seconds
    assert "primitives (with what their arguments evaluate): " in text
    assert sim.Program.__name__ == "Program"  # the clock's Program is gone: later runs are plain


@pytest.mark.slow
def test_the_speedup_section_runs_the_bench_of_both_versions_in_turn(bench_script, monkeypatch):
    """benchmarks/results.py speedup --base REV: the bench in a checkout of REV and in this
    one, alternating, a row of medians for each version and swarm size; a REV that is no
    commit is one line, not a traceback."""
    results = bench_script("results")
    monkeypatch.setattr(results, "SPEEDUP_RUNS", 2)
    monkeypatch.setattr(results, "SPEEDUP_BENCH", ["bench", "--robots", "8", "--ticks", "3", "--json"])
    monkeypatch.setattr(results, "BASE", "HEAD")
    text = results.speedup()
    rows = [line for line in text.splitlines() if line.startswith("| 8 |")]
    assert len(rows) == 2 and "(--base) | 2 |" in rows[0] and "this checkout | 2 |" in rows[1], text
    assert all(len(row.split("|")[-2].split()) == 2 for row in rows)  # each run's rate
    monkeypatch.setattr(results, "BASE", "no-such-commit")
    with pytest.raises(SystemExit, match="cannot check out 'no-such-commit'"):
        results.speedup()
