"""Spec text -> :class:`~pss_spec.model.Spec`: structure, names, types, units.

All problems found are collected and raised together as one :class:`SpecError`.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

from .errors import Diagnostic, SpecError, SpecLimitError, SpecSyntaxError, SpecTypeError, suggest
from .expr import BOOL, MODE, BinOp, Call, Cond, Const, Convert, Expr, Name, Neg, Type
from .interp import safe_div
from .limits import (
    MAX_CASE_NESTING,
    MAX_DIAGNOSTICS,
    MAX_EXPR_NODES,
    MAX_EXPR_TREE_DEPTH,
    MAX_FILE_BYTES,
    MAX_INT,
    MAX_TICK_COUNT,
    MAX_TICK_NODES,
    MAX_TICK_S,
    MAX_WITHIN_TICKS,
    MIN_TICK_S,
)
from .model import (
    Apply,
    Assign,
    Derived,
    FailSafe,
    Guard,
    If,
    Input,
    Loc,
    OpState,
    Output,
    Parameter,
    Property,
    Rule,
    Spec,
    Stmt,
    Variable,
)
from .parser import Source, check_number_text, parse_expr
from .resolve import FoldLimitError, Scope, Symbol, convert, resolve_expr
from .units import DIMENSIONLESS, TICK, Unit, UnitLimitError, UnitParseError, parse_unit
from .yamltree import YNode, parse_yaml

__all__ = ["FORMAT_VERSION", "load"]

FORMAT_VERSION = 1

TOP_KEYS = {
    "pss": True,
    "name": True,
    "version": True,
    "tick": True,
    "description": False,
    "parameters": True,
    "inputs": True,
    "derived": False,
    "variables": False,
    "commands": True,
    "states": True,
    "default_state": True,
    "guards": False,
    "outputs": True,
    "rules": True,
    "failsafe": True,
    "properties": False,
}
RESERVED = {
    "mode",
    "if",
    "then",
    "else",
    "and",
    "or",
    "not",
    "implies",
    "true",
    "false",
    "apply",
    "set",
    "pre",
    "input",
    "abs",
    "min",
    "max",
    "sqrt",
    "sin",
    "cos",
    "failsafe",  # the fail-safe mode of every generated runtime: no state, signal or rule may take it
}
#: Every mapping of the format, with its keys (True = required). The JSON Schema
#: (pss_spec/schema.json) is checked against this table by a test.
KEYS: dict[str, dict[str, bool]] = {
    "spec": TOP_KEYS,
    "parameter": {
        "value": True,
        "unit": False,
        "type": False,
        "range": False,
        "description": False,
        "paper": False,
        "note": False,
    },
    "input": {"type": True, "unit": False, "range": False, "description": False, "note": False},
    "derived": {"expr": True, "unit": False, "type": False, "description": False, "note": False},
    "variable": {"type": True, "init": False, "unit": False, "description": False},
    "state": {"title": True, "description": False},
    "guard": {"expr": True, "description": False, "paper": False, "note": False},
    "output": {"state": True, "set": False, "description": False, "paper": False, "note": False},
    "rule": {"id": True, "description": False, "note": False, "paper": False, "when": False, "do": True, "else": False},
    "apply": {"apply": True},
    "set": {"set": True},
    "if": {"if": True, "then": True, "elif": False, "else": False},
    "elif": {"if": True, "then": True},
    "failsafe": {"set": True, "description": False},
    "property": {
        "id": True,
        "kind": True,
        "expr": True,
        "trigger": False,
        "within": False,
        "description": False,
        "expect": False,
        "assume": False,
    },
}
PROPERTY_KINDS = ("invariant", "response", "reachable")
EXPECTS = ("", "proved", "refuted", "reachable", "unreachable")
#: What a property may assume (``assume:``); ``valid_inputs``: decided only over input sequences
#: without a fail-safe tick (docs/check.md, "Physical input ranges and fail-safe ticks").
ASSUMES = ("", "valid_inputs")
_DECIMAL = re.compile(r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?")
_WHOLE = re.compile(r"[0-9]+")
_CASE_SPLITS = ("min", "max", "abs")  # builtins that split on the sign of a difference (with if)


class _TooManyErrors(Exception):
    """Raised by _Builder.check_count to stop after MAX_DIAGNOSTICS errors."""


def _shown(v: object) -> str:
    """A value for a message, cut short (a spec may hold megabytes in one scalar)."""
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


class _Builder:
    def __init__(self, text: str, file: str) -> None:
        self.text = text
        self.file = file
        self.diags: list[Diagnostic] = []
        self.names: dict[str, tuple[str, int]] = {}  # global namespace: name -> (section, line)
        self.broken_guards: set[str] = set()
        self._lines: list[str] | None = None
        #: guard / derived name -> (nodes, depth, case nesting) of its expression, names it uses inlined
        self.inlined: dict[str, tuple[int, int, int]] = {}
        self.tick_nodes = 0  # inlined nodes of every expression a tick evaluates, so far
        self.last_size = (0, 0, 0)  # inline_size of the last expression expr() accepted
        self.param_values: dict[str, float | int | bool] = {}
        self.ranges: dict[str, tuple[float, float]] = {}  # numeric input -> declared range

    @property
    def lines(self) -> list[str]:
        """The spec's lines, split once (splitting per expression made loading quadratic)."""
        if self._lines is None:
            self._lines = self.text.splitlines()
        return self._lines

    # ---- diagnostics -------------------------------------------------------------------
    def err(self, node: YNode | None, code: str, msg: str, hint: str = "", at: tuple[int, int] | None = None) -> None:
        line, col = at if at else ((node.line, node.col) if node else (1, 1))
        self.diags.append(Diagnostic(self.file, line, col, code, msg, hint=hint))
        self.check_count()

    def check_count(self) -> None:
        """Stop after MAX_DIAGNOSTICS errors (each may have cost a 'did you mean' search)."""
        if len(self.diags) >= MAX_DIAGNOSTICS:
            last = max(self.diags)
            self.diags.append(
                Diagnostic(self.file, last.line, last.col, "limit", f"more than {MAX_DIAGNOSTICS} errors; stopped here")
            )
            raise _TooManyErrors

    def loc(self, node: YNode) -> Loc:
        return Loc(self.file, node.line, node.col)

    # ---- structural helpers -------------------------------------------------------------
    def mapping(self, node: YNode | None, what: str) -> dict[str, YNode]:
        if node is None:
            return {}
        if not isinstance(node.value, dict):
            self.err(node, "structure", f"{what} must be a mapping")
            return {}
        return node.value

    def seq(self, node: YNode | None, what: str) -> list[YNode]:
        if node is None:
            return []
        if not isinstance(node.value, list):
            self.err(node, "structure", f"{what} must be a list")
            return []
        return node.value

    def keys(self, node: YNode, allowed: dict[str, bool], what: str) -> dict[str, YNode] | None:
        m = self.mapping(node, what)
        if not isinstance(node.value, dict):
            return None
        for k, v in m.items():
            if k not in allowed:
                at = node.key_pos.get(k) if node.key_pos else None
                self.err(v, "unknown-key", f"unknown key '{k}' in {what}", suggest(k, allowed), at=at)
        for k, req in allowed.items():
            if req and k not in m:
                self.err(node, "missing-key", f"{what} lacks required key '{k}'")
        return m

    def string(self, node: YNode | None, what: str, default: str = "") -> str:
        if node is None:
            return default
        if isinstance(node.value, bool) or not isinstance(node.value, (str, int, float)):
            self.err(node, "structure", f"{what} must be a string")
            return default
        return str(node.value)

    def number(self, node: YNode | None, what: str) -> float | int | None:
        if node is None:
            return None
        v = node.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.err(node, "type", f"{what} must be a number, not {type(v).__name__ if v is not None else 'null'}")
            return None
        if isinstance(v, float) and not math.isfinite(v):
            self.err(node, "type", f"{what} must be finite")
            return None
        if isinstance(v, int) and abs(v) > MAX_INT:
            self.err(node, "limit", f"{what} is beyond 2^53 (limit)", "write large reals in exponent form, e.g. 1e20")
            return None
        return v

    def declare(self, name: str, section: str, node: YNode) -> bool:
        if not name.isidentifier() or not name.isascii():
            self.err(node, "name", f"'{name}' is not a valid name (letters, digits, '_')")
            return False
        if name in RESERVED:
            self.err(node, "name", f"'{name}' is reserved")
            return False
        if name in self.names:
            sec, line = self.names[name]
            self.err(node, "duplicate-name", f"'{name}' is already declared in {sec} (line {line})")
            return False
        self.names[name] = (section, node.line)
        return True

    def unit(self, node: YNode | None, what: str) -> Unit:
        if node is None:
            return DIMENSIONLESS
        text = self.string(node, what)
        try:
            return parse_unit(text)
        except UnitParseError as exc:
            self.err(node, "limit" if isinstance(exc, UnitLimitError) else "unit", f"{what}: {exc}")
            return DIMENSIONLESS

    def positions(self, node: YNode, value: str) -> tuple[tuple[int, int], ...] | None:
        """Exact source positions of a multi-line scalar's characters (folding undone)."""
        if node.style not in ("|", ">") and "\n" not in value and not self.lines_after(node):
            return None
        lines = self.lines
        li, ci = (
            (node.line, 0) if node.style in ("|", ">") else (node.line - 1, node.col - 1 + (1 if node.quoted else 0))
        )
        # the scan never runs past the scalar's last line: linear in the scalar, not the file
        stop = min(len(lines), node.end[0]) if node.end else len(lines)
        out: list[tuple[int, int]] = []
        for ch in value:
            while li < stop:
                src = lines[li]
                if ci >= len(src):
                    li, ci = li + 1, 0
                    if ch in " \n":
                        out.append((li, len(src) + 1))
                        break
                    continue
                if src[ci] == ch:
                    out.append((li + 1, ci + 1))
                    ci += 1
                    break
                ci += 1
            else:
                out.append(out[-1] if out else (node.line, node.col))
        return tuple(out) if out else None

    def lines_after(self, node: YNode) -> bool:
        """Whether a plain/quoted scalar continues past its first line in the source."""
        if node.style in ("|", ">"):
            return True
        lines = self.lines
        if not 1 <= node.line <= len(lines):
            return False
        rest = lines[node.line - 1][node.col - 1 :]
        return isinstance(node.value, str) and bool(node.value) and node.value not in rest

    def expr(self, node: YNode | None, scope: Scope, per_tick: bool = True) -> Expr | None:
        """Parse and resolve one expression; None (and a diagnostic) when it is invalid.

        Bounded after inlining: with every named guard and derived signal it uses replaced by
        its expression, it has at most MAX_EXPR_NODES nodes, depth MAX_EXPR_TREE_DEPTH and
        MAX_CASE_NESTING nested min/max/abs/if (counted with a memo per name, never expanded).
        ``per_tick``: a tick evaluates it (derived, rules, outputs, fail-safe), so it counts
        against MAX_TICK_NODES.
        """
        if node is None:
            return None
        v = node.value
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            text = repr(v) if isinstance(v, float) else str(v)
        elif isinstance(v, str):
            text = v
        else:
            self.err(node, "structure", f"{scope.what} must be an expression string")
            return None
        src = Source(self.file, node.line, node.col + (1 if node.quoted else 0), self.positions(node, text))
        try:
            parsed = parse_expr(text, src)
        except SpecError as exc:
            self.diags.extend(exc.diagnostics)
            self.check_count()
            return None
        e = resolve_expr(parsed, scope, self.diags)
        self.check_count()
        if e is None:
            return None
        nodes, depth, cases = self.last_size = self.inline_size(e)
        if nodes > MAX_EXPR_NODES:
            self.err(
                node,
                "limit",
                f"{scope.what} has {nodes} nodes with the guards and derived signals it uses inlined "
                f"(limit {MAX_EXPR_NODES})",
                "a guard used twice in another counts twice; use it once, or restate the condition",
            )
            return None
        if depth > MAX_EXPR_TREE_DEPTH:
            self.err(
                node,
                "limit",
                f"{scope.what} is nested {depth} deep with the guards and derived signals it uses inlined "
                f"(limit {MAX_EXPR_TREE_DEPTH})",
            )
            return None
        if cases > MAX_CASE_NESTING:
            self.err(
                node,
                "limit",
                f"{scope.what} nests min/max/abs/if {cases} deep with the guards and derived signals it uses "
                f"inlined (limit {MAX_CASE_NESTING})",
                "each level doubles the input classes pss-check explores",
            )
            return None
        if per_tick:
            self.tick_nodes += nodes
            if self.tick_nodes > MAX_TICK_NODES:
                self.err(
                    node,
                    "limit",
                    f"a tick would evaluate more than {MAX_TICK_NODES} expression nodes (guards and derived "
                    f"signals inlined); {scope.what} passes the limit",
                )
                return None
        return e

    def inline_size(self, e: Expr) -> tuple[int, int, int]:
        """Nodes, depth and case nesting (min/max/abs/if) of ``e`` with every named guard and
        derived signal inlined, from the memo ``self.inlined`` (names are defined before use,
        so it is complete); nothing is expanded. Iterative."""
        nodes = depth = cases = 0
        stack: list[tuple[Expr, int, int]] = [(e, 1, 0)]
        while stack:
            n, d, c = stack.pop()
            if isinstance(n, Name) and n.kind in ("guard", "derived") and n.name in self.inlined:
                sub_nodes, sub_depth, sub_cases = self.inlined[n.name]
                nodes += sub_nodes
                depth = max(depth, d - 1 + sub_depth)
                cases = max(cases, c + sub_cases)
                continue
            if isinstance(n, Cond) or (isinstance(n, Call) and n.func in _CASE_SPLITS):
                c += 1
            nodes += 1
            depth = max(depth, d)
            cases = max(cases, c)
            stack.extend((k, d + 1, c) for k in n.children())
        return nodes, depth, cases

    def const_value(self, e: Expr) -> float | int | None:
        """The value a tick computes for a numeric expression of literals and parameters, as
        the interpreter computes it (IEEE doubles, Python ints); None when it is not constant."""
        try:
            return self._const(e)
        except (OverflowError, ZeroDivisionError, ValueError, TypeError):
            return None

    def _const(self, e: Expr) -> Any:
        if isinstance(e, Const):
            return e.value if isinstance(e.value, (int, float)) and not isinstance(e.value, bool) else None
        if isinstance(e, Name):
            v = self.param_values.get(e.name) if e.kind == "param" else None
            return None if isinstance(v, bool) else v
        if isinstance(e, Neg):
            v = self._const(e.operand)
            return None if v is None else -v
        if isinstance(e, Convert):
            v = self._const(e.operand)
            f = e.factor
            return None if v is None else (v * f.numerator if f.denominator == 1 else v * float(f))
        if isinstance(e, BinOp):
            a, b = self._const(e.lhs), self._const(e.rhs)
            if a is None or b is None:
                return None
            return a + b if e.op == "+" else a - b if e.op == "-" else a * b if e.op == "*" else safe_div(a, b)
        if isinstance(e, Call) and e.func in ("abs", "min", "max"):
            args = [self._const(a) for a in e.args]
            if any(a is None for a in args):
                return None
            return abs(args[0]) if e.func == "abs" else min(args) if e.func == "min" else max(args)
        return None

    # ---- sections ----------------------------------------------------------------------
    def build(self) -> Spec | None:
        root = parse_yaml(self.text, self.file)
        top = self.keys(root, TOP_KEYS, "the spec")
        if top is None:
            raise SpecTypeError(
                self.diags or [Diagnostic(self.file, root.line, root.col, "structure", "the spec must be a mapping")],
                self.text,
            )
        fmt = top.get("pss")
        if fmt is not None and not self.is_format(fmt):
            shown = _shown(fmt.value) if fmt.end else "a " + type(fmt.value).__name__
            self.err(
                fmt,
                "format",
                f"unsupported spec format {shown}; this loader reads format {FORMAT_VERSION}",
                f"write 'pss: {FORMAT_VERSION}' (the plain number)",
            )
        tick = self.tick(top.get("tick"))
        params = self.parameters(top.get("parameters"))
        inputs = self.inputs(top.get("inputs"))
        base_syms: dict[str, Symbol] = {p.name: Symbol("param", p.type) for p in params}
        base_syms.update({i.name: Symbol("input", i.type) for i in inputs})
        derived = self.derived(top.get("derived"), base_syms)
        base_syms.update({d.name: Symbol("derived", d.type) for d in derived})
        variables = self.variables(top.get("variables"))
        commands = self.commands(top.get("commands"), {i.name: i for i in inputs})
        states = self.states(top.get("states"))
        state_names = [s.name for s in states]
        default = self.string(top.get("default_state"), "default_state")
        if default and default not in state_names:
            self.err(
                top.get("default_state"), "unknown-state", f"unknown state '{default}'", suggest(default, state_names)
            )
        rule_syms = dict(base_syms)
        rule_syms.update({v.name: Symbol("var", v.type) for v in variables})
        in_by = {i.name: i for i in inputs}
        rule_syms.update({c: Symbol("channel", in_by[c].type) for c in commands if c in in_by})
        guards = self.guards(top.get("guards"), rule_syms)
        rule_syms.update({g: Symbol("guard", BOOL) for g in [*(g.name for g in guards), *self.broken_guards]})
        outputs = self.outputs(top.get("outputs"), rule_syms, commands, state_names)
        rules = self.rules(top.get("rules"), rule_syms, {o.name for o in outputs})
        failsafe = self.failsafe(top.get("failsafe"), base_syms, commands, {p.name for p in params})
        props = self.properties(top.get("properties"), base_syms, variables, commands, in_by, state_names)
        if self.diags:
            return None
        return Spec(
            name=self.string(top.get("name"), "name"),
            version=self.string(top.get("version"), "version"),
            tick_s=tick,
            file=self.file,
            sha256=hashlib.sha256(self.text.encode("utf-8", "surrogatepass")).hexdigest(),
            format=FORMAT_VERSION,
            description=self.string(top.get("description"), "description"),
            parameters=params,
            inputs=inputs,
            derived=derived,
            variables=variables,
            commands=commands,
            states=states,
            default_state=default,
            guards=guards,
            outputs=outputs,
            rules=rules,
            failsafe=failsafe,
            properties=props,
        )

    def is_format(self, fmt: YNode) -> bool:
        """``pss:`` is exactly the plain integer FORMAT_VERSION: not true, 1.0, "1" or 0x1."""
        want = str(FORMAT_VERSION)
        return (
            type(fmt.value) is int
            and fmt.value == FORMAT_VERSION
            and not fmt.style
            and fmt.end == (fmt.line, fmt.col + len(want))
            and self.lines[fmt.line - 1][fmt.col - 1 : fmt.col - 1 + len(want)] == want
        )

    def tick(self, node: YNode | None) -> Fraction:
        if node is None:
            return Fraction(1, 10)
        text = self.string(node, "tick")
        parts = text.split(None, 1)
        shown = _shown(text)
        # the number is checked as text before the exact Fraction is made (1e99999999 s)
        problem = check_number_text(parts[0]) if parts else ""
        if problem:
            self.err(node, "limit", f"tick: {problem}")
            return Fraction(1, 10)
        try:
            if not _DECIMAL.fullmatch(parts[0]):
                raise ValueError
            value = Fraction(parts[0])
            unit = parse_unit(parts[1] if len(parts) > 1 else "")
        except UnitLimitError as exc:
            self.err(node, "limit", f"tick: {exc}")
            return Fraction(1, 10)
        except (ValueError, ZeroDivisionError, UnitParseError, IndexError):
            self.err(node, "tick", f"tick must be a duration such as '0.1 s', not {shown}")
            return Fraction(1, 10)
        if unit.dims != (0, 1, 0, 0) or value <= 0:
            self.err(node, "tick", f"tick must be a positive duration in seconds, not {shown}")
            return Fraction(1, 10)
        seconds = value * unit.scale
        if not MIN_TICK_S <= seconds <= MAX_TICK_S:
            self.err(
                node, "limit", f"tick {shown} is outside {float(MIN_TICK_S):g} s .. {float(MAX_TICK_S):g} s (limit)"
            )
            return Fraction(1, 10)
        return seconds

    def parameters(self, node: YNode | None) -> tuple[Parameter, ...]:
        out = []
        allowed = KEYS["parameter"]
        for name, pn in self.mapping(node, "parameters").items():
            m = self.keys(pn, allowed, f"parameter '{name}'")
            if m is None or not self.declare(name, "parameters", pn):
                continue
            unit = self.unit(m.get("unit"), f"unit of '{name}'")
            vnode = m.get("value")
            declared = self.string(m.get("type"), "type", "")
            if declared and declared not in ("real", "int", "bool"):
                self.err(m.get("type"), "type", f"parameter type must be real, int or bool, not '{declared}'")
            if vnode is not None and isinstance(vnode.value, bool):
                value: Any = vnode.value
                ty = BOOL
            else:
                value = self.number(vnode, f"value of '{name}'")
                if value is None:
                    continue
                is_int = declared == "int" or unit.dims[3] != 0
                if is_int:
                    if not float(value).is_integer():
                        self.err(vnode, "type", f"'{name}' is a tick count and must be a whole number, not {value}")
                        continue
                    if unit.dims[3] != 0 and value < 0:
                        self.err(vnode, "range", f"'{name}' is a duration in ticks and cannot be negative")
                        continue
                    if unit.dims[3] != 0 and value > MAX_TICK_COUNT:
                        self.err(vnode, "limit", f"'{name}' = {value:g} ticks is more than {MAX_TICK_COUNT} (limit)")
                        continue
                    if abs(value) > MAX_INT:
                        self.err(vnode, "limit", f"'{name}' = {value:g} is a whole number beyond 2^53 (limit)")
                        continue
                    value = int(value)
                    ty = Type("int", unit)
                else:
                    value = float(value)
                    ty = Type("real", unit)
            rng = self.range(m.get("range"), name)
            if rng is not None and not isinstance(value, bool) and not (rng[0] <= value <= rng[1]):
                self.err(vnode, "range", f"'{name}' = {value} lies outside its admissible range [{rng[0]}, {rng[1]}]")
            self.param_values[name] = value
            out.append(
                Parameter(
                    name,
                    value,
                    ty,
                    self.string(m.get("description"), "description"),
                    self.loc(pn),
                    rng,
                    self.string(m.get("paper"), "paper"),
                    self.string(m.get("note"), "note"),
                )
            )
        return tuple(out)

    def range(self, node: YNode | None, name: str) -> tuple[float, float] | None:
        if node is None:
            return None
        items = self.seq(node, f"range of '{name}'")
        if len(items) != 2:
            self.err(node, "range", f"range of '{name}' must be [low, high]")
            return None
        lo, hi = self.number(items[0], "range low"), self.number(items[1], "range high")
        if lo is None or hi is None:
            return None
        if lo > hi:
            self.err(node, "range", f"range of '{name}' is empty: {lo} > {hi}")
            return None
        return (float(lo), float(hi))

    def inputs(self, node: YNode | None) -> tuple[Input, ...]:
        out = []
        allowed = KEYS["input"]
        for name, n in self.mapping(node, "inputs").items():
            m = self.keys(n, allowed, f"input '{name}'")
            if m is None or not self.declare(name, "inputs", n):
                continue
            base = self.string(m.get("type"), "type", "real")
            if base not in ("real", "int", "bool"):
                self.err(
                    m.get("type"),
                    "type",
                    f"input type must be real, int or bool, not '{base}'",
                    suggest(base, ["real", "int", "bool"]),
                )
                continue
            unit = self.unit(m.get("unit"), f"unit of '{name}'")
            rng = self.range(m.get("range"), name)
            if base != "bool" and rng is None:
                self.err(n, "range", f"numeric input '{name}' needs a physical range [low, high]")
            if base == "int" and rng is not None and max(abs(rng[0]), abs(rng[1])) > MAX_INT:
                self.err(m.get("range"), "limit", f"the range of int input '{name}' reaches beyond 2^53 (limit)")
            if base != "bool" and rng is not None:
                self.ranges[name] = rng
            out.append(
                Input(
                    name,
                    Type(base, unit),  # type: ignore[arg-type]
                    self.string(m.get("description"), "description"),
                    self.loc(n),
                    rng,
                    self.string(m.get("note"), "note"),
                )
            )
        return tuple(out)

    def derived(self, node: YNode | None, syms: dict[str, Symbol]) -> tuple[Derived, ...]:
        out = []
        allowed = KEYS["derived"]
        local = dict(syms)
        for name, n in self.mapping(node, "derived").items():
            m = self.keys(n, allowed, f"derived signal '{name}'")
            if m is None or not self.declare(name, "derived", n):
                continue
            e = self.expr(m.get("expr"), Scope(self.file, local, what=f"derived signal '{name}'"))
            if e is None or e.ty is None:
                continue
            size = self.last_size
            if "unit" in m:
                unit = self.unit(m.get("unit"), f"unit of '{name}'")
                if not e.ty.numeric or not e.ty.unit.same_dimension(unit):
                    self.err(m.get("expr"), "unit", f"'{name}' is declared in {unit} but its expression is {e.ty}")
                    continue
                try:
                    e = convert(e, e.ty.unit, unit)
                except FoldLimitError as exc:
                    self.err(m.get("expr"), "limit", f"derived signal '{name}': {exc}")
                    continue
            assert e.ty is not None
            self.inlined[name] = (size[0] + 1, size[1] + 1, size[2])  # + a unit conversion, if any
            out.append(
                Derived(
                    name,
                    e.ty,
                    e,
                    self.string(m.get("description"), "description"),
                    self.loc(n),
                    self.string(m.get("note"), "note"),
                )
            )
            local[name] = Symbol("derived", e.ty)
        return tuple(out)

    def variables(self, node: YNode | None) -> tuple[Variable, ...]:
        out = []
        allowed = KEYS["variable"]
        for name, n in self.mapping(node, "variables").items():
            m = self.keys(n, allowed, f"variable '{name}'")
            if m is None or not self.declare(name, "variables", n):
                continue
            kind = self.string(m.get("type"), "type", "")
            init_node = m.get("init")
            if kind == "counter":
                ty = Type("int", TICK)
                init: Any = 0 if init_node is None else self.number(init_node, "init")
                if init is None or not float(init).is_integer() or init < 0:
                    self.err(init_node, "type", f"counter '{name}' starts at a whole number of ticks >= 0")
                    continue
                if init > MAX_TICK_COUNT:
                    self.err(init_node, "limit", f"counter '{name}' starts above {MAX_TICK_COUNT} ticks (limit)")
                    continue
                init = int(init)
            elif kind == "flag":
                ty = BOOL
                init = False if init_node is None else init_node.value
                if not isinstance(init, bool):
                    self.err(init_node, "type", f"flag '{name}' starts true or false")
                    continue
            elif kind == "value":
                ty = Type("real", self.unit(m.get("unit"), f"unit of '{name}'"))
                init = 0.0 if init_node is None else self.number(init_node, "init")
                if init is None:
                    continue
                init = float(init)
            else:
                self.err(
                    m.get("type") or n,
                    "type",
                    f"variable type must be counter, flag or value, not '{kind}'",
                    suggest(kind, ["counter", "flag", "value"]),
                )
                continue
            out.append(Variable(name, kind, ty, init, self.string(m.get("description"), "description"), self.loc(n)))
        return tuple(out)

    def commands(self, node: YNode | None, inputs: dict[str, Input]) -> tuple[str, ...]:
        out = []
        for n in self.seq(node, "commands"):
            name = self.string(n, "command")
            if name not in inputs:
                self.err(
                    n,
                    "unknown-name",
                    f"command channel '{name}' must name an input (the nominal command)",
                    suggest(name, inputs),
                )
                continue
            if name in out:
                self.err(n, "duplicate-name", f"command channel '{name}' listed twice")
                continue
            out.append(name)
        return tuple(out)

    def states(self, node: YNode | None) -> tuple[OpState, ...]:
        out = []
        for name, n in self.mapping(node, "states").items():
            m = self.keys(n, KEYS["state"], f"state '{name}'")
            if m is None or not self.declare(name, "states", n):
                continue
            out.append(
                OpState(
                    name,
                    self.string(m.get("title"), "title"),
                    self.string(m.get("description"), "description"),
                    self.loc(n),
                )
            )
        if not out and node is not None:
            self.err(node, "structure", "a spec declares at least one operational state")
        return tuple(out)

    def guards(self, node: YNode | None, syms: dict[str, Symbol]) -> tuple[Guard, ...]:
        out = []
        local = dict(syms)
        allowed = KEYS["guard"]
        for name, n in self.mapping(node, "guards").items():
            m = self.keys(n, allowed, f"guard '{name}'")
            if m is None or not self.declare(name, "guards", n):
                continue
            # a guard is evaluated where a rule uses it: it counts per tick there, inlined
            e = self.expr(m.get("expr"), Scope(self.file, local, what=f"guard '{name}'"), per_tick=False)
            local[name] = Symbol("guard", BOOL)  # later guards may use earlier ones
            if e is not None:
                self.inlined[name] = self.last_size
            if e is None:
                self.broken_guards.add(name)  # still a known name: no cascade of errors
                continue
            if e.ty != BOOL:
                self.err(m.get("expr"), "type", f"guard '{name}' must be a condition (bool), but it is {e.ty}")
                continue
            out.append(
                Guard(
                    name,
                    e,
                    self.string(m.get("description"), "description"),
                    self.loc(n),
                    self.string(m.get("paper"), "paper"),
                    self.string(m.get("note"), "note"),
                )
            )
        return tuple(out)

    def assigns(
        self, node: YNode | None, syms: dict[str, Symbol], targets: Callable[[str], str | None], what: str
    ) -> tuple[Assign, ...]:
        out = []
        for target, vn in self.mapping(node, what).items():
            kind = targets(target)
            if kind is None:
                cands = [k for k, s in syms.items() if s.kind in ("var", "channel")]
                self.err(vn, "unknown-name", f"'{target}' cannot be assigned in {what}", suggest(target, cands))
                continue
            e = self.expr(vn, Scope(self.file, syms, what=f"{what} of '{target}'"))
            if e is None:
                continue
            e = self.coerce(e, syms[target].type, vn, target)
            if e is not None:
                self.constant_in_range(target, kind, syms[target].type, e, vn, what)  # kept: no cascade
                out.append(Assign(target, kind, e, self.loc(vn)))
        return tuple(out)

    def constant_in_range(self, target: str, kind: str, ty: Type, e: Expr, node: YNode, what: str) -> bool:
        """A constant value (literals and parameters only) assigned to a command channel lies in
        the channel's declared range; one assigned to a counter in 0..MAX_TICK_COUNT ticks."""
        if not ty.numeric:
            return True
        v = self.const_value(e)
        if v is None:
            return True
        if kind == "channel" and target in self.ranges:
            lo, hi = self.ranges[target]
            if not lo <= v <= hi:  # NaN included
                line = self.names.get(target, ("", 0))[1]
                self.err(
                    node,
                    "range",
                    f"{what}: '{target}' = {v:g} lies outside the declared range [{lo:g}, {hi:g}] of the channel",
                    f"the range is declared with input '{target}' (line {line})" if line else "",
                )
                return False
        elif kind == "var" and ty.unit.dims[3] != 0 and not 0 <= v <= MAX_TICK_COUNT:
            code, why = ("range", "cannot be negative") if v < 0 else ("limit", f"is limited to {MAX_TICK_COUNT}")
            self.err(node, code, f"{what}: counter '{target}' = {v:g} ticks: a counter {why}")
            return False
        return True

    def coerce(self, e: Expr, want: Type, node: YNode, target: str) -> Expr | None:
        got = e.ty
        assert got is not None
        if want.base in ("bool", "mode"):
            if got != want:
                self.err(node, "type", f"'{target}' is {want} but the value is {got}")
                return None
            return e
        if not got.numeric:
            self.err(node, "type", f"'{target}' is {want} but the value is {got}")
            return None
        if want.base == "int" and got.base != "int":
            self.err(node, "type", f"'{target}' is a whole number ({want}) but the value is {got}")
            return None
        bare_zero = isinstance(e, Const) and e.value == 0 and not e.unit
        if not bare_zero and not got.unit.same_dimension(want.unit):
            hint = f"write the number with its unit, e.g. '1 {want.unit}'" if got.unit.dimensionless else ""
            self.err(
                node,
                "unit",
                f"'{target}' is in {want.unit} ({want.unit.describe()}) but the value is in "
                f"{got.unit} ({got.unit.describe()})",
                hint,
            )
            return None
        if bare_zero:
            return Const(0 if want.base == "int" else 0.0, "0", line=e.line, col=e.col, ty=want)
        if want.base == "real" and isinstance(e, Const) and isinstance(e.value, int):
            e = Const(float(e.value), e.text, line=e.line, col=e.col, ty=Type("real", got.unit))
        try:
            return convert(e, got.unit, want.unit) if got.unit != want.unit else e
        except FoldLimitError as exc:
            self.err(node, "limit", f"'{target}': {exc}")
            return None

    def outputs(
        self, node: YNode | None, syms: dict[str, Symbol], commands: tuple[str, ...], states: list[str]
    ) -> tuple[Output, ...]:
        out = []
        allowed = KEYS["output"]
        for name, n in self.mapping(node, "outputs").items():
            m = self.keys(n, allowed, f"output '{name}'")
            if m is None or not self.declare(name, "outputs", n):
                continue
            st = self.string(m.get("state"), "state")
            if st not in states:
                self.err(
                    m.get("state"), "unknown-state", f"output '{name}' names unknown state '{st}'", suggest(st, states)
                )
            asg = self.assigns(m.get("set"), syms, lambda t: "channel" if t in commands else None, f"output '{name}'")
            out.append(
                Output(
                    name,
                    st,
                    asg,
                    self.string(m.get("description"), "description"),
                    self.loc(n),
                    self.string(m.get("paper"), "paper"),
                    self.string(m.get("note"), "note"),
                )
            )
        return tuple(out)

    def rules(self, node: YNode | None, syms: dict[str, Symbol], outputs: set[str]) -> tuple[Rule, ...]:
        out = []
        ids: set[str] = set()
        allowed = KEYS["rule"]
        for rn in self.seq(node, "rules"):
            m = self.keys(rn, allowed, "rule")
            if m is None:
                continue
            rid = self.string(m.get("id"), "id")
            if rid in ids:
                self.err(m.get("id"), "duplicate-name", f"rule id '{rid}' used twice")
            ids.add(rid)
            body = self.stmts(m.get("do"), syms, outputs, f"rule {rid}")
            if "when" in m:
                cond = self.condition(m.get("when"), syms, f"rule {rid}")
                orelse = self.stmts(m.get("else"), syms, outputs, f"rule {rid}")
                body = (If(((cond, body),), orelse, self.loc(m["when"])),) if cond is not None else ()
            elif "else" in m:
                self.err(m["else"], "structure", f"rule {rid} has 'else' without 'when'")
            out.append(
                Rule(
                    rid,
                    body,
                    self.string(m.get("description"), "description"),
                    self.loc(rn),
                    self.string(m.get("note"), "note"),
                    self.string(m.get("paper"), "paper"),
                )
            )
        return tuple(out)

    def condition(self, node: YNode | None, syms: dict[str, Symbol], what: str) -> Expr | None:
        e = self.expr(node, Scope(self.file, syms, what=f"condition of {what}"))
        if e is not None and e.ty != BOOL:
            self.err(node, "type", f"condition of {what} must be a bool, but it is {e.ty}")
            return None
        return e

    def stmts(self, node: YNode | None, syms: dict[str, Symbol], outputs: set[str], what: str) -> tuple[Stmt, ...]:
        out: list[Stmt] = []
        for sn in self.seq(node, f"body of {what}"):
            m = self.mapping(sn, f"statement in {what}")
            if not m:
                if isinstance(sn.value, dict):
                    self.err(sn, "structure", f"empty statement in {what}")
                continue
            if "apply" in m:
                self.keys(sn, KEYS["apply"], "apply statement")
                name = self.string(m["apply"], "apply")
                if name not in outputs:
                    self.err(m["apply"], "unknown-name", f"unknown output '{name}'", suggest(name, outputs))
                    continue
                out.append(Apply(name, self.loc(m["apply"])))
            elif "set" in m:
                self.keys(sn, KEYS["set"], "set statement")

                def target(t: str) -> str | None:
                    s = syms.get(t)
                    return s.kind if s is not None and s.kind in ("var", "channel") else None

                out.extend(self.assigns(m["set"], syms, target, f"{what}"))
            elif "if" in m:
                self.keys(sn, KEYS["if"], "if statement")
                branches = []
                cond = self.condition(m["if"], syms, what)
                body = self.stmts(m.get("then"), syms, outputs, what)
                if cond is not None:
                    branches.append((cond, body))
                for en in self.seq(m.get("elif"), "elif"):
                    em = self.keys(en, KEYS["elif"], "elif branch")
                    if em is None or "if" not in em:
                        continue
                    c2 = self.condition(em["if"], syms, what)
                    b2 = self.stmts(em.get("then"), syms, outputs, what)
                    if c2 is not None:
                        branches.append((c2, b2))
                orelse = self.stmts(m.get("else"), syms, outputs, what)
                if branches:
                    out.append(If(tuple(branches), orelse, self.loc(m["if"])))
            else:
                k = next(iter(m))
                self.err(
                    sn,
                    "structure",
                    f"unknown statement '{k}' in {what}: use 'set', 'apply' or 'if'",
                    suggest(k, ["set", "apply", "if"]),
                )
        return tuple(out)

    def failsafe(
        self, node: YNode | None, syms: dict[str, Symbol], commands: tuple[str, ...], params: set[str]
    ) -> FailSafe:
        m = self.keys(node, KEYS["failsafe"], "failsafe") if node is not None else None
        if m is None:
            return FailSafe((), Loc(self.file, 1, 1))
        consts = {k: s for k, s in syms.items() if s.kind == "param"}
        consts.update({c: syms[c] for c in commands if c in syms})
        asg = self.assigns(m.get("set"), {**consts}, lambda t: "channel" if t in commands else None, "failsafe")
        # the fail-safe command must not depend on the (possibly invalid) inputs
        for a in asg:
            from .expr import Name, walk

            for sub in walk(a.expr):
                if isinstance(sub, Name) and sub.name not in params:
                    self.err(
                        None,
                        "failsafe",
                        f"the fail-safe value of '{a.target}' must be a constant, not use '{sub.name}'",
                        at=(a.loc.line, a.loc.col),
                    )
        missing = [c for c in commands if c not in {a.target for a in asg}]
        if missing:
            self.err(node, "failsafe", f"the fail-safe command must set every channel; missing: {', '.join(missing)}")
        return FailSafe(asg, self.loc(node))  # type: ignore[arg-type]

    def properties(
        self,
        node: YNode | None,
        base: dict[str, Symbol],
        variables: tuple[Variable, ...],
        commands: tuple[str, ...],
        inputs: dict[str, Input],
        states: list[str],
    ) -> tuple[Property, ...]:
        out = []
        syms = dict(base)
        syms.update({v.name: Symbol("var", v.type) for v in variables})
        syms.update({c: Symbol("out", inputs[c].type) for c in commands if c in inputs})
        syms["mode"] = Symbol("mode", MODE)
        syms.update({s: Symbol("mode_const", MODE) for s in states})
        pre = {v.name: Symbol("pre", v.type) for v in variables}
        raw = {i.name: Symbol("raw", i.type) for i in inputs.values()}
        allowed = KEYS["property"]
        ids: set[str] = set()
        for pn in self.seq(node, "properties"):
            m = self.keys(pn, allowed, "property")
            if m is None:
                continue
            pid = self.string(m.get("id"), "id")
            if pid in ids:
                self.err(m.get("id"), "duplicate-name", f"property id '{pid}' used twice")
            ids.add(pid)
            kind = self.string(m.get("kind"), "kind")
            if kind not in PROPERTY_KINDS:
                self.err(
                    m.get("kind"),
                    "property",
                    f"property kind must be one of {', '.join(PROPERTY_KINDS)}",
                    suggest(kind, PROPERTY_KINDS),
                )
                continue
            expect = self.string(m.get("expect"), "expect", "")
            if expect not in EXPECTS:
                self.err(
                    m.get("expect"),
                    "property",
                    f"expect must be one of {', '.join(e for e in EXPECTS if e)}",
                    suggest(expect, EXPECTS),
                )
            assume = self.string(m.get("assume"), "assume", "")
            if assume not in ASSUMES:
                self.err(
                    m.get("assume"),
                    "property",
                    f"assume must be one of {', '.join(a for a in ASSUMES if a)}",
                    suggest(assume, ASSUMES),
                )
                assume = ""
            scope = Scope(self.file, syms, pre=pre, raw=raw, what=f"property {pid}")
            e = self.expr(m.get("expr"), scope, per_tick=False)
            if e is not None and e.ty != BOOL:
                self.err(m.get("expr"), "type", f"property {pid} must be a condition (bool), but it is {e.ty}")
                e = None
            trig = None
            within = 0
            if kind == "response":
                trig = self.expr(m.get("trigger"), scope, per_tick=False)
                if m.get("trigger") is None:
                    self.err(pn, "missing-key", f"response property {pid} needs 'trigger'")
                w = m.get("within")
                within_text = self.string(w, "within", "")
                try:
                    u = within_text.split(None, 1)
                    if not _WHOLE.fullmatch(u[0]) or len(u[0]) > len(str(MAX_WITHIN_TICKS)) + 1:
                        raise ValueError  # digits bounded before int()
                    within = int(u[0])
                    if within < 0 or parse_unit(u[1] if len(u) > 1 else "ticks") != TICK:
                        raise ValueError
                except (ValueError, IndexError, UnitParseError):
                    if u and _WHOLE.fullmatch(u[0]):
                        self.err(w, "limit", f"response property {pid}: within more than {MAX_WITHIN_TICKS} (limit)")
                    else:
                        self.err(w or pn, "property", f"response property {pid} needs 'within: N ticks' (N >= 0)")
                    within = 0
                else:
                    if within > MAX_WITHIN_TICKS:
                        self.err(w, "limit", f"response property {pid}: within {within} ticks is more than "
                                 f"{MAX_WITHIN_TICKS} ticks (limit)")
            elif "trigger" in m or "within" in m:
                self.err(pn, "property", f"'trigger'/'within' only apply to response properties ({pid} is {kind})")
            if e is None or (kind == "response" and trig is None):
                continue
            out.append(
                Property(
                    pid, kind, e, self.string(m.get("description"), "description"), self.loc(pn), trig, within, expect,
                    assume,
                )
            )
        return tuple(out)


