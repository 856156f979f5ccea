"""DAgger (Ross et al. 2011) beyond the paper: the simulator's expert labels the states the
trained policy visits, the labels join the demonstrations, and the policy is fine-tuned.

Each iteration drives the current policy (closed loop, with its own target tracking) on fresh
training-split attempts (even slots, seeds not used before), while an :class:`ExpertPolicy`
tracks its plan on the same observations and supplies the label of every decision. A sample is
made for every decision with three more decisions after it, whatever the episode's outcome (the
failing states are the point); its target input is the ground-truth point, as in the
demonstrations, or, with ``hint="tracked"``, the point the policy itself fed the model at that
decision (its tracked target, one decision late) wherever that lies within ``hint_max_m`` of the
truth: the tracked target is a state of the policy too, and DAgger over it teaches the
segmentation to pull a drifted hint back onto the true slot (docs/policy.md). Farther off, the
hint may sit on a neighbouring slot, and the ground truth is kept.

With ``success_labels="policy"`` (filtered self-imitation, beyond Ross et al.) an attempt the
rollout parks keeps the tokens that drove it (the policy's own, or the expert's at a mixture
decision) as its labels, and only the attempts it does not park get the expert's: fine-tuning then
pulls the weights toward the expert only where they fail, not on the states where the policy
already parks in its own way. The tokens are stored as decoded (``tokenize(detokenize(t))`` is not
always ``t``).

With ``attempts="blocked"`` an iteration drives only the attempts whose layout blocks the staged
demonstrator's plain staging swing (:attr:`sim.layout_features.AttemptFeatures.staging_blocked`):
the kind the shipped weights park least often (docs/policy.md, "What makes a layout set hard"), so
a collection can add states of that kind without adding more of the others. With
``attempts="reverse-open"`` it drives only the attempts that start past their slot, facing -90 deg
(the protocol's start poses 3-5), where the staging swing is open: where the seventh stage's
collisions are (docs/policy.md, "Where the failures are"). The new shards are written
next to copies of the old ones, and the model is fine-tuned on all of them with the training
recipe (policy.train) from the current weights.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from policy.bev_input import render_inputs
from policy.data import DAGGER_EPISODE_BASE, Rows, lane_windows
from policy.tokenizer import token_sequence, tokenize

__all__ = ["ATTEMPTS", "DaggerConfig", "dagger"]

ATTEMPTS = ("all", "blocked", "reverse-open")  # DaggerConfig.attempts: which attempts a round drives (_chosen)


@dataclass(frozen=True)
class DaggerConfig:
    data: str = "out/policy-data"
    checkpoint: str = "out/policy-train/best.safetensors"
    out: str = "out/policy-dagger"
    rounds: int = 1
    attempts_per_slot: int = 6
    epochs: int = 2
    batch: int = 32
    seed: int = 7
    layout_seed: int = 3000  # layouts never used by gen-data (1000+) or evaluation (0..15)
    max_steps_per_epoch: int | None = None  # tests: a few fine-tuning steps only
    hint_jitter_m: float = 1.5  # as the shipped model's fine-tuning (policy.train.TrainConfig)
    start_repeat: int = 3
    threads: int = 1
    expert: str = "staged"  # policy.data.make_expert: the labeller
    hint: str = "ground_truth"  # or "tracked": the policy's own target hint (module docstring)
    hint_max_m: float = 1.5  # "tracked": farther than this from the truth, the truth is kept
    hint_jitter_p: float = 0.5
    lr: float = 7.5e-5  # the fine-tune's Adam learning rate (the paper's by default)
    dagger_repeat: int = 0  # extra passes per epoch over the DAgger shards (policy.train.TrainConfig)
    beta: float = 0.0  # probability that a rollout decision is the expert's (Ross et al. 2011's mixture)
    collect_only: bool = False  # add the rounds' shards, all driven by `checkpoint`, without fine-tuning
    success_labels: str = "expert"  # or "policy": parked attempts keep their own tokens (module docstring)
    attempts: str = "all"  # or "blocked" / "reverse-open": only attempts of that kind (ATTEMPTS, module docstring)


class _Labelled:
    """Drive with the policy, record the expert's command on the same observation."""

    def __init__(self, policy, expert, hint: str = "ground_truth", hint_max_m: float = 1.5,
                 beta: float = 0.0, seed: int = 0) -> None:
        self.policy, self.expert = policy, expert
        self.hint, self.hint_max_m = hint, hint_max_m
        # Ross et al.'s mixture: each decision of each lane is the expert's with probability beta
        self.beta, self.rng = beta, np.random.default_rng(seed)
        self.rows: list[dict[str, np.ndarray]] = []

    def reset(self, world, lanes: np.ndarray) -> None:
        self.policy.reset(world, lanes)
        self.expert.reset(world, lanes)

    def act(self, obs, lanes: np.ndarray) -> np.ndarray:
        label = self.expert.act(obs, lanes)
        target = np.array(obs.target_point[lanes], dtype=np.float64)
        if self.hint == "tracked":
            fed = self.policy.hint(obs, lanes)
            near = np.hypot(*(fed - target[:, :2]).T) <= self.hint_max_m
            target[:, :2] = np.where(near[:, None], fed, target[:, :2])
        cmd = self.policy.act(obs, lanes)
        expert_tokens = _tokens(label)
        # the decoded tokens where the policy reports them (TransformerPolicy), else its commands'
        own = getattr(self.policy, "last_tokens", None)
        driven = _tokens(cmd) if own is None else np.asarray(own, np.int64).copy()
        if self.beta > 0.0:
            mixed = self.rng.random(len(lanes)) < self.beta
            cmd = np.where(mixed, label, cmd)
            driven = np.where(mixed[:, None], expert_tokens, driven)
        self.rows.append({"lane": np.asarray(lanes).copy(), "x": obs.x[lanes], "y": obs.y[lanes],
                          "yaw": obs.yaw[lanes], "ego_motion": obs.ego_motion[lanes],
                          "target_point": target, "label": label.copy(), "expert_tokens": expert_tokens,
                          "driven": cmd.copy(), "driven_tokens": driven})
        return cmd


