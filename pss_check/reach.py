"""Reachability analyses (issue 4 section 3) that stay sound when the exact BFS is truncated.

Two sound sources are combined:

* the exact BFS (:class:`pss_check.explore.Graph`) **witnesses**: every statement that ran, mode
  reported, counter value reached or state that returned to the default mode in the explored
  part is real (with its shortest trace from reset);
* the compositional decomposition (:class:`pss_check.compose.Compositional`) **over-approximates**:
  a statement whose pc is false on every product sigma x class is dead, a mode no product sigma
  x class reports is never entered, a component state that cannot reach (in its component
  graph) a state compatible with a default-mode tick is a trap for every real state projecting
  onto it.

Unbounded counters: a cycle of ticks that increments the counter at its cap (ω) in the exact or
a component graph gives an input pattern; the pattern is replayed from reset through the
**generated** Shield (``pss_codegen.build(spec).Shield``) for :data:`REPLAY_TICKS` ticks, and the
counter is reported unbounded only if it really grows linearly there.

Return to the default mode from *every* reachable state (a must-property: over-approximate paths
prove nothing) is proved by a *calming class*: an input class c such that, component by component
in topological order with the upstream components at their own fixed points, every state of the
component graph reaches one fixed state under c repeated (a cycle that only counts a counter down
while it sits at its cap is spurious: the real counter decreases strictly), and the product of the
fixed states reports the default mode under c. Real states project onto component states, so from
each of them, repeating c reaches the default mode.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np

from . import limits
from .abstract import Abstraction
from .compose import CompositionContext
from .explore import Graph

__all__ = ["REPLAY_TICKS", "CounterResult", "LiveResult", "counters", "dead_code", "liveness", "modes",
           "shield_replay_counter"]

#: ticks of the generated-Shield replay of an unbounded-counter pattern
REPLAY_TICKS = limits.REPLAY_TICKS


def dead_code(ab: Abstraction, g: Graph, comp: Any) -> list[tuple[str, str, list[int]]]:
    """Statement id -> (status, source, witness classes): "live" (the exact search ran it, or a
    replayed run of its upstream-closed cone), "dead" (the exact search is complete, its pc is
    false on every product sigma, or on the exact cone), or "unknown"."""
    out: list[tuple[str, str, list[int]]] = []
    for sid in range(len(g.stmts)):
        if g.stmt_node[sid] >= 0:
            out.append(("live", "exact", []))
        elif not g.truncated:
            out.append(("dead", "exact", []))
        elif comp is not None and len(comp.stmt_possible) and not comp.stmt_possible[sid]:
            out.append(("dead", "compositional", []))
        elif comp is not None and comp.ctx is not None:
            st, cls = stmt_by_cone(ab, comp, sid)
            out.append((st, "cone", cls))
        else:
            out.append(("unknown", "", []))
    return out


def modes(g: Graph, comp: Any) -> list[tuple[str, int]]:
    """Mode index -> ("entered", first edge) | ("never", -1) | ("unknown", -1)."""
    out: list[tuple[str, int]] = []
    for m in range(len(g.spec.modes)):
        if g.modes_seen[m]:
            e = np.nonzero(g.mode == m)[0]
            out.append(("entered", int(e[np.argmin(g.depth[g.src[e]])]) if len(e) else -1))
        elif not g.truncated or (comp is not None and len(comp.mode_possible) and not comp.mode_possible[m]):
            out.append(("never", -1))
        else:
            out.append(("unknown", -1))
    return out


def mode_by_cone(ab: Abstraction, comp: Any, m: int) -> list[int]:
    """Classes from reset whose last tick reports mode m (an Apply of one of m's outputs found
    on a cone, replayed), or []."""
    from pss_spec.model import Apply
    spec = ab.spec
    if comp is None or comp.ctx is None:
        return []
    name = spec.modes[m]
    whole = closed_cone(ab, comp, set(range(len(comp.ctx.comps))))
    if whole is not None and whole.modes_seen[m]:
        e = np.nonzero(whole.mode == m)[0]
        if len(e):
            e0 = int(e[np.argmin(whole.depth[whole.src[e]])])
            cls = [c for _n, c in whole.path(int(whole.src[e0]))] + [int(whole.cls[e0])]
            res = run_classes(ab, cls)
            if res is not None and int(res.mode[0]) == m:
                return cls
    g0 = comp.ctx.graphs[0]
    for sid, (s, _l) in enumerate(g0.stmts):
        if isinstance(s, Apply) and spec.output_by_name[s.output].state == name:
            st, cls = stmt_by_cone(ab, comp, sid)
            if st == "live":
                res = run_classes(ab, cls)
                if res is not None and int(res.mode[0]) == m:
                    return cls
    return []


@dataclass
class CounterResult:
    counter: str
    verdict: str                    # unbounded | bounded | unknown
    source: str = ""                # exact | component
    bound: int = -1                 # bounded: an upper bound (the largest value the graph holds)
    prefix: list[int] = field(default_factory=list)   # classes from reset to the cycle
    cycle: list[int] = field(default_factory=list)    # classes of the cycle (repeated)
    values: list[int] = field(default_factory=list)   # the counter after each replayed tick
    reason: str = ""


def shield_replay_counter(spec: Any, ab: Abstraction, var: str, prefix: list[int], cycle: list[int],
                          ticks: int = REPLAY_TICKS) -> list[int]:
    """Replay prefix + cycle repeated (``ticks`` ticks in all) from reset through the generated
    Shield; the counter's value after each tick."""
    import pss_codegen
    sh = pss_codegen.build(spec).Shield()
    seq = list(prefix)
    while len(seq) < ticks:
        seq += cycle
    vals = []
    for c in seq[:ticks]:
        sh.step(dict(ab.classes[c].inputs))
        vals.append(int(sh.snapshot()[var]))
    return vals