def load(source: str | os.PathLike[str], *, name: str | None = None) -> Spec:
    """Load a spec from a path or from YAML text.

    A ``str`` containing a newline, or not naming an existing file, is taken as spec text
    (``name`` is then the file name used in diagnostics, default ``<spec>``).
    Raises :class:`SpecError` for every kind of invalid spec, and nothing else.
    """
    if isinstance(source, os.PathLike) or (
        isinstance(source, str) and "\n" not in source and len(source) < 4096 and source.endswith((".yaml", ".yml"))
    ):
        path = Path(source)
        try:
            with path.open("rb") as fh:  # bounded read: a huge (or endless) file is not read whole
                data = fh.read(MAX_FILE_BYTES + 1)
        except OSError as exc:
            raise SpecError([Diagnostic(str(path), 1, 1, "io", f"cannot read spec: {exc.strerror or exc}")]) from None
        if len(data) > MAX_FILE_BYTES:
            raise SpecLimitError(
                [Diagnostic(name or str(path), 1, 1, "limit", f"spec larger than {MAX_FILE_BYTES} bytes")]
            )
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SpecError(
                [Diagnostic(str(path), 1, 1, "encoding", f"spec is not UTF-8 text ({exc.reason})")]
            ) from None
        file = name or str(path)
    else:
        text = str(source)
        file = name or "<spec>"
    b = _Builder(text, file)
    try:
        spec = b.build()
    except SpecError:
        raise
    except _TooManyErrors:
        spec = None
    except RecursionError:  # pragma: no cover - the depth limits make this unreachable
        raise SpecError([Diagnostic(file, 1, 1, "limit", "spec too deeply nested")], text) from None
    if spec is None:
        codes = {d.code for d in b.diags}
        if "limit" in codes:
            raise SpecLimitError(b.diags, text)
        if codes <= {"syntax", "yaml"}:
            raise SpecSyntaxError(b.diags, text)
        raise SpecTypeError(b.diags, text)
    return spec
