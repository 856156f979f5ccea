"""Closed-loop batch execution: every lane advances in one numpy loop (reference section 3).

Per agent step s of an attempt (evaluator frame s + 1):
  1. physics tick under the control applied in the previous iteration;
  2. agent: s < 30 hold (teleport to start, zero control, gear reset); s % 3 == 0 decide on
     the observation saved one tick earlier (policy, then shield); otherwise hold the command;
  3. judge frame on the current state with the control that acted during this tick;
  4. save the observation for the next iteration.

An optional `on_decide(loop, lanes, nominal, command)` hook sees every decision after the
shield (the nominal and the applied commands of the deciding lanes; `loop.mode`, `loop.s`,
`loop.obs_prev` and `loop.shield` as they stand then); it only reads, so results are unchanged.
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

__all__ = ["BatchLoop", "BatchPolicy", "BatchResult", "DecideHook", "SimConfig", "run_batch"]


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


#: `on_decide(loop, lanes, nominal, command)`: called after each decision (see the module docstring)
DecideHook = Callable[["BatchLoop", np.ndarray, np.ndarray, np.ndarray], None]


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


class BatchLoop:
    """The closed loop split at the decision point, so a caller (the batch runner, the
    gymnasium env) can supply the nominal command between `begin` and `end`."""

    def __init__(self, world: BatchWorld, shield: ShieldAdapter | None = None,
                 cfg: SimConfig | None = None, *, record_traj: bool = False,
                 on_decide: DecideHook | None = None) -> None:
        self.world, self.shield, self.cfg = world, shield, cfg or SimConfig()
        self.on_decide = on_decide
        n = world.n
        self.st = new_states(n)
        _teleport(self.st, world, np.ones(n, bool))
        self.applied = new_commands(n)  # acts during the next physics tick
        self.held = new_commands(n)
        self.reported = new_commands(n)
        self.held_differs = np.zeros(n, bool)
        self.mode = np.zeros(n, np.int64)
        self.failsafe = np.zeros(n, bool)
        self.js = new_judge(n)
        self.overrides = np.zeros(n, np.int64)
        self.t_inf = np.zeros(n)
        self.c_inf = np.zeros(n, np.int64)
        self.s = 0  # agent step of the current iteration
        self.running = np.ones(n, bool)
        self.obs_prev = _observe(self.st, self.cfg.vehicle, world, -1)
        self.record_traj = record_traj
        self.traj: list[np.ndarray] = []

    @property
    def finished(self) -> bool:
        return bool(self.js.done.all()) or self.s > self.cfg.judge.timeout_frames

    def begin(self) -> bool:
        """Physics tick and hold handling of step `s`; True when a decision is due now."""
        cfg = self.cfg
        self.running = ~self.js.done
        step(self.st, self.applied, cfg.vehicle, active=self.running)
        self.reported = self.applied.copy()
        if self.s < cfg.hold_ticks:
            _teleport(self.st, self.world, self.running)
            self.applied = new_commands(self.world.n)
            return False
        if (self.s - cfg.hold_ticks) % cfg.decision_period_ticks == 0:
            return True
        self.applied = self.held.copy()
        return False

    def decide(self, nominal: np.ndarray, lanes: np.ndarray, infer_s: float = 0.0) -> np.ndarray:
        """Apply the nominal commands of `lanes` through the shield; returns the commands."""
        self.t_inf[lanes] += infer_s / max(1, lanes.size)
        self.c_inf[lanes] += 1
        cmd = self.held.copy()
        cmd[lanes] = nominal
        if self.shield is not None:
            shielded, m, fs = self.shield.step(_shield_inputs(self.obs_prev, cmd.copy()))
            cmd[lanes] = shielded[lanes]
            self.mode[lanes] = m[lanes]
            self.failsafe[lanes] = fs[lanes]
            self.held_differs[lanes] = _differs(shielded[lanes], nominal)
        self.held = cmd
        self.applied = cmd.copy()
        if self.on_decide is not None:
            self.on_decide(self, lanes, nominal, cmd[lanes])
        return cmd[lanes]

    def end(self) -> None:
        """Judge frame s + 1 and the observation for the next iteration."""
        cfg, st, w = self.cfg, self.st, self.world
        if self.s >= cfg.hold_ticks:
            self.overrides += self.running & self.held_differs
        vx, vy = velocity_world(st, cfg.vehicle)
        judge_frame(
            self.js, cfg.judge, x=st["x"], y=st["y"], yaw_deg=np.rad2deg(st["yaw"]),
            speed_kmh=3.6 * np.hypot(vx, vy), ctrl_throttle=self.reported["throttle"],
            ctrl_reverse=self.reported["reverse"],
            collided=w.collides(st["x"], st["y"], st["yaw"], cfg.vehicle),
            out_of_bounds=w.out_of_bounds(st["x"], st["y"]),
            free_xy=w.free_xy, free_valid=w.free_valid, free_is_target=w.free_is_target,
            active=self.running)
        if self.record_traj:
            self.traj.append(np.stack([st["x"], st["y"], st["yaw"]], axis=1))
        self.obs_prev = _observe(st, cfg.vehicle, w, self.s)
        self.s += 1


def run_batch(
    world: BatchWorld,
    policy: BatchPolicy,
    shield: ShieldAdapter | None = None,
    cfg: SimConfig | None = None,
    *,
    record_traj: bool = False,
    record_decisions: bool = False,
    on_tick: Callable[[int, int], None] | None = None,
    on_decide: DecideHook | None = None,
) -> BatchResult:
    """Run every lane of `world` from its start pose to the judge's verdict."""
    loop = BatchLoop(world, shield, cfg, record_traj=record_traj, on_decide=on_decide)
    decisions: list[dict[str, np.ndarray]] = []
    policy.reset(world, np.arange(world.n))
    while not loop.finished:
        if loop.begin():
            lanes = np.nonzero(loop.running)[0]
            obs = loop.obs_prev
            t0 = time.perf_counter()
            nominal = policy.act(obs, lanes)
            dt_inf = time.perf_counter() - t0
            cmd = loop.decide(nominal, lanes, dt_inf)
            if record_decisions:
                decisions.append({
                    "step": np.full(lanes.size, loop.s), "lane": lanes,
                    "x": obs.x[lanes], "y": obs.y[lanes], "yaw": obs.yaw[lanes],
                    "v": obs.v_long[lanes], "target_point": obs.target_point[lanes],
                    "ego_motion": obs.ego_motion[lanes], "nominal": nominal,
                    "command": cmd, "mode": loop.mode[lanes].copy()})
        loop.end()
        if on_tick is not None:
            on_tick(loop.s, int(loop.js.done.sum()))
    return BatchResult(world, loop.js, loop.st.copy(), loop.overrides, loop.t_inf, loop.c_inf,
                       np.stack(loop.traj) if record_traj else None,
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
