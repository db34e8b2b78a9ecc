"""The exit contract under mutation (issue 23, item 6): every mutant of a shipped or library
controller, an arena, an experiment spec or a trace ends with exit 0, 1 or 2, without "internal
error" or a traceback, and a controller mutant that checks clean simulates 20 ticks without
exit 3. The fuzzer is tests/fuzz.py (seeded, so a failure's recipe reruns it:
``python tests/fuzz.py --case RECIPE``); ``python tests/fuzz.py --subprocess N`` runs cases in
child processes to catch native crashes.

The quick tier runs about 190 cases in-process (about 10 s); the slow tier 2,400, with the operators
that make huge inputs (thousands of lines, thousands of obstacles, arenas kilometres wide).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fuzz  # noqa: E402

QUICK = {"controller": 100, "behavior": 6, "arena": 30, "spec": 12, "trace": 40}
"""Case counts of the quick tier: "controller" mutates the golden files (small, fast to check),
"behavior" the shipped behaviours with one gentle operator (most check clean and are simulated:
about half a second each)."""
SLOW = {"controller": 1000, "arena": 500, "spec": 300, "trace": 600}
"""Case counts of the slow tier (half the controllers are shipped behaviours; a few minutes)."""
QUICK_SEED, SLOW_SEED = 0, 1


def no_failures(found: dict, extra: str = "") -> None:
    """Fail with one entry per distinct failure (its signature, message, recipe and commands)."""
    if found:
        pytest.fail(fuzz.failure_message(found) + (f"\n{extra}" if extra else ""), pytrace=False)


@pytest.fixture(scope="module")
def quick_fuzzer(tmp_path_factory):
    return fuzz.Fuzzer(tmp_path_factory.mktemp("fuzz-quick"), seed=QUICK_SEED)


@pytest.fixture(scope="module")
def quick_controllers(quick_fuzzer):
    stats: dict = {}
    corpus = fuzz.controller_corpus()
    golden = [c for c in corpus if c.startswith("tests/")]
    shipped = [c for c in corpus if c.startswith("behaviors/")]
    found = quick_fuzzer.failures("controller", QUICK["controller"], sources=golden, stats=stats)
    found.update(quick_fuzzer.failures("controller", QUICK["behavior"], sources=shipped,
                                       stats=stats, weights=fuzz.GENTLE_WEIGHTS))
    return found, stats


# --------------------------------------------------------------------------- the harness itself


def test_cases_are_deterministic(tmp_path):
    a, b = fuzz.Fuzzer(tmp_path / "a", seed=7), fuzz.Fuzzer(tmp_path / "b", seed=7)
    for kind in ("controller", "arena", "spec"):
        for i in range(15):
            ca, cb = a.case(kind, i), b.case(kind, i)
            assert (ca.recipe, ca.files, ca.steps) == (cb.recipe, cb.files, cb.steps)
            again = a.build(ca.kind, ca.index, ca.source, ca.ops)  # the recipe rebuilds it
            assert again.files == ca.files and again.steps == ca.steps
    other = fuzz.Fuzzer(tmp_path / "c", seed=8)
    assert [other.case("controller", i).recipe for i in range(15)] != \
        [a.case("controller", i).recipe for i in range(15)]


def test_trace_cases_are_deterministic(quick_fuzzer):
    again = fuzz.Fuzzer(quick_fuzzer.workdir, seed=QUICK_SEED)  # the same base trace, read back
    for i in range(10):
        assert again.case("trace", i).files == quick_fuzzer.case("trace", i).files


SAMPLE = (fuzz.REPO / "behaviors" / "subgoal.fsm").read_text(encoding="utf-8")


@pytest.mark.parametrize("op", sorted(fuzz.TEXT_OPS))
def test_each_text_operator_changes_the_text(op):
    outs = {fuzz.mutate_text(SAMPLE, [f"{op}@{seed}"]) for seed in range(8)}
    assert any(o != SAMPLE for o in outs)


def test_extreme_numbers_land_in_the_text():
    out = fuzz.mutate_text("param a = 40cm\n", ["extreme_number@1"])
    assert out != "param a = 40cm\n" and out.startswith("param a = ") and out.endswith("cm\n")
    assert out[len("param a = "):-3] in fuzz.EXTREME_NUMBERS


def test_tokens_join_back():
    for path in fuzz.controller_corpus():
        text = (fuzz.REPO / path).read_text(encoding="utf-8", errors="surrogateescape")
        assert "".join(t for _, t in fuzz.tokens(text)) == text


def test_toml_writer_round_trips():
    import tomllib

    for path in fuzz.arena_corpus() + fuzz.spec_corpus()[1:]:
        data = tomllib.loads((fuzz.REPO / path).read_text(encoding="utf-8"))
        assert tomllib.loads(fuzz.dump_toml(data)) == data
    odd = {"a": float("inf"), "b": [1, "x\n\x00"], "t": {"k": -1.5}, "o": [{"rect": [1, 2]}]}
    assert tomllib.loads(fuzz.dump_toml(odd)) == odd
    assert "9" * 5000 in fuzz.dump_toml({"n": fuzz.Raw("9" * 5000)})


@pytest.mark.parametrize("kind, ops", [
    ("arena", fuzz.ARENA_OPS), ("spec", fuzz.SPEC_OPS)])
def test_each_value_operator_changes_the_file(tmp_path, kind, ops):
    fz = fuzz.Fuzzer(tmp_path)
    source = "arenas/obstacle1.toml" if kind == "arena" else "tiny"
    base = fz.build(kind, 0, source, ("cmd@0",)).files
    for op in ops:
        changed = [fz.build(kind, 0, source, (f"{op}@{s}", "cmd@0")).files != base for s in range(6)]
        assert any(changed), op


@pytest.mark.parametrize("op", sorted(fuzz.TRACE_OPS) + ["zip.op", "zip.huge_header"])
def test_each_trace_operator_changes_the_trace(quick_fuzzer, op):
    base = quick_fuzzer.build("trace", 0, "trace", ("cmd@0",)).files["trace.npz"]
    outs = [quick_fuzzer.build("trace", 0, "trace", (f"{op}@{s}", "cmd@0")).files["trace.npz"]
            for s in range(6)]
    assert any(o != base for o in outs)


def test_the_base_trace_is_a_real_trace(quick_fuzzer):
    arrays, meta = quick_fuzzer.base_trace()
    assert arrays["position"].shape == (20, 5, 2) and meta["robots"] == 5
    case = quick_fuzzer.build("trace", 0, "trace", ("cmd@0",))
    code, output = fuzz.run_case(case, quick_fuzzer.case_dir(case))
    assert code == 0, output


def test_trace_changes_says_what_changed(quick_fuzzer):
    base = quick_fuzzer.base_trace()
    arrays, meta = quick_fuzzer.base_trace()
    meta["tick_seconds"] = []
    arrays["state"] = arrays["state"].astype(np.float64)
    del arrays["led"]
    said = fuzz.trace_changes(fuzz.write_npz(arrays, meta, compress=True), base)
    assert "meta.tick_seconds = []" in said and "`led` missing" in said
    assert "`state` declared <f8 (20, 5)" in said
    assert fuzz.trace_changes(fuzz.write_npz(*base, compress=False), base).startswith("no change")
    assert "not a readable zip" in fuzz.trace_changes(b"PK\x03\x04junk", base)


@pytest.mark.slow
def test_the_unmutated_corpus_keeps_the_contract(tmp_path):
    """The seeds themselves: controllers check (golden ones with their findings) and the shipped
    ones simulate, shipped arenas load, the tiny spec runs its trial."""
    fz = fuzz.Fuzzer(tmp_path)
    sources = [s for s in fuzz.controller_corpus() if s.startswith("behaviors/")
               or "include" in s or s.endswith(("011_undefined_state.fsm", "029_dead_end.fsm"))]
    assert len(sources) >= 6
    for source in sources:
        case = fz.build("controller", 0, source, ("cmd@0",))
        out = fz.execute(case)
        assert not out.failed, out.output
        if source.startswith("behaviors/"):
            assert out.code == 0 and "$ fsmlang simulate" in out.output, out.output
        else:
            assert out.code in (0, 1), out.output
    for source in fuzz.arena_corpus()[:2]:
        out = fz.execute(fz.build("arena", 0, source, ("cmd@1",)))
        assert out.code == 0 and not out.failed, out.output
    out = fz.execute(fz.build("spec", 0, "tiny", ("cmd@0",)))
    assert out.code == 0 and "--limit 1" in out.output and "1 trials run" in out.output, out.output


def test_run_case_reports_an_internal_error(tmp_path, monkeypatch):
    import fsmlang.commands

    def broken(args):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(fsmlang.commands, "check", broken)
    case = fuzz.Case("controller", 0, "x.fsm", (), {"x.fsm": b"behavior x\n"},
                     (fuzz.Step(("check", "x.fsm")),), "x.fsm")
    code, output = fuzz.run_case(case, tmp_path)
    assert code == 3
    assert "internal error: ZeroDivisionError: planted" in output
    out = fuzz.execute(case, tmp_path)
    assert out.failed and out.signature.startswith("ZeroDivisionError at ")


def test_run_case_reports_a_hang(tmp_path, monkeypatch):
    import fsmlang.commands

    def stuck(args):
        for _ in range(600):
            time.sleep(0.05)
        return 0

    monkeypatch.setattr(fsmlang.commands, "check", stuck)
    case = fuzz.Case("controller", 0, "x.fsm", (), {"x.fsm": b"behavior x\n"},
                     (fuzz.Step(("check", "x.fsm")),), "x.fsm")
    out = fuzz.execute(case, tmp_path, timeout=0.3)
    assert out.code == fuzz.TIMEOUT_EXIT and out.signature.startswith("hang in check")


def test_run_case_passes_a_clean_case_and_skips_simulate_after_findings(tmp_path):
    good = fuzz.REPO / "tests" / "golden" / "check" / "011_undefined_state.fsm"
    case = fuzz.Case("controller", 0, "c.fsm", (), {"c.fsm": good.read_bytes()},
                     (fuzz.Step(("check", "c.fsm")),
                      fuzz.Step(("simulate", "c.fsm", *fuzz.SIM_ARGS), only_if_clean=True)), "c.fsm")
    code, output = fuzz.run_case(case, tmp_path)
    assert code == 1 and "$ fsmlang simulate" not in output and "Restng" in output


def test_a_memory_runaway_is_a_memory_error_not_the_oom_killer(tmp_path, monkeypatch):
    import fsmlang.commands

    def greedy(args):
        return len(np.ones(fuzz.MEMORY_HEADROOM * 2, dtype=np.uint8))

    monkeypatch.setattr(fsmlang.commands, "check", greedy)
    case = fuzz.Case("controller", 0, "x.fsm", (), {"x.fsm": b"behavior x\n"},
                     (fuzz.Step(("check", "x.fsm")),), "x.fsm")
    out = fuzz.execute(case, tmp_path)
    assert out.code == 3 and out.signature.startswith("MemoryError at "), out.signature


def test_subprocess_mode_agrees_with_in_process(tmp_path):
    fz = fuzz.Fuzzer(tmp_path)
    case = fz.build("controller", 0, "tests/golden/check/011_undefined_state.fsm", ("cmd@0",))
    sub = fuzz.execute_subprocess(case, fz.case_dir(case), timeout=120)
    here = fz.execute(case)
    assert (sub.code, sub.failed) == (here.code, here.failed) == (1, False)


def test_reduction_keeps_the_failure_and_shrinks(tmp_path, monkeypatch):
    import fsmlang.commands

    real = fsmlang.commands.check

    def fragile(args):  # a planted bug: any file holding "Restng" crashes the checker
        if "Restng" in Path(args.paths[0]).read_text(errors="replace"):
            raise KeyError("Restng")
        return real(args)

    monkeypatch.setattr(fsmlang.commands, "check", fragile)
    fz = fuzz.Fuzzer(tmp_path)
    case = fz.build("controller", 0, "tests/golden/check/011_undefined_state.fsm", ("cmd@0",))
    out = fz.execute(case)
    assert out.failed
    small = fuzz.reduce_case(fz, case, out.signature, budget=200)
    assert small.size() < case.size() and b"Restng" in small.files[small.target]
    assert fz.execute(small).signature == out.signature
    assert "Restng" in fuzz.render_report({out.signature: (small, fz.execute(small))})


# --------------------------------------------------------------------------- quick tier


def test_quick_controllers_keep_the_contract(quick_controllers):
    found, _ = quick_controllers
    no_failures(found)


def test_quick_controllers_reach_the_simulator(quick_controllers):
    """Enough mutants check clean that the 20-tick simulation is exercised."""
    _, stats = quick_controllers
    assert stats["cases"] == QUICK["controller"] + QUICK["behavior"]
    assert stats.get("simulated", 0) >= 2, stats


@pytest.mark.parametrize("kind", ["arena", "spec", "trace"])
def test_quick_fuzz_keeps_the_contract(quick_fuzzer, kind):
    sources = ["tiny"] if kind == "spec" else None  # one trial of 5 robots; shipped sweeps below
    found = quick_fuzzer.failures(kind, QUICK[kind], sources=sources)
    no_failures(found)


def test_quick_fuzz_runs_shipped_specs(quick_fuzzer):
    """The shipped sweeps (cut to one arena and one swarm size) are mutated too."""
    found = quick_fuzzer.failures("spec", 2, sources=fuzz.spec_corpus()[1:])
    no_failures(found)


# --------------------------------------------------------------------------- slow tier


@pytest.mark.slow
@pytest.mark.parametrize("kind", fuzz.KINDS)
def test_slow_fuzz_keeps_the_contract(tmp_path, kind):
    fz = fuzz.Fuzzer(tmp_path, seed=SLOW_SEED, heavy=True)
    stats: dict = {}
    found = fz.failures(kind, SLOW[kind], stats=stats)
    no_failures(found, f"exit codes: {json.dumps(stats['codes'])}")
