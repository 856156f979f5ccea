"""The evaluation protocol (reference 1.3, 2.1-2.3): targets, initial poses, rounds, seeds."""

from __future__ import annotations

from dataclasses import dataclass

from sim.world import LotMap

__all__ = ["Attempt", "eval_targets", "initial_poses", "protocol", "training_targets"]


@dataclass(frozen=True)
class Attempt:
    """One evaluation attempt: where the ego starts and which slot it must park in."""

    round: int
    task: int  # 0..15 within the round
    target_index: int  # slot list index, 16*(row-1) + (slot-1)
    slot_id: str
    pose: int  # k = 0..P-1
    seed: int
    x0_m: float
    y0_m: float
    yaw0_deg: float


def eval_targets(lot: LotMap) -> list[int]:
    """Slot indices 16, 18, ..., 46 (2-1, 2-3, ..., 3-15), reference 1.3."""
    ev = lot.eval
    return [ev.first_target_index + ev.target_step * t for t in range(ev.num_tasks)]


def training_targets(lot: LotMap) -> list[int]:
    """Even slots of rows 2 and 3 (2-2, ..., 3-16): data generation starts at index 17."""
    ev = lot.eval
    return [ev.first_target_index + 1 + ev.target_step * t for t in range(ev.num_tasks)]


def initial_poses(lot: LotMap, target_index: int, n: int | None = None
                  ) -> list[tuple[float, float, float]]:
    """Repo A's `EgoPosTown04` poses (x, y, yaw_deg) for a target, reference 2.1.

    y accumulates by repeated addition, as the code does.
    """
    ev = lot.eval
    p = ev.attempts_per_slot if n is None else n
    g = lot.slot_xy_m[target_index][1]
    y_max = g + ev.half_range_m
    y_min = g - ev.half_range_m
    if ev.low_y_g_min_m < g < ev.low_y_g_max_m:
        y_min = ev.low_y_y_min_m
    dy = (y_max - y_min) / (p - 1)
    poses = []
    y = y_min
    for k in range(p):
        yaw = ev.yaw_first_half_deg if k < p / 2 else ev.yaw_second_half_deg
        poses.append((lot.aisle_x_m, y, yaw))
        y += dy
    return poses


def protocol(lot: LotMap, rounds: int = 4, random_seed: int = 0, tasks: int | None = None,
             attempts_per_slot: int | None = None) -> list[Attempt]:
    """All attempts in evaluation order: round, task (slot), pose. Seed = base + task."""
    out: list[Attempt] = []
    targets = eval_targets(lot)[: tasks if tasks is not None else None]
    for r in range(rounds):
        for t, idx in enumerate(targets):
            for k, (x, y, yaw) in enumerate(initial_poses(lot, idx, attempts_per_slot)):
                out.append(Attempt(r, t, idx, lot.slot_ids[idx], k, random_seed + t, x, y, yaw))
    return out
