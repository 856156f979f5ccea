"""`pss-sim`: evaluate a policy on the replica lot, record demonstrations, draw pictures.

Exit codes: 0 success; 2 usage error (an unknown policy, a missing or invalid shield spec, a bad
number, slot, pose or run file, an output path that cannot be written), one line on stderr,
found before any simulation runs; 4 internal error (one line; PSS_DEBUG=1 shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pss_spec.clitools import (
    OneLineParser,
    UsageError,
    at_least,
    check_input_file,
    check_output_dir,
    check_output_file,
    cli_main,
    exit_codes_epilog,
    in_range,
    spec_error_line,
)
from sim.evaluate import EvalConfig, evaluate
from sim.metrics import write_outputs
from sim.runner import BatchPolicy
from sim.shield import ShieldUnavailable

__all__ = ["UsageError", "load_policy_factory", "main"]


def load_policy_factory(name: str) -> Callable[[], BatchPolicy]:
    """'expert', 'transformer' or 'module:factory' -> a zero-argument policy factory."""
    if name == "expert":
        from sim.expert import ExpertPolicy

        return ExpertPolicy
    if name == "transformer":
        try:
            mod = importlib.import_module("policy.sim_policy")
        except ImportError as exc:
            raise UsageError(
                "--policy transformer needs the `policy` package's `policy.sim_policy` "
                f"module, which is not available yet ({exc}); use --policy expert or "
                "--policy module:factory") from exc
        return mod.make_policy
    if ":" not in name:
        raise UsageError(f"unknown policy {name!r}: use expert, transformer or module:factory")
    mod_name, attr = name.split(":", 1)
    try:
        return getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise UsageError(f"cannot load policy factory {name!r}: {exc}") from exc


def check_shield(value: str, option: str = "--shield") -> None:
    """'none', 'default', or a spec file that loads; else UsageError in one line (before any run)."""
    if value in ("none", "default"):
        return
    from pss_spec import SpecError, load

    path = check_input_file(value, option)
    try:
        load(path)
    except SpecError as exc:
        raise UsageError(f"{option} {value} is not a valid spec: {spec_error_line(exc)}") from None


def _lot() -> Any:
    from sim.world import load_lot

    return load_lot()


def _check_numbers(args: argparse.Namespace, lot: Any) -> None:
    at_least("--rounds", args.rounds, 1)
    at_least("--seed", args.seed, 0)
    if getattr(args, "tasks", None) is not None:
        in_range("--tasks", args.tasks, 1, lot.eval.num_tasks)


def _eval_config(args: argparse.Namespace) -> EvalConfig:
    shield = None if args.shield == "none" else args.shield
    return EvalConfig(rounds=args.rounds, random_seed=args.seed, tasks=args.tasks,
                      shield=shield, reset_shield_per_attempt=args.reset_shield_per_attempt,
                      lamp_posts=not args.no_lamp_posts, curbs=not args.no_curbs,
                      progress=not args.quiet)


def _cmd_eval(args: argparse.Namespace) -> int:
    _check_numbers(args, _lot())
    check_output_dir(args.out, "--out")  # before the evaluation, not after it
    check_shield(args.shield)
    factory = load_policy_factory(args.policy)
    if args.policy != "transformer" and (args.checkpoint is not None or args.faults is not None
                                         or args.target is not None):
        raise UsageError("--checkpoint, --faults and --target apply to --policy transformer only")
    if args.policy == "transformer":  # the policy's noise seed is --seed, whatever else is given
        if args.checkpoint is not None and not Path(args.checkpoint).is_file():
            raise UsageError(f"--checkpoint: no such file: {args.checkpoint}")
        if args.faults is not None:
            from policy.faults import fault_config

            try:
                fault_config(args.faults)
            except ValueError as exc:
                raise UsageError(f"--faults: {exc}") from exc
        base = factory

        def factory() -> BatchPolicy:
            return base(faults=args.faults, seed=args.seed, checkpoint=args.checkpoint,  # type: ignore[call-arg]
                        target=args.target or "tracked")
    cfg = _eval_config(args)
    t0 = time.perf_counter()
    run = evaluate(factory, cfg, record_traj=args.save_traj)
    wall = time.perf_counter() - t0
    out = Path(args.out)
    doc = write_outputs(out, run.records, run.slots, rounds=cfg.rounds,
                        attempts_per_slot=run.lot.eval.attempts_per_slot,
                        extra={"meta": {"policy": args.policy, "shield": args.shield,
                                        **({"target": args.target} if args.target else {}),
                                        "shield_backend": run.shield_backend,
                                        "execution": run.mode, "wall_time_s": round(wall, 3),
                                        "reset_shield_per_attempt":
                                            cfg.reset_shield_per_attempt,
                                        "lamp_posts": cfg.lamp_posts, "curbs": cfg.curbs}})
    if args.save_traj:
        from sim.plots import save_run

        save_run(out / "run.npz", run)
    avg = doc["Avg"]
    print(f"{len(run.records)} attempts in {wall:.1f} s ({run.mode}); "
          + " ".join(f"{k}={avg[k]}" for k in ("TSR", "CR", "OR", "TR", "APE", "APT")))
    print(f"wrote {out}/metrics.json, attempts.csv, eva_epoch_*_result.csv, result_mean.csv, "
          "result_std.csv")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    _check_numbers(args, None)
    at_least("--samples", args.samples, 1)
    check_output_file(args.out, "--out")
    from sim.record import record_demonstrations

    path = record_demonstrations(Path(args.out), rounds=args.rounds, samples=args.samples,
                                 seed=args.seed, with_bev=args.bev, progress=not args.quiet)
    print(f"wrote {path}")
    return 0


def _check_plot(args: argparse.Namespace) -> None:
    """Every value `plot` reads, checked before it simulates anything."""
    from sim.protocol import eval_targets

    lot = _lot()
    check_output_dir(args.out, "--out")
    if args.what in ("controls", "gif", "all"):
        slots = [lot.slot_ids[i] for i in eval_targets(lot)]
        if args.slot not in slots:
            raise UsageError(f"--slot {args.slot!r} is not an evaluation slot; use one of {', '.join(slots)}")
        in_range("--pose", args.pose, 0, lot.eval.attempts_per_slot - 1)
    if args.what in ("lot", "all") and args.run:
        import numpy as np

        path = check_input_file(args.run, "--run")
        try:
            with np.load(path) as data:
                missing = [k for k in ("traj", "outcome") if k not in data.files]
        except Exception as exc:  # not an npz at all: zip, pickle or format errors
            raise UsageError(f"--run {args.run}: not an .npz archive ({type(exc).__name__}); write one with "
                             "`pss-sim eval --save-traj`") from None
        if missing:
            raise UsageError(f"--run {args.run}: no {', '.join(missing)} array (write it with `pss-sim eval "
                             "--save-traj`)")
    if args.what != "lot" or not args.run:  # these simulate
        check_shield(args.shield)
        load_policy_factory(args.policy)


def _cmd_plot(args: argparse.Namespace) -> int:
    _check_plot(args)
    from sim import plots

    written = plots.plot_command(args)
    for w in written:
        print(f"wrote {w}")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="pss-sim", description=__doc__.split("\n\n")[0], epilog=exit_codes_epilog())
    sub = ap.add_subparsers(dest="cmd", required=True)
    ev = sub.add_parser("eval", help="run the reference evaluation protocol")
    ev.add_argument("--policy", default="expert", help="expert | transformer | module:factory")
    ev.add_argument("--checkpoint", default=None,
                    help="transformer weights (safetensors); default: the shipped bev_small")
    ev.add_argument("--faults", default=None,
                    help="transformer perception faults, e.g. target_drift or mask_loss_edge+phantom_target")
    ev.add_argument("--target", default=None, choices=("tracked", "ground_truth", "oracle_segmentation"),
                    help="transformer target point: tracked from its own segmentation (the reference, "
                         "default), the ground truth every decision, or tracked from the ground-truth "
                         "label (diagnostics, docs/policy.md)")
    ev.add_argument("--shield", default="none", help="spec path, 'default', or 'none'")
    ev.add_argument("--rounds", type=int, default=4)
    ev.add_argument("--tasks", type=int, default=None, help="first N target slots only")
    ev.add_argument("--seed", type=int, default=0, help="--random_seed of the reference")
    ev.add_argument("--out", default="out/eval")
    ev.add_argument("--reset-shield-per-attempt", action="store_true",
                    help="reset the supervisor at every attempt (the reference carries it)")
    ev.add_argument("--no-lamp-posts", action="store_true")
    ev.add_argument("--no-curbs", action="store_true")
    ev.add_argument("--save-traj", action="store_true", help="also write run.npz for plots")
    ev.add_argument("--quiet", action="store_true")
    ev.set_defaults(func=_cmd_eval)
    rc = sub.add_parser("record", help="record expert demonstrations on the even slots")
    rc.add_argument("--out", default="out/demos.npz")
    rc.add_argument("--rounds", type=int, default=1, help="seeds 0..15 per round, +16 each")
    rc.add_argument("--samples", type=int, default=6, help="start poses per slot")
    rc.add_argument("--seed", type=int, default=0)
    rc.add_argument("--bev", action="store_true", help="store bit-packed BEV rasters too")
    rc.add_argument("--quiet", action="store_true")
    rc.set_defaults(func=_cmd_record)
    pl = sub.add_parser("plot", help="top-down PNG, control-signal PNG, GIF of one attempt")
    pl.add_argument("what", choices=["lot", "controls", "gif", "all"])
    pl.add_argument("--run", default=None, help="run.npz from `eval --save-traj` (lot plot)")
    pl.add_argument("--policy", default="expert")
    pl.add_argument("--shield", default="none")
    pl.add_argument("--slot", default="3-9")
    pl.add_argument("--pose", type=int, default=0)
    pl.add_argument("--out", default="out/plots")
    pl.set_defaults(func=_cmd_plot)
    return ap


@cli_main("pss-sim")
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ShieldUnavailable as exc:
        raise UsageError(str(exc)) from None


if __name__ == "__main__":
    sys.exit(main())

