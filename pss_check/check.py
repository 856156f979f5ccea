"""Run every analysis on a spec and collect the findings (diagnostics as data)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from pss_spec.model import Apply, Assign, Loc, Spec
from pss_spec.printer import show

from . import limits
from .abstract import Abstraction, Unsupported, abstract
from .exact import SOURCE, ExactGraph, decide_counter, decide_mode, decide_property, decide_stmt
from .explore import Graph, explore
from .props import Tick, Verdict, check_property, replay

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
    loc0 = _spec_loc(spec)
    if "reach" in only:
        findings.append(Finding("note", "reach", f"{g.n_states} reachable discrete states, {g.n_edges} "
                                f"transitions over {len(ab.classes)} input classes ({len(ab.features)} features)"
                                + (" [over-approximate: saturated " + ", ".join(stats["saturated"]) + "]"
                                   if stats["saturated"] else ""), loc0,
                                [f"feature: {f}" for f in ab.feature_text]))

    def overlaps() -> bool:
        _overlaps(g, ab, findings)
        return False

    phases = [("reach", lambda: _modes(g, ab, comp, findings, exact)),
              ("dead", lambda: _dead(g, ab, comp, findings, exact)),
              ("overlap", overlaps),
              ("counters", lambda: _counters(g, ab, comp, findings, exact)),
              ("liveness", lambda: _liveness(g, ab, comp, findings))]
    for name, run in phases:
        unknown |= _phase(timings, name, exact, run if name in only else lambda: False)
    t_resp: list[float] = []
    unknown |= _phase(timings, "properties", exact, lambda: "properties" in only and _properties(
        g, ab, comp, exact, max_states, findings, verdicts, t_resp))
    if t_resp:
        timings["properties"] -= t_resp[0]
        timings["compositional response"] = t_resp[0]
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


def _properties(g: Graph, ab: Abstraction, comp: Any, exact: ExactGraph | None, max_states: int,
                findings: list[Finding], verdicts: list[Verdict], t_resp_out: list[float]) -> bool:
    """Every property's verdict: the exact search within its budget, then the cone or the
    compositional product, then the whole exact graph; True if some verdict stays unknown.
    The cones' time for responses goes to ``t_resp_out`` (when there is any)."""
    spec = g.spec
    unknown = False
    t_resp = 0.0
    for p in spec.properties:
        v2 = None
        if p.kind == "response" and comp is not None and ab.complete and not g.omega_unsound:
            # the cone decides a response (proof, or a replayed shortest counterexample:
            # its shortest over-approximate violation is a lower bound); the exact graph
            # is searched only when the cone leaves it open
            from .compose import response_check
            t3 = time.perf_counter()
            v2 = response_check(ab, comp, p, g.caps, max_states=max_states)
            t_resp += time.perf_counter() - t3
        v = v2 if v2 is not None else check_property(g, ab, p)
        if v.verdict == "unknown" and comp is not None and comp.result.get(p.id) == "holds" \
                and not g.omega_unsound and ab.complete:
            v = Verdict(p, "proved" if p.kind == "invariant" else "unreachable",
                        detail=f"compositional proof: holds on all {comp.product_sigmas} products of the "
                        f"components' state-predicate valuations x all {len(ab.classes)} input classes "
                        f"(components {comp.components}, {comp.component_states} states)",
                        tags=["compositional"])
        if v.verdict == "unknown" and p.kind == "response" and comp is not None:
            v.detail += "; compositional: " + "; ".join(comp.response_log.get(p.id, []))
        if v.verdict == "unknown" and exact is not None:
            v = _exact_verdict(exact, p, v)
        verdicts.append(v)
        unknown |= v.verdict == "unknown"
        findings.append(_property_finding(spec, p, v))
    if t_resp:
        t_resp_out.append(t_resp)
    return unknown


def _exact_verdict(exact: ExactGraph, p: Any, v: Verdict) -> Verdict:
    """The whole exact graph's verdict of a property the fast path left unknown (or ``v``, told why not)."""
    got = decide_property(exact, p)
    if got is None:
        v.detail += f"; {SOURCE}: {_undecided(exact)}"
        return v
    exact.decided.append(f"property {p.id}")
    return got


def _undecided(exact: ExactGraph) -> str:
    if exact.reason:
        return exact.reason
    if exact.unsound:
        return f"no proof: the saturation of {', '.join(exact.unsound)} is unsound"
    return "undecided (the response monitor's product ran past the budget, or the counterexample does not replay)"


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


