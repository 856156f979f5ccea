"""``pss-policy``: make the policy's data, train it, ship it, inspect it.

  pss-policy gen-data [--out DIR] [--train-rounds 4] [--val-rounds 1] [--samples 6] [--seed 1000]
  pss-policy train    [--data DIR] [--out DIR] [--epochs 8] [--batch 32] [--resume]
  pss-policy dagger   [--data DIR] [--checkpoint FILE] [--out DIR] [--rounds 1]
  pss-policy ship     --from DIR/best.safetensors [--to policy/weights/bev_small.safetensors]
  pss-policy info     [--model bev_small|e2e_parking] [--checkpoint FILE]

Exit codes: 0 success, 1 runtime failure, 2 usage error (one line, no traceback).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

__all__ = ["main"]


class UsageError(RuntimeError):
    pass


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pss-toolkit")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def _out_dir(path: str) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"--out {path}: exists and is not a directory")
    return p


def _cmd_gen_data(args: argparse.Namespace) -> int:
    from policy.data import DataConfig, generate

    if args.train_rounds < 1 or args.val_rounds < 0 or args.samples < 1:
        raise UsageError("--train-rounds and --samples must be >= 1, --val-rounds >= 0")
    cfg = DataConfig(train_rounds=args.train_rounds, val_rounds=args.val_rounds, samples_per_slot=args.samples,
                     seed=args.seed, save_rot_deg=args.save_rot_deg)
    m = generate(_out_dir(args.out), cfg, progress=not args.quiet)
    print(f"wrote {args.out}/manifest.json: {m['counts']} samples {m['samples']}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from policy.train import TrainConfig, train

    if not (Path(args.data) / "manifest.json").is_file():
        raise UsageError(f"--data {args.data}: no manifest.json (run `pss-policy gen-data` first)")
    if args.epochs < 1 or args.batch < 1:
        raise UsageError("--epochs and --batch must be >= 1")
    cfg = TrainConfig(data=args.data, out=str(_out_dir(args.out)), epochs=args.epochs, batch=args.batch,
                      lr=args.lr, seed=args.seed, threads=args.threads, val_batches=args.val_batches,
                      max_steps_per_epoch=args.max_steps, init=args.init, hint_jitter_m=args.hint_jitter,
                      start_repeat=args.start_repeat)
    if args.init is not None and not Path(args.init).is_file():
        raise UsageError(f"--init {args.init}: no such file")
    summary = train(cfg, resume=args.resume, progress=not args.quiet)
    print(f"best epoch {summary['epoch']}: val_loss {summary['val']['val_loss']:.4f}; "
          f"wrote {args.out}/best.safetensors, last.pt, log.jsonl, loss_curves.png")
    return 0


def _cmd_dagger(args: argparse.Namespace) -> int:
    from policy.dagger import DaggerConfig, dagger

    if not (Path(args.data) / "manifest.json").is_file():
        raise UsageError(f"--data {args.data}: no manifest.json")
    if not Path(args.checkpoint).is_file():
        raise UsageError(f"--checkpoint {args.checkpoint}: no such file")
    cfg = DaggerConfig(data=args.data, checkpoint=args.checkpoint, out=str(_out_dir(args.out)),
                       rounds=args.rounds, epochs=args.epochs, batch=args.batch, seed=args.seed)
    summary = dagger(cfg, progress=not args.quiet)
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_ship(args: argparse.Namespace) -> int:
    src = Path(args.src)
    if not src.is_file():
        raise UsageError(f"--from {args.src}: no such file")
    dst = Path(args.to)
    dst.parent.mkdir(parents=True, exist_ok=True)
    from policy.sim_policy import load_model

    load_model(src)  # refuse a file that does not load strictly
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
        from policy.sim_policy import load_model

        if not Path(args.checkpoint).is_file():
            raise UsageError(f"--checkpoint {args.checkpoint}: no such file")
        model = load_model(args.checkpoint)
    else:
        model = build_model(args.model)
    sd = model.state_dict()
    print(f"{model.cfg.name}: {len(sd)} state_dict keys, {n_parameters(model):,} parameters")
    print(json.dumps(model.cfg.to_dict(), indent=2))
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pss-policy", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    fmt = argparse.ArgumentDefaultsHelpFormatter
    g = sub.add_parser("gen-data", help="expert demonstrations on the even slots, as shards", formatter_class=fmt)
    g.add_argument("--out", default="out/policy-data", help="output folder (manifest.json + shards)")
    g.add_argument("--train-rounds", type=int, default=4, help="rounds of the 16 training slots")
    g.add_argument("--val-rounds", type=int, default=1, help="further rounds, own seeds, for validation")
    g.add_argument("--samples", type=int, default=6, help="start poses drawn per slot and round")
    g.add_argument("--seed", type=int, default=1000, help="base layout seed (evaluation uses 0..15)")
    g.add_argument("--save-rot-deg", type=float, default=6.0, help="save rule heading tolerance (reference 0.5)")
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
    t.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    t.add_argument("--init", default=None, help="start from these weights (safetensors) instead of the init")
    t.add_argument("--start-repeat", type=int, default=0,
                   help="extra passes per epoch over each episode's first 5 samples (the standing start)")
    t.add_argument("--hint-jitter", type=float, default=0.0,
                   help="move half the training target hints by up to this many metres per axis")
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
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=_cmd_dagger)
    s = sub.add_parser("ship", help="copy a trained checkpoint into the package", formatter_class=fmt)
    s.add_argument("--from", dest="src", required=True, help="a best.safetensors")
    s.add_argument("--to", default=str(Path(__file__).resolve().parent / "weights" / "bev_small.safetensors"))
    s.set_defaults(func=_cmd_ship)
    i = sub.add_parser("info", help="configuration and size of a model", formatter_class=fmt)
    i.add_argument("--model", default="bev_small", choices=["bev_small", "e2e_parking"])
    i.add_argument("--checkpoint", default=None, help="a trained safetensors file instead")
    i.set_defaults(func=_cmd_info)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except UsageError as exc:
        print(f"pss-policy: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # pragma: no cover - e.g. `pss-policy info | head -1`
        return 0


if __name__ == "__main__":
    sys.exit(main())
