"""``pss-spec [SPEC] [--json]``: validate a spec and print a summary of its model.

Exit codes: 0 valid; 2 invalid spec (diagnostics on stderr, ``file:line:col``), a missing file or
a directory given as SPEC, or bad usage; 4 internal error (:mod:`pss_spec.clitools`).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from . import DEFAULT_SPEC, SpecError, load
from .clitools import OneLineParser, cli_main, exit_codes_epilog
from .model import Apply, Assign, If, Spec, Stmt
from .printer import show

__all__ = ["main", "summary"]


def _stmts(body: tuple[Stmt, ...], indent: str) -> list[str]:
    lines: list[str] = []
    for s in body:
        if isinstance(s, Assign):
            lines.append(f"{indent}{s.target} := {show(s.expr)}")
        elif isinstance(s, Apply):
            lines.append(f"{indent}apply {s.output}")
        elif isinstance(s, If):
            for i, (c, b) in enumerate(s.branches):
                lines.append(f"{indent}{'if' if i == 0 else 'elif'} {show(c)}:")
                lines.extend(_stmts(b, indent + "  "))
            if s.orelse:
                lines.append(f"{indent}else:")
                lines.extend(_stmts(s.orelse, indent + "  "))
    return lines


def summary(spec: Spec) -> str:
    """A human-readable summary: parameters, inputs, states, guards, outputs, rule order."""
    out = [f"{spec.name} {spec.version}  (tick {float(spec.tick_s)} s, sha256 {spec.sha256[:12]})", "", "parameters:"]
    for p in spec.parameters:
        unit = "" if p.unit.dimensionless else f" {p.unit}"
        out.append(f"  {p.name:<14} = {str(p.value) + unit:<14} {p.description}")
    out.append("inputs:")
    for i in spec.inputs:
        rng = f" in [{i.range[0]:g}, {i.range[1]:g}]" if i.range else ""
        out.append(f"  {i.name:<14} {i.type}{rng}")
    out.append("derived:")
    out.extend(f"  {d.name:<14} = {show(d.expr)}  [{d.type}]" for d in spec.derived)
    out.append("states: " + ", ".join(f"{s.name} ({s.title})" for s in spec.states))
    out.append("guards:")
    out.extend(f"  {g.name}: {show(g.expr)}" for g in spec.guards)
    out.append("outputs:")
    for o in spec.outputs:
        sets = ", ".join(f"{a.target} := {show(a.expr)}" for a in o.assigns) or "(pass-through)"
        out.append(f"  {o.name} -> {o.state}: {sets}")
    out.append("rules (in order; later rules overwrite earlier ones):")
    for r in spec.rules:
        out.append(f"  {r.id}: {r.description}")
        out.extend(_stmts(r.body, "    "))
    if spec.properties:
        out.append("properties:")
        out.extend(f"  {p.id} [{p.kind}]: {show(p.expr)}" for p in spec.properties)
    return "\n".join(out)


@cli_main("pss-spec")
def main(argv: Sequence[str] | None = None) -> int:
    ap = OneLineParser(prog="pss-spec", description="Validate a PSS spec and summarise it.",
                       epilog=exit_codes_epilog())
    ap.add_argument("spec", nargs="?", default=str(DEFAULT_SPEC), help="spec file (default: the packaged pss.yaml)")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = ap.parse_args(argv)
    try:
        spec = load(Path(args.spec))  # a Path: a missing file or a folder is an error, never YAML text
    except SpecError as exc:
        print(exc, file=sys.stderr)
        return 2
    if args.json:
        doc = {
            "name": spec.name,
            "version": spec.version,
            "tick_s": float(spec.tick_s),
            "sha256": spec.sha256,
            "parameters": {p.name: {"value": p.value, "unit": str(p.unit)} for p in spec.parameters},
            "inputs": [i.name for i in spec.inputs],
            "states": [s.name for s in spec.states],
            "guards": {g.name: show(g.expr) for g in spec.guards},
            "rules": [r.id for r in spec.rules],
            "properties": [p.id for p in spec.properties],
        }
        print(json.dumps(doc, indent=2))
    else:
        print(summary(spec))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
