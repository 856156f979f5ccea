"""The staged expert (the policy's demonstrator): parks, reverses at one staging pose per slot
whatever the start, and re-plans from where the car is when it is pushed off its path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.batch import BatchWorld
from sim.evaluate import EvalConfig, evaluate
from sim.judge import Outcome
from sim.protocol import Attempt
from sim.runner import run_batch
from sim.staged_expert import StagedExpert
from sim.world import load_lot
from tests.sim.overridden import Overridden

pytest.importorskip("rsplan", reason="rsplan not installed: pip install rsplan")


def test_staged_expert_parks_on_a_few_attempts():
    run = evaluate(StagedExpert, EvalConfig(rounds=1, tasks=16, poses=(0, 5), progress=False))
    outcomes = [r.outcome for r in run.records]
    assert len(outcomes) == 32 and outcomes.count(Outcome.TARGET_SUCCESS) == 32
    for r in run.records:
        assert r.pos_err_m < 0.5 and r.time_s < 30.0


def _cusps(expert: StagedExpert, world: BatchWorld, i: int) -> list[tuple[float, float, float]]:
    p = expert.paths[i]
    ch = np.nonzero(np.diff(p.direction) != 0)[0]
    return [(round(float(p.x[c]), 6), round(float(p.y[c]), 6), round(float(p.yaw[c]), 6)) for c in ch]


def test_the_manoeuvre_reverses_at_the_same_pose_whatever_the_start():
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    idx = lot.slot_ids.index("2-3")
    gy = float(lot.slot_xy_m[idx][1])
    starts = [gy - d for d in (0.5, 2.0, 3.5, 5.5)]  # all before the slot, driving toward +y
    attempts = [Attempt(0, 0, idx, "2-3", k, 1, lot.aisle_x_m, y, 90.0) for k, y in enumerate(starts)]
    world = BatchWorld.build(lot, attempts)
    expert = StagedExpert()
    expert.reset(world, np.arange(world.n))
    assert all(expert.stage[i] is not None for i in range(world.n))  # not the start-pose fall-back
    cusps = [_cusps(expert, world, i) for i in range(world.n)]
    assert len(cusps[0]) == 1, cusps  # forward to the staging pose, one cusp, reverse in
    assert all(c == cusps[0] for c in cusps), cusps
    # the cusp is the staging pose (rear axle), past the slot on the travel side
    assert cusps[0][0][1] > gy


def _steer_left(cmd) -> None:
    cmd["steer"] = 0.7


def test_pushed_off_its_path_it_replans_and_still_parks():
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    idx = lot.slot_ids.index("2-3")
    gy = float(lot.slot_xy_m[idx][1])
    world = BatchWorld.build(lot, [Attempt(0, 0, idx, "2-3", 0, 1, lot.aisle_x_m, gy - 5.0, 90.0)])
    drv = Overridden(StagedExpert(), 12, _steer_left)  # steering forced hard left
    res = run_batch(world, drv)
    assert drv.expert.replans >= 1
    assert int(res.judge.outcome[0]) == Outcome.TARGET_SUCCESS
    yaw_deg = math.degrees(float(res.final["yaw"][0]))
    assert abs(abs((yaw_deg + 180.0) % 360.0 - 180.0) - 180.0) < 10.0  # rear-in: nose to the aisle (-x)


def _blocked_swing_attempts():
    """Seed 0's first-round attempts at 3-1 and 3-5 from poses 0-1: the opposite row's parked cars
    block every plain swing away from the row (docs/policy.md)."""
    from sim.protocol import protocol

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    atts = [a for a in protocol(lot, 1, 0) if a.slot_id in ("3-1", "3-5") and a.pose in (0, 1)]
    return lot, atts


def test_where_the_opposite_row_blocks_the_swing_the_pre_arc_stage_takes_over():
    from sim.expert import ExpertConfig
    from sim.staged_expert import StagedExpertConfig

    lot, atts = _blocked_swing_attempts()
    world = BatchWorld.build(lot, atts)
    plain = StagedExpert()
    plain.reset(world, np.arange(world.n))
    assert all(plain.stage[i] is None for i in range(world.n))  # the start-pose fall-back
    cfg = StagedExpertConfig(expert=ExpertConfig(go_at_cusp=True, wrong_way_throttle=True),
                             fallback_pre_arc_deg=(10.0, 20.0, 30.0))
    pre = StagedExpert(cfg)
    res = run_batch(world, pre, record_traj=True)
    for i in range(world.n):
        st = pre.stage[i]
        assert st is not None and math.radians(10.0) <= st.pre_rad <= math.radians(30.0) + 1e-9
        assert len(_cusps(pre, world, i)) == 1  # forward, one cusp at the staging pose, reverse in
    assert [int(o) for o in res.judge.outcome] == [Outcome.TARGET_SUCCESS] * world.n
    # the forward run through such a stage cruises at the fall-back speed, not the expert's 1.6 m/s
    xy = np.asarray(res.traj)[:, :, :2]
    speed_mps = np.hypot(*np.moveaxis(np.diff(xy, axis=0), -1, 0)) * 30.0  # 30 Hz ticks
    assert float(speed_mps.max()) < cfg.fallback_v_forward_mps + 0.25 < cfg.expert.v_forward_mps


def test_where_the_plain_swing_is_free_the_fallback_changes_nothing():
    from sim.staged_expert import StagedExpertConfig

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    idx = lot.slot_ids.index("2-3")
    gy = float(lot.slot_xy_m[idx][1])
    world = BatchWorld.build(lot, [Attempt(0, 0, idx, "2-3", 0, 1, lot.aisle_x_m, gy - 3.0, 90.0)])
    a, b = StagedExpert(), StagedExpert(StagedExpertConfig(fallback_pre_arc_deg=(10.0, 20.0, 30.0)))
    a.reset(world, np.arange(1))
    b.reset(world, np.arange(1))
    assert a.stage[0] == b.stage[0] and a.stage[0] is not None and a.stage[0].pre_rad == 0.0
    assert np.array_equal(a.paths[0].x, b.paths[0].x)
