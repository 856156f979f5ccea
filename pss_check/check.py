"""Run every analysis on a spec and collect the findings (diagnostics as data)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from pss_spec.model import Apply, Assign, Loc, Spec
from pss_spec.printer import show

from . import limits
from .abstract import Abstraction, Unsupported, abstract
from .evidence import CounterQuery, ModeQuery, PropertyQuery, ReturnQuery, StmtQuery
from .exact import SOURCE, ExactGraph
from .explore import Graph, explore
from .props import Tick, Verdict, replay
from .sources import COMPOSITIONAL, CONE, EXACT, GRAPH, CounterBound, CounterPattern, Sources, Traps, sources_for

__all__ = ["ANALYSES", "Finding", "Result", "run_check"]

ANALYSES = ("reach", "overlap", "dead", "counters", "liveness", "properties")


@dataclass
class Finding:
    severity: str  # error | warning | note
    code: str
    message: str
    loc: Loc
    details: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def sort_key(self) -> tuple[int, int, str]:
        return (self.loc.line, self.loc.col, self.code)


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


def _spec_loc(spec: Spec) -> Loc:
    return Loc(spec.file, 1, 1)


def fmt_inputs(spec: Spec, inp: dict[str, Any]) -> str:
    parts = []
    for i in spec.inputs:
        v = inp[i.name]
        u = "" if i.type.unit.dimensionless else f" {i.type.unit}"
        parts.append(f"{i.name}={_num(v)}{u}")
    return ", ".join(parts)


def _num(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def fmt_state(st: dict[str, Any]) -> str:
    return ", ".join(f"{k}={_num(v)}" for k, v in st.items())


def trace_table(spec: Spec, trace: list[Tick]) -> list[str]:
    """Tick-by-tick table: inputs, discrete state after the tick, outputs and mode."""
    rows = []
    for i, t in enumerate(trace):
        changed = {k: v for k, v in t.after.items() if t.before.get(k) != v}
        outs = ", ".join(f"{c}={_num(t.outputs[c])}" for c in spec.commands)
        rows.append(f"  tick {i + 1}: inputs[{fmt_inputs(spec, t.inputs)}]")
        rows.append(f"          -> mode={t.outputs['mode']} out[{outs}] state changes[{fmt_state(changed)}]")
    return rows


def _witness(g: Graph, ab: Abstraction, node: int, cls: int) -> tuple[list[Tick], dict[str, Any], dict[str, Any]]:
    steps = [*g.path(node), (node, cls)]
    trace = replay(g.spec, [dict(ab.classes[c].inputs) for _n, c in steps])
    return trace, g.state(node), ab.classes[cls].inputs


def run_check(spec: Spec, only: tuple[str, ...] = ANALYSES, max_states: int = limits.RUN_CHECK_MAX_STATES,
              timeout_ms: int = limits.TIMEOUT_MS, exact_max_states: int = limits.EXACT_MAX_STATES) -> Result:
    """Every analysis of ``only`` on ``spec``: the exact search within ``max_states``, the
    compositional over-approximation beyond it, and, for what both leave unknown, the whole
    exact graph within ``exact_max_states`` (:mod:`pss_check.exact`; 0: never)."""
    timings: dict[str, float] = {}
    findings: list[Finding] = []
    verdicts: list[Verdict] = []
    unknown = False
    t = time.perf_counter()
    props = [e for p in spec.properties for e in ((p.expr, p.trigger) if p.trigger is not None else (p.expr,))]
    try:
        ab = abstract(spec, props, timeout_ms)
    except Unsupported as exc:
        findings.append(Finding("warning", "unsupported", f"exact abstraction not possible: {exc}", _spec_loc(spec)))
        return Result(spec, findings, [], {}, timings, True)
    timings["abstraction"] = time.perf_counter() - t
    if not ab.complete or ab.problems:
        unknown = True
        findings.append(Finding("warning", "unknown", "input-class enumeration incomplete (solver unknown)",
                                _spec_loc(spec), list(ab.problems)))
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
        unknown = True
        findings.append(Finding("warning", "unknown", "saturation changed a branch decision for "
                                + ", ".join(g.omega_unsound), _spec_loc(spec)))
    stats: dict[str, Any] = {"classes": len(ab.classes), "features": len(ab.features), "states": g.n_states,
                             "transitions": g.n_edges, "sigmas": g.n_sigmas, "caps": dict(g.caps),
                             "depth": int(g.depth.max()), "saturated": {v: g.caps[v] for v, om in
                                                                     g.omega_nodes.items() if len(om)},
                             "truncated": g.truncated}
    from .diagram import mode_transitions

    stats["mode_transitions"] = mode_transitions(g)
    # the exact fallback: the whole graph, explored only if an analysis below is left unknown
    exact = ExactGraph(ab, max_states=exact_max_states) \
        if g.truncated and ab.complete and not ab.problems and exact_max_states > 0 else None
    src = sources_for(g, ab, comp, exact, max_states)
    if "reach" in only:
        findings.append(Finding("note", "reach", f"{g.n_states} reachable discrete states, {g.n_edges} "
                                f"transitions over {len(ab.classes)} input classes ({len(ab.features)} features)"
                                + (" [over-approximate: saturated " + ", ".join(stats["saturated"]) + "]"
                                   if stats["saturated"] else ""), _spec_loc(spec),
                                [f"feature: {f}" for f in ab.feature_text]))

    def overlaps() -> bool:
        _overlaps(g, ab, findings)
        return False

    phases = [("reach", lambda: _modes(g, ab, src, findings)),
              ("dead", lambda: _dead(g, ab, src, findings)),
              ("overlap", overlaps),
              ("counters", lambda: _counters(g, ab, src, findings)),
              ("liveness", lambda: _liveness(g, ab, src, findings))]
    for name, run in phases:
        unknown |= _phase(timings, name, exact, run if name in only else lambda: False)
    t_resp = src.cone_seconds
    unknown |= _phase(timings, "properties", exact, lambda: "properties" in only and _properties(
        g, src, findings, verdicts))
    if (t_resp := src.cone_seconds - t_resp):
        timings["properties"] -= t_resp
        timings["compositional response"] = t_resp
    if exact is not None and exact.ran:
        _exact_note(exact, findings, stats, timings)
    findings.sort(key=Finding.sort_key)
    return Result(spec, findings, verdicts, stats, timings, unknown)


def _truncated(g: Graph, comp: Any, max_states: int) -> Finding:
    return Finding("warning", "truncated", f"exact exploration stopped at {g.n_states} states "
                   f"(--max-states {max_states}, complete to depth {int(g.depth.max()) - 1}): "
                   "refutations below are shortest; proofs come from the compositional "
                   "over-approximation; dead code, modes, counters and liveness combine the "
                   "exact witnesses with the compositional over-approximation",
                   _spec_loc(g.spec),
                   [f"components: {comp.components}", f"component states: {comp.component_states}",
                    f"product sigmas: {comp.product_sigmas}"] + ([comp.reason] if comp.reason else []))


def _phase(timings: dict[str, float], name: str, exact: ExactGraph | None, run: Any) -> bool:
    """Run one analysis; its time, less the exact graph's (reported on its own)."""
    t, e0 = time.perf_counter(), exact.seconds if exact is not None else 0.0
    out = bool(run())
    timings[name] = time.perf_counter() - t - ((exact.seconds - e0) if exact is not None else 0.0)
    return out


