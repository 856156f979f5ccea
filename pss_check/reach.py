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

from .abstract import Abstraction
from .explore import Graph, _pure_inc_cycle

__all__ = ["REPLAY_TICKS", "CounterResult", "LiveResult", "counters", "dead_code", "liveness", "modes",
           "shield_replay_counter"]

#: ticks of the generated-Shield replay of an unbounded-counter pattern
REPLAY_TICKS = 200


def dead_code(g: Graph, comp: Any) -> list[str]:
    """Statement id -> "live" (the exact search ran it), "dead" (its pc is false on every
    product sigma, or the exact search is complete), or "unknown"."""
    out = []
    for sid in range(len(g.stmts)):
        if g.stmt_node[sid] >= 0:
            out.append("live")
        elif not g.truncated or (comp is not None and len(comp.stmt_possible) and not comp.stmt_possible[sid]):
            out.append("dead")
        else:
            out.append("unknown")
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
    inc = cg.inc_at_omega.get(v, np.zeros(0, dtype=np.int64))
    inc = inc[cg.dst[inc] >= 0] if len(inc) else inc
    cyc = _pure_inc_cycle(cg.src[inc], cg.dst[inc]) if len(inc) else []
    if not cyc:
        return [], []
    classes = []
    for a, b in cyc:
        m = np.nonzero((cg.src[inc] == a) & (cg.dst[inc] == b))[0][0]
        classes.append(int(cg.cls[inc[m]]))
    return [c for _n, c in cg.path(cyc[0][0])], classes


def counters(ab: Abstraction, g: Graph, comp: Any) -> list[CounterResult]:
    spec = ab.spec
    out: list[CounterResult] = []
    ctx = comp.ctx if comp is not None else {}
    for var in spec.variables:
        if var.kind != "counter":
            continue
        v = var.name
        j = g.var_names.index(v)
        graphs: list[tuple[str, Graph]] = []
        if not g.truncated:
            graphs.append(("exact", g))
        elif ctx:
            ci = ctx["comp_of"][v]
            graphs.append(("component", ctx["graphs"][ci]))
            graphs.append(("exact", g))
        res = CounterResult(v, "unknown", reason="the exact search is truncated and no decomposition")
        for src, cg in graphs:
            om = cg.omega_nodes.get(v, np.zeros(0, dtype=np.int64))
            if src == "exact" and g.truncated:
                if len(om):
                    prefix, cyc = _cycle_of(cg, v)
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
                res = CounterResult(v, "bounded" if src == "exact" else "unknown", src, bound=cg.caps[v],
                                    reason="" if src == "exact" else
                                    f"reaches its cap {cg.caps[v]} in its component without an incrementing cycle")
                if src == "exact":
                    res.reason = f"reaches the cap {cg.caps[v]}, no tick cycle keeps incrementing it there"
                break
            vals = shield_replay_counter(spec, ab, v, prefix, cyc)
            if _grows(vals, len(prefix), len(cyc)):
                res = CounterResult(v, "unbounded", src, prefix=prefix, cycle=cyc, values=vals)
                break
            res = CounterResult(v, "unknown", src, prefix=prefix, cycle=cyc, values=vals,
                                reason="the incrementing cycle of the over-approximation does not replay")
        out.append(res)
    return out


@dataclass
class LiveResult:
    verdict: str                   # all-return | traps | unknown
    traps: list[int] = field(default_factory=list)    # exact nodes proved traps (real, reachable)
    n_ok: int = 0                  # exact nodes that reach the default mode in the explored graph
    calm_class: int = -1           # all-return: repeating this class reaches the default mode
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
    for ci, cg in enumerate(ctx["graphs"]):
        good = comp.default_rows[ci][ctx["row_of"][ci]]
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


def liveness(ab: Abstraction, g: Graph, comp: Any, max_classes: int = 64) -> LiveResult:
    ok = _exact_ok(g)
    if not g.truncated:
        bad = np.nonzero(~ok)[0]
        return LiveResult("traps" if len(bad) else "all-return", bad.tolist(), int(ok.sum()))
    if comp is None or not comp.ctx or not len(comp.default_rows):
        return LiveResult("unknown", n_ok=int(ok.sum()),
                          reason="exact search truncated and no compositional decomposition")
    ctx = comp.ctx
    traps = _component_traps(comp)
    real: list[int] = []
    for ci, tr in enumerate(traps):
        if not tr.any():
            continue
        cg = ctx["graphs"][ci]
        cols = [g.var_names.index(v) for v in ctx["comps"][ci]]
        bad_keys = {tuple(r) for r in cg.codes[tr][:, cols].tolist()}
        cand = np.nonzero(~ok)[0]
        hit = [int(n) for n, r in zip(cand.tolist(), g.codes[cand][:, cols].tolist(), strict=True)
               if tuple(r) in bad_keys]
        real += hit
    if real:
        return LiveResult("traps", sorted(set(real)), int(ok.sum()))
    if any(t.any() for t in traps):
        return LiveResult("unknown", n_ok=int(ok.sum()),
                          reason="a component has trap states, but no explored state projects onto one")
    c = _calming_class(ab, comp, max_classes)
    if c >= 0:
        return LiveResult("all-return", n_ok=int(ok.sum()), calm_class=c)
    return LiveResult("unknown", n_ok=int(ok.sum()),
                      reason=f"{int(ok.sum())} of the {g.n_states} explored states reach "
                      f"{g.spec.default_state} in the explored graph, no component state is a trap, "
                      f"and no calming input class was found among the first {max_classes}")


