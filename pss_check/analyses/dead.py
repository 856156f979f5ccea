"""Analysis ``dead``: statements that can never execute, run only deeper than the search, or run without effect."""

from __future__ import annotations

from pss_spec.model import Apply, Assign

from ..engine.exact import SOURCE
from ..evidence import StmtQuery
from ..findings import Finding, class_trace, trace_table
from ..sources import COMPOSITIONAL, CONE, EXACT, GRAPH
from .base import Analysis, Context

__all__ = ["ANALYSIS"]

#: how a dead statement's finding names the source that excluded it
_HOW = {GRAPH: "", COMPOSITIONAL: " (compositional: its condition is false on every product of the components' "
        "reachable predicate valuations x every input class)",
        CONE: " (its upstream-closed cone, explored exactly, never enables it)",
        EXACT: f" (the {SOURCE} never runs it)"}


def run(ctx: Context) -> bool:
    """Each statement: runs (a note where it was found deeper than the search), never runs, or unknown."""
    g, spec, findings = ctx.g, ctx.spec, ctx.findings
    unknown = False
    for sid, (s, label) in enumerate(g.stmts):
        what = (f"apply {s.output}" if isinstance(s, Apply) else
                f"update {s.target}" if isinstance(s, Assign) else "if")
        d = ctx.src.decide(StmtQuery(sid, label))
        if d.witness is not None and d.decided_by in (CONE, EXACT):
            wit = list(d.witness.classes)
            where = "a cone of its components" if d.decided_by == CONE else f"the {SOURCE}"
            findings.append(Finding("note", "live-code", f"{label}: '{what}' executes (deeper than the exact "
                                    f"search: {len(wit)} ticks, found on {where}, replayed)",
                                    s.loc, ["inputs from reset:", *trace_table(spec, class_trace(ctx.ab, wit))],
                                    {"rule": label, "ticks": len(wit)}))
        if d.proof is not None:
            findings.append(Finding("warning", "dead-code", f"{label}: '{what}' can never execute"
                                    f"{_HOW[d.decided_by or '']}", s.loc,
                                    data={"rule": label, "exact": not g.truncated}))
        elif not d.known:
            unknown = True
            findings.append(Finding("warning", "unknown", f"{label}: '{what}': can it execute? unknown (not run "
                                    "within the exact search's depth, possible in the compositional "
                                    "over-approximation)", s.loc, data={"rule": label}))
        if isinstance(s, Apply) and g.stmt_node[sid] >= 0 and not g.truncated:
            _dead_override(ctx, sid, s, label)
    return unknown


def _dead_override(ctx: Context, sid: int, s: Apply, label: str) -> None:
    """An override that runs but whose every channel is always overwritten later in the tick."""
    from ..engine.explore import tick_step
    g = ctx.g
    o = g.spec.output_by_name[s.output]
    wins = [c for c in (a.target for a in o.assigns) if (c, sid) in g.last_writer]
    if o.assigns and not wins:
        res = tick_step(g, ctx.ab, int(g.stmt_node[sid]), int(g.stmt_cls[sid]))
        winners = sorted({g.stmts[int(res.last_writer[a.target][0])][1] for a in o.assigns
                          if res.last_writer[a.target][0] >= 0})
        ctx.findings.append(Finding("warning", "dead-override",
                                    f"{label}: override {s.output} runs but never takes effect: every channel "
                                    f"it writes is always overwritten later (e.g. by {', '.join(winners)})",
                                    s.loc, data={"output": s.output}))


ANALYSIS = Analysis("dead", run, "dead code, live code deeper than the search, overrides without effect")
