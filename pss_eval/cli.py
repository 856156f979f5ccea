"""``pss-eval``: rerun the paper's study in the simulator and write its report.

    pss-eval [--policy transformer|expert|module:factory] [--configs NAME ...] [--rounds 4]
             [--out results/eval] [--seed 0] [--jobs 2 | --ray ADDRESS] [--tasks N]
             [--exec speculative|sequential] [--shield-state carried|reset] [--faults F,...]
             [--checkpoint FILE] [--rounds-per-unit N]
             [--no-lamp-posts] [--no-curbs] [--quiet]

Exit codes: 0 the report was written; 1 a run failed (one line; PSS_DEBUG=1 or PSS_EVAL_DEBUG=1 adds
the traceback); 2 bad usage (an unknown configuration, policy or fault, bad
--rounds/--tasks/--jobs/--seed, an --out that is a file or cannot be written, a missing checkpoint, Ray
missing), reported in one line before any work starts; 4 internal error (one line, PSS_DEBUG=1
for the traceback). docs/eval.md describes it all.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import traceback
from pathlib import Path

from pss_spec.clitools import (
    UsageError,
    at_least,
    cli_main,
    debug_enabled,
    exit_codes_epilog,
    output_dir_problem,
    toolkit_version,
)

from .configs import Config, fault_names, select, standard_configs

__all__ = ["UsageError", "check_out", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def _positive(name: str, text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise UsageError(f"{name} must be a whole number, not {text!r}") from None
    if v < 1:
        raise UsageError(f"{name} must be at least 1, not {v}")
    return v


def check_out(path: Path) -> str | None:
    """Why `path` cannot be the output folder, or None when it can (nothing is created)."""
    return output_dir_problem(path, "--out")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="pss-eval", description="Rerun the PSS paper's closed-loop study in the simulator.",
                 epilog=exit_codes_epilog("1 a run failed (a worker's exception, in one line)"))
    ap.add_argument("--version", action="version", version=f"pss-eval {toolkit_version()}",
                    help="print the toolkit's version and exit")
    ap.add_argument("--policy", default="transformer", help="transformer (default) | expert | module:factory")
    ap.add_argument("--configs", action="append", default=None, metavar="NAMES",
                    help="configurations or groups (main, ablations, sweep, faults, all), comma-separated or "
                    "repeated; default all")
    ap.add_argument("--rounds", default="4", help="evaluation rounds (the reference's 4)")
    ap.add_argument("--tasks", default=None, help="first N target slots only (default all 16)")
    ap.add_argument("--out", default="results/eval", help="output folder (default results/eval)")
    ap.add_argument("--seed", type=int, default=0, help="the protocol's random_seed and the policy's seed")
    ap.add_argument("--jobs", default="2", help="local worker processes (default 2; 1 = one thread)")
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on a Ray cluster ('local' starts one)")
    ap.add_argument("--exec", dest="exec_mode", choices=("speculative", "sequential"), default="speculative",
                    help="carried shield state: exact speculative lanes (default) or one attempt at a time")
    ap.add_argument("--shield-state", choices=("carried", "reset"), default="carried",
                    help="carried across attempts as released (default), or reset at every attempt")
    ap.add_argument("--faults", default=None, help="perception faults for the fault rows, comma-separated, 'a+b' "
                    "combines two (default: each of the policy's FAULT_NAMES, when its factory accepts faults)")
    ap.add_argument("--checkpoint", default=None, help="passed to a policy factory that takes 'checkpoint' "
                    "(the transformer's weights)")
    ap.add_argument("--rounds-per-unit", default=None, help="rounds of one configuration per unit of work "
                    "(default: automatic, see docs/eval.md)")
    ap.add_argument("--no-lamp-posts", action="store_true")
    ap.add_argument("--no-curbs", action="store_true")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    return ap


def _configs(args: argparse.Namespace) -> list[Config]:
    from sim.cli import UsageError as SimUsageError
    from sim.cli import load_policy_factory

    try:
        factory = load_policy_factory(args.policy)
    except SimUsageError as exc:
        raise UsageError(str(exc)) from None
    known = fault_names(factory)
    if args.checkpoint is not None:
        import inspect

        if "checkpoint" not in inspect.signature(factory).parameters:
            raise UsageError(f"--checkpoint: policy {args.policy!r} takes no checkpoint")
        if not Path(args.checkpoint).is_file():
            raise UsageError(f"--checkpoint: no such file: {args.checkpoint}")
    if args.faults is not None:
        if known is None:
            raise UsageError(f"--faults: policy {args.policy!r} takes no perception faults")
        faults = [f.strip() for f in args.faults.split(",") if f.strip()]
        bad = [f for f in faults if known and any(part not in known for part in f.split("+"))]
        if bad:
            raise UsageError(f"--faults: unknown fault(s) {', '.join(bad)}; known: {', '.join(known)}")
    else:
        faults = list(known or ())
    try:
        chosen = select(standard_configs(faults), args.configs or ["all"])
    except ValueError as exc:
        raise UsageError(f"--configs: {exc}") from None
    from pss_spec import SpecError

    for c in chosen:
        if c.shield is not None:
            try:
                c.shield.build()
            except SpecError as exc:
                raise UsageError(f"configuration {c.name}: {exc.first.message}") from None
    return chosen


@cli_main("pss-eval")
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(argv)
        at_least("--seed", args.seed, 0)
        rounds = _positive("--rounds", args.rounds)
        jobs = _positive("--jobs", args.jobs)
        tasks = _positive("--tasks", args.tasks) if args.tasks is not None else None
        rpu = _positive("--rounds-per-unit", args.rounds_per_unit) if args.rounds_per_unit is not None else None
        if tasks is not None and tasks > 16:
            raise UsageError(f"--tasks must be at most 16 (the evaluation slots), not {tasks}")
        out = Path(args.out)
        why = check_out(out)
        if why:
            raise UsageError(why)
        configs = _configs(args)
        if args.ray:
            try:
                import ray  # noqa: F401
            except ImportError:
                raise UsageError("--ray needs the optional 'ray' extra: pip install 'pss-toolkit[ray]'") from None
    except UsageError as exc:
        print(f"pss-eval: error: {exc}", file=sys.stderr)
        return 2
    from .executor import make_executor
    from .report import write_report
    from .study import StudyPlan, run_study

    plan = StudyPlan(tuple(configs), args.policy, rounds, args.seed, tasks, None, args.shield_state,
                     args.exec_mode, not args.no_lamp_posts, not args.no_curbs,
                     None if args.checkpoint is None else str(Path(args.checkpoint).resolve()), rpu)
    t0 = time.perf_counter()
    executor = make_executor(jobs, args.ray)
    try:
        res = run_study(plan, executor, progress=not args.quiet)
    except Exception as exc:  # a worker's failure (e.g. a policy that cannot load its weights)
        if debug_enabled() or os.environ.get("PSS_EVAL_DEBUG"):
            traceback.print_exc()
        msg = " ".join(str(exc).split())
        print(f"pss-eval: error: run failed: {type(exc).__name__}: {msg} (PSS_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return 1
    finally:
        executor.close()
    doc = write_report(out, res, argv)
    wall = time.perf_counter() - t0
    per = len(res.attempts)
    print(f"{len(configs)} configurations x {per} attempts in {wall:.1f} s on {res.executor}")
    for name, c in doc["configs"].items():
        r = c["rates"]["TSR"]
        apt = c["avg"]["APT"]
        cr = c["rates"]["CR"]["rate"]
        print(f"  {name:<22} TSR {r['rate']:6.2f} % [{r['lo']:5.1f}, {r['hi']:5.1f}]  CR {cr:5.2f}"
              f"  APT {apt if apt is None else round(apt, 2)}")
    print(f"wrote {out}/report.md, summary.json, *.csv, pareto.png, tsr_bars.png")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
