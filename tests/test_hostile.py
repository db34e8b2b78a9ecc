"""Hostile values on the command line, in specs and in arenas: each refused where it enters,
with exit 2 and one line naming the option or field and what it accepts; never a traceback, an
internal error (exit 3) or a crash in native code. Outputs are checked before the work starts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fsmlang.cli import main

BEHAVIOR = "behaviors/subgoal.fsm"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err and "internal error" not in err
    return code, out, err


@pytest.mark.parametrize("argv, words", [
    (["--seed", "-1"], "--seed: -1 is out of range"),
    (["--fail", "2"], "--fail: 2 is out of range"),
    (["--fail", "-0.5"], "--fail: -0.5 is out of range"),
    (["--fail", "nan"], "--fail: nan is out of range"),
    (["--substeps", "0"], "--substeps: 0 is out of range"),
    (["--max-ticks", "-1"], "--max-ticks: -1 is out of range"),
    (["--rab-drop", "1.5"], "--rab-drop: 1.5 is out of range"),
    (["--rab-drop", "-1"], "--rab-drop: -1 is out of range"),
    (["--rab-drop", "NaN"], "--rab-drop: NaN is out of range"),
    (["--rab-noise", "inf"], "--rab-noise: inf is out of range"),
    (["--rab-noise", "-0.1"], "--rab-noise: -0.1 is out of range"),
    (["--trace-every", "0"], "--trace-every: 0 is out of range"),
    (["--fail", "0.1", "--fail-from", "100", "--fail-until", "50"], "--fail-until 50 is not after --fail-from 100"),
    (["--trace", "no/such/folder/run.npz"], "the folder no/such/folder does not exist"),
    (["--replay", "no/such/folder/run.html"], "the folder no/such/folder does not exist"),
    (["--trace", "."], "is a folder"),
])
def test_bad_simulate_values_are_refused_before_the_run(capsys, argv, words):
    code, out, err = run(capsys, "simulate", BEHAVIOR, "--quiet", *argv)
    assert code == 2 and words in err and out == ""


@pytest.mark.parametrize("argv, words", [
    (["replay", "t.npz", "--fps", "0"], "--fps: 0 is out of range"),
    (["replay", "t.npz", "--scale", "-3"], "--scale: -3 is out of range"),
    (["plot", "t.npz", "--dpi", "0"], "--dpi: 0 is out of range"),
    (["plot", "t.npz", "-o", "missing/s.png"], "the folder missing does not exist"),
    (["graph", BEHAVIOR, "-o", "missing/g.dot"], "the folder missing does not exist"),
    (["arena", "path", "open1", "--resolution", "0"], "--resolution: 0 is out of range"),
    (["arena", "show", "open1", "-o", "missing/a.png"], "the folder missing does not exist"),
    (["experiment", "--trials", "0"], "--trials: 0 is out of range"),
    (["experiment", "--seed", "-2"], "--seed: -2 is out of range"),
    (["bench", "--ticks", "0"], "--ticks: 0 is out of range"),
])
def test_bad_values_of_the_other_commands(capsys, argv, words):
    code, _, err = run(capsys, *argv)
    assert code == 2 and words in err


def test_an_unwritable_trace_after_the_run_keeps_the_summary(capsys, tmp_path, monkeypatch):
    from runtime.sim.trace import Trace

    def refuse(self, path):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Trace, "save", refuse)
    code, out, err = run(capsys, "simulate", BEHAVIOR, "--robots", "5", "--max-ticks", "3", "--quiet",
                         "--json", "--trace", str(tmp_path / "t.npz"))
    assert code == 2 and json.loads(out)["ticks"] == 3
    assert "cannot write" in err and "Permission denied" in err


SPEC = 'behaviors = ["behaviors/subgoal.fsm"]\narenas = ["open1"]\nrobots = [5]\ntrials = 1\nmax_ticks = 5\n'


@pytest.mark.parametrize("extra, words", [
    ("trials = 100000000\n", "trials"),
    ('name = "../../escape"\n', "name"),
    ("[world]\nrab_noise = inf\n", "world: rab_noise"),
    ("[world]\nrab_drop = 2.0\n", "world: rab_drop"),
    ("[world]\nsubsteps = 0\n", "world: substeps"),
    ("failures = {fraction = 0.1, from = 100, until = 50}\n", "must come after `from`"),
])
def test_bad_specs_are_refused_before_any_trial(capsys, tmp_path, extra, words):
    base = SPEC.replace("trials = 1\n", "") if extra.startswith("trials") else SPEC
    spec = tmp_path / "s.toml"
    spec.write_text(base + extra if not extra.startswith("[") else base + extra)
    code, _, err = run(capsys, "experiment", str(spec), "--out", str(tmp_path / "o"), "--quiet")
    assert code == 2 and words in err
    assert not (tmp_path / "o" / "trials.sqlite").exists()


def test_one_behaviour_named_two_ways_is_refused(capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace('["behaviors/subgoal.fsm"]', '["behaviors/subgoal.fsm", "./behaviors/subgoal.fsm"]'))
    code, _, err = run(capsys, "experiment", str(spec), "--out", str(tmp_path / "o"), "--quiet")
    assert code == 2 and "again" in err


def test_a_spec_whose_out_is_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    code, _, err = run(capsys, "experiment", str(spec), "--out", str(tmp_path / "file"), "--quiet")
    assert code == 2 and "is a file" in err


ARENA = 'name = "x"\nsize = [8.0, 4.0]\ngoal = [6.0, 2.0]\n[nest]\nrect = [0.2, 0.5, 2.2, 3.5]\n'


@pytest.mark.parametrize("text, words", [
    (ARENA.replace("[8.0, 4.0]", "[inf, 4.0]"), "size[0]: Input should be a finite number"),
    (ARENA.replace("[8.0, 4.0]", "[1e12, 4.0]"), "size[0]: Input should be less than or equal to 1000"),
    (ARENA.replace("[6.0, 2.0]", "[nan, 2.0]"), "goal[0]: Input should be a finite number"),
    (ARENA + "[light]\nintensity = inf\n", "light.intensity: Input should be a finite number"),
    (ARENA + "[[obstacle]]\nrect = [3.0, 1.0, 1e300, 2.0]\n", "obstacle[0]"),
    (ARENA + "[[obstacle]]\nrect = [3.0, 0.5, 3.1, 0.6]\n" * 10_001, "at most 10000 items"),
])
def test_hostile_arenas_are_refused(capsys, tmp_path, text, words):
    path = tmp_path / "a.toml"
    path.write_text(text)
    code, _, err = run(capsys, "arena", "path", str(path))
    assert code == 2 and words in err


def test_a_huge_arena_asks_for_a_coarser_grid(capsys, tmp_path):
    path = tmp_path / "a.toml"
    path.write_text('name = "big"\nsize = [1000.0, 1000.0]\ngoal = [900.0, 500.0]\n[nest]\nrect = [1.0, 1.0, 20.0, 20.0]\n')
    code, _, err = run(capsys, "arena", "path", str(path))
    assert code == 2 and "use a resolution of at least" in err


def _trace(tmp_path, **change):
    """A small valid trace file, with arrays or meta replaced."""
    import numpy as np

    t, n = 4, 3
    arrays = {"position": np.zeros((t, n, 2), np.float32), "heading": np.zeros((t, n), np.float32),
              "state": np.zeros((t, n), np.int16), "led": np.zeros((t, n), np.int16),
              "alive": np.ones((t, n), bool), "fired": np.full((t, n), -1, np.int16),
              "tick": np.arange(t), "fired_count": np.zeros((t, 1), np.int32)}
    meta = {"format": "fsmlang-trace/1", "behavior": "b", "arena": "open1", "seed": 1, "robots": n,
            "tick_seconds": 0.1, "states": ["A"], "labels": ["a"], "colours": ["black", "red"],
            "transitions": [["A", "A"]], "landmarks": [], "summary": {}}
    meta = change.pop("meta", meta)
    arrays.update(change)
    path = tmp_path / "t.npz"
    with open(path, "wb") as f:
        np.savez_compressed(f, meta=np.array(meta if isinstance(meta, str) else json.dumps(meta)), **arrays)
    return path


@pytest.mark.parametrize("damage, words", [
    ("truncated", "not a readable fsmlang trace"),
    ("not a zip", "not a readable fsmlang trace"),
    ("meta not JSON", "not a readable fsmlang trace"),
    ("no position", "no position"),
    ("wrong shape", "`heading` has shape"),
    ("state out of range", "`state` holds values outside"),
    ("text array", "`led` is a <U1 array"),
    ("not finite", "not finite"),
    ("items without meta", "item arrays without meta.items"),
    ("items half there", "items without item_holder"),
    ("holder out of range", "`item_holder` holds values outside"),
    ("metrics without names", "meta.metrics is not a list"),
    ("metrics wrong shape", "`metrics` is a float64 array of shape (4, 3)"),
    ("extra undeclared", "do not match meta.extra"),
    ("extra wrong type", "`extra.v` is a float64 array"),
])
def test_damaged_traces_are_refused(capsys, tmp_path, damage, words):
    import numpy as np

    if damage == "truncated":
        path = _trace(tmp_path)
        path.write_bytes(path.read_bytes()[:200])
    elif damage == "not a zip":
        path = tmp_path / "t.npz"
        path.write_bytes(b"hello")
    elif damage == "meta not JSON":
        path = _trace(tmp_path, meta="{not json")
    elif damage == "no position":
        path = tmp_path / "t.npz"
        with open(path, "wb") as f:
            np.savez(f, meta=np.array("{}"))
    elif damage == "wrong shape":
        path = _trace(tmp_path, heading=np.zeros((4, 5), np.float32))
    elif damage == "state out of range":
        path = _trace(tmp_path, state=np.full((4, 3), 7, np.int16))
    elif damage == "text array":
        path = _trace(tmp_path, led=np.full((4, 3), "x"))
    elif damage in ("items without meta", "items half there", "holder out of range"):
        items = {"item_kind": np.zeros(2, np.int16), "item_position": np.zeros((4, 2, 2), np.float32),
                 "item_holder": np.full((4, 2), -1, np.int32), "item_delivered": np.zeros((4, 1), np.int32)}
        meta = {"states": ["A"], "labels": ["a"], "colours": ["black"], "items": [{"name": "food"}]}
        if damage == "items without meta":
            del meta["items"]
        elif damage == "items half there":
            del items["item_holder"]
        else:
            items["item_holder"][2, 1] = 3  # robot 3 of 3
        path = _trace(tmp_path, meta=meta, **items)
    elif damage == "metrics without names":
        path = _trace(tmp_path, metrics=np.zeros((4, 2)))
    elif damage == "metrics wrong shape":
        path = _trace(tmp_path, metrics=np.zeros((4, 3)),
                      meta={"states": ["A"], "labels": ["a"], "colours": ["black"], "metrics": ["m"]})
    elif damage == "extra undeclared":
        path = _trace(tmp_path, **{"extra.v": np.zeros((4, 3), np.float32)})
    elif damage == "extra wrong type":
        path = _trace(tmp_path, **{"extra.v": np.zeros((4, 3))},
                      meta={"states": ["A"], "labels": ["a"], "colours": ["black"],
                            "extra": [{"name": "v", "dtype": "float32"}]})
    else:
        path = _trace(tmp_path, position=np.full((4, 3, 2), np.nan, np.float32))
    for command in ("replay", "plot"):
        code, _, err = run(capsys, command, str(path), "-o", str(tmp_path / ("o.html" if command == "replay" else "o.png")))
        assert code == 2 and words in err, (command, err)


def test_a_trace_that_would_inflate_past_the_limit_is_refused_unread(capsys, tmp_path, monkeypatch):
    import numpy as np

    from runtime.sim import trace

    path = _trace(tmp_path, position=np.zeros((4, 3, 2), np.float32))
    monkeypatch.setattr(trace, "MAX_TRACE_BYTES", 100)
    code, _, err = run(capsys, "replay", str(path), "-o", str(tmp_path / "o.html"))
    assert code == 2 and "inflate to" in err


@pytest.mark.parametrize("damage", ["text", "zeros", "half", "other tables", "bad json", "no columns"])
def test_a_damaged_store_is_refused_on_resume(capsys, tmp_path, damage):
    import sqlite3

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "o"
    assert run(capsys, "experiment", str(spec), "--out", str(out), "--quiet", "--workers", "1")[0] == 0
    db = out / "trials.sqlite"
    for extra in ("-wal", "-shm"):
        (out / ("trials.sqlite" + extra)).unlink(missing_ok=True)
    data = db.read_bytes()
    if damage == "text":
        db.write_text("not a database")
    elif damage == "zeros":
        db.write_bytes(b"\0" * len(data))
    elif damage == "half":
        db.write_bytes(data[: len(data) // 2])
    else:
        with sqlite3.connect(db) as conn:
            if damage == "other tables":
                conn.executescript("DROP TABLE trials; CREATE TABLE trials (x INTEGER);")
            elif damage == "bad json":
                conn.execute("UPDATE trials SET state_counts_json = '{broken'")
            else:
                conn.executescript("DROP TABLE arenas; CREATE TABLE arenas (sha256 TEXT);")
    code, _, err = run(capsys, "experiment", str(spec), "--out", str(out), "--quiet", "--workers", "1",
                       "--resume")
    assert code == 2 and ("not a usable trials database" in err or "damaged rows" in err), err


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_a_sweep_killed_with_sigkill_leaves_no_worker_behind(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    spec = tmp_path / "s.toml"
    spec.write_text(SPEC.replace("trials = 1", "trials = 50").replace("max_ticks = 5", "max_ticks = 3000"))
    proc = subprocess.Popen([sys.executable, "-m", "fsmlang.cli", "experiment", str(spec), "--out",
                             str(tmp_path / "o"), "--workers", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children() -> list[int]:
        out = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if int(fields[1]) == proc.pid:
                    out.append(int(entry.name))
        return out

    deadline = time.monotonic() + 120
    while len(children()) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    workers = children()
    assert len(workers) >= 2
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        return state != "Z"

    deadline = time.monotonic() + 60
    while any(alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [p for p in workers if alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left


LONG = "a" * 300  # longer than a file name may be: the OS refuses it (ENAMETOOLONG)


@pytest.mark.parametrize("argv", [
    ["check", f"{LONG}.fsm"], ["fmt", f"{LONG}.fsm"], ["graph", f"{LONG}.fsm"], ["simulate", f"{LONG}.fsm"],
    ["simulate", BEHAVIOR, "--arena", LONG, "--quiet"], ["replay", f"{LONG}.npz"], ["experiment", f"{LONG}.toml"],
])
def test_names_the_os_refuses_are_no_such_file(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2 and "internal error" not in err and err.count("\n") == 1


def test_a_spec_naming_an_arena_the_os_refuses_is_a_clear_error(capsys, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'behaviors = ["{BEHAVIOR}"]\narenas = ["{LONG}"]\nrobots = [5]\ntrials = 1\nmax_ticks = 3\n')
    code, _, err = run(capsys, "experiment", str(spec), "--out", str(tmp_path / "out"), "--quiet")
    assert code == 2 and f"unknown arena `{LONG}`" in err
