"""Exact breadth-first exploration of the discrete state, vectorised, with per-state class reduction.

Each BFS level is processed as whole arrays. The state predicates of the symbolic tick are
evaluated on the frontier; states are grouped by their valuation (*sigma*, with the value
variables' values); per new sigma :class:`pss_check.engine.sigma.SigmaEngine` evaluates the tick's term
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

from .. import limits
from ..collectors import Collector, SigmaChunk, default_collectors
from .abstract import Abstraction
from .sigma import SigmaEngine, failsafe_ids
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


class StateCodec:
    """The discrete state as codes (per variable: the index of its value in its domain) and as
    one int64 key per state (mixed radix over the domains)."""

    def __init__(self, ab: Abstraction, caps: dict[str, int]) -> None:
        spec = self.spec = ab.spec
        self.caps = caps
        self.var_names = var_names = [v.name for v in spec.variables]
        self.domains: dict[str, list[Any]] = {}
        for var0 in spec.variables:
            if var0.type == BOOL:
                self.domains[var0.name] = [False, True]
            elif var0.kind == "counter":
                self.domains[var0.name] = list(range(caps.get(var0.name, limits.UNCAPPED_COUNTER_MAX) + 1))
            else:
                self.domains[var0.name] = ab.sym.value_domain(var0.name, var0.init)
        self.radix = np.array([len(self.domains[v]) for v in var_names], dtype=np.int64)
        self.mult = np.ones(len(var_names), dtype=np.int64)
        for j in range(len(var_names) - 2, -1, -1):
            self.mult[j] = self.mult[j + 1] * self.radix[j + 1]
        if float(np.prod(self.radix.astype(float))) >= 2.0**62:
            raise OverflowError("discrete state too large to pack into 64 bits")
        self.val_tables = {v: np.array(self.domains[v], dtype=float) for v in var_names
                           if spec.variable_by_name[v].kind == "value"}
        self.value_cols = [j for j, v in enumerate(var_names) if v in self.val_tables]

    def keys(self, codes: np.ndarray) -> np.ndarray:
        return codes @ self.mult

    def to_state(self, codes: np.ndarray) -> dict[str, np.ndarray]:
        st: dict[str, np.ndarray] = {}
        for j, v in enumerate(self.var_names):
            var = self.spec.variable_by_name[v]
            c = codes[:, j]
            if var.type == BOOL:
                st[v] = c.astype(bool)
            elif var.kind == "counter":
                st[v] = c
            else:
                st[v] = self.val_tables[v][c]
        return st

    def to_codes(self, st: dict[str, np.ndarray], n: int) -> np.ndarray:
        """Codes of states (counters clipped to their cap, ω); OverflowError outside a domain."""
        out = np.empty((n, len(self.var_names)), dtype=np.int64)
        for j, v in enumerate(self.var_names):
            var = self.spec.variable_by_name[v]
            x = st[v]
            if var.type == BOOL:
                out[:, j] = x.astype(np.int64)
            elif var.kind == "counter":
                if v in self.caps:
                    x = np.minimum(x, self.caps[v])
                if len(x) and (x.min() < 0 or x.max() >= self.radix[j]):
                    raise OverflowError(f"counter {v} left 0..{self.radix[j] - 1}")
                out[:, j] = x
            else:
                tbl = self.val_tables[v]
                idx = np.argmin(np.abs(x[:, None] - tbl[None, :]), axis=1)
                if not np.all(tbl[idx] == x):
                    raise OverflowError(f"value variable {v} took a value outside {self.domains[v]}")
                out[:, j] = idx
        return out


class Omega:
    """The saturated counters (ω = cap): the soundness of the abstraction at ω (predicates and
    updates checked against cap+1..cap+3, else ``omega_unsound``), the edges that count up from
    ω (for the adaptive caps of :func:`explore`), and the successors of a count-down from ω."""

    def __init__(self, caps: dict[str, int], var_names: list[str]) -> None:
        self.caps = caps
        self.cols = {v: var_names.index(v) for v in caps}
        self.unsound: list[str] = []
        self.inc: dict[str, list[np.ndarray]] = {v: [] for v in caps}

    def check_predicates(self, eng: SigmaEngine, codes: np.ndarray, env: dict[str, np.ndarray],
                         bits: np.ndarray) -> None:
        """The state predicates at ω must not change for the values just above the cap."""
        for v, j in self.cols.items():
            at = codes[:, j] == self.caps[v]
            if at.any():
                sub = {k: a[at] for k, a in env.items()}
                for off in (1, 2, 3):
                    sub2 = dict(sub)
                    sub2[v] = sub[v] + off
                    if not np.array_equal(eng.sigma_bits(sub2, int(at.sum())), bits[at]):
                        self.unsound.append(v)
                        break

    def count_down(self, eng: SigmaEngine, pre: np.ndarray, renv: dict[str, np.ndarray],
                   post: dict[str, np.ndarray], lcodes: np.ndarray, post_codes: np.ndarray,
                   edge0: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """For the edges (rows; the first has id ``edge0``) from a state at ω: records those that
        count up, checks the update at cap+1, and returns the extra successors of a count-down
        from ω (every value up to the cap) as (edge row, codes) pairs, counter by counter."""
        out: list[tuple[np.ndarray, np.ndarray]] = []
        for v, j in self.cols.items():
            cap = self.caps[v]
            at = np.nonzero(pre[:, j] == cap)[0]
            if not len(at):
                continue
            sub = {k: a[at] for k, a in renv.items()}
            sub2 = dict(sub)
            sub2[v] = sub[v] + 1
            p1 = post[v][at]
            p2 = eng.successors(sub2, lcodes[at])[v]
            self.inc[v].append(edge0 + at[p1 > cap])
            bad = (p2 != p1) & (p2 != p1 + 1)
            if bad.any():
                self.unsound.append(v)
            follows = (p2 == p1 + 1) & (p1 < cap)
            fa = at[follows]
            if len(fa):
                cnt = cap - p1[follows]
                rr = np.repeat(fa, cnt)
                vals = np.repeat(p1[follows], cnt) + 1 + (np.arange(len(rr)) - np.repeat(np.cumsum(cnt) - cnt, cnt))
                cc = post_codes[rr].copy()
                cc[:, j] = vals
                out.append((rr, cc))
        return out

    def finish(self, g: Graph) -> None:
        g.omega_nodes = {v: np.nonzero(g.codes[:, g.var_names.index(v)] == cap)[0] for v, cap in self.caps.items()}
        g.inc_at_omega = {v: (np.concatenate(x) if x else np.zeros(0, dtype=np.int64)) for v, x in self.inc.items()}
        g.omega_unsound = sorted(set(self.unsound))


class FreeVars:
    """The compositional ``free=`` mode (:mod:`pss_check.compose`): variables outside the explored
    component take each of a list of alternatives every tick (each state is stepped once per
    alternative) and are reset to the first alternative afterwards."""

    def __init__(self, free: dict[str, list[Any]], codec: StateCodec, init_vals: dict[str, np.ndarray]) -> None:
        var_names = codec.var_names
        self.cols = [j for j, v in enumerate(var_names) if v in free]
        n_alt = len(next(iter(free.values())))
        fc = codec.to_codes({v: np.array(free[v] if v in free else [init_vals[v][0]] * n_alt) for v in var_names},
                            n_alt)
        self.codes = fc[:, self.cols]

    @property
    def n_alt(self) -> int:
        return len(self.codes)

    def expand(self, nodes: np.ndarray, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each state once per alternative (its free variables replaced)."""
        n_alt = self.n_alt
        nodes = np.repeat(nodes, n_alt)
        codes = np.repeat(codes, n_alt, axis=0)
        codes[:, self.cols] = np.tile(self.codes, (len(codes) // n_alt, 1))
        return nodes, codes

    def reset(self, codes: np.ndarray) -> None:
        codes[:, self.cols] = self.codes[0]


class _Visited:
    """The visited set: key -> node id, as a few sorted runs merged LSM-style."""

    def __init__(self, keys: np.ndarray, ids: np.ndarray) -> None:
        self.runs: list[tuple[np.ndarray, np.ndarray]] = [(keys.copy(), ids)]

    def lookup(self, cand: np.ndarray) -> np.ndarray:
        """Node id of each key, -1 where not visited."""
        ids = np.full(len(cand), -1, dtype=np.int64)
        for rk, rid in self.runs:
            pos = np.searchsorted(rk, cand)
            pos = np.minimum(pos, len(rk) - 1)
            hit = rk[pos] == cand
            ids[hit] = rid[pos[hit]]
        return ids

    def add(self, keys: np.ndarray, ids: np.ndarray) -> None:
        """Add sorted, new keys."""
        runs = self.runs
        runs.append((keys, ids))
        while len(runs) >= 2 and len(runs[-2][0]) <= 2 * len(runs[-1][0]):
            (ka, ia_), (kb, ib) = runs[-2], runs[-1]
            kk = np.concatenate([ka, kb])
            ii = np.concatenate([ia_, ib])
            o = np.argsort(kk, kind="stable")
            runs[-2:] = [(kk[o], ii[o])]


class _SigmaTable:
    """Sigma (state-predicate bits, and the value variables' codes) -> sigma id, and per sigma its
    class groups: their start and count, and per group a representative class, the leaf codes
    (the guarded value selected for every variable) and the mode. Each new sigma is evaluated
    on every class once, and handed to the collectors."""

    def __init__(self, eng: SigmaEngine, codec: StateCodec, omega: Omega, collectors: list[Collector]) -> None:
        self.eng, self.codec, self.omega, self.collectors = eng, codec, omega, collectors
        self.index: dict[bytes, int] = {}
        self.rep: list[int] = []
        self.g_start: list[int] = []
        self.g_count: list[int] = []
        self.g_cls: list[np.ndarray] = []
        self.g_mode: list[np.ndarray] = []
        self.g_codes_l: list[np.ndarray] = []
        self.g_codes = np.zeros((0, len(codec.var_names)), dtype=np.int64)
        self.n_groups = 0
        self.chunk = max(1, limits.SIGMA_CHUNK_CELLS // max(eng.K, 1))
        self.seconds = 0.0

    def key(self, codes: np.ndarray, env: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(bits, key bytes matrix) of states."""
        bits = self.eng.sigma_bits(env, len(codes))
        self.omega.check_predicates(self.eng, codes, env, bits)
        packed = np.packbits(bits, axis=1)
        if self.codec.value_cols:
            packed = np.concatenate([packed, codes[:, self.codec.value_cols].astype(np.uint8)], axis=1)
        return bits, packed

    def ids(self, nodes: np.ndarray, codes: np.ndarray, env: dict[str, np.ndarray]) -> np.ndarray:
        """The sigma id of each state, adding the new sigmas (represented by their first state)."""
        bits, packed = self.key(codes, env)
        pv = np.ascontiguousarray(packed).view(np.dtype((np.void, packed.shape[1]))).ravel()
        u, first, inv = np.unique(pv, return_index=True, return_inverse=True)
        ids_u = np.empty(len(u), dtype=np.int64)
        new_at: list[int] = []
        for k, key in enumerate(u.tolist()):
            sidx = self.index.get(key)
            if sidx is None:
                sidx = self.index[key] = len(self.rep)
                self.rep.append(int(nodes[first[k]]))
                new_at.append(k)
            ids_u[k] = sidx
        if new_at:
            na = first[np.array(new_at)]
            self._add(bits[na], nodes[na], {k: a[na] for k, a in env.items()})
        return ids_u[inv.reshape(-1)]

    def known_ids(self, codes: np.ndarray) -> np.ndarray:
        """The sigma id of each state, -1 for a sigma not seen (the unexplored frontier)."""
        _bits, packed = self.key(codes, self.codec.to_state(codes))
        return np.array([self.index.get(bytes(r.tobytes()), -1) for r in packed], dtype=np.int64)

    def _add(self, bits: np.ndarray, rep_nodes: np.ndarray, rep_env: dict[str, np.ndarray]) -> None:
        ts = time.perf_counter()
        for c0 in range(0, len(bits), self.chunk):
            part = slice(c0, c0 + self.chunk)
            ch = self._evaluate(bits[part], rep_nodes[part], {k: v[part] for k, v in rep_env.items()})
            for col in self.collectors:
                col.add(ch)
        self.g_codes = np.concatenate(self.g_codes_l)
        self.seconds += time.perf_counter() - ts

    def _evaluate(self, b: np.ndarray, reps: np.ndarray, env: dict[str, np.ndarray]) -> SigmaChunk:
        """Evaluate new sigmas on every class and group the classes by their effect."""
        eng = self.eng
        ns, K = len(b), eng.K
        memo = eng.evaluate(b)
        lc = eng.leaf_codes(memo, ns)
        mode = eng.mode_of(memo, ns)
        gk = np.zeros((ns, K), dtype=np.int64)
        m = 1
        for j, rad in enumerate(eng.radix):
            gk += lc[:, :, j] * m
            m *= rad
        gk += mode * m
        if m * len(eng.spec.modes) >= 2**62:  # pragma: no cover
            raise OverflowError("too many guarded values to key the class groups")
        fsv = eng.evaluate_failsafe(b) if eng.fs_props else {}
        inv_l: list[np.ndarray] = []
        n_l: list[int] = []
        for i in range(ns):
            _u, first, inv = np.unique(gk[i], return_index=True, return_inverse=True)
            G = len(first)
            self.g_start.append(self.n_groups)
            self.g_count.append(G)
            self.g_cls.append(first.astype(np.int64))
            self.g_codes_l.append(lc[i, first, :])
            self.g_mode.append(mode[i, first])
            self.n_groups += G
            inv_l.append(inv)
            n_l.append(G)
        return SigmaChunk(memo, reps, env, mode, fsv, inv_l, n_l)


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


class _Search:
    """The breadth-first search of :func:`_explore`, level by level, a chunk of states at a time."""

    def __init__(self, ab: Abstraction, props: list[tuple[str, Any]], caps: dict[str, int], chunk_rows: int,
                 verbose: bool, free: dict[str, list[Any]] | None) -> None:
        self.t0 = time.perf_counter()
        spec = self.spec = ab.spec
        self.stmts = number_statements(spec)
        resp_ids = {pid[: -len("/trigger")] for pid, _e in props if pid.endswith("/trigger")}
        self.eng = eng = SigmaEngine(ab, props, resp_ids, failsafe_ids(spec, props))
        self.caps = caps
        self.verbose = verbose
        self.codec = codec = StateCodec(ab, caps)
        self.omega = Omega(caps, codec.var_names)
        self.collectors = default_collectors(eng, resp_ids, len(spec.modes))
        self.sigmas = _SigmaTable(eng, codec, self.omega, self.collectors)
        init_vals = {v.name: np.array([v.init]) for v in spec.variables}
        self.free: FreeVars | None = None
        if free:
            self.free = FreeVars(free, codec, init_vals)
            for v in free:
                init_vals[v] = np.array([free[v][0]])
        self.init_codes = codec.to_codes(init_vals, 1)
        keys0 = codec.keys(self.init_codes)
        self.codes_l, self.keys_l = [self.init_codes], [keys0]
        self.depth_l = [np.zeros(1, dtype=np.int32)]
        self.parent_l = [np.full(1, -1, dtype=np.int64)]
        self.pgrp_l = [np.full(1, -1, dtype=np.int64)]
        self.sig_l: list[np.ndarray] = []
        self.visited = _Visited(keys0, np.zeros(1, dtype=np.int64))
        self.n_nodes = 1
        self.e_src: list[np.ndarray] = []
        self.e_grp: list[np.ndarray] = []
        self.e_dkey: list[np.ndarray] = []
        self.n_edges = 0
        self.truncated = False
        self.chunk = max(1, chunk_rows // (8 * (self.free.n_alt if self.free is not None else 1)))

    def run(self, max_states: int) -> None:
        frontier = np.zeros(1, dtype=np.int64)
        frontier_codes = self.init_codes
        depth = 0
        while len(frontier):
            level_new = [self._expand(frontier[c0:c0 + self.chunk], frontier_codes[c0:c0 + self.chunk])
                         for c0 in range(0, len(frontier), self.chunk)]
            lk = np.concatenate([x[0] for x in level_new])
            if not len(lk):
                break
            lc = np.concatenate([x[1] for x in level_new])
            ls = np.concatenate([x[2] for x in level_new])
            lg = np.concatenate([x[3] for x in level_new])
            nk, ni = np.unique(lk, return_index=True)
            ids = np.arange(self.n_nodes, self.n_nodes + len(nk), dtype=np.int64)
            self.n_nodes += len(nk)
            depth += 1
            self.codes_l.append(lc[ni])
            self.keys_l.append(nk)
            self.depth_l.append(np.full(len(nk), depth, dtype=np.int32))
            self.parent_l.append(ls[ni])
            self.pgrp_l.append(lg[ni])
            if self.verbose:
                print(f"depth {depth}: +{len(nk)} states, {self.n_nodes} total, {self.n_edges} edges, "
                      f"{len(self.sigmas.rep)} sigmas, {self.sigmas.n_groups} groups", flush=True)
            self.visited.add(nk, ids)
            frontier = ids
            frontier_codes = lc[ni]
            if self.n_nodes > max_states:
                self.truncated = True
                self.sig_l.append(self.sigmas.known_ids(frontier_codes))  # so every node has a sigma
                break

    def _expand(self, fr: np.ndarray, frc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step a chunk of frontier states (nodes ``fr``, codes ``frc``) with one class per group;
        record the edges; return the successors not visited yet: (keys, codes, source, group),
        one per key."""
        if self.free is not None:
            fr, frc = self.free.expand(fr, frc)
        env = self.codec.to_state(frc)
        sid = self.sigmas.ids(fr, frc, env)
        self.sig_l.append(sid)
        for col in self.collectors:
            col.states(fr, sid)
        all_codes, all_src, all_grp = self._successors(fr, frc, env, sid)
        all_keys = self.codec.keys(all_codes)
        self.e_src.append(all_src)
        self.e_grp.append(all_grp)
        self.e_dkey.append(all_keys)
        self.n_edges += len(all_src)
        uk, fi = np.unique(all_keys, return_index=True)
        new = self.visited.lookup(uk) < 0
        return uk[new], all_codes[fi[new]], all_src[fi[new]], all_grp[fi[new]]

    def _successors(self, fr: np.ndarray, frc: np.ndarray, env: dict[str, np.ndarray],
                    sid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(codes, source node, group) of every successor: one per (state, class group), then
        the extra ones of a count-down from ω."""
        sg = self.sigmas
        gs = np.asarray(sg.g_start, dtype=np.int64)[sid]
        gc = np.asarray(sg.g_count, dtype=np.int64)[sid]
        rows_src_local = np.repeat(np.arange(len(fr)), gc)
        off = np.arange(len(rows_src_local)) - np.repeat(np.cumsum(gc) - gc, gc)
        grp = np.repeat(gs, gc) + off
        renv = {k: a[rows_src_local] for k, a in env.items()}
        lcodes = sg.g_codes[grp]
        post = self.eng.successors(renv, lcodes)
        post_codes = self.codec.to_codes(post, len(grp))
        if self.free is not None:
            self.free.reset(post_codes)
        rows_src = fr[rows_src_local]
        extra = self.omega.count_down(self.eng, frc[rows_src_local], renv, post, lcodes, post_codes, self.n_edges)
        if not extra:
            return post_codes, rows_src, grp
        return (np.concatenate([post_codes, *[cc for _rr, cc in extra]]),
                np.concatenate([rows_src, *[rows_src[rr] for rr, _cc in extra]]),
                np.concatenate([grp, *[grp[rr] for rr, _cc in extra]]))

    def graph(self) -> Graph:
        keys = np.concatenate(self.keys_l)
        order = np.argsort(keys)
        dkeys_all = _cat(self.e_dkey)
        pos = np.searchsorted(keys[order], dkeys_all)
        pos = np.minimum(pos, len(keys) - 1)
        found = keys[order][pos] == dkeys_all
        dst = np.where(found, order[pos], -1)
        grp_all = _cat(self.e_grp)
        sg = self.sigmas
        g_cls = _cat(sg.g_cls)
        g_mode = _cat(sg.g_mode)
        pgrp = np.concatenate(self.pgrp_l)
        codec = self.codec
        g = Graph(self.spec, codec.var_names, codec.domains, dict(self.caps), keys, np.concatenate(self.codes_l),
                  np.concatenate(self.depth_l), np.concatenate(self.parent_l),
                  np.where(pgrp >= 0, g_cls[np.maximum(pgrp, 0)], -1).astype(np.int32),
                  _cat(self.e_src), g_cls[grp_all].astype(np.int32), dst, g_mode[grp_all].astype(np.int8), self.stmts,
                  sig=_cat(self.sig_l), sig_rep=np.asarray(sg.rep, dtype=np.int64), grp=grp_all,
                  g_start=np.asarray(sg.g_start, dtype=np.int64), g_count=np.asarray(sg.g_count, dtype=np.int64),
                  g_cls=g_cls, g_mode=g_mode, seconds=time.perf_counter() - self.t0, truncated=self.truncated,
                  n_sigmas=len(sg.rep), sigma_seconds=sg.seconds)
        self.omega.finish(g)
        for col in self.collectors:
            col.finish(g)
        return g


def _explore(ab: Abstraction, props: list[tuple[str, Any]], max_states: int, caps: dict[str, int],
             chunk_rows: int, verbose: bool, free: dict[str, list[Any]] | None = None) -> Graph:
    """One exploration with fixed caps. ``free``: variables outside the explored component,
    name -> alternative values (one list entry per alternative, all lists of equal length):
    every tick, each state is stepped with each alternative for them, and they are reset to the
    first alternative afterwards (an over-approximation used by :mod:`pss_check.compose`)."""
    search = _Search(ab, props, caps, chunk_rows, verbose, free)
    search.run(max_states)
    return search.graph()


def edge_step(g: Graph, ab: Abstraction, edge: int) -> StepResult:
    """Re-run one edge (for reports)."""
    return tick_step(g, ab, int(g.src[edge]), int(g.cls[edge]))


def tick_step(g: Graph, ab: Abstraction, node: int, cls_i: int) -> StepResult:
    """Re-run one tick from a node under a class (reference numpy semantics)."""
    st = {v: np.array([val]) for v, val in g.state(node).items()}
    cls = ab.classes[cls_i]
    inp = {k: np.array([v]) for k, v in cls.inputs.items()}
    return step(g.spec, st, inp, g.stmts)
