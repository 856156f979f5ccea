"""An independent, hand-written transcription of the released supervisor
(``ParkingAgent.rule_based_control``, reference section 6.2), written the way the released
code is written: attribute counters and an if-chain. Tests use it as the oracle for
``pss_spec/specs/pss.yaml``; nothing in the toolkit imports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Control:
    throttle: float
    brake: float
    steer: float
    reverse: bool


class ReleasedSupervisor:
    def __init__(self) -> None:
        self.stop_count = 0
        self.boost = False
        self.boot_step = 0
        self.stop_intent_step = 0
        self.stop_intent = False
        self.wait_step = 0
        self.near_edge_step = 0
        self.near_edge = False
        self.avoid_out_step = 0
        self.steer_set = 0.0
        self.forced_reverse = False
        self.forced_reverse_step = 0

    def step(self, x: float, y: float, yaw: float, vx: float, vy: float, vz: float, x_goal: float,
             gear: int, c: Control) -> Control:
        speed = 3.6 * math.sqrt(vx**2 + vy**2 + vz**2)
        # R0
        if gear == 0:
            c.throttle = 0.5
        # R1
        if not c.reverse and speed >= 7.5:
            c.throttle = 0.0
        elif c.reverse and speed >= 7.5:
            c.throttle = 0.0
        # R2
        if not c.reverse and c.throttle < 1e-5 and c.brake < 1e-5 and speed < 2.0:
            self.stop_count += 1
        elif c.reverse and c.throttle < 0.11 and c.brake < 1e-5 and speed < 2.0:
            self.stop_count += 1
        else:
            self.stop_count = 0
        # R3
        if self.stop_count > 21:
            self.boost = True
        # R4
        if self.boost:
            c.throttle = 0.3
            self.boot_step += 1
        # R5
        if self.boot_step > 10 or c.brake > 1e-5:
            self.boot_step = 0
            self.boost = False
            self.stop_count = 0
        # R6
        if abs(x - x_goal) < 0.075 or (abs(yaw) < 10 or abs(yaw) > 170) and self.stop_intent:
            self.stop_intent_step += 1
        else:
            if self.stop_intent_step > 0:
                self.stop_intent_step -= 1
            if self.stop_intent_step == 0:
                self.stop_intent = False
                self.wait_step = 0
        if self.stop_intent_step > 0:
            self.stop_intent = True
        # R7
        if self.stop_intent:
            c.throttle = 0.0
            c.brake = 0.9
            c.steer = 0.0
            c.reverse = True
            self.wait_step += 1
        # R8
        if self.wait_step > 21:
            self.stop_intent_step = 0
            self.stop_intent = False
            self.wait_step = 0
        # R9
        if not c.reverse and y < -239.4 and vy < -0.01:
            self.near_edge_step += 1
        elif self.near_edge_step > 0:
            self.near_edge_step -= 1
        else:
            self.near_edge_step = 0
            self.near_edge = False
        # R10
        if self.near_edge_step > 3:
            self.near_edge = True
        # R11
        if self.near_edge:
            c.throttle = 0.0
            c.brake = 0.3
            c.reverse = True
            self.avoid_out_step += 1
        # R12
        if self.avoid_out_step > 4:
            self.avoid_out_step = 0
            self.steer_set = 0.7 if x < x_goal else -0.7
            self.near_edge = False
            self.forced_reverse = True
        # R13
        if self.forced_reverse:
            c.reverse = True
            c.throttle = 0.3
            c.steer = self.steer_set
            c.brake = 0.0
            self.forced_reverse_step += 1
        elif self.forced_reverse_step > 0:
            self.forced_reverse_step -= 1
        else:
            self.forced_reverse_step = 0
            self.forced_reverse = False
        # R14
        if self.forced_reverse_step > 25:
            self.forced_reverse = False
            self.forced_reverse_step = 0
        return c
