"""Stateful property tests: the generated shield in the simulator against the shipped Transformer
policy under perception faults and command perturbations chosen by Hypothesis.

A ``RuleBasedStateMachine`` starts at an evaluation pose Hypothesis picks from
``sim.protocol(lot, rounds=1)``, with a perception fault of ``policy.faults`` (kind, and the
intensity of each of its parameters, via ``dataclasses.replace``) and a policy seed. Every rule
runs the policy for one or more 10 Hz decisions and delivers its command as is, perturbed (offsets
on throttle, brake and steer, clipped to their ranges or not, a flipped reverse flag), stale (the
previous command), or corrupted (NaN / infinite). ``tests/integration/closed_loop.py`` checks
the same physical properties as against adversarial commands, at every 30 Hz tick.

The fast profile runs the machine on pss_fixed.yaml (every property asserted); the thorough
profile also on pss.yaml (the properties it keeps). The trained weights are
``policy/weights/bev_small.safetensors`` (``PSS_POLICY_CHECKPOINT`` names another checkpoint);
without them these tests skip, saying so.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import event, target
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, precondition, rule

pytest.importorskip("torch", reason="the Transformer policy needs the policy extra (torch)")
pytest.importorskip("safetensors", reason="the Transformer policy needs the policy extra (safetensors)")

from policy.faults import FAULT_NAMES, FaultConfig, fault_config
from policy.sim_policy import DEFAULT_CHECKPOINT, TransformerPolicy, load_model
from tests.integration.closed_loop import ATTEMPTS, LOW_Y_ATTEMPTS, PROPERTIES, ClosedLoop, Coverage, command
from tests.integration.machines import RunRecord, fast_settings, run_machine, run_once, thorough_settings

CHECKPOINT = Path(os.environ.get("PSS_POLICY_CHECKPOINT", str(DEFAULT_CHECKPOINT)))
needs_weights = pytest.mark.skipif(
    not CHECKPOINT.is_file(),
    reason=f"the shipped policy's weights {CHECKPOINT} are missing (train them with policy/train.py, "
    "or set PSS_POLICY_CHECKPOINT to a bev_small safetensors file)")

ATTEMPT = st.one_of(st.sampled_from(LOW_Y_ATTEMPTS), st.integers(0, len(ATTEMPTS) - 1))
FAULT = st.sampled_from([None, *FAULT_NAMES, "target_drift+mask_loss_edge", "phantom_target+bev_noise",
                         "mask_loss_edge+phantom_target"])
#: each fault parameter's range, and the fault that reads it
KNOBS: dict[str, tuple[tuple[float, float], tuple[str, ...]]] = {
    "drift_step_m": ((0.02, 0.6), ("target_drift",)),
    "p_loss": ((0.1, 1.0), ("mask_loss_edge",)),
    "edge_y_m": ((-236.0, -215.0), ("mask_loss_edge", "phantom_target")),
    "p_phantom": ((0.05, 1.0), ("phantom_target",)),
    "phantom_offset_m": ((0.5, 6.0), ("phantom_target",)),
    "p_flip": ((0.0, 0.05), ("bev_noise",)),
    "p_drop": ((0.0, 0.6), ("bev_noise",)),
}
INTENSITY = st.fixed_dictionaries({k: st.floats(*r) for k, (r, _) in KNOBS.items()})
DWELL = st.integers(1, 30)
OFFSET = st.floats(-1.0, 1.0)


def faults_with(kind: str | None, knobs: dict[str, float]) -> FaultConfig:
    """The named fault(s) with the intensities of the parameters they read."""
    base = fault_config(kind)
    on = {name for name in FAULT_NAMES if getattr(base, name)}
    return replace(base, **{k: v for k, v in knobs.items() if on & set(KNOBS[k][1])})


@cache
def model() -> Any:
    return load_model(CHECKPOINT)


live = precondition(lambda self: self.cl is not None and not self.cl.finished)


class PolicyShield(RuleBasedStateMachine):
    """The generated shield of ``spec_key`` against the Transformer policy, faulted and perturbed."""

    spec_key = "fixed"
    strict: tuple[str, ...] = PROPERTIES
    history = Coverage()
    examples = 0

    def __init__(self) -> None:
        super().__init__()
        self.cl: ClosedLoop | None = None
        self.cov = Coverage()
        self.policy: TransformerPolicy | None = None
        self.last: np.ndarray = command(0.0, 0.0, 0.0, False)

    @initialize(attempt=ATTEMPT, fault=FAULT, knobs=INTENSITY, seed=st.integers(0, 3))
    def start(self, attempt: int, fault: str | None, knobs: dict[str, float], seed: int) -> None:
        cfg = faults_with(fault, knobs)
        self.cl = ClosedLoop(attempt, self.spec_key, strict=self.strict, coverage=self.cov)
        self.policy = TransformerPolicy(model(), faults=cfg, seed=seed, threads=None)
        assert self.policy.faults == cfg
        self.policy.reset(self.cl.world, self.cl.lanes)
        event(f"fault {fault}")

    def _act(self) -> np.ndarray:
        assert self.cl is not None and self.policy is not None
        return self.policy.act(self.cl.obs, self.cl.lanes)

    def _deliver(self, cmd: np.ndarray) -> bool:
        assert self.cl is not None
        self.last = cmd
        return self.cl.decide(cmd)

    @live
    @rule(k=DWELL)
    def follow(self, k: int) -> None:
        """The policy's command, as is."""
        for _ in range(k):
            if not self._deliver(self._act()):
                return

    @live
    @rule(k=DWELL, dt=OFFSET, db=OFFSET, ds=st.floats(-2.0, 2.0), flip=st.booleans())
    def perturbed(self, k: int, dt: float, db: float, ds: float, flip: bool) -> None:
        """The policy's command plus offsets, clipped to the channels' ranges; reverse flipped or not."""
        for _ in range(k):
            c = self._act()
            c["throttle"] = np.clip(c["throttle"] + dt, 0.0, 1.0)
            c["brake"] = np.clip(c["brake"] + db, 0.0, 1.0)
            c["steer"] = np.clip(c["steer"] + ds, -1.0, 1.0)
            c["reverse"] = c["reverse"] ^ flip
            if not self._deliver(c):
                return

    @live
    @rule(kind=st.sampled_from(("offset", "nan", "inf")), channel=st.sampled_from(("throttle", "brake", "steer")),
          offset=st.floats(-3.0, 3.0))
    def invalid(self, kind: str, channel: str, offset: float) -> None:
        """One decision whose command is corrupted in one channel: an offset not clipped to the
        channel's range (out of range when large), NaN or infinite (the fail-safe's cases)."""
        c = self._act()
        c[channel] = {"offset": c[channel] + offset, "nan": math.nan, "inf": math.copysign(math.inf, offset)}[kind]
        self._deliver(c)

    @live
    @rule(k=DWELL)
    def stale(self, k: int) -> None:
        """The policy runs, but the previous command is delivered again (a frozen command link)."""
        for _ in range(k):
            self._act()
            if not self._deliver(self.last.copy()):
                return

    @precondition(lambda self: self.cl is not None and self.cl.finished)
    @rule(attempt=ATTEMPT)
    def next_attempt(self, attempt: int) -> None:
        """The next attempt, on the same supervisor (as the released code runs them)."""
        assert self.policy is not None
        self.cl = ClosedLoop(attempt, self.spec_key, strict=self.strict, coverage=self.cov, carry=self.cl)
        self.policy.reset(self.cl.world, self.cl.lanes)

    def teardown(self) -> None:
        cls = type(self)
        cls.examples += 1
        target(cls.history.rarity(self.cov), label="rarity of the visited modes and mode edges")
        for m in sorted(self.cov.modes):
            event(f"visited {m}")
        cls.history.merge(self.cov)


