"""Hand-derived traces of the released supervisor on the generated runtimes.

Expected values come from the reference (e2e_parking_reference.md section 6.2), not from
running the code: 22 stall ticks start the 0.3 boost, which lasts 11 ticks; the stop hold is
applied for 22 ticks; the edge brake is held for 4 ticks, then recovery for 26.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import pss_spec
from pss_codegen.generated import pss, pss_batch

FAR = dict(x=250.0, y=-200.0, yaw=90.0, vx=0.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,
           throttle=0.0, brake=0.0, steer=0.2, reverse=False)


def run(ticks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Scalar outputs, checked tick by tick against the batch runtime and the interpreter."""
    sh, b, it = pss.Shield(), pss_batch.BatchShield(2), pss_spec.Interpreter(pss_spec.load(pss_spec.DEFAULT_SPEC))
    out = []
    for t in ticks:
        o = sh.step(t)
        ob = b.step({k: np.array([v, v]) for k, v in t.items()})
        assert {k: ob[k][1].item() for k in pss.COMMANDS} == {k: o[k] for k in pss.COMMANDS}
        assert pss_batch.MODES[ob["mode"][0]] == o["mode"]
        assert it.step(t) == o
        out.append(o)
    return out


def test_22_stalled_ticks_start_the_boost_for_11_ticks() -> None:
    out = run([FAR] * 60)
    modes = [o["mode"] for o in out]
    assert modes[:21] == ["z1"] * 21  # ticks 1..21: stall counter 1..21
    assert modes[21:32] == ["z3"] * 11 and all(o["throttle"] == 0.3 for o in out[21:32])  # ticks 22..32
    assert modes[32] == "z1" and out[32]["throttle"] == 0.0  # released; the counter restarted at 0
    assert modes[32:53] == ["z1"] * 21 and modes[53] == "z3"  # 21 more stall ticks, boost again


def test_policy_brake_releases_the_boost_on_the_same_tick() -> None:
    out = run([FAR] * 23 + [dict(FAR, brake=0.5)] + [FAR])
    assert out[22]["mode"] == "z3"
    assert out[23]["mode"] == "z3" and out[23]["throttle"] == 0.3 and out[23]["brake"] == 0.5
    assert out[24]["mode"] == "z1"


def test_speed_limit_cuts_the_throttle() -> None:
    out = run([dict(FAR, vx=2.5, throttle=0.8)])  # 9 km/h >= 7.5 km/h
    assert out[0]["mode"] == "z2" and out[0]["throttle"] == 0.0


def test_stop_hold_releases_after_22_ticks() -> None:
    at_goal = dict(FAR, x=300.0, yaw=0.0, throttle=0.5, vx=0.5)
    aligned_away = dict(at_goal, x=299.0)  # heading along x keeps the latch, x no longer matches
    out = run([at_goal] + [aligned_away] * 30)
    modes = [o["mode"] for o in out]
    assert modes[:22] == ["z4"] * 22
    assert all(o["brake"] == 0.9 and o["throttle"] == 0.0 and o["reverse"] is True for o in out[:22])
    assert modes[22:] == ["z1"] * 9


@pytest.mark.parametrize(("x", "steer"), [(250.0, 0.7), (310.0, -0.7)])
def test_edge_brake_for_4_ticks_then_recovery_for_26(x: float, steer: float) -> None:
    edge = dict(FAR, x=x, y=-240.0, vy=-0.5, throttle=0.5, vx=0.5)
    back = dict(edge, y=-200.0, vy=0.5)
    out = run([edge] * 8 + [back] * 40)
    modes = [o["mode"] for o in out]
    assert modes[:3] == ["z1"] * 3  # edge counter 1..3
    assert modes[3:7] == ["z5"] * 4  # T_edge-th qualifying tick: brake 0.3
    assert all(o["brake"] == 0.3 and o["throttle"] == 0.0 for o in out[3:7])
    assert modes[7:33] == ["z6"] * 26  # avoid_out_step > 4: recovery, 26 ticks
    assert all(o["steer"] == steer and o["throttle"] == 0.3 and o["reverse"] is True for o in out[7:33])
    assert "z6" not in modes[33:]


def test_gear_init_throttle() -> None:
    out = run([dict(FAR, gear=0, throttle=0.1, vx=1.0)])
    assert out[0]["mode"] == "z3" and out[0]["throttle"] == 0.5