def _grows(vals: list[int], n_prefix: int, period: int) -> bool:
    """The counter increases by at least 1 per repetition of the cycle, every repetition."""
    marks = vals[n_prefix - 1::period] if n_prefix else [0, *vals[period - 1::period]]
    return len(marks) >= 3 and all(b > a for a, b in itertools.pairwise(marks)) and \
        vals[-1] >= len(marks) - 1


def _cycle_of(cg: Graph, v: str) -> tuple[list[int], list[int]]:
    """A reachable cycle of ticks that increments v at its cap and never leaves the cap (so
    never resets it): (classes from reset to the cycle, classes of the cycle), or ([], [])."""
    j = cg.var_names.index(v)
    cap = cg.caps[v]
    inc = cg.inc_at_omega.get(v, np.zeros(0, dtype=np.int64))
    inc = inc[cg.dst[inc] >= 0] if len(inc) else inc
    if not len(inc):
        return [], []
    at = np.nonzero((cg.dst >= 0) & (cg.codes[cg.src, j] == cap) & (cg.codes[np.maximum(cg.dst, 0), j] == cap))[0]
    dg: nx.DiGraph = nx.DiGraph()
    for e in at.tolist():
        dg.add_edge(int(cg.src[e]), int(cg.dst[e]), cls=int(cg.cls[e]))
    for e in inc.tolist():
        a, b = int(cg.src[e]), int(cg.dst[e])
        try:
            back = nx.shortest_path(dg, b, a)
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            continue
        classes = [int(cg.cls[e])] + [dg[x][y]["cls"] for x, y in itertools.pairwise(back)]
        return [c for _n, c in cg.path(a)], classes
    return [], []


