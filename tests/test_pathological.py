"""Hostile input through the command line: a diagnostic or exit 2, never a traceback. (How fast
the checker is on such input is measured by benchmarks/check_bench.py, not asserted here.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from fsmlang.cli import main
from fsmlang.model import StateGraph
from fsmlang.parser import MAX_BYTES, MAX_DEPTH

HEAD = "behavior deep\nstate A initial {\n  led red\n}\nvar a = 1\n"


def check(capsys, path: Path, *flags: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["check", *flags, str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def test_empty_file(capsys, tmp_path):
    path = tmp_path / "empty.fsm"
    path.write_text("")
    code, out, _ = check(capsys, path)
    assert code == 1 and "E106" in out


def test_only_whitespace_and_comments(capsys, tmp_path):
    path = tmp_path / "blank.fsm"
    path.write_text("\n\n   # nothing here\n\t\n")
    code, out, _ = check(capsys, path)
    assert code == 1 and "E106" in out


@pytest.mark.parametrize("junk", ["\x00", "\x00\x01\x02\x7f", "\x1b[31m", "\ufeff", "\u200b", "\U0001f916"])
def test_control_characters_are_a_diagnostic(capsys, tmp_path, junk):
    path = tmp_path / "junk.fsm"
    path.write_text(f"behavior x\nstate A initial {{\n  led red {junk}\n}}\n", encoding="utf-8")
    code, out, _ = check(capsys, path)
    assert code == 1 and "E100" in out and f"{path}:3:11" in out


def test_binary_bytes_that_are_valid_utf8(capsys, tmp_path):
    path = tmp_path / "bin.fsm"
    path.write_bytes(bytes(range(0, 128)) * 4)
    code, out, _ = check(capsys, path)
    assert code == 1 and "E100" in out


def test_invalid_utf8_names_the_file(capsys, tmp_path):
    path = tmp_path / "latin1.fsm"
    path.write_bytes("behavior x\n# caf\u00e9\n".encode("latin-1"))
    code, out, err = check(capsys, path)
    assert code == 2 and out == ""
    assert str(path) in err and "UTF-8" in err and ":2:" in err


def test_invalid_utf8_in_an_included_file(capsys, tmp_path):
    (tmp_path / "frag.fsm").write_bytes(b"fragment f\n\xff\xfe\n")
    path = tmp_path / "main.fsm"
    path.write_text('behavior x\ninclude "frag.fsm"\nstate A initial {\n  led red\n}\n'
                    "transition go: A -> A when on_nest\n")
    code, out, _ = check(capsys, path)
    assert code == 1 and "E105" in out and "UTF-8" in out


def test_missing_file(capsys, tmp_path):
    code, out, err = check(capsys, tmp_path / "nope.fsm")
    assert code == 2 and "nope.fsm" in err and "no such file" in err


def test_a_directory(capsys, tmp_path):
    code, out, err = check(capsys, tmp_path)
    assert code == 2 and "directory" in err


def test_a_directory_for_graph_and_dump(capsys, tmp_path):
    for command in (["graph"], ["dump"]):
        capsys.readouterr()
        assert main([*command, str(tmp_path)]) == 2
        assert "directory" in capsys.readouterr().err


def test_an_unreadable_include(capsys, tmp_path):
    (tmp_path / "sub").mkdir()
    path = tmp_path / "main.fsm"
    path.write_text('behavior x\ninclude "sub"\nstate A initial {\n  led red\n}\ntransition go: A -> A when on_nest\n')
    code, out, _ = check(capsys, path)
    assert code == 1 and "E105" in out


def test_five_megabyte_file_is_refused(capsys, tmp_path):
    """E103: refused before parsing, so it is quick."""
    path = tmp_path / "big.fsm"
    line = "param p = 1  # " + "x" * 80 + "\n"
    path.write_text("behavior big\n" + line * (5_000_000 // len(line)))
    assert path.stat().st_size > MAX_BYTES
    code, out, _ = check(capsys, path)
    assert code == 1 and f"{path}:1:1: E103" in out


def test_one_huge_line(capsys, tmp_path):
    """A file of one 5 MB line: E103, and the rendered source line is cut to its neighbourhood."""
    path = tmp_path / "line.fsm"
    path.write_text("behavior big " + "x" * 5_000_000)
    code, out, _ = check(capsys, path)
    assert code == 1 and "E103" in out and len(out) < 2000


def _nested(tmp_path: Path, name: str, guard: str) -> Path:
    path = tmp_path / f"{name}.fsm"
    path.write_text(HEAD + f"transition go: A -> A when {guard}\n")
    return path


N = 100_000
DEEP = {
    "parentheses": "(" * N + "on_nest" + ")" * N,
    "negation": "0s > " + "-(" * N + "time_in_state" + ")" * N,
    "sum": "0 < " + "a+(" * N + "a" + ")" * N,
    "call": "camera.sees(" * N + "red" + ")" * N,
    "not": "not " * 10_000 + "on_nest",
    "left_sum": "0 < " + "a + " * 5_000 + "a",
    "conditional": "if on_nest then true else " * 3_000 + "false",
}


@pytest.mark.parametrize("kind", list(DEEP))
def test_deeply_nested_expressions(capsys, tmp_path, kind):
    code, out, err = check(capsys, _nested(tmp_path, kind, DEEP[kind]))
    assert code in (1, 2)
    assert "E104" in out + err or code == 2


@pytest.mark.parametrize("depth", [MAX_DEPTH // 2, MAX_DEPTH - 10])
def test_nesting_under_the_limit_builds_and_dumps(capsys, tmp_path, depth):
    """Just under the limit, every command still works: check, dump (JSON), graph."""
    path = _nested(tmp_path, "ok", "0s > " + "-(" * depth + "time_in_state" + ")" * depth + " and a > 0")
    code, out, err = check(capsys, path)
    assert code == 0, out + err
    for argv in (["dump", str(path)], ["graph", "--guards", str(path)],
                 ["graph", "--format", "mermaid", "--guards", str(path)]):
        capsys.readouterr()
        assert main(argv) == 0
        out, err = capsys.readouterr()
        assert "Traceback" not in out + err and out
        if argv[0] == "dump":
            StateGraph.model_validate_json(out)  # deep, but within what pydantic reads back


def test_deeply_nested_actions(capsys, tmp_path):
    for depth, ok in ((MAX_DEPTH // 2 - 10, True), (MAX_DEPTH, False), (5_000, False)):
        path = tmp_path / f"if{depth}.fsm"
        path.write_text(HEAD + "transition go: A -> A when a > 0 then {" + "if a > 0 { " * depth + "a = 1"
                        + " }" * depth + " }\n")
        code, out, err = check(capsys, path)
        assert (code == 0) == ok, out[:500]
        assert ok or "E104" in out
        capsys.readouterr()
        assert main(["dump", str(path)]) == (0 if ok else 1)
        assert "Traceback" not in "".join(capsys.readouterr())


def test_long_but_flat_files_are_fine(capsys, tmp_path):
    """Many states and a long guard of `or`s (flat, not nested): no E104."""
    states = "".join(f"state S{i} {{\n  led red\n}}\ntransition t{i}: S{i} -> A when on_nest\n" for i in range(300))
    guard = " or ".join(["on_nest"] * 150)
    path = tmp_path / "flat.fsm"
    path.write_text(HEAD + states + f"transition go: A -> S0 when a > 0 and ({guard})\n")
    code, out, _ = check(capsys, path, "--ignore", "W")
    assert code == 0, out[:1000]


@pytest.mark.parametrize("text", [
    "}", "{", "state", "behavior", "behavior x\nstate A initial {", '"', 'behavior x "unterminated',
    "behavior x\ntransition", "behavior x\nmessage Data[999999999999999999999] {}", "behavior x\nparam p = 1e999999",
    "behavior x\nparam p = 1/0\nparam q = 0/0\nstate A initial {\n  led red\n}\ntransition go: A -> A when p > q\n",
    "behavior x\nmessage D[2] { a: u8 @ 99999999999999 }\nstate A initial {\n  led red\n  on tick { a = 1 }\n}\n"
    "transition go: A -> A when received.any(a > 0)\n",
    "behavior x\nstate A initial {\n  led red\n}\ntransition go: A -> A when time_in_state > 99999999999999999999s\n",
])
def test_odd_snippets(capsys, tmp_path, text):
    path = tmp_path / "odd.fsm"
    path.write_text(text)
    code, out, err = check(capsys, path)
    assert code in (0, 1)
    assert "internal error" not in err
