"""The exact speculative execution of the carried supervisor state equals the sequential run of
`sim.evaluate` (one shield carried across every attempt, attempts one after another)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from pss_eval.configs import standard_configs
from pss_eval.engine import AttemptResult, ShieldSpec, UnitTask, run_unit
from pss_eval.executor import LocalExecutor
from pss_eval.study import StudyPlan, run_study
from sim.evaluate import EvalConfig, evaluate
from sim.expert import ExpertPolicy
from sim.protocol import protocol
from sim.world import load_lot

LOT = load_lot()
#: a stop latch that outlives the attempt (T_stop 200 ticks, latched within 0.3 m of x_goal), so
#: the carried state matters and the speculation needs more than one pass
CARRY = ShieldSpec("default", params=(("T_stop", "200 ticks"), ("delta_x", "0.3 m")))


def _fields(rec):
    d = dataclasses.asdict(rec)
    d.pop("infer_time_s")  # wall time
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in d.values())


def _sequential(shield, rounds, tasks):
    spec = "default" if shield == ShieldSpec() else shield.build()
    run = evaluate(ExpertPolicy, EvalConfig(rounds=rounds, tasks=tasks, shield=spec, progress=False))
    assert run.mode == "sequential"
    return [_fields(r) for r in run.records]


@pytest.mark.parametrize("shield", [ShieldSpec(), CARRY], ids=["pss.yaml", "carry"])
def test_speculative_equals_sequential(shield):
    want = _sequential(shield, 1, 3)
    task = UnitTask("u", "expert", None, 0, shield, tuple(protocol(LOT, 1, 0, 3)))
    spec = run_unit(task)
    assert [_fields(a.record) for a in spec.chain] == want
    # the chain is consistent: each attempt starts where the previous one ended
    assert spec.chain[0].start == spec.first_start
    assert all(b.start == a.final for a, b in zip(spec.chain, spec.chain[1:], strict=False))
    seq = run_unit(dataclasses.replace(task, exec_mode="sequential"))
    assert [_fields(a.record) for a in seq.chain] == want
    assert seq.passes == len(task.attempts)
    if shield == CARRY:
        assert spec.passes > 1 and any(a.start != spec.first_start for a in spec.chain)
        assert spec.lanes_run < 3 * len(task.attempts)  # far fewer than n passes of n lanes


def test_reused_cache_reruns_nothing():
    task = UnitTask("u", "expert", None, 0, CARRY, tuple(protocol(LOT, 1, 0, 2)))
    first = run_unit(task)
    again = run_unit(dataclasses.replace(task, cache=first.cache))
    assert again.lanes_run == 0 and again.passes == 0
    assert [_fields(a.record) for a in again.chain] == [_fields(a.record) for a in first.chain]


def test_study_chains_rounds_exactly():
    """Rounds run as separate units from a guessed start; the driver reruns a round from its
    predecessor's final state until they agree: two rounds equal one sequential run."""
    want = _sequential(CARRY, 2, 2)
    cfgs = tuple(c for c in standard_configs() if c.name == "pss")
    cfgs = (dataclasses.replace(cfgs[0], name="carry", shield=CARRY),)
    ex = LocalExecutor(1)
    try:
        res = run_study(StudyPlan(cfgs, "expert", rounds=2, tasks=2, rounds_per_unit=1), ex, progress=False)
    finally:
        ex.close()
    run = res.runs["carry"]
    assert [_fields(r) for r in run.records] == want
    assert run.unit_runs > 2  # round 1 was rerun from round 0's final state
    assert run.interference is not None and run.interference.decisions > 0


def test_one_unit_for_all_rounds_gives_the_same_records():
    want = _sequential(CARRY, 2, 1)
    cfg = dataclasses.replace(standard_configs()[1], name="carry", shield=CARRY)
    ex = LocalExecutor(1)
    try:
        res = run_study(StudyPlan((cfg,), "expert", rounds=2, tasks=1), ex, progress=False)
    finally:
        ex.close()
    assert res.meta == {"rounds_per_unit": 2, "units_per_configuration": 1}
    assert [_fields(r) for r in res.runs["carry"].records] == want


def test_guess_keeps_what_an_attempt_changed_and_passes_on_the_rest():
    from pss_eval.engine import _guess

    prev = AttemptResult(0, (0, 0.0, False), (0, 0.7, False), None, None)  # type: ignore[arg-type]
    # the previous run (from another start) set the second variable: it is set again;
    # the others it left alone, so they carry this start's values
    assert _guess(prev, (3, 0.0, True)) == (3, 0.7, True)
    assert _guess(None, (3, 0.0, True)) == (3, 0.0, True)  # no run yet: passed through
    # the released supervisor's steer latch: the pss.yaml case that took n passes with the old
    # guess (the predecessor's final from the initial state) needs 2
    same = AttemptResult(0, (0, 0.0), (0, 0.0), None, None)  # type: ignore[arg-type]
    assert _guess(same, (0, 0.7)) == (0, 0.7)


def test_guess_replaces_a_carried_flag_where_the_variable_does_not_hold():
    """A stop latch carried into an attempt is cleared during the hold: with `holds` False for
    it, the guess takes the earlier run's final value instead of passing the carried one on."""
    from pss_eval.engine import _guess

    prev = AttemptResult(0, (0, False), (0, False), None, None)  # type: ignore[arg-type]
    assert _guess(prev, (0, True)) == (0, True)  # default: everything holds (passed through)
    assert _guess(prev, (0, True), (True, False)) == (0, False)
    assert _guess(prev, (0, True), (True, True)) == (0, True)


def test_carry_prior_is_the_declared_kind_and_runs_overrule_it():
    from pss_eval.engine import MIN_EVIDENCE, _Carry

    initial = (0.0, False)
    carry = _Carry((True, False), initial)  # a value latch, a flag
    assert (carry.holds(0), carry.holds(1)) == (True, False)
    prev = AttemptResult(0, (0.0, False), (0.0, False), None, None)  # type: ignore[arg-type]
    assert carry.guess([prev], (0.7, True)) == (0.7, False)
    # runs that started with the flag set and ended with it still set: it holds after enough of them
    held = AttemptResult(1, (0.0, True), (0.0, True), None, None)  # type: ignore[arg-type]
    for k in range(MIN_EVIDENCE):
        assert not carry.holds(1), k
        carry.observe(held)
    assert carry.holds(1)
    assert carry.guess([prev], (0.7, True)) == (0.7, True)
    # runs that started with the value latch away from its initial value and replaced it
    moved = AttemptResult(2, (0.7, False), (-0.7, False), None, None)  # type: ignore[arg-type]
    for _ in range(MIN_EVIDENCE):
        carry.observe(moved)
    assert not carry.holds(0)
    # the closest earlier run (most variables equal to the start) is the one used
    near = AttemptResult(0, (0.7, True), (0.7, True), None, None)  # type: ignore[arg-type]
    assert carry.guess([prev, near], (0.7, True)) == (0.7, True)
    assert carry.guess([], (0.7, True)) == (0.7, True)  # no run yet: passed through


def test_speculation_on_the_released_spec_needs_few_passes():
    """pss.yaml with the expert over two slots: the guess keeps the attempts in one or two
    passes (the chain's exactness is the test above)."""
    task = UnitTask("u", "expert", None, 0, ShieldSpec(), tuple(protocol(LOT, 1, 0, 2)))
    res = run_unit(task)
    assert res.passes <= 2 and res.lanes_run <= 2 * len(task.attempts)