def counters(ab: Abstraction, g: Graph, comp: Any) -> list[CounterResult]:
    spec = ab.spec
    out: list[CounterResult] = []
    ctx = comp.ctx if comp is not None else None
    for var in spec.variables:
        if var.kind != "counter":
            continue
        v = var.name
        j = g.var_names.index(v)
        graphs: list[tuple[str, Graph]] = []
        if not g.truncated:
            graphs.append(("exact", g))
        elif ctx is not None:
            ci = ctx.comp_of[v]
            graphs.append(("component", ctx.graphs[ci]))
            graphs.append(("exact", g))
        res = CounterResult(v, "unknown", reason="the exact search is truncated and no decomposition")
        for src, cg in graphs:
            om = cg.omega_nodes.get(v, np.zeros(0, dtype=np.int64))
            if cg.truncated:  # a truncated graph only witnesses (an incrementing cycle, replayed)
                prefix, cyc = _cycle_of(cg, v) if len(om) else ([], [])
                if cyc:
                    vals = shield_replay_counter(spec, ab, v, prefix, cyc)
                    if _grows(vals, len(prefix), len(cyc)):
                        res = CounterResult(v, "unbounded", src, prefix=prefix, cycle=cyc, values=vals)
                        break
                continue
            if not len(om):
                bound = int(max(cg.decode(v, int(c)) for c in np.unique(cg.codes[:, j])))
                res = CounterResult(v, "bounded", src, bound=bound)
                break
            prefix, cyc = _cycle_of(cg, v)
            if not cyc:
                if src == "exact":  # complete graph: every run increments it at the cap finitely often
                    res = CounterResult(v, "bounded", src, bound=cg.caps[v],
                                        reason=f"reaches the cap {cg.caps[v]}, no cycle of ticks increments it there")
                    break
                res = CounterResult(v, "unknown", src, bound=cg.caps[v],
                                    reason=f"reaches its cap {cg.caps[v]} without an incrementing cycle")
                continue
            vals = shield_replay_counter(spec, ab, v, prefix, cyc)
            if _grows(vals, len(prefix), len(cyc)):
                res = CounterResult(v, "unbounded", src, prefix=prefix, cycle=cyc, values=vals)
                break
            res = CounterResult(v, "unknown", src, prefix=prefix, cycle=cyc, values=vals,
                                reason="the incrementing cycle of the over-approximation does not replay")
        if res.verdict == "unknown" and ctx is not None and len(ctx.graphs[ctx.comp_of[v]].keys) <= 5_000:
            cone = _counter_cone(ab, comp, v)
            if cone is not None:
                if not len(cone.omega_nodes.get(v, [])):
                    res = CounterResult(v, "bounded", "cone", bound=int(max(
                        cone.decode(v, int(c)) for c in np.unique(cone.codes[:, j]))))
                else:
                    prefix, cyc = _cycle_of(cone, v)
                    vals = shield_replay_counter(spec, ab, v, prefix, cyc) if cyc else []
                    if cyc and _grows(vals, len(prefix), len(cyc)):
                        res = CounterResult(v, "unbounded", "cone", prefix=prefix, cycle=cyc, values=vals)
        out.append(res)
    return out


def _counter_cone(ab: Abstraction, comp: Any, v: str, max_cap: int = limits.MAX_CAP) -> Graph | None:
    """The upstream-closed cone of v's component (exact projection), its cap doubled while v
    reaches the cap without an incrementing cycle (as :func:`pss_check.explore.explore` does)."""
    ctx = comp.ctx
    caps = dict(ctx.caps)
    while True:
        cg = closed_cone(ab, comp, {ctx.comp_of[v]}, caps)
        if cg is None or not len(cg.omega_nodes.get(v, [])) or _cycle_of(cg, v)[1] or caps[v] * 2 > max_cap:
            return cg
        caps[v] *= 2


@dataclass
class LiveResult:
    verdict: str                   # all-return | traps | unknown
    traps: list[int] = field(default_factory=list)    # exact nodes proved traps (real, reachable)
    n_ok: int = 0                  # exact nodes that reach the default mode in the explored graph
    calm_class: int = -1           # all-return: repeating this class reaches the default mode
    trap_path: list[int] = field(default_factory=list)  # traps found on a cone: classes from reset
    reason: str = ""


def _exact_ok(g: Graph) -> np.ndarray:
    spec = g.spec
    z = spec.modes.index(spec.default_state)
    n = g.n_states
    ok = np.zeros(n, dtype=bool)
    valid = g.dst >= 0
    dg: nx.DiGraph = nx.DiGraph()
    seeds = np.unique(g.src[g.mode == z])
    ok[seeds] = True
    src, dst = g.src[valid], g.dst[valid]
    order = np.argsort(dst, kind="stable")
    ds = dst[order]
    starts = np.searchsorted(ds, np.arange(n + 1))
    frontier = seeds
    del dg
    while len(frontier):
        idx = np.concatenate([order[starts[x]:starts[x + 1]] for x in frontier.tolist()]) \
            if len(frontier) < 2000 else order[np.isin(ds, frontier)]
        pre = np.unique(src[idx])
        pre = pre[~ok[pre]]
        ok[pre] = True
        frontier = pre
    return ok


