"""Per-state class reduction: the tick's behaviour as a function of (state predicates, input class).

Every condition, assigned value, the mode, statement coverage and every property of one tick is
a boolean term over input atoms and *state predicates* (:class:`pss_check.engine.abstract.SymTick`).
For a discrete state, the valuation of all state predicates is its **sigma**; every state with
the same sigma (and the same values of the value variables) makes the same branch decisions for
every input class. So, per distinct sigma (cached), the term DAG is evaluated on the whole
class x feature matrix at once (numpy, no solver: the classes are exactly the satisfiable
feature valuations, found once by z3), and the classes are grouped by what they do to the
state: which guarded value of every variable the tick selects, and the mode. Each state is then
stepped only with one representative class per group. Properties are decided per sigma: an
invariant fails in a state iff some class violates it under the state's sigma.

State expressions (``("s", expr)`` leaves of the symbolic tick, and the state predicates) are
typed :mod:`pss_spec.expr` trees over the state variables, evaluated on arrays of states by the
numpy backend :class:`pss_check.engine.vec.VecEval` (:func:`state_eval`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pss_spec.expr import BOOL, Expr
from pss_spec.model import Apply, Assign, If, Spec

from .. import limits
from .abstract import Abstraction, Unsupported, _atoms_of, eval_terms
from .vec import VecEval, number_statements

__all__ = ["SigmaEngine", "SigmaTables", "failsafe_ids", "state_eval"]


def failsafe_ids(spec: Spec, props: Iterable[tuple[str, Any]]) -> set[str]:
    """The ids of ``props`` (``P`` and ``P/trigger``) whose property is decided with fail-safe
    ticks: every property of the spec except those with ``assume: valid_inputs``."""
    by = {p.id: p for p in spec.properties}
    out: set[str] = set()
    for pid, _e in props:
        p = by.get(pid[: -len("/trigger")] if pid.endswith("/trigger") else pid)
        if p is not None and not p.assumes_valid_inputs:
            out.add(pid)
    return out


def state_eval(spec: Spec, key: Expr, env: Mapping[str, Any]) -> Any:
    """Evaluate a state expression (as built by the symbolic tick) on arrays of states
    (``env``: variable name -> values)."""
    return VecEval(spec, state=dict(env)).visit(key)


@dataclass
class SigmaTables:
    """Per-sigma results, appended batch by batch (sigma ids are in discovery = BFS order)."""

    g_start: list[int]          # sigma -> first group id
    g_count: list[int]          # sigma -> number of groups
    g_cls: list[int]            # group -> representative class
    g_codes: list[np.ndarray]   # group -> leaf code per variable (chunks)
    g_mode: list[int]           # group -> mode index
    g_combo_cls: dict[str, list[np.ndarray]]  # response id -> group x 4 class (-1: combo absent)
    first_cls: dict[str, list[int]]           # invariant/reachable id -> sigma -> class (-1 none)


class SigmaEngine:
    """Evaluates the symbolic tick per sigma; see the module docstring."""

    def __init__(self, ab: Abstraction, props: list[tuple[str, Any]], response_ids: set[str],
                 failsafe: Iterable[str] = ()) -> None:
        """``failsafe``: the ids in ``props`` also evaluated on the fail-safe tick
        (:meth:`evaluate_failsafe`; see :func:`failsafe_ids`)."""
        spec = ab.spec
        sym = ab.sym
        self.ab = ab
        self.spec = spec
        terms = sym.terms
        self.terms = terms
        self.K = len(ab.classes)
        self.var_names = [v.name for v in spec.variables]
        sym.prop_ctx = True
        self.props: list[tuple[str, int]] = [(pid, sym.prop_term(e)) for pid, e in props]
        fs_ids = set(failsafe)
        # built before the predicates are collected: the held state's predicates are sigma's too
        self.fs_props: list[tuple[str, int]] = [(pid, sym.failsafe_prop_term(e)) for pid, e in props
                                                 if pid in fs_ids]
        nodes = terms.nodes
        self.pred_ids = [i for i, n in enumerate(nodes) if n[0] == "s"]
        self.pred_keys: list[Expr] = [nodes[i][1] for i in self.pred_ids]
        # targets ------------------------------------------------------------------------
        self.leaves: dict[str, list[tuple[int, Any]]] = {v: list(sym.state[v]) for v in self.var_names}
        self.mode_leaves = [(g, spec.modes.index(str(leaf[1]))) for g, leaf in sym.mode]
        self.stmts = number_statements(spec)
        self.pcs = list(sym.pcs)
        assert len(self.pcs) == len(self.stmts)
        self.response_ids = response_ids
        targets: list[int] = []
        for v in self.var_names:
            for g, leaf in self.leaves[v]:
                targets.append(g)
                if leaf[0] == "b":
                    targets.append(int(leaf[1]))
        targets += [g for g, _m in self.mode_leaves] + self.pcs + [t for _p, t in self.props]
        # the DAG below the targets, stopping at pure (input-only) nodes
        need: set[int] = set()
        pure_need: set[int] = set()
        stack = list(targets)
        while stack:
            t = stack.pop()
            if t in need or t in pure_need or t <= 1:
                continue
            if terms.pure[t]:
                pure_need.add(t)
                continue
            need.add(t)
            n = nodes[t]
            if n[0] in ("not", "and"):
                stack.extend(int(c) for c in n[1:])
        self.order = sorted(need)
        self.pure_ids = sorted(pure_need)
        pure_vals = eval_terms(sym, self.pure_ids, ab.input_arrays()) if self.K else np.zeros((0, 0), bool)
        self.pure_col = {t: pure_vals[:, j] for j, t in enumerate(self.pure_ids)}
        self.pred_pos = {t: j for j, t in enumerate(self.pred_ids)}
        # leaf codes: 2 * leaf index + bit (the value of a boolean leaf)
        self.radix = [2 * len(self.leaves[v]) for v in self.var_names]
        # writers per channel (for last-writer) and the command writers compared for overlaps: every
        # Apply, and every `set:` on a command channel (the same conflict in the other spelling)
        self.apply_ids = [i for i, (s, _l) in enumerate(self.stmts)
                          if isinstance(s, Apply) or (isinstance(s, Assign) and s.target_kind != "var")]
        self.writers: dict[str, list[int]] = {c: [] for c in spec.commands}
        for i, (s, _l) in enumerate(self.stmts):
            if isinstance(s, Assign) and s.target_kind != "var":
                self.writers[s.target].append(i)
            elif isinstance(s, Apply):
                for a in spec.output_by_name[s.output].assigns:
                    self.writers[a.target].append(i)
        self.apply_expr: dict[tuple[int, str], Any] = {}
        for i in self.apply_ids:
            s = self.stmts[i][0]
            if isinstance(s, Assign):
                self.apply_expr[(i, s.target)] = s.expr
                continue
            assert isinstance(s, Apply)
            for a in spec.output_by_name[s.output].assigns:
                self.apply_expr[(i, a.target)] = a.expr
        self.inputs = ab.input_arrays()
        self._failsafe_setup()

    # ---- the fail-safe tick ---------------------------------------------------------
    def _failsafe_setup(self) -> None:
        """The DAG below the fail-safe property terms; their input atoms are free: every
        valuation of them is one column (a fail-safe tick's inputs are invalid)."""
        nodes = self.terms.nodes
        need: set[int] = set()
        pure: set[int] = set()
        stack = [t for _p, t in self.fs_props]
        while stack:
            t = stack.pop()
            if t in need or t in pure or t <= 1:
                continue
            if self.terms.pure[t]:
                pure.add(t)
                continue
            need.add(t)
            n = nodes[t]
            if n[0] in ("not", "and"):
                stack.extend(int(c) for c in n[1:])
        atoms = sorted({a for t in pure for a in _atoms_of(self.ab.sym, t)})
        if len(atoms) > limits.MAX_FAILSAFE_ATOMS:
            raise Unsupported(f"the properties read {len(atoms)} input atoms on a fail-safe tick "
                              f"(more than {limits.MAX_FAILSAFE_ATOMS})")
        V = 1 << len(atoms)
        col = {a: ((np.arange(V) >> j) & 1).astype(bool) for j, a in enumerate(atoms)}
        vals: dict[int, np.ndarray] = {0: np.zeros(V, bool), 1: np.ones(V, bool)}

        def go(t: int) -> np.ndarray:
            if t not in vals:
                n = nodes[t]
                vals[t] = col[int(n[1])] if n[0] == "a" else (~go(int(n[1])) if n[0] == "not"
                                                                else go(int(n[1])) & go(int(n[2])))
            return vals[t]

        self.fs_pure = {t: go(t) for t in sorted(pure)}
        self.fs_order = sorted(need)
        self.fs_V = V

    def evaluate_failsafe(self, bits: np.ndarray) -> dict[str, np.ndarray]:
        """Each fail-safe property term as an (n_sigma x 2^atoms) boolean array: its value on a
        fail-safe tick from a state with these predicate bits, per valuation of its input atoms."""
        ns, V = bits.shape[0], self.fs_V
        memo: dict[int, np.ndarray] = {0: np.zeros((ns, V), bool), 1: np.ones((ns, V), bool)}
        nodes = self.terms.nodes
        for t, c in self.fs_pure.items():
            memo[t] = np.broadcast_to(c[None, :], (ns, V))
        for t in self.fs_order:
            n = nodes[t]
            if n[0] == "s":
                memo[t] = np.broadcast_to(bits[:, self.pred_pos[t]][:, None], (ns, V))
            elif n[0] == "not":
                memo[t] = ~memo[int(n[1])]
            else:
                memo[t] = memo[int(n[1])] & memo[int(n[2])]
        return {pid: memo[t] for pid, t in self.fs_props}

    # ---- sigma of states ------------------------------------------------------------
    def sigma_bits(self, env: Mapping[str, np.ndarray], n: int) -> np.ndarray:
        """n x n_preds boolean matrix of the state predicates."""
        out = np.empty((n, len(self.pred_keys)), dtype=bool)
        ev = VecEval(self.spec, state=dict(env))
        for j, k in enumerate(self.pred_keys):
            out[:, j] = np.broadcast_to(np.asarray(ev.visit(k), dtype=bool), (n,))
        return out

    # ---- one batch of new sigmas ----------------------------------------------------
    def evaluate(self, bits: np.ndarray) -> dict[int, np.ndarray]:
        """Every needed node as an (n_sigma x K) boolean array."""
        ns, K = bits.shape[0], self.K
        memo: dict[int, np.ndarray] = {0: np.zeros((ns, K), bool), 1: np.ones((ns, K), bool)}
        nodes = self.terms.nodes
        for t, col in self.pure_col.items():
            memo[t] = np.broadcast_to(col[None, :], (ns, K))
        for t in self.order:
            n = nodes[t]
            if n[0] == "s":
                memo[t] = np.broadcast_to(bits[:, self.pred_pos[t]][:, None], (ns, K))
            elif n[0] == "not":
                memo[t] = ~memo[int(n[1])]
            else:
                memo[t] = memo[int(n[1])] & memo[int(n[2])]
        return memo

    def leaf_codes(self, memo: dict[int, np.ndarray], ns: int) -> np.ndarray:
        """(ns x K x n_vars) leaf code of every variable."""
        out = np.zeros((ns, self.K, len(self.var_names)), dtype=np.int64)
        for j, v in enumerate(self.var_names):
            got = np.zeros((ns, self.K), dtype=np.int64)
            hits = np.zeros((ns, self.K), dtype=np.int64)
            for i, (g, leaf) in enumerate(self.leaves[v]):
                m = memo[g]
                hits += m
                code = 2 * i + (memo[int(leaf[1])].astype(np.int64) if leaf[0] == "b" else 0)
                got = np.where(m, code, got)
            if (hits != 1).any():  # pragma: no cover - the symbolic tick is exhaustive by construction
                raise RuntimeError(f"guards of {v} are not a partition")
            out[:, :, j] = got
        return out

    def mode_of(self, memo: dict[int, np.ndarray], ns: int) -> np.ndarray:
        out = np.full((ns, self.K), self.spec.modes.index(self.spec.default_state), dtype=np.int64)
        for g, m in self.mode_leaves:
            out = np.where(memo[g], m, out)
        return out

    # ---- successors -------------------------------------------------------------------
    def successors(self, env: Mapping[str, np.ndarray], codes: np.ndarray) -> dict[str, np.ndarray]:
        """Post-state values for rows (pre-state ``env``) with leaf codes ``codes`` (rows x vars)."""
        post: dict[str, np.ndarray] = {}
        n = codes.shape[0]
        ev = VecEval(self.spec, state=dict(env))
        for j, v in enumerate(self.var_names):
            var = self.spec.variable_by_name[v]
            idx = codes[:, j] // 2
            bit = codes[:, j] % 2
            dt = bool if var.type == BOOL else (np.int64 if var.kind == "counter" else float)
            res = np.zeros(n, dtype=dt)
            for i, (_g, leaf) in enumerate(self.leaves[v]):
                m = idx == i
                if not m.any():
                    continue
                if leaf[0] == "k":
                    res[m] = leaf[1]
                elif leaf[0] == "b":
                    res[m] = bit[m].astype(bool)
                else:  # elementwise on every row, then keep the rows that take this leaf
                    res[m] = np.broadcast_to(ev.visit(leaf[1]), (n,))[m]
            post[v] = res
        return post


def writer_witness(eng: SigmaEngine, memo: dict[int, np.ndarray]) -> dict[tuple[str, int], np.ndarray]:
    """(channel, stmt) -> (ns x K) 'stmt is the last writer of channel' for every Apply/Assign."""
    out: dict[tuple[str, int], np.ndarray] = {}
    for c, ws in eng.writers.items():
        later = np.zeros_like(memo[0])
        for w in reversed(ws):
            pc = memo.get(eng.pcs[w])
            if pc is None:
                pc = memo[0] if eng.pcs[w] == 0 else memo[1]
            out[(c, w)] = pc & ~later
            later = later | pc
    return out


def apply_values(eng: SigmaEngine, a: int, b: int, ch: str, rep_env: Mapping[str, np.ndarray],
                 rows: np.ndarray, cls: np.ndarray) -> np.ndarray:
    """Whether Apply a and Apply b write different values to ch on (rep state row, class) pairs."""
    ev = VecEval(eng.spec, inputs={k: v[cls] for k, v in eng.inputs.items()})
    ev.state = {k: v[rows] for k, v in rep_env.items()}
    ev.cmd = {c: eng.inputs[c][cls] for c in eng.spec.commands}
    va = np.broadcast_to(np.asarray(ev.visit(eng.apply_expr[(a, ch)]), dtype=float), (len(rows),))
    vb = np.broadcast_to(np.asarray(ev.visit(eng.apply_expr[(b, ch)]), dtype=float), (len(rows),))
    return np.asarray(va != vb)


def is_if(s: Any) -> bool:
    return isinstance(s, If)
