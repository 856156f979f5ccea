"""Analysis ``liveness``: reachable states from which the default state can never be reached again; totality."""

from __future__ import annotations

from pss_spec.model import Loc

from ..evidence import ReturnQuery
from ..findings import Finding, class_trace, fmt_inputs, fmt_state, graph_trace, trace_table
from ..sources import Traps
from .base import Analysis, Context

__all__ = ["ANALYSIS"]


def run(ctx: Context) -> bool:
    """Trap states (a witness), return from every state (an exclusion, by the search or the calming
    class), or unknown; then the totality note."""
    spec, ab = ctx.spec, ctx.ab
    z = spec.default_state
    unknown = False
    d = ctx.src.decide(ReturnQuery())
    if d.witness is not None:
        ctx.findings.append(_no_return(ctx, d.witness.data))
    elif d.proof is not None:
        det = []
        calm: int = d.proof.data
        if calm >= 0:
            det = [f"proof (compositional): repeating the input class {fmt_inputs(spec, ab.classes[calm].inputs)} "
                   "drives every component to a fixed state (upstream first; a counter only counting down at its "
                   f"cap leaves it), and their product reports {z}"]
        ctx.findings.append(Finding("note", "no-return", f"{z} is reachable again from every reachable state",
                                    spec.states[0].loc, det, data={"count": 0}))
    else:
        unknown = True
        reason = d.why("exact search truncated and no compositional decomposition")
        ctx.findings.append(Finding("warning", "unknown", f"states from which {z} can never be reached again: "
                                    f"unknown ({reason})", spec.states[0].loc, data={"count": -1}))
    # totality: the sequential semantics is total by construction (no rule applies -> default)
    ctx.findings.append(Finding("note", "totality", f"total by construction: a tick where no rule applies "
                                f"reports the default state {z}", Loc(spec.file, 1, 1)))
    return unknown


def _no_return(ctx: Context, t: Traps) -> Finding:
    """The finding of reachable trap states: reached on a cone (``t.trap_path``) or explored."""
    spec, g = ctx.spec, ctx.g
    z = spec.default_state
    if t.trap_path:
        return Finding("warning", "no-return", f"reachable states from which {z} can never be reached "
                       f"again (compositional: {t.reason} cannot reach a tick of {z} in its component "
                       "graph; reached for real, deeper than the exact search, by the ticks below)",
                       spec.states[0].loc, ["reached by:", *trace_table(spec, class_trace(ctx.ab, t.trap_path))],
                       {"count": -1})
    b = min(t.nodes, key=lambda n: int(g.depth[n]))
    how = "" if not g.truncated else " (compositional: a component state that cannot reach a tick of " \
        f"{z} in its component graph; the example is a real state of the exact search)"
    return Finding("warning", "no-return", f"{len(t.nodes)} reachable states from which "
                   f"{z} can never be reached again{how}", spec.states[0].loc,
                   [f"e.g. {fmt_state(g.state(b))}, reached by:", *trace_table(spec, graph_trace(g, ctx.ab, b))],
                   {"count": len(t.nodes)})


ANALYSIS = Analysis("liveness", run, "return to the default state from every reachable state; totality")