def _exact_note(exact: ExactGraph, findings: list[Finding], stats: dict[str, Any],
                timings: dict[str, float]) -> None:
    r = exact.res
    what = ", ".join(exact.decided) if exact.decided else "nothing"
    msg = (f"{SOURCE} explored the whole graph where the exact search's budget left a verdict unknown; it "
           f"decided: {what}" if r is not None else f"{SOURCE} not used: {exact.reason}")
    findings.append(Finding("note", "exact", msg, _spec_loc(exact.ab.spec), [exact.summary()],
                            {"decided": list(exact.decided), "complete": r is not None}))
    stats["exact"] = {"states": r.n_states, "transitions": r.n_transitions, "depth": r.depth,
                      "caps": dict(r.caps)} if r is not None else {"reason": exact.reason}
    timings["exact"] = exact.seconds


def _properties(g: Graph, src: Sources, findings: list[Finding], verdicts: list[Verdict]) -> bool:
    """Every property's verdict (:func:`pss_check.evidence.decide` on a :class:`PropertyQuery`):
    the response cone, the exact search within its budget, the compositional product, the whole
    exact graph; True if some verdict stays unknown (its detail then says why, source by source)."""
    spec = g.spec
    unknown = False
    for p in spec.properties:
        d = src.decide(PropertyQuery(p))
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
        verdicts.append(v)
        unknown |= v.verdict == "unknown"
        findings.append(_property_finding(spec, p, v))
    return unknown








