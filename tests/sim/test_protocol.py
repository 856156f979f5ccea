"""Protocol: targets, the 96 initial poses (reference 2.1 formulas and table), seeds."""

from __future__ import annotations

import pytest

from sim.protocol import eval_targets, initial_poses, protocol, training_targets
from sim.world import load_lot

# reference 2.1 table: slot n -> start y for k = 0..5
POSE_TABLE = {
    1: (-241.000, -238.546, -236.092, -233.638, -231.184, -228.730),
    3: (-236.53, -233.73, -230.93, -228.13, -225.33, -222.53),
    5: (-230.43, -227.63, -224.83, -222.03, -219.23, -216.43),
    7: (-224.23, -221.43, -218.63, -215.83, -213.03, -210.23),
    9: (-217.73, -214.93, -212.13, -209.33, -206.53, -203.73),
    11: (-211.23, -208.43, -205.63, -202.83, -200.03, -197.23),
    13: (-205.03, -202.23, -199.43, -196.63, -193.83, -191.03),
    15: (-198.53, -195.73, -192.93, -190.13, -187.33, -184.53),
}


@pytest.fixture(scope="module")
def lot():
    return load_lot()


def test_targets_order(lot):
    t = eval_targets(lot)
    assert t == list(range(16, 47, 2))
    assert [lot.slot_ids[i] for i in t][:3] == ["2-1", "2-3", "2-5"]
    assert [lot.slot_ids[i] for i in t][8] == "3-1"
    assert [lot.slot_ids[i] for i in training_targets(lot)][:2] == ["2-2", "2-4"]


def _formula(g: float) -> list[tuple[float, float, float]]:
    y_max, y_min = g + 7.0, g - 7.0
    if -236.0 < g < -235.0:
        y_min = -241.0
    dy = (y_max - y_min) / 5
    out, y = [], y_min
    for k in range(6):
        out.append((285.6, y, 90.0 if k < 3 else -90.0))
        y += dy
    return out


def test_96_poses_equal_reference(lot):
    count = 0
    for idx in eval_targets(lot):
        g = lot.slot_xy_m[idx][1]
        poses = initial_poses(lot, idx)
        assert poses == _formula(g)
        n = int(lot.slot_ids[idx].split("-")[1])
        for (x, y, _yaw), y_ref in zip(poses, POSE_TABLE[n], strict=True):
            assert x == pytest.approx(285.6)
            assert y == pytest.approx(y_ref, abs=1e-3)
            count += 1
        assert [p[2] for p in poses] == [90.0] * 3 + [-90.0] * 3
    assert count == 96


def test_rounds_and_seeds(lot):
    att = protocol(lot, rounds=4)
    assert len(att) == 384
    assert [a.seed for a in att[:12:6]] == [0, 1]
    assert all(a.seed == a.task for a in att)
    assert att[96].round == 1 and att[96].slot_id == "2-1" and att[96].seed == 0
    assert protocol(lot, rounds=1, random_seed=5)[0].seed == 5
