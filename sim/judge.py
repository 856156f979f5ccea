"""The evaluation judge of `network_evaluator.py` (reference section 4), vectorised.

Every counter ticks at 30 Hz, once per evaluator frame. Outcomes are mutually exclusive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OUTCOMES", "JudgeConfig", "JudgeState", "Outcome", "judge_frame", "new_judge"]


class Outcome:
    """Outcome codes; `OUTCOMES[code]` is the metric column it counts toward."""

    RUNNING = 0
    TARGET_SUCCESS = 1
    TARGET_FAIL = 2
    NON_TARGET_SUCCESS = 3
    NON_TARGET_FAIL = 4
    COLLISION = 5
    OUTBOUND = 6
    TIMEOUT = 7


OUTCOMES = ("running", "TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR")


@dataclass(frozen=True)
class JudgeConfig:
    """Thresholds of reference 4.1/4.2 (frames at 30 Hz, metres, degrees, km/h)."""

    timeout_frames: int = 900  # fires when frames_total > 900, i.e. at frame 901
    outbound_frames: int = 300  # fires when the counter exceeds 300 (301 frames)
    confirm_frames: int = 60  # success/fail when a counter exceeds 60 (61 frames)
    dx_ok_m: float = 1.0
    dy_ok_m: float = 0.6
    theta_ok_deg: float = 10.0
    dx_near_m: float = 2.0
    dy_near_m: float = 1.2
    theta_near_deg: float = 20.0
    stop_speed_kmh: float = 0.001
    # APE / closest-slot distance: planar by default (reference 9.1). Set to the ego-origin
    # height above the slot centre (0.32682 - 0.3 m) to reproduce the 3-D distance.
    z_offset_m: float = 0.0
    frame_rate_hz: float = 30.0


@dataclass
class JudgeState:
    """Per-attempt judge counters and results (arrays of length N)."""

    frames: np.ndarray
    outbound: np.ndarray
    in_goal: np.ndarray
    near_goal: np.ndarray
    near_other: np.ndarray
    outcome: np.ndarray
    pos_err_m: np.ndarray
    orient_err_deg: np.ndarray
    time_s: np.ndarray
    closest: np.ndarray  # index into the free slots, at the last frame the car was stopped (-1: never)

    @property
    def done(self) -> np.ndarray:
        return self.outcome != Outcome.RUNNING


def new_judge(n: int) -> JudgeState:
    z = np.zeros(n, dtype=np.int64)
    nan = np.full(n, np.nan)
    return JudgeState(z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), nan.copy(),
                      nan.copy(), nan.copy(), np.full(n, -1, dtype=np.int64))


def orientation_error_deg(yaw_deg: np.ndarray) -> np.ndarray:
    """theta = min(|yaw|, 180 - |yaw|): deviation from the x axis, either direction."""
    a = np.abs(yaw_deg)
    return np.minimum(a, 180.0 - a)


def judge_frame(
    js: JudgeState,
    cfg: JudgeConfig,
    *,
    x: np.ndarray,
    y: np.ndarray,
    yaw_deg: np.ndarray,
    speed_kmh: np.ndarray,
    ctrl_throttle: np.ndarray,
    ctrl_reverse: np.ndarray,
    collided: np.ndarray,
    out_of_bounds: np.ndarray,
    free_xy: np.ndarray,
    free_valid: np.ndarray,
    free_is_target: np.ndarray,
    active: np.ndarray,
) -> None:
    """One evaluator frame (reference 4.1) for the lanes in `active` that are still running.

    `free_xy` (N, F, 2) holds the free slot centres, `free_valid` (N, F) masks padding and
    `free_is_target` (N, F) flags the target among them.
    """
    live = active & ~js.done
    js.frames += live
    t = js.frames / cfg.frame_rate_hz

    def finish(mask: np.ndarray, code: int) -> None:
        js.outcome[mask] = code
        js.time_s[mask] = t[mask]

    col = live & collided
    finish(col, Outcome.COLLISION)
    live &= ~col
    tmo = live & (js.frames > cfg.timeout_frames)
    finish(tmo, Outcome.TIMEOUT)
    live &= ~tmo
    js.outbound = np.where(live & out_of_bounds, js.outbound + 1, np.where(live, 0, js.outbound))
    ob = live & (js.outbound > cfg.outbound_frames)
    finish(ob, Outcome.OUTBOUND)
    live &= ~ob

    # goal check (reference 4.2): the stop predicate gates everything after it, so the
    # closest-slot search runs only for the lanes that are stopped this frame
    stopped = (ctrl_throttle == 0.0) & (speed_kmh < cfg.stop_speed_kmh) & ctrl_reverse
    not_stopped = live & ~stopped
    js.in_goal[not_stopped] = 0
    js.near_goal[not_stopped] = 0
    js.near_other[not_stopped] = 0
    live &= stopped
    rows = np.nonzero(live)[0]
    if rows.size == 0:
        return
    ddx = x[rows, None] - free_xy[rows, :, 0]
    ddy = y[rows, None] - free_xy[rows, :, 1]
    d2 = ddx * ddx + ddy * ddy + cfg.z_offset_m**2
    d2 = np.where(free_valid[rows], d2, np.inf)
    k = np.argmin(d2, axis=1)
    sub = np.arange(rows.size)
    n = x.shape[0]
    dist = np.zeros(n)
    dx = np.zeros(n)
    dy = np.zeros(n)
    dist[rows] = np.sqrt(d2[sub, k])
    dx[rows] = np.abs(ddx[sub, k])
    dy[rows] = np.abs(ddy[sub, k])
    is_target = np.zeros(n, dtype=bool)
    is_target[rows] = free_is_target[rows, k]
    js.closest[rows] = k
    theta = orientation_error_deg(yaw_deg)
    ok = (dx <= cfg.dx_ok_m) & (dy <= cfg.dy_ok_m) & (theta <= cfg.theta_ok_deg)
    js.in_goal += live & ok
    succ = live & (js.in_goal > cfg.confirm_frames)
    ts = succ & is_target
    finish(ts, Outcome.TARGET_SUCCESS)
    js.pos_err_m[ts] = dist[ts]
    js.orient_err_deg[ts] = theta[ts]
    finish(succ & ~is_target, Outcome.NON_TARGET_SUCCESS)
    live &= ~succ
    near = (
        ((dx > cfg.dx_ok_m) & (dx <= cfg.dx_near_m))
        | ((dy > cfg.dy_ok_m) & (dy <= cfg.dy_near_m))
        | ((theta > cfg.theta_ok_deg) & (theta <= cfg.theta_near_deg))
    )
    js.near_goal += live & near & is_target
    js.near_other += live & near & ~is_target
    tf = live & (js.near_goal > cfg.confirm_frames)
    finish(tf, Outcome.TARGET_FAIL)
    ntf = live & ~tf & (js.near_other > cfg.confirm_frames)
    finish(ntf, Outcome.NON_TARGET_FAIL)
