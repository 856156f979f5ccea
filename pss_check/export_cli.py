"""``python -m pss_check.export_cli SPEC --to promela|uppaal|tchecker|dot|mermaid|svg -o FILE [--check]``:
export a spec's tick, with pss-check's input abstraction, to SPIN (Promela), UPPAAL (XML) or TChecker
(text), or its operational-state topology (z1..z6 with guard labels) as Graphviz DOT, Mermaid or SVG
(drawn with matplotlib). ``--check`` writes nothing and exits 1 when FILE is missing or is not what
the spec exports now (for an SVG rendered by another matplotlib version: when the diagram it
records differs; see :func:`pss_check.export_diagram.svg_is_current`).

Exit codes: 0 written (or, with ``--check``, FILE is up to date); 1 ``--check``: FILE is missing or
stale; 2 invalid spec, bad usage (an ``-o`` that cannot be written; its
missing folders are made), or a construct the finite model cannot express (the
:class:`~pss_check.export_promela.ExportError` message is printed); 4 internal error
(:mod:`pss_spec.clitools`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pss_spec import DEFAULT_SPEC, SpecError, load
from pss_spec.clitools import (
    OneLineParser,
    UsageError,
    check_output_file,
    cli_main,
    exit_codes_epilog,
    write_output,
)

from .engine.abstract import Unsupported
from .export_diagram import export_dot, export_mermaid, export_svg, svg_is_current
from .export_promela import ExportError, build_model, export_promela
from .export_tchecker import export_tchecker
from .export_uppaal import export_uppaal

__all__ = ["export", "main"]


def export(spec_path: str | Path, to: str) -> str:
    """The exported text of the spec at ``spec_path`` (``to``: promela, uppaal, tchecker, dot, mermaid or svg)."""
    spec = load(spec_path)
    if to in ("dot", "mermaid", "svg"):
        return {"dot": export_dot, "mermaid": export_mermaid, "svg": export_svg}[to](spec)
    model = build_model(spec)
    if to == "tchecker":
        return export_tchecker(spec, model)
    return export_promela(spec, model) if to == "promela" else export_uppaal(spec, model)


@cli_main("pss-check-export")
def main(argv: list[str] | None = None) -> int:
    ap = OneLineParser(prog="pss-check-export", description="Export a PSS spec to Promela (SPIN), UPPAAL XML or "
                       "TChecker, or its operational-state diagram to Graphviz DOT, Mermaid or SVG.",
                       epilog=exit_codes_epilog("1 --check: FILE is missing or stale",
                                                usage="bad usage, invalid spec, or what the model cannot express"))
    ap.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC), help="spec file (default: the packaged pss.yaml)")
    ap.add_argument("--to", choices=("promela", "uppaal", "tchecker", "dot", "mermaid", "svg"), required=True,
                    help="target: a checker (promela, uppaal, tchecker) or a diagram of z1..z6 with guard labels "
                    "(dot, mermaid, svg)")
    ap.add_argument("-o", "--output", type=Path, help="write here instead of stdout, making missing folders")
    ap.add_argument("--check", action="store_true",
                    help="do not write: exit 1 when the -o file is missing or differs from what the spec exports")
    args = ap.parse_args(argv)
    if args.check and not args.output:
        raise UsageError("--check needs -o FILE")
    if args.output and not args.check:
        check_output_file(args.output, "-o")  # before the work
    try:
        text = export(Path(args.spec), args.to)  # a Path: a missing file or a folder is never YAML text
    except SpecError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except (ExportError, Unsupported) as exc:
        print(f"pss-check-export: error: cannot export: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"pss-check-export: error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        return _check(args, text)
    if args.output:
        write_output(args.output, text, "-o")
    else:
        sys.stdout.write(text)
    return 0


def _check(args: argparse.Namespace, text: str) -> int:
    out: Path = args.output
    spec_arg = "" if args.spec == str(DEFAULT_SPEC) else f" {args.spec}"
    regen = f"pss-check export{spec_arg} --to {args.to} -o {out}"
    try:
        current = out.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        print(f"pss-check-export: {out} is missing or unreadable; run: {regen}", file=sys.stderr)
        return 1
    if args.to == "svg":
        ok, why = svg_is_current(current, text, load(Path(args.spec)))
    else:
        ok, why = current == text, "it differs from a fresh export"
    if not ok:
        print(f"pss-check-export: {out} is stale ({why}); run: {regen}", file=sys.stderr)
        return 1
    if why:
        print(f"pss-check-export: {out}: {why}", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