def _component_traps(comp: Any) -> list[np.ndarray]:
    """Component -> component state -> it cannot reach (in its component graph) a state whose
    row is compatible with a default-mode tick (sound: then no real state projecting onto it
    ever reports the default mode again)."""
    ctx = comp.ctx
    out = []
    for ci, cg in enumerate(ctx.graphs):
        good = comp.default_rows[ci][ctx.row_of[ci]]
        ok = good.copy()
        valid = cg.dst >= 0
        src, dst = cg.src[valid], cg.dst[valid]
        while True:
            new = np.zeros_like(ok)
            new[src[ok[dst]]] = True
            new &= ~ok
            if not new.any():
                break
            ok |= new
        out.append(~ok)
    return out


def liveness(ab: Abstraction, g: Graph, comp: Any, max_classes: int = limits.LIVENESS_MAX_CLASSES) -> LiveResult:
    if not g.truncated:
        ok = _exact_ok(g)
        bad = np.nonzero(~ok)[0]
        return LiveResult("traps" if len(bad) else "all-return", bad.tolist(), int(ok.sum()))
    if comp is None or comp.ctx is None or not len(comp.default_rows):
        return LiveResult("unknown", n_ok=-1, reason="exact search truncated and no compositional decomposition")
    ctx = comp.ctx
    traps = _component_traps(comp)
    if not any(t.any() for t in traps):
        c = _calming_class(ab, comp, max_classes)
        if c >= 0:
            return LiveResult("all-return", n_ok=-1, calm_class=c)
    ok = _exact_ok(g)
    real: list[int] = []
    for ci, tr in enumerate(traps):
        if not tr.any():
            continue
        cg = ctx.graphs[ci]
        cols = [g.var_names.index(v) for v in ctx.comps[ci]]
        bad_keys = {tuple(r) for r in cg.codes[tr][:, cols].tolist()}
        cand = np.nonzero(~ok)[0]
        real += [int(n) for n, r in zip(cand.tolist(), g.codes[cand][:, cols].tolist(), strict=True)
                 if tuple(r) in bad_keys]
    if real:
        return LiveResult("traps", sorted(set(real)), int(ok.sum()))
    for ci, tr in enumerate(traps):
        if not tr.any():
            continue
        cone = closed_cone(ab, comp, {ci})
        if cone is None:
            continue
        cg = ctx.graphs[ci]
        members = ctx.comps[ci]
        cols = [cone.var_names.index(v) for v in members]
        bad_keys = {tuple(r) for r in cg.codes[tr][:, cols].tolist()}
        hit = [n for n, r in enumerate(cone.codes[:, cols].tolist()) if tuple(r) in bad_keys]
        if not hit:
            continue
        n0 = min(hit, key=lambda n: int(cone.depth[n]))
        classes = [c for _n, c in cone.path(n0)]
        res = run_classes(ab, classes)
        if res is not None:
            proj = tuple(_encode(cg, v, res.post[v][0].item()) for v in members)
            if proj in bad_keys:
                return LiveResult("traps", n_ok=int(ok.sum()), trap_path=classes,
                                  reason=f"component {members} state {dict(zip(members, proj, strict=True))}")
    return LiveResult("unknown", n_ok=int(ok.sum()),
                      reason=f"{int(ok.sum())} of the {g.n_states} explored states reach "
                      f"{g.spec.default_state} in the explored graph; "
                      + ("a component has trap states, but no explored state projects onto one"
                         if any(t.any() for t in traps) else
                         f"no component state is a trap, and no calming input class among the first {max_classes}"))


def _calming_class(ab: Abstraction, comp: Any, max_classes: int) -> int:
    ctx = comp.ctx
    eng = ctx.eng
    spec = ab.spec
    vars_: list[str] = ctx.var_names
    init = ctx.init
    z = spec.modes.index(spec.default_state)
    # candidates: classes reporting the default mode from reset
    env0 = {v: np.array([init[v]]) for v in vars_}
    memo0 = eng.evaluate(eng.sigma_bits(env0, 1))
    mode0 = eng.mode_of(memo0, 1)[0]
    cands = np.nonzero(mode0 == z)[0][:max_classes].tolist()
    for c in cands:
        if _calms(ab, comp, int(c), 0, {}, {}):
            return int(c)
    return -1


