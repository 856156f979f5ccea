"""Closed-loop batch execution: every lane advances in one numpy loop (reference section 3).

Per agent step s of an attempt (evaluator frame s + 1):
  1. physics tick under the control applied in the previous iteration;
  2. agent: s < 30 hold (teleport to start, zero control, gear reset); s % 3 == 0 decide on
     the observation saved one tick earlier (policy, then shield); otherwise hold the command;
  3. judge frame on the current state with the control that acted during this tick;
  4. save the observation for the next iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from sim.batch import BatchWorld, Observation
from sim.judge import JudgeConfig, JudgeState, judge_frame, new_judge
from sim.shield import ShieldAdapter
from sim.vehicle import VehicleParams, new_commands, new_states, step, velocity_world

__all__ = ["BatchPolicy", "BatchResult", "SimConfig", "run_batch"]


@dataclass(frozen=True)
class SimConfig:
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    judge: JudgeConfig = field(default_factory=JudgeConfig)
    hold_ticks: int = 30  # 1 s hold at 30 Hz
    decision_period_ticks: int = 3  # 10 Hz decisions


class BatchPolicy(Protocol):
    """A nominal policy over lanes. `act` returns a COMMAND_DTYPE array, one row per lane."""

    def reset(self, world: BatchWorld, lanes: np.ndarray) -> None: ...

    def act(self, obs: Observation, lanes: np.ndarray) -> np.ndarray: ...


@dataclass
class BatchResult:
    world: BatchWorld
    judge: JudgeState
    final: np.ndarray  # STATE_DTYPE (N,)
    overrides: np.ndarray  # (N,) 30 Hz ticks with a shield command differing from the policy's
    infer_time_s: np.ndarray  # (N,) summed amortised policy wall time
    infer_count: np.ndarray  # (N,) number of inferences
    traj: np.ndarray | None = None  # (T, N, 3) x, y, yaw[rad] per tick, if recorded
    decisions: list[dict[str, np.ndarray]] | None = None  # per decision step, if recorded


def _observe(st, p: VehicleParams, world: BatchWorld, s: int) -> Observation:
    vx, vy = velocity_world(st, p)
    return Observation(world, s, st["x"].copy(), st["y"].copy(), np.rad2deg(st["yaw"]),
                       vx, vy, np.zeros_like(vx), st["v"].copy(), st["ax"].copy(),
                       st["ay"].copy(), st["gear"].astype(np.int64), st["steer"].copy())


def _teleport(st, world: BatchWorld, mask: np.ndarray) -> None:
    st["x"][mask] = world.start[mask, 0]
    st["y"][mask] = world.start[mask, 1]
    st["yaw"][mask] = world.start[mask, 2]
    for f in ("v", "steer", "ax", "ay", "gear"):
        st[f][mask] = 0


def run_batch(
    world: BatchWorld,
    policy: BatchPolicy,
    shield: ShieldAdapter | None = None,
    cfg: SimConfig | None = None,
    *,
    record_traj: bool = False,
    record_decisions: bool = False,
    on_tick: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Run every lane of `world` from its start pose to the judge's verdict."""
    cfg = cfg or SimConfig()
    p = cfg.vehicle
    n = world.n
    lanes_all = np.arange(n)
    st = new_states(n)
    _teleport(st, world, np.ones(n, bool))
    applied = new_commands(n)  # acts during the next physics tick
    held = new_commands(n)
    held_differs = np.zeros(n, bool)
    mode = np.zeros(n, np.int64)
    js = new_judge(n)
    overrides = np.zeros(n, np.int64)
    t_inf = np.zeros(n)
    c_inf = np.zeros(n, np.int64)
    traj: list[np.ndarray] = []
    decisions: list[dict[str, np.ndarray]] = []
    policy.reset(world, lanes_all)
    obs_prev = _observe(st, p, world, -1)
    max_steps = cfg.judge.timeout_frames + 1
    for s in range(max_steps):
        running = ~js.done
        if not running.any():
            break
        step(st, applied, p, active=running)
        reported = applied.copy()
        if s < cfg.hold_ticks:
            _teleport(st, world, running)
            applied = new_commands(n)
        elif (s - cfg.hold_ticks) % cfg.decision_period_ticks == 0:
            lanes = np.nonzero(running)[0]
            t0 = time.perf_counter()
            nominal = policy.act(obs_prev, lanes)
            dt_inf = time.perf_counter() - t0
            t_inf[lanes] += dt_inf / max(1, lanes.size)
            c_inf[lanes] += 1
            cmd = held.copy()
            cmd[lanes] = nominal
            if shield is not None:
                full_nominal = cmd.copy()
                shielded, m, _ = shield.step(_shield_inputs(obs_prev, full_nominal))
                cmd[lanes] = shielded[lanes]
                mode[lanes] = m[lanes]
                held_differs[lanes] = _differs(shielded[lanes], nominal)
            if record_decisions:
                decisions.append({"step": np.full(lanes.size, s), "lane": lanes,
                                  "nominal": nominal, "command": cmd[lanes].copy(),
                                  "mode": mode[lanes].copy()})
            held = cmd
            applied = held.copy()
        else:
            applied = held.copy()
        if s >= cfg.hold_ticks:
            overrides += running & held_differs
        vx, vy = velocity_world(st, p)
        judge_frame(
            js, cfg.judge, x=st["x"], y=st["y"], yaw_deg=np.rad2deg(st["yaw"]),
            speed_kmh=3.6 * np.hypot(vx, vy), ctrl_throttle=reported["throttle"],
            ctrl_reverse=reported["reverse"],
            collided=world.collides(st["x"], st["y"], st["yaw"], p),
            out_of_bounds=world.out_of_bounds(st["x"], st["y"]),
            free_xy=world.free_xy, free_valid=world.free_valid,
            free_is_target=world.free_is_target, active=running)
        if record_traj:
            traj.append(np.stack([st["x"], st["y"], st["yaw"]], axis=1))
        obs_prev = _observe(st, p, world, s)
        if on_tick is not None:
            on_tick(s, int(js.done.sum()))
    return BatchResult(world, js, st.copy(), overrides, t_inf, c_inf,
                       np.stack(traj) if record_traj else None,
                       decisions if record_decisions else None)


def _differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((a["throttle"] != b["throttle"]) | (a["brake"] != b["brake"])
            | (a["steer"] != b["steer"]) | (a["reverse"] != b["reverse"]))


def _shield_inputs(obs: Observation, cmd: np.ndarray) -> dict[str, np.ndarray]:
    return {
        "x": obs.x, "y": obs.y, "yaw": obs.yaw, "vx": obs.vx, "vy": obs.vy, "vz": obs.vz,
        "x_goal": obs.x_goal, "gear": obs.gear,
        "throttle": cmd["throttle"].copy(), "brake": cmd["brake"].copy(),
        "steer": cmd["steer"].copy(), "reverse": cmd["reverse"].copy(),
    }
