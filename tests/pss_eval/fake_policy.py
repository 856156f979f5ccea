"""A policy factory with the signature of `policy.sim_policy.make_policy(faults, seed)`, for the
fault rows of pss-eval: the expert, with a perception fault that makes it speed."""

from __future__ import annotations

import numpy as np

from sim.expert import ExpertPolicy

FAULT_NAMES = ("overspeed",)


class FaultyExpert(ExpertPolicy):
    """`overspeed`: a stuck speed estimate, so the moving expert never brakes for speed and keeps
    at least half throttle (its stop commands, brake 1, are kept)."""

    def __init__(self, faults: str | None, seed: int) -> None:
        super().__init__()
        self.faults = faults
        self.seed = seed

    def act(self, obs, lanes):
        cmd = super().act(obs, lanes)
        if self.faults == "overspeed":
            moving = (cmd["brake"] < 1.0) & (np.asarray(obs.speed_kmh)[lanes] > 1.0)
            cmd["throttle"] = np.where(moving, np.maximum(cmd["throttle"], 0.5), cmd["throttle"])
            cmd["brake"] = np.where(moving, 0.0, cmd["brake"])
        return cmd


def make_policy(faults: str | None = None, seed: int = 0) -> FaultyExpert:
    if faults is not None and faults not in FAULT_NAMES:
        raise ValueError(f"unknown fault {faults!r}")
    return FaultyExpert(faults, seed)


def broken_policy(seed: int = 0) -> FaultyExpert:
    """A factory whose weights are missing: the run fails in the worker."""
    raise FileNotFoundError(f"policy checkpoint not found (seed {seed})")