def _modes(g: Graph, ab: Abstraction, comp: Any, findings: list[Finding], exact: ExactGraph | None = None) -> bool:
    from .reach import mode_by_cone, modes
    spec = g.spec
    unknown = False
    entered = []
    for st, (status, e) in zip(spec.states, [modes(g, comp)[spec.modes.index(s.name)] for s in spec.states],
                               strict=True):
        if status == "entered":
            ticks = int(g.depth[g.src[e]]) + 1 if e >= 0 else 0
            entered.append(f"{st.name} (first after {ticks} ticks)")
        elif status == "never":
            src = "exact search" if not g.truncated else "compositional over-approximation: no product sigma x class"
            findings.append(Finding("warning", "never-entered", f"operational state {st.name} "
                                    f"({st.title}) is never entered ({src})", st.loc,
                                    data={"state": st.name, "exact": not g.truncated}))
        elif (wit := mode_by_cone(ab, comp, spec.modes.index(st.name))):
            entered.append(f"{st.name} (first after at most {len(wit)} ticks, found on a cone, replayed)")
        elif exact is not None and (got := decide_mode(exact, spec.modes.index(st.name))) is not None:
            exact.decided.append(f"mode {st.name}")
            if got[0] == "entered":
                entered.append(f"{st.name} (first after {len(got[1])} ticks, found on the {SOURCE}, replayed)")
            else:
                findings.append(Finding("warning", "never-entered", f"operational state {st.name} ({st.title}) "
                                        f"is never entered ({SOURCE})", st.loc, data={"state": st.name,
                                                                                     "exact": True}))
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


def _dead(g: Graph, ab: Abstraction, comp: Any, findings: list[Finding], exact: ExactGraph | None = None) -> bool:
    from .reach import dead_code
    spec = g.spec
    status = dead_code(ab, g, comp)
    unknown = False
    for sid, (s, label) in enumerate(g.stmts):
        what = (f"apply {s.output}" if isinstance(s, Apply) else
                f"update {s.target}" if isinstance(s, Assign) else "if")
        st, src, wit = status[sid]
        if st == "unknown" and exact is not None and (got := decide_stmt(exact, sid)) is not None:
            exact.decided.append(label)
            st, src, wit = got[0], "packed", got[1]
        if st == "live" and src in ("cone", "packed"):
            where = "a cone of its components" if src == "cone" else f"the {SOURCE}"
            findings.append(Finding("note", "live-code", f"{label}: '{what}' executes (deeper than the exact "
                                    f"search: {len(wit)} ticks, found on {where}, replayed)",
                                    _stmt_loc(s), ["inputs from reset:", *trace_table(
                                        spec, replay(spec, [dict(ab.classes[c].inputs) for c in wit]))],
                                    {"rule": label, "ticks": len(wit)}))
        if st == "dead":
            how = {"exact": "", "compositional": " (compositional: its condition is false on every product of "
                   "the components' reachable predicate valuations x every input class)",
                   "cone": " (its upstream-closed cone, explored exactly, never enables it)",
                   "packed": f" (the {SOURCE} never runs it)"}[src]
            findings.append(Finding("warning", "dead-code", f"{label}: '{what}' can never execute{how}",
                                    _stmt_loc(s), data={"rule": label, "exact": not g.truncated}))
        elif st == "unknown":
            unknown = True
            findings.append(Finding("warning", "unknown", f"{label}: '{what}': can it execute? unknown (not run "
                                    "within the exact search's depth, possible in the compositional "
                                    "over-approximation)", _stmt_loc(s), data={"rule": label}))
        if isinstance(s, Apply) and g.stmt_node[sid] >= 0 and not g.truncated:
            o = spec.output_by_name[s.output]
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
    return unknown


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


