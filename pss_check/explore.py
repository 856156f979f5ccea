"""Exact breadth-first exploration of the discrete state, vectorised, with per-state class reduction.

Each BFS level is processed as whole arrays. The state predicates of the symbolic tick are
evaluated on the frontier; states are grouped by their valuation (*sigma*, with the value
variables' values); per new sigma :class:`pss_check.sigma.SigmaEngine` evaluates the tick's term
DAG on all input classes at once and groups the classes by their effect on the state (selected
guarded value of every variable, and the mode). Each state is stepped only with one
representative per group; successors are computed from the selected guarded values. Properties,
coverage, last writers and overlaps are decided per sigma, so they do not multiply the state
graph. States are packed into int64 keys (mixed radix); the visited set is a few sorted arrays
merged LSM-style.

**Counter saturation (adaptive).** A counter compared and assigned only against constants gets
a detection bound ``cap`` (:func:`saturation_caps`: the largest constant any counter is compared
with, + 2 + its number of assignments). Below ``cap`` it is explored exactly; the value ``cap``
stands for "cap or more" (ω). Predicates at ω are checked against cap+1..cap+3 (else
``omega_unsound``); a count-down from ω yields every value up to cap (sound over-approximation).
After an exploration, a counter that reached ω without a cycle of ticks that increments it at ω
(bounded, just larger than the bound) is re-explored with a doubled cap, so only counters that
really grow without bound stay saturated (``Graph.cycles``: the incrementing cycle found). The
caps actually used are ``Graph.caps``; verdicts through ω states are tagged ``saturated``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import BOOL, BinOp, Compare, Const, Name, walk
from pss_spec.limits import MAX_TICK_COUNT
from pss_spec.model import Assign, If, Spec, Stmt

from . import limits
from .abstract import Abstraction
from .sigma import SigmaEngine, apply_values, failsafe_ids, writer_witness
from .vec import StepResult, VecEval, number_statements, step

__all__ = ["Graph", "explore", "monotone_counters", "saturation_caps"]


@dataclass
class Graph:
    spec: Spec
    var_names: list[str]
    domains: dict[str, list[Any]]  # value vars: the values; counters: 0..cap; flags: F/T
    caps: dict[str, int]           # saturation caps actually used (ω = cap)
    keys: np.ndarray               # node id -> key
    codes: np.ndarray              # node id x var -> code
    depth: np.ndarray
    parent: np.ndarray             # node id -> parent node id (-1 for the initial state)
    parent_cls: np.ndarray         # node id -> class taken from the parent
    src: np.ndarray                # edges: one per (state, class group)
    cls: np.ndarray                # edge -> representative class
    dst: np.ndarray
    mode: np.ndarray               # edge -> mode index
    stmts: list[tuple[Stmt, str]]
    sig: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))      # node -> sigma id
    sig_rep: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # sigma -> shallowest node
    grp: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))      # edge -> group id
    g_start: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # sigma -> first group
    g_count: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    g_cls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))    # group -> class
    g_mode: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: "<id>/false", "<id>/true" -> sigma -> first class where the expression is false/true (-1 none)
    prop_first: dict[str, np.ndarray] = field(default_factory=dict)
    #: response id -> group x (2*trigger + expr) -> a class of the group with that combination (-1)
    combo_cls: dict[str, np.ndarray] = field(default_factory=dict)
    stmt_node: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # stmt -> witness node
    stmt_cls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    last_writer: dict[tuple[str, int], tuple[int, int]] = field(default_factory=dict)  # -> (node, class)
    overlaps: dict[tuple[int, int, str], tuple[int, int]] = field(default_factory=dict)  # -> (node, class)
    modes_seen: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    omega_nodes: dict[str, np.ndarray] = field(default_factory=dict)
    inc_at_omega: dict[str, np.ndarray] = field(default_factory=dict)  # edges that count up from ω
    omega_unsound: list[str] = field(default_factory=list)
    seconds: float = 0.0
    truncated: bool = False
    n_sigmas: int = 0
    sigma_seconds: float = 0.0
    cycles: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    #: response id -> node x (2*trigger + expr): the combination a fail-safe tick from the node
    #: can show (a self-loop: the state is held); only responses decided with fail-safe ticks
    fs_combo: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        return len(self.keys)

    @property
    def n_edges(self) -> int:
        return len(self.src)

    def state(self, node: int) -> dict[str, Any]:
        return {v: self.decode(v, int(self.codes[node, j])) for j, v in enumerate(self.var_names)}

    def decode(self, var: str, code: int) -> Any:
        return self.domains[var][code]

    def path(self, node: int) -> list[tuple[int, int]]:
        """(node, class taken from it) from the initial state to ``node`` (exclusive)."""
        out: list[tuple[int, int]] = []
        while self.parent[node] >= 0:
            p = int(self.parent[node])
            out.append((p, int(self.parent_cls[node])))
            node = p
        return out[::-1]


def saturation_caps(spec: Spec, extra: list[Any]) -> dict[str, int]:
    """Initial saturation bounds for the counters compared and assigned only with constants:
    the largest constant compared with any such counter + 2 + the counter's number of
    assignments (see the module doc; :func:`explore` doubles a bound that is too small). The
    constant is capped at :data:`pss_spec.limits.MAX_TICK_COUNT` (a product such as
    ``c * 1000000000 > T`` does not allocate a billion values)."""
    params = {p.name: p.value for p in spec.parameters}
    ev = VecEval(spec)
    caps: dict[str, int] = {}
    gmax = 0
    mono = monotone_counters(spec)
    exprs = [g.expr for g in spec.guards] + list(extra)
    assigns: list[Assign] = []

    def collect(body: tuple[Stmt, ...]) -> None:
        for s in body:
            if isinstance(s, Assign):
                assigns.append(s)
                exprs.append(s.expr)
            elif isinstance(s, If):
                for c, br in s.branches:
                    exprs.append(c)
                    collect(br)
                collect(s.orelse)

    for r in spec.rules:
        collect(r.body)
    for o in spec.outputs:
        exprs += [a.expr for a in o.assigns]
    for v in spec.variables:
        if v.kind != "counter":
            continue
        consts: list[float] = [float(v.init)]
        ok = True
        n_assign = 0
        for a in assigns:
            if a.target != v.name:
                continue
            n_assign += 1
            names = [n for n in walk(a.expr) if isinstance(n, Name)]
            if not names or all(n.kind == "param" for n in names):
                consts.append(float(ev.visit(a.expr)))
            elif not all(n.kind == "param" or (n.name == v.name and n.kind == "var") for n in names):
                ok = False
        for e in exprs:
            for n in walk(e):
                if not isinstance(n, Compare):
                    continue
                sides = [n.lhs, n.rhs]
                mentions = [any(isinstance(x, Name) and x.name == v.name and x.kind in ("var", "pre")
                                for x in walk(s)) for s in sides]
                if not any(mentions):
                    continue
                for s, m in zip(sides, mentions, strict=True):
                    for x in walk(s):
                        if isinstance(x, Name) and x.kind not in ("param",) and not (
                                x.name == v.name and x.kind in ("var", "pre")):
                            ok = False
                        if isinstance(x, Name) and x.kind == "param":
                            consts.append(float(params[x.name]))
                        if isinstance(x, Const) and not isinstance(x.value, (bool, str)):
                            consts.append(float(x.value))
                    del m
        if ok:  # at most the spec language's counter bound: a larger constant is left to ω (omega_unsound)
            own = min(int(max(abs(c) for c in consts)), MAX_TICK_COUNT)
            caps[v.name] = own + 2 + n_assign if v.name in mono else n_assign
            if v.name not in mono:
                gmax = max(gmax, own)
    # monotone counters (only reset to constants or incremented): the old bound is exact (all
    # values >= cap are bisimilar). Others: a detection bound beyond the largest constant any
    # counter is compared with (adaptive doubling in :func:`explore` handles the rest)
    return {v: (n if v in mono else gmax + 2 + n) for v, n in caps.items()}


def monotone_counters(spec: Spec) -> set[str]:
    """Counters whose every assignment is a constant or ``c + k`` with a constant k > 0: for them
    saturation is exact (a bisimulation quotient), since nothing counts them down."""
    ev = VecEval(spec)
    bad: set[str] = set()
    assigns: list[Assign] = []

    def collect(body: tuple[Stmt, ...]) -> None:
        for s in body:
            if isinstance(s, Assign):
                assigns.append(s)
            elif isinstance(s, If):
                for _c, br in s.branches:
                    collect(br)
                collect(s.orelse)

    for r in spec.rules:
        collect(r.body)
    for a in assigns:
        names = [n for n in walk(a.expr) if isinstance(n, Name)]
        if not names or all(n.kind == "param" for n in names):
            continue
        e = a.expr
        ok = (isinstance(e, BinOp) and e.op == "+" and isinstance(e.lhs, Name) and e.lhs.name == a.target
              and e.lhs.kind == "var" and all((isinstance(n, Name) and n.kind == "param") or not isinstance(n, Name)
                                              for n in walk(e.rhs)))
        if ok:
            assert isinstance(e, BinOp)
            try:
                ok = float(ev.visit(e.rhs)) > 0
            except Exception:  # pragma: no cover
                ok = False
        if not ok:
            bad.add(a.target)
    return {v.name for v in spec.variables if v.kind == "counter" and v.name not in bad}


def _pure_inc_cycle(src: np.ndarray, dst: np.ndarray) -> list[tuple[int, int]]:
    """A cycle among the given edges (networkx), or []."""
    import networkx as nx
    dg: nx.DiGraph = nx.DiGraph()
    dg.add_edges_from(zip(src.tolist(), dst.tolist(), strict=True))
    try:
        return [(int(a), int(b)) for a, b, *_r in nx.find_cycle(dg)]
    except nx.NetworkXNoCycle:
        return []


def explore(ab: Abstraction, props: list[tuple[str, Any]], max_states: int = limits.EXPLORE_MAX_STATES,
            sat: bool = True, chunk_rows: int = limits.CHUNK_ROWS, verbose: bool = False,
            caps: dict[str, int] | None = None, adaptive: bool = True, max_cap: int = limits.MAX_CAP) -> Graph:
    """Explore every state reachable from reset under the classes of ``ab`` (see the module doc).

    ``props``: (id, expr) pairs decided per sigma (``id/trigger`` + ``id``: a response's
    trigger and expr). ``caps``: initial saturation bounds (default :func:`saturation_caps`).
    Adaptive: a counter that reaches its cap without a cycle of ticks that keeps incrementing it
    there is re-explored with a doubled cap (up to ``max_cap``); only counters that really grow
    without bound stay saturated."""
    spec = ab.spec
    if caps is None:
        caps = saturation_caps(spec, [e for _i, e in props]) if sat else {}
    caps = dict(caps)
    t0 = time.perf_counter()
    while True:
        g = _explore(ab, props, max_states, caps, chunk_rows, verbose)
        grow = []
        if adaptive and not g.truncated:
            mono = monotone_counters(spec)
            for v, om in g.omega_nodes.items():
                if not len(om):
                    continue
                inc = g.inc_at_omega[v]
                cyc = _pure_inc_cycle(g.src[inc], g.dst[inc]) if len(inc) else []
                g.cycles[v] = cyc
                if not cyc and v not in mono and caps[v] * 2 <= max_cap:
                    grow.append(v)
        if not grow:
            break
        for v in grow:
            caps[v] *= 2
        if verbose:
            print(f"re-exploring with caps {caps}", flush=True)
    g.seconds = time.perf_counter() - t0
    return g


def _explore(ab: Abstraction, props: list[tuple[str, Any]], max_states: int, caps: dict[str, int],
             chunk_rows: int, verbose: bool, free: dict[str, list[Any]] | None = None) -> Graph:
    """``free``: variables outside the explored component, name -> alternative values (one list
    entry per alternative, all lists of equal length): every tick, each state is stepped with
    each alternative for them, and they are reset to the first alternative afterwards
    (an over-approximation used by :mod:`pss_check.compose`)."""
    t0 = time.perf_counter()
    spec = ab.spec
    stmts = number_statements(spec)
    var_names = [v.name for v in spec.variables]
    resp_ids = {pid[: -len("/trigger")] for pid, _e in props if pid.endswith("/trigger")}
    eng = SigmaEngine(ab, props, resp_ids, failsafe_ids(spec, props))
    K = eng.K
    fs_pids = {pid for pid, _t in eng.fs_props}
    fs_resp = sorted(r for r in resp_ids if r in fs_pids and r + "/trigger" in fs_pids)
    fs_sig: dict[str, np.ndarray] = {r: np.zeros((0, 4), dtype=bool) for r in fs_resp}
    fs_rows: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {r: [] for r in fs_resp}
    domains: dict[str, list[Any]] = {}
    for var0 in spec.variables:
        if var0.type == BOOL:
            domains[var0.name] = [False, True]
        elif var0.kind == "counter":
            domains[var0.name] = list(range(caps.get(var0.name, limits.UNCAPPED_COUNTER_MAX) + 1))
        else:
            domains[var0.name] = ab.sym.value_domain(var0.name, var0.init)
    radix = np.array([len(domains[v]) for v in var_names], dtype=np.int64)
    mult = np.ones(len(var_names), dtype=np.int64)
    for j in range(len(var_names) - 2, -1, -1):
        mult[j] = mult[j + 1] * radix[j + 1]
    if float(np.prod(radix.astype(float))) >= 2.0**62:
        raise OverflowError("discrete state too large to pack into 64 bits")
    val_tables = {v: np.array(domains[v], dtype=float) for v in var_names
                  if spec.variable_by_name[v].kind == "value"}
    value_cols = [j for j, v in enumerate(var_names) if v in val_tables]
    cap_cols = {v: var_names.index(v) for v in caps}

    def to_state(codes: np.ndarray) -> dict[str, np.ndarray]:
        st: dict[str, np.ndarray] = {}
        for j, v in enumerate(var_names):
            var = spec.variable_by_name[v]
            c = codes[:, j]
            if var.type == BOOL:
                st[v] = c.astype(bool)
            elif var.kind == "counter":
                st[v] = c
            else:
                st[v] = val_tables[v][c]
        return st

    def to_codes(st: dict[str, np.ndarray], n: int) -> np.ndarray:
        out = np.empty((n, len(var_names)), dtype=np.int64)
        for j, v in enumerate(var_names):
            var = spec.variable_by_name[v]
            x = st[v]
            if var.type == BOOL:
                out[:, j] = x.astype(np.int64)
            elif var.kind == "counter":
                if v in caps:
                    x = np.minimum(x, caps[v])
                if len(x) and (x.min() < 0 or x.max() >= radix[j]):
                    raise OverflowError(f"counter {v} left 0..{radix[j] - 1}")
                out[:, j] = x
            else:
                tbl = val_tables[v]
                idx = np.argmin(np.abs(x[:, None] - tbl[None, :]), axis=1)
                if not np.all(tbl[idx] == x):
                    raise OverflowError(f"value variable {v} took a value outside {domains[v]}")
                out[:, j] = idx
        return out

    # ---- per-sigma tables ---------------------------------------------------------
    sig_index: dict[bytes, int] = {}
    sig_rep: list[int] = []
    g_start: list[int] = []
    g_count: list[int] = []
    g_cls_l: list[np.ndarray] = []
    g_codes_l: list[np.ndarray] = []
    g_mode_l: list[np.ndarray] = []
    n_groups = 0
    g_codes_arr = np.zeros((0, len(var_names)), dtype=np.int64)
    plain = [pid for pid, _t in eng.props if pid not in resp_ids and not pid.endswith("/trigger")]
    prop_first: dict[str, list[np.ndarray]] = {pid + suf: [] for pid in plain for suf in ("/false", "/true")}
    combo_l: dict[str, list[np.ndarray]] = {r: [] for r in resp_ids}
    prop_term = dict(eng.props)
    stmt_node = np.full(len(stmts), -1, dtype=np.int64)
    stmt_cls = np.full(len(stmts), -1, dtype=np.int64)
    last_writer: dict[tuple[str, int], tuple[int, int]] = {}
    overlaps: dict[tuple[int, int, str], tuple[int, int]] = {}
    pairs: list[tuple[int, int, str]] = []
    for ia, a in enumerate(eng.apply_ids):
        for b in eng.apply_ids[ia + 1:]:
            for (a2, ch) in eng.apply_expr:
                if a2 == a and (b, ch) in eng.apply_expr:
                    ea, eb = eng.apply_expr[(a, ch)], eng.apply_expr[(b, ch)]
                    if isinstance(ea, Const) and isinstance(eb, Const) and ea.value == eb.value:
                        continue  # the same constant: these two outputs can never conflict on ch
                    pairs.append((a, b, ch))
    modes_seen = np.zeros(len(spec.modes), dtype=bool)
    omega_unsound: list[str] = []
    sig_chunk = max(1, limits.SIGMA_CHUNK_CELLS // max(K, 1))
    t_sigma = 0.0

    def add_sigmas(bits: np.ndarray, rep_nodes: np.ndarray, rep_env: dict[str, np.ndarray]) -> None:
        nonlocal n_groups, g_codes_arr, t_sigma
        ts = time.perf_counter()
        for c0 in range(0, len(bits), sig_chunk):
            b = bits[c0:c0 + sig_chunk]
            ns = len(b)
            reps = rep_nodes[c0:c0 + sig_chunk]
            memo = eng.evaluate(b)
            lc = eng.leaf_codes(memo, ns)
            mode = eng.mode_of(memo, ns)
            gk = np.zeros((ns, K), dtype=np.int64)
            m = 1
            for j, rad in enumerate(eng.radix):
                gk += lc[:, :, j] * m
                m *= rad
            gk += mode * m
            if m * len(spec.modes) >= 2**62:  # pragma: no cover
                raise OverflowError("too many guarded values to key the class groups")
            combos = {r: (2 * memo[prop_term[r + "/trigger"]].astype(np.int64)
                          + memo[prop_term[r]].astype(np.int64)) for r in resp_ids}
            fsv = eng.evaluate_failsafe(b) if eng.fs_props else {}
            for r in fs_resp:
                k4 = 2 * fsv[r + "/trigger"].astype(np.int64) + fsv[r].astype(np.int64)
                fs_sig[r] = np.concatenate([fs_sig[r], np.stack([(k4 == k).any(axis=1) for k in range(4)], axis=1)])
            for i in range(ns):
                _u, first, inv = np.unique(gk[i], return_index=True, return_inverse=True)
                G = len(first)
                g_start.append(n_groups)
                g_count.append(G)
                g_cls_l.append(first.astype(np.int64))
                g_codes_l.append(lc[i, first, :])
                g_mode_l.append(mode[i, first])
                for r in resp_ids:
                    cc = np.full((G, 4), -1, dtype=np.int64)
                    cb = combos[r][i]
                    for k in range(4):
                        idx = np.nonzero(cb == k)[0]
                        cc[inv[idx[::-1]], k] = idx[::-1]
                    combo_l[r].append(cc)
                n_groups += G
            modes_seen[np.unique(mode)] = True
            for pid in plain:
                t = memo[prop_term[pid]]
                for suf, hit in (("/false", ~t), ("/true", t)):
                    anyh = hit.any(axis=1)
                    fst = np.where(anyh, np.argmax(hit, axis=1), -1)
                    if pid in fsv:  # no valid class: the fail-safe class K, if it hits
                        fs_hit = (~fsv[pid] if suf == "/false" else fsv[pid]).any(axis=1)
                        fst = np.where(~anyh & fs_hit, K, fst)
                    prop_first[pid + suf].append(fst)
            for sid in np.nonzero(stmt_node < 0)[0]:
                pc = memo[eng.pcs[sid]]
                anyp = pc.any(axis=1)
                if anyp.any():
                    i = int(np.argmax(anyp))
                    stmt_node[sid] = reps[i]
                    stmt_cls[sid] = int(np.argmax(pc[i]))
            for key, lw in writer_witness(eng, memo).items():
                if key in last_writer:
                    continue
                anyl = lw.any(axis=1)
                if anyl.any():
                    i = int(np.argmax(anyl))
                    last_writer[key] = (int(reps[i]), int(np.argmax(lw[i])))
            for a, b2, ch in pairs:
                if (a, b2, ch) in overlaps:
                    continue
                both = memo[eng.pcs[a]] & memo[eng.pcs[b2]]
                if not both.any():
                    continue
                si, ci = np.nonzero(both)
                diff = apply_values(eng, a, b2, ch, {k: v[c0:c0 + sig_chunk] for k, v in rep_env.items()},
                                    si, ci)
                if diff.any():
                    k2 = int(np.argmax(diff))
                    overlaps[(a, b2, ch)] = (int(reps[si[k2]]), int(ci[k2]))
        g_codes_arr = np.concatenate(g_codes_l)
        t_sigma += time.perf_counter() - ts

    def sigma_of(codes: np.ndarray, env: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(bits, key bytes matrix) of states."""
        n = len(codes)
        bits = eng.sigma_bits(env, n)
        for v, j in cap_cols.items():
            at = codes[:, j] == caps[v]
            if at.any():
                sub = {k: a[at] for k, a in env.items()}
                for off in (1, 2, 3):
                    sub2 = dict(sub)
                    sub2[v] = sub[v] + off
                    if not np.array_equal(eng.sigma_bits(sub2, int(at.sum())), bits[at]):
                        omega_unsound.append(v)
                        break
        packed = np.packbits(bits, axis=1)
        if value_cols:
            packed = np.concatenate([packed, codes[:, value_cols].astype(np.uint8)], axis=1)
        return bits, packed

    # ---- BFS --------------------------------------------------------------------------
    init_vals = {v.name: np.array([v.init]) for v in spec.variables}
    free_codes: np.ndarray | None = None
    free_cols = [j for j, v in enumerate(var_names) if free and v in free]
    if free:
        n_alt = len(next(iter(free.values())))
        fc = to_codes({v: np.array(free[v] if v in free else [init_vals[v][0]] * n_alt) for v in var_names}, n_alt)
        free_codes = fc[:, free_cols]
        for v in free:
            init_vals[v] = np.array([free[v][0]])
    init_codes = to_codes(init_vals, 1)
    codes_list = [init_codes]
    keys_list = [init_codes @ mult]
    depth_list = [np.zeros(1, dtype=np.int32)]
    parent_list = [np.full(1, -1, dtype=np.int64)]
    pgrp_list = [np.full(1, -1, dtype=np.int64)]
    sig_list: list[np.ndarray] = []
    runs: list[tuple[np.ndarray, np.ndarray]] = [(keys_list[0].copy(), np.zeros(1, dtype=np.int64))]
    n_nodes = 1
    e_src: list[np.ndarray] = []
    e_grp: list[np.ndarray] = []
    e_dkey: list[np.ndarray] = []
    inc_omega: dict[str, list[np.ndarray]] = {v: [] for v in caps}
    n_edges = 0
    frontier = np.zeros(1, dtype=np.int64)
    frontier_codes = init_codes
    depth = 0
    truncated = False

    def lookup(cand: np.ndarray) -> np.ndarray:
        ids = np.full(len(cand), -1, dtype=np.int64)
        for rk, rid in runs:
            pos = np.searchsorted(rk, cand)
            pos = np.minimum(pos, len(rk) - 1)
            hit = rk[pos] == cand
            ids[hit] = rid[pos[hit]]
        return ids

    chunk = max(1, chunk_rows // (8 * (len(free_codes) if free_codes is not None else 1)))
    while len(frontier):
        level_new: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for c0 in range(0, len(frontier), chunk):
            fr = frontier[c0:c0 + chunk]
            frc = frontier_codes[c0:c0 + chunk]
            if free_codes is not None:
                n_alt = len(free_codes)
                fr = np.repeat(fr, n_alt)
                frc = np.repeat(frc, n_alt, axis=0)
                frc[:, free_cols] = np.tile(free_codes, (len(frc) // n_alt, 1))
            env = to_state(frc)
            bits, packed = sigma_of(frc, env)
            pv = np.ascontiguousarray(packed).view(np.dtype((np.void, packed.shape[1]))).ravel()
            u, first, inv = np.unique(pv, return_index=True, return_inverse=True)
            ids_u = np.empty(len(u), dtype=np.int64)
            new_at: list[int] = []
            for k, key in enumerate(u.tolist()):
                sidx = sig_index.get(key)
                if sidx is None:
                    sidx = sig_index[key] = len(sig_rep)
                    sig_rep.append(int(fr[first[k]]))
                    new_at.append(k)
                ids_u[k] = sidx
            if new_at:
                na = first[np.array(new_at)]
                add_sigmas(bits[na], fr[na], {k: a[na] for k, a in env.items()})
            sid = ids_u[inv.reshape(-1)]
            sig_list.append(sid)
            for r in fs_resp:
                fs_rows[r].append((fr, fs_sig[r][sid]))
            gs = np.asarray(g_start, dtype=np.int64)[sid]
            gc = np.asarray(g_count, dtype=np.int64)[sid]
            rows_src_local = np.repeat(np.arange(len(fr)), gc)
            off = np.arange(len(rows_src_local)) - np.repeat(np.cumsum(gc) - gc, gc)
            grp = np.repeat(gs, gc) + off
            renv = {k: a[rows_src_local] for k, a in env.items()}
            lcodes = g_codes_arr[grp]
            post = eng.successors(renv, lcodes)
            post_codes = to_codes(post, len(grp))
            if free_codes is not None:
                post_codes[:, free_cols] = free_codes[0]
            rows_src = fr[rows_src_local]
            x_src: list[np.ndarray] = []
            x_grp: list[np.ndarray] = []
            x_codes: list[np.ndarray] = []
            for v, j in cap_cols.items():
                cap = caps[v]
                at = np.nonzero(frc[rows_src_local, j] == cap)[0]
                if not len(at):
                    continue
                sub = {k: a[at] for k, a in renv.items()}
                sub2 = dict(sub)
                sub2[v] = sub[v] + 1
                p1 = post[v][at]
                p2 = eng.successors(sub2, lcodes[at])[v]
                inc_omega[v].append(n_edges + at[p1 > cap])
                bad = (p2 != p1) & (p2 != p1 + 1)
                if bad.any():
                    omega_unsound.append(v)
                follows = (p2 == p1 + 1) & (p1 < cap)
                fa = at[follows]
                if len(fa):
                    cnt = cap - p1[follows]
                    rr = np.repeat(fa, cnt)
                    vals = np.repeat(p1[follows], cnt) + 1 + (np.arange(len(rr)) - np.repeat(np.cumsum(cnt) - cnt,
                                                                                            cnt))
                    cc = post_codes[rr].copy()
                    cc[:, j] = vals
                    x_src.append(rows_src[rr])
                    x_grp.append(grp[rr])
                    x_codes.append(cc)
            if x_src:
                all_codes = np.concatenate([post_codes, *x_codes])
                all_src = np.concatenate([rows_src, *x_src])
                all_grp = np.concatenate([grp, *x_grp])
            else:
                all_codes, all_src, all_grp = post_codes, rows_src, grp
            all_keys = all_codes @ mult
            e_src.append(all_src)
            e_grp.append(all_grp)
            e_dkey.append(all_keys)
            n_edges += len(all_src)
            uk, fi = np.unique(all_keys, return_index=True)
            known = lookup(uk)
            new = known < 0
            level_new.append((uk[new], all_codes[fi[new]], all_src[fi[new]], all_grp[fi[new]]))
        lk = np.concatenate([x[0] for x in level_new])
        if not len(lk):
            break
        lc = np.concatenate([x[1] for x in level_new])
        ls = np.concatenate([x[2] for x in level_new])
        lg = np.concatenate([x[3] for x in level_new])
        nk, ni = np.unique(lk, return_index=True)
        ids = np.arange(n_nodes, n_nodes + len(nk), dtype=np.int64)
        n_nodes += len(nk)
        depth += 1
        codes_list.append(lc[ni])
        keys_list.append(nk)
        depth_list.append(np.full(len(nk), depth, dtype=np.int32))
        parent_list.append(ls[ni])
        pgrp_list.append(lg[ni])
        if verbose:
            print(f"depth {depth}: +{len(nk)} states, {n_nodes} total, {n_edges} edges, "
                  f"{len(sig_rep)} sigmas, {n_groups} groups", flush=True)
        runs.append((nk, ids))
        while len(runs) >= 2 and len(runs[-2][0]) <= 2 * len(runs[-1][0]):
            (ka, ia_), (kb, ib) = runs[-2], runs[-1]
            kk = np.concatenate([ka, kb])
            ii = np.concatenate([ia_, ib])
            o = np.argsort(kk, kind="stable")
            runs[-2:] = [(kk[o], ii[o])]
        frontier = ids
        frontier_codes = lc[ni]
        if n_nodes > max_states:
            truncated = True
            # sigmas of the unexplored frontier (so every node has one)
            env = to_state(frontier_codes)
            _bits, packed = sigma_of(frontier_codes, env)
            sig_list.append(np.array([sig_index.get(bytes(r.tobytes()), -1) for r in packed], dtype=np.int64))
            break
    keys = np.concatenate(keys_list)
    order = np.argsort(keys)
    dkeys_all = np.concatenate(e_dkey) if e_dkey else np.zeros(0, dtype=np.int64)
    pos = np.searchsorted(keys[order], dkeys_all)
    pos = np.minimum(pos, len(keys) - 1)
    found = keys[order][pos] == dkeys_all
    dst = np.where(found, order[pos], -1)
    codes = np.concatenate(codes_list)
    grp_all = np.concatenate(e_grp) if e_grp else np.zeros(0, dtype=np.int64)
    g_cls = np.concatenate(g_cls_l) if g_cls_l else np.zeros(0, dtype=np.int64)
    g_mode = np.concatenate(g_mode_l) if g_mode_l else np.zeros(0, dtype=np.int64)
    pgrp = np.concatenate(pgrp_list)
    omega_nodes = {v: np.nonzero(codes[:, var_names.index(v)] == cap)[0] for v, cap in caps.items()}
    src = np.concatenate(e_src) if e_src else np.zeros(0, dtype=np.int64)
    g = Graph(spec, var_names, domains, dict(caps), keys, codes, np.concatenate(depth_list),
              np.concatenate(parent_list), np.where(pgrp >= 0, g_cls[np.maximum(pgrp, 0)], -1).astype(np.int32),
              src, g_cls[grp_all].astype(np.int32), dst, g_mode[grp_all].astype(np.int8), stmts,
              sig=np.concatenate(sig_list) if sig_list else np.zeros(0, dtype=np.int64),
              sig_rep=np.asarray(sig_rep, dtype=np.int64), grp=grp_all,
              g_start=np.asarray(g_start, dtype=np.int64), g_count=np.asarray(g_count, dtype=np.int64),
              g_cls=g_cls, g_mode=g_mode,
              prop_first={p: (np.concatenate(x) if x else np.zeros(0, dtype=np.int64))
                          for p, x in prop_first.items()},
              combo_cls={r: (np.concatenate(x) if x else np.zeros((0, 4), dtype=np.int64))
                         for r, x in combo_l.items()},
              stmt_node=stmt_node, stmt_cls=stmt_cls, last_writer=last_writer, overlaps=overlaps,
              modes_seen=modes_seen, omega_nodes=omega_nodes,
              inc_at_omega={v: (np.concatenate(x) if x else np.zeros(0, dtype=np.int64))
                            for v, x in inc_omega.items()},
              omega_unsound=sorted(set(omega_unsound)), seconds=time.perf_counter() - t0,
              truncated=truncated, n_sigmas=len(sig_rep), sigma_seconds=t_sigma)
    for r in fs_resp:
        fc = np.zeros((g.n_states, 4), dtype=bool)
        for fr_, rows_ in fs_rows[r]:
            np.logical_or.at(fc, fr_, rows_)
        g.fs_combo[r] = fc
    return g


def edge_step(g: Graph, ab: Abstraction, edge: int) -> StepResult:
    """Re-run one edge (for reports)."""
    return tick_step(g, ab, int(g.src[edge]), int(g.cls[edge]))


def tick_step(g: Graph, ab: Abstraction, node: int, cls_i: int) -> StepResult:
    """Re-run one tick from a node under a class (reference numpy semantics)."""
    st = {v: np.array([val]) for v, val in g.state(node).items()}
    cls = ab.classes[cls_i]
    inp = {k: np.array([v]) for k, v in cls.inputs.items()}
    return step(g.spec, st, inp, g.stmts)
