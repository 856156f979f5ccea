"""Expert demonstrations on the training split (even slots of rows 2 and 3, reference 1.3),
start y drawn uniformly from the evaluation range (reference 2.1), 10 Hz samples, as npz."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.batch import BatchWorld
from sim.expert import ExpertPolicy
from sim.judge import Outcome
from sim.protocol import Attempt, training_targets
from sim.runner import run_batch
from sim.world import LotMap, load_lot

__all__ = ["record_demonstrations", "training_attempts"]


def _y_range(lot: LotMap, g: float) -> tuple[float, float]:
    ev = lot.eval
    y_min = g - ev.half_range_m
    if ev.low_y_g_min_m < g < ev.low_y_g_max_m or -233.0 < g < -232.0:  # slots x-1 and x-2
        y_min = ev.low_y_y_min_m
    return y_min, g + ev.half_range_m


def training_attempts(lot: LotMap, rounds: int, samples: int, seed: int) -> list[Attempt]:
    """Seed = base + 16 * round + task, as data generation counts tasks on."""
    rng = np.random.default_rng(seed)
    out = []
    for r in range(rounds):
        for t, idx in enumerate(training_targets(lot)):
            g = lot.slot_xy_m[idx][1]
            lo, hi = _y_range(lot, g)
            for k in range(samples):
                y = float(rng.uniform(lo, hi))
                yaw = 90.0 if y < g else -90.0
                out.append(Attempt(r, t, idx, lot.slot_ids[idx], k, seed + 16 * r + t,
                                   lot.aisle_x_m, y, yaw))
    return out


def record_demonstrations(out: Path, *, rounds: int = 1, samples: int = 6, seed: int = 0,
                          with_bev: bool = False, progress: bool = True) -> Path:
    """Run the expert on the training attempts; keep target successes; write one npz."""
    lot = load_lot()
    attempts = training_attempts(lot, rounds, samples, seed)
    world = BatchWorld.build(lot, attempts)
    res = run_batch(world, ExpertPolicy(), record_decisions=True)
    assert res.decisions is not None
    ok = res.judge.outcome == Outcome.TARGET_SUCCESS
    cols: dict[str, list[np.ndarray]] = {k: [] for k in (
        "episode", "step", "x", "y", "yaw", "v", "target_point", "ego_motion", "throttle",
        "brake", "steer", "reverse")}
    bev: list[np.ndarray] = []
    for d in res.decisions:
        keep = ok[d["lane"]]
        lanes = d["lane"][keep]
        cols["episode"].append(lanes)
        for k in ("step", "x", "y", "yaw", "v", "target_point", "ego_motion"):
            cols[k].append(np.asarray(d[k])[keep])
        for k in ("throttle", "brake", "steer", "reverse"):
            cols[k].append(d["command"][k][keep])
        if with_bev and lanes.size:
            ras = world.bev(np.asarray(d["x"])[keep], np.asarray(d["y"])[keep],
                            np.deg2rad(np.asarray(d["yaw"])[keep]), lanes)
            bev.append(np.packbits(np.stack([ras == 1, ras == 2], axis=1), axis=-1))
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    arrays["throttle"] = arrays["throttle"].astype(np.float32)
    arrays["brake"] = arrays["brake"].astype(np.float32)
    arrays["steer"] = arrays["steer"].astype(np.float32)
    for k in ("x", "y", "yaw", "v", "target_point", "ego_motion"):
        arrays[k] = arrays[k].astype(np.float32)
    if with_bev:
        arrays["bev_packed"] = np.concatenate(bev)  # (S, 2 classes, 200, 25) bits
    arrays["episode_slot"] = np.array([a.slot_id for a in attempts])
    arrays["episode_seed"] = np.array([a.seed for a in attempts])
    arrays["episode_start"] = np.array([[a.x0_m, a.y0_m, a.yaw0_deg] for a in attempts])
    arrays["episode_success"] = ok
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    if progress:
        print(f"{int(ok.sum())}/{len(attempts)} demonstrations kept, "
              f"{arrays['step'].size} samples at 10 Hz")
    return out
