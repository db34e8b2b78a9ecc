"""The kernels compiled on every core before a fresh machine's first tick
(runtime.sim.kernels.prebuild), and their shipped machine code (runtime.sim.kernels.shipped)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba.types as nt
import pytest

from runtime.sim.kernels import prebuild as pb
from runtime.sim.kernels import shipped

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


def test_the_work_is_grouped_by_kernel_the_longest_first():
    entries = [("a", 4.0, ()), ("b", 3.0, ()), ("c", 2.0, ()), ("c", 1.5, ()), ("d", 1.0, ()), ("e", 0.5, ())]
    groups = pb.by_weight(entries)
    assert sorted(e for g in groups for e in g) == sorted(entries)
    assert [[e[0] for e in g] for g in groups] == [["a"], ["c", "c"], ["b"], ["d"], ["e"]]


def _fake_list(monkeypatch, entries, log: Path, seconds: float = 0.0):
    """prebuild over ``entries`` whose "compiling" writes ``pid kernel time`` lines to ``log``
    (from whichever process takes the kernel)."""
    import time

    def compile_(group, found):
        for kernel, _, _ in group:
            time.sleep(seconds)
            with log.open("a") as f:
                f.write(f"{os.getpid()} {kernel} {time.monotonic()}\n")

    monkeypatch.setattr(pb, "read_manifest", lambda: entries)
    monkeypatch.setattr(pb, "dispatchers", lambda: {k: object() for k, _, _ in entries})
    monkeypatch.setattr(pb, "_cached", lambda dispatcher, sig: False)
    monkeypatch.setattr(pb, "_compile", compile_)
    monkeypatch.setattr(pb, "_considered", set())
    monkeypatch.setattr(pb, "_begun", None)
    monkeypatch.setattr(pb, "_listed", None)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="helpers are forked on Linux only")
def test_the_processes_share_the_kernels_each_compiled_once(monkeypatch, tmp_path):
    entries = [(f"m:k{i}", float(10 - i), ()) for i in range(8)]
    log = tmp_path / "log"
    _fake_list(monkeypatch, entries, log, seconds=0.05)
    assert pb.prebuild(processes=2) == 8
    lines = [line.split() for line in log.read_text().splitlines()]
    assert sorted(k for _, k, _ in lines) == sorted(k for k, _, _ in entries)  # each once
    assert len({pid for pid, _, _ in lines}) == 2  # this process and one helper
    assert pb._begun is None and pb.prebuild(processes=2) == 0  # all looked at: nothing more


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="helpers are forked on Linux only")
def test_begun_helpers_compile_while_this_process_works_and_prebuild_waits_for_them(monkeypatch, tmp_path):
    import time

    entries = [("m:a", 2.0, ()), ("m:b", 1.0, ()), ("m:occlude_pairs_serial", 1.0, ())]
    log = tmp_path / "log"
    _fake_list(monkeypatch, entries, log)
    pb.begin(processes=2, skip=("occlude_pairs",))
    time.sleep(1.0)  # this process's own work: reading the behaviour, say
    called = time.monotonic()
    assert pb.prebuild(processes=2) == 3  # the begun two, then the one it skipped
    lines = [line.split() for line in log.read_text().splitlines()]
    helper = [(k, float(t)) for pid, k, t in lines if int(pid) != os.getpid()]
    assert helper and all(t < called for _, t in helper)  # done before prebuild was called
    assert sorted(k for _, k, _ in lines) == ["m:a", "m:b", "m:occlude_pairs_serial"]
    assert pb._begun is None


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="helpers are forked on Linux only")
def test_while_this_process_waits_for_a_helper_the_watchers_hear_every_cores_count(monkeypatch, tmp_path):
    import time

    entries = [("m:a", 3.0, ()), ("m:b", 2.0, ()), ("m:c", 1.0, ())]
    parent = os.getpid()

    def compile_(group, found):  # a helper's kernel takes longer than this process's two
        time.sleep(1.5 if os.getpid() != parent else 0.3)

    _fake_list(monkeypatch, entries, tmp_path / "log")
    monkeypatch.setattr(pb, "_compile", compile_)
    heard = []
    monkeypatch.setattr(pb, "watchers", [lambda done, total: heard.append((done, total))])
    assert pb.prebuild(processes=2) == 3
    assert heard and {total for _, total in heard} == {3}
    assert heard[0][0] == 2  # this process's two done, the helper's one to come
    assert heard[-1] == (3, 3)  # and the end of the batch
    assert pb.progress() is None  # no batch under way any more


def test_a_skipped_kernel_waits_for_a_later_call_and_nothing_compiles_twice(monkeypatch):
    entries = [("m:a", 1.0, ()), ("m:occlude_pairs_serial", 2.0, ()), ("m:b", 1.0, ())]
    compiled = []
    monkeypatch.setattr(pb, "read_manifest", lambda: entries)
    monkeypatch.setattr(pb, "dispatchers", lambda: {k: object() for k, _, _ in entries})
    monkeypatch.setattr(pb, "_cached", lambda dispatcher, sig: False)
    monkeypatch.setattr(pb, "_compile", lambda share, found: compiled.extend(k for k, _, _ in share))
    monkeypatch.setattr(pb, "_considered", set())
    monkeypatch.setattr(pb, "_begun", None)
    monkeypatch.setattr(pb, "_listed", None)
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


def _prebuild_then_probe(tmp_path, use_shipped: bool) -> tuple[int, str]:
    """With an empty numba cache: how many signatures ``prebuild()`` found missing (the shipped
    machine code copied in first, or not), and which kernels the main job's first ticks then
    compiled themselves."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    code = (f"from runtime.sim.kernels import shipped; shipped.enabled = {use_shipped}; "
            "from runtime.sim.kernels.prebuild import prebuild; print(prebuild())")
    built = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                           text=True, timeout=600)
    assert built.returncode == 0, built.stderr
    assert built.stderr == ""  # the helpers exit quietly
    run = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    return int(built.stdout), run.stdout.strip()


