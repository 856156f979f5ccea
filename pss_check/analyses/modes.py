"""Analysis ``reach``: the size of the explored graph, and the operational states entered or never entered."""

from __future__ import annotations

from ..engine.exact import SOURCE
from ..evidence import ModeQuery
from ..findings import Finding, spec_loc
from ..sources import CONE, EXACT, GRAPH
from .base import Analysis, Context

__all__ = ["ANALYSIS"]


def _reach_note(ctx: Context) -> Finding:
    g, ab, sat = ctx.g, ctx.ab, ctx.stats["saturated"]
    return Finding("note", "reach", f"{g.n_states} reachable discrete states, {g.n_edges} "
                   f"transitions over {len(ab.classes)} input classes ({len(ab.features)} features)"
                   + (" [over-approximate: saturated " + ", ".join(sat) + "]" if sat else ""), spec_loc(ctx.spec),
                   [f"feature: {f}" for f in ab.feature_text])


def run(ctx: Context) -> bool:
    """Each operational state: entered (a witness), never entered (an exclusion) or unknown."""
    spec, g, findings = ctx.spec, ctx.g, ctx.findings
    findings.append(_reach_note(ctx))
    unknown = False
    entered = []
    for st in spec.states:
        d = ctx.src.decide(ModeQuery(spec.modes.index(st.name), st.name))
        if d.witness is not None:
            if d.decided_by == GRAPH:
                entered.append(f"{st.name} (first after {d.witness.data} ticks)")
            elif d.decided_by == CONE:
                entered.append(f"{st.name} (first after at most {len(d.witness.classes)} ticks, found on a cone, "
                               "replayed)")
            else:
                entered.append(f"{st.name} (first after {len(d.witness.classes)} ticks, found on the {SOURCE}, "
                               "replayed)")
        elif d.proof is not None:
            how = {GRAPH: "exact search", EXACT: SOURCE}.get(
                d.decided_by or "", "compositional over-approximation: no product sigma x class")
            findings.append(Finding("warning", "never-entered", f"operational state {st.name} "
                                    f"({st.title}) is never entered ({how})", st.loc,
                                    data={"state": st.name, "exact": d.decided_by == EXACT or not g.truncated}))
        else:
            unknown = True
            findings.append(Finding("warning", "unknown", f"operational state {st.name}: entered? unknown (not "
                                    "entered within the exact search's depth, possible in the compositional "
                                    "over-approximation)", st.loc, data={"state": st.name}))
    if entered:
        findings.append(Finding("note", "entered", "operational states entered (witnessed by the exact search): "
                                + ", ".join(entered), spec.states[0].loc,
                                data={"states": [e.split(" ")[0] for e in entered]}))
    return unknown


ANALYSIS = Analysis("reach", run, "reachable states and transitions; operational states entered or never entered")
