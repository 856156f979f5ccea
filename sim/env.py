"""Scalar gymnasium interface: one attempt of the reference protocol per episode.

One `step` is one 10 Hz decision: the action is the nominal command, optionally filtered by
the shield, held for three 30 Hz physics ticks, each judged. The observation is the state one
tick before the next decision (reference 3.1). Registered as "PSSParking-v0".
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sim.batch import BatchWorld
from sim.judge import OUTCOMES, Outcome
from sim.protocol import Attempt as _Attempt
from sim.protocol import eval_targets, initial_poses
from sim.runner import BatchLoop, SimConfig
from sim.shield import ShieldAdapter
from sim.vehicle import new_commands
from sim.world import LotMap, load_lot

__all__ = ["ENV_ID", "PSSParkingEnv", "register"]

ENV_ID = "PSSParking-v0"


class PSSParkingEnv(gym.Env):
    """Observation: {"bev": (200, 200) uint8 classes, "ego_motion": [km/h, m/s^2, m/s^2],
    "target_point": [m, m, deg]}. Action: [throttle, brake, steer, reverse>0.5].
    Reward: +1 on target success, -1 on collision, else 0 (evaluation env, not shaped)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, shield: str | None = None, lot: LotMap | None = None,
                 sim: SimConfig | None = None, render_mode: str | None = None) -> None:
        self.lot = lot or load_lot()
        self.sim = sim or SimConfig()
        self.shield_spec = shield
        self.render_mode = render_mode
        self.observation_space = spaces.Dict({
            "bev": spaces.Box(0, 2, (200, 200), np.uint8),
            "ego_motion": spaces.Box(np.array([0, -100, -100], np.float32),
                                     np.array([400, 100, 100], np.float32), dtype=np.float32),
            "target_point": spaces.Box(np.array([-200, -200, -180], np.float32),
                                       np.array([200, 200, 180], np.float32), dtype=np.float32),
        })
        self.action_space = spaces.Box(np.array([0, 0, -1, 0], np.float32),
                                       np.array([1, 1, 1, 1], np.float32), dtype=np.float32)
        self._loop: BatchLoop | None = None
        self._shield: ShieldAdapter | None = None

    def _obs(self) -> dict[str, np.ndarray]:
        assert self._loop is not None
        o = self._loop.obs_prev
        return {"bev": o.bev()[0], "ego_motion": o.ego_motion[0].astype(np.float32),
                "target_point": o.target_point[0].astype(np.float32)}

    def _info(self) -> dict[str, Any]:
        assert self._loop is not None
        js, loop = self._loop.js, self._loop
        modes = self._shield.modes if self._shield is not None else ()
        m = int(loop.mode[0])
        return {"outcome": OUTCOMES[int(js.outcome[0])], "frames": int(js.frames[0]),
                "in_goal": int(js.in_goal[0]), "near_goal": int(js.near_goal[0]),
                "near_other": int(js.near_other[0]), "outbound_frames": int(js.outbound[0]),
                "shield_mode": modes[m] if modes else "none",
                "failsafe": bool(loop.failsafe[0]), "overrides": int(loop.overrides[0]),
                "attempt": self._attempt, "action_failsafe": bool(getattr(self, "_action_failsafe", False))}

    def _advance_to_decision(self) -> None:
        loop = self._loop
        assert loop is not None
        while not loop.finished:
            if loop.begin():
                return
            loop.end()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        targets = eval_targets(self.lot)
        if "slot" in options:
            task = targets.index(self.lot.slot_index(str(options["slot"])))
        else:
            task = int(self.np_random.integers(len(targets)))
        pose = int(options.get("pose", self.np_random.integers(self.lot.eval.attempts_per_slot)))
        idx = targets[task]
        x, y, yaw = initial_poses(self.lot, idx)[pose]
        self._attempt = _Attempt(0, task, idx, self.lot.slot_ids[idx], pose,
                                 int(options.get("layout_seed", task)), x, y, yaw)
        world = BatchWorld.build(self.lot, [self._attempt])
        if self.shield_spec is not None and self._shield is None:
            self._shield = ShieldAdapter(self.shield_spec, 1)
        if self._shield is not None and options.get("reset_shield", False):
            self._shield.reset()
        self._loop = BatchLoop(world, self._shield, self.sim)
        self._advance_to_decision()
        return self._obs(), self._info()

    def step(self, action):
        loop = self._loop
        assert loop is not None, "call reset() first"
        cmd = new_commands(1)
        a = _action(action)
        self._action_failsafe = a is None
        if a is None:  # a non-finite or non-numeric action: the fail-safe command (full brake)
            cmd["throttle"], cmd["brake"], cmd["steer"], cmd["reverse"] = 0.0, 1.0, 0.0, False
        else:
            cmd["throttle"] = np.clip(a[0], 0, 1)
            cmd["brake"] = np.clip(a[1], 0, 1)
            cmd["steer"] = np.clip(a[2], -1, 1)
            cmd["reverse"] = a[3] > 0.5
        loop.decide(cmd, np.array([0]))
        loop.end()
        self._advance_to_decision()
        outcome = int(loop.js.outcome[0])
        terminated = outcome != Outcome.RUNNING
        reward = 1.0 if outcome == Outcome.TARGET_SUCCESS else (
            -1.0 if outcome == Outcome.COLLISION else 0.0)
        return self._obs(), reward, terminated, False, self._info()

    def render(self):
        if self.render_mode != "rgb_array" or self._loop is None:
            return None
        bev = self._obs()["bev"]
        palette = np.array([[30, 30, 30], [70, 130, 220], [240, 200, 40]], np.uint8)
        return palette[bev[::-1]]  # forward at the top


def _action(action) -> np.ndarray | None:
    """The four action values as float64, or None where any is NaN, infinite or not a number
    (the caller then applies the fail-safe command). A wrong shape is a caller's mistake and
    raises ValueError."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        a = None
    if a is None:
        if np.shape(np.asarray(action, dtype=object)) != (4,):
            raise ValueError(f"action must be 4 values (throttle, brake, steer, reverse), got {action!r}")
        return None
    if a.shape != (4,):
        raise ValueError(f"action must have shape (4,), got {a.shape}")
    return a if bool(np.isfinite(a).all()) else None


def register() -> None:
    """Register ENV_ID with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="sim.env:PSSParkingEnv", max_episode_steps=300)


register()
