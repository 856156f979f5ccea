"""Run every analysis on a spec and collect the findings (diagnostics as data): the driver.

:func:`run_check` builds what the analyses share — the input abstraction, the budgeted exact
search, the compositional product where the search is truncated, the lazy whole exact graph, and
the sources of evidence over them (:mod:`pss_check.sources`) — then runs the registry of
:mod:`pss_check.analyses`, timing each analysis less the exact graph's time (reported on its own).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from pss_spec.model import Spec

from . import limits
from .analyses import ANALYSES, REGISTRY, Analysis, Context
from .compose import Compositional
from .engine.abstract import Abstraction, Unsupported, abstract
from .engine.exact import SOURCE, ExactGraph
from .engine.explore import Graph, explore
from .findings import Finding, spec_loc
from .props import Verdict
from .sources import sources_for

__all__ = ["ANALYSES", "Result", "run_check"]


@dataclass
class Result:
    spec: Spec
    findings: list[Finding]
    verdicts: list[Verdict]
    stats: dict[str, Any]
    timings: dict[str, float]
    unknown: bool

    @property
    def exit_code(self) -> int:
        if any(f.severity == "error" for f in self.findings):
            return 1
        if self.unknown:
            return 3
        return 0


def run_check(spec: Spec, only: tuple[str, ...] = ANALYSES, max_states: int = limits.RUN_CHECK_MAX_STATES,
              timeout_ms: int = limits.TIMEOUT_MS, exact_max_states: int = limits.EXACT_MAX_STATES) -> Result:
    """Every analysis of ``only`` on ``spec``: the exact search within ``max_states``, the
    compositional over-approximation beyond it, and, for what both leave unknown, the whole
    exact graph within ``exact_max_states`` (:mod:`pss_check.engine.exact`; 0: never)."""
    timings: dict[str, float] = {}
    findings: list[Finding] = []
    t = time.perf_counter()
    props = [e for p in spec.properties for e in ((p.expr, p.trigger) if p.trigger is not None else (p.expr,))]
    try:
        ab = abstract(spec, props, timeout_ms)
    except Unsupported as exc:
        findings.append(Finding("warning", "unsupported", f"exact abstraction not possible: {exc}", spec_loc(spec)))
        return Result(spec, findings, [], {}, timings, True)
    timings["abstraction"] = time.perf_counter() - t
    unknown = not ab.complete or bool(ab.problems)
    if unknown:
        findings.append(Finding("warning", "unknown", "input-class enumeration incomplete (solver unknown)",
                                spec_loc(spec), list(ab.problems)))
    g, comp = _search(ab, max_states, timings, findings)
    unknown |= bool(g.omega_unsound)
    # the exact fallback: the whole graph, explored only if an analysis below is left unknown
    exact = ExactGraph(ab, max_states=exact_max_states) \
        if g.truncated and ab.complete and not ab.problems and exact_max_states > 0 else None
    ctx = Context(spec, ab, g, sources_for(g, ab, comp, exact, max_states), _stats(g, ab), findings)
    for a in REGISTRY:
        unknown |= _phase(ctx, a, a.name in only, timings, exact)
    if exact is not None and exact.ran:
        _exact_note(exact, findings, ctx.stats, timings)
    findings.sort(key=Finding.sort_key)
    return Result(spec, findings, ctx.verdicts, ctx.stats, timings, unknown)


def _search(ab: Abstraction, max_states: int, timings: dict[str, float], findings: list[Finding]
            ) -> tuple[Graph, Compositional | None]:
    """The budgeted exact search, and the compositional product where it is truncated."""
    spec = ab.spec
    t = time.perf_counter()
    eprops: list[tuple[str, Any]] = []
    for p in spec.properties:
        eprops.append((p.id, p.expr))
        if p.trigger is not None:
            eprops.append((p.id + "/trigger", p.trigger))
    g = explore(ab, eprops, max_states=max_states)
    timings["exploration"] = time.perf_counter() - t
    comp = None
    if g.truncated:
        t2 = time.perf_counter()
        from .compose import compositional
        comp = compositional(ab, eprops, g.caps)
        timings["compositional"] = time.perf_counter() - t2
        findings.append(_truncated(g, comp, max_states))
    if g.omega_unsound:
        findings.append(Finding("warning", "unknown", "saturation changed a branch decision for "
                                + ", ".join(g.omega_unsound), spec_loc(spec)))
    return g, comp


def _stats(g: Graph, ab: Abstraction) -> dict[str, Any]:
    from .diagram import mode_transitions
    return {"classes": len(ab.classes), "features": len(ab.features), "states": g.n_states,
            "transitions": g.n_edges, "sigmas": g.n_sigmas, "caps": dict(g.caps), "depth": int(g.depth.max()),
            "saturated": {v: g.caps[v] for v, om in g.omega_nodes.items() if len(om)}, "truncated": g.truncated,
            "mode_transitions": mode_transitions(g)}


def _truncated(g: Graph, comp: Compositional, max_states: int) -> Finding:
    return Finding("warning", "truncated", f"exact exploration stopped at {g.n_states} states "
                   f"(--max-states {max_states}, complete to depth {int(g.depth.max()) - 1}): "
                   "refutations below are shortest; proofs come from the compositional "
                   "over-approximation; dead code, modes, counters and liveness combine the "
                   "exact witnesses with the compositional over-approximation",
                   spec_loc(g.spec),
                   [f"components: {comp.components}", f"component states: {comp.component_states}",
                    f"product sigmas: {comp.product_sigmas}"] + ([comp.reason] if comp.reason else []))


def _phase(ctx: Context, a: Analysis, selected: bool, timings: dict[str, float], exact: ExactGraph | None) -> bool:
    """Run one analysis (if ``selected``; timed either way); its time, less the exact graph's
    (reported on its own) and less its side timings (reported under their own keys, after it)."""
    t, e0 = time.perf_counter(), exact.seconds if exact is not None else 0.0
    ctx.side_timings = {}
    out = bool(a.run(ctx)) if selected else False
    timings[a.name] = time.perf_counter() - t - ((exact.seconds - e0) if exact is not None else 0.0)
    for k, v in ctx.side_timings.items():
        timings[a.name] -= v
        timings[k] = v
    return out


def _exact_note(exact: ExactGraph, findings: list[Finding], stats: dict[str, Any],
                timings: dict[str, float]) -> None:
    r = exact.res
    what = ", ".join(exact.decided) if exact.decided else "nothing"
    msg = (f"{SOURCE} explored the whole graph where the exact search's budget left a verdict unknown; it "
           f"decided: {what}" if r is not None else f"{SOURCE} not used: {exact.reason}")
    findings.append(Finding("note", "exact", msg, spec_loc(exact.ab.spec), [exact.summary()],
                            {"decided": list(exact.decided), "complete": r is not None}))
    stats["exact"] = {"states": r.n_states, "transitions": r.n_transitions, "depth": r.depth,
                      "caps": dict(r.caps)} if r is not None else {"reason": exact.reason}
    timings["exact"] = exact.seconds
