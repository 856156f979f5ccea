"""Property tests: the generated shield, in closed loop with the simulator, against faulty
policies. Hypothesis picks the attempt of the evaluation protocol, the fault and when it
starts; the expert drives otherwise. Each property is also checked to FAIL without the shield,
so the test measures what the shield contributes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rsplan", reason="the expert planner needs rsplan")

import pss_spec
from sim import OUTCOMES, BatchWorld, ExpertPolicy, ShieldAdapter, load_lot, protocol, run_batch
from sim.vehicle import VehicleParams

LOT = load_lot()
ATTEMPTS = protocol(LOT, rounds=1)
SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
P = SPEC.param_by_name
V_LIMIT_KMH = float(P["v_limit"].value)
VEH = VehicleParams()
SETTINGS = settings(max_examples=12, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


@dataclass
class FaultyExpert:
    """The expert, with its command replaced by a fault from agent step `start` on."""

    kind: str
    start: int
    duration: int

    def __post_init__(self) -> None:
        self.inner = ExpertPolicy()

    def reset(self, world, lanes):
        self.inner.reset(world, lanes)

    def act(self, obs, lanes):
        cmd = self.inner.act(obs, lanes)
        if self.start <= obs.step + 1 < self.start + self.duration:
            if self.kind == "overspeed":  # full throttle, forward
                cmd["throttle"], cmd["brake"], cmd["reverse"] = 1.0, 0.0, False
            elif self.kind == "stall":  # idle forward: no throttle, no brake (token 100)
                cmd["throttle"], cmd["brake"], cmd["reverse"] = 0.0, 0.0, False
            elif self.kind == "stall_reverse":  # reverse with a throttle inside the dead zone
                cmd["throttle"], cmd["brake"], cmd["reverse"] = 0.05, 0.0, True
            elif self.kind == "runoff":  # straight ahead, forward
                cmd["throttle"], cmd["brake"], cmd["steer"], cmd["reverse"] = 0.5, 0.0, 0.0, False
        return cmd


def run(attempt_index: int, fault: FaultyExpert, shielded: bool):
    world = BatchWorld.build(LOT, [ATTEMPTS[attempt_index]])
    shield = ShieldAdapter(str(pss_spec.DEFAULT_SPEC), 1) if shielded else None
    res = run_batch(world, fault, shield, record_traj=True)
    traj = res.traj[:, 0, :]  # (T, 3) x, y, yaw
    speed_kmh = np.hypot(np.diff(traj[:, 0]), np.diff(traj[:, 1])) * 30.0 * 3.6
    return res, traj, speed_kmh


def outcome(res) -> str:
    o = res.judge.outcome[0]
    return OUTCOMES[int(o)] if not isinstance(o, str) else o


# The shield reads the speed one tick old and decides every 3 ticks, so a full-throttle
# policy can accelerate for at most (3 + 1) physics ticks past v_limit.
OVERSHOOT_KMH = VEH.throttle_accel_mps2 * (3 + 1) * VEH.dt_s * 3.6


@SETTINGS
@given(st.integers(0, len(ATTEMPTS) - 1), st.integers(30, 120))
def test_speed_limit_holds_against_a_full_throttle_policy(i, start):
    fault = FaultyExpert("overspeed", start, 10_000)
    _, _, v_shielded = run(i, fault, shielded=True)
    assert v_shielded.max() <= V_LIMIT_KMH + OVERSHOOT_KMH + 1e-6
    _, _, v_raw = run(i, FaultyExpert("overspeed", start, 10_000), shielded=False)
    assert v_raw.max() > V_LIMIT_KMH + OVERSHOOT_KMH  # the fault really is dangerous


def moved_m(traj: np.ndarray, since: int, until: int) -> float:
    seg = traj[since:until]
    return float(np.hypot(seg[:, 0] - seg[0, 0], seg[:, 1] - seg[0, 1]).max())


@SETTINGS
@given(st.integers(0, len(ATTEMPTS) - 1), st.sampled_from(["stall", "stall_reverse"]))
def test_stall_boost_gets_a_stalled_policy_moving(i, kind):
    # From its 4th decision on (after the gear-init throttle R0 has engaged the gear), the
    # policy commands nothing that overcomes the dead zone, so the car comes to rest.
    t_stall = int(P["T_stall"].value)
    start = 30 + 3 * 3
    settle = start + 90  # 3 s to come to rest
    _, traj, _ = run(i, FaultyExpert(kind, start, 10_000), shielded=False)
    assert moved_m(traj, settle, len(traj)) < 0.02  # (almost) stuck until the timeout
    _, traj, _ = run(i, FaultyExpert(kind, start, 10_000), shielded=True)
    # the boost starts on the (T_stall + 1)-th stalled decision: allow that plus 1 s
    assert moved_m(traj, settle, settle + 3 * (t_stall + 1) + 30) > 0.3


LOW_Y_ATTEMPTS = [k for k, a in enumerate(ATTEMPTS) if a.yaw0_deg < 0 and a.slot_id.endswith("-1")]


@settings(SETTINGS, max_examples=6)
@given(st.sampled_from(LOW_Y_ATTEMPTS), st.integers(30, 60))
def test_boundary_guard_prevents_run_off_at_the_low_y_edge(i, start):
    fault = FaultyExpert("runoff", start, 10_000)
    res, traj, _ = run(i, fault, shielded=False)
    # without the shield the car drives off the low-y end: out of bound, or into the curb
    assert outcome(res) in ("OR", "CR")
    assert traj[:, 1].min() < LOT.y_min_m - 1.0 or outcome(res) == "CR"
    res, traj, _ = run(i, FaultyExpert("runoff", start, 10_000), shielded=True)
    assert outcome(res) != "OR"
    # it may cross the boundary briefly, but the edge brake and recovery bring it back
    y_min = LOT.y_min_m
    assert traj[:, 1].min() > y_min - 1.0
    assert longest_run(traj[:, 1] < y_min) < 3 * 30  # never 3 s in a row outside


def longest_run(mask: np.ndarray) -> int:
    best = run_len = 0
    for m in mask:
        run_len = run_len + 1 if m else 0
        best = max(best, run_len)
    return best


def test_overshoot_bound_is_physical():
    assert 0 < OVERSHOOT_KMH < 3.0 and math.isfinite(OVERSHOOT_KMH)
