"""Expert demonstrations for the policy (reference 1.3, 2.1, 8.1, 8.4), as compressed shards.

Split: the *even* slots of rows 2 and 3 (2-2 .. 3-16, the reference's data-generation tasks) for
training and validation — validation is its own rounds with its own seeds — so the odd
evaluation slots are never seen. Start y is drawn uniformly from the evaluation range of the
slot (reference 2.1), yaw toward the target. The simulator's expert (sim.expert) drives, on the
human expert's command grid (reference 5.2).

Save rule (8.1): an episode is kept when the judge scores a target success *and* the car stood
within 0.5 m of the nearest free slot centre with a rotation error below ``save_rot_deg`` (the
reference: 0.5 deg; see DataConfig) for more than 60 consecutive 30 Hz frames at its end.
Samples (8.4): one per 10 Hz decision whose next three
decisions exist (the "t < total - 4" rule); the reference's first 10 frames are the second the car
stands after spawning, which here is the 1 s hold before the first decision, so no decision is
skipped. A sample holds the obstacle raster and segmentation label at the decision's pose
(policy.bev_input), ego motion [speed km/h, accel x, accel y], the ground-truth target point in
the ego frame [x m, y m, yaw_diff deg], the 15 control tokens of the decisions t..t+3 (the
commands acting from frames t+1..t+4) and those commands raw (validation).

Layout: ``DIR/manifest.json`` + ``DIR/{train,val}-NNN.npz`` (np.savez_compressed; rasters
bit-packed along the last axis).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from policy.bev_input import render_inputs
from policy.config import CONFIGS, ModelConfig
from policy.tokenizer import FUTURE_FRAMES, target_sequence

__all__ = ["DAGGER_EPISODE_BASE", "DataConfig", "Dataset", "generate", "load_split", "make_expert"]

SAVE_RADIUS_M = 0.5
# episode ids of samples on the policy's own states (policy.dagger) start here; demonstrations are below
DAGGER_EPISODE_BASE = 200_000
SAVE_FRAMES = 60  # more than this many consecutive 30 Hz frames
REFERENCE_SAVE_ROT_DEG = 0.5


@dataclass(frozen=True)
class DataConfig:
    train_rounds: int = 4
    val_rounds: int = 1
    samples_per_slot: int = 6  # start poses drawn per slot and round
    seed: int = 1000  # base seed of the layouts (eval uses 0..15: never the same layouts)
    model: str = "bev_small"
    shard_episodes: int = 96
    # The reference keeps a run at 0.5 deg; the simulator's expert parks with a median final
    # heading error of 2.6 deg (90th percentile 5.3), so 0.5 deg would keep one run in six.
    # 6 deg keeps the precise ones (docs/policy.md); --save-rot-deg 0.5 gives the reference rule.
    save_rot_deg: float = 6.0
    # "staged": sim.staged_expert (canonical staging pose, re-planned off the path: a function of
    # what the policy perceives); "plan": sim.expert's plan from the start pose (docs/policy.md)
    expert: str = "staged"


@dataclass
class Dataset:
    """In-memory samples of one split."""

    raster: np.ndarray  # (S, 2, H, W) uint8 {0,1}: obstacles, slot markings
    label: np.ndarray  # (S, H, W) uint8 {0,1,2}
    ego_motion: np.ndarray  # (S, 3) float32
    target_point: np.ndarray  # (S, 3) float32
    gt_control: np.ndarray  # (S, 15) int64
    future: np.ndarray  # (S, 4, 4) float32 throttle, brake, steer, reverse
    episode: np.ndarray  # (S,) int64

    def __len__(self) -> int:
        return int(self.raster.shape[0])


def _save_rule(traj: np.ndarray, world, lane: int, rot_deg: float) -> bool:
    """Reference 8.1 on the recorded 30 Hz trajectory of one lane."""
    xy = traj[:, lane, :2]
    yaw = np.rad2deg(traj[:, lane, 2])
    free = world.free_xy[lane][world.free_valid[lane]]
    d = np.min(np.linalg.norm(xy[:, None, :] - free[None], axis=2), axis=1)
    ay = np.abs((yaw + 180.0) % 360.0 - 180.0)
    rot = np.minimum(ay, 180.0 - ay)
    ok = (d < SAVE_RADIUS_M) & (rot < rot_deg)
    # frames after the judge finished repeat the final state; count the run ending at the end
    run = 0
    for v in ok[::-1]:
        if not v:
            break
        run += 1
    return run > SAVE_FRAMES


Rows = list[tuple[int, dict[str, np.ndarray]]]  # one lane's decisions: (index in the record, record)


def lane_windows(by_lane: dict[int, Rows], labels: Callable[[int, Rows], dict[str, np.ndarray]]
                 ) -> dict[str, np.ndarray]:
    """One sample per decision with FUTURE_FRAMES - 1 decisions after it, lanes in order.

    ``by_lane`` maps a lane to its decisions in time order, each a record (arrays over the lanes
    decided at that tick) and the lane's index in it. Every sample carries the lane and, from its
    decision, x, y, yaw (float64), ego_motion and target_point (float32); ``labels(lane, rows)``
    gives per-decision label arrays (first axis = the lane's decisions), of which each sample
    carries the window of FUTURE_FRAMES starting at its decision (`policy.data` the expert's
    commands, `policy.dagger` the commands and tokens of whoever labels the lane). No decisions
    in reach: an empty dict."""
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("lane", "x", "y", "yaw", "ego_motion", "target_point")}
    for lane, rows in sorted(by_lane.items()):
        if len(rows) < FUTURE_FRAMES:
            continue
        per_decision = labels(lane, rows)
        for t in range(len(rows) - FUTURE_FRAMES + 1):
            j, r = rows[t]
            cols["lane"].append(np.int64(lane))
            for k in ("x", "y", "yaw"):
                cols[k].append(np.float64(r[k][j]))
            cols["ego_motion"].append(np.asarray(r["ego_motion"][j], np.float32))
            cols["target_point"].append(np.asarray(r["target_point"][j], np.float32))
            for name, arr in per_decision.items():
                cols.setdefault(name, []).append(arr[t:t + FUTURE_FRAMES])
    return {k: np.stack(v) for k, v in cols.items() if v}


def _episodes_to_samples(res, world, keep: np.ndarray, mcfg: ModelConfig) -> dict[str, np.ndarray]:
    by_lane: dict[int, Rows] = {}
    for d in res.decisions:
        for j, lane in enumerate(d["lane"]):
            if keep[lane]:
                by_lane.setdefault(int(lane), []).append((j, d))

    def commands(lane: int, rows: Rows) -> dict[str, np.ndarray]:
        return {"future": np.array([[d["command"][f][j] for f in ("throttle", "brake", "steer", "reverse")]
                                    for j, d in rows], dtype=np.float32)}

    out = lane_windows(by_lane, commands)
    if out:
        out["episode"] = out["lane"].copy()
        raster, label = render_inputs(world, out["x"], out["y"], np.deg2rad(out["yaw"]), out["lane"],
                                      size_px=mcfg.bev_size_px, res_m=mcfg.bev_res_m)
        fut = out["future"]
        out["gt_control"] = target_sequence(fut[..., 0], fut[..., 1], fut[..., 2], fut[..., 3] > 0.5)
        out["raster"] = np.packbits(raster, axis=-1)
        out["label"] = label
    return out


def make_expert(name: str):
    """The demonstrating/labelling expert by name (``EXPERTS``): "staged" (default), "perceivable"
    (the staged expert whose commands at a cusp and against the run's direction depend only on what
    the policy perceives: ``ExpertConfig.go_at_cusp`` and ``wrong_way_throttle``), "perceivable-pre"
    (that one, staging where the opposite row blocks the plain swing with a first arc toward the row
    at a lower speed instead of falling back to the start-pose plan: ``fallback_pre_arc_deg``) or
    "plan"."""
    from sim.expert import ExpertConfig, ExpertPolicy
    from sim.staged_expert import StagedExpert, StagedExpertConfig

    if name == "staged":
        return StagedExpert()
    if name == "perceivable":
        return StagedExpert(StagedExpertConfig(expert=ExpertConfig(go_at_cusp=True, wrong_way_throttle=True)))
    if name == "perceivable-pre":
        return StagedExpert(StagedExpertConfig(expert=ExpertConfig(go_at_cusp=True, wrong_way_throttle=True),
                                               fallback_pre_arc_deg=PRE_ARC_FALLBACK_DEG))
    if name == "plan":
        return ExpertPolicy()
    raise ValueError(f"expert must be one of {', '.join(EXPERTS)}, not {name!r}")


EXPERTS = ("staged", "perceivable", "perceivable-pre", "plan")
PRE_ARC_FALLBACK_DEG = (10.0, 20.0, 30.0)  # "perceivable-pre": the first arc toward the row [deg]


def generate(out_dir: Path, cfg: DataConfig | None = None, *, progress: bool = True) -> dict[str, object]:
    """Run the expert on the training split, write the shards and the manifest; returns it."""
    from sim.batch import BatchWorld
    from sim.judge import Outcome
    from sim.record import training_attempts
    from sim.runner import run_batch
    from sim.world import load_lot

    cfg = cfg or DataConfig()
    mcfg = CONFIGS[cfg.model]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    manifest: dict[str, object] = {"format": 1, "config": cfg.__dict__, "model": mcfg.to_dict(), "shards": []}
    shards: list[dict[str, object]] = []
    counts = {"episodes": 0, "kept": 0, "rejected_judge": 0, "rejected_save_rule": 0}
    splits = {"train": (0, cfg.train_rounds), "val": (cfg.train_rounds, cfg.train_rounds + cfg.val_rounds)}
    for split, (r0, r1) in splits.items():
        attempts = [a for a in training_attempts(lot, r1, cfg.samples_per_slot, cfg.seed) if r0 <= a.round < r1]
        chunks = [attempts[i:i + cfg.shard_episodes] for i in range(0, len(attempts), cfg.shard_episodes)]
        for n, chunk in enumerate(tqdm(chunks, desc=f"gen-data {split}", unit="shard", disable=not progress)):
            world = BatchWorld.build(lot, chunk)
            res = run_batch(world, make_expert(cfg.expert), record_decisions=True, record_traj=True)
            success = res.judge.outcome == Outcome.TARGET_SUCCESS
            saved = np.array([bool(success[i]) and _save_rule(res.traj, world, i, cfg.save_rot_deg)
                              for i in range(world.n)])
            counts["episodes"] += world.n
            counts["kept"] += int(saved.sum())
            counts["rejected_judge"] += int((~success).sum())
            counts["rejected_save_rule"] += int((success & ~saved).sum())
            s = _episodes_to_samples(res, world, saved, mcfg)
            if not s:  # no kept run with FUTURE_FRAMES decisions
                continue
            base = sum(len(c) for c in chunks[:n]) + (0 if split == "train" else 100000)
            path = out_dir / f"{split}-{n:03d}.npz"
            np.savez_compressed(path, raster=s["raster"], label=s["label"], ego_motion=s["ego_motion"],
                                target_point=s["target_point"], gt_control=s["gt_control"],
                                future=s["future"].astype(np.float32), episode=s["episode"] + base)
            shards.append({"split": split, "file": path.name, "samples": int(s["x"].shape[0]),
                           "sha256": hashlib.sha256(path.read_bytes()).hexdigest()})
    manifest["shards"] = shards
    manifest["counts"] = counts
    manifest["samples"] = {sp: sum(int(s["samples"]) for s in shards if s["split"] == sp) for sp in splits}  # type: ignore[misc]
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return manifest


def load_split(data_dir: Path, split: str, *, verify: bool = True) -> Dataset:
    """All shards of one split, concatenated (checksums verified against the manifest).

    The arrays are allocated once, at the manifest's sample count, and filled shard by shard, so
    loading peaks at the dataset's size plus one shard, not twice the dataset (a list of parts and
    their concatenation): a training process on the 57-shard aggregate (612 084 samples) peaks at
    8.2 GB, where the list-and-concatenate loader peaked at 12.7 GB on 545 243 (docs/policy.md)."""
    data_dir = Path(data_dir)
    manifest = json.loads((data_dir / "manifest.json").read_text())
    side = int(manifest["model"]["bev_size_px"])
    shards = [sh for sh in manifest["shards"] if sh["split"] == split]
    if not shards:
        raise ValueError(f"{data_dir}: no {split!r} shards")
    total = sum(int(sh["samples"]) for sh in shards)
    arrays: dict[str, np.ndarray] = {}
    at = 0
    for sh in shards:
        path = data_dir / sh["file"]
        if verify and hashlib.sha256(path.read_bytes()).hexdigest() != sh["sha256"]:
            raise ValueError(f"{path}: checksum differs from the manifest")
        with np.load(path) as z:
            part = {"raster": np.unpackbits(z["raster"], axis=-1, count=side)}
            for k in ("label", "ego_motion", "target_point", "gt_control", "future", "episode"):
                part[k] = z[k]
        n = int(part["raster"].shape[0])
        if any(int(v.shape[0]) != n for v in part.values()):
            raise ValueError(f"{path}: its arrays differ in length ({n} rasters)")
        if n != int(sh["samples"]):
            raise ValueError(f"{path}: {n} samples, the manifest says {sh['samples']}")
        for k, v in part.items():
            if k not in arrays:
                arrays[k] = np.empty((total, *v.shape[1:]), dtype=v.dtype)
            elif v.dtype != arrays[k].dtype or v.shape[1:] != arrays[k].shape[1:]:
                raise ValueError(f"{path}: {k} is {v.dtype} {v.shape[1:]}, earlier shards "
                                 f"{arrays[k].dtype} {arrays[k].shape[1:]}")
            arrays[k][at:at + n] = v
        at += n
    return Dataset(**arrays)