def _property_finding(spec: Spec, p: Any, v: Verdict) -> Finding:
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


def _stmt_loc(s: Any) -> Loc:
    return s.loc  # type: ignore[no-any-return]


def _trace_of(g: Graph, ab: Abstraction, node: int, cls: int | None = None) -> list[Tick]:
    steps = [*g.path(node)] + ([(node, cls)] if cls is not None else [])
    return replay(g.spec, [dict(ab.classes[c].inputs) for _n, c in steps])


def _modes(g: Graph, ab: Abstraction, src: Sources, findings: list[Finding]) -> bool:
    """Operational states entered (witnessed) or never entered (excluded): :class:`ModeQuery`."""
    spec = g.spec
    unknown = False
    entered = []
    for st in spec.states:
        d = src.decide(ModeQuery(spec.modes.index(st.name), st.name))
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


#: how a dead statement's finding names the source that excluded it
_DEAD_HOW = {GRAPH: "", COMPOSITIONAL: " (compositional: its condition is false on every product of the components' "
             "reachable predicate valuations x every input class)",
             CONE: " (its upstream-closed cone, explored exactly, never enables it)",
             EXACT: f" (the {SOURCE} never runs it)"}


def _dead(g: Graph, ab: Abstraction, src: Sources, findings: list[Finding]) -> bool:
    """Statements that run (witnessed deeper than the search: a note), never run or unknown
    (:class:`StmtQuery`); overrides that run without effect (the search's last writers)."""
    spec = g.spec
    unknown = False
    for sid, (s, label) in enumerate(g.stmts):
        what = (f"apply {s.output}" if isinstance(s, Apply) else
                f"update {s.target}" if isinstance(s, Assign) else "if")
        d = src.decide(StmtQuery(sid, label))
        if d.witness is not None and d.decided_by in (CONE, EXACT):
            wit = list(d.witness.classes)
            where = "a cone of its components" if d.decided_by == CONE else f"the {SOURCE}"
            findings.append(Finding("note", "live-code", f"{label}: '{what}' executes (deeper than the exact "
                                    f"search: {len(wit)} ticks, found on {where}, replayed)",
                                    _stmt_loc(s), ["inputs from reset:", *trace_table(
                                        spec, replay(spec, [dict(ab.classes[c].inputs) for c in wit]))],
                                    {"rule": label, "ticks": len(wit)}))
        if d.proof is not None:
            findings.append(Finding("warning", "dead-code", f"{label}: '{what}' can never execute"
                                    f"{_DEAD_HOW[d.decided_by or '']}", _stmt_loc(s),
                                    data={"rule": label, "exact": not g.truncated}))
        elif not d.known:
            unknown = True
            findings.append(Finding("warning", "unknown", f"{label}: '{what}': can it execute? unknown (not run "
                                    "within the exact search's depth, possible in the compositional "
                                    "over-approximation)", _stmt_loc(s), data={"rule": label}))
        if isinstance(s, Apply) and g.stmt_node[sid] >= 0 and not g.truncated:
            _dead_override(g, ab, sid, s, label, findings)
    return unknown


