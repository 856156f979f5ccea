"""A test driver: the expert decides (and labels) every decision, but for its first `n` decisions
the car gets `force(command)` instead, as a learner's error would push it off the expert's path."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class Overridden:
    def __init__(self, expert, n: int, force: Callable[[np.ndarray], None]) -> None:
        self.expert, self.n, self.force, self.k = expert, n, force, 0
        self.labels: list[np.ndarray] = []  # the expert's commands on the overridden decisions
        self.v: list[float] = []  # the signed speed of lane 0 there [m/s]

    def reset(self, world, lanes):
        self.expert.reset(world, lanes)

    def act(self, obs, lanes):
        cmd = self.expert.act(obs, lanes)
        self.k += 1
        if self.k <= self.n:
            self.labels.append(cmd.copy())
            self.v.append(float(obs.v_long[lanes][0]))
            cmd = cmd.copy()
            self.force(cmd)
        return cmd