def _calms(ab: Abstraction, comp: Any, c: int, ci: int, fixed: dict[str, Any],
           memo: dict[tuple[Any, ...], list[dict[str, Any]] | None]) -> bool:
    """Components ci.. reach fixed states under class c (for every combination of the upstream
    fixed states), and every combination of fixed states reports the default mode under c."""
    ctx = comp.ctx
    comps: list[list[str]] = ctx.comps
    if ci == len(comps):
        eng = ctx.eng
        env = {v: np.array([fixed.get(v, ctx.init[v])]) for v in ctx.var_names}
        m = eng.evaluate(eng.sigma_bits(env, 1))
        return int(eng.mode_of(m, 1)[0, c]) == ab.spec.modes.index(ab.spec.default_state)
    anc = [v for a in ctx.ancestors[ci] for v in comps[a]]
    key = (ci, *[fixed[v] for v in anc])
    if key not in memo:
        memo[key] = _component_fixed(ab, comp, ci, comps[ci], c, fixed)
    sinks = memo[key]
    if sinks is None:
        return False
    return all(_calms(ab, comp, c, ci + 1, {**fixed, **f}, memo) for f in sinks)


#: a component state (its members' codes), and an edge of its graph under one class: (pre, post, the
#: counter that a count-down from its cap reaches again at the cap, or "")
_CState = tuple[int, ...]
_CEdge = tuple[_CState, _CState, str]


def _component_fixed(ab: Abstraction, comp: Any, ci: int, members: list[str], c: int,
                     fixed: dict[str, Any]) -> list[dict[str, Any]] | None:
    """The fixed states (self-loops only) that every state of component ci reaches under class c
    repeated, its upstream components held at their fixed states (``fixed``); None if some
    run may cycle among other states (a cycle that only counts a counter down at its cap is
    spurious)."""
    cg: Graph = comp.ctx.graphs[ci]
    explored = _component_runs(comp.ctx, cg, members, c, fixed)
    if explored is None:
        return None
    return _terminal_fixed_states(cg, members, *explored)


def _component_runs(ctx: CompositionContext, cg: Graph, members: list[str], c: int, fixed: dict[str, Any]
                    ) -> tuple[dict[_CState, int], list[_CEdge]] | None:
    """The graph of component states reached under class c repeated, from every state of the
    component graph ``cg``: (state -> discovery index, edges); None where the saturation is not exact."""
    cols = [cg.var_names.index(v) for v in members]
    start = {tuple(r) for r in cg.codes[:, cols].tolist()}
    seen: dict[_CState, int] = {}
    todo = sorted(start)
    edges: list[_CEdge] = []
    while todo:
        batch = [t for t in todo if t not in seen]
        todo = []
        if not batch:
            break
        for t in batch:
            seen[t] = len(seen)
        branches = _batch_branches(ctx, cg, members, c, fixed, batch)
        if branches is None:
            return None
        for r, t in enumerate(batch):
            for dst, tag in branches[r]:
                edges.append((t, dst, tag))
                if dst not in seen:
                    todo.append(dst)
    return seen, edges


def _batch_branches(ctx: CompositionContext, cg: Graph, members: list[str], c: int, fixed: dict[str, Any],
                    batch: list[_CState]) -> list[list[tuple[_CState, str]]] | None:
    """Per component state of ``batch``: its successors under class c (the other variables at
    ``fixed`` or reset), saturated at the caps; None where the saturation is not exact."""
    eng = ctx.eng
    init = ctx.init
    caps: dict[str, int] = ctx.caps
    n = len(batch)
    arr = np.array(batch, dtype=np.int64).reshape(n, len(members))
    env = {v: np.array([fixed.get(v, init[v])] * n) for v in ctx.var_names}
    for k, v in enumerate(members):
        env[v] = np.array([cg.decode(v, int(x)) for x in arr[:, k]])
    memo = eng.evaluate(eng.sigma_bits(env, n))
    lc = eng.leaf_codes(memo, n)[:, c, :]
    post = eng.successors(env, lc)
    branches: list[list[tuple[_CState, str]]] = []
    for r in range(n):
        vals = []
        for v in members:
            x = post[v][r]
            if v in caps:
                x = min(int(x), caps[v])
            vals.append(x)
        branches.append([(tuple(_encode(cg, v, x) for v, x in zip(members, vals, strict=True)), "")])
    for v in members:
        if v in caps and not _count_down_branches(eng, cg, members, v, caps[v], env, lc, post, branches):
            return None
    return branches