def _dead_override(g: Graph, ab: Abstraction, sid: int, s: Apply, label: str, findings: list[Finding]) -> None:
    """An override that runs but whose every channel is always overwritten later in the tick."""
    o = g.spec.output_by_name[s.output]
    wins = [c for c in (a.target for a in o.assigns) if (c, sid) in g.last_writer]
    if o.assigns and not wins:
        from .explore import tick_step
        res = tick_step(g, ab, int(g.stmt_node[sid]), int(g.stmt_cls[sid]))
        winners = sorted({g.stmts[int(res.last_writer[a.target][0])][1] for a in o.assigns
                          if res.last_writer[a.target][0] >= 0})
        findings.append(Finding("warning", "dead-override",
                                f"{label}: override {s.output} runs but never takes effect: every channel "
                                f"it writes is always overwritten later (e.g. by {', '.join(winners)})",
                                _stmt_loc(s), data={"output": s.output}))


def _writer(s: Any) -> str:
    """How a command writer is named in an overlap: its output (``y2``) or ``set throttle``."""
    return s.output if isinstance(s, Apply) else f"set {s.target}"


def _verb(s: Any) -> str:
    return f"apply {s.output}" if isinstance(s, Apply) else f"set {s.target}: {show(s.expr)}"


def _overlaps(g: Graph, ab: Abstraction, findings: list[Finding]) -> None:
    spec = g.spec
    for (a, b, ch), (node, cls) in sorted(g.overlaps.items()):
        sa, la = g.stmts[a]
        sb, lb = g.stmts[b]
        trace, st, inp = _witness(g, ab, node, cls)
        last = trace[-1]
        wa, wb = _writer(sa), _writer(sb)
        msg = (f"{la} ({wa}) and {lb} ({wb}) both hold in one tick and write different "
               f"values to '{ch}'; {lb} wins by the declared order (out {ch}={_num(last.outputs[ch])})")
        det = [f"{spec.file}:{sa.loc.line}: {la} {_verb(sa)}",
               f"{spec.file}:{sb.loc.line}: {lb} {_verb(sb)}",
               f"witness inputs: {fmt_inputs(spec, inp)}", f"discrete state: {fmt_state(st)}",
               "tick-by-tick inputs from reset:", *trace_table(spec, trace)]
        findings.append(Finding("warning", "overlap", msg, sb.loc, det,
                                {"first": la, "second": lb, "channel": ch, "winner": lb,
                                 "inputs": inp, "state": st, "ticks": len(trace),
                                 "trace": [t.inputs for t in trace], "out": last.outputs[ch]}))


def _counters(g: Graph, ab: Abstraction, src: Sources, findings: list[Finding]) -> bool:
    """Counters bounded (excluded growth) or unbounded (a replayed growing pattern): :class:`CounterQuery`."""
    from .reach import REPLAY_TICKS
    spec = g.spec
    unknown = False
    bounded = []
    for var in spec.variables:
        if var.kind != "counter":
            continue
        d = src.decide(CounterQuery(var.name))
        if d.witness is not None:
            pat: CounterPattern = d.witness.data
            findings.append(_unbounded(g, ab, var, pat, REPLAY_TICKS))
        elif d.proof is not None:
            b: CounterBound = d.proof.data
            if d.decided_by == EXACT:
                bounded.append(f"{var.name} <= {b.bound} ({b.reason or SOURCE})")
            else:
                bounded.append(f"{var.name} <= {b.bound}" + (f" ({b.reason})" if b.reason else ""))
        else:
            unknown = True
            reason = d.notes[-1][1].text if d.notes else "the exact search is truncated and no decomposition"
            findings.append(Finding("warning", "unknown", f"counter {var.name}: bounded? unknown ({reason})",
                                    var.loc, data={"counter": var.name}))
    if bounded:
        what = "exact graph" if not g.truncated else "component graphs / upstream-closed cones"
        findings.append(Finding("note", "bounded-counters", f"bounded counters ({what}): " + ", ".join(bounded),
                                _spec_loc(spec), data={"bounded": bounded}))
    return unknown


