"""Training (reference 7.1, 7.5): control CE + weighted segmentation CE, Adam, cosine schedule.

* loss = CE over the 14 decoder positions vs ``gt[:, 1:]`` (PAD ignored) + CE of the segmentation
  with class weights [1, 2, 2]; no depth loss (no cameras);
* Adam (0.9, 0.999), learning rate 7.5e-5, weight decay 1e-4, batch 16, cosine annealing with
  T_max = epochs stepped per epoch (beyond the reference, ``lr_schedule="step"``: cosine to 0 over
  the run's optimiser steps, so a one-epoch fine-tune anneals too); seeds fixed (torch 42 like
  Lightning's seed_everything(42), the target-channel noise from its own generator);
* validation as the reference: SmoothL1 on the detokenised signed acceleration (brake negative)
  and steer, CE on reverse with the probabilities summed over tokens < 101 vs >= 101, plus the
  segmentation CE; the sum is ``val_loss``, the checkpoint monitor;
* ``last.pt`` (model, optimiser, schedule, RNG states, epoch) after every epoch for ``--resume``;
  ``best.safetensors`` (+ ``best.json``: config, epoch, losses) whenever val_loss improves;
  ``log.jsonl`` and ``loss_curves.png``;
* beyond the reference, ``snapshots/step{N:06d}.safetensors`` every ``snapshot_every`` steps:
  closed-loop success does not follow the validation loss (docs/policy.md), so candidates along
  one run are judged closed loop (``pss-policy select``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from policy.augment import mirror_batch
from policy.config import CONFIGS, LR_SCHEDULES
from policy.data import DAGGER_EPISODE_BASE, Dataset, load_split
from policy.model import ParkingModel
from policy.tokenizer import PAD

__all__ = ["LR_SCHEDULES", "TrainConfig", "batch_tensors", "cosine_factor", "losses", "train"]


@dataclass(frozen=True)
class TrainConfig:
    data: str = "out/policy-data"
    out: str = "out/policy-train"
    model: str = "bev_small"
    epochs: int = 8
    batch: int = 16
    lr: float = 7.5e-5
    weight_decay: float = 1e-4
    seed: int = 42
    threads: int = 2
    max_steps_per_epoch: int | None = None  # tests: a few steps only
    val_batches: int | None = None
    init: str | None = None  # start from these weights (DAgger fine-tuning) instead of the init
    # Beyond the reference: with probability hint_jitter_p a training sample's target hint is moved
    # by U(-hint_jitter_m, hint_jitter_m) per axis (on top of the integer noise), so the target
    # segmentation learns to snap to the marked slot instead of copying the hint; in closed loop
    # the tracked hint is re-encoded one row ahead every decision and would otherwise run away.
    hint_jitter_m: float = 0.0
    hint_jitter_p: float = 0.5
    # the standing start is 1-2 % of the samples but decides the side of the whole manoeuvre:
    # each episode's first start_samples samples are seen start_repeat extra times per epoch
    start_repeat: int = 0
    start_samples: int = 5
    # DAgger shards (episode ids >= DAGGER_EPISODE_BASE, policy.dagger) are seen dagger_repeat extra
    # times per epoch: the policy's own states outweigh the demonstrations they were collected beside
    dagger_repeat: int = 0
    # train only the parameters under these module prefixes (e.g. ("segmentation_head",): a
    # tracking-only fine-tune that leaves every control output unchanged for a given input); the
    # rest are frozen and kept in eval mode (no BatchNorm statistic moves). None: all parameters.
    train_only: tuple[str, ...] | None = None
    # learning without forgetting (Li & Hoiem 2016): the control loss is the KL divergence from a
    # frozen teacher's control distribution (these weights, on the same teacher-forced batch and
    # the same hints) instead of the CE against the expert's tokens, so the control stays the
    # teacher's while the segmentation CE moves the shared encoder. None: the expert's tokens.
    distill_from: str | None = None
    # also write the weights every snapshot_every optimiser steps to OUT/snapshots/stepNNNNNN.safetensors
    # (closed-loop selection along one run; the validation loss does not rank candidates). None: off.
    snapshot_every: int | None = None
    # linear learning-rate warm-up over the first warmup_steps optimiser steps of the run (times the
    # cosine schedule's rate). A fine-tune starts Adam from zero moments, so its first updates move
    # every weight by about lr whatever its gradient; the warm-up makes them small (measured: it did not
    # keep the shipped weights' closed-loop TSR, docs/policy.md "How fast a fine-tune ..."). 0: off.
    warmup_steps: int = 0
    # "epoch": the reference's cosine annealing, T_max = epochs, stepped once per epoch (a one-epoch
    # run is at constant rate). "step": cosine from lr to 0 over the run's optimiser steps
    # (epochs x steps per epoch), set before every update and times the warm-up factor, so a
    # one-epoch fine-tune anneals too; --resume continues it from the saved step.
    lr_schedule: str = "epoch"
    # each training sample is mirrored across the ego car's axis with this probability
    # (policy.augment.mirror_batch: raster, label, target and lateral acceleration reflected, steer
    # tokens s -> 200 - s); not in the reference recipe. 0: off (and no random draw).
    mirror_p: float = 0.0


def cosine_factor(step: int, total_steps: int) -> float:
    """Learning-rate factor of the optimiser update number ``step`` (1-based) of ``total_steps``
    under per-step cosine annealing to 0: 1 at the first update, (1 + cos(pi (step - 1) / total)) / 2
    after (PyTorch's CosineAnnealingLR with T_max = total_steps, eta_min = 0, stepped per update)."""
    if total_steps <= 0:
        return 1.0
    return 0.5 * (1.0 + math.cos(math.pi * min(step - 1, total_steps) / total_steps))


def warmup_factor(step: int, warmup_steps: int) -> float:
    """Learning-rate factor of the optimiser update number ``step`` (1-based): step / warmup_steps
    during the warm-up, then 1."""
    return 1.0 if warmup_steps <= 0 else min(1.0, step / warmup_steps)


def _save_weights(model: ParkingModel, path: Path, mcfg_json: str, **meta: str) -> None:
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(path),
              metadata={"config": mcfg_json, **meta})


