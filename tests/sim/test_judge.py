"""Judge (reference section 4) on constructed final poses, one case per outcome."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.judge import JudgeConfig, Outcome, judge_frame, new_judge, orientation_error_deg

TARGET = (290.9, -210.73)
OTHER = (290.9, -204.23)
CFG = JudgeConfig()


def run(frames, *, x, y, yaw=180.0, speed=0.0, throttle=0.0, reverse=True, collided=False,
        outside=False, js=None):
    js = js or new_judge(1)
    free = np.array([[TARGET, OTHER]])
    for _ in range(frames):
        judge_frame(js, CFG, x=np.array([x]), y=np.array([y]), yaw_deg=np.array([yaw]),
                    speed_kmh=np.array([speed]), ctrl_throttle=np.array([throttle]),
                    ctrl_reverse=np.array([reverse]), collided=np.array([collided]),
                    out_of_bounds=np.array([outside]), free_xy=free,
                    free_valid=np.ones((1, 2), bool), free_is_target=np.array([[True, False]]),
                    active=np.array([True]))
    return js


def test_target_success_after_61_stopped_frames():
    js = run(60, x=TARGET[0] + 0.5, y=TARGET[1] - 0.3, yaw=-175.0)
    assert js.outcome[0] == Outcome.RUNNING
    run(1, x=TARGET[0] + 0.5, y=TARGET[1] - 0.3, yaw=-175.0, js=js)
    assert js.outcome[0] == Outcome.TARGET_SUCCESS
    assert js.pos_err_m[0] == pytest.approx(math.hypot(0.5, 0.3))
    assert js.orient_err_deg[0] == pytest.approx(5.0)
    assert js.time_s[0] == pytest.approx(61 / 30)


def test_thresholds_inclusive():
    js = run(61, x=TARGET[0] + 1.0, y=TARGET[1] + 0.6, yaw=10.0)
    assert js.outcome[0] == Outcome.TARGET_SUCCESS


def test_forward_gear_never_succeeds_and_times_out():
    js = run(901, x=TARGET[0], y=TARGET[1], reverse=False)
    assert js.outcome[0] == Outcome.TIMEOUT and js.frames[0] == 901


def test_moving_or_throttle_blocks_the_stop_predicate():
    assert run(100, x=TARGET[0], y=TARGET[1], speed=0.001).outcome[0] == Outcome.RUNNING
    assert run(100, x=TARGET[0], y=TARGET[1], throttle=1e-6).outcome[0] == Outcome.RUNNING


def test_counter_resets_when_not_stopped():
    js = run(40, x=TARGET[0], y=TARGET[1])
    run(1, x=TARGET[0], y=TARGET[1], throttle=0.2, js=js)
    run(60, x=TARGET[0], y=TARGET[1], js=js)
    assert js.outcome[0] == Outcome.RUNNING
    run(1, x=TARGET[0], y=TARGET[1], js=js)
    assert js.outcome[0] == Outcome.TARGET_SUCCESS and js.frames[0] == 102


@pytest.mark.parametrize("dxy_yaw", [(1.5, 0.0, 180.0), (0.0, 1.0, 180.0), (0.0, 0.0, 165.0)])
def test_target_fail(dxy_yaw):
    dx, dy, yaw = dxy_yaw
    js = run(61, x=TARGET[0] + dx, y=TARGET[1] + dy, yaw=yaw)
    assert js.outcome[0] == Outcome.TARGET_FAIL


def test_non_target_success_and_fail():
    assert run(61, x=OTHER[0], y=OTHER[1]).outcome[0] == Outcome.NON_TARGET_SUCCESS
    js = run(61, x=OTHER[0] - 1.8, y=OTHER[1])
    assert js.outcome[0] == Outcome.NON_TARGET_FAIL
    assert np.isnan(js.pos_err_m[0])


def test_far_stop_times_out():
    assert run(901, x=TARGET[0] - 3.0, y=TARGET[1]).outcome[0] == Outcome.TIMEOUT


def test_collision_first():
    js = run(1, x=TARGET[0], y=TARGET[1], collided=True, outside=True)
    assert js.outcome[0] == Outcome.COLLISION and js.frames[0] == 1


def test_outbound_after_301_frames():
    js = run(300, x=310.0, y=-210.0, reverse=False, outside=True)
    assert js.outcome[0] == Outcome.RUNNING
    run(1, x=310.0, y=-210.0, reverse=False, outside=True, js=js)
    assert js.outcome[0] == Outcome.OUTBOUND and js.frames[0] == 301


def test_orientation_error():
    assert orientation_error_deg(np.array([-179.0, 0.0, 90.0, 170.0])).tolist() == [
        1.0, 0.0, 90.0, 10.0]