@pytest.mark.slow  # compiles every listed kernel with an empty cache: ~20 s on 2 cores
def test_after_the_prebuild_the_main_jobs_first_ticks_compile_nothing(tmp_path):
    missing, compiled = _prebuild_then_probe(tmp_path, use_shipped=False)
    assert missing == len(pb.read_manifest())  # all missing from an empty cache
    assert compiled == "", f"compiled at the first ticks, not listed: {compiled}"


def test_with_the_shipped_machine_code_a_fresh_cache_compiles_nothing_before_or_at_the_first_ticks(tmp_path):
    if not shipped.fits():
        pytest.skip(f"the shipped machine code is not for this machine ({shipped.made_for()})")
    missing, compiled = _prebuild_then_probe(tmp_path, use_shipped=True)
    assert missing == 0, "the shipped machine code is not that of the kernels: run benchmarks/record_prebuild.py"
    assert compiled == "", f"compiled at the first ticks: {compiled}"


def test_the_shipped_machine_code_is_that_of_every_listed_kernel_as_its_source_stands():
    """Fails after a kernel's source changes until `NUMBA_CACHE_DIR=$(mktemp -d) python
    benchmarks/record_prebuild.py` writes its machine code anew."""
    if not shipped.fits():
        pytest.skip(f"the shipped machine code is not for this machine ({shipped.made_for()})")
    found = pb.dispatchers()
    stale = [kernel for kernel, _, sig in pb.read_manifest() if not shipped.holds(found[kernel], sig)]
    assert stale == [], (f"shipped machine code missing or out of date for {sorted(set(stale))}: "
                         "run NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/record_prebuild.py")


def test_a_kernel_whose_cache_here_is_fresh_keeps_it_and_one_without_gets_the_shipped_files(tmp_path, monkeypatch):
    target = pb.dispatchers()["runtime.sim.kernels.segments:seg_count"]
    here, folder, base = shipped._index(target)
    monkeypatch.setattr(shipped, "_index", lambda d: (here, tmp_path, base))
    monkeypatch.setattr(here, "_load_index", lambda: {})  # nothing fresh here
    assert shipped.seed([target]) == 1
    names = {p.name for p in tmp_path.iterdir()}
    assert f"{base}.nbi" in names and any(n.endswith(".nbc") for n in names)
    assert not any(n.endswith(".tmp") for n in names)
    monkeypatch.setattr(here, "_load_index", lambda: {"key": "data"})  # fresh here: left alone
    assert shipped.seed([target]) == 0
    monkeypatch.setattr(shipped, "enabled", False)
    monkeypatch.setattr(here, "_load_index", lambda: {})
    assert shipped.seed([target]) == 0


def test_the_runtime_has_numba_compile_for_a_generic_cpu():
    from numba.core.registry import cpu_target

    if os.environ.get("NUMBA_CPU_NAME", "generic") != "generic":
        pytest.skip("NUMBA_CPU_NAME set by the user")
    assert cpu_target.target_context.codegen().magic_tuple()[1] == shipped.GENERIC
