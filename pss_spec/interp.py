"""The reference interpreter: the executable definition of a spec's semantics.

One tick (``step``):

1. Validate the inputs. A missing or unknown input *name* raises :class:`InputNameError`
   (a programming error, caught on the first call). A *value* that is NaN, infinite, outside
   its declared physical range, non-integral for an ``int`` input or not 0/1/bool for a
   ``bool`` input makes the tick a fail-safe tick: the spec's fail-safe command is returned,
   ``mode`` is ``"failsafe"``, ``failsafe`` is True, and the discrete state is held unchanged.
2. Compute the derived signals in declaration order; a non-finite derived value is handled as
   in 1.
3. The working command starts as the nominal command inputs (``commands``). The rules run in
   declared order; each statement reads the working command and the discrete state as left by
   the statements before it. ``apply: yK`` writes the output's channel assignments (evaluated
   in order) and records the output's state as the tick's mode. A guard ``uK`` named in an
   expression is evaluated at that point.
4. The result is the working command, plus ``mode`` (the state of the last output applied,
   or the default state when none was) and ``failsafe`` False.

After ``step``, :meth:`Interpreter.eval` also evaluates *property* expressions on the tick just
run — the one definition of the property-only names that the checker's vectorised evaluation
(:class:`pss_check.engine.vec.VecEval`) and the tests' replays follow: a variable (``var``) is the
state after the tick, ``pre(v)`` the state before it, a command channel (``out``) the tick's
output, ``mode`` the tick's mode and ``z1``.. (``mode_const``) a mode name; ``input(c)``
(``raw``), inputs and derived signals are the tick's (coerced) values. On a fail-safe tick the
inputs and derived signals are not defined (a KeyError): only the state, the outputs and the
mode are.

Arithmetic is IEEE double for reals and Python int for counters; ``/`` is true division
and yields inf/NaN rather than raising; comparisons with NaN are false.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .expr import BinOp, Call, Compare, Cond, Const, Convert, Expr, ExprVisitor, Logic, Name, Neg, Not
from .model import Apply, Assign, If, Spec, StmtVisitor

__all__ = ["Executor", "InputNameError", "Interpreter", "check_inputs", "safe_div"]


class InputNameError(KeyError):
    """``step`` was called with a missing or unknown input name."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "input name error"


def safe_div(a: float, b: float) -> float:
    """IEEE division: x/0 is +-inf (or NaN for 0/0) instead of an exception."""
    try:
        return a / b
    except ZeroDivisionError:
        if a == 0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


def check_inputs(spec: Spec, inputs: Mapping[str, Any]) -> dict[str, Any] | None:
    """Return the inputs coerced to their types, or None when any value is invalid.

    Raises :class:`InputNameError` for missing or unknown names.
    """
    names = [i.name for i in spec.inputs]
    if len(inputs) != len(names) or any(n not in inputs for n in names):
        missing = [n for n in names if n not in inputs]
        unknown = sorted(k for k in inputs if k not in spec.input_by_name)
        parts = []
        if missing:
            parts.append(f"missing input(s) {', '.join(map(repr, missing))}")
        if unknown:
            parts.append(f"unknown input(s) {', '.join(map(repr, unknown))}")
        raise InputNameError(f"{'; '.join(parts)}; expected exactly: {', '.join(names)}")
    out: dict[str, Any] = {}
    for inp in spec.inputs:
        v = inputs[inp.name]
        base = inp.type.base
        if isinstance(v, (str, bytes)):
            return None
        if base == "bool":
            try:
                if v == 0 or v == 1:  # bool, numpy bool, 0/1 numbers
                    out[inp.name] = bool(v)
                    continue
            except (TypeError, ValueError):
                pass
            return None
        if isinstance(v, bool) or type(v).__name__ in ("bool_", "bool"):  # a flag is not a number
            return None
        try:
            v = float(v)
        except (TypeError, ValueError, OverflowError):
            return None
        if not math.isfinite(v):
            return None
        if base == "int":
            if v != int(v):
                return None
            v = int(v)
        else:
            v = float(v)
        if inp.range is not None and not (inp.range[0] <= v <= inp.range[1]):
            return None
        out[inp.name] = v
    return out


