"""Fail-safe ticks belong to the checked domain (issue 11 section 3).

The issue's example: a boundary brake (z5) on tick 4, then five ticks with an invalid input
(NaN / out of range: the fail-safe command, the state held), and recovery (z6) only on tick 13,
while ``edge_leads_to_recovery`` (z6 within 4 ticks of z5) used to be reported proved because
response properties skipped fail-safe ticks. Now a property is decided with them unless it says
``assume: valid_inputs``; the packaged spec states that assumption for this property.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import pss_codegen
import pss_spec
from pss_check.check import run_check
from pss_check.engine.abstract import abstract, failsafe_inputs, failsafe_truths
from pss_check.props import Tick, eval_on_tick, may_hold_on_tick, response_violated
from pss_spec import SpecError

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
EDGE = dict(x=285.6, y=-240.4, yaw=-90.0, vx=0.0, vy=-2.0, vz=0.0, x_goal=290.9, gear=1,
            throttle=0.4, brake=0.0, steer=0.0, reverse=False)


def _without_assumption(spec: pss_spec.Spec, pid: str) -> pss_spec.Spec:
    props = tuple(replace(p, assume="") if p.id == pid else p for p in spec.properties)
    return replace(spec, properties=props)


def _run(spec: pss_spec.Spec, inputs: list[dict[str, object]]) -> list[Tick]:
    """Run through the generated Shield (and check the interpreter agrees on every tick)."""
    sh = pss_codegen.build(spec).Shield()
    it = pss_spec.Interpreter(spec)
    out = []
    for inp in inputs:
        before = it.snapshot()
        o = sh.step(inp)
        assert o == it.step(inp)
        out.append(Tick(dict(inp), before, it.snapshot(), o))
    return out


def test_the_issue_example_violates_the_response_with_failsafe_ticks() -> None:
    bad = [dict(EDGE, vy=math.nan), dict(EDGE, x=1.0e6), dict(EDGE, yaw=200.0), dict(EDGE, vx=41.0),
           dict(EDGE, gear=9)]
    trace = _run(SPEC, [EDGE] * 4 + bad + [EDGE] * 4)
    modes = [t.outputs["mode"] for t in trace]
    assert modes[3] == "z5" and modes[:3] == ["z1"] * 3
    assert modes[4:9] == ["failsafe"] * 5 and all(t.before == t.after for t in trace[4:9])
    assert modes[9:12] == ["z5"] * 3 and modes[12] == "z6"  # recovery on tick 13
    p = next(q for q in SPEC.properties if q.id == "edge_leads_to_recovery")
    assert p.assumes_valid_inputs
    # with fail-safe ticks in the domain the trace violates the property ...
    assert response_violated(SPEC, replace(p, assume=""), trace)
    # ... under the stated assumption it is outside the claim (the valid ticks: z6 4 ticks after z5)
    assert not response_violated(SPEC, p, trace)


def test_the_checker_refutes_it_without_the_assumption_and_the_counterexample_replays() -> None:
    spec = _without_assumption(SPEC, "edge_leads_to_recovery")
    r = run_check(spec, only=("properties",), max_states=200_000)
    v = next(x for x in r.verdicts if x.prop.id == "edge_leads_to_recovery")
    assert v.verdict == "refuted" and v.replayed
    # shortest: 4 ticks toward the edge (z5 on tick 4), then 4 fail-safe ticks
    assert len(v.trace) == 8
    assert [t.outputs["mode"] for t in v.trace] == ["z1", "z1", "z1", "z5"] + ["failsafe"] * 4
    # every input of a valid tick lies inside its declared range; the fail-safe ticks' do not
    rng = {i.name: i.range for i in spec.inputs if i.range is not None}
    for t in v.trace[:4]:
        assert all(rng[k][0] <= t.inputs[k] <= rng[k][1] for k in rng)
    for t in v.trace[4:]:
        assert t.inputs == failsafe_inputs(spec)
    replayed = _run(spec, [t.inputs for t in v.trace])
    assert [t.outputs for t in replayed] == [t.outputs for t in v.trace]
    assert response_violated(spec, v.prop, replayed)


def test_with_the_assumption_it_is_proved_and_the_report_says_so() -> None:
    r = run_check(SPEC, only=("properties",), max_states=200_000)
    v = next(x for x in r.verdicts if x.prop.id == "edge_leads_to_recovery")
    assert v.verdict == "proved"
    f = next(f for f in r.findings if f.code == "property" and f.data.get("id") == "edge_leads_to_recovery")
    assert "[assumes valid inputs: no fail-safe tick]" in f.message and f.data["assume"] == "valid_inputs"


def test_recovery_ends_needs_the_assumption_too() -> None:
    spec = _without_assumption(SPEC, "recovery_ends")
    r = run_check(spec, only=("properties",), max_states=200_000)
    v = next(x for x in r.verdicts if x.prop.id == "recovery_ends")
    assert v.verdict == "refuted" and v.replayed
    assert any(t.outputs["failsafe"] for t in v.trace)
    assert response_violated(spec, v.prop, _run(spec, [t.inputs for t in v.trace]))


def test_failsafe_semantics_of_a_property_reading_inputs() -> None:
    """On a fail-safe tick the inputs are invalid: an input atom is free."""
    state = pss_spec.Interpreter(SPEC).snapshot()
    sl = next(p for p in SPEC.properties if p.id == "speed_limit")
    assert failsafe_truths(SPEC, sl.expr, state) == {True}  # the fail-safe throttle is 0
    speed_ge = pss_spec.loader.load(pss_spec.DEFAULT_SPEC).properties[0].expr.lhs  # speed >= v_limit
    assert failsafe_truths(SPEC, speed_ge, state) == {False, True}
    t = Tick(failsafe_inputs(SPEC), state, state, pss_spec.Interpreter(SPEC).step(failsafe_inputs(SPEC)))
    assert t.outputs["failsafe"]
    assert not eval_on_tick(SPEC, speed_ge, t) and may_hold_on_tick(SPEC, speed_ge, t)


def test_classes_stay_inside_the_ranges() -> None:
    ab = abstract(SPEC)
    arr = ab.input_arrays()
    for i in SPEC.inputs:
        if i.range is not None:
            assert np.all(arr[i.name] >= i.range[0]) and np.all(arr[i.name] <= i.range[1]), i.name


@pytest.mark.parametrize("bad, want", [("assume: valid_input", "assume must be one of valid_inputs"),
                                       ("assume: [1]", "")])
def test_assume_is_checked_with_a_position(bad: str, want: str) -> None:
    text = pss_spec.DEFAULT_SPEC.read_text().replace("    within: 4 ticks\n", f"    within: 4 ticks\n    {bad}\n", 1)
    text = text.replace("    assume: valid_inputs\n", "", 1)
    with pytest.raises(SpecError) as ei:
        pss_spec.load(text)
    msg = str(ei.value)
    assert ":" in msg.split("error", maxsplit=1)[0] and want in msg
