"""The main job's seed-1 result, recorded: `fsmlang simulate behaviors/subgoal.fsm --json --quiet`
(100 robots, arena open1, seed 1) with the versions pinned in constraints.txt.

The run is deterministic for a given set of builds, but its figures depend on numpy's, numba's
and pymunk's (floating-point order, the physics engine): a change here after updating
constraints.txt is a change of result, to be looked at and then recorded on purpose (here and in
docs/results.md), not a flaky test. See docs/install.md.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fsmlang.cli import main

ROOT = Path(__file__).resolve().parent.parent

RECORDED = {"formed": True, "formation_tick": 3627, "path_length_m": 5.0637, "ticks": 4132}
"""What the main job gives with constraints.txt's versions and numpy on its baseline loops
(2026-12, Python 3.11, x86-64; docs/install.md#what-is-reproducible)."""


@pytest.mark.slow  # 100 robots for 4132 ticks: about 30 s on a 2-core machine (CI runs slow tests)
def test_the_main_job_gives_its_recorded_result(capsys):
    capsys.readouterr()
    code = main(["simulate", str(ROOT / "behaviors" / "subgoal.fsm"), "--json", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    summary = json.loads(out)
    assert (summary["behavior"], summary["arena"], summary["robots"], summary["seed"]) == (
        "subgoal", "open1", 100, 1)
    got = {key: summary[key] for key in RECORDED}
    assert got == RECORDED, f"the main job's result changed: {got} (recorded {RECORDED})"
