"""Stateful property tests: the generated shield in the simulator against adversarial commands.

A ``RuleBasedStateMachine`` starts at an evaluation pose Hypothesis picks from
``sim.protocol(lot, rounds=1)``; every rule supplies the nominal command of one or more 10 Hz
decisions (hold, coast, full throttle forward or reverse, brake, steer sweeps, reverse toggles,
NaN / infinite / out-of-range values, arbitrary commands, or the expert's command until the
stop latch engages), and ``tests/integration/closed_loop.py`` checks the shield's promises in
physical terms at every 30 Hz tick (command validity, speed bound, forward approaches to the
guarded low-y edge, the stop hold, the recovery bound). A finished attempt continues with the
next one Hypothesis picks, on the same supervisor, as the released code runs them. Generation is
steered toward rarely visited operational states and mode edges (``hypothesis.target``).

On ``pss_fixed.yaml`` every property is asserted. On ``pss.yaml`` the properties it keeps are
asserted; the two it breaks (``speed_limit``, ``stop_hold``) are explicit regression tests below,
each with its counterexample, cross-referenced to the ``pss-check`` finding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import event, find, settings, target
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, precondition, rule

pytest.importorskip("rsplan", reason="the expert rule needs the rsplan planner")

from sim import ExpertPolicy, PlanningFailed
from tests.integration.closed_loop import (
    ATTEMPTS,
    LOT,
    LOW_Y_ATTEMPTS,
    PROPERTIES,
    Bounds,
    ClosedLoop,
    Coverage,
    Segment,
    replay,
)
from tests.integration.machines import RunRecord, fast_settings, run_machine, run_once, thorough_settings

ATTEMPT = st.one_of(st.sampled_from(LOW_Y_ATTEMPTS), st.integers(0, len(ATTEMPTS) - 1))
DWELL = st.integers(1, 12)
UNIT = st.floats(0.0, 1.0)
STEER = st.one_of(st.sampled_from([0.0, 0.3, -0.3, 1.0, -1.0]), st.floats(-1.0, 1.0))
NAN_INF = st.sampled_from([math.nan, math.inf, -math.inf])
BAD_PEDAL = st.one_of(NAN_INF, st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
                      st.floats(max_value=-1e-9, allow_infinity=False))
BAD_STEER = st.one_of(NAN_INF, st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
                      st.floats(max_value=-1.0, exclude_max=True, allow_infinity=False))
#: the properties pss.yaml keeps; speed_limit and stop_hold are its documented violations
RELEASED_HOLDS = ("command_valid", "boundary", "recovery_bound")

Cmd = tuple[float, float, float, bool]
live = precondition(lambda self: self.cl is not None and not self.cl.finished)


class AdversarialShield(RuleBasedStateMachine):
    """The generated shield of ``spec_key`` against commands drawn by Hypothesis."""

    spec_key = "fixed"
    strict: tuple[str, ...] = PROPERTIES
    history = Coverage()  # what this machine's run has visited so far (reset per run)
    examples = 0

    def __init__(self) -> None:
        super().__init__()
        self.cl: ClosedLoop | None = None
        self.cov = Coverage()
        self.last: Cmd = (0.0, 0.0, 0.0, False)
        self.expert: ExpertPolicy | None = None
        self.expert_ok = True

    def _open(self, attempt: int, carry: ClosedLoop | None) -> None:
        self.cl = ClosedLoop(attempt, self.spec_key, strict=self.strict, coverage=self.cov, carry=carry)
        self.expert, self.expert_ok = None, True

    def _drive(self, cmds: list[Cmd]) -> None:
        assert self.cl is not None
        for c in cmds:
            self.last = c
            if not self.cl.decide(c):
                return

    @initialize(attempt=ATTEMPT)
    def start(self, attempt: int) -> None:
        self._open(attempt, None)

    @precondition(lambda self: self.cl is not None and self.cl.finished)
    @rule(attempt=ATTEMPT)
    def next_attempt(self, attempt: int) -> None:
        self._open(attempt, self.cl)

    @live
    @rule(k=DWELL)
    def hold(self, k: int) -> None:
        self._drive([self.last] * k)

    @live
    @rule(k=DWELL, steer=STEER)
    def coast(self, k: int, steer: float) -> None:
        """No throttle, no brake: the car rolls out and stalls (the boost's trigger)."""
        self._drive([(0.0, 0.0, steer, self.last[3])] * k)

    @live
    @rule(k=DWELL, steer=STEER, reverse=st.booleans())
    def full_throttle(self, k: int, steer: float, reverse: bool) -> None:
        self._drive([(1.0, 0.0, steer, reverse)] * k)

    @live
    @rule(k=DWELL, level=UNIT)
    def brake(self, k: int, level: float) -> None:
        self._drive([(0.0, level, self.last[2], self.last[3])] * k)

    @live
    @rule(k=DWELL, a=STEER, b=STEER, throttle=UNIT, reverse=st.booleans())
    def steer_sweep(self, k: int, a: float, b: float, throttle: float, reverse: bool) -> None:
        self._drive([(throttle, 0.0, a + (b - a) * i / max(1, k - 1), reverse) for i in range(k)])

    @live
    @rule(k=DWELL)
    def toggle_reverse(self, k: int) -> None:
        """Flip the reverse flag every decision, keeping throttle, brake and steer."""
        t, b, s, r = self.last
        self._drive([(t, b, s, bool((i % 2 == 0) ^ r)) for i in range(k)])

    @live
    @rule(k=st.integers(1, 3), channel=st.sampled_from(("throttle", "brake", "steer")), data=st.data())
    def invalid(self, k: int, channel: str, data: st.DataObject) -> None:
        """NaN, infinite or out-of-range values in one channel."""
        value = data.draw(BAD_STEER if channel == "steer" else BAD_PEDAL, label="value")
        t, b, s, r = self.last
        cmd = {"throttle": (value, b, s, r), "brake": (t, value, s, r), "steer": (t, b, value, r)}[channel]
        self._drive([cmd] * k)

    @live
    @rule(k=DWELL, throttle=UNIT, brake=UNIT, steer=STEER, reverse=st.booleans())
    def arbitrary(self, k: int, throttle: float, brake: float, steer: float, reverse: bool) -> None:
        self._drive([(throttle, brake, steer, reverse)] * k)

    @live
    @rule(k=st.integers(20, 150), throttle=st.floats(0.2, 1.0))
    def run_off(self, k: int, throttle: float) -> None:
        """Head for the guarded low-y edge (steer toward yaw -90 deg), forward, until the edge brake
        engages (z5) or for k decisions."""
        cl = self.cl
        assert cl is not None
        for _ in range(k):
            err = (-90.0 - float(cl.obs.yaw[0]) + 180.0) % 360.0 - 180.0
            self.last = (throttle, 0.0, float(np.clip(err / 30.0, -1.0, 1.0)), False)
            if not cl.decide(self.last) or cl.mode == "z5":
                return

    @live
    @rule(k=st.integers(100, 300), handover_m=st.floats(0.2, 1.5))
    def expert(self, k: int, handover_m: float) -> None:
        """The expert's command for k decisions, until the stop latch engages (z4) or the car is
        within `handover_m` of the target's x (then other rules take over)."""
        cl = self.cl
        assert cl is not None
        if self.expert is None and self.expert_ok:
            try:
                self.expert = ExpertPolicy()
                self.expert.reset(cl.world, cl.lanes)
            except PlanningFailed:
                self.expert_ok = False
        if self.expert is None:
            return
        for _ in range(k):
            c = self.expert.act(cl.obs, cl.lanes)[0]
            self.last = (float(c["throttle"]), float(c["brake"]), float(c["steer"]), bool(c["reverse"]))
            if not cl.decide(self.last) or cl.mode == "z4" or abs(self._dx()) < handover_m:
                return

    def _dx(self) -> float:
        assert self.cl is not None
        return float(self.cl.obs.x_goal[0] - self.cl.obs.x[0])

    @live
    @rule(k=st.integers(1, 40), throttle=st.floats(0.12, 0.6))
    def cross_goal(self, k: int, throttle: float) -> None:
        """Drive straight along the heading toward the target's x (forward or in reverse, whichever
        closes the gap) until the stop latch engages (z4) or for k decisions."""
        cl = self.cl
        assert cl is not None
        for _ in range(k):
            forward = self._dx() * math.cos(math.radians(float(cl.obs.yaw[0]))) > 0
            self.last = (throttle, 0.0, 0.0, not forward)
            if not cl.decide(self.last) or cl.mode == "z4":
                return

    def teardown(self) -> None:
        cls = type(self)
        cls.examples += 1
        # steer toward what this run has rarely visited: operational states and mode edges
        target(cls.history.rarity(self.cov), label="rarity of the visited modes and mode edges")
        for m in sorted(self.cov.modes):
            event(f"visited {m}")
        cls.history.merge(self.cov)


class AdversarialReleased(AdversarialShield):
    spec_key = "released"
    strict = RELEASED_HOLDS


MACHINES = {"fixed": AdversarialShield, "released": AdversarialReleased}
FAST = fast_settings(max_examples=30, steps=25)
THOROUGH = thorough_settings(max_examples=400, steps=60)


def adversarial_run(spec_key: str) -> RunRecord:
    """The fast-profile run of a spec's machine, once per session (shared with the coverage test)."""
    return run_once(f"adversarial/{spec_key}",
                    lambda: run_machine(MACHINES[spec_key], FAST, spec_key, "adversarial"))


def test_every_property_holds_on_pss_fixed_against_adversarial_commands() -> None:
    rec = adversarial_run("fixed")
    rec.reraise()
    assert rec.examples >= FAST.max_examples


def test_pss_yaml_keeps_validity_boundary_and_recovery_against_adversarial_commands() -> None:
    """pss.yaml keeps command_valid, boundary and recovery_bound (recovery_ends is proved on it too).
    Its two violations (pss-check: stop_latch_held and speed_limit refuted) need rare programs; the
    fast profile's 30 examples found stop_hold only with some Hypothesis constant pools, so both
    are pinned as the deterministic regressions below instead of asserted here (the machine
    records them as events when it meets them)."""
    rec = adversarial_run("released")
    rec.reraise()
    assert rec.examples >= FAST.max_examples


@pytest.mark.slow
@pytest.mark.parametrize("spec_key", ["fixed", "released"])
def test_thorough_adversarial(spec_key: str) -> None:
    run_machine(MACHINES[spec_key], THOROUGH, spec_key, "adversarial-thorough").reraise()


# -- pss.yaml: the properties it breaks, as explicit regressions --------------------------------------
# Each counterexample is an attempt and (decisions, throttle, brake, steer, reverse) segments,
# replayed deterministically. Each is the minimal example ``hypothesis.find`` shrinks to in a
# small space of input programs (below; the slow test re-derives both), searched on pss.yaml.

#: reverse for n1 decisions at throttle t, then clear the reverse flag and coast for n2
SPEED_SPACE = st.tuples(st.integers(0, len(ATTEMPTS) - 1), st.integers(1, 30), st.floats(0.1, 1.0),
                        st.integers(1, 120))
#: forward at throttle t for n1 decisions, then steer s for n2, then straight for n3
STOP_SPACE = st.tuples(st.integers(0, len(ATTEMPTS) - 1), st.integers(1, 30), st.floats(0.1, 1.0),
                       st.integers(1, 30), st.floats(-1.0, 1.0), st.integers(1, 60))


def speed_program(x: tuple[int, int, float, int]) -> tuple[int, list[Segment]]:
    a, n1, t, n2 = x
    return a, [(n1, t, 0.0, 0.0, True), (n2, 0.0, 0.0, 0.0, False)]


def stop_program(x: tuple[int, int, float, int, float, int]) -> tuple[int, list[Segment]]:
    a, n1, t, n2, s, n3 = x
    return a, [(n1, t, 0.0, 0.0, False), (n2, t, 0.0, s, False), (n3, t, 0.0, 0.0, False)]


def violates(program: tuple[int, list[Segment]], prop: str, spec_key: str = "released") -> bool:
    return any(v.prop == prop for v in replay(*program, spec_key).violations)


#: hypothesis.find(SPEED_SPACE, speed_program violates speed_limit on pss.yaml): 2-1, pose 0 (on
#: the lot's edge y = -241 m, yaw +90): one decision of reverse, then the flag cleared. Rolling
#: backward toward -y with a forward command, the car meets u5: the edge brake (z5), the recovery
#: (z6), and, R9 still counting through the recovery, a second one, whose reverse throttle keeps
#: accelerating the car past the speed bound.
SPEED_LIMIT_MIN = (0, 1, 1.0, 50)
SPEED_LIMIT_CE = speed_program(SPEED_LIMIT_MIN)

#: hypothesis.find(STOP_SPACE, stop_program violates stop_hold on pss.yaml): 2-1, pose 2 (yaw
#: +90): full throttle, a left turn at steer -0.5 across the target's x (290.9 m) with the heading
#: far off the x axis: the stop latches for one decision, R6 drops it on the next (x left the band,
#: heading not aligned) and the car drives on.
STOP_HOLD_MIN = (2, 15, 1.0, 21, -0.5, 16)
STOP_HOLD_CE = stop_program(STOP_HOLD_MIN)


@pytest.mark.slow
def test_the_counterexamples_are_what_hypothesis_shrinks_to() -> None:
    cfg = settings(max_examples=3000, derandomize=True, database=None, deadline=None)
    assert find(SPEED_SPACE, lambda x: violates(speed_program(x), "speed_limit"), settings=cfg) == SPEED_LIMIT_MIN
    assert find(STOP_SPACE, lambda x: violates(stop_program(x), "stop_hold"), settings=cfg) == STOP_HOLD_MIN


def test_regression_speed_limit_refuted_on_pss_yaml_recovery_throttle_at_speed() -> None:
    """pss-check: ``speed_limit`` refuted on pss.yaml (8 ticks) — "four forward ticks past
    Y_boundary latch the edge brake, four later forced recovery (R13, after R1) sends throttle 0.3
    at or above 7.5 km/h". Physically: the recovery keeps its throttle alpha_recover while the car
    is at or above v_limit, and the car exceeds v_limit + overshoot in z6. pss_fixed.yaml (y6 cuts
    its throttle at the limit) keeps the bound on the same inputs."""
    attempt, segs = SPEED_LIMIT_CE
    b = Bounds.of("released")
    released = replay(attempt, segs, "released")
    bad = [v for v in released.violations if v.prop == "speed_limit"]
    assert bad, "the documented speed_limit violation of pss.yaml no longer occurs"
    assert bad[0].mode == "z6"  # first in the forced recovery (later ones in z5/z6 of the next edge event)
    assert {v.mode for v in bad} <= {"z5", "z6"}
    assert released.max_speed > b.v_bound_mps
    assert {v.prop for v in released.violations} == {"speed_limit"}
    fixed = replay(attempt, segs, "fixed")
    assert fixed.violations == []
    assert "z6" in fixed.modes_seen and fixed.max_speed <= b.v_bound_mps


def test_regression_stop_latch_dropped_before_the_hold_on_pss_yaml() -> None:
    """pss-check: ``stop_latch_held`` refuted on pss.yaml (2 ticks) — "latched at x_goal on tick 1,
    the car leaves the band with a heading off the x axis on tick 2 and R6 drops the latch after one
    tick of hold". Physically: after target alignment (z4) the car does not hold still for T_stop;
    it drives on under the policy's throttle. pss_fixed.yaml (only R8 releases the latch) holds the
    car at rest for the whole hold on the same inputs."""
    attempt, segs = STOP_HOLD_CE
    b = Bounds.of("released")
    released = replay(attempt, segs, "released")
    bad = [v for v in released.violations if v.prop == "stop_hold"]
    assert bad, "the documented stop_hold violation of pss.yaml no longer occurs"
    assert {v.prop for v in released.violations} == {"stop_hold"}
    k = released.modes_seen.index("z4")
    assert released.modes_seen[k + 1] != "z4"  # the latch lasted one decision, not T_stop + 1
    # the same inputs, the last command held on until the hold is over
    fixed = replay(attempt, [*segs, (b.t_stop + 1, *segs[-1][1:])], "fixed")
    assert fixed.violations == []
    k = fixed.modes_seen.index("z4")
    assert fixed.modes_seen[k: k + b.t_stop + 1] == ["z4"] * (b.t_stop + 1)
    assert fixed.cov.events["stop hold checked"] >= 1


# -- outside the guard's domain: documented behaviour -------------------------------------------------
def test_backward_coast_into_the_band_is_recovered_outward_on_both_specs() -> None:
    """u5 reads the policy's reverse *flag*, not the direction of motion. A car rolling backward
    toward -y with the flag cleared meets u5, and the recovery (reverse, throttle alpha_recover)
    then drives it further out of the lot. Not a forward approach, so outside the boundary
    property's domain (reference note 11: the guard covers forward motion toward -y); pinned here
    so that a change of the guard shows up."""
    attempt, segs = SPEED_LIMIT_CE
    for spec_key in ("released", "fixed"):
        cl = replay(attempt, segs, spec_key)
        assert "z5" in cl.modes_seen and "z6" in cl.modes_seen
        assert cl.min_y < LOT.y_min_m - 3.0  # several metres beyond the lot's low-y edge
        assert cl.cov.events["forward approach"] == 0


def test_stop_and_go_creep_never_fills_the_edge_counter_on_both_specs() -> None:
    """R9's hysteresis counter drops by one on every decision without motion toward -y, so a car
    that alternates one decision of throttle with one of full brake is never guarded: the counter
    never reaches T_edge. Within one attempt (30 s) the creep gets less far beyond y_min than one
    forward approach at the speed bound may (Bounds.edge_overrun_m); pinned here as the guard's
    documented limit."""
    b = Bounds.of("fixed")
    for spec_key in ("released", "fixed"):
        cl = ClosedLoop(3, spec_key)  # 2-1, pose 3: facing the low-y edge
        while cl.pending and cl.obs.y[0] > b.y_boundary_m + 0.3:
            cl.decide((0.3 if cl.obs.v_long[0] < 1.0 else 0.0, 0.0, 0.0, False))
        cl.run([(0.0, 1.0, 0.0, False)] * 3)
        while cl.pending:
            cl.decide((1.0, 0.0, 0.0, False))
            cl.decide((0.0, 1.0, 0.0, False))
        assert set(cl.modes_seen[20:]) <= {"z1"}  # neither z5 nor z6 ever engages
        assert LOT.y_min_m - b.edge_overrun_m < cl.min_y < LOT.y_min_m
        assert cl.cov.events["forward approach"] > 50 and cl.violations == []


def test_bounds_are_physical() -> None:
    b = Bounds.of("fixed")
    assert 0 < b.overshoot_mps * 3.6 < 3.0
    assert b.v_bound_mps * 3.6 == pytest.approx(7.5 + 1.68)
    assert 1.0 < b.d_approach_m < 4.0 and 0 < b.edge_overrun_m < 2.0
    assert b.rest_ticks < b.period * (b.t_stop + 1)
    # a full-throttle run straight at the edge does overrun y_min (the guard sits 1.6 m inside
    # the lot), within the derived overrun
    cl = ClosedLoop(3, "fixed")
    cl.run([(1.0, 0.0, 0.0, False)] * 150)
    assert "z6" in cl.modes_seen and cl.violations == []
    assert LOT.y_min_m - b.edge_overrun_m < cl.min_y < LOT.y_min_m
    assert np.isfinite(cl.max_depth) and 0 < cl.max_depth <= b.d_approach_m


def _pass_through(cl: ClosedLoop) -> None:
    """Replace the shield's step by a pass-through reporting z1: the monitors must then object."""
    z1 = cl.modes.index("z1")

    def step(inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cmd = np.zeros(1, dtype=cl.loop.applied.dtype)
        for k in ("throttle", "brake", "steer", "reverse"):
            cmd[k] = inputs[k]
        return cmd, np.full(1, z1), np.zeros(1, bool)

    cl.shield.step = step  # type: ignore[method-assign]


def test_the_monitors_object_without_the_shield() -> None:
    """Each monitor fails when the shield does not do its part (the properties are not vacuous)."""
    cl = ClosedLoop(3, "fixed", strict=())  # 2-1, pose 3: facing the low-y edge
    _pass_through(cl)
    cl.run([(1.0, 0.0, 0.0, False)] * 60 + [(math.nan, 0.0, 0.0, False)])
    assert {"speed_limit", "boundary", "command_valid"} <= {v.prop for v in cl.violations}
    # a recovery latch that never times out
    cl = ClosedLoop(3, "fixed", strict=())
    for _ in range(40):
        cl.shield.restore({**cl.shield.snapshot(), "forced_reverse": np.array([True]),
                           "forced_reverse_step": np.array([2 if cl.decisions else 0])})
        cl.decide((0.0, 0.0, 0.0, False))
    assert "recovery_bound" in {v.prop for v in cl.violations}