def _unbounded(g: Graph, ab: Abstraction, var: Any, r: CounterPattern, replay_ticks: int) -> Finding:
    """The finding of a counter that grows on the replayed input pattern ``r``."""
    spec = g.spec
    pre = replay(spec, [dict(ab.classes[c].inputs) for c in r.prefix])
    det = [f"input pattern ({r.source} graph): the {len(r.prefix)} ticks below from reset, then repeat "
           f"the {len(r.cycle)}-tick cycle forever:", *trace_table(spec, pre),
           *[f"  repeat: {fmt_inputs(spec, ab.classes[c].inputs)}" for c in r.cycle],
           f"replayed from reset through the generated Shield for {replay_ticks} ticks: {var.name} = "
           f"{r.values[-1]} (after ticks 50/100/150/200: "
           f"{', '.join(str(r.values[k - 1]) for k in (50, 100, 150, 200) if k <= len(r.values))})"]
    cap = g.caps.get(var.name)
    return Finding("warning", "unbounded-counter",
                   f"counter {var.name} can grow without bound (a cycle of ticks increments it "
                   f"forever; replayed: {r.values[-1]} after {replay_ticks} ticks)"
                   + (f"; exploration saturates it at {cap} (= '{cap} or more'), verdicts "
                      f"through those states are tagged saturated:{var.name}" if cap else ""),
                   var.loc, det,
                   {"counter": var.name, "cap": cap, "unbounded": True, "source": r.source,
                    "pattern": [ab.classes[c].inputs for c in r.cycle],
                    "prefix": [ab.classes[c].inputs for c in r.prefix],
                    "replayed": r.values[-1]})


def _liveness(g: Graph, ab: Abstraction, src: Sources, findings: list[Finding]) -> bool:
    """States from which the default state never returns (:class:`ReturnQuery`), and totality."""
    spec = g.spec
    z = spec.default_state
    unknown = False
    d = src.decide(ReturnQuery())
    if d.witness is not None:
        findings.append(_no_return(g, ab, d.witness.data))
    elif d.proof is not None:
        det = []
        calm: int = d.proof.data
        if calm >= 0:
            det = [f"proof (compositional): repeating the input class {fmt_inputs(spec, ab.classes[calm].inputs)} "
                   "drives every component to a fixed state (upstream first; a counter only counting down at its "
                   f"cap leaves it), and their product reports {z}"]
        findings.append(Finding("note", "no-return", f"{z} is reachable again from every reachable state",
                                spec.states[0].loc, det, data={"count": 0}))
    else:
        unknown = True
        reason = d.notes[0][1].text if d.notes else "exact search truncated and no compositional decomposition"
        findings.append(Finding("warning", "unknown", f"states from which {z} can never be reached again: "
                                f"unknown ({reason})", spec.states[0].loc, data={"count": -1}))
    # totality: the sequential semantics is total by construction (no rule applies -> default)
    findings.append(Finding("note", "totality", f"total by construction: a tick where no rule applies "
                            f"reports the default state {z}", Loc(spec.file, 1, 1)))
    return unknown


def _no_return(g: Graph, ab: Abstraction, t: Traps) -> Finding:
    """The finding of reachable trap states: reached on a cone (``t.trap_path``) or explored."""
    spec = g.spec
    z = spec.default_state
    if t.trap_path:
        trace = replay(spec, [dict(ab.classes[c].inputs) for c in t.trap_path])
        return Finding("warning", "no-return", f"reachable states from which {z} can never be reached "
                       f"again (compositional: {t.reason} cannot reach a tick of {z} in its component "
                       "graph; reached for real, deeper than the exact search, by the ticks below)",
                       spec.states[0].loc, ["reached by:", *trace_table(spec, trace)], {"count": -1})
    b = min(t.nodes, key=lambda n: int(g.depth[n]))
    trace = _trace_of(g, ab, b)
    how = "" if not g.truncated else " (compositional: a component state that cannot reach a tick of " \
        f"{z} in its component graph; the example is a real state of the exact search)"
    return Finding("warning", "no-return", f"{len(t.nodes)} reachable states from which "
                   f"{z} can never be reached again{how}", spec.states[0].loc,
                   [f"e.g. {fmt_state(g.state(b))}, reached by:", *trace_table(spec, trace)],
                   {"count": len(t.nodes)})
