"""docs/new-controller.md holds: its two example files (docs/examples/gather.toml and gather.fsm)
appear in it verbatim, the controller checks with no diagnostics at all, and a run of it in its
arena delivers items. docs/language.md names every world action, built-in metric and aggregate."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from fsmlang import catalogue
from fsmlang.builder import load

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "new-controller.md"
ARENA = ROOT / "docs" / "examples" / "gather.toml"
CONTROLLER = ROOT / "docs" / "examples" / "gather.fsm"
KIND = "food"


def fenced(text: str) -> dict[str, list[str]]:
    """The page's fenced blocks by language: ```toml ... ``` -> blocks["toml"]."""
    blocks: dict[str, list[str]] = {}
    for lang, body in re.findall(r"^```(\w*)\n(.*?)^```", text, re.S | re.M):
        blocks.setdefault(lang, []).append(body)
    return blocks


@pytest.mark.parametrize(("path", "lang"), [(ARENA, "toml"), (CONTROLLER, "fsm")],
                         ids=["gather.toml", "gather.fsm"])
def test_the_example_files_appear_verbatim(path, lang):
    blocks = fenced(PAGE.read_text())
    assert path.read_text() in blocks.get(lang, []), \
        f"{path.relative_to(ROOT)} is not a ```{lang} block of {PAGE.relative_to(ROOT)}: copy it in again"


def test_the_controller_checks_with_no_diagnostics():
    compiled = load(str(CONTROLLER), CONTROLLER.read_text())
    assert compiled.diagnostics == [], [f"{d.span.line}:{d.span.column} {d.code} {d.message}"
                                        for d in compiled.diagnostics]


def test_the_language_reference_names_the_world_and_the_metrics():
    doc = (ROOT / "docs" / "language.md").read_text()
    for name in [*catalogue.ACTIONS, *catalogue.METRICS, *catalogue.AGGREGATES]:
        assert f"`{name}" in doc, name


@pytest.mark.slow
def test_the_controller_delivers_items_in_its_arena():
    import runtime

    run = runtime.simulate(CONTROLLER, ARENA, robots=10, seed=1, max_ticks=6000)
    assert run.summary["items"][KIND]["delivered"] > 0, run.summary["items"]
    assert run.summary["metrics"]["delivered_items"] == run.summary["items"][KIND]["delivered"]
