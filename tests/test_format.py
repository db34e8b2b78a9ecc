"""`fsmlang fmt`: the canonical layout, its safety (the meaning never changes, the original is
never lost) and the command's exit codes.

Properties: for every shipped controller, every golden file that parses, and controllers made by
scrambling their whitespace, comments and semicolons, ``fmt(fmt(x)) == fmt(x)`` and the state
graph of ``fmt(x)`` is that of ``x`` (source positions aside).
"""

from __future__ import annotations

import functools
import os
import random
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fsmlang import format as fmt
from fsmlang.builder import load
from fsmlang.cli import main
from fsmlang.format import FormatError, format_text, tokens

ROOT = Path(__file__).resolve().parent.parent
BEHAVIORS = sorted((ROOT / "behaviors").rglob("*.fsm"))
GOLDEN = sorted((ROOT / "tests" / "golden" / "check").glob("*.fsm")) + sorted(
    (ROOT / "tests" / "golden" / "dot").glob("*.fsm"))


def _parses(path: Path) -> bool:
    try:
        tokens(path.read_text(encoding="utf-8"))
        return True
    except Exception:
        return False


PARSING = [p for p in GOLDEN if _parses(p)]
SMALL = [p for p in PARSING if len(p.read_text(encoding="utf-8")) < 1500]


def _comparable(compiled):
    """The graph without source positions (and `written` without its spacing), and the codes
    of the diagnostics (their messages may name line numbers)."""
    def strip(value):
        if isinstance(value, dict):
            return {k: ("".join(v.split()) if k == "written" else strip(v))
                    for k, v in value.items() if k not in ("location", "files")}
        if isinstance(value, list | tuple):
            return [strip(v) for v in value]
        return value
    graph = strip(compiled.graph.model_dump()) if compiled.graph is not None else None
    return graph, sorted(d.code for d in compiled.diagnostics)


@functools.cache
def _formatted(path: Path) -> str:
    return format_text(path.read_text(encoding="utf-8"), str(path))


def _same_meaning(path: Path, original: str, formatted: str, monkeypatch) -> None:
    monkeypatch.chdir(path.parent)  # includes resolve beside the file
    assert _comparable(load(path.name, formatted)) == _comparable(load(path.name, original))


# ---- the shipped controllers and the golden files ------------------------------------------


@pytest.mark.parametrize("path", BEHAVIORS + PARSING, ids=lambda p: str(p.relative_to(ROOT)))
def test_formatting_keeps_the_meaning_and_is_idempotent(path: Path, monkeypatch):
    original = path.read_text(encoding="utf-8")
    formatted = _formatted(path)
    assert format_text(formatted, str(path)) == formatted
    if path not in BEHAVIORS:  # those are built with their includes below
        _same_meaning(path, original, formatted, monkeypatch)
    # Every comment is still there, in order.
    comments = [t.value for t in tokens(original) if t.type == "COMMENT"]
    assert [t.value for t in tokens(formatted) if t.type == "COMMENT"] == comments


def test_the_shipped_behaviours_format_with_their_includes(tmp_path, monkeypatch):
    """Formatted together, subgoal.fsm and the fragment it includes build the same graph."""
    for path in BEHAVIORS:
        target = tmp_path / path.relative_to(ROOT / "behaviors")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(_formatted(path), encoding="utf-8")
    for name in ("subgoal.fsm", "subgoal_task_allocation.fsm"):
        monkeypatch.chdir(ROOT / "behaviors")
        before = _comparable(load(name))
        monkeypatch.chdir(tmp_path)
        assert _comparable(load(name)) == before and before[0] is not None


def test_the_shipped_behaviours_are_canonical():
    """What `fsmlang fmt --check behaviors` checks."""
    changed = [str(p.relative_to(ROOT)) for p in BEHAVIORS if _formatted(p) != p.read_text(encoding="utf-8")]
    assert not changed, f"run: fsmlang fmt {' '.join(changed)}"


# ---- generated controllers ------------------------------------------------------------------

SEPARATORS = [" ", "  ", "\n", "\n\n\n", "\t", " ; ", ";", "\n  ", " # a comment\n", "\n# own line\n", ";;\n"]