def batch_tensors(ds: Dataset, idx: np.ndarray, noise_rng: np.random.Generator | None) -> dict[str, torch.Tensor]:
    """A batch of samples as model inputs; the target-channel noise drawn from ``noise_rng``."""
    from policy.target import draw_target_noise

    out = {
        "raster": torch.from_numpy(ds.raster[idx]).to(torch.float32),
        "target_point": torch.from_numpy(ds.target_point[idx]),
        "ego_motion": torch.from_numpy(ds.ego_motion[idx])[:, None, :],
        "gt_control": torch.from_numpy(ds.gt_control[idx]),
        "label": torch.from_numpy(ds.label[idx]).long(),
        "future": torch.from_numpy(ds.future[idx]),
    }
    if noise_rng is not None:
        out["target_noise"] = torch.from_numpy(draw_target_noise(noise_rng, len(idx)))
    return out


def losses(model: ParkingModel, batch: dict[str, torch.Tensor], *, validation: bool = False,
           teacher_control: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """Training losses; with ``teacher_control`` (B, 14, 204) logits the control term is the
    KL divergence from the teacher's distribution over the non-PAD positions."""
    out = model(batch)
    cfg = model.cfg
    logits = out["control"]  # (B, 14, 204)
    gt = batch["gt_control"][:, 1:]
    if teacher_control is None:
        control = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), gt.reshape(-1), ignore_index=PAD)
    else:
        keep = (gt != PAD).reshape(-1)
        log_p = logits.log_softmax(-1).reshape(-1, logits.shape[-1])[keep]
        log_q = teacher_control.log_softmax(-1).reshape(-1, logits.shape[-1])[keep]
        control = F.kl_div(log_p, log_q, log_target=True, reduction="batchmean")
    weights = torch.tensor(cfg.seg_weights, dtype=torch.float32)
    # per-pixel mean with unnormalised class weights, as the reference (not the weighted mean)
    seg = F.cross_entropy(out["segmentation"], batch["label"], weight=weights, ignore_index=255,
                          reduction="none").mean()
    res = {"control": control, "seg": seg, "loss": control + seg}
    if validation:
        tok = logits.argmax(-1)[:, :12].reshape(-1, 4, 3).double()
        acc = torch.where(tok[..., 0] > 100, tok[..., 0] / 100 - 1, -(1 - tok[..., 0] / 100))
        steer = tok[..., 1] / 100 - 1
        fut = batch["future"].double()
        acc_gt = fut[..., 0] - fut[..., 1]
        reg = F.smooth_l1_loss(acc, acc_gt) + F.smooth_l1_loss(steer, fut[..., 2])
        prob = logits[:, 2:12:3].softmax(-1)  # reverse positions of the 4 frames
        p_rev = prob[..., 101:].sum(-1).clamp(1e-6, 1 - 1e-6)
        rev = F.binary_cross_entropy(p_rev.double(), fut[..., 3])
        res["val_loss"] = (reg + rev + seg.double()).float()
        res["token_acc"] = (logits.argmax(-1)[:, :12] == gt[:, :12]).float().mean()
    return res


