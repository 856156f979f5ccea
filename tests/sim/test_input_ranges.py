"""The packaged specs' physical input ranges never put a healthy closed-loop run into the fail-safe.

Issue 11 section 3: every input of pss.yaml / pss_fixed.yaml / pss_paper.yaml declares a range
from the paper's vehicle and lot, and a value outside it is a fail-safe tick. A range that is
too tight would brake healthy runs, so here every input the simulator feeds the shield (every
lane, every 10 Hz decision) is checked against every packaged spec's ranges: a full expert
evaluation round (96 attempts, the shield on) and runaway attempts that leave the lot at full
throttle, forward and in reverse, until the judge ends them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pss_spec
from sim.batch import BatchWorld
from sim.evaluate import EvalConfig, evaluate
from sim.judge import Outcome
from sim.runner import run_batch
from sim.shield import INPUT_NAMES, ShieldAdapter
from sim.vehicle import COMMAND_DTYPE, VehicleParams
from sim.world import load_lot

SPECS = sorted(Path(pss_spec.__file__).parent.joinpath("specs").glob("*.yaml"))


class RecordingShield(ShieldAdapter):
    """The default shield, recording the range of every input it is fed and its fail-safe ticks."""

    def __init__(self, n: int) -> None:
        super().__init__("default", n)
        self.lo = {k: np.inf for k in INPUT_NAMES}
        self.hi = {k: -np.inf for k in INPUT_NAMES}
        self.failsafe_ticks = 0
        self.steps = 0

    def step(self, inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for k in INPUT_NAMES:
            v = np.asarray(inputs[k], dtype=float)
            assert np.isfinite(v).all(), k
            self.lo[k] = min(self.lo[k], float(v.min()))
            self.hi[k] = max(self.hi[k], float(v.max()))
        cmd, mode, fs = super().step(inputs)
        self.failsafe_ticks += int(np.count_nonzero(fs))
        self.steps += 1
        return cmd, mode, fs


def _inside_every_spec(rec: RecordingShield) -> None:
    for path in SPECS:
        spec = pss_spec.load(path)
        for inp in spec.inputs:
            if inp.range is None:
                continue
            lo, hi = inp.range
            assert lo <= rec.lo[inp.name] and rec.hi[inp.name] <= hi, (
                f"{path.name}: {inp.name} reached [{rec.lo[inp.name]}, {rec.hi[inp.name]}], range [{lo}, {hi}]")


class _Runaway:
    """Full throttle, wheels straight, in one direction: leaves the lot."""

    def __init__(self, reverse: bool, steer: float) -> None:
        self.reverse, self.steer = reverse, steer

    def reset(self, world: BatchWorld, lanes: np.ndarray) -> None:
        pass

    def act(self, obs: object, lanes: np.ndarray) -> np.ndarray:
        cmd = np.zeros(lanes.size, dtype=COMMAND_DTYPE)
        cmd["throttle"] = 1.0
        cmd["steer"] = self.steer
        cmd["reverse"] = self.reverse
        return cmd


def _expert_round(monkeypatch: pytest.MonkeyPatch, poses: tuple[int, ...] | None) -> None:
    pytest.importorskip("rsplan", reason="rsplan not installed: pip install rsplan")
    import importlib

    ev = importlib.import_module("sim.evaluate")
    from sim.expert import ExpertPolicy

    made: list[RecordingShield] = []

    def adapter(spec: object, n: int, backend: str = "auto") -> RecordingShield:
        assert spec == "default"
        made.append(RecordingShield(n))
        return made[-1]

    monkeypatch.setattr(ev, "ShieldAdapter", adapter)
    run = evaluate(ExpertPolicy, EvalConfig(rounds=1, shield="default", progress=False, poses=poses))
    rec, = made
    assert len(run.records) == 16 * (len(poses) if poses else 6) and rec.steps > 100
    assert rec.failsafe_ticks == 0
    _inside_every_spec(rec)
    # the expert really drives: speeds well away from 0 and both gears
    assert rec.hi["vx"] - rec.lo["vx"] > 1.0 or rec.hi["vy"] - rec.lo["vy"] > 1.0
    assert rec.lo["gear"] == -1 and rec.hi["gear"] == 1


def test_expert_sample_has_no_failsafe_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every slot, poses 0 and 3 of each (32 of the round's 96 attempts; ~8 s)."""
    _expert_round(monkeypatch, (0, 3))


@pytest.mark.slow
def test_expert_round_has_no_failsafe_tick(monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole round of `pss-sim eval --policy expert --shield default --rounds 1` (~22 s)."""
    _expert_round(monkeypatch, None)


@pytest.mark.parametrize("reverse,steer", [(False, 0.0), (True, 0.0), (False, 0.3), (True, -0.3)])
def test_attempts_that_leave_the_lot_stay_inside_the_ranges(reverse: bool, steer: float) -> None:
    lot = load_lot()
    from sim.protocol import protocol

    attempts = protocol(lot, 1, 0, None, None)[::6]  # one attempt per slot: 16 start poses
    world = BatchWorld.build(lot, attempts)
    rec = RecordingShield(world.n)
    res = run_batch(world, _Runaway(reverse, steer), rec)
    outcomes = set(res.judge.outcome.tolist())
    assert Outcome.RUNNING not in outcomes
    if steer == 0.0:  # straight along x: some start poses leave the lot without hitting a car
        assert Outcome.OUTBOUND in outcomes
    assert rec.failsafe_ticks == 0
    _inside_every_spec(rec)
    # at full throttle the car approaches the simulated top speed (18.0 m/s)
    assert max(abs(rec.lo["vx"]), abs(rec.hi["vx"]), abs(rec.lo["vy"]), abs(rec.hi["vy"])) <= \
        np.sqrt((VehicleParams().throttle_accel_mps2 - VehicleParams().rolling_decel_mps2)
                / VehicleParams().drag_per_m) + 1e-9
