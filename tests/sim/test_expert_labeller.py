"""The expert as a labeller of a learner's states (``ExpertConfig.go_at_cusp`` and
``wrong_way_throttle``, the "perceivable" expert of policy.data): its command must not depend on
what a memoryless learner cannot perceive (the sign of the velocity, the decision index at a cusp)."""

from __future__ import annotations

import itertools

import pytest

from sim.batch import BatchWorld
from sim.expert import ExpertConfig
from sim.judge import Outcome
from sim.protocol import Attempt
from sim.runner import run_batch
from sim.staged_expert import StagedExpert, StagedExpertConfig
from sim.world import load_lot
from tests.sim.overridden import Overridden

pytest.importorskip("rsplan", reason="rsplan not installed: pip install rsplan")

PERCEIVABLE = StagedExpertConfig(expert=ExpertConfig(go_at_cusp=True, wrong_way_throttle=True))


def _world(slots=("2-3", "3-9")) -> BatchWorld:
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    attempts = []
    for k, sid in enumerate(slots):
        idx = lot.slot_ids.index(sid)
        gy = float(lot.slot_xy_m[idx][1])
        attempts.append(Attempt(0, k, idx, sid, 0, 1, lot.aisle_x_m, gy - 5.0, 90.0))
    return BatchWorld.build(lot, attempts)


def _stand_then_go(decisions) -> tuple[int, int]:
    """(standing full brakes followed by a drive-off, drive-offs from standing) over all lanes."""
    seq: dict[int, list[tuple[float, float, float]]] = {}
    for d in decisions:
        for j, lane in enumerate(d["lane"]):
            c = d["command"][j]
            seq.setdefault(int(lane), []).append((float(d["v"][j]), float(c["brake"]), float(c["throttle"])))
    brake_then_go = go = 0
    for rows in seq.values():
        for (v0, b0, _), (v1, _, t1) in itertools.pairwise(rows):
            if abs(v0) < 0.05 and abs(v1) < 0.05 and t1 > 0:
                go += 1
                brake_then_go += b0 >= 1.0
    return brake_then_go, go


def test_at_a_standing_cusp_the_perceivable_expert_drives_off_at_once():
    staged = run_batch(_world(), StagedExpert(), record_decisions=True)
    perceivable = run_batch(_world(), StagedExpert(PERCEIVABLE), record_decisions=True)
    for res in (staged, perceivable):
        assert list(res.judge.outcome) == [Outcome.TARGET_SUCCESS] * 2
    b_staged, go_staged = _stand_then_go(staged.decisions)
    b_perc, _ = _stand_then_go(perceivable.decisions)
    assert b_staged >= 2 and go_staged >= 2  # one cusp per attempt: standing, braked once, then go
    assert b_perc == 0


def _backward(cmd) -> None:
    cmd["throttle"], cmd["brake"], cmd["reverse"], cmd["steer"] = 0.3, 0.0, True, 0.0


@pytest.mark.parametrize("cfg", [None, PERCEIVABLE], ids=["staged", "perceivable"])
def test_moving_against_the_run_the_label_is_a_brake_or_a_drive_toward_it(cfg):
    drv = Overridden(StagedExpert(cfg), 6, _backward)  # driven backward: a learner's error
    res = run_batch(_world(("2-3",)), drv)
    backward = [lab for lab, v in zip(drv.labels, drv.v, strict=True) if v < -0.05]
    assert len(backward) >= 3
    for lab in backward:
        if cfg is None:
            assert float(lab["brake"][0]) == 1.0 and float(lab["throttle"][0]) == 0.0
        else:  # throttle in the run's (forward) gear: it stops the car, then drives it
            assert float(lab["brake"][0]) == 0.0 and float(lab["throttle"][0]) > 0.0
            assert not bool(lab["reverse"][0])
    assert int(res.judge.outcome[0]) == Outcome.TARGET_SUCCESS
