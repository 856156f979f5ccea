"""Exact breadth-first exploration of the discrete state under the input classes, vectorised.

Whole frontiers are stepped at once: a frontier of F states times the K input classes is one
call of :func:`pss_check.vec.step` on F*K rows. States are packed into int64 keys (mixed
radix); the visited set is a few sorted arrays merged LSM-style.

**Counter saturation.** A counter compared and assigned only against constants behaves the
same for every value at or above ``cap = max(those constants, init) + 2 + (number of its
assignments)``. Its abstract domain is 0..cap, where ``cap`` stands for "cap or more" (ω).
Stepping from ω uses the value ``cap`` and checks (by a second step from ``cap + 1``) that every
branch decision is the same; a successor ``cap - j`` reached by counting down from ω may
concretely be anything from ``cap - j`` up, so every value ``cap - j .. cap`` is a successor.
The exploration is then a sound over-approximation, exact on every state without ω; verdicts
that depend on an ω state are tagged with the counter (``saturated``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import BOOL, Compare, Const, Name, walk
from pss_spec.model import Assign, If, Spec, Stmt

from .abstract import Abstraction
from .vec import StepResult, VecEval, number_statements, step

__all__ = ["Graph", "explore"]


@dataclass
class Graph:
    spec: Spec
    var_names: list[str]
    domains: dict[str, list[Any]]  # value vars: the values; counters: 0..cap; flags: F/T
    caps: dict[str, int]           # saturated counters
    keys: np.ndarray               # node id -> key
    codes: np.ndarray              # node id x var -> code
    depth: np.ndarray
    parent: np.ndarray             # node id -> parent node id (-1 for the initial state)
    parent_cls: np.ndarray
    src: np.ndarray                # edges (valid input classes only)
    cls: np.ndarray
    dst: np.ndarray
    mode: np.ndarray               # edge -> mode index
    props: dict[str, np.ndarray]   # property id -> per-edge truth (response: "id/trigger")
    stmt_ran: np.ndarray           # statement id -> first edge that ran it (-1: never)
    last_writer_edge: dict[tuple[str, int], int]  # (channel, stmt) -> first edge it was last writer
    overlaps: dict[tuple[int, int, str], int]  # (stmt a, stmt b, channel) -> first edge
    stmts: list[tuple[Stmt, str]]
    omega_nodes: dict[str, np.ndarray] = field(default_factory=dict)
    inc_at_omega: dict[str, np.ndarray] = field(default_factory=dict)  # edges that count up from ω
    omega_unsound: list[str] = field(default_factory=list)
    seconds: float = 0.0
    truncated: bool = False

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
    """Caps for the counters that are compared and assigned only with constants."""
    params = {p.name: p.value for p in spec.parameters}
    ev = VecEval(spec)
    caps: dict[str, int] = {}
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
        if ok:
            caps[v.name] = int(max(abs(c) for c in consts)) + 2 + n_assign
    return caps


def explore(ab: Abstraction, props: list[tuple[str, Any]], max_states: int = 5_000_000,
            sat: bool = True, chunk_rows: int = 1_000_000, verbose: bool = False) -> Graph:
    """Explore every state reachable from reset under the classes of ``ab``.

    ``props``: (id, expr) pairs evaluated on every edge (over-tick property expressions)."""
    t0 = time.perf_counter()
    spec = ab.spec
    stmts = number_statements(spec)
    var_names = [v.name for v in spec.variables]
    caps = saturation_caps(spec, [e for _i, e in props]) if sat else {}
    domains: dict[str, list[Any]] = {}
    for var0 in spec.variables:
        if var0.type == BOOL:
            domains[var0.name] = [False, True]
        elif var0.kind == "counter":
            domains[var0.name] = list(range(caps.get(var0.name, 100_000) + 1))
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
    inputs = ab.input_arrays()
    K = len(ab.classes)

    def to_state(codes: np.ndarray) -> dict[str, np.ndarray]:
        st: dict[str, np.ndarray] = {}
        for j, v in enumerate(var_names):
            var = spec.variable_by_name[v]
            c = codes[:, j]
            if var.type == BOOL:
                st[v] = c.astype(bool)
            elif var.kind == "counter":
                st[v] = c.astype(np.int64)
            else:
                st[v] = val_tables[v][c]
        return st

    def to_codes(st: dict[str, np.ndarray]) -> np.ndarray:
        out = np.empty((len(next(iter(st.values()))), len(var_names)), dtype=np.int64)
        for j, v in enumerate(var_names):
            var = spec.variable_by_name[v]
            x = st[v]
            if var.type == BOOL:
                out[:, j] = x.astype(np.int64)
            elif var.kind == "counter":
                if v in caps:
                    x = np.minimum(x, caps[v])
                if (x < 0).any() or (x >= radix[j]).any():
                    raise OverflowError(f"counter {v} left 0..{radix[j] - 1}")
                out[:, j] = x
            else:
                tbl = val_tables[v]
                idx = np.searchsorted(tbl, x) if False else np.argmin(np.abs(x[:, None] - tbl[None, :]), axis=1)
                if not np.all(tbl[idx] == x):
                    raise OverflowError(f"value variable {v} took a value outside {domains[v]}")
                out[:, j] = idx
        return out

    init_codes = to_codes({v.name: np.array([v.init]) for v in spec.variables})
    codes_list = [init_codes]
    keys_list = [init_codes @ mult]
    depth_list = [np.zeros(1, dtype=np.int32)]
    parent_list = [np.full(1, -1, dtype=np.int64)]
    pcls_list = [np.full(1, -1, dtype=np.int32)]
    runs: list[tuple[np.ndarray, np.ndarray]] = [(keys_list[0].copy(), np.zeros(1, dtype=np.int64))]
    n_nodes = 1
    e_src: list[np.ndarray] = []
    e_cls: list[np.ndarray] = []
    e_dkey: list[np.ndarray] = []
    e_mode: list[np.ndarray] = []
    e_props: dict[str, list[np.ndarray]] = {pid: [] for pid, _e in props}
    stmt_ran = np.full(len(stmts), -1, dtype=np.int64)
    last_writer_edge: dict[tuple[str, int], int] = {}
    overlaps: dict[tuple[int, int, str], int] = {}
    inc_omega: dict[str, list[np.ndarray]] = {v: [] for v in caps}
    omega_unsound: list[str] = []
    apply_ids = [i for i, (s, _l) in enumerate(stmts) if type(s).__name__ == "Apply"]
    n_edges = 0
    frontier = np.zeros(1, dtype=np.int64)  # node ids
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

    chunk = max(1, chunk_rows // max(K, 1))
    pending: list[tuple[np.ndarray, np.ndarray]] = []
    level_new: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    while len(frontier) or pending:
        if not pending:
            pending = [(frontier[i:i + chunk], frontier_codes[i:i + chunk]) for i in range(0, len(frontier), chunk)]
            frontier = np.zeros(0, dtype=np.int64)
        fr, frc = pending.pop(0)
        F = len(fr)
        rows_src = np.repeat(fr, K)
        rows_cls = np.tile(np.arange(K, dtype=np.int32), F)
        rcodes = np.repeat(frc, K, axis=0)
        st = to_state(rcodes)
        inp = {k: np.tile(v, F) for k, v in inputs.items()}
        res = step(spec, st, inp, stmts)
        post_codes = to_codes(res.post)
        extra_src: list[np.ndarray] = []
        extra_cls: list[np.ndarray] = []
        extra_codes: list[np.ndarray] = []
        for cv, cap in caps.items():
            v = cv
            j = var_names.index(v)
            at = np.nonzero(rcodes[:, j] == cap)[0]
            if not len(at):
                continue
            st2 = {k: a[at] for k, a in st.items()}
            st2[v] = st2[v] + 1
            res2 = step(spec, st2, {k: a[at] for k, a in inp.items()}, stmts)
            if not np.array_equal(res2.ran, res.ran[at]):
                omega_unsound.append(v)
            p1 = res.post[v][at]
            p2 = res2.post[v]
            inc_omega[v].append(n_edges + at[(p1 > cap)])
            follows = (p2 != p1) & (p1 < cap)
            for r in np.nonzero(follows)[0]:
                row = at[r]
                for val in range(int(p1[r]) + 1, cap + 1):
                    c = post_codes[row].copy()
                    c[j] = val
                    extra_src.append(np.array([rows_src[row]]))
                    extra_cls.append(np.array([rows_cls[row]], dtype=np.int32))
                    extra_codes.append(c[None, :])
        # coverage and overlaps (first edge = shortest witness)
        first = np.argmax(res.ran, axis=0)
        anyr = res.ran.any(axis=0)
        new_cov = anyr & (stmt_ran < 0)
        stmt_ran[new_cov] = n_edges + first[new_cov]
        for c, lw in res.last_writer.items():
            for sid in np.unique(lw):
                if (c, int(sid)) not in last_writer_edge:
                    last_writer_edge[(c, int(sid))] = n_edges + int(np.argmax(lw == sid))
        for ia, a in enumerate(apply_ids):
            for b in apply_ids[ia + 1:]:
                va, vb = res.apply_values.get(a, {}), res.apply_values.get(b, {})
                for ch in set(va) & set(vb):
                    if (a, b, ch) in overlaps:
                        continue
                    both = res.ran[:, a] & res.ran[:, b] & (va[ch] != vb[ch])
                    if both.any():
                        overlaps[(a, b, ch)] = n_edges + int(np.argmax(both))
        ev = res.evaluator
        ev.pre, ev.out, ev.mode = st, res.out, res.mode
        for pid, e in props:
            e_props[pid].append(np.broadcast_to(np.asarray(ev.visit(e), dtype=bool), (len(rows_src),)).copy())
        e_src.append(rows_src)
        e_cls.append(rows_cls)
        dkeys = post_codes @ mult
        e_dkey.append(dkeys)
        e_mode.append(res.mode)
        n_edges += len(rows_src)
        if extra_src:
            xs, xc, xcodes = np.concatenate(extra_src), np.concatenate(extra_cls), np.concatenate(extra_codes)
            e_src.append(xs)
            e_cls.append(xc)
            e_dkey.append(xcodes @ mult)
            e_mode.append(np.full(len(xs), -1, dtype=np.int8))  # duplicates of an edge above
            for lst in e_props.values():
                lst.append(np.zeros(len(xs), dtype=bool))
            n_edges += len(xs)
            all_codes = np.concatenate([post_codes, xcodes])
            all_src = np.concatenate([rows_src, xs])
            all_cls = np.concatenate([rows_cls, xc])
        else:
            all_codes, all_src, all_cls = post_codes, rows_src, rows_cls
        all_keys = all_codes @ mult
        uk, first_idx = np.unique(all_keys, return_index=True)
        known = lookup(uk)
        new = known < 0
        level_new.append((uk[new], all_codes[first_idx[new]], all_src[first_idx[new]],
                          all_cls[first_idx[new]].astype(np.int32)))
        if pending:
            continue
        # end of a BFS level: register its new states (first discovery = shortest path)
        lk = np.concatenate([x[0] for x in level_new])
        lc = np.concatenate([x[1] for x in level_new])
        ls = np.concatenate([x[2] for x in level_new])
        lcl = np.concatenate([x[3] for x in level_new])
        level_new = []
        uk2, fi2 = np.unique(lk, return_index=True)
        nk, ni = uk2, fi2
        all_codes, all_src, all_cls = lc, ls, lcl
        ids = np.arange(n_nodes, n_nodes + len(nk), dtype=np.int64)
        n_nodes += len(nk)
        depth += 1
        codes_list.append(all_codes[ni])
        keys_list.append(nk)
        depth_list.append(np.full(len(nk), depth, dtype=np.int32))
        parent_list.append(all_src[ni])
        pcls_list.append(all_cls[ni].astype(np.int32))
        if verbose:
            print(f"depth {depth}: +{len(nk)} states, {n_nodes} total, {n_edges} edges", flush=True)
        runs.append((nk, ids))
        while len(runs) >= 2 and len(runs[-2][0]) <= 2 * len(runs[-1][0]):
            (ka, ia_), (kb, ib) = runs[-2], runs[-1]
            kk = np.concatenate([ka, kb])
            ii = np.concatenate([ia_, ib])
            o = np.argsort(kk, kind="stable")
            runs[-2:] = [(kk[o], ii[o])]
        frontier = ids
        frontier_codes = all_codes[ni]
        if n_nodes > max_states:
            truncated = True
            break
    keys = np.concatenate(keys_list)
    order = np.argsort(keys)
    dkeys_all = np.concatenate(e_dkey)
    pos = np.searchsorted(keys[order], dkeys_all)
    pos = np.minimum(pos, len(keys) - 1)
    found = keys[order][pos] == dkeys_all
    dst = np.where(found, order[pos], -1)
    codes = np.concatenate(codes_list)
    omega_nodes = {v: np.nonzero(codes[:, var_names.index(v)] == cap)[0] for v, cap in caps.items()}
    g = Graph(spec, var_names, domains, caps, keys, codes, np.concatenate(depth_list),
              np.concatenate(parent_list), np.concatenate(pcls_list), np.concatenate(e_src),
              np.concatenate(e_cls), dst, np.concatenate(e_mode),
              {pid: np.concatenate(v) for pid, v in e_props.items()}, stmt_ran, last_writer_edge,
              overlaps, stmts, omega_nodes,
              {v: (np.concatenate(x) if x else np.zeros(0, dtype=np.int64)) for v, x in inc_omega.items()},
              sorted(set(omega_unsound)), time.perf_counter() - t0, truncated)
    return g


def edge_step(g: Graph, ab: Abstraction, edge: int) -> StepResult:
    """Re-run one edge (for reports)."""
    st = {v: np.array([val]) for v, val in g.state(int(g.src[edge])).items()}
    cls = ab.classes[int(g.cls[edge])]
    inp = {k: np.array([v]) for k, v in cls.inputs.items()}
    return step(g.spec, st, inp, g.stmts)
