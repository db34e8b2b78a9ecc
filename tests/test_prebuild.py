"""The kernels compiled on every core before a fresh machine's first tick
(runtime.sim.kernels.prebuild)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba.types as nt
import pytest

from runtime.sim.kernels import prebuild as pb

ROOT = Path(__file__).resolve().parent.parent


def test_every_listed_kernel_exists_and_its_types_read_back_as_written():
    found = pb.dispatchers()
    entries = pb.read_manifest()
    assert entries, "prebuild.txt lists no kernel"
    for kernel, seconds, sig in entries:
        assert kernel in found, f"{kernel}: no such kernel (rerun python benchmarks/record_prebuild.py)"
        assert seconds >= 0
        assert ", ".join(pb.encode(t) for t in sig) == ", ".join(pb.encode(pb.decode(pb.encode(t))) for t in sig)


def test_types_are_written_as_numba_reads_them():
    arr = nt.Array(nt.float64, 2, "C")
    assert pb.encode(arr) == "float64[2]" and pb.decode("float64[2]") == arr
    tup = nt.Tuple((nt.Array(nt.int64, 1, "C"), nt.Array(nt.int32, 1, "C")))
    assert pb.decode(pb.encode(tup)) == tup
    assert pb.decode("bool") == nt.boolean and pb.decode("uint8") == nt.uint8
    assert pb.encode(nt.Array(nt.float64, 1, "A")) is None  # not C-contiguous: left to the call
    assert pb.encode(nt.Array(nt.float64, 1, "C", readonly=True)) is None
    with pytest.raises(ValueError):
        pb.decode("object")


def test_shares_balance_the_compile_seconds_and_keep_a_kernel_together():
    entries = [("a", 4.0, ()), ("b", 3.0, ()), ("c", 2.0, ()), ("c", 1.5, ()), ("d", 1.0, ()), ("e", 0.5, ())]
    parts = pb.shares(entries, 2)
    assert sorted(e for part in parts for e in part) == sorted(entries)
    # longest first, each to the share with least: a 4, c 3.5 (both its signatures), b 3 to c's
    # share, d 1 and e 0.5 to a's
    assert [sorted({e[0] for e in part}) for part in parts] == [["a", "d", "e"], ["b", "c"]]
    assert [sum(e[1] for e in part) for part in parts] == [5.5, 6.5]
    assert [len(p) for p in pb.shares(entries[:1], 4)] == [1]  # no empty shares


def test_a_skipped_kernel_waits_for_a_later_call_and_nothing_compiles_twice(monkeypatch):
    entries = [("m:a", 1.0, ()), ("m:occlude_pairs_serial", 2.0, ()), ("m:b", 1.0, ())]
    compiled = []
    monkeypatch.setattr(pb, "read_manifest", lambda: entries)
    monkeypatch.setattr(pb, "dispatchers", lambda: {k: object() for k, _, _ in entries})
    monkeypatch.setattr(pb, "_cached", lambda dispatcher, sig: False)
    monkeypatch.setattr(pb, "_compile", lambda share, found: compiled.extend(k for k, _, _ in share))
    monkeypatch.setattr(pb, "_considered", set())
    assert pb.prebuild(processes=1, skip=("occlude_pairs",)) == 2
    assert sorted(compiled) == ["m:a", "m:b"]
    assert pb.prebuild(processes=1) == 1  # the run that needs it
    assert compiled[2:] == ["m:occlude_pairs_serial"]
    assert pb.prebuild(processes=1) == 0
    monkeypatch.setattr(pb, "enabled", False)
    monkeypatch.setattr(pb, "_considered", set())
    assert pb.prebuild(processes=1) == 0 and len(compiled) == 3


def test_sensing_in_an_arena_without_obstacles_calls_no_line_of_sight_kernel(monkeypatch):
    import fsmlang
    from runtime.sim import kernels
    from runtime.sim.arena import load_arena
    from runtime.sim.sensors import kernels_unused
    from runtime.sim.simulate import simulate
    from runtime.sim.world import WorldConfig

    open1, obstacle1 = load_arena("open1"), load_arena("obstacle1")
    unused = kernels_unused(open1, WorldConfig())
    assert unused and kernels_unused(obstacle1, WorldConfig()) == ()
    assert kernels_unused(obstacle1, WorldConfig(line_of_sight=False)) == unused
    listed = [k for k, _, _ in pb.read_manifest()]
    for name in unused:  # names the list knows, so that the skip skips something
        assert any(pb._named(k, (name,)) for k in listed), name

    def called(*args):
        raise AssertionError("a line-of-sight kernel was called")

    for name in unused:
        monkeypatch.setattr(kernels, name, called)
    simulate(fsmlang.load(ROOT / "behaviors" / "subgoal.fsm"), open1, 30, seed=1, max_ticks=20)
    with pytest.raises(AssertionError, match="line-of-sight"):
        simulate(fsmlang.load(ROOT / "behaviors" / "subgoal.fsm"), obstacle1, 30, seed=1, max_ticks=20)


PROBE = """
import sys
from numba.core import event
compiled = []
class Seen(event.Listener):
    def on_start(self, ev):
        fn = getattr(ev.data.get("dispatcher"), "py_func", None)
        if (getattr(fn, "__module__", "") or "").startswith("runtime."):
            compiled.append(fn.__name__)
    def on_end(self, ev):
        pass
event.register("numba:compile", Seen())
import fsmlang
from runtime.sim.arena import load_arena
from runtime.sim.kernels import prebuild
from runtime.sim.simulate import simulate
prebuild.enabled = False  # the run's own call: off, to see what the first tick compiles itself
simulate(fsmlang.load("behaviors/subgoal.fsm"), load_arena("open1"), 100, seed=1, max_ticks=2)
print(",".join(sorted(set(compiled))))
"""


@pytest.mark.slow  # compiles every listed kernel with an empty cache: ~20 s on 2 cores
def test_after_the_prebuild_the_main_jobs_first_ticks_compile_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    built = subprocess.run([sys.executable, "-c", "from runtime.sim.kernels.prebuild import prebuild; "
                            "print(prebuild())"], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=600)
    assert built.returncode == 0, built.stderr
    assert int(built.stdout) == len(pb.read_manifest())  # all missing from an empty cache
    assert built.stderr == ""  # the helpers exit quietly
    run = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "", f"compiled at the first ticks, not listed: {run.stdout.strip()}"
