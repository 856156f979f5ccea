"""``pss-check [SPEC] [--format text|json|sarif|junit] [--only ANALYSIS ...] [--timings]
[--save-traces DIR] [--max-states N] [--diagram FILE.svg] [--ablate NAME ...] [--set NAME=VALUE ...]``.

``--ablate`` and ``--set`` transform the loaded spec before it is checked
(:func:`pss_spec.ablate`, then :func:`pss_spec.with_parameters`; see docs/spec-language.md,
"Transforming a spec").

Exit codes: 0 no error-level finding; 1 error-level findings (a property refuted or an
``expect:`` not met); 2 invalid spec (printed as file:line:col) or bad usage; 3 some verdict
unknown (solver timeout, truncated exploration, unreplayable counterexample) and no error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pss_spec import DEFAULT_SPEC, SpecError, ablate, load, with_parameters

from .check import ANALYSES, run_check
from .report import render
from .traces import write_traces

__all__ = ["main", "parse_assignments"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"pss-check: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``["v_limit=5 km/h", ...]`` -> ``{"v_limit": "5 km/h"}``; ValueError without ``=`` or twice."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set expects NAME=VALUE, not {item!r}")
        if name in out:
            raise ValueError(f"--set {name} given twice")
        out[name] = value
    return out


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog="pss-check", description="Check a PSS spec: overlaps, reachability, properties.")
    ap.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC), help="spec file (default: the packaged pss.yaml)")
    ap.add_argument("--format", choices=("text", "json", "sarif", "junit"), default="text")
    ap.add_argument("--only", nargs="+", choices=ANALYSES, metavar="ANALYSIS",
                    help=f"run only these analyses ({', '.join(ANALYSES)})")
    ap.add_argument("--timings", action="store_true", help="print the time of each analysis")
    ap.add_argument("--save-traces", type=Path, metavar="DIR", help="write counterexamples (JSONL + pytest)")
    ap.add_argument("--max-states", type=int, default=200_000,
                    help="exact-exploration budget in states (default 200000); beyond it, proofs come from "
                    "the compositional over-approximation")
    ap.add_argument("--timeout-ms", type=int, default=10_000, help="z3 timeout per query")
    ap.add_argument("-o", "--output", type=Path, help="write the report here instead of stdout")
    ap.add_argument("--diagram", type=Path, metavar="FILE",
                    help="draw the operational-state diagram (modes and the mode changes the exploration "
                    "saw) to FILE (.svg or .png)")
    ap.add_argument("--ablate", action="append", default=[], metavar="NAME",
                    help="remove an ablation set (target_alignment, speed_limit, geofencing) or one element "
                    "(rule:ID, guard:NAME, output:NAME, property:ID) before checking; repeatable")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="set_params",
                    help="set a parameter before checking, with its unit (v_limit='5 km/h'); repeatable")
    args = ap.parse_args(argv)
    try:
        values = parse_assignments(args.set_params)
    except ValueError as exc:
        ap.error(str(exc))
    try:
        spec = with_parameters(ablate(load(args.spec), args.ablate, origin="--ablate"), values, origin="--set")
    except SpecError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"pss-check: error: {exc}", file=sys.stderr)
        return 2
    result = run_check(spec, tuple(args.only) if args.only else ANALYSES, args.max_states, args.timeout_ms)
    text = render(result, args.format, args.timings)
    if args.output:
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    if args.save_traces:
        write_traces(spec, result.verdicts, args.save_traces)
    if args.diagram:
        from .diagram import draw

        st = result.stats
        scope = (f"exact search to depth {st.get('depth')}" + (" (truncated)" if st.get("truncated") else ""))
        draw(st.get("mode_transitions", {}), {s.name: s.title for s in spec.states}, args.diagram,
             f"{spec.name}: mode changes seen in the {scope}")
    return result.exit_code


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
