"""Evaluation driver: the reference protocol through the batch runner, into metric records."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from sim.batch import BatchWorld
from sim.metrics import AttemptRecord
from sim.protocol import Attempt, eval_targets, protocol
from sim.runner import BatchPolicy, BatchResult, SimConfig, run_batch
from sim.shield import ShieldAdapter
from sim.world import LotMap, load_lot

__all__ = ["EvalConfig", "EvalRun", "evaluate", "records_from"]


@dataclass(frozen=True)
class EvalConfig:
    rounds: int = 4
    random_seed: int = 0
    tasks: int | None = None  # first n tasks only (tests); None = all 16
    attempts_per_slot: int | None = None  # None = the lot's 6
    poses: tuple[int, ...] | None = None  # keep only these pose indices (tests)
    shield: Any = None  # spec path, "default", a loaded pss_spec.Spec, or None for no shield
    reset_shield_per_attempt: bool = False
    lamp_posts: bool = True
    curbs: bool = True
    progress: bool = True
    sim: SimConfig = field(default_factory=SimConfig)


@dataclass
class EvalRun:
    lot: LotMap
    attempts: list[Attempt]
    records: list[AttemptRecord]
    results: list[BatchResult]
    slots: list[str]
    mode: str  # "batch" or "sequential"
    shield_backend: str


def records_from(res: BatchResult) -> list[AttemptRecord]:
    js, fin = res.judge, res.final
    out = []
    for i, a in enumerate(res.world.attempts):
        out.append(AttemptRecord(
            a.slot_id, a.pose, a.round, a.seed, a.x0_m, a.y0_m, a.yaw0_deg,
            int(js.outcome[i]), float(fin["x"][i]), float(fin["y"][i]),
            float(np.rad2deg(fin["yaw"][i])), float(js.time_s[i]), int(res.overrides[i]),
            float(js.pos_err_m[i]), float(js.orient_err_deg[i]), float(res.infer_time_s[i]),
            int(res.infer_count[i])))
    return out


def evaluate(make_policy: Callable[[], BatchPolicy], cfg: EvalConfig,
             lot: LotMap | None = None, *, record_traj: bool = False,
             record_decisions: bool = False) -> EvalRun:
    """Run the protocol. Without a shield, or with per-attempt shield resets, every attempt
    is one lane of a single batch. With the reference's carried shield state, attempts run
    one after another (each a one-lane batch) through one shield instance."""
    lot = (lot or load_lot()).with_obstacles(lamp_posts=cfg.lamp_posts, curbs=cfg.curbs)
    attempts = protocol(lot, cfg.rounds, cfg.random_seed, cfg.tasks, cfg.attempts_per_slot)
    if cfg.poses is not None:
        attempts = [a for a in attempts if a.pose in cfg.poses]
    slots = [lot.slot_ids[i] for i in eval_targets(lot)[: cfg.tasks]]
    policy = make_policy()
    results: list[BatchResult] = []
    kw = {"record_traj": record_traj, "record_decisions": record_decisions}
    if cfg.shield is None or cfg.reset_shield_per_attempt:
        shield = ShieldAdapter(cfg.shield, len(attempts)) if cfg.shield is not None else None
        world = BatchWorld.build(lot, attempts)
        bar = tqdm(total=len(attempts), desc="attempts", unit="att",
                   disable=not cfg.progress, leave=False)

        def tick(_s: int, done: int) -> None:
            bar.update(done - bar.n)

        results.append(run_batch(world, policy, shield, cfg.sim, on_tick=tick, **kw))
        bar.close()
        mode = "batch"
    else:
        shield = ShieldAdapter(cfg.shield, 1)
        for a in tqdm(attempts, desc="attempts", unit="att", disable=not cfg.progress,
                      leave=False):
            results.append(run_batch(BatchWorld.build(lot, [a]), policy, shield, cfg.sim, **kw))
        mode = "sequential"
    records = [r for res in results for r in records_from(res)]
    return EvalRun(lot, attempts, records, results, slots, mode,
                   shield.backend if shield is not None else "none")