class PolicyReleased(PolicyShield):
    spec_key = "released"
    strict = ("command_valid", "boundary", "recovery_bound")


MACHINES = {"fixed": PolicyShield, "released": PolicyReleased}
FAST = fast_settings(max_examples=10, steps=16)
THOROUGH = thorough_settings(max_examples=60, steps=30)


def run_policy_machine(spec_key: str, cfg: Any, driver: str) -> RunRecord:
    """One inference thread while the machine runs: on two loaded cores two threads are 10-40x slower."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return run_machine(MACHINES[spec_key], cfg, spec_key, driver)
    finally:
        torch.set_num_threads(threads)


def policy_run(spec_key: str) -> RunRecord:
    """The fast-profile run, once per session (shared with the coverage test)."""
    return run_once(f"policy/{spec_key}", lambda: run_policy_machine(spec_key, FAST, "policy"))


@needs_weights
def test_every_property_holds_on_pss_fixed_against_the_faulty_policy() -> None:
    rec = policy_run("fixed")
    rec.reraise()
    assert rec.examples >= FAST.max_examples
    assert sum(rec.coverage.modes.values()) > 0


@needs_weights
@pytest.mark.slow
@pytest.mark.parametrize("spec_key", ["fixed", "released"])
def test_thorough_policy(spec_key: str) -> None:
    run_policy_machine(spec_key, THOROUGH, "policy-thorough").reraise()


def test_fault_intensities_reach_only_the_faults_that_read_them() -> None:
    knobs = {k: r[1] for k, (r, _) in KNOBS.items()}
    cfg = faults_with("phantom_target", knobs)
    assert cfg.phantom_target and not cfg.target_drift
    assert (cfg.p_phantom, cfg.phantom_offset_m, cfg.edge_y_m) == (1.0, 6.0, -215.0)
    assert cfg.drift_step_m == FaultConfig().drift_step_m and cfg.p_drop == FaultConfig().p_drop
    assert faults_with(None, knobs) == FaultConfig()