def _scramble(text: str, seed: int) -> str:
    """``text`` with the gaps between its tokens replaced at random: whitespace, semicolons and
    comments, which the grammar ignores."""
    rng = random.Random(seed)
    toks = [t for t in tokens(text) if t.type not in ("SEMICOLON",)]
    out, pos = [], 0
    for t in toks:
        start = t.pos
        gap = text[pos:start]
        if pos and rng.random() < 0.7:
            gap = rng.choice(SEPARATORS) if "\n" not in gap or rng.random() < 0.5 else gap
        if t.type == "COMMENT" and "\n" not in gap and pos:
            gap = rng.choice([" ", "  "])  # an end-of-line comment stays one
        out.append(gap if gap else " ")
        out.append(t.value)
        pos = start + len(t.value)
        if t.type == "COMMENT":
            out.append("\n")
            while pos < len(text) and text[pos] != "\n":
                pos += 1
    out.append("\n")
    scrambled = "".join(out)
    return scrambled.lstrip()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(SMALL), seed=st.integers(0, 2**32 - 1))
def test_scrambled_controllers_format_to_the_same_meaning(path: Path, seed: int, monkeypatch):
    original = path.read_text(encoding="utf-8")
    scrambled = _scramble(original, seed)
    formatted = format_text(scrambled)
    assert format_text(formatted) == formatted
    _same_meaning(path, scrambled, formatted, monkeypatch)
    # Scrambling changes no token: the same ones, comments and `;` aside.
    assert [(t.type, t.value) for t in tokens(formatted) if t.type not in ("COMMENT", "SEMICOLON")] == [
        (t.type, t.value) for t in tokens(original) if t.type not in ("COMMENT", "SEMICOLON")]


# ---- the layout -----------------------------------------------------------------------------

LAYOUT = [
    # spacing around operators, none inside brackets, unary minus, calls, `in UNIT`
    ('param gap=70cm*2"doc"\nvar v:length=-gap\n', 'param gap = 70cm * 2 "doc"\nvar v: length = -gap\n'),
    ("message D [ 2 ] { a : u8 in   cm @0 }\n", "message D[2] { a: u8 in cm @ 0 }\n"),
    ("state A{led if x>1 then red else blue move f( a ,b:2)}\n",
     "state A {\n  led if x > 1 then red else blue\n  move f(a, b: 2)\n}\n"),
    # statements side by side without `;` are split; with `;` they stay, stray `;` go
    ("state A { on entry {a=1;b=2;;} }\n", "state A { on entry { a = 1; b = 2 } }\n"),
    ("state A {\n  on entry { a = 1 b = 2 }\n}\n", "state A {\n  on entry {\n    a = 1\n    b = 2\n  }\n}\n"),
    ("param a = 1;\nparam b = 2;\n", "param a = 1\nparam b = 2\n"),
    # a `{` on its own line moves up; `} else` joins; blank lines: at most one, none at the ends
    ("\n\nstate A\n{\n\n  led red\n\n\n  move hold\n\n}\n\n\n",
     "state A {\n  led red\n\n  move hold\n}\n"),
    ("state A {\n  on tick {\n    if a {\n      b = 1\n    }\n    else {\n      b = 2\n    }\n  }\n}\n",
     "state A {\n  on tick {\n    if a {\n      b = 1\n    } else {\n      b = 2\n    }\n  }\n}\n"),
    # comments stay where they stand
    ("state A { # why\n# first\n  led red   # red\n\n    # last\n}\n",
     "state A {  # why\n  # first\n  led red  # red\n\n  # last\n}\n"),
    # continuation lines: under the expression, under the open bracket, clauses at +2
    ("transition t: A -> B\nwhen a and b\nor c\nthen {\nx = 1\n}\n",
     "transition t: A -> B\n  when a and b\n       or c\n  then {\n    x = 1\n  }\n"),
    ("state A {\nmove f(a,\nb) + g\n+ h\n}\n", "state A {\n  move f(a,\n         b) + g\n       + h\n}\n"),
    ("state A {\nmove if a then b\nelse if c\nthen d\nelse e\n}\n",
     "state A {\n  move if a then b\n       else if c\n            then d\n       else e\n}\n"),
    # doc strings of consecutive declarations align; a far longer line keeps one space
    ('param a = 1 "one"\nparam bbb = 22 "two"\nparam c = 3\n',
     'param a = 1     "one"\nparam bbb = 22  "two"\nparam c = 3\n'),
    ('var a = 1 "one"\nvar b = 2 "two"\nvar a_very_long_name_indeed = 3 "three"\n',
     'var a = 1  "one"\nvar b = 2  "two"\nvar a_very_long_name_indeed = 3 "three"\n'),
    ('var a = 1 "one"\n\nvar bbb = 2 "two"\n', 'var a = 1 "one"\n\nvar bbb = 2 "two"\n'),
    ("state A {\n}\n", "state A {}\n"),
    ("behavior x\r\nstate A initial {\r\n\tled red\r\n}\r\n", "behavior x\nstate A initial {\n  led red\n}\n"),
]