def _count_down_branches(eng: Any, cg: Graph, members: list[str], v: str, cap: int, env: dict[str, np.ndarray],
                         lc: np.ndarray, post: dict[str, np.ndarray], branches: list[list[tuple[_CState, str]]]
                         ) -> bool:
    """Where counter ``v`` sits at its cap ("cap or more"): stepped again from ``cap + 1``; where
    that comes down by one more, every value up to the cap is a successor too (added to
    ``branches``, the one at the cap tagged ``v``). False where the two runs differ otherwise (the
    saturation is not exact)."""
    at = [r for r in range(len(branches)) if int(env[v][r]) == cap]
    if not at:
        return True
    sub = {k: a[at] for k, a in env.items()}
    sub[v] = sub[v] + 1
    p2 = eng.successors(sub, lc[at])[v]
    k = members.index(v)
    for i, r in enumerate(at):
        p1 = int(post[v][r])
        q = int(p2[i])
        if q == p1:
            continue
        if q != p1 + 1:
            return False
        if p1 < cap:  # counting down from "cap or more": every value p1+1 .. cap too
            base = list(branches[r][0][0])
            for val in range(p1 + 1, cap + 1):
                b2 = list(base)
                b2[k] = _encode(cg, v, val)
                branches[r].append((tuple(b2), v if val == cap else ""))
    return True


def _terminal_fixed_states(cg: Graph, members: list[str], seen: dict[_CState, int], edges: list[_CEdge]
                           ) -> list[dict[str, Any]] | None:
    """The fixed states of the explored component graph, decoded, if they are its only terminal
    strongly connected components once spurious cycles (every edge counts some counter down at its
    cap) are set aside; else None."""
    dg: nx.DiGraph = nx.DiGraph()
    dg.add_nodes_from(seen)
    for a, b, tag in edges:
        if dg.has_edge(a, b):
            dg[a][b]["tags"].add(tag)
        else:
            dg.add_edge(a, b, tags={tag})
    sinks = [s for s in dg if set(dg.successors(s)) == {s}]
    if not sinks:
        return None
    for f in sinks:
        dg.remove_edge(f, f)
    for scc in nx.strongly_connected_components(dg):
        sub = dg.subgraph(scc)
        if sub.number_of_edges() == 0:
            continue
        # spurious iff every edge inside only counts some counter down while it sits at its cap
        tags = [d["tags"] for _a, _b, d in sub.edges(data=True)]
        common = set.intersection(*tags) - {""}
        if not common or any("" in t for t in tags):
            return None
    # every run ends in a sink: the sinks are the only terminal SCCs, other cycles are spurious
    return [{v: cg.decode(v, int(x)) for v, x in zip(members, f, strict=True)} for f in sinks]


def _encode(cg: Graph, v: str, x: Any) -> int:
    dom = cg.domains[v]
    if isinstance(x, (bool, np.bool_)) or (dom and isinstance(dom[0], bool)):
        return int(bool(x))
    if dom and isinstance(dom[0], int) and not isinstance(dom[0], bool):
        return int(x)
    return int(np.argmin(np.abs(np.asarray(dom, dtype=float) - float(x))))


def closed_cone(ab: Abstraction, comp: Any, comp_ids: set[int], caps: dict[str, int] | None = None,
                max_states: int = limits.CONE_MAX_STATES) -> Graph | None:
    """The components ``comp_ids`` and all their upstream components explored *jointly* (the
    other variables at reset: nothing in the cone reads them). An upstream-closed set of
    components depends on the inputs only, so this graph is the exact projection of the real
    system onto the cone's variables (up to the counters' saturation, which over-approximates).
    None when the cone is the whole state or too large."""
    from .explore import _explore
    ctx = comp.ctx
    closed = set(comp_ids)
    for c in comp_ids:
        closed |= set(ctx.ancestors[c])
    if float(np.prod([float(len(ctx.graphs[c].keys)) for c in closed])) > max_states:
        return None
    caps = dict(ctx.caps if caps is None else caps)
    key = (tuple(sorted(closed)), tuple(sorted(caps.items())))
    cache = ctx.cones
    if key not in cache:
        members = {v for c in closed for v in ctx.comps[c]}
        others = [v for v in ctx.var_names if v not in members]
        cg = _explore(ab, [], max_states, caps, limits.CHUNK_ROWS, False,
                      free={v: [ctx.init[v]] for v in others} if others else None)
        cache[key] = None if cg.truncated or cg.omega_unsound else cg
    out: Graph | None = cache[key]
    return out


