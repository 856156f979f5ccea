"""``pss-check [SPEC] [--format text|json|sarif|junit] [--only ANALYSIS ...] [--timings]
[--save-traces DIR] [--max-states N] [--exact-max-states N] [--diagram FILE.svg] [--ablate NAME ...]
[--set NAME=VALUE ...]``.

``--ablate`` and ``--set`` transform the loaded spec before it is checked
(:func:`pss_spec.ablate`, then :func:`pss_spec.with_parameters`; see docs/spec-language.md,
"Transforming a spec").

Exit codes: 0 no error-level finding; 1 error-level findings (a property refuted or an
``expect:`` not met); 2 invalid spec (printed as file:line:col; with ``--format
json|sarif|junit`` the report is still a valid document of that format) or bad usage (one
line, checked before any work: limits, ``-o``, ``--save-traces``, ``--diagram``); 3 some verdict
unknown (solver timeout, truncated exploration, unreplayable counterexample) and no error;
4 internal error (one line; ``PSS_DEBUG=1`` prints the traceback; :mod:`pss_spec.clitools`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pss_spec import DEFAULT_SPEC, SpecError, ablate, load, with_parameters
from pss_spec.clitools import (
    OneLineParser,
    UsageError,
    at_least,
    check_input_file,
    check_output_dir,
    check_output_file,
    cli_main,
    exit_codes_epilog,
    write_output,
)
from pss_spec.model import Spec
from pss_spec.quoting import xml_attr, xml_text

from . import baseline, limits
from .check import ANALYSES, Result, run_check
from .findings import Finding, spec_loc
from .report import SCHEMA_VERSION, _artifact, _short, render
from .traces import write_traces

__all__ = ["main", "parse_assignments", "render_spec_error"]


_Parser = OneLineParser  # one line on stderr and exit 2 for a bad command line
#: Image suffixes ``--diagram`` can draw (matplotlib's savefig picks the format by suffix).
DIAGRAM_SUFFIXES = (".svg", ".png", ".pdf")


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


@cli_main("pss-check")
def main(argv: list[str] | None = None) -> int:
    rest = sys.argv[1:] if argv is None else argv
    # one entry point: pss-check [check] SPEC | diff | robustness | export | show (a spec file
    # named like a subcommand is written ./check)
    if rest and rest[0] == "check":
        rest = rest[1:]
    code = _subcommand(rest)
    if code is not None:
        return code
    ap = _parser()
    args = ap.parse_args(rest)
    values = _check_usage(ap, args)
    base_path, base = _baseline_of(args)
    try:
        # a Path, so that a missing file or a folder is reported as such, never read as YAML text
        spec = with_parameters(ablate(load(Path(args.spec)), args.ablate, origin="--ablate"), values, origin="--set")
    except SpecError as exc:
        print(str(exc), file=sys.stderr)
        if args.format != "text":  # CI still gets a document of the format it asked for
            _emit(render_spec_error(exc, args.format), args.output)
        return 2
    except OSError as exc:
        print(f"pss-check: error: {exc}", file=sys.stderr)
        return 2
    result = run_check(spec, tuple(args.only) if args.only else ANALYSES, args.max_states, args.timeout_ms,
                       args.exact_max_states)
    _add_baseline_findings(result, spec, args, base_path, base)
    _emit(render(result, args.format, args.timings, args.verbose), args.output)
    if args.save_traces:
        write_traces(spec, result.verdicts, args.save_traces)
    if args.diagram:
        _draw_diagram(result, spec, args.diagram)
    return result.exit_code


def _subcommand(rest: list[str]) -> int | None:
    """The exit code of ``export``, ``show``, ``diff`` or ``robustness`` (each its own command
    line), None for a check."""
    if rest and rest[0] == "export":  # = pss-check-export (kept as an alias)
        from . import export_cli
        return export_cli.main(rest[1:])
    if rest and rest[0] == "show":  # = pss-spec: validate a spec and print its model
        from pss_spec import cli as spec_cli
        return spec_cli.main(rest[1:])
    if rest and rest[0] == "diff":  # the subcommand: pss-check diff OLD.yaml NEW.yaml (pss_check.diff)
        from . import diff
        return diff.main(rest[1:])
    if rest and rest[0] == "robustness":  # pss-check robustness [SPEC] (pss_check.robustness)
        from . import robustness
        return robustness.main(rest[1:])
    return None


def _parser() -> OneLineParser:
    ap = _Parser(prog="pss-check", description="Check a PSS spec: overlaps, reachability, properties.",
                 epilog=exit_codes_epilog("1 a property is refuted or an expect: is not met",
                                          "3 no error, but some verdict is unknown")
                 + " Subcommand: 'pss-check diff OLD.yaml NEW.yaml' decides whether two specs give the same "
                 "commands on every input sequence, else prints the shortest distinguishing one "
                 "(see 'pss-check diff --help'). 'pss-check robustness [SPEC]' finds, per parameter with a "
                 "declared range, the sub-range over which every verdict holds (see 'pss-check robustness --help'). "
                 "'pss-check export SPEC --to promela|uppaal|tchecker|dot|mermaid' is pss-check-export; "
                 "'pss-check show SPEC' is pss-spec; 'pss-check check SPEC' is the default.")
    ap.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC), help="spec file (default: the packaged pss.yaml)")
    ap.add_argument("--format", choices=("text", "json", "sarif", "junit"), default="text")
    ap.add_argument("--only", nargs="+", choices=ANALYSES, metavar="ANALYSIS",
                    help=f"run only these analyses ({', '.join(ANALYSES)})")
    ap.add_argument("--timings", action="store_true", help="print the time of each analysis")
    ap.add_argument("--verbose", action="store_true",
                    help="text format: also print the input abstraction's feature expressions (long)")
    ap.add_argument("--save-traces", type=Path, metavar="DIR", help="write counterexamples (JSONL + pytest)")
    ap.add_argument("--max-states", type=int, default=limits.CLI_MAX_STATES,
                    help=f"exact-exploration budget in states (default {limits.CLI_MAX_STATES}); beyond it, proofs "
                    "come from "
                    "the compositional over-approximation")
    ap.add_argument("--exact-max-states", type=int, default=limits.EXACT_MAX_STATES, metavar="N",
                    help="where a verdict is still unknown beyond --max-states, explore the whole graph with the "
                    f"packed engine if it has at most N states (default {limits.EXACT_MAX_STATES}, and what the "
                    "free memory allows; 0: never)")
    ap.add_argument("--timeout-ms", type=int, default=limits.TIMEOUT_MS,
                    help=f"z3 timeout per query (default {limits.TIMEOUT_MS})")
    ap.add_argument("-o", "--output", type=Path,
                    help="write the report here instead of stdout, making missing folders")
    ap.add_argument("--diagram", type=Path, metavar="FILE",
                    help="draw the operational-state diagram (modes and the mode changes the exploration "
                    "saw) to FILE (.svg, .png or .pdf)")
    _add_transform_and_baseline_options(ap)
    return ap


def _add_transform_and_baseline_options(ap: OneLineParser) -> None:
    ap.add_argument("--ablate", action="append", default=[], metavar="NAME",
                    help="remove an ablation set (target_alignment, speed_limit, geofencing) or one element "
                    "(rule:ID, guard:NAME, output:NAME, property:ID) before checking; repeatable")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="set_params",
                    help="set a parameter before checking, with its unit (v_limit='5 km/h'); repeatable")
    ap.add_argument("--baseline", type=Path, metavar="FILE",
                    help="compare with this baseline: a new or changed defect (shorter counterexample, other "
                    "rules fired, new overlap or dead branch) exits 1, a vanished one is reported fixed "
                    "(default: SPEC's sibling <stem>.baseline.json when it exists and no --ablate/--set is given)")
    ap.add_argument("--write-baseline", type=Path, metavar="FILE",
                    help="write this run's findings and counterexample fingerprints as the baseline FILE")
    ap.add_argument("--no-baseline", action="store_true", help="ignore the sibling baseline file")


def _check_usage(ap: OneLineParser, args: argparse.Namespace) -> dict[str, str]:
    """Everything the command line can get wrong, found before the (possibly long) check; the
    ``--set`` assignments."""
    try:
        values = parse_assignments(args.set_params)
    except ValueError as exc:
        ap.error(str(exc))
    at_least("--max-states", args.max_states, 1)
    at_least("--exact-max-states", args.exact_max_states, 0)
    at_least("--timeout-ms", args.timeout_ms, 1)
    if args.output:
        check_output_file(args.output, "-o")
    if args.save_traces:
        check_output_dir(args.save_traces, "--save-traces")
    if args.diagram:
        check_output_file(args.diagram, "--diagram", DIAGRAM_SUFFIXES)
    if args.write_baseline:
        check_output_file(args.write_baseline, "--write-baseline")
    return values


def _baseline_of(args: argparse.Namespace) -> tuple[Path | None, dict[str, baseline.Entry] | None]:
    """The baseline to compare with (``--baseline``, else the spec's sibling unless the spec is
    transformed or a baseline is written) and its entries; a bad file is a usage error."""
    base_path = args.baseline
    if base_path is None and not (args.no_baseline or args.ablate or args.set_params or args.write_baseline):
        sibling = baseline.default_path(Path(args.spec))
        base_path = sibling if sibling.is_file() else None
    if base_path is None:
        return None, None
    check_input_file(str(base_path), "--baseline")
    try:
        return base_path, baseline.read(base_path)
    except baseline.BaselineError as exc:
        raise UsageError(str(exc)) from None


def _add_baseline_findings(result: Result, spec: Spec, args: argparse.Namespace, base_path: Path | None,
                           base: dict[str, baseline.Entry] | None) -> None:
    """Write the baseline, or add the comparison with it to the findings, or (without one) warn
    about each ``expect:``-accepted counterexample that no baseline pins."""
    if args.write_baseline:
        baseline.write(result, args.write_baseline)
    elif base is not None:
        result.findings.extend(baseline.findings(baseline.compare(result, base, str(base_path)), spec_loc(spec)))
    else:
        for e in baseline.expected_but_unpinned(result):
            result.findings.append(Finding("warning", "unpinned", f"{e.message}: accepted by expect:, but no "
                                           "baseline pins its counterexample (a shorter one would pass "
                                           "unnoticed); write one with --write-baseline", spec_loc(spec),
                                           data={"key": e.key}))


def _draw_diagram(result: Result, spec: Spec, path: Path) -> None:
    from .diagram import draw

    st = result.stats
    scope = (f"exact search to depth {st.get('depth')}" + (" (truncated)" if st.get("truncated") else ""))
    draw(st.get("mode_transitions", {}), {s.name: s.title for s in spec.states}, path,
         f"{spec.name}: mode changes seen in the {scope}")


def render_spec_error(exc: SpecError, fmt: str) -> str:
    """The report of a spec that did not load (exit 2), in ``fmt`` (json, sarif or junit), so
    that a CI step that uploads the report still gets a valid document: every diagnostic is an
    error-level finding, there are no properties."""
    diags = exc.diagnostics
    first = diags[0].file if diags else "<spec>"
    if fmt == "json":
        doc = {
            "schema": SCHEMA_VERSION,
            "spec": {"file": first, "name": None, "version": None, "sha256": None},
            "exit_code": 2, "stats": {"spec_error": True}, "timings": {},
            "findings": [{"severity": "error", "code": d.code, "message": d.message, "file": d.file,
                          "line": d.line, "col": d.col, "details": [d.hint] if d.hint else [], "data": {}}
                         for d in diags],
            "properties": [],
        }
        return json.dumps(doc, indent=2) + "\n"
    if fmt == "sarif":
        codes = sorted({d.code for d in diags})
        return json.dumps({
            "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
            "version": "2.1.0",
            "runs": [{
                "tool": {"driver": {"name": "pss-check", "informationUri": "https://example.invalid/pss-toolkit",
                                    "rules": [{"id": c, "shortDescription": {"text": c}} for c in codes]}},
                "invocations": [{"executionSuccessful": False, "exitCode": 2}],
                "results": [{
                    "ruleId": d.code,
                    "level": "error",
                    "message": {"text": d.message + (f"\nhint: {d.hint}" if d.hint else "")},
                    "locations": [{"physicalLocation": {
                        "artifactLocation": _artifact(d.file),
                        "region": {"startLine": max(d.line, 1), "startColumn": max(d.col, 1)}}}],
                } for d in diags],
            }],
        }, indent=2) + "\n"
    if fmt == "junit":
        body = xml_text(str(exc))
        msg = xml_attr(f"invalid spec: {diags[0].message}" if diags else "invalid spec")
        return ('<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="pss-check" tests="1" failures="0" '
                f'errors="1">\n  <testcase classname={xml_attr(_short(first))} name="spec">'
                f"<error message={msg}>{body}</error></testcase>\n</testsuite>\n")
    raise ValueError(f"no document format {fmt!r}")


def _emit(text: str, output: Path | None) -> None:
    if output:
        write_output(output, text, "-o")
    else:
        sys.stdout.write(text)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