@pytest.mark.parametrize("source, expected", LAYOUT, ids=range(len(LAYOUT)))
def test_layout(source: str, expected: str):
    assert format_text(source) == expected
    assert format_text(expected) == expected


def test_a_new_statement_keyword_needs_no_layout_rule():
    """Which tokens start statements is read from the grammar's rules."""
    g = fmt.grammar()
    assert {"STATE", "TRANSITION", "PARAM", "VAR", "MESSAGE", "INCLUDE", "LED", "MOVE", "ON"} <= g.keyword_starts
    assert {"NAME", "IF"} <= g.statement_first and not {"NAME", "IF"} & g.keyword_starts
    assert g.callable_keywords == {"ENUM", "PICK_UP", "DROP"}


def test_the_formatter_refuses_to_change_a_token(monkeypatch):
    monkeypatch.setattr(fmt._Layout, "text", lambda self: "state B {}\n")
    with pytest.raises(FormatError, match="internal error"):
        format_text("state A {}\n")


# ---- the command ----------------------------------------------------------------------------

MESSY = "behavior   demo\nstate A initial{led red}\n"
CLEAN = "behavior demo\nstate A initial { led red }\n"


def test_check_names_the_files_and_changes_nothing(tmp_path, capsys):
    messy, clean = tmp_path / "messy.fsm", tmp_path / "sub" / "clean.fsm"
    clean.parent.mkdir()
    messy.write_text(MESSY)
    clean.write_text(CLEAN)
    assert main(["fmt", "--check", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert f"would reformat {messy}" in err and "clean.fsm" not in err
    assert messy.read_text() == MESSY
    assert main(["fmt", "--check", str(clean)]) == 0


def test_diff_prints_a_unified_diff(tmp_path, capsys):
    messy = tmp_path / "messy.fsm"
    messy.write_text(MESSY)
    assert main(["fmt", "--diff", str(messy)]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"--- {messy} (original)\n+++ {messy} (formatted)\n@@")
    assert "\n-state A initial{led red}\n" in out and "\n+state A initial { led red }\n" in out
    assert messy.read_text() == MESSY


def test_rewrites_in_place_keeping_the_mode(tmp_path, capsys):
    messy = tmp_path / "messy.fsm"
    messy.write_text(MESSY)
    os.chmod(messy, 0o640)
    assert main(["fmt", str(messy)]) == 0
    assert messy.read_text() == CLEAN and (messy.stat().st_mode & 0o777) == 0o640
    assert f"reformatted {messy}" in capsys.readouterr().err
    assert main(["fmt", str(messy)]) == 0 and "reformatted" not in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["messy.fsm"]  # no temporary left


def test_a_failed_write_leaves_the_original(tmp_path, capsys, monkeypatch):
    messy = tmp_path / "messy.fsm"
    messy.write_text(MESSY)

    def refuse(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(fmt.os, "replace", refuse)
    assert main(["fmt", str(messy)]) == 2
    assert capsys.readouterr().err.strip() == f"error: cannot write {messy}: No space left on device"
    assert messy.read_text() == MESSY
    assert sorted(p.name for p in tmp_path.iterdir()) == ["messy.fsm"]


@pytest.mark.parametrize("content, message", [
    (None, r"error: .*missing\.fsm: no such file"),
    (b"state A {}\n\xff\n", r"error: .*bad\.fsm:2: not UTF-8 text \(byte 0xff at offset 11\)"),
    (b"state A {\n  led red\n", r"error: .*bad\.fsm:2:\d+: E102 unexpected end of file \(help: .*\)"),
    (b"param gap = 70 cm\n", r"error: .*bad\.fsm:1:16: E101 unexpected `cm` \(help: .*70cm.*\)"),
])
def test_bad_input_is_one_error_line_and_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / ("missing.fsm" if content is None else "bad.fsm")
    if content is not None:
        path.write_bytes(content)
    good = tmp_path / "good.fsm"
    good.write_text(MESSY)
    assert main(["fmt", str(path), str(good)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and re.fullmatch(message, err[0]), err  # and good.fsm was still formatted
    assert good.read_text() == CLEAN
    if content is not None:
        assert path.read_bytes() == content


def test_stdin_to_stdout(monkeypatch, capsys):
    import io
    monkeypatch.setattr("sys.stdin", io.StringIO(MESSY))
    assert main(["fmt", "-"]) == 0
    assert capsys.readouterr().out == CLEAN


def test_usage_error_exits_2(capsys):
    assert main(["fmt"]) == 2
    assert main(["fmt", "--help"]) == 0