def _tokens(cmd: np.ndarray) -> np.ndarray:
    """(B, 3) tokens of a COMMAND_DTYPE array."""
    return tokenize(cmd["throttle"], cmd["brake"], cmd["steer"], cmd["reverse"].astype(np.float64))


def _frames(cmd: np.ndarray) -> np.ndarray:
    """(B, 4) float32 [throttle, brake, steer, reverse] of a COMMAND_DTYPE array."""
    return np.stack([np.asarray(cmd[f], np.float64) for f in ("throttle", "brake", "steer", "reverse")],
                    axis=1).astype(np.float32)


def _samples(rows: list[dict[str, np.ndarray]], own: frozenset[int] = frozenset()) -> dict[str, np.ndarray]:
    """One sample per decision with FUTURE_FRAMES - 1 decisions after it; the labels of the lanes
    in ``own`` are the commands and tokens that drove them, the others' the expert's."""
    by_lane: dict[int, Rows] = {}
    for r in rows:
        for j, lane in enumerate(r["lane"]):
            by_lane.setdefault(int(lane), []).append((j, r))

    def labels(lane: int, seq: Rows) -> dict[str, np.ndarray]:
        cmd_key, tok_key = ("driven", "driven_tokens") if lane in own else ("label", "expert_tokens")
        return {"future": _frames(np.stack([r[cmd_key][j] for j, r in seq])),
                "tokens": np.stack([r[tok_key][j] for j, r in seq])}

    return lane_windows(by_lane, labels)


def _plans(expert, world, i: int) -> bool:
    from sim.planner import PlanningFailed

    try:
        expert._plan(world, i)  # cached: reset() plans the same attempt again for free
    except PlanningFailed:
        return False
    return True


def _chosen(lot, attempts: list, which: str) -> list:
    """The attempts an iteration drives: all of them, those whose staging swing is blocked, or the
    reverse open ones (facing -90 deg, i.e. started past the slot, with the staging swing open)."""
    if which == "all":
        return attempts
    from sim.layout_features import attempt_features

    if which == "reverse-open":  # the heading first: the staging search only for those attempts
        attempts = [a for a in attempts if a.yaw0_deg < 0.0]
    blocked = which == "blocked"
    return [a for a, f in zip(attempts, attempt_features(lot, attempts), strict=True) if f.staging_blocked == blocked]


def _record(path: Path, cfg: DaggerConfig, history: list, checkpoint: str, entry: dict) -> None:
    """Append a round's entry and rewrite the history file after every round, so an interrupted run
    keeps its history (and a continued one numbers on from it)."""
    history.append(entry)
    path.write_text(json.dumps({"config": cfg.__dict__, "history": history, "final": checkpoint}, indent=2) + "\n")


