"""Golden traces derived by hand from the released rules (reference section 6.2)."""

from __future__ import annotations

import math

import pss_spec

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
X_GOAL = 290.9
BASE = {
    "x": 285.6,
    "y": -220.0,
    "yaw": 90.0,
    "vx": 0.0,
    "vy": 0.0,
    "vz": 0.0,
    "x_goal": X_GOAL,
    "gear": 1,
    "throttle": 0.0,
    "brake": 0.0,
    "steer": 0.0,
    "reverse": False,
}


def run(segments):
    it = pss_spec.Interpreter(SPEC)
    out = []
    for changes, n in segments:
        for _ in range(n):
            out.append(it.step({**BASE, **changes}))
    return out


def modes(outs):
    return [o["mode"] for o in outs]


def test_22_stalled_ticks_start_a_0_3_boost_for_11_ticks():
    outs = run([({}, 60)])
    thr = [o["throttle"] for o in outs]
    assert thr[:21] == [0.0] * 21  # ticks 1..21: counting
    assert thr[21:32] == [0.3] * 11  # ticks 22..32: boost (boot_step 1..11)
    assert thr[32:53] == [0.0] * 21  # release resets the stall counter: 21 more ticks
    assert thr[53] == 0.3  # tick 54: the next boost
    assert modes(outs)[21] == "z3" and modes(outs)[20] == "z1"


def test_policy_brake_releases_the_boost_after_that_ticks_throttle():
    outs = run([({}, 23), ({"brake": 0.5}, 1), ({}, 2)])
    assert outs[22]["throttle"] == 0.3
    assert outs[23]["throttle"] == 0.3 and outs[23]["brake"] == 0.5  # release tick: both
    assert outs[24]["throttle"] == 0.0 and outs[25]["throttle"] == 0.0


def test_stop_hold_releases_after_22_ticks_when_only_the_heading_keeps_it():
    # one tick at the slot's x latches; the heading (yaw 0) keeps the latch for 22 ticks in all
    moving = {"throttle": 0.2}  # not stalled (a stalled policy would start a boost meanwhile)
    outs = run([({**moving, "x": X_GOAL, "yaw": 0.0}, 1), ({**moving, "x": X_GOAL + 1.0, "yaw": 0.0}, 30)])
    m = modes(outs)
    assert m[:22] == ["z4"] * 22
    assert m[22:] == ["z1"] * 9
    stop = outs[0]
    assert (stop["throttle"], stop["brake"], stop["steer"], stop["reverse"]) == (0.0, 0.9, 0.0, True)


def test_stop_hold_relatches_at_once_inside_the_band():
    outs = run([({"x": X_GOAL + 0.05, "yaw": 0.0}, 50)])
    assert modes(outs) == ["z4"] * 50


def test_stop_latch_drops_when_heading_and_x_both_fail():
    outs = run([({"x": X_GOAL, "yaw": 90.0}, 1), ({"x": X_GOAL + 1.0, "yaw": 90.0}, 3)])
    assert modes(outs) == ["z4", "z1", "z1", "z1"]


def test_edge_brake_for_4_ticks_then_26_ticks_of_recovery():
    edge = {"y": -239.5, "vy": -0.5, "yaw": -90.0, "throttle": 0.2}
    away = {"y": -239.5, "vy": 0.5, "yaw": -90.0, "throttle": 0.2}
    outs = run([(edge, 8), (away, 30)])
    m = modes(outs)
    assert m[:3] == ["z1"] * 3
    assert m[3:7] == ["z5"] * 4
    assert m[7:33] == ["z6"] * 26
    assert m[33] == "z1"
    brake = outs[3]
    assert (brake["throttle"], brake["brake"], brake["reverse"]) == (0.0, 0.3, True)
    rec = outs[7]
    # x = 285.6 < x_goal = 290.9 -> steer_set = +theta_max
    assert (rec["throttle"], rec["brake"], rec["steer"], rec["reverse"]) == (0.3, 0.0, 0.7, True)


def test_gear_zero_forces_0_5_throttle_and_speed_limit_cuts_it():
    outs = run([({"gear": 0, "throttle": 0.1}, 1)])
    assert outs[0]["throttle"] == 0.5 and outs[0]["mode"] == "z3"
    v = 7.5 / 3.6
    outs = run([({"gear": 0, "vx": v}, 1)])
    assert outs[0]["throttle"] == 0.0 and outs[0]["mode"] == "z2"
    outs = run([({"vx": math.nextafter(v, 0), "throttle": 0.4}, 1)])
    assert outs[0]["throttle"] == 0.4 and outs[0]["mode"] == "z1"


def test_failsafe_holds_state_and_brakes():
    it = pss_spec.Interpreter(SPEC)
    for _ in range(5):
        it.step(BASE)
    before = it.snapshot()
    for bad in (
        {"vx": math.nan},
        {"x": math.inf},
        {"throttle": 1.5},
        {"gear": 1.5},
        {"reverse": 2},
        {"steer": -1.01},
        {"yaw": "north"},
    ):
        out = it.step({**BASE, **bad})
        assert out == {
            "throttle": 0.0,
            "brake": 1.0,
            "steer": 0.0,
            "reverse": False,
            "mode": "failsafe",
            "failsafe": True,
        }, bad
        assert it.snapshot() == before
    assert it.step(BASE)["failsafe"] is False
    assert it.state["stop_count"] == before["stop_count"] + 1


def test_misspelled_input_name_raises_naming_it():
    it = pss_spec.Interpreter(SPEC)
    bad = dict(BASE)
    bad["thrrottle"] = bad.pop("throttle")
    try:
        it.step(bad)
    except pss_spec.InputNameError as exc:
        msg = str(exc)
        assert "'throttle'" in msg and "'thrrottle'" in msg and "expected exactly" in msg
    else:  # pragma: no cover
        raise AssertionError("no error")


def test_numpy_scalars_are_accepted_and_flags_are_not_numbers():
    import numpy as np

    it, ref = pss_spec.Interpreter(SPEC), pss_spec.Interpreter(SPEC)
    np_inputs = {k: (np.bool_(v) if isinstance(v, bool) else np.int64(v) if isinstance(v, int) else np.float64(v))
                 for k, v in {**BASE, "throttle": 0.2}.items()}
    for _ in range(3):
        assert it.step(np_inputs) == ref.step({**BASE, "throttle": 0.2})
    assert it.step({**BASE, "gear": True})["failsafe"] is True
    assert it.step({**BASE, "x": "285.6"})["failsafe"] is True
    assert it.step({**BASE, "reverse": 1})["failsafe"] is False
