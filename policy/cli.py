"""``pss-policy``: make the policy's data, train it, ship it, inspect it.

  pss-policy gen-data [--out DIR] [--train-rounds 4] [--val-rounds 1] [--samples 6] [--seed 1000]
                      [--expert staged|perceivable|perceivable-pre|plan]
  pss-policy train    [--data DIR] [--out DIR] [--epochs 8] [--batch 32] [--resume]
  pss-policy dagger   [--data DIR] [--checkpoint FILE] [--out DIR] [--rounds 1]
                      [--expert staged|perceivable|perceivable-pre|plan]
  pss-policy select   [--checkpoints shipped FILE ...] [--seeds 1-5] [--out DIR]
  pss-policy average  --from FILE FILE [FILE ...] --out FILE
  pss-policy ship     --from DIR/best.safetensors [--to policy/weights/bev_small.safetensors]
  pss-policy info     [--model bev_small|e2e_parking] [--checkpoint FILE]

Exit codes: 0 success; 2 usage error (a bad number, a missing file, an output path that cannot
be written, a checkpoint that does not load): one line, no traceback, found before the work
starts; 4 internal error (one line; PSS_DEBUG=1 shows the traceback).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

from policy.config import LR_SCHEDULES
from policy.dagger import ATTEMPTS
from policy.data import EXPERTS
from pss_spec.clitools import (
    OneLineParser,
    UsageError,
    at_least,
    check_input_file,
    check_output_dir,
    check_output_file,
    cli_main,
    exit_codes_epilog,
    positive,
)

__all__ = ["UsageError", "main"]


def _out_dir(path: str) -> Path:
    return check_output_dir(path, "--out")


def _load_checkpoint(path: str, option: str) -> Any:
    """The model of a safetensors checkpoint; a file that does not load strictly is a usage error."""
    from policy.sim_policy import load_model

    check_input_file(path, option)
    try:
        return load_model(path)
    except Exception as exc:  # not safetensors, other keys or shapes, a bad side-car JSON
        raise UsageError(f"{option} {path} does not load as a policy checkpoint: {type(exc).__name__}: {exc}"
                         ) from None


def _cmd_gen_data(args: argparse.Namespace) -> int:
    from policy.data import DataConfig, generate

    at_least("--train-rounds", args.train_rounds, 1)
    at_least("--val-rounds", args.val_rounds, 0)
    at_least("--samples", args.samples, 1)
    at_least("--seed", args.seed, 0)
    positive("--save-rot-deg", args.save_rot_deg)
    cfg = DataConfig(train_rounds=args.train_rounds, val_rounds=args.val_rounds, samples_per_slot=args.samples,
                     seed=args.seed, save_rot_deg=args.save_rot_deg, expert=args.expert)
    m = generate(_out_dir(args.out), cfg, progress=not args.quiet)
    print(f"wrote {args.out}/manifest.json: {m['counts']} samples {m['samples']}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from policy.train import TrainConfig, train

    if not (Path(args.data) / "manifest.json").is_file():
        raise UsageError(f"--data {args.data}: no manifest.json (run `pss-policy gen-data` first)")
    for opt, value in (("--epochs", args.epochs), ("--batch", args.batch), ("--threads", args.threads),
                       ("--val-batches", args.val_batches), ("--max-steps", args.max_steps),
                       ("--snapshot-every", args.snapshot_every)):
        at_least(opt, value, 1)
    for opt, value in (("--seed", args.seed), ("--start-repeat", args.start_repeat),
                       ("--dagger-repeat", args.dagger_repeat), ("--warmup-steps", args.warmup_steps)):
        at_least(opt, value, 0)
    positive("--lr", args.lr)
    at_least("--hint-jitter", args.hint_jitter, 0.0)
    if not 0.0 <= args.hint_jitter_p <= 1.0:
        raise UsageError(f"--hint-jitter-p must be within [0, 1], got {args.hint_jitter_p}")
    if not 0.0 <= args.mirror_p <= 1.0:
        raise UsageError(f"--mirror-p must be within [0, 1], got {args.mirror_p}")
    if args.train_only is not None and args.init is None:
        raise UsageError("--train-only fine-tunes part of a trained model: give --init")
    if args.init is not None:
        check_input_file(args.init, "--init")
    if args.distill_from is not None:
        check_input_file(args.distill_from, "--distill-from")
    cfg = TrainConfig(data=args.data, out=str(_out_dir(args.out)), epochs=args.epochs, batch=args.batch,
                      lr=args.lr, seed=args.seed, threads=args.threads, val_batches=args.val_batches,
                      max_steps_per_epoch=args.max_steps, init=args.init, hint_jitter_m=args.hint_jitter,
                      start_repeat=args.start_repeat, hint_jitter_p=args.hint_jitter_p,
                      dagger_repeat=args.dagger_repeat, snapshot_every=args.snapshot_every,
                      warmup_steps=args.warmup_steps, lr_schedule=args.lr_schedule,
                      train_only=tuple(args.train_only) if args.train_only else None,
                      distill_from=args.distill_from, mirror_p=args.mirror_p)
    try:
        summary = train(cfg, resume=args.resume, progress=not args.quiet)
    except ValueError as exc:
        if "train_only" in str(exc):
            raise UsageError(f"--train-only: {exc}") from exc
        raise
    print(f"best epoch {summary['epoch']}: val_loss {summary['val']['val_loss']:.4f}; "
          f"wrote {args.out}/best.safetensors, last.pt, log.jsonl, loss_curves.png")
    return 0


def _cmd_dagger(args: argparse.Namespace) -> int:
    from policy.dagger import DaggerConfig, dagger

    if not (Path(args.data) / "manifest.json").is_file():
        raise UsageError(f"--data {args.data}: no manifest.json")
    if not Path(args.checkpoint).is_file():
        raise UsageError(f"--checkpoint {args.checkpoint}: no such file")
    for opt, value in (("--epochs", args.epochs), ("--batch", args.batch)):
        at_least(opt, value, 1)
    at_least("--seed", args.seed, 0)
    at_least("--dagger-repeat", args.dagger_repeat, 0)
    at_least("--layout-seed", args.layout_seed, 16)  # 0..15 are the evaluation's layout sets
    if not 0.0 <= args.beta <= 1.0:
        raise UsageError(f"--beta must be within [0, 1], got {args.beta}")
    positive("--lr", args.lr)
    cfg = DaggerConfig(data=args.data, checkpoint=args.checkpoint, out=str(_out_dir(args.out)),
                       rounds=args.rounds, epochs=args.epochs, batch=args.batch, seed=args.seed,
                       attempts_per_slot=args.attempts_per_slot, max_steps_per_epoch=args.max_steps,
                       threads=args.threads, expert=args.expert, hint=args.hint, lr=args.lr,
                       dagger_repeat=args.dagger_repeat, beta=args.beta, collect_only=args.collect_only,
                       success_labels=args.success_labels, layout_seed=args.layout_seed,
                       attempts=args.attempts)
    if min(args.rounds, args.attempts_per_slot, args.threads) < 1 or (args.max_steps is not None
                                                                         and args.max_steps < 1):
        raise UsageError("--rounds, --attempts-per-slot, --threads and --max-steps must be >= 1")
    _load_checkpoint(args.checkpoint, "--checkpoint")  # a file that does not load is a usage error, now
    summary = dagger(cfg, progress=not args.quiet)
    print(json.dumps(summary, indent=2))
    return 0


def _seed_list(text: str) -> tuple[int, ...]:
    """'1-5' or '1,3,6-10' -> layout seeds, in order, without repeats; a usage error otherwise."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise UsageError(f"--seeds {text!r}: use integers and ranges such as 1-5 or 1,3,6-10") from None
        if a < 0 or b < a:
            raise UsageError(f"--seeds {text!r}: {part!r} is not a non-negative increasing range")
        seeds.extend(s for s in range(a, b + 1) if s not in seeds)
    if 0 in seeds:
        raise UsageError("--seeds: 0 is the reported protocol's layout set; never select on it")
    return tuple(seeds)


