"""Golden files: the diagnostics of small bad controllers, the text renderer, the DOT export.

* ``tests/golden/check/NNN_what.fsm`` beside ``NNN_what.expected``: the exact set of
  ``LINE:COL CODE`` the file produces, one per line;
* ``tests/golden/check/053_first_try.txt``: the text renderer's output for one file, verbatim;
* ``tests/golden/dot/NAME.fsm`` beside ``NAME.dot`` (and ``NAME.guards.dot`` for the files in
  ``GUARDS``), plus the paper's controllers from ``behaviors/``.

Regenerate after a deliberate change, then review the diff:

    UPDATE_GOLDEN=1 python -m pytest tests/test_golden.py

Without ``UPDATE_GOLDEN`` every mismatch fails.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

from fsmlang.builder import load
from fsmlang.cli import main
from fsmlang.diagnostics import CODES, render_text

ROOT = Path(__file__).resolve().parent.parent
CHECK = ROOT / "tests" / "golden" / "check"
DOT = ROOT / "tests" / "golden" / "dot"
UPDATE = bool(os.environ.get("UPDATE_GOLDEN"))

CHECK_FILES = sorted(CHECK.glob("*.fsm"))
DOT_FILES = sorted(DOT.glob("*.fsm"))
GUARDS = {"relay"}  # golden/dot files also drawn with --guards
PAPER = ["subgoal", "subgoal_task_allocation"]  # behaviors/NAME.fsm -> golden/dot/paper_NAME.dot
TEXT_GOLDEN = "053_first_try"

# Codes that no golden file can show, and the test that produces each one instead.
NAMED_TESTS = {
    "E103": "tests/test_pathological.py::test_five_megabyte_file_is_refused",
}


def _diagnostics(name: str, monkeypatch):
    # Load from inside the folder, so paths in messages and includes are short and stable.
    monkeypatch.chdir(CHECK)
    return load(name)


def _read_expected(path: Path) -> set[tuple[int, int, str]]:
    found = set()
    for raw in path.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where, code = line.split()
        row, col = where.split(":")
        found.add((int(row), int(col), code))
    return found


def _compare_text(path: Path, actual: str) -> None:
    if UPDATE:
        path.write_text(actual)
        return
    assert path.exists(), f"{path} is missing; run UPDATE_GOLDEN=1 python -m pytest tests/test_golden.py"
    assert actual == path.read_text(), f"{path.name} differs; UPDATE_GOLDEN=1 regenerates it (then review the diff)"


# ---- diagnostics ------------------------------------------------------------------------------


def test_there_are_enough_golden_files():
    assert len(CHECK_FILES) >= 30
    for fsm in CHECK_FILES:
        assert fsm.with_suffix(".expected").exists() or UPDATE, f"{fsm.name} has no .expected"


@pytest.mark.parametrize("fsm", CHECK_FILES, ids=[f.stem for f in CHECK_FILES])
def test_golden_diagnostics(fsm: Path, monkeypatch):
    compiled = _diagnostics(fsm.name, monkeypatch)
    actual = {(d.span.line, d.span.column, d.code) for d in compiled.diagnostics}
    expected_path = fsm.with_suffix(".expected")
    if UPDATE:
        expected_path.write_text("".join(f"{r}:{c} {code}\n" for r, c, code in sorted(actual)))
        return
    expected = _read_expected(expected_path)
    assert actual == expected, render_text(compiled.diagnostics, compiled.sources)
    # Every golden file is bad: it must say something.
    assert compiled.diagnostics


@pytest.mark.parametrize("fsm", CHECK_FILES, ids=[f.stem for f in CHECK_FILES])
def test_golden_diagnostics_are_well_formed(fsm: Path, monkeypatch):
    compiled = _diagnostics(fsm.name, monkeypatch)
    for d in compiled.diagnostics:
        assert d.code in CODES
        assert d.message and (d.message[0].islower() or d.message[0] in "`0123456789-"), d.message
        lines = compiled.sources[d.span.path].split("\n")
        assert 1 <= d.span.line <= len(lines)
        assert 1 <= d.span.column <= len(lines[d.span.line - 1]) + 1
        assert (d.span.end_line, d.span.end_column) >= (d.span.line, d.span.column)


def test_every_code_is_covered():
    """A new code in CODES needs a golden file (or a named test) that produces it."""
    covered = set()
    for expected in CHECK.glob("*.expected"):
        covered |= {code for _, _, code in _read_expected(expected)}
    for code, test in NAMED_TESTS.items():
        file, name = test.split("::")
        tree = ast.parse((ROOT / file).read_text())
        assert name in {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}, test
        covered.add(code)
    missing = sorted(set(CODES) - covered)
    assert not missing, f"no golden file or named test produces {missing}"
    assert not covered - set(CODES), f"unknown codes in golden files: {sorted(covered - set(CODES))}"


def test_text_renderer_matches_golden(monkeypatch):
    compiled = _diagnostics(f"{TEXT_GOLDEN}.fsm", monkeypatch)
    text = render_text(compiled.diagnostics, compiled.sources) + "\n"
    _compare_text(CHECK / f"{TEXT_GOLDEN}.txt", text)


def test_text_renderer_shape(monkeypatch):
    """path:line:col: CODE message, the source line, a caret under the span, a help line."""
    compiled = _diagnostics("002_unit_after_space.fsm", monkeypatch)
    lines = render_text(compiled.diagnostics, compiled.sources).splitlines()
    assert lines[0] == "002_unit_after_space.fsm:3:16: E101 unexpected `cm`"
    assert lines[1] == "   3 | param gap = 70 cm"
    assert lines[2] == "                      ^^"
    assert lines[3].startswith("  help: ") and "70cm" in lines[3]
    assert lines[4] == "1 error, 0 warnings"


# ---- DOT --------------------------------------------------------------------------------------


def _graph(path: Path, capsys, *flags: str) -> str:
    capsys.readouterr()
    assert main(["graph", str(path), *flags]) == 0, capsys.readouterr().err
    return capsys.readouterr().out


def test_there_are_dot_golden_files():
    assert len(DOT_FILES) >= 3
    assert GUARDS <= {f.stem for f in DOT_FILES}


@pytest.mark.parametrize("fsm", DOT_FILES, ids=[f.stem for f in DOT_FILES])
def test_golden_dot(fsm: Path, capsys):
    compiled = load(str(fsm))
    assert not compiled.diagnostics, render_text(compiled.diagnostics, compiled.sources)
    _compare_text(fsm.with_suffix(".dot"), _graph(fsm, capsys))
    if fsm.stem in GUARDS:
        _compare_text(fsm.with_suffix(".guards.dot"), _graph(fsm, capsys, "--guards"))


@pytest.mark.parametrize("name", PAPER)
def test_golden_dot_of_the_paper_controllers(name: str, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    _compare_text(DOT / f"paper_{name}.dot", _graph(Path("behaviors") / f"{name}.fsm", capsys))


def test_dot_golden_files_show_what_they_are_for():
    """The DOT goldens cover a conditional LED, a terminal state and a multi-source edge."""
    texts = {f.stem: f.with_suffix(".dot").read_text() for f in DOT_FILES}
    joined = "\n".join(texts.values())
    assert "wedged" in joined  # a state whose LED changes
    assert 'peripheries="2"' in joined  # a terminal state
    guarded = (DOT / "relay.guards.dot").read_text()
    assert "time_in_state > " in guarded and "\\n" in guarded
    # a transition with several sources draws one edge per source, all with its label
    relay = load(str(DOT / "relay.fsm")).graph
    multi = [tr for tr in relay.transitions if len(tr.sources) > 1]
    assert multi
    from fsmlang.export import edge_label, edges

    for tr, src, number in edges(relay):
        if tr in multi:
            assert f'"{src}" -> "{tr.target}" [label="{edge_label(tr, number)}"' in texts["relay"]
    # each edge says when it is tried from its source: 1. for the first, 2. for the next
    assert '[label="1. ' in texts["relay"] and '[label="2. ' in texts["relay"]