def _epoch_indices(ds: Dataset, cfg: TrainConfig) -> np.ndarray:
    idx = np.arange(len(ds))
    parts = [idx]
    if cfg.dagger_repeat > 0:
        parts += [idx[ds.episode >= DAGGER_EPISODE_BASE]] * cfg.dagger_repeat
    if cfg.start_repeat > 0:
        new_ep = np.r_[True, ds.episode[1:] != ds.episode[:-1]]
        start = np.nonzero(new_ep)[0]
        pos = idx - start[np.searchsorted(start, idx, side="right") - 1]  # position within the episode
        parts += [idx[pos < cfg.start_samples]] * cfg.start_repeat
    return np.concatenate(parts)


def _trainable(model: ParkingModel, prefixes: tuple[str, ...] | None) -> list[torch.nn.Parameter]:
    """The parameters to optimise; the others get ``requires_grad=False``."""
    if prefixes is None:
        return list(model.parameters())
    names = [n for n, _ in model.named_parameters()]
    unknown = [p for p in prefixes if not any(n == p or n.startswith(p + ".") for n in names)]
    if unknown:
        raise ValueError(f"train_only: no parameters under {unknown}")
    keep = []
    for n, p in model.named_parameters():
        p.requires_grad_(any(n == q or n.startswith(q + ".") for q in prefixes))
        if p.requires_grad:
            keep.append(p)
    return keep


def _set_train_mode(model: ParkingModel, prefixes: tuple[str, ...] | None) -> None:
    """``model.train()``, except that frozen modules stay in eval mode (BatchNorm, dropout)."""
    model.train()
    if prefixes is None:
        return
    for name, mod in model.named_modules():
        if name and not any(name == q or name.startswith(q + ".") or q.startswith(name + ".") for q in prefixes):
            mod.eval()


def _rng_state() -> dict[str, object]:
    return {"torch": torch.get_rng_state()}


