"""The `fsmlang` command: check (text, JSON, SARIF, filters), graph, dump, schema, codes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fsmlang.builder import load
from fsmlang.cli import main
from fsmlang.diagnostics import CODES
from fsmlang.model import StateGraph

ROOT = Path(__file__).resolve().parent.parent
BEHAVIORS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "behaviors").glob("*.fsm"))
TA = "behaviors/subgoal_task_allocation.fsm"
SCHEMA = ROOT / "docs" / "stategraph.schema.json"
JSON_KEYS = {"path", "line", "column", "end_line", "end_column", "code", "severity", "message", "hint"}
BAD = "tests/golden/check/053_first_try.fsm"  # E200, E401
MIXED = "tests/golden/check/050_sent_not_read.fsm"  # W504, W505 only
HAS_DOT = shutil.which("dot") is not None


@pytest.fixture(autouse=True)
def _at_root(monkeypatch):
    monkeypatch.chdir(ROOT)


def run(capsys, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


def _sarif_shape(doc: dict) -> None:
    assert doc["version"] == "2.1.0"
    assert "sarif-2.1.0" in doc["$schema"]
    (run_,) = doc["runs"]
    driver = run_["tool"]["driver"]
    assert driver["name"] == "fsmlang" and driver["version"]
    rule_ids = [r["id"] for r in driver["rules"]]
    for rule in driver["rules"]:
        assert rule["shortDescription"]["text"] == CODES[rule["id"]].title
        assert rule["defaultConfiguration"]["level"] in ("error", "warning", "note")
    for result in run_["results"]:
        assert result["ruleId"] in CODES
        assert rule_ids[result["ruleIndex"]] == result["ruleId"]
        assert result["level"] in ("error", "warning", "note", "none")
        assert result["message"]["text"]
        (loc,) = result["locations"]
        phys = loc["physicalLocation"]
        assert phys["artifactLocation"]["uri"]
        region = phys["region"]
        assert region["startLine"] >= 1 and region["startColumn"] >= 1
        assert (region["endLine"], region["endColumn"]) >= (region["startLine"], region["startColumn"])


# ---- the installed console script -------------------------------------------------------------


@pytest.mark.slow
def test_installed_console_script():
    exe = shutil.which("fsmlang")
    if exe is None:
        pytest.skip("the fsmlang console script is not installed")

    def sh(*args: str) -> subprocess.CompletedProcess:
        done = subprocess.run([exe, *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert "Traceback" not in done.stdout + done.stderr
        return done

    done = sh("check", *BEHAVIORS)
    assert (done.returncode, done.stdout) == (0, f"{len(BEHAVIORS)} files, no problems\n"), done.stderr

    done = sh("check", "--format", "json", BAD, MIXED)
    assert done.returncode == 1
    items = json.loads(done.stdout)
    assert isinstance(items, list) and items
    assert all(set(item) == JSON_KEYS for item in items)
    assert {item["code"] for item in items} == {"E200", "E401", "W504", "W505"}

    done = sh("check", "--format", "sarif", BAD)
    assert done.returncode == 1
    _sarif_shape(json.loads(done.stdout))

    done = sh("check", "--format", "json", "--select", "W5", BAD, MIXED)
    assert done.returncode == 0  # only warnings are left
    assert {item["code"] for item in json.loads(done.stdout)} == {"W504", "W505"}
    done = sh("check", "--format", "json", "--ignore", "E2,W", BAD, MIXED)
    assert done.returncode == 1
    assert {item["code"] for item in json.loads(done.stdout)} == {"E401"}

    done = sh("check", "--select", "E999", BAD)
    assert done.returncode == 2 and "E999" in done.stderr

    done = sh("dump", TA)
    assert done.returncode == 0
    assert StateGraph.model_validate_json(done.stdout) == load(TA).graph

    done = sh("schema")
    assert done.returncode == 0
    assert json.loads(done.stdout) == json.loads(SCHEMA.read_text())


def test_python_dash_m_works():
    done = subprocess.run([sys.executable, "-m", "fsmlang.cli", "codes"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "E100" in done.stdout


# ---- check ------------------------------------------------------------------------------------


def test_check_clean_files_print_one_summary_line(capsys):
    assert run(capsys, "check", *BEHAVIORS) == (0, f"{len(BEHAVIORS)} files, no problems\n", "")
    assert run(capsys, "check", "--quiet", *BEHAVIORS) == (0, "", "")


def test_check_github_annotations(capsys):
    code, out, err = run(capsys, "check", "--format", "github", BAD, MIXED)
    lines = out.splitlines()
    assert code == 1 and len(lines) == 4 and err == "2 files: 2 errors, 2 warnings\n"
    assert lines[0].startswith(f"::error file={BAD},line=16,col=32,endLine=16,endColumn=38,title=E200 ")
    assert lines[0].endswith("::no state named `Becaon` (help: did you mean `Beacon`?)")
    assert sum(line.startswith("::warning file=") for line in lines) == 2


def test_github_annotations_escape_what_would_break_the_command():
    from fsmlang.diagnostics import Diagnostic, render_github
    from fsmlang.syntax import Span

    line = render_github([Diagnostic("E200", "two\nlines, 100%", Span("a,b:c.fsm", 1, 2, 1, 3), "")])
    assert line == ("::error file=a%2Cb%3Ac.fsm,line=1,col=2,endLine=1,endColumn=3,"
                    "title=E200 undefined state::two%0Alines, 100%25")


def test_check_text_format(capsys):
    code, out, _ = run(capsys, "check", BAD)
    assert code == 1
    assert f"{BAD}:16:32: E200 no state named `Becaon`" in out
    assert "  help: did you mean `Beacon`?" in out
    assert out.rstrip().endswith("2 errors, 0 warnings")


def test_warnings_alone_exit_zero(capsys):
    code, out, _ = run(capsys, "check", MIXED)
    assert code == 0 and "W504" in out and "0 errors, 2 warnings" in out


def test_check_json(capsys):
    code, out, _ = run(capsys, "check", "--format", "json", BAD)
    assert code == 1
    items = json.loads(out)
    assert [set(i) for i in items] == [JSON_KEYS] * 2
    first = items[0]
    assert (first["path"], first["line"], first["column"], first["code"], first["severity"]) == (
        BAD, 16, 32, "E200", "error")
    assert (first["end_line"], first["end_column"]) == (16, 38)
    assert first["hint"] == "did you mean `Beacon`?"


def test_check_json_of_a_clean_file_is_an_empty_array(capsys):
    code, out, _ = run(capsys, "check", "--format", "json", TA)
    assert code == 0 and json.loads(out) == []


def test_check_sarif(capsys):
    code, out, _ = run(capsys, "check", "--format", "sarif", BAD, MIXED)
    assert code == 1
    doc = json.loads(out)
    _sarif_shape(doc)
    assert [r["level"] for r in doc["runs"][0]["results"]] == ["error", "error", "warning", "warning"]
    code, out, _ = run(capsys, "check", "--format", "sarif", TA)
    assert code == 0
    _sarif_shape(json.loads(out))


@pytest.mark.parametrize(("flags", "codes", "exit_code"), [
    (["--select", "E200"], {"E200"}, 1),
    (["--select", "e4"], {"E401"}, 1),  # prefixes, any case
    (["--select", "W"], {"W504", "W505"}, 0),
    (["--select", "E200,W504"], {"E200", "W504"}, 1),
    (["--ignore", "E"], {"W504", "W505"}, 0),
    (["--ignore", "W504, E401"], {"E200", "W505"}, 1),
    (["--select", "E", "--ignore", "E2"], {"E401"}, 1),
])
def test_select_and_ignore(capsys, flags, codes, exit_code):
    code, out, _ = run(capsys, "check", "--format", "json", *flags, BAD, MIXED)
    assert code == exit_code
    assert {i["code"] for i in json.loads(out)} == codes


@pytest.mark.parametrize("flag", ["--select", "--ignore"])
def test_unknown_code_is_a_usage_error(capsys, flag):
    code, out, err = run(capsys, "check", flag, "E999,W", BAD)
    assert code == 2 and "E999" in err and "fsmlang codes" in err


def test_check_reads_stdin(capsys, monkeypatch):
    import io

    monkeypatch.setattr(sys, "stdin", io.StringIO("behavior x\nstate A initial {\n  led red\n}\n"))
    code, out, _ = run(capsys, "check", "-")
    assert code == 1 and "<stdin>:2:7: E303" in out


def test_codes_lists_every_code(capsys):
    code, out, _ = run(capsys, "codes")
    assert code == 0
    listed = [line.split()[0] for line in out.splitlines()]
    assert listed == list(CODES)


def test_bad_command_line_exits_2(capsys):
    assert main(["check"]) == 2
    assert main(["nonsense"]) == 2
    assert main(["--version"]) == 0


# ---- dump and schema --------------------------------------------------------------------------


def test_dump_round_trips(capsys):
    code, out, _ = run(capsys, "dump", TA)
    assert code == 0
    graph = StateGraph.model_validate_json(out)
    assert graph == load(TA).graph
    assert graph.files == (TA, "behaviors/common/path_formation.fsm")


def test_dump_of_a_bad_file_lists_its_errors(capsys):
    code, out, err = run(capsys, "dump", BAD)
    assert code == 1 and out == "" and "E200" in err and "E401" in err


def test_dump_of_a_fragment_is_a_usage_error(capsys):
    code, _, err = run(capsys, "dump", "behaviors/common/path_formation.fsm")
    assert code == 2 and "fragment" in err


def test_schema_is_the_committed_one(capsys):
    """docs/stategraph.schema.json is `fsmlang schema > docs/stategraph.schema.json`."""
    code, out, _ = run(capsys, "schema")
    assert code == 0
    assert json.loads(out) == json.loads(SCHEMA.read_text()), "regenerate: fsmlang schema > docs/stategraph.schema.json"
    assert out == SCHEMA.read_text()


# ---- graph ------------------------------------------------------------------------------------


def test_mermaid_has_every_edge(capsys):
    graph = load(TA).graph
    code, out, _ = run(capsys, "graph", "--format", "mermaid", TA)
    assert code == 0
    assert out.startswith("stateDiagram-v2\n")
    lines = set(out.splitlines())
    assert f"    [*] --> {graph.initial_state.name}" in lines
    from fsmlang.export import edge_label, edges

    for tr, src, number in edges(graph):
        assert f"    {src} --> {tr.target} : {edge_label(tr, number)}" in lines
    assert "    Exploring --> Resting : 1. a" in lines and "    Exploring --> ReturnToNest : 4. b" in lines
    for st in graph.states:
        assert f"    class {st.name} led_{st.name}" in lines


def test_mermaid_with_guards_and_to_a_file(capsys, tmp_path):
    out_file = tmp_path / "g.mmd"
    code, out, err = run(capsys, "graph", "--guards", TA, "-o", str(out_file))
    assert code == 0 and out == "" and str(out_file) in err
    text = out_file.read_text()
    assert text.startswith("stateDiagram-v2")
    assert "Exploring --> ReturnToNest : 4. b when time_in_state > explore_budget" in text


def test_graph_dot_to_stdout_and_file(capsys, tmp_path):
    code, out, _ = run(capsys, "graph", TA)
    assert code == 0 and out.startswith('digraph "subgoal_task_allocation" {')
    code, _, _ = run(capsys, "graph", TA, "-o", str(tmp_path / "g.dot"))
    assert code == 0 and (tmp_path / "g.dot").read_text() == out


@pytest.mark.skipif(not HAS_DOT, reason="Graphviz `dot` is not installed")
def test_graph_svg(capsys, tmp_path):
    svg = tmp_path / "out.svg"
    code, _, err = run(capsys, "graph", TA, "-o", str(svg))
    assert code == 0, err
    text = svg.read_text()
    assert "<svg" in text and "GoalFounder" in text


@pytest.mark.skipif(not HAS_DOT, reason="Graphviz `dot` is not installed")
def test_graph_png(capsys, tmp_path):
    png = tmp_path / "out.png"
    code, _, err = run(capsys, "graph", "--guards", TA, "-o", str(png))
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_graph_without_graphviz(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    svg = tmp_path / "out.svg"
    code, _, err = run(capsys, "graph", TA, "-o", str(svg))
    assert code == 1
    assert "Graphviz" in err and "install graphviz" in err
    assert not svg.exists()
    fallback = tmp_path / "out.dot"
    assert fallback.exists() and fallback.read_text().startswith('digraph "subgoal_task_allocation"')
    assert str(fallback) in err


def test_graph_when_graphviz_times_out(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: "/usr/bin/dot")

    def slow(cmd, **kw):
        raise subprocess.TimeoutExpired(cmd, kw.get("timeout"))

    monkeypatch.setattr(subprocess, "run", slow)
    png = tmp_path / "out.png"
    code, _, err = run(capsys, "graph", TA, "-o", str(png))
    assert code == 1, err
    assert "did not finish within 60 s" in err and "internal error" not in err
    assert not png.exists()
    assert (tmp_path / "out.dot").read_text().startswith('digraph "subgoal_task_allocation"')


def test_graph_of_a_bad_file(capsys, tmp_path):
    code, out, err = run(capsys, "graph", BAD, "-o", str(tmp_path / "x.svg"))
    assert code == 1 and "E200" in err and not (tmp_path / "x.svg").exists()


def test_graph_unknown_format(capsys, tmp_path):
    code, _, err = run(capsys, "graph", TA, "-o", str(tmp_path / "x.jpeg"))
    assert code == 2 and "jpeg" in err
