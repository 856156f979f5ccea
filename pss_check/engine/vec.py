"""A vectorised (numpy) executor of a spec's tick, with coverage, for exploration.

:class:`VecEval` is the numpy backend of the expression AST (a visitor dispatched by node
class name); :func:`step` runs one tick for M rows at once (rows = (state, input class)
pairs) with exactly the reference interpreter's semantics (:mod:`pss_spec.interp`), and also
returns, per row, which statements ran and which assignment wrote each channel last — the
raw material of the dead-code, overlap and shadowing analyses.

Modes are int8 indices into ``spec.modes``. Inputs given here are valid (in range); the
fail-safe tick is handled by the caller (the discrete state is held).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import (
    BinOp,
    Call,
    Compare,
    Cond,
    Const,
    Convert,
    ExprVisitor,
    Logic,
    Name,
    Neg,
    Not,
)
from pss_spec.model import Apply, Assign, If, Spec, Stmt, StmtVisitor

__all__ = ["StepResult", "VecEval", "number_statements", "step"]

Arr = Any  # np.ndarray or a numpy scalar


@dataclass
class VecEval(ExprVisitor[Arr]):
    """Evaluate an expression over arrays. The environments are filled by :func:`step` (or
    by the caller, to evaluate property expressions after a tick)."""

    spec: Spec
    inputs: Mapping[str, Arr] = field(default_factory=dict)
    derived: dict[str, Arr] = field(default_factory=dict)
    state: dict[str, Arr] = field(default_factory=dict)
    cmd: dict[str, Arr] = field(default_factory=dict)
    pre: Mapping[str, Arr] = field(default_factory=dict)
    out: Mapping[str, Arr] = field(default_factory=dict)
    mode: Arr = None

    def visit_Const(self, e: Const) -> Arr:
        if isinstance(e.value, str):
            return np.int8(self.spec.modes.index(e.value))
        return e.value

    def visit_Name(self, e: Name) -> Arr:
        k = e.kind
        if k == "param":
            return self.spec.param_by_name[e.name].value
        if k == "channel":
            return self.cmd[e.name]
        if k == "var":
            return self.state[e.name]
        if k in ("input", "raw"):
            return self.inputs[e.name]
        if k == "derived":
            if e.name not in self.derived:
                self.derived[e.name] = self.visit(self.spec.derived_by_name[e.name].expr)
            return self.derived[e.name]
        if k == "guard":
            return self.visit(self.spec.guard_by_name[e.name].expr)
        if k == "out":
            return self.out[e.name]
        if k == "pre":
            return self.pre[e.name]
        if k == "mode":
            return self.mode
        if k == "mode_const":
            return np.int8(self.spec.modes.index(e.name))
        raise RuntimeError(f"name kind {k!r}")  # pragma: no cover

    def visit_Neg(self, e: Neg) -> Arr:
        return -self.visit(e.operand)

    def visit_Not(self, e: Not) -> Arr:
        return np.logical_not(self.visit(e.operand))

    def visit_BinOp(self, e: BinOp) -> Arr:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.true_divide(a, b)

    def visit_Compare(self, e: Compare) -> Arr:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        op = e.op
        if op == "<":
            return np.less(a, b)
        if op == "<=":
            return np.less_equal(a, b)
        if op == ">":
            return np.greater(a, b)
        if op == ">=":
            return np.greater_equal(a, b)
        if op == "==":
            return np.equal(a, b)
        return np.not_equal(a, b)

    def visit_Logic(self, e: Logic) -> Arr:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if e.op == "and":
            return np.logical_and(a, b)
        if e.op == "or":
            return np.logical_or(a, b)
        return np.logical_or(np.logical_not(a), b)

    def visit_Call(self, e: Call) -> Arr:
        args = [self.visit(a) for a in e.args]
        f = e.func
        if f == "abs":
            return np.abs(args[0])
        if f == "min":
            return np.where(args[1] < args[0], args[1], args[0])
        if f == "max":
            return np.where(args[1] > args[0], args[1], args[0])
        if f == "sqrt":
            with np.errstate(invalid="ignore"):
                return np.sqrt(np.asarray(args[0], dtype=float))
        if f == "sin":
            return np.sin(np.radians(args[0]))
        if f == "cos":
            return np.cos(np.radians(args[0]))
        raise RuntimeError(f"unknown function {f}")  # pragma: no cover

    def visit_Cond(self, e: Cond) -> Arr:
        return np.where(self.visit(e.cond), self.visit(e.then), self.visit(e.other))

    def visit_Convert(self, e: Convert) -> Arr:
        v = self.visit(e.operand)
        f = e.factor
        return v * f.numerator if f.denominator == 1 else v * float(f)


def number_statements(spec: Spec) -> list[tuple[Stmt, str]]:
    """Every statement of the rules in execution order, with a label (rule id and path).
    Its index is the statement id used in coverage; If branches get one id per branch."""
    out: list[tuple[Stmt, str]] = []

    def go(body: tuple[Stmt, ...], label: str) -> None:
        for s in body:
            out.append((s, label))
            if isinstance(s, If):
                for bi, (_c, br) in enumerate(s.branches):
                    go(br, f"{label}/branch{bi}")
                go(s.orelse, f"{label}/else")

    for r in spec.rules:
        go(r.body, r.id)
    return out


@dataclass
class StepResult:
    post: dict[str, np.ndarray]
    out: dict[str, np.ndarray]
    mode: np.ndarray
    failsafe: np.ndarray
    #: ran[i, j]: statement j (see :func:`number_statements`) ran in row i; for an If, the
    #: column is "the If was reached", and branch coverage is the branch bodies' columns.
    ran: np.ndarray
    #: last_writer[c][i]: statement id of the assignment (or Apply) that wrote channel c last
    #: (-1: the nominal input passed through)
    last_writer: dict[str, np.ndarray]
    #: channel values written by each Apply, per row (NaN where it did not run)
    apply_values: dict[int, dict[str, np.ndarray]]
    evaluator: VecEval


class _VecExec(StmtVisitor[np.ndarray]):
    """The statements of one tick over M rows; ``ctx`` is the mask of the rows that run the
    statement. Records coverage (``ran``), last writers and the values each Apply wrote."""

    def __init__(self, spec: Spec, ev: VecEval, stmts: list[tuple[Stmt, str]], m_rows: int) -> None:
        self.spec = spec
        self.ev = ev
        self.m_rows = m_rows
        self.ids = {id(s): i for i, (s, _l) in enumerate(stmts)}
        self.mode = np.full(m_rows, spec.modes.index(spec.default_state), dtype=np.int8)
        self.ran = np.zeros((m_rows, len(stmts)), dtype=bool)
        self.last = {c: np.full(m_rows, -1, dtype=np.int32) for c in spec.commands}
        self.apply_values: dict[int, dict[str, np.ndarray]] = {}

    def visit_stmt(self, s: Stmt, ctx: np.ndarray) -> None:
        self.ran[:, self.ids[id(s)]] |= ctx
        super().visit_stmt(s, ctx)

    def visit_Assign(self, s: Assign, mask: np.ndarray) -> None:
        ev = self.ev
        v = ev.visit(s.expr)
        if s.target_kind == "var":
            _put(ev.state, s.target, v, mask)
        else:
            _put(ev.cmd, s.target, v, mask)
            self.last[s.target][mask] = self.ids[id(s)]

    def visit_Apply(self, s: Apply, mask: np.ndarray) -> None:
        ev = self.ev
        sid = self.ids[id(s)]
        o = self.spec.output_by_name[s.output]
        vals: dict[str, np.ndarray] = {}
        for a in o.assigns:
            v = ev.visit(a.expr)
            vals[a.target] = np.where(mask, v, np.nan).astype(float)
            _put(ev.cmd, a.target, v, mask)
            self.last[a.target][mask] = sid
        self.apply_values[sid] = vals
        self.mode = np.where(mask, np.int8(self.spec.modes.index(o.state)), self.mode).astype(np.int8)

    def visit_If(self, s: If, mask: np.ndarray) -> None:
        remaining = mask.copy()
        for c, br in s.branches:
            cv = np.broadcast_to(np.asarray(self.ev.visit(c), dtype=bool), (self.m_rows,))
            take = remaining & cv
            self.visit_body(br, take)
            remaining &= ~cv
        self.visit_body(s.orelse, remaining)


def _put(store: dict[str, np.ndarray], name: str, value: Arr, mask: np.ndarray) -> None:
    old = store[name]
    store[name] = np.where(mask, value, old).astype(old.dtype, copy=False)


def step(spec: Spec, state: Mapping[str, np.ndarray], inputs: Mapping[str, np.ndarray],
         stmts: list[tuple[Stmt, str]] | None = None) -> StepResult:
    """One tick for every row (see the module docstring)."""
    stmts = stmts if stmts is not None else number_statements(spec)
    m_rows = len(next(iter(inputs.values())))
    ev = VecEval(spec, inputs=inputs)
    ev.state = {k: np.array(v, copy=True) for k, v in state.items()}
    failsafe = np.zeros(m_rows, dtype=bool)
    for d in spec.derived:
        v = np.broadcast_to(ev.visit(d.expr), (m_rows,))
        ev.derived[d.name] = v
        if v.dtype.kind == "f":
            failsafe |= ~np.isfinite(v)
    ev.cmd = {c: np.array(inputs[c], copy=True) for c in spec.commands}
    run = _VecExec(spec, ev, stmts, m_rows)
    run_all = np.ones(m_rows, dtype=bool)
    for r in spec.rules:
        run.visit_body(r.body, run_all)
    mode = run.mode
    out = dict(ev.cmd)
    if failsafe.any():
        fs_mode = spec.modes.index(spec.failsafe.mode)
        for a in spec.failsafe.assigns:
            _put(out, a.target, ev.visit(a.expr), failsafe)
        mode = np.where(failsafe, np.int8(fs_mode), mode).astype(np.int8)
        for k in ev.state:
            ev.state[k] = np.where(failsafe, state[k], ev.state[k]).astype(ev.state[k].dtype)
    return StepResult(ev.state, out, mode, failsafe, run.ran, run.last, run.apply_values, ev)