class _Eval(ExprVisitor[Any]):
    def __init__(self, interp: Interpreter) -> None:
        self.it = interp

    def visit_Const(self, e: Const) -> Any:
        return e.value

    def visit_Name(self, e: Name) -> Any:
        it = self.it
        k = e.kind
        if k == "param":
            return it.params[e.name]
        if k == "channel":
            return it.cmd[e.name]
        if k == "var":
            return it.state[e.name]
        if k in ("input", "raw"):
            return it.inputs[e.name]
        if k == "derived":
            return it.derived[e.name]
        if k == "guard":
            return self.visit(it.guards[e.name])
        # the property-only names, on the tick just run (module docstring)
        if k == "out":
            return it.out[e.name]
        if k == "pre":
            return it.pre[e.name]
        if k == "mode":
            return it.out["mode"]
        if k == "mode_const":
            return e.name
        raise RuntimeError(f"name kind {k!r} has no value")  # pragma: no cover

    def visit_Neg(self, e: Neg) -> Any:
        return -self.visit(e.operand)

    def visit_Not(self, e: Not) -> Any:
        return not self.visit(e.operand)

    def visit_BinOp(self, e: BinOp) -> Any:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        if e.op == "+":
            return a + b
        if e.op == "-":
            return a - b
        if e.op == "*":
            return a * b
        return safe_div(a, b)

    def visit_Compare(self, e: Compare) -> Any:
        a = self.visit(e.lhs)
        b = self.visit(e.rhs)
        op = e.op
        if op == "<":
            return a < b
        if op == "<=":
            return a <= b
        if op == ">":
            return a > b
        if op == ">=":
            return a >= b
        if op == "==":
            return a == b
        return a != b

    def visit_Logic(self, e: Logic) -> Any:
        if e.op == "and":
            return bool(self.visit(e.lhs)) and bool(self.visit(e.rhs))
        if e.op == "or":
            return bool(self.visit(e.lhs)) or bool(self.visit(e.rhs))
        return (not self.visit(e.lhs)) or bool(self.visit(e.rhs))

    def visit_Call(self, e: Call) -> Any:
        args = [self.visit(a) for a in e.args]
        f = e.func
        if f == "abs":
            return abs(args[0])
        if f == "min":
            return min(args[0], args[1])
        if f == "max":
            return max(args[0], args[1])
        if f == "sqrt":
            return math.sqrt(args[0]) if args[0] >= 0 else math.nan
        if f == "sin":
            return math.sin(math.radians(args[0]))
        if f == "cos":
            return math.cos(math.radians(args[0]))
        raise RuntimeError(f"unknown function {f}")  # pragma: no cover

    def visit_Cond(self, e: Cond) -> Any:
        return self.visit(e.then) if self.visit(e.cond) else self.visit(e.other)

    def visit_Convert(self, e: Convert) -> Any:
        v = self.visit(e.operand)
        f = e.factor
        return v * f.numerator if f.denominator == 1 else v * float(f)


class Executor(StmtVisitor[None]):
    """The interpreter's statement visitor (step 3 of the module docstring). A subclass of
    :class:`Interpreter` may name a subclass as its ``executor`` to observe the statements
    that run (:mod:`pss_check.baseline` records the rules that fired)."""

    def __init__(self, interp: Interpreter) -> None:
        self.it = interp

    def visit_Assign(self, s: Assign, ctx: None) -> None:
        it = self.it
        v = it.eval(s.expr)
        if s.target_kind == "var":
            it.state[s.target] = v
        else:
            it.cmd[s.target] = v

    def visit_Apply(self, s: Apply, ctx: None) -> None:
        it = self.it
        out = it.outputs[s.output]
        for a in out.assigns:
            it.cmd[a.target] = it.eval(a.expr)
        it.mode = out.state

    def visit_If(self, s: If, ctx: None) -> None:
        for cond, branch in s.branches:
            if self.it.eval(cond):
                self.visit_body(branch, None)
                return
        self.visit_body(s.orelse, None)


class Interpreter:
    """Executes a :class:`Spec` tick by tick (see the module docstring for the semantics)."""

    #: the statement visitor, instantiated with the interpreter
    executor: type[Executor] = Executor

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.params: dict[str, Any] = {p.name: p.value for p in spec.parameters}
        self.guards: dict[str, Expr] = {g.name: g.expr for g in spec.guards}
        self.outputs = spec.output_by_name
        self._eval = _Eval(self)
        self._exec = self.executor(self)
        self.state: dict[str, Any] = {}
        self.inputs: dict[str, Any] = {}
        self.derived: dict[str, Any] = {}
        self.cmd: dict[str, Any] = {}
        self.mode = spec.default_state
        #: the discrete state before the last tick and that tick's result (property names)
        self.pre: dict[str, Any] = {}
        self.out: dict[str, Any] = {}
        self.reset()

    def reset(self) -> None:
        """Return the discrete state to its declared initial values."""
        self.state = {v.name: v.init for v in self.spec.variables}

    def snapshot(self) -> dict[str, Any]:
        """A copy of the whole discrete state."""
        return dict(self.state)

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        self.state = {v.name: snapshot[v.name] for v in self.spec.variables}

    def eval(self, e: Expr) -> Any:
        return self._eval.visit(e)

    def _failsafe(self) -> dict[str, Any]:
        self.inputs = {}
        self.derived = {}
        out: dict[str, Any] = {a.target: self.eval(a.expr) for a in self.spec.failsafe.assigns}
        out["mode"] = self.spec.failsafe.mode
        out["failsafe"] = True
        self.out = dict(out)
        return out

    def step(self, inputs: Mapping[str, float | int | bool]) -> dict[str, Any]:
        """Run one tick; returns the command channels, ``mode`` and ``failsafe``."""
        self.pre = dict(self.state)
        checked = check_inputs(self.spec, inputs)
        if checked is None:
            return self._failsafe()
        self.inputs = checked
        self.derived = {}
        for d in self.spec.derived:
            v = self.eval(d.expr)
            if isinstance(v, float) and not math.isfinite(v):
                return self._failsafe()
            self.derived[d.name] = v
        self.cmd = {c: checked[c] for c in self.spec.commands}
        self.mode = self.spec.default_state
        try:
            for rule in self.spec.rules:
                self._exec.visit_body(rule.body, None)
        except (OverflowError, ValueError, TypeError):  # pragma: no cover - defensive
            self.state = dict(self.pre)
            return self._failsafe()
        out = dict(self.cmd)
        out["mode"] = self.mode
        out["failsafe"] = False
        self.out = dict(out)
        return out
