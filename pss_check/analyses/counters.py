"""Analysis ``counters``: counters bounded, or growing without bound on a replayed input pattern."""

from __future__ import annotations

from typing import Any

from .. import limits
from ..engine.exact import SOURCE
from ..evidence import CounterQuery
from ..findings import Finding, class_trace, fmt_inputs, spec_loc, trace_table
from ..sources import EXACT, CounterBound, CounterPattern
from .base import Analysis, Context

__all__ = ["ANALYSIS"]


def run(ctx: Context) -> bool:
    """Each counter: unbounded (a witness), bounded (an exclusion, with its bound) or unknown."""
    spec, g = ctx.spec, ctx.g
    unknown = False
    bounded = []
    for var in spec.variables:
        if var.kind != "counter":
            continue
        d = ctx.src.decide(CounterQuery(var.name))
        if d.witness is not None:
            ctx.findings.append(_unbounded(ctx, var, d.witness.data))
        elif d.proof is not None:
            b: CounterBound = d.proof.data
            if d.decided_by == EXACT:
                bounded.append(f"{var.name} <= {b.bound} ({b.reason or SOURCE})")
            else:
                bounded.append(f"{var.name} <= {b.bound}" + (f" ({b.reason})" if b.reason else ""))
        else:
            unknown = True
            reason = d.why("the exact search is truncated and no decomposition")
            ctx.findings.append(Finding("warning", "unknown", f"counter {var.name}: bounded? unknown ({reason})",
                                        var.loc, data={"counter": var.name}))
    if bounded:
        what = "exact graph" if not g.truncated else "component graphs / upstream-closed cones"
        ctx.findings.append(Finding("note", "bounded-counters", f"bounded counters ({what}): " + ", ".join(bounded),
                                    spec_loc(spec), data={"bounded": bounded}))
    return unknown


def _unbounded(ctx: Context, var: Any, r: CounterPattern) -> Finding:
    """The finding of a counter that grows on the replayed input pattern ``r``."""
    spec, ab, ticks = ctx.spec, ctx.ab, limits.REPLAY_TICKS
    det = [f"input pattern ({r.source} graph): the {len(r.prefix)} ticks below from reset, then repeat "
           f"the {len(r.cycle)}-tick cycle forever:", *trace_table(spec, class_trace(ab, r.prefix)),
           *[f"  repeat: {fmt_inputs(spec, ab.classes[c].inputs)}" for c in r.cycle],
           f"replayed from reset through the generated Shield for {ticks} ticks: {var.name} = "
           f"{r.values[-1]} (after ticks 50/100/150/200: "
           f"{', '.join(str(r.values[k - 1]) for k in (50, 100, 150, 200) if k <= len(r.values))})"]
    cap = ctx.g.caps.get(var.name)
    return Finding("warning", "unbounded-counter",
                   f"counter {var.name} can grow without bound (a cycle of ticks increments it "
                   f"forever; replayed: {r.values[-1]} after {ticks} ticks)"
                   + (f"; exploration saturates it at {cap} (= '{cap} or more'), verdicts "
                      f"through those states are tagged saturated:{var.name}" if cap else ""),
                   var.loc, det,
                   {"counter": var.name, "cap": cap, "unbounded": True, "source": r.source,
                    "pattern": [ab.classes[c].inputs for c in r.cycle],
                    "prefix": [ab.classes[c].inputs for c in r.prefix],
                    "replayed": r.values[-1]})


ANALYSIS = Analysis("counters", run, "counters bounded or growing without bound")
