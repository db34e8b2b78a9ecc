"""Call-site keys: every random draw of a run is keyed by its call site, so the keys must stay as
they are whatever else changes (the printer's output above all)."""

from __future__ import annotations

import pytest

from fsmlang import printer
from fsmlang.builder import load

# The keys of today's shipped controllers: a change of a key here changes every run of them (a
# new call site adds its key and leaves the others as they were: 1773815189 and 2036427707 came
# with the repair's homing nest end and transition w).
SHIPPED = {
    "behaviors/subgoal.fsm": [19446899, 1314211161, 1614221584, 1682004792, 1773815189, 1816940303,
                              2036427707, 2063923489],
    "behaviors/subgoal_task_allocation.fsm": [19446899, 163389189, 306437582, 1156647168, 1314211161,
                                              1614221584, 1682004792, 1773815189, 1816940303,
                                              2036427707, 2063923489],
}


def sites(node) -> list[int]:
    """Every non-zero ``site`` in a StateGraph's dump."""
    out = []
    stack = [node]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if x.get("site"):
                out.append(x["site"])
            stack.extend(x.values())
        elif isinstance(x, list | tuple):
            stack.extend(x)
    return sorted(set(out))


@pytest.mark.parametrize("path", sorted(SHIPPED))
def test_the_shipped_controllers_keep_their_site_keys(path):
    assert sites(load(path).graph.model_dump()) == SHIPPED[path]


def test_site_keys_do_not_depend_on_the_printer(monkeypatch):
    path = "behaviors/subgoal_task_allocation.fsm"
    monkeypatch.setattr(printer, "expr_text", lambda e, parent=0: "<printed differently>")
    assert sites(load(path).graph.model_dump()) == SHIPPED[path]


def test_identical_calls_in_one_state_get_different_keys():
    text = ('behavior b\nstate A initial {\n  led red\n  move wander(10deg) + wander(10deg)\n}\n'
            'state B {\n  led blue\n  move wander(10deg)\n}\n'
            'transition t: A -> B when chance(0.5)\ntransition u: B -> A when chance(0.5)\n')
    keys = sites(load("b.fsm", text).graph.model_dump())
    assert len(keys) == 5  # two wanders in A, one in B, a chance in each transition
