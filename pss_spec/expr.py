"""The typed expression AST shared by every backend.

Nodes are frozen dataclasses carrying their spec line and column. The parser builds them
with ``ty=None``; :mod:`pss_spec.resolve` returns a copy in which every node has its
:class:`Type`, every :class:`Name` its ``kind``, and every unit conversion is an explicit
:class:`Convert` node, so backends never reason about units.

Backends are visitors (:class:`ExprVisitor`) with one ``visit_<NodeName>`` method per node
type; :data:`NODE_TYPES` lists them so a test can check every backend is complete.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Generic, Literal, TypeVar

from .units import DIMENSIONLESS, TICK, Unit

__all__ = [
    "NODE_TYPES",
    "BinOp",
    "Call",
    "Compare",
    "Cond",
    "Const",
    "Convert",
    "Expr",
    "ExprVisitor",
    "Logic",
    "Name",
    "Neg",
    "Not",
    "Type",
    "walk",
]

Base = Literal["real", "int", "bool", "mode"]


@dataclass(frozen=True)
class Type:
    """The static type of an expression: a base sort and, for numbers, a unit."""

    base: Base
    unit: Unit = DIMENSIONLESS

    @property
    def numeric(self) -> bool:
        return self.base in ("real", "int")

    def __str__(self) -> str:
        if self.numeric and not self.unit.dimensionless:
            return f"{self.base} [{self.unit}]"
        return self.base


BOOL = Type("bool")
MODE = Type("mode")
REAL = Type("real")
INT = Type("int")
TICKS = Type("int", TICK)


@dataclass(frozen=True, kw_only=True)
class Expr:
    """Base of all expression nodes: source position and (after resolution) type."""

    line: int = 0
    col: int = 0
    ty: Type | None = field(default=None, compare=False)

    def children(self) -> tuple[Expr, ...]:
        return ()


@dataclass(frozen=True)
class Const(Expr):
    """A literal: number (already in its unit's own scale), bool, or mode name (``z4``)."""

    value: float | int | bool | str
    text: str = ""
    unit: str = ""  # the unit written after a literal number, before resolution


@dataclass(frozen=True)
class Name(Expr):
    """A reference. ``kind`` is set by resolution.

    Kinds: ``param``, ``input``, ``derived``, ``var`` (discrete state), ``channel`` (the
    working command), ``guard`` (a named guard, evaluated where referenced); in property
    expressions also ``out`` (a command channel's output), ``raw`` (an input as given),
    ``pre`` (a state variable before the tick), ``mode`` (the tick's operational state).
    """

    name: str
    kind: str = ""


@dataclass(frozen=True)
class Neg(Expr):
    operand: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.operand,)


@dataclass(frozen=True)
class Not(Expr):
    operand: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.operand,)


@dataclass(frozen=True)
class BinOp(Expr):
    """Arithmetic: ``+ - * /``."""

    op: str
    lhs: Expr
    rhs: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.lhs, self.rhs)


@dataclass(frozen=True)
class Compare(Expr):
    """``< <= > >= == !=`` (not chained)."""

    op: str
    lhs: Expr
    rhs: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.lhs, self.rhs)


@dataclass(frozen=True)
class Logic(Expr):
    """``and``, ``or``, ``implies`` (short-circuit where the backend can)."""

    op: str
    lhs: Expr
    rhs: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.lhs, self.rhs)


@dataclass(frozen=True)
class Call(Expr):
    """A builtin: ``abs min max sqrt sin cos`` (``pre``/``input`` are resolved to Names)."""

    func: str
    args: tuple[Expr, ...]

    def children(self) -> tuple[Expr, ...]:
        return self.args


@dataclass(frozen=True)
class Cond(Expr):
    """``if c then a else b``."""

    cond: Expr
    then: Expr
    other: Expr

    def children(self) -> tuple[Expr, ...]:
        return (self.cond, self.then, self.other)


@dataclass(frozen=True)
class Convert(Expr):
    """An exact unit conversion inserted by resolution: value * factor."""

    operand: Expr
    factor: Fraction

    def children(self) -> tuple[Expr, ...]:
        return (self.operand,)


NODE_TYPES: tuple[type[Expr], ...] = (Const, Name, Neg, Not, BinOp, Compare, Logic, Call, Cond, Convert)

BUILTINS: dict[str, int] = {"abs": 1, "sqrt": 1, "sin": 1, "cos": 1, "min": 2, "max": 2}

T = TypeVar("T")


class ExprVisitor(Generic[T]):
    """Dispatch on the node's class name to ``visit_<ClassName>``."""

    def visit(self, node: Expr) -> T:
        method: Callable[[Any], T] = getattr(self, "visit_" + type(node).__name__)
        return method(node)


def walk(node: Expr) -> Iterator[Expr]:
    """All nodes of a tree, pre-order."""
    stack = [node]
    while stack:
        n = stack.pop()
        yield n
        stack.extend(reversed(n.children()))