def _calming_class(ab: Abstraction, comp: Any, max_classes: int) -> int:
    ctx = comp.ctx
    eng = ctx["eng"]
    spec = ab.spec
    vars_: list[str] = ctx["vars"]
    init = ctx["init"]
    z = spec.modes.index(spec.default_state)
    # candidates: classes reporting the default mode from reset
    env0 = {v: np.array([init[v]]) for v in vars_}
    memo0 = eng.evaluate(eng.sigma_bits(env0, 1))
    mode0 = eng.mode_of(memo0, 1)[0]
    cands = np.nonzero(mode0 == z)[0][:max_classes].tolist()
    for c in cands:
        fixed: dict[str, Any] = {}
        okc = True
        for ci, members in enumerate(ctx["comps"]):
            f = _component_fixed(ab, comp, ci, members, c, fixed)
            if f is None:
                okc = False
                break
            fixed.update(f)
        if not okc:
            continue
        env = {v: np.array([fixed.get(v, init[v])]) for v in vars_}
        memo = eng.evaluate(eng.sigma_bits(env, 1))
        if int(eng.mode_of(memo, 1)[0, c]) == z:
            return int(c)
    return -1


def _component_fixed(ab: Abstraction, comp: Any, ci: int, members: list[str], c: int,
                     fixed: dict[str, Any]) -> dict[str, Any] | None:
    """The single fixed state every state of component ci reaches under class c repeated, its
    upstream components held at their fixed states (``fixed``); None if there is none."""
    ctx = comp.ctx
    eng = ctx["eng"]
    vars_: list[str] = ctx["vars"]
    init = ctx["init"]
    caps: dict[str, int] = ctx["caps"]
    cg: Graph = ctx["graphs"][ci]
    cols = [cg.var_names.index(v) for v in members]
    start = {tuple(r) for r in cg.codes[:, cols].tolist()}
    seen: dict[tuple[int, ...], int] = {}
    todo = sorted(start)
    edges: list[tuple[tuple[int, ...], tuple[int, ...], str]] = []   # (pre, post, dec-stay counter or "")
    while todo:
        batch = [t for t in todo if t not in seen]
        todo = []
        if not batch:
            break
        for t in batch:
            seen[t] = len(seen)
        n = len(batch)
        arr = np.array(batch, dtype=np.int64).reshape(n, len(members))
        env = {v: np.array([fixed.get(v, init[v])] * n) for v in vars_}
        for k, v in enumerate(members):
            env[v] = np.array([cg.decode(v, int(x)) for x in arr[:, k]])
        memo = eng.evaluate(eng.sigma_bits(env, n))
        lc = eng.leaf_codes(memo, n)[:, c, :]
        post = eng.successors(env, lc)
        branches: list[list[tuple[tuple[int, ...], str]]] = []
        for r in range(n):
            vals = []
            for v in members:
                x = post[v][r]
                if v in caps:
                    x = min(int(x), caps[v])
                vals.append(x)
            branches.append([(tuple(_encode(cg, v, x) for v, x in zip(members, vals, strict=True)), "")])
        for v in members:
            if v not in caps:
                continue
            at = [r for r in range(n) if int(env[v][r]) == caps[v]]
            if not at:
                continue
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
                    return None  # the saturation is not exact here
                if p1 < caps[v]:  # counting down from "cap or more": every value p1+1 .. cap too
                    base = list(branches[r][0][0])
                    for val in range(p1 + 1, caps[v] + 1):
                        b2 = list(base)
                        b2[k] = _encode(cg, v, val)
                        branches[r].append((tuple(b2), v if val == caps[v] else ""))
        for r, t in enumerate(batch):
            for dst, tag in branches[r]:
                edges.append((t, dst, tag))
                if dst not in seen:
                    todo.append(dst)
    dg: nx.DiGraph = nx.DiGraph()
    dg.add_nodes_from(seen)
    for a, b, tag in edges:
        if dg.has_edge(a, b):
            dg[a][b]["tags"].add(tag)
        else:
            dg.add_edge(a, b, tags={tag})
    sinks = [s for s in dg if set(dg.successors(s)) == {s}]
    if len(sinks) != 1:
        return None
    f = sinks[0]
    dg.remove_edge(f, f)
    for scc in nx.strongly_connected_components(dg):
        sub = dg.subgraph(scc)
        if sub.number_of_edges() == 0:
            continue
        if f in scc:
            return None
        # spurious iff every edge inside only counts some counter down while it sits at its cap
        tags = [d["tags"] for _a, _b, d in sub.edges(data=True)]
        common = set.intersection(*tags) - {""}
        if not common or any("" in t for t in tags):
            return None
    # f must be reachable from everything: the only sink, every non-spurious cycle excluded
    return {v: cg.decode(v, int(x)) for v, x in zip(members, f, strict=True)}


def _encode(cg: Graph, v: str, x: Any) -> int:
    dom = cg.domains[v]
    if isinstance(x, (bool, np.bool_)) or (dom and isinstance(dom[0], bool)):
        return int(bool(x))
    if dom and isinstance(dom[0], int) and not isinstance(dom[0], bool):
        return int(x)
    return int(np.argmin(np.abs(np.asarray(dom, dtype=float) - float(x))))