def _counters(g: Graph, ab: Abstraction, comp: Any, findings: list[Finding], exact: ExactGraph | None = None) -> bool:
    from .reach import REPLAY_TICKS, counters
    spec = g.spec
    unknown = False
    bounded = []
    for r in counters(ab, g, comp):
        var = spec.variable_by_name[r.counter]
        if r.verdict == "unbounded":
            pre = replay(spec, [dict(ab.classes[c].inputs) for c in r.prefix])
            det = [f"input pattern ({r.source} graph): the {len(r.prefix)} ticks below from reset, then repeat "
                   f"the {len(r.cycle)}-tick cycle forever:", *trace_table(spec, pre),
                   *[f"  repeat: {fmt_inputs(spec, ab.classes[c].inputs)}" for c in r.cycle],
                   f"replayed from reset through the generated Shield for {REPLAY_TICKS} ticks: {r.counter} = "
                   f"{r.values[-1]} (after ticks 50/100/150/200: "
                   f"{', '.join(str(r.values[k - 1]) for k in (50, 100, 150, 200) if k <= len(r.values))})"]
            cap = g.caps.get(r.counter)
            findings.append(Finding("warning", "unbounded-counter",
                                    f"counter {r.counter} can grow without bound (a cycle of ticks increments it "
                                    f"forever; replayed: {r.values[-1]} after {REPLAY_TICKS} ticks)"
                                    + (f"; exploration saturates it at {cap} (= '{cap} or more'), verdicts "
                                       f"through those states are tagged saturated:{r.counter}" if cap else ""),
                                    var.loc, det,
                                    {"counter": r.counter, "cap": cap, "unbounded": True, "source": r.source,
                                     "pattern": [ab.classes[c].inputs for c in r.cycle],
                                     "prefix": [ab.classes[c].inputs for c in r.prefix],
                                     "replayed": r.values[-1]}))
        elif r.verdict == "bounded":
            bounded.append(f"{r.counter} <= {r.bound}" + (f" ({r.reason})" if r.reason else ""))
        elif exact is not None and (got := decide_counter(exact, r.counter)) is not None:
            exact.decided.append(f"counter {r.counter}")
            bounded.append(f"{r.counter} <= {got[0]} ({got[1] or SOURCE})")
        else:
            unknown = True
            findings.append(Finding("warning", "unknown", f"counter {r.counter}: bounded? unknown ({r.reason})",
                                    var.loc, data={"counter": r.counter}))
    if bounded:
        src = "exact graph" if not g.truncated else "component graphs / upstream-closed cones"
        findings.append(Finding("note", "bounded-counters", f"bounded counters ({src}): " + ", ".join(bounded),
                                _spec_loc(spec), data={"bounded": bounded}))
    return unknown


def _liveness(g: Graph, ab: Abstraction, comp: Any, findings: list[Finding]) -> bool:
    from .reach import liveness
    spec = g.spec
    lr = liveness(ab, g, comp)
    z = spec.default_state
    unknown = False
    if lr.verdict == "traps" and lr.trap_path:
        trace = replay(spec, [dict(ab.classes[c].inputs) for c in lr.trap_path])
        findings.append(Finding("warning", "no-return", f"reachable states from which {z} can never be reached "
                                f"again (compositional: {lr.reason} cannot reach a tick of {z} in its component "
                                "graph; reached for real, deeper than the exact search, by the ticks below)",
                                spec.states[0].loc, ["reached by:", *trace_table(spec, trace)], {"count": -1}))
    elif lr.verdict == "traps":
        b = min(lr.traps, key=lambda n: int(g.depth[n]))
        trace = _trace_of(g, ab, b)
        how = "" if not g.truncated else " (compositional: a component state that cannot reach a tick of " \
            f"{z} in its component graph; the example is a real state of the exact search)"
        findings.append(Finding("warning", "no-return", f"{len(lr.traps)} reachable states from which "
                                f"{z} can never be reached again{how}", spec.states[0].loc,
                                [f"e.g. {fmt_state(g.state(b))}, reached by:", *trace_table(spec, trace)],
                                {"count": len(lr.traps)}))
    elif lr.verdict == "all-return":
        det = []
        if lr.calm_class >= 0:
            calm = fmt_inputs(spec, ab.classes[lr.calm_class].inputs)
            det = [f"proof (compositional): repeating the input class {calm} "
                   "drives every component to a fixed state (upstream first; a counter only counting down at its "
                   f"cap leaves it), and their product reports {z}"]
        findings.append(Finding("note", "no-return", f"{z} is reachable again from every reachable state",
                                spec.states[0].loc, det, data={"count": 0}))
    else:
        unknown = True
        findings.append(Finding("warning", "unknown", f"states from which {z} can never be reached again: "
                                f"unknown ({lr.reason})", spec.states[0].loc, data={"count": -1}))
    # totality: the sequential semantics is total by construction (no rule applies -> default)
    findings.append(Finding("note", "totality", f"total by construction: a tick where no rule applies "
                            f"reports the default state {z}", Loc(spec.file, 1, 1)))
    return unknown