def _cmd_select(args: argparse.Namespace) -> int:
    from policy.select import SelectConfig, select
    from policy.sim_policy import DEFAULT_CHECKPOINT, ensemble_members

    seeds = _seed_list(args.seeds)
    at_least("--tasks", args.tasks, 1)
    at_least("--attempts-per-slot", args.attempts_per_slot, 2)
    at_least("--threads", args.threads, 1)
    cks = tuple(str(DEFAULT_CHECKPOINT) if c == "shipped" else c for c in args.checkpoints)
    for c in cks:  # "A+B": an ensemble (policy.sim_policy.ensemble_members); every member must load
        for member in ensemble_members(c):
            _load_checkpoint(str(member or DEFAULT_CHECKPOINT), "--checkpoints")
    out = _out_dir(args.out)
    cfg = SelectConfig(checkpoints=cks, seeds=seeds, tasks=args.tasks, attempts_per_slot=args.attempts_per_slot,
                       threads=args.threads)
    summaries = select(cfg, out, progress=not args.quiet)
    print(f"{'checkpoint':<48} {'TSR %':>6} {'95 % CI':>13} {'seed sd':>7} {'min':>5} {'blocked':>7} "
          f"{'open':>5}  vs first (only this / only first, McNemar p)")
    for s in summaries:
        lo, hi = s["TSR_wilson95"]  # type: ignore[misc]
        vs = s.get("vs_baseline")
        cmp = "" if vs is None else f"{vs['only_this']} / {vs['only_baseline']}, p = {vs['mcnemar_p']:.2g}"  # type: ignore[index]
        print(f"{str(s['checkpoint'])[-48:]:<48} {s['TSR']:>6.1f} {f'[{lo:.1f}, {hi:.1f}]':>13} "
              f"{s['TSR_seed_std']:>7.1f} {s['TSR_min_seed']:>5.1f} {s['TSR_blocked']:>7.1f} "
              f"{s['TSR_open']:>5.1f}  {cmp}")
    print("per seed: " + "; ".join(f"{s['checkpoint']}: {s['TSR_per_seed']}" for s in summaries))
    print(f"wrote {out}/select.csv, attempts.csv, select.json, select.png")
    return 0


