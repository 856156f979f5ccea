"""Vehicle dynamics: straight line, turning radius, reverse, dead zone, exact stop, gear."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.vehicle import VehicleParams, new_commands, new_states, step, velocity_world

P = VehicleParams()


def drive(st, cmd, ticks):
    for _ in range(ticks):
        step(st, cmd, P)
    return st


def cmd_of(throttle=0.0, brake=0.0, steer=0.0, reverse=False, n=1):
    c = new_commands(n)
    c["throttle"], c["brake"], c["steer"], c["reverse"] = throttle, brake, steer, reverse
    return c


def test_straight_line_forward():
    st = new_states(1)
    st["yaw"] = math.radians(90.0)
    drive(st, cmd_of(throttle=0.3), 60)
    assert st["v"][0] > 0.5
    assert st["x"][0] == pytest.approx(0.0, abs=1e-9)
    assert st["y"][0] > 0.5
    assert st["yaw"][0] == pytest.approx(math.radians(90.0))
    vx, vy = velocity_world(st, P)
    assert vx[0] == pytest.approx(0.0, abs=1e-9) and vy[0] == pytest.approx(st["v"][0])


@pytest.mark.parametrize("steer", [0.3, 0.5, -0.7])
def test_turning_radius_matches_kinematic_bicycle(steer):
    st = new_states(1)
    st["steer"] = steer
    st["v"] = 1.0
    c = cmd_of(throttle=0.0715, steer=steer)  # about balances rolling resistance
    pts = []
    for _ in range(300):
        step(st, c, P)
        pts.append((st["x"][0], st["y"][0]))
    pts = np.array(pts)
    # algebraic circle fit
    a = np.c_[2 * pts, np.ones(len(pts))]
    b = (pts**2).sum(axis=1)
    cx, cy, k = np.linalg.lstsq(a, b, rcond=None)[0]
    radius = math.sqrt(k + cx**2 + cy**2)
    delta = abs(steer) * math.radians(P.max_steer_deg)
    beta = math.atan(0.5 * math.tan(delta))
    expected = (P.wheelbase_m / 2) / math.sin(beta)
    assert radius == pytest.approx(expected, rel=1e-3)
    # positive steer turns the yaw up (toward +y from +x) when driving forward
    assert math.copysign(1, st["yaw"][0]) == math.copysign(1, steer) or abs(st["yaw"][0]) > 1


def test_reverse_moves_backward():
    st = new_states(1)
    drive(st, cmd_of(throttle=0.3, reverse=True), 45)
    assert st["v"][0] < -0.3
    assert st["x"][0] < -0.2
    assert st["gear"][0] == -1


def test_dead_zone_small_throttle_does_not_move_from_rest():
    st = new_states(2)
    c = new_commands(2)
    c["throttle"] = [0.1, 0.2]
    drive(st, c, 90)
    assert st["v"][0] == 0.0 and st["x"][0] == 0.0
    assert st["v"][1] > 0.0


def test_exact_stop_under_brake():
    st = new_states(1)
    st["v"] = 2.0
    drive(st, cmd_of(brake=0.5), 30)
    assert st["v"][0] == 0.0  # exactly zero, not 1e-9
    x = st["x"][0]
    drive(st, cmd_of(brake=0.5, reverse=True), 30)
    assert st["v"][0] == 0.0 and st["x"][0] == x


def test_rolling_resistance_coasts_to_exact_stop():
    st = new_states(1)
    st["v"] = 0.5
    drive(st, cmd_of(), 90)
    assert st["v"][0] == 0.0


def test_gear_zero_until_throttle_engages():
    st = new_states(1)
    drive(st, cmd_of(brake=1.0, steer=0.5), 10)
    assert st["gear"][0] == 0
    drive(st, cmd_of(throttle=0.05), 1)
    assert st["gear"][0] == 1


def test_steering_rate_limited():
    st = new_states(1)
    step(st, cmd_of(steer=1.0), P)
    assert st["steer"][0] == pytest.approx(P.steer_rate_per_s * P.dt_s)


def test_inactive_lanes_frozen():
    st = new_states(2)
    c = new_commands(2)
    c["throttle"] = 0.5
    step(st, c, P, active=np.array([True, False]))
    assert st["v"][0] > 0 and st["v"][1] == 0 and st["gear"][1] == 0
