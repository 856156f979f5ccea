"""Mutation tests on the default spec's text: each edit changes at least one verdict (asserted).

Verdicts of the released supervisor (pss.yaml) are the baseline; each mutant is checked with
the same budget (properties only), and the changed verdicts must be exactly the listed ones.
"""

from __future__ import annotations

import pytest

from pss_check.check import run_check
from pss_spec import DEFAULT_SPEC, load

TEXT = DEFAULT_SPEC.read_text()
BASE = {"speed_limit": "refuted", "edge_forces_reverse": "proved", "stop_output": "proved",
        "boost_bounded": "proved", "recovery_bounded": "proved", "stop_hold_bounded": "proved",
        "boost_and_brake": "reachable", "edge_leads_to_recovery": "proved", "recovery_returns_nominal": "refuted",
        "recovery_ends": "proved", "stop_and_recovery": "reachable", "stop_latch_held": "refuted"}


def _reorder_r12_r13(t: str) -> str:
    i, j, k = t.index("  - id: R12\n"), t.index("  - id: R13\n"), t.index("  - id: R14\n")
    return t[:i] + t[j:k] + t[i:j] + t[k:]


def _replace(old: str, new: str):  # type: ignore[no-untyped-def]
    def f(t: str) -> str:
        assert t.count(old) == 1, old
        return t.replace(old, new)
    return f


MUTANTS = {
    # flip a comparison: recovery ends on its first tick, so the stop latch and the recovery
    # latch are never set together after a tick
    "flip_R14": (_replace("when: forced_reverse_step > T_recover", "when: forced_reverse_step < T_recover"),
                 {"stop_and_recovery": "unreachable"}),
    # drop a clause: the edge brake no longer cuts the throttle
    "drop_y5_throttle": (_replace("set: {throttle: 0, brake: P_edge, reverse: true}",
                                  "set: {brake: P_edge, reverse: true}"), {"edge_forces_reverse": "refuted"}),
    # move a threshold: recovery lasts 31 ticks, longer than recovery_ends' 25 (+1)
    "move_T_recover": (_replace("T_recover:    {value: 25,", "T_recover:    {value: 30,"),
                       {"recovery_ends": "refuted"}),
    # reorder two stages: R13 before R12 delays the recovery output by one tick (z5 for 5 ticks),
    # and the z6 entry tick then has pre(forced_reverse) (recovery_returns_nominal's trigger never holds)
    "reorder_R12_R13": (_reorder_r12_r13, {"edge_leads_to_recovery": "refuted", "recovery_returns_nominal": "proved"}),
    # remove a reset: R8 keeps wait_step at 22, a re-latch on the next tick counts on to 23
    "remove_R8_reset": (_replace("do: [{set: {stop_intent_step: 0, stop_intent: false, wait_step: 0}}]",
                                 "do: [{set: {stop_intent_step: 0, stop_intent: false}}]"),
                        {"stop_hold_bounded": "refuted"}),
}


@pytest.mark.parametrize("name", sorted(MUTANTS))
def test_mutant_changes_the_listed_verdicts(name: str) -> None:
    edit, changed = MUTANTS[name]
    text = edit(TEXT)
    assert text != TEXT
    r = run_check(load(text), only=("properties",), max_states=200_000)
    got = {v.prop.id: v.verdict for v in r.verdicts}
    assert set(got) == set(BASE)
    assert {k: v for k, v in got.items() if v != BASE[k]} == changed
    assert r.exit_code == 1  # every changed verdict contradicts an expect: or is an error
