"""`fsmlang graph --guards` stays readable: guards wrapped at operator boundaries and cut with
"…", labels over two-colour wedges in a colour that reads on both (or on a plate), and no
string from the source able to break out of the DOT or Mermaid text it is written into."""

from __future__ import annotations

import io
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fsmlang.builder import load
from fsmlang.export import dot, mermaid
from fsmlang.export.dot import GUARD_LINES, GUARD_WIDTH, contrast, label_colour, wrap_guard
from fsmlang.printer import expr_text

ROOT = Path(__file__).resolve().parent.parent
TA = ROOT / "behaviors" / "subgoal_task_allocation.fsm"
HAS_DOT = shutil.which("dot") is not None
OPERATORS = ("and ", "or ", "then ", "else ", "== ", "!= ", "<= ", ">= ", "< ", "> ", "+ ", "- ", "* ", "/ ", "| ")


@pytest.fixture(scope="module")
def graph():
    return load(str(TA)).graph


def test_guards_wrap_at_operators_and_are_cut_after_a_few_lines(graph):
    long = 0
    for tr in graph.transitions:
        if tr.guard is None:
            continue
        text = expr_text(tr.guard)
        lines = wrap_guard(text)
        assert 1 <= len(lines) <= GUARD_LINES
        cut = lines[-1].endswith(" …")
        shown = " ".join(lines)[: -2] if cut else " ".join(lines)
        assert text.startswith(shown)  # nothing reordered or lost, only cut at the end
        assert cut == (len(shown) < len(text))
        for i, line in enumerate(lines):
            body = line[:-2] if cut and i == len(lines) - 1 else line
            assert len(body) <= GUARD_WIDTH or " " not in body.strip(), line
            if i:  # a line starts with an operator or follows a comma
                assert body.startswith(OPERATORS) or lines[i - 1].endswith(","), (lines[i - 1], line)
        long += len(text) > GUARD_WIDTH * GUARD_LINES
    assert long >= 1  # the paper's controller has a guard long enough to be cut


def test_wrapping_prefers_the_loosest_break():
    assert wrap_guard("alpha_beta_gamma_delta and epsilon_zeta * eta_theta_iota_kappa") == [
        "alpha_beta_gamma_delta", "and epsilon_zeta * eta_theta_iota_kappa"]
    assert wrap_guard("short and sweet") == ["short and sweet"]
    assert wrap_guard("a" * 60) == ["a" * 60]  # no operator to break at: one long line


def test_dot_edge_labels_are_wrapped(graph):
    text = dot.to_dot(graph, guards=True)
    labels = re.findall(r'\[label="((?:[^"\\]|\\.)*)"', text)
    assert labels
    for label in labels:
        for line in label.split("\\n")[1:]:
            assert len(line) <= GUARD_WIDTH + 2 or " " not in line, line
    e = next(label for label in labels if label.split(". ", 1)[-1].startswith("e\\n"))
    assert e.endswith("…") and e.count("\\n") == GUARD_LINES
    # the whole guard is in the tooltip of a cut one
    assert "chance(join_chance)" in text


@pytest.mark.skipif(not HAS_DOT, reason="Graphviz `dot` is not installed")
def test_the_paper_graph_with_guards_is_not_wide(graph):
    from PIL import Image

    png = dot.render(dot.to_dot(graph, guards=True), "png")
    width, height = Image.open(io.BytesIO(png)).size
    assert width < 4000, width  # 13,382 px before the guards were wrapped


def test_two_colour_labels_read_on_both_wedges(graph):
    text = dot.to_dot(graph)
    for name, colours in (("Optimisation2", ["red", "yellow"]), ("Optimisation1", ["blue", "red"]),
                          ("Subgoal", ["red", "white"])):
        font, worst = label_colour(colours)
        assert worst >= 4.5, (name, font, worst)
        assert re.search(rf'"{name}" \[.*fontcolor="{font}"', text), name
    # the other colour would not do
    red, yellow = dot._luminance("red"), dot._luminance("yellow")
    assert min(contrast(1.0, red), contrast(1.0, yellow)) < 3


def test_a_label_no_font_reads_on_gets_a_plate(tmp_path):
    path = tmp_path / "plate.fsm"
    path.write_text('behavior plate\nvar on_: bool = false\nstate A initial {\n  led if on_ then yellow else black\n'
                    '  move hold\n  on tick { on_ = not on_ }\n}\nstate B { led blue }\n'
                    'transition t: A -> B when time_in_state > 1s\ntransition u: B -> A when time_in_state > 1s\n')
    graph = load(str(path)).graph
    assert graph is not None
    text = dot.to_dot(graph)
    line = next(x for x in text.splitlines() if x.startswith('  "A"'))
    assert 'label=<<table' in line and 'bgcolor="white"' in line and "<td>A</td>" in line
    assert 'fontcolor="black"' in line
    assert label_colour(["yellow", "black"])[1] < 3


MALICIOUS = ('behavior evil "first line\\nclick Exploring href \\"javascript:alert(1)\\"\\n%%{init: {}}%%; '
             'x --> y"\n'
             'state Exploring initial "a \\"quoted\\" doc\\n\\"]; injected [label=\\"x" { led red move hold }\n'
             'state Other { led blue }\n'
             'transition t "go\\"]; evil -> node [\\"": Exploring -> Other when time_in_state > 1s\n'
             'transition u: Other -> Exploring when time_in_state > 1s\n')


@pytest.fixture
def evil(tmp_path):
    path = tmp_path / "evil.fsm"
    path.write_text(MALICIOUS)
    compiled = load(str(path))
    assert compiled.graph is not None, compiled.diagnostics
    assert "\n" in compiled.graph.doc and '"' in compiled.graph.states[0].doc
    return compiled.graph


def test_mermaid_cannot_be_injected(evil):
    text = mermaid.to_mermaid(evil, guards=True)
    lines = text.splitlines()
    assert lines[0] == "stateDiagram-v2"
    allowed = re.compile(r"    (%% .*|\[\*\] --> \w+|\w+ --> \w+ : .*|\w+ --> \[\*\]|classDef \w+ .*|class \w+ \w+)")
    for line in lines[1:]:
        assert allowed.fullmatch(line), line
    assert not any(line.lstrip().startswith("click") for line in lines)
    comment = lines[1]
    assert "javascript" in comment and '"' not in comment and "%%{" not in comment
    assert ";" not in re.sub(r"#\w+;", "", comment)  # only in Mermaid's entity codes
    assert len(lines) == len(mermaid.to_mermaid(evil.model_copy(update={"doc": "plain"}), guards=True).splitlines())


def _dot_outside_strings(text: str) -> str:
    """The DOT text with every quoted string and HTML label removed."""
    return re.sub(r'"(?:[^"\\]|\\.)*"|<<.*?>>', '""', text)


def test_dot_cannot_be_injected(evil):
    text = dot.to_dot(evil, guards=True)
    outside = _dot_outside_strings(text)
    assert "injected" not in outside and "evil" not in outside
    assert outside.count("\n") == text.count("\n") == 12 and outside.count("[") == 8
    assert "\n" not in "".join(re.findall(r'"(?:[^"\\]|\\.)*"', text))  # no raw line break in a string
    if HAS_DOT:  # Graphviz reads exactly the two states and the start point
        canon = subprocess.run(["dot", "-Tcanon"], input=text.encode(), capture_output=True, check=True).stdout.decode()
        nodes = set(re.findall(r"^\t(\w+)\s+\[", canon, re.M)) - {"graph", "node", "edge"}
        assert nodes == {"Exploring", "Other", "__start"}, nodes