def _cmd_average(args: argparse.Namespace) -> int:
    from policy.average import average_weights

    for p in args.src:
        _load_checkpoint(p, "--from")
    dst = check_output_file(args.out, "--out")
    try:
        average_weights(args.src, dst)
    except ValueError as exc:  # fewer than two files; other configs, keys or shapes
        raise UsageError(f"--from: {exc}") from None
    print(f"wrote {dst}: the mean of {len(args.src)} weight files ({dst.stat().st_size / 1e6:.2f} MB)")
    return 0


def _cmd_ship(args: argparse.Namespace) -> int:
    src = Path(args.src)
    if not src.is_file():
        raise UsageError(f"--from {args.src}: no such file")
    dst = check_output_file(args.to, "--to")
    _load_checkpoint(args.src, "--from")  # refuse a file that does not load strictly
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    side = src.with_suffix(".json")
    if side.is_file():
        shutil.copyfile(side, dst.with_suffix(".json"))
    print(f"shipped {src} -> {dst} ({dst.stat().st_size / 1e6:.2f} MB)")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from policy import build_model
    from policy.model import n_parameters

    if args.checkpoint is not None:
        if not Path(args.checkpoint).is_file():
            raise UsageError(f"--checkpoint {args.checkpoint}: no such file")
        model = _load_checkpoint(args.checkpoint, "--checkpoint")
    else:
        model = build_model(args.model)
    sd = model.state_dict()
    print(f"{model.cfg.name}: {len(sd)} state_dict keys, {n_parameters(model):,} parameters")
    print(json.dumps(model.cfg.to_dict(), indent=2))
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="pss-policy", description=__doc__, epilog=exit_codes_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    fmt = argparse.ArgumentDefaultsHelpFormatter
    g = sub.add_parser("gen-data", help="expert demonstrations on the even slots, as shards", formatter_class=fmt)
    g.add_argument("--out", default="out/policy-data", help="output folder (manifest.json + shards)")
    g.add_argument("--train-rounds", type=int, default=4, help="rounds of the 16 training slots")
    g.add_argument("--val-rounds", type=int, default=1, help="further rounds, own seeds, for validation")
    g.add_argument("--samples", type=int, default=6, help="start poses drawn per slot and round")
    g.add_argument("--seed", type=int, default=1000, help="base layout seed (evaluation uses 0..15)")
    g.add_argument("--save-rot-deg", type=float, default=6.0, help="save rule heading tolerance (reference 0.5)")
    g.add_argument("--expert", default="staged", choices=list(EXPERTS),
                   help="staged: canonical staging pose, re-planned off the path (sim.staged_expert); "
                        "plan: the start-pose plan of sim.expert")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.set_defaults(func=_cmd_gen_data)
    t = sub.add_parser("train", help="train bev_small (control CE + segmentation CE)", formatter_class=fmt)
    t.add_argument("--data", default="out/policy-data", help="folder written by gen-data")
    t.add_argument("--out", default="out/policy-train", help="checkpoints, log, loss curves")
    t.add_argument("--epochs", type=int, default=8, help="epochs (cosine schedule T_max)")
    t.add_argument("--batch", type=int, default=32, help="batch size (reference 16)")
    t.add_argument("--lr", type=float, default=7.5e-5, help="Adam learning rate (reference)")
    t.add_argument("--seed", type=int, default=42, help="torch seed (Lightning seed_everything(42))")
    t.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    t.add_argument("--val-batches", type=int, default=60, help="validation batches of 64 per epoch")
    t.add_argument("--max-steps", type=int, default=None, help="cap the steps per epoch (smoke runs)")
    t.add_argument("--snapshot-every", type=int, default=None, metavar="N",
                   help="also write the weights every N steps to OUT/snapshots/ (closed-loop selection)")
    t.add_argument("--warmup-steps", type=int, default=0, metavar="N",
                   help="linear learning-rate warm-up over the first N steps (fine-tuning from --init)")
    t.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="epoch",
                   help="epoch: cosine with T_max = epochs, stepped per epoch (reference; one epoch = constant "
                        "rate); step: cosine to 0 over the run's optimiser steps")
    t.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    t.add_argument("--init", default=None, help="start from these weights (safetensors) instead of the init")
    t.add_argument("--start-repeat", type=int, default=0,
                   help="extra passes per epoch over each episode's first 5 samples (the standing start)")
    t.add_argument("--hint-jitter", type=float, default=0.0,
                   help="move a share (--hint-jitter-p) of the training target hints by up to this many "
                        "metres per axis")
    t.add_argument("--hint-jitter-p", type=float, default=0.5,
                   help="share of the training samples whose hint --hint-jitter moves")
    t.add_argument("--mirror-p", type=float, default=0.0,
                   help="share of the training samples mirrored across the ego car's axis (raster, label, "
                        "target, lateral acceleration; steer tokens s -> 200 - s); 0: off, the reference")
    t.add_argument("--distill-from", default=None, metavar="WEIGHTS",
                   help="control loss = KL from these frozen weights' control (learning without forgetting) "
                        "instead of the expert's tokens; the segmentation loss is unchanged")
    t.add_argument("--train-only", nargs="+", default=None, metavar="PREFIX",
                   help="optimise only the parameters under these module prefixes, e.g. segmentation_head "
                        "(the rest frozen, BatchNorm statistics included); needs --init")
    t.add_argument("--dagger-repeat", type=int, default=0,
                   help="extra passes per epoch over the DAgger shards (the policy's own states)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)
    d = sub.add_parser("dagger", help="aggregate expert labels on the policy's own states, fine-tune",
                       formatter_class=fmt)
    d.add_argument("--data", default="out/policy-data")
    d.add_argument("--checkpoint", default="out/policy-train/best.safetensors")
    d.add_argument("--out", default="out/policy-dagger")
    d.add_argument("--rounds", type=int, default=1, help="DAgger iterations")
    d.add_argument("--epochs", type=int, default=2, help="fine-tuning epochs per iteration")
    d.add_argument("--batch", type=int, default=32)
    d.add_argument("--seed", type=int, default=7)
    d.add_argument("--attempts-per-slot", type=int, default=6, help="rollouts per training slot and iteration")
    d.add_argument("--max-steps", type=int, default=None, help="cap the fine-tuning steps per epoch")
    d.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    d.add_argument("--expert", default="staged", choices=list(EXPERTS), help="the labelling expert")
    d.add_argument("--lr", type=float, default=7.5e-5, help="fine-tuning learning rate (the paper's)")
    d.add_argument("--hint", default="ground_truth", choices=["ground_truth", "tracked"],
                   help="target hint stored with the policy's states: the truth, or the point the policy "
                        "itself tracked (within 1.5 m of the truth)")
    d.add_argument("--dagger-repeat", type=int, default=0,
                   help="extra passes per epoch over the DAgger shards (the policy's own states)")
    d.add_argument("--beta", type=float, default=0.0,
                   help="probability that a rollout decision is the expert's instead of the policy's (the "
                        "DAgger mixture; the label is the expert's either way)")
    d.add_argument("--collect-only", action="store_true",
                   help="add the rounds' shards, every one driven by --checkpoint on new layouts, and do not "
                        "fine-tune (consolidate later with `train` on OUT/data)")
    d.add_argument("--success-labels", default="expert", choices=["expert", "policy"],
                   help="labels of the attempts a rollout parks: the expert's, or the tokens that drove them "
                        "(filtered self-imitation: the expert's labels only where the policy fails)")
    d.add_argument("--layout-seed", type=int, default=3000,
                   help="layout seed of the first iteration (each further one adds 100); >= 16")
    d.add_argument("--attempts", default="all", choices=list(ATTEMPTS),
                   help="which training attempts an iteration drives: all; only those whose layout blocks "
                        "the staged demonstrator's plain staging swing (sim.layout_features); or only those "
                        "started past the slot (facing -90 deg) with the swing open")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_dagger)
    c = sub.add_parser("select", help="checkpoints side by side, closed loop, on layout sets other than seed 0",
                       formatter_class=fmt)
    c.add_argument("--checkpoints", nargs="+", default=["shipped"], metavar="FILE",
                   help="safetensors weights; 'shipped' is the packaged file; A+B+C an ensemble of the three "
                        "(the argmax of their mean token distribution); the first is the baseline")
    c.add_argument("--seeds", default="1-5", help="layout sets, e.g. 1-5 or 1,3,6-10 (never 0)")
    c.add_argument("--out", default="out/select", help="select.csv, attempts.csv, select.json, select.png")
    c.add_argument("--tasks", type=int, default=None, help="first N target slots only (smoke runs)")
    c.add_argument("--attempts-per-slot", type=int, default=None, help="start poses per slot (default: 6)")
    c.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_select)
    a = sub.add_parser("average", help="the mean of several snapshots' weights (a uniform soup)",
                       formatter_class=fmt)
    a.add_argument("--from", dest="src", nargs="+", required=True, metavar="FILE",
                   help="safetensors weights of one model configuration, e.g. a run's snapshots")
    a.add_argument("--out", required=True, help="the averaged safetensors file")
    a.set_defaults(func=_cmd_average)
    s = sub.add_parser("ship", help="copy a trained checkpoint into the package", formatter_class=fmt)
    s.add_argument("--from", dest="src", required=True, help="a best.safetensors")
    s.add_argument("--to", default=str(Path(__file__).resolve().parent / "weights" / "bev_small.safetensors"))
    s.set_defaults(func=_cmd_ship)
    i = sub.add_parser("info", help="configuration and size of a model", formatter_class=fmt)
    i.add_argument("--model", default="bev_small", choices=["bev_small", "e2e_parking"])
    i.add_argument("--checkpoint", default=None, help="a trained safetensors file instead")
    i.set_defaults(func=_cmd_info)
    return ap


@cli_main("pss-policy")  # UsageError: one line, exit 2; a broken pipe is quiet; anything else exit 4
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
