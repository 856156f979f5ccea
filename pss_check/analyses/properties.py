"""Analysis ``properties``: each property of the spec proved, refuted (with a replayed shortest trace) or unknown."""

from __future__ import annotations

from typing import Any

from pss_spec.model import Spec

from ..evidence import PropertyQuery
from ..findings import Finding, trace_table
from ..props import Verdict
from ..sources import GRAPH
from .base import Analysis, Context

__all__ = ["ANALYSIS"]


def run(ctx: Context) -> bool:
    """Every property's verdict (a :class:`PropertyQuery`: the response cone, the search, the
    compositional product, the whole exact graph); an unknown one says why, source by source.
    The response cones' time is reported as ``compositional response``."""
    unknown = False
    t0 = ctx.src.cone_seconds
    for p in ctx.spec.properties:
        d = ctx.src.decide(PropertyQuery(p))
        answer = d.witness or d.proof
        if answer is not None:
            v: Verdict = answer.data
        else:
            base = d.note_of(GRAPH)
            assert base is not None  # the search always says why it left a property open
            v = base.data
            for name, n in d.notes:
                if name != GRAPH:
                    v.detail += "; " + n.text
        ctx.verdicts.append(v)
        unknown |= v.verdict == "unknown"
        ctx.findings.append(_finding(ctx.spec, p, v))
    if (t_resp := ctx.src.cone_seconds - t0):
        ctx.side_timings["compositional response"] = t_resp
    return unknown


def _finding(spec: Spec, p: Any, v: Verdict) -> Finding:
    sev = "error" if v.is_error else "note"
    exp = f" (expected {p.expect})" if p.expect else ""
    assume = " [assumes valid inputs: no fail-safe tick]" if p.assumes_valid_inputs else ""
    msg = f"property {p.id} ({p.kind}) {v.verdict}{exp}{assume}"
    if p.description:
        msg += f": {p.description}"
    det = [v.detail] + ([f"tags: {', '.join(v.tags)}"] if v.tags else []) + trace_table(spec, v.trace)
    return Finding(sev if v.verdict != "unknown" else "warning", "property", msg, p.loc, det,
                   {"id": p.id, "verdict": v.verdict, "expect": p.expect, "assume": p.assume, "ticks": len(v.trace),
                    "tags": v.tags})


ANALYSIS = Analysis("properties", run, "the spec's invariants, reachable properties and bounded responses")