def _save_png(log: list[dict[str, float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = [r for r in log if r["kind"] == "train"]
    va = [r for r in log if r["kind"] == "val"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    if tr:
        ax[0].plot([r["step"] for r in tr], [r["control"] for r in tr], label="train control CE", lw=0.8)
        ax[0].plot([r["step"] for r in tr], [r["seg"] for r in tr], label="train seg CE", lw=0.8)
    if va:
        ax[0].plot([r["step"] for r in va], [r["control"] for r in va], "o-", label="val control CE")
        ax[1].plot([r["epoch"] for r in va], [r["val_loss"] for r in va], "o-", label="val_loss (reference)")
        ax[1].plot([r["epoch"] for r in va], [r["token_acc"] for r in va], "s-", label="val token accuracy")
    ax[0].set_xlabel("step")
    ax[0].set_yscale("log")
    ax[1].set_xlabel("epoch")
    for a in ax:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle("bev_small training")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def evaluate_val(model: ParkingModel, val: Dataset, cfg: TrainConfig) -> dict[str, float]:
    """Mean validation losses (fixed noise seed); leaves the model in its training mode."""
    model.eval()
    rng = np.random.default_rng(cfg.seed + 1)
    sums: dict[str, float] = {}
    n = 0
    order = np.arange(len(val))
    bs = 64
    nb = math.ceil(len(val) / bs) if cfg.val_batches is None else min(cfg.val_batches, math.ceil(len(val) / bs))
    with torch.no_grad():
        for b in range(nb):
            idx = order[b * bs:(b + 1) * bs]
            res = losses(model, batch_tensors(val, idx, rng), validation=True)
            for k, v in res.items():
                sums[k] = sums.get(k, 0.0) + float(v) * len(idx)
            n += len(idx)
    _set_train_mode(model, cfg.train_only)
    return {k: v / max(n, 1) for k, v in sums.items()}


def train(cfg: TrainConfig, *, resume: bool = False, progress: bool = True) -> dict[str, object]:
    """Train, checkpoint, log; returns the summary written to ``best.json``."""
    torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    train_ds = load_split(Path(cfg.data), "train")
    val_ds = load_split(Path(cfg.data), "val")
    torch.manual_seed(cfg.seed)
    mcfg = CONFIGS[cfg.model]
    model = ParkingModel(mcfg)
    model.init_weights()
    if cfg.init is not None:
        from safetensors.torch import load_file

        model.load_state_dict(load_file(cfg.init), strict=True)
    teacher: ParkingModel | None = None
    if cfg.distill_from is not None:
        from safetensors.torch import load_file as _load

        teacher = ParkingModel(mcfg)
        teacher.load_state_dict(_load(cfg.distill_from), strict=True)
        teacher.eval()
        for p in teacher.parameters():
            p.requires_grad_(False)
    if cfg.lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {cfg.lr_schedule!r}")
    params = _trainable(model, cfg.train_only)
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs)
    start_epoch, step, best = 0, 0, math.inf
    log: list[dict[str, float]] = []
    if resume and (out / "last.pt").exists():
        ck = torch.load(out / "last.pt", weights_only=False)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        torch.set_rng_state(ck["rng"]["torch"])
        start_epoch, step, best, log = ck["epoch"] + 1, ck["step"], ck["best"], ck["log"]
    _set_train_mode(model, cfg.train_only)
    per_epoch = len(_epoch_indices(train_ds, cfg)) // cfg.batch
    if cfg.max_steps_per_epoch is not None:
        per_epoch = min(per_epoch, cfg.max_steps_per_epoch)
    total_steps = per_epoch * cfg.epochs  # the per-step schedule's horizon
    per_step = cfg.lr_schedule == "step"
    t_start = time.perf_counter()
    for epoch in range(start_epoch, cfg.epochs):
        rng = np.random.default_rng(cfg.seed * 1000 + epoch)  # shuffling and target noise
        order = rng.permutation(_epoch_indices(train_ds, cfg))
        nb = len(order) // cfg.batch  # drop_last
        if cfg.max_steps_per_epoch is not None:
            nb = min(nb, cfg.max_steps_per_epoch)
        bar = tqdm(range(nb), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", disable=not progress)
        epoch_lrs = [float(g["lr"]) for g in opt.param_groups] if cfg.warmup_steps > 0 or per_step else []
        run: dict[str, float] = {}
        for b in bar:
            idx = order[b * cfg.batch:(b + 1) * cfg.batch]
            batch = batch_tensors(train_ds, idx, rng)
            if cfg.hint_jitter_m > 0:
                move = torch.from_numpy(rng.random(len(idx)) < cfg.hint_jitter_p)
                off = torch.from_numpy(rng.uniform(-cfg.hint_jitter_m, cfg.hint_jitter_m, (len(idx), 2))).float()
                batch["target_point"] = batch["target_point"].clone()
                batch["target_point"][:, :2] += off * move[:, None]
            if cfg.mirror_p > 0:
                batch = mirror_batch(batch, torch.from_numpy(rng.random(len(idx)) < cfg.mirror_p))
            t_logits = None
            if teacher is not None:
                with torch.no_grad():
                    t_logits = teacher(batch)["control"]
            res = losses(model, batch, teacher_control=t_logits)
            opt.zero_grad(set_to_none=True)
            res["loss"].backward()
            if epoch_lrs:
                f = warmup_factor(step + 1, cfg.warmup_steps)
                if per_step:
                    f *= cosine_factor(step + 1, total_steps)
                for g, lr in zip(opt.param_groups, epoch_lrs, strict=True):
                    g["lr"] = lr * f
            opt.step()
            step += 1
            if cfg.snapshot_every is not None and step % cfg.snapshot_every == 0:
                (out / "snapshots").mkdir(exist_ok=True)
                _save_weights(model, out / "snapshots" / f"step{step:06d}.safetensors",
                              json.dumps(mcfg.to_dict()), epoch=str(epoch + 1), step=str(step))
            for k in ("control", "seg"):
                v = float(res[k].detach()) if isinstance(res[k], torch.Tensor) else float(res[k])
                run[k] = 0.98 * run.get(k, v) + 0.02 * v
            if step % 10 == 0:  # log_every_n_steps 10
                log.append({"kind": "train", "step": step, "epoch": epoch, **run,
                            "lr": float(opt.param_groups[0]["lr"])})
                bar.set_postfix(control=f"{run['control']:.3f}", seg=f"{run['seg']:.3f}")
        if epoch_lrs:  # the schedule steps from the epoch's own rate, not the warmed-up one
            for g, lr in zip(opt.param_groups, epoch_lrs, strict=True):
                g["lr"] = lr
        if not per_step:
            sched.step()
        val = evaluate_val(model, val_ds, cfg)
        log.append({"kind": "val", "step": step, "epoch": epoch + 1, **val,
                    "wall_s": time.perf_counter() - t_start})
        if progress:
            tqdm.write(f"epoch {epoch + 1}: val_loss {val['val_loss']:.4f} control {val['control']:.4f} "
                       f"seg {val['seg']:.4f} token acc {val['token_acc']:.3f}")
        summary = {"config": mcfg.to_dict(), "train": asdict(cfg), "epoch": epoch + 1, "step": step,
                   "val": val, "train_samples": len(train_ds), "val_samples": len(val_ds)}
        if val["val_loss"] < best:
            best = val["val_loss"]
            _save_weights(model, out / "best.safetensors", json.dumps(mcfg.to_dict()), epoch=str(epoch + 1))
            (out / "best.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "rng": _rng_state(), "epoch": epoch, "step": step, "best": best, "log": log}, out / "last.pt")
        with open(out / "log.jsonl", "w", encoding="utf-8") as fh:
            for r in log:
                fh.write(json.dumps(r) + "\n")
        _save_png(log, out / "loss_curves.png")
    return json.loads((out / "best.json").read_text())
