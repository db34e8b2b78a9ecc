"""`include` reads only what the behaviour's author wrote: regular files inside its project, of
bounded size, in a bounded chain; whatever is refused is neither read nor shown."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fsmlang.builder import load
from fsmlang.cli import main
from fsmlang.includes import MAX_INCLUDE_DEPTH
from fsmlang.parser import MAX_BYTES

BODY = "state A initial {\n  led red\n}\ntransition go: A -> A when on_nest\n"
SECRET = "root:x:0:0:the secret line\n"


def project(tmp_path: Path) -> Path:
    root = tmp_path / "proj"
    (root / "behaviors").mkdir(parents=True)
    (root / "pyproject.toml").write_text("[project]\nname = 'p'\n")
    return root


def behaviour(folder: Path, include: str) -> Path:
    path = folder / "main.fsm"
    path.write_text(f'behavior b\ninclude "{include}"\n' + BODY)
    return path


def check(capsys, path: Path) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["check", str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err and "internal error" not in err
    return code, out + err


def test_a_fragment_in_the_project_is_included(capsys, tmp_path):
    root = project(tmp_path)
    (root / "common").mkdir()
    (root / "common" / "part.fsm").write_text("fragment part\nparam gap = 70cm\n")
    path = behaviour(root / "behaviors", "../common/part.fsm")  # up, but inside the project
    compiled = load(path)
    assert [p.name for p in compiled.graph.params] == ["gap"]


def test_a_fragment_moves_as_the_let_of_the_behaviour_that_includes_it(capsys, tmp_path):
    root = project(tmp_path)
    (root / "common").mkdir()
    (root / "common" / "part.fsm").write_text(
        'fragment part\nstate Out initial {\n  led red\n  move outward * 5cm/s\n}\n')
    for name, let in (("toward", "toward_light"), ("away", "away_from_light")):
        (root / "behaviors" / f"{name}.fsm").write_text(
            f'behavior {name}\ninclude "../common/part.fsm"\nlet outward = {let}\n')
        motion = load(root / "behaviors" / f"{name}.fsm").graph.states[0].motion
        assert let in motion.model_dump_json()  # the fragment's move, with this behaviour's let
    (root / "behaviors" / "none.fsm").write_text('behavior none\ninclude "../common/part.fsm"\n')
    code, out = check(capsys, root / "behaviors" / "none.fsm")
    assert code == 1 and "part.fsm:4:8: E204 `outward` is not defined" in out


# What an unread include would have declared is unknown: every use of it would be one more
# error (a misspelt include of the paper's fragment gave 75), so the behaviour is checked no
# further than its includes.
USES_THE_PART = ('behavior b\ninclude "../common/part.fsm"\nstate A initial {\n  led red\n  move outward * gap\n}\n'
                 "state B terminal {\n  led blue\n}\ntransition go: A -> B when on_nest\n")


def test_a_misspelt_include_is_one_error_naming_the_file_meant(capsys, tmp_path):
    root = project(tmp_path)
    (root / "common").mkdir()
    (root / "common" / "part.fsm").write_text("fragment part\nparam gap = 5cm/s\nlet outward = forward\n")
    path = root / "behaviors" / "main.fsm"
    path.write_text(USES_THE_PART.replace("part.fsm", "prat.fsm"))
    code, out = check(capsys, path)
    assert code == 1 and out.count(": E") == 1 and "E105" in out, out
    assert "did you mean `part.fsm`" in out and "1 error" in out
    path.write_text(USES_THE_PART.replace("part.fsm", "other.fsm"))  # nothing like it: the plain hint
    code, out = check(capsys, path)
    assert out.count(": E") == 1 and "did you mean" not in out and "relative to this file" in out
    path.write_text(USES_THE_PART)
    assert check(capsys, path) == (0, "1 file, no problems\n")


def test_an_include_with_a_syntax_error_reports_that_error_alone(capsys, tmp_path):
    root = project(tmp_path)
    (root / "common").mkdir()
    (root / "common" / "part.fsm").write_text("fragment part\nparam gap = = 5cm/s\nlet outward = forward\n")
    path = root / "behaviors" / "main.fsm"
    path.write_text(USES_THE_PART)
    code, out = check(capsys, path)
    assert code == 1 and out.count(": E") == 1 and "part.fsm:2:" in out, out


def test_an_absolute_path_is_refused_and_nothing_of_it_is_shown(capsys, tmp_path):
    secret = tmp_path / "secret.fsm"
    secret.write_text(SECRET)
    code, out = check(capsys, behaviour(project(tmp_path) / "behaviors", str(secret)))
    assert code == 1 and "E105" in out and "absolute path" in out and "secret line" not in out


@pytest.mark.parametrize("how", ["dots", "link"])
def test_a_path_out_of_the_project_is_refused(capsys, tmp_path, how):
    root = project(tmp_path)
    (tmp_path / "outside.fsm").write_text(SECRET)
    if how == "dots":
        path = behaviour(root / "behaviors", "../../outside.fsm")
    else:
        (root / "behaviors" / "inside.fsm").symlink_to(tmp_path / "outside.fsm")
        path = behaviour(root / "behaviors", "inside.fsm")
    code, out = check(capsys, path)
    assert code == 1 and "E105" in out and "outside this behaviour's project" in out
    assert "secret line" not in out


def test_without_a_project_marker_the_entry_folder_bounds_the_includes(capsys, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "outside.fsm").write_text(SECRET)
    code, out = check(capsys, behaviour(tmp_path / "a", "../outside.fsm"))
    assert code == 1 and "outside this behaviour's project" in out and "secret line" not in out


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX FIFOs")
def test_a_fifo_is_refused_without_waiting_for_a_writer(capsys, tmp_path):
    root = project(tmp_path)
    os.mkfifo(root / "behaviors" / "pipe.fsm")
    code, out = check(capsys, behaviour(root / "behaviors", "pipe.fsm"))
    assert code == 1 and "not a regular file" in out
    capsys.readouterr()
    assert main(["check", str(root / "behaviors" / "pipe.fsm")]) == 2
    assert "not a regular file" in capsys.readouterr().err


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_a_device_is_refused_before_it_is_read(capsys):
    assert main(["check", "/dev/zero"]) == 2
    assert "not a regular file" in capsys.readouterr().err


def test_a_huge_include_is_read_no_further_than_the_limit(capsys, tmp_path):
    root = project(tmp_path)
    (root / "behaviors" / "big.fsm").write_bytes(b"#" * (3 * MAX_BYTES))
    code, out = check(capsys, behaviour(root / "behaviors", "big.fsm"))
    assert code == 1 and "E105" in out and "larger than" in out


def test_a_long_chain_of_includes_stops_at_the_depth_limit(capsys, tmp_path):
    root = project(tmp_path)
    folder = root / "behaviors"
    n = 3 * MAX_INCLUDE_DEPTH
    for k in range(n):
        nxt = f'include "f{k + 1}.fsm"\n' if k + 1 < n else ""
        (folder / f"f{k}.fsm").write_text(f"fragment f{k}\n{nxt}")
    code, out = check(capsys, behaviour(folder, "f0.fsm"))
    assert code == 1 and f"nested more than {MAX_INCLUDE_DEPTH} deep" in out


def test_a_file_that_includes_itself_is_said_once(capsys, tmp_path):
    root = project(tmp_path)
    path = behaviour(root / "behaviors", "main.fsm")
    code, out = check(capsys, path)
    assert code == 1 and out.count("already included") == 1
