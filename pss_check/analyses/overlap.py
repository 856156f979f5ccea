"""Analysis ``overlap``: two command writers that hold in one tick and write different values to a channel."""

from __future__ import annotations

from typing import Any

from pss_spec.model import Apply
from pss_spec.printer import show

from ..findings import Finding, fmt_inputs, fmt_state, graph_trace, num, trace_table
from .base import Analysis, Context

__all__ = ["ANALYSIS"]


def _writer(s: Any) -> str:
    """How a command writer is named in an overlap: its output (``y2``) or ``set throttle``."""
    return s.output if isinstance(s, Apply) else f"set {s.target}"


def _verb(s: Any) -> str:
    return f"apply {s.output}" if isinstance(s, Apply) else f"set {s.target}: {show(s.expr)}"


def run(ctx: Context) -> bool:
    """Every overlap the search's collector recorded (witnessed there: never unknown)."""
    g, ab, spec = ctx.g, ctx.ab, ctx.spec
    for (a, b, ch), (node, cls) in sorted(g.overlaps.items()):
        sa, la = g.stmts[a]
        sb, lb = g.stmts[b]
        trace, st, inp = graph_trace(g, ab, node, cls), g.state(node), ab.classes[cls].inputs
        last = trace[-1]
        msg = (f"{la} ({_writer(sa)}) and {lb} ({_writer(sb)}) both hold in one tick and write different "
               f"values to '{ch}'; {lb} wins by the declared order (out {ch}={num(last.outputs[ch])})")
        det = [f"{spec.file}:{sa.loc.line}: {la} {_verb(sa)}",
               f"{spec.file}:{sb.loc.line}: {lb} {_verb(sb)}",
               f"witness inputs: {fmt_inputs(spec, inp)}", f"discrete state: {fmt_state(st)}",
               "tick-by-tick inputs from reset:", *trace_table(spec, trace)]
        ctx.findings.append(Finding("warning", "overlap", msg, sb.loc, det,
                                    {"first": la, "second": lb, "channel": ch, "winner": lb,
                                     "inputs": inp, "state": st, "ticks": len(trace),
                                     "trace": [t.inputs for t in trace], "out": last.outputs[ch]}))
    return False


ANALYSIS = Analysis("overlap", run, "command writers that hold together and disagree")