def dagger(cfg: DaggerConfig, *, progress: bool = True) -> dict[str, object]:
    from policy.data import make_expert
    from policy.sim_policy import TransformerPolicy, load_model
    from policy.train import TrainConfig, train
    from sim.batch import BatchWorld
    from sim.judge import Outcome
    from sim.record import training_attempts
    from sim.runner import run_batch
    from sim.world import load_lot

    if cfg.success_labels not in ("expert", "policy"):
        raise ValueError(f"success_labels must be 'expert' or 'policy', not {cfg.success_labels!r}")
    if cfg.attempts not in ATTEMPTS:
        raise ValueError(f"attempts must be one of {', '.join(ATTEMPTS)}, not {cfg.attempts!r}")
    out = Path(cfg.out)
    data_out = out / "data"
    data_out.mkdir(parents=True, exist_ok=True)
    src = Path(cfg.data)
    manifest = json.loads((src / "manifest.json").read_text())
    for sh in manifest["shards"]:
        if (src / sh["file"]).resolve() != (data_out / sh["file"]).resolve():
            shutil.copyfile(src / sh["file"], data_out / sh["file"])
    (data_out / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    # continuing on a folder that already holds DAgger shards: number on from them, new seeds
    first = sum(1 for sh in manifest["shards"] if sh["file"].startswith("train-dagger"))
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    checkpoint = cfg.checkpoint
    previous = out / "dagger.json"
    history: list[dict[str, object]] = []
    if first and previous.is_file():
        history = json.loads(previous.read_text())["history"]
        first += sum(1 for h in history if h.get("new_samples") == 0)  # rounds that wrote no shard
    for it in range(first, first + cfg.rounds):
        model = load_model(checkpoint)
        attempts = _chosen(lot, training_attempts(lot, 1, cfg.attempts_per_slot, cfg.layout_seed + 100 * it),
                           cfg.attempts)
        expert = make_expert(cfg.expert)
        if attempts:
            world = BatchWorld.build(lot, attempts)
            plannable = [i for i in range(world.n) if _plans(expert, world, i)]
            if len(plannable) < world.n:  # a start pose the expert cannot park from labels nothing
                attempts = [attempts[i] for i in plannable]
                world = BatchWorld.build(lot, attempts) if attempts else world
        if not attempts:  # e.g. attempts="blocked" on layouts where every staging swing is open
            _record(previous, cfg, history, checkpoint,
                    {"iteration": it, "attempts": 0, "rollout_tsr_training_split": None, "new_samples": 0,
                     "own_label_samples": 0, "val": None, "checkpoint": checkpoint})
            continue
        drv = _Labelled(TransformerPolicy(model, seed=cfg.seed + it), expert, cfg.hint, cfg.hint_max_m,
                        beta=cfg.beta, seed=cfg.seed + it)
        res = run_batch(world, drv)
        parked = res.judge.outcome == Outcome.TARGET_SUCCESS
        tsr = float(np.mean(parked))
        own = frozenset(np.flatnonzero(parked).tolist()) if cfg.success_labels == "policy" else frozenset()
        s = _samples(drv.rows, own)
        raster, label = render_inputs(world, s["x"], s["y"], np.deg2rad(s["yaw"]), s["lane"],
                                      size_px=model.cfg.bev_size_px, res_m=model.cfg.bev_res_m)
        fut = s["future"]
        path = data_out / f"train-dagger{it:02d}.npz"
        np.savez_compressed(path, raster=np.packbits(raster, axis=-1), label=label, ego_motion=s["ego_motion"],
                            target_point=s["target_point"],
                            gt_control=token_sequence(s["tokens"]),
                            future=fut, episode=s["lane"] + DAGGER_EPISODE_BASE + 1000 * it)
        manifest["shards"].append({"split": "train", "file": path.name, "samples": int(fut.shape[0]),
                                   "sha256": hashlib.sha256(path.read_bytes()).hexdigest()})
        manifest["samples"]["train"] = int(manifest["samples"]["train"]) + int(fut.shape[0])
        (data_out / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        val = None  # collect-only: no fine-tune, the next round drives the same weights on new layouts
        if not cfg.collect_only:
            run_dir = out / f"iter{it:02d}"
            val = train(TrainConfig(data=str(data_out), out=str(run_dir), epochs=cfg.epochs, batch=cfg.batch,
                                    val_batches=60, init=checkpoint, seed=cfg.seed + it,
                                    max_steps_per_epoch=cfg.max_steps_per_epoch, hint_jitter_m=cfg.hint_jitter_m,
                                    start_repeat=cfg.start_repeat, threads=cfg.threads,
                                    hint_jitter_p=cfg.hint_jitter_p, lr=cfg.lr,
                                    dagger_repeat=cfg.dagger_repeat),
                        progress=progress)["val"]
            checkpoint = str(run_dir / "best.safetensors")
        _record(previous, cfg, history, checkpoint,
                {"iteration": it, "attempts": len(attempts), "rollout_tsr_training_split": tsr,
                 "new_samples": int(fut.shape[0]), "own_label_samples": int(np.isin(s["lane"], list(own)).sum()),
                 "val": val, "checkpoint": checkpoint})
    result = {"config": cfg.__dict__, "history": history, "final": checkpoint}
    (out / "dagger.json").write_text(json.dumps(result, indent=2) + "\n")
    return result
