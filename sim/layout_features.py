"""What an attempt's layout asks of a policy: features for failure analysis and candidate selection.

The protocol's layouts (reference 1.4: N ~ U{21..63} cars in random slots, reseeded per task) vary
in how hard they make the rear-in manoeuvre. Measured with the shipped ``bev_small`` weights over
the layout sets ``--seed 0..10`` (docs/policy.md, "What makes a layout set hard"), the feature that
separates success from failure most is whether the staged expert finds a plain staging swing at
all (:attr:`AttemptFeatures.staging_blocked`): where the opposite row's cars block every swing,
the demonstrator falls back to the start-pose plan, and the policy parks about a third as often.

* ``staging_blocked``: :class:`sim.staged_expert.StagedExpert` (default configuration: no pre-arc
  fallback) finds no staging pose for the attempt's slot, travel direction and layout;
* ``opposite_ahead``: cars in the facing row (row 2 <-> row 3 across the aisle) at the target's
  slot number and the next two in the travel direction (0..3), where the swing goes;
* ``neighbours``: occupied slots beside the target in its own row (0..2);
* ``cars``: the layout's N (occupied slots including the drawn-but-free target).

Slot numbers grow with y in every row, and same-numbered slots of rows 2 and 3 face each other
(``lot.slot_xy_m``), which is what the ``opposite_ahead`` count relies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.batch import BatchWorld
from sim.protocol import Attempt
from sim.world import LotMap, make_layout

__all__ = ["AttemptFeatures", "attempt_features"]

SLOTS_PER_ROW = 16
AHEAD_SLOTS = 3  # the target's own number and the next two in the travel direction


@dataclass(frozen=True)
class AttemptFeatures:
    staging_blocked: bool
    opposite_ahead: int  # 0..3 cars
    neighbours: int  # 0..2 cars
    cars: int  # N of the layout


def _facing_row(row: int) -> int:
    """Rows 2 and 3 (0-based 1 and 2) face each other across the aisle; rows 1 and 4 face a wall."""
    if row == 1:
        return 2
    if row == 2:
        return 1
    raise ValueError(f"row {row + 1} has no facing row across the evaluation aisle")


def attempt_features(lot: LotMap, attempts: list[Attempt]) -> list[AttemptFeatures]:
    """One :class:`AttemptFeatures` per attempt, in order (targets in rows 2 and 3)."""
    from sim.staged_expert import StagedExpert

    if not attempts:
        return []
    world = BatchWorld.build(lot, attempts)
    expert = StagedExpert()
    out = []
    for i, a in enumerate(attempts):
        layout = make_layout(lot, a.seed, a.target_index)
        occ = set(layout.occupied)
        row, num = divmod(a.target_index, SLOTS_PER_ROW)
        facing = _facing_row(row) * SLOTS_PER_ROW
        step = 1 if math.sin(math.radians(a.yaw0_deg)) > 0 else -1  # slot numbers grow with y
        ahead = [num + step * k for k in range(AHEAD_SLOTS)]
        out.append(AttemptFeatures(
            staging_blocked=expert.staging_pose(world, i) is None,
            opposite_ahead=sum(facing + j in occ for j in ahead if 0 <= j < SLOTS_PER_ROW),
            neighbours=sum(row * SLOTS_PER_ROW + j in occ for j in (num - 1, num + 1) if 0 <= j < SLOTS_PER_ROW),
            cars=layout.count))
    return out
