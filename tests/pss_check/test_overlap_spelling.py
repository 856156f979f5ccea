"""Issue 8: a conflict on a command channel is an overlap however the override is written.

Before, only ``apply`` against ``apply`` was compared, so the same conflict written as a rule's
``set: {throttle: ...}`` was missed. Here both spellings of one conflict give one overlap each,
on the same rule pair and channel, with a witness that replays.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pss_check.check import run_check
from pss_spec import load

TINY = (Path(__file__).with_name("specs") / "tiny.yaml").read_text()


def _with_r5(do: str) -> str:
    i = TINY.index("\nfailsafe:")
    return TINY[:i].rstrip("\n") + f"\n  - id: R5\n    description: r5\n    when: u1\n    do: [{do}]\n" + TINY[i:]


@pytest.mark.parametrize("do", ["{apply: y3}", "{set: {throttle: 0.5}}"])
def test_both_spellings_of_one_conflict_are_overlaps(do: str) -> None:
    res = run_check(load(_with_r5(do)), only=("overlap",), max_states=200_000)
    found = {(f.data["first"], f.data["second"], f.data["channel"]): f for f in res.findings if f.code == "overlap"}
    f = found[("R4/branch0", "R5/branch0", "throttle")]
    assert f.data["out"] == 0.5  # R5 wins by the declared order
    from pss_check.props import replay

    last = replay(res.spec, f.data["trace"])[-1]
    assert last.outputs["throttle"] == 0.5 and last.inputs["v"] >= 5.0


def test_a_set_writing_the_same_value_is_no_overlap_with_that_output() -> None:
    """R5 writing y2's own value (throttle 0) does not conflict with R4 (y2); it still conflicts
    with R3 (y3, throttle 0.5) when both hold."""
    res = run_check(load(_with_r5("{set: {throttle: 0}}")), only=("overlap",), max_states=200_000)
    pairs = {(f.data["first"], f.data["second"]) for f in res.findings if f.code == "overlap"}
    assert ("R4/branch0", "R5/branch0") not in pairs
    assert ("R3/branch0", "R5/branch0") in pairs