def free_cone(ab: Abstraction, comp: Any, comp_ids: set[int], max_alts: int = limits.FREE_MAX_ALTS,
              max_states: int = limits.CONE_MAX_STATES) -> Graph | None:
    """Like :func:`closed_cone`, but the *source* components (no upstream component) of the
    closure are free: every tick any representative of their own exploration (one per
    predicate valuation). An over-approximation of the cone's projection (sound for "never");
    its paths prove something only once replayed from reset."""
    from .explore import _explore
    ctx = comp.ctx
    closed = set(comp_ids)
    for c in comp_ids:
        closed |= set(ctx.ancestors[c])
    srcs = {c for c in closed if not ctx.ancestors[c]}
    joint = closed - srcs or closed
    free_c = sorted(closed - joint)
    key = ("free", tuple(sorted(joint)))
    cache = ctx.cones
    if key not in cache:
        reps = ctx.reps
        n_alt = int(np.prod([len(reps[c]) for c in free_c])) if free_c else 1
        if n_alt > max_alts or len(joint) == len(ctx.comps):
            cache[key] = None
            return None
        alts = list(itertools.product(*[reps[c] for c in free_c])) or [()]
        members = {v for c in joint for v in ctx.comps[c]}
        others = [v for v in ctx.var_names if v not in members]
        free: dict[str, list[Any]] = {v: [] for v in others}
        for combo in alts:
            merged = {k: val for part in combo for k, val in part.items()}
            for v in others:
                free[v].append(merged.get(v, ctx.init[v]))
        cg = _explore(ab, [], max_states, dict(ctx.caps), limits.CHUNK_ROWS, False,
                      free=free if others else None)
        cache[key] = None if cg.truncated or cg.omega_unsound else cg
    out: Graph | None = cache[key]
    return out


def stmt_by_cone(ab: Abstraction, comp: Any, sid: int) -> tuple[str, list[int]]:
    """Decide a statement on the upstream-closed cone of the components its condition reads:
    ("live", classes from reset whose last tick runs it — replayed), ("dead", []) or ("unknown", [])."""
    from .compose import _term_vars
    ctx = comp.ctx
    eng = ctx.eng
    read = _term_vars(eng, eng.pcs[sid], set(ctx.var_names))
    cs = {ctx.comp_of[v] for v in read}
    fc = free_cone(ab, comp, cs)
    if fc is not None:
        if fc.stmt_node[sid] < 0:
            return "dead", []
        got = _replays(ab, fc, sid)
        if got:
            return "live", got
    cg = closed_cone(ab, comp, cs)
    if cg is None:
        return "unknown", []
    if cg.stmt_node[sid] < 0:
        return "dead", []
    return ("live", _replays(ab, cg, sid)) if _replays(ab, cg, sid) else ("unknown", [])


def run_classes(ab: Abstraction, classes: list[int]) -> Any:
    """Replay classes from reset (numpy reference tick); the last tick's StepResult."""
    from .vec import number_statements, step
    spec = ab.spec
    stmts = number_statements(spec)
    st = {v.name: np.array([v.init]) for v in spec.variables}
    res = None
    for c in classes:
        inp = {k: np.array([v]) for k, v in ab.classes[c].inputs.items()}
        res = step(spec, st, inp, stmts)
        st = {k: np.asarray(v) for k, v in res.post.items()}
    return res


def _replays(ab: Abstraction, cg: Graph, sid: int) -> list[int]:
    classes = [c for _n, c in cg.path(int(cg.stmt_node[sid]))] + [int(cg.stmt_cls[sid])]
    res = run_classes(ab, classes)
    ran = res is not None and bool(res.ran[0, sid])
    return classes if ran else []
