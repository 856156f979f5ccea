"""Ego vehicle: kinematic bicycle with a longitudinal model, vectorised over N vehicles.

State and command are numpy structured arrays (arrays of structs). Frame: CARLA world frame
(left-handed, z up); yaw grows from +x toward +y; positive steer turns the wheels right, which
for forward motion increases yaw. Reference: e2e_parking_reference.md sections 3 and 5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "COMMAND_DTYPE",
    "STATE_DTYPE",
    "VehicleParams",
    "new_commands",
    "new_states",
    "step",
    "velocity_world",
]

STATE_DTYPE = np.dtype(
    [
        ("x", "f8"),  # m, actor origin (world frame)
        ("y", "f8"),  # m
        ("yaw", "f8"),  # rad
        ("v", "f8"),  # m/s, signed speed along the body x axis
        ("steer", "f8"),  # normalised [-1, 1], actual (rate limited) wheel angle / max
        ("gear", "i1"),  # 0 until throttle first engages after reset; then 1 or -1
        ("ax", "f8"),  # m/s^2 body-frame longitudinal acceleration (IMU)
        ("ay", "f8"),  # m/s^2 body-frame lateral acceleration (IMU, + to the right)
    ]
)

COMMAND_DTYPE = np.dtype(
    [("throttle", "f8"), ("brake", "f8"), ("steer", "f8"), ("reverse", "?")]
)


@dataclass(frozen=True)
class VehicleParams:
    """Ego constants. Dimensions from reference 5.1 (Tesla Model 3, approximate)."""

    length_m: float = 4.792  # bounding box 2 * 2.396
    width_m: float = 2.164  # bounding box 2 * 1.082
    box_offset_x_m: float = 0.029  # box centre ahead of the origin: (2.425 - 2.367) / 2
    wheelbase_m: float = 2.875  # real Model 3; axles symmetric about the origin
    max_steer_deg: float = 70.0  # front-wheel max steer of the blueprint (reference 5.1)
    steer_rate_per_s: float = 2.0  # ASSUMED: normalised steer units per second (lock-lock 1 s)
    throttle_accel_mps2: float = 3.5  # ASSUMED: drive acceleration at throttle 1
    brake_decel_mps2: float = 8.0  # ASSUMED: deceleration at brake 1
    rolling_decel_mps2: float = 0.25  # ASSUMED: rolling resistance while moving
    breakaway_decel_mps2: float = 0.4  # ASSUMED: static resistance; throttle < 0.114 stalls
    drag_per_m: float = 0.01  # ASSUMED: aerodynamic drag a = drag * v^2 [1/m]
    dt_s: float = 1.0 / 30.0  # physics tick (30 Hz)

    @property
    def half_length_m(self) -> float:
        return self.length_m / 2.0

    @property
    def half_width_m(self) -> float:
        return self.width_m / 2.0


def new_states(n: int) -> np.ndarray:
    return np.zeros(n, dtype=STATE_DTYPE)


def new_commands(n: int) -> np.ndarray:
    return np.zeros(n, dtype=COMMAND_DTYPE)


def _slip(steer: np.ndarray, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    delta = np.clip(steer, -1.0, 1.0) * np.deg2rad(p.max_steer_deg)
    tan_d = np.tan(delta)
    beta = np.arctan(0.5 * tan_d)  # lr / L = 0.5
    return tan_d, beta


def velocity_world(st: np.ndarray, p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """World-frame velocity (vx, vy) [m/s] of the actor origin."""
    _, beta = _slip(st["steer"], p)
    h = st["yaw"] + beta
    return st["v"] * np.cos(h), st["v"] * np.sin(h)


def _longitudinal(v, cmd, p: VehicleParams) -> np.ndarray:
    """Next signed speed [m/s] after one tick; lands exactly on 0 when it would cross it."""
    dt = p.dt_s
    throttle = np.clip(cmd["throttle"], 0.0, 1.0)
    brake = np.clip(cmd["brake"], 0.0, 1.0)
    direction = np.where(cmd["reverse"], -1.0, 1.0)
    drive = direction * throttle * p.throttle_accel_mps2
    brake_a = brake * p.brake_decel_mps2
    moving = v != 0.0
    sgn = np.sign(v)
    resist = brake_a + p.rolling_decel_mps2 + p.drag_per_m * v * v
    v_moving = v + (drive - sgn * resist) * dt
    crossed = np.sign(v_moving) != sgn  # stopped or reversed: exact stop at 0
    v_moving = np.where(crossed, 0.0, v_moving)
    # from rest: the drive must beat the brake plus the static breakaway resistance
    net = np.abs(drive) - brake_a - p.breakaway_decel_mps2
    v_rest = np.where(net > 0.0, np.sign(drive) * net * dt, 0.0)
    return np.where(moving, v_moving, v_rest)


def step(st: np.ndarray, cmd: np.ndarray, p: VehicleParams, active: np.ndarray | None = None
         ) -> None:
    """Advance `st` in place by one physics tick under `cmd` (only where `active`)."""
    dt = p.dt_s
    if active is None:
        active = np.ones(st.shape[0], dtype=bool)
    # steering actuator: rate limited toward the command
    max_ds = p.steer_rate_per_s * dt
    target = np.clip(cmd["steer"], -1.0, 1.0)
    steer = st["steer"] + np.clip(target - st["steer"], -max_ds, max_ds)
    v0 = st["v"]
    v1 = _longitudinal(v0, cmd, p)
    v_mid = 0.5 * (v0 + v1)
    tan_d, beta = _slip(steer, p)
    yaw_rate = v_mid * np.cos(beta) * tan_d / p.wheelbase_m
    h = st["yaw"] + beta + 0.5 * yaw_rate * dt
    x = st["x"] + v_mid * np.cos(h) * dt
    y = st["y"] + v_mid * np.sin(h) * dt
    yaw = np.mod(st["yaw"] + yaw_rate * dt + np.pi, 2.0 * np.pi) - np.pi
    engaged = cmd["throttle"] > 0.0
    gear = np.where(engaged, np.where(cmd["reverse"], -1, 1), st["gear"]).astype(np.int8)
    ax = (v1 - v0) / dt
    ay = v_mid * yaw_rate
    for name, val in (("x", x), ("y", y), ("yaw", yaw), ("v", v1), ("steer", steer),
                      ("gear", gear), ("ax", ax), ("ay", ay)):
        st[name] = np.where(active, val, st[name])
