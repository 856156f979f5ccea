"""sim.layout_features: the staging-blocked poses documented for seed 0, and the occupancy counts
recomputed from the layout's own occupancy strings."""

from __future__ import annotations

import math

import pytest

from sim.layout_features import AttemptFeatures, attempt_features
from sim.protocol import protocol
from sim.world import load_lot, make_layout


@pytest.fixture(scope="module")
def seed0():
    lot = load_lot()
    attempts = [a for a in protocol(lot, 1, 0) if a.slot_id in ("2-1", "2-3", "3-7", "3-11")]
    return lot, attempts, attempt_features(lot, attempts)


def test_blocked_poses_of_seed_0_are_the_documented_ones(seed0) -> None:
    """docs/policy.md: at seed 0 the staged expert finds no staging pose for 2-1 and 3-7 at poses
    0-2 (driving +y); 2-3 and 3-11 always have one."""
    _, attempts, feats = seed0
    blocked = {(a.slot_id, a.pose) for a, f in zip(attempts, feats, strict=True) if f.staging_blocked}
    assert blocked == {("2-1", 0), ("2-1", 1), ("2-1", 2), ("3-7", 0), ("3-7", 1), ("3-7", 2)}


def test_counts_match_the_occupancy_strings(seed0) -> None:
    lot, attempts, feats = seed0
    for a, f in zip(attempts, feats, strict=True):
        assert isinstance(f, AttemptFeatures)
        rows = make_layout(lot, a.seed, a.target_index).occupancy_strings(lot)
        row, num = divmod(a.target_index, 16)
        assert rows[row][num] == "T"
        mine = rows[row]
        facing = rows[2 if row == 1 else 1]
        assert f.neighbours == sum(mine[j] == "X" for j in (num - 1, num + 1) if 0 <= j < 16)
        step = 1 if math.sin(math.radians(a.yaw0_deg)) > 0 else -1
        assert f.opposite_ahead == sum(facing[num + step * k] == "X" for k in range(3) if 0 <= num + step * k < 16)
        assert f.cars == make_layout(lot, a.seed, a.target_index).count
        assert 21 <= f.cars <= 63


def test_travel_direction_changes_the_facing_cars_counted() -> None:
    """Poses 0-2 drive +y, 3-5 drive -y: at 2-1 (slot number 1, the row's first) the -y run counts
    only the facing slot itself."""
    lot = load_lot()
    attempts = [a for a in protocol(lot, 1, 0, tasks=1)]
    feats = attempt_features(lot, attempts)
    facing = make_layout(lot, 0, attempts[0].target_index).occupancy_strings(lot)[2]
    for a, f in zip(attempts, feats, strict=True):
        want = sum(c == "X" for c in facing[0:3]) if a.pose < 3 else int(facing[0] == "X")
        assert f.opposite_ahead == want


def test_no_attempts_no_features() -> None:
    assert attempt_features(load_lot(), []) == []
