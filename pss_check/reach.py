"""Graph algorithms behind the reachability evidence (issue 4 section 3): cones, counter cycles, traps.

They stay sound when the exact BFS is truncated; :mod:`pss_check.sources` wraps them as sources
of evidence and :func:`pss_check.evidence.decide` combines them:

* the exact BFS (:class:`pss_check.engine.explore.Graph`) **witnesses**: every statement that ran, mode
  reported, counter value reached or state that returned to the default mode in the explored
  part is real (with its shortest trace from reset);
* the compositional decomposition (:class:`pss_check.compose.Compositional`) **over-approximates**:
  a statement whose pc is false on every product sigma x class is dead, a mode no product sigma
  x class reports is never entered, a component state that cannot reach (in its component
  graph) a state compatible with a default-mode tick (:func:`component_traps`) is a trap for
  every real state projecting onto it;
* upstream-closed cones (:func:`closed_cone`, :func:`free_cone`) decide statements, modes,
  counters and trap states on an exact projection, their witnesses replayed from reset.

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
from typing import Any

import networkx as nx
import numpy as np

from . import limits
from .compose import CompositionContext
from .engine.abstract import Abstraction
from .engine.explore import Graph

__all__ = ["REPLAY_TICKS", "calming_class", "closed_cone", "component_traps", "counter_cone", "cycle_of",
           "exact_ok", "free_cone", "grows", "mode_by_cone", "run_classes", "shield_replay_counter", "stmt_by_cone",
           "trap_path_by_cone"]

#: ticks of the generated-Shield replay of an unbounded-counter pattern
REPLAY_TICKS = limits.REPLAY_TICKS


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


def grows(vals: list[int], n_prefix: int, period: int) -> bool:
    """The counter increases by at least 1 per repetition of the cycle, every repetition."""
    marks = vals[n_prefix - 1::period] if n_prefix else [0, *vals[period - 1::period]]
    return len(marks) >= 3 and all(b > a for a, b in itertools.pairwise(marks)) and \
        vals[-1] >= len(marks) - 1


def cycle_of(cg: Graph, v: str) -> tuple[list[int], list[int]]:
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


def counter_cone(ab: Abstraction, comp: Any, v: str, max_cap: int = limits.MAX_CAP) -> Graph | None:
    """The upstream-closed cone of v's component (exact projection), its cap doubled while v
    reaches the cap without an incrementing cycle (as :func:`pss_check.engine.explore.explore` does)."""
    ctx = comp.ctx
    caps = dict(ctx.caps)
    while True:
        cg = closed_cone(ab, comp, {ctx.comp_of[v]}, caps)
        if cg is None or not len(cg.omega_nodes.get(v, [])) or cycle_of(cg, v)[1] or caps[v] * 2 > max_cap:
            return cg
        caps[v] *= 2


def exact_ok(g: Graph) -> np.ndarray:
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


def component_traps(comp: Any) -> list[np.ndarray]:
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


def trap_path_by_cone(ab: Abstraction, comp: Any) -> tuple[list[int], str] | None:
    """A trap state reached for real: on the upstream-closed cone of a component with trap states
    (:func:`component_traps`), the shallowest cone state projecting onto one, replayed from reset;
    (its classes from reset, which component state it is) or None."""
    ctx = comp.ctx
    for ci, tr in enumerate(component_traps(comp)):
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
                return classes, f"component {members} state {dict(zip(members, proj, strict=True))}"
    return None


def calming_class(ab: Abstraction, comp: Any, max_classes: int = limits.LIVENESS_MAX_CLASSES) -> int:
    """The first input class (of the first ``max_classes`` reporting the default state from reset)
    that calms every component (see the module doc), or -1."""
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
    from .engine.explore import _explore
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
    from .engine.explore import _explore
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
    from .engine.vec import number_statements, step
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
