"""The documentation holds: the README's first controller checks clean and runs, every relative
link in README.md and docs/*.md leads to a file (and heading) that exists, the README stays a
short front door, and docs/results.md has a dated entry for the main job."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from fsmlang.builder import load
from fsmlang.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def tour() -> str:
    blocks = re.findall(r"```fsm\n(.*?)```", README.read_text(), re.S)
    assert blocks, "README.md has no ```fsm block"
    return blocks[0]


def test_the_readme_controller_checks_clean():
    errors = [d for d in load("tour.fsm", tour()).diagnostics if d.severity == "error"]
    assert not errors, [f"{d.span.line}:{d.span.column} {d.code} {d.message}" for d in errors]


def test_the_readme_controller_simulates(tmp_path, capsys):
    path = tmp_path / "tour.fsm"
    path.write_text(tour())
    capsys.readouterr()
    code = main(["simulate", str(path), "--max-ticks", "20", "--robots", "10", "--quiet", "--json"])
    out = capsys.readouterr().out
    assert code == 0, out
    summary = json.loads(out)
    assert summary["ticks"] == 20 and summary["robots"] == 10
    assert sum(summary["state_counts"].values()) == 10


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code, where links are not links."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`\n]*`", "", text)


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", page.read_text(), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_lead_somewhere(page):
    broken = []
    for target in LINK.findall(_prose(page.read_text())):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists() or ROOT not in (dest, *dest.parents):
            broken.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            broken.append(f"{target} (no such heading)")
    assert not broken, f"{page.relative_to(ROOT)}: {broken}"


def test_the_readme_is_short():
    assert len(README.read_text().splitlines()) <= 220


def test_results_has_a_dated_main_entry():
    text = (ROOT / "docs" / "results.md").read_text()
    match = re.search(r"<!-- BEGIN RESULTS: main -->\n(.*?)<!-- END RESULTS: main -->", text, re.S)
    assert match, "docs/results.md has no `main` section"
    entry = match.group(1)
    assert re.search(r"^Measured .*\b20\d\d\b", entry, re.M), "the main entry has no date"
    assert "fsmlang simulate behaviors/subgoal.fsm --json" in entry
