"""Render a :class:`pss_check.check.Result`: text, JSON (versioned schema), SARIF 2.1.0, JUnit."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pss_spec.quoting import xml_attr, xml_text

from .check import Result

__all__ = ["JSON_SCHEMA", "SCHEMA_VERSION", "render"]

SCHEMA_VERSION = "pss-check/1"
JSON_SCHEMA: dict[str, Any] = json.loads((Path(__file__).parent / "schema.json").read_text())


def _short(file: str) -> str:
    return Path(file).name if "/" in file else file


def text(r: Result, timings: bool = False, verbose: bool = False) -> str:
    """Compiler-style findings, then a verdict table (one line per property) and the finding
    counts, then the summary line. The abstraction's feature expressions (long) only with
    ``verbose``."""
    out = []
    for f in r.findings:
        out.append(f"{_short(f.loc.file)}:{f.loc.line}:{f.loc.col}: {f.severity}[{f.code}]: {f.message}")
        n_features = sum(d.startswith("feature: ") for d in f.details)
        out += [f"    {d}" for d in f.details if d and (verbose or not d.startswith("feature: "))]
        if n_features and not verbose:
            out.append(f"    ({n_features} feature expressions: --verbose)")
    out += verdict_table(r)
    n_err = sum(f.severity == "error" for f in r.findings)
    n_warn = sum(f.severity == "warning" for f in r.findings)
    out.append(f"{_short(r.spec.file)}: {n_err} error(s), {n_warn} warning(s); exit {r.exit_code}")
    if timings:
        out += [f"  time {k}: {v:.3f} s" for k, v in r.timings.items()]
        out.append(f"  time total: {sum(r.timings.values()):.3f} s")
    return "\n".join(out) + "\n"


def verdict_table(r: Result) -> list[str]:
    """One line per property (id, kind, verdict, expect, shortest length) and the finding counts."""
    if not r.verdicts:
        return []
    rows = [("property", "kind", "verdict", "expect", "ticks")]
    rows += [(v.prop.id, v.prop.kind + (" (valid inputs)" if v.prop.assumes_valid_inputs else ""),
              v.verdict + (" (!)" if v.is_error else ""), v.prop.expect or "-",
              str(len(v.trace)) if v.trace else "-") for v in r.verdicts]
    widths = [max(len(row[k]) for row in rows) for k in range(5)]
    out = ["verdicts:"] + ["  " + "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
                           for row in rows]
    counts: dict[str, int] = {}
    for f in r.findings:
        if f.severity in ("error", "warning"):
            counts[f.code] = counts.get(f.code, 0) + 1
    if counts:
        out.append("findings: " + ", ".join(f"{n} {c}" for c, n in sorted(counts.items())))
    return out


def as_json(r: Result) -> dict[str, Any]:
    return {
        "schema": SCHEMA_VERSION,
        "spec": {"file": r.spec.file, "name": r.spec.name, "version": r.spec.version, "sha256": r.spec.sha256},
        "exit_code": r.exit_code,
        "stats": r.stats,
        "timings": r.timings,
        "findings": [{"severity": f.severity, "code": f.code, "message": f.message, "file": f.loc.file,
                      "line": f.loc.line, "col": f.loc.col, "details": f.details,
                      "data": json.loads(json.dumps(f.data, default=str))} for f in r.findings],
        "properties": [{"id": v.prop.id, "kind": v.prop.kind, "verdict": v.verdict, "expect": v.prop.expect,
                        "assume": v.prop.assume, "line": v.prop.loc.line, "tags": v.tags, "replayed": v.replayed,
                        "trace": [{"inputs": t.inputs, "state_before": t.before, "state_after": t.after,
                                   "outputs": t.outputs} for t in v.trace]} for v in r.verdicts],
    }


def sarif(r: Result) -> dict[str, Any]:
    level = {"error": "error", "warning": "warning", "note": "note"}
    codes = sorted({f.code for f in r.findings})
    return {
        "$schema": "https://json.schemastore.org/sarif-2.1.0.json",
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {"name": "pss-check", "informationUri": "https://example.invalid/pss-toolkit",
                                "rules": [{"id": c, "shortDescription": {"text": c}} for c in codes]}},
            "results": [{
                "ruleId": f.code,
                "level": level[f.severity],
                "message": {"text": f.message + ("\n" + "\n".join(f.details) if f.details else "")},
                "locations": [{"physicalLocation": {
                    "artifactLocation": _artifact(f.loc.file),
                    "region": {"startLine": max(f.loc.line, 1), "startColumn": max(f.loc.col, 1)}}}],
            } for f in r.findings],
        }],
    }


def junit(r: Result) -> str:
    cases = []
    n_fail = 0
    for v in r.verdicts:
        body = ""
        if v.is_error:
            n_fail += 1
            body = f"<failure message={xml_attr(v.verdict)}>{xml_text(v.detail)}</failure>"
        elif v.verdict == "unknown":
            body = f"<skipped message={xml_attr('unknown: ' + v.detail)}/>"
        cases.append(f'  <testcase classname={xml_attr(r.spec.name)} name={xml_attr(v.prop.id)}>{body}</testcase>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<testsuite name="pss-check" tests="{len(r.verdicts)}" '
            f'failures="{n_fail}">\n' + "\n".join(cases) + "\n</testsuite>\n")


def render(r: Result, fmt: str, timings: bool = False, verbose: bool = False) -> str:
    if fmt == "text":
        return text(r, timings, verbose)
    if fmt == "json":
        return json.dumps(as_json(r), indent=2, default=str) + "\n"
    if fmt == "sarif":
        return json.dumps(sarif(r), indent=2) + "\n"
    return junit(r)


def _artifact(file: str) -> dict[str, str]:
    """A SARIF artifact location: relative to the working directory (``%SRCROOT%``) when the
    spec lies below it, as code-scanning expects, else the absolute file URI."""
    path = Path(file).resolve()
    try:
        rel = path.relative_to(Path.cwd().resolve())
    except ValueError:
        return {"uri": path.as_uri()}
    return {"uri": rel.as_posix(), "uriBaseId": "%SRCROOT%"}
