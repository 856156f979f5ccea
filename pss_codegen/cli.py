"""``pss-codegen SPEC [-o OUT] [--batch] [--check]``: generate a shield runtime from a spec.

Exit codes: 0 success (or, with ``--check``, OUT is up to date); 1 ``--check`` found OUT
missing or different from what SPEC generates (one line on stderr says why); 2 the spec is
invalid or the command line is wrong (compiler-style diagnostics on stderr), or OUT cannot be
written (its missing folders are made); 4 internal error (:mod:`pss_spec.clitools`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from pss_spec import SpecError, load
from pss_spec.clitools import OneLineParser, check_output_file, cli_main, exit_codes_epilog, write_output

from .batch import generate_batch
from .scalar import generate_scalar

__all__ = ["main"]

EXIT_OK, EXIT_STALE, EXIT_ERROR = 0, 1, 2


def _parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="pss-codegen",
        description="Generate the plain-Python shield (default) or the numpy batch shield from a PSS spec.",
        epilog=exit_codes_epilog("1 --check: OUT is missing or stale"),
    )
    p.add_argument("spec", metavar="SPEC", help="the spec file (YAML)")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="write the module here, making missing folders (default: stdout)")
    p.add_argument("--batch", action="store_true", help="generate the numpy BatchShield module instead")
    p.add_argument("--check", action="store_true",
                   help="do not write: exit 1 when OUT differs from what SPEC generates")
    return p


@cli_main("pss-codegen")
def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.output and not args.check:
        check_output_file(args.output, "-o")  # before the work: exit 2 in one line
    try:
        spec = load(Path(args.spec))
    except SpecError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_ERROR
    source = generate_batch(spec) if args.batch else generate_scalar(spec)
    if args.check:
        if not args.output:
            print("pss-codegen: --check needs -o OUT", file=sys.stderr)
            return EXIT_ERROR
        out = Path(args.output)
        regen = f"pss-codegen {args.spec} -o {args.output}{' --batch' if args.batch else ''}"
        try:
            current = out.read_text(encoding="utf-8")
        except OSError:
            print(f"pss-codegen: {out} is missing; run: {regen}", file=sys.stderr)
            return EXIT_STALE
        if current != source:
            line = _first_difference(current, source)
            print(f"pss-codegen: {out} is not what {args.spec} generates (first difference at line {line}); "
                  f"run: {regen}", file=sys.stderr)
            return EXIT_STALE
        return EXIT_OK
    if args.output:
        write_output(args.output, source, "-o")
    else:
        sys.stdout.write(source)
    return EXIT_OK


def _first_difference(a: str, b: str) -> int:
    la, lb = a.splitlines(), b.splitlines()
    for k, (x, y) in enumerate(zip(la, lb, strict=False), start=1):
        if x != y:
            return k
    return min(len(la), len(lb)) + 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
