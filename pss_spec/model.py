"""The immutable, typed model of a spec, as returned by :func:`pss_spec.load`.

Every element carries a :class:`Loc` (file, line, column). Expressions are resolved
(typed, unit-converted) :mod:`pss_spec.expr` trees.

Statements (:data:`Stmt`: :class:`Assign`, :class:`Apply`, :class:`If`) are executed or
translated by :class:`StmtVisitor` subclasses, one ``visit_<ClassName>`` method per statement
form, as expressions are by :class:`pss_spec.expr.ExprVisitor`; :data:`STMT_TYPES` lists the
forms so that a test can check every backend is complete.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import Any, Generic, TypeVar

from .expr import Expr, Type
from .units import Unit

__all__ = [
    "STMT_TYPES",
    "Apply",
    "Assign",
    "Derived",
    "FailSafe",
    "Guard",
    "If",
    "Input",
    "Loc",
    "OpState",
    "Output",
    "Parameter",
    "Property",
    "Rule",
    "Spec",
    "Stmt",
    "StmtVisitor",
    "Variable",
]


@dataclass(frozen=True)
class Loc:
    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class Parameter:
    """A calibrated constant: ``value`` is in ``unit`` (e.g. 7.5 with unit km/h)."""

    name: str
    value: float | int | bool
    type: Type
    description: str
    loc: Loc
    range: tuple[float, float] | None = None
    paper: str = ""
    note: str = ""

    @property
    def unit(self) -> Unit:
        return self.type.unit


@dataclass(frozen=True)
class Input:
    """A signal read each tick. ``range`` is the physical range (inclusive); outside it,
    or NaN/inf, the shield outputs its fail-safe command."""

    name: str
    type: Type
    description: str
    loc: Loc
    range: tuple[float, float] | None = None
    #: where the range comes from (the spec's ``note:``)
    note: str = ""


@dataclass(frozen=True)
class Derived:
    """A signal computed from inputs and parameters at the start of each tick."""

    name: str
    type: Type
    expr: Expr
    description: str
    loc: Loc
    note: str = ""


@dataclass(frozen=True)
class Variable:
    """Discrete state kept across ticks: a tick ``counter``, a boolean ``flag``, or a
    ``value`` (a real held between assignments, e.g. the recovery steer)."""

    name: str
    kind: str
    type: Type
    init: float | int | bool
    description: str
    loc: Loc


@dataclass(frozen=True)
class OpState:
    """An operational state z1..z6 (reported as the tick's ``mode``)."""

    name: str
    title: str
    description: str
    loc: Loc


@dataclass(frozen=True)
class Guard:
    """A named guard u1..u5: a boolean expression evaluated where a rule references it,
    so it reads the working command as modified by the rules before."""

    name: str
    expr: Expr
    description: str
    loc: Loc
    paper: str = ""
    note: str = ""


@dataclass(frozen=True)
class Assign:
    """``target := expr``; ``target_kind`` is ``var`` or ``channel``."""

    target: str
    target_kind: str
    expr: Expr
    loc: Loc


@dataclass(frozen=True)
class Apply:
    """Apply an output y1..y6: its assignments to command channels, and its state as mode."""

    output: str
    loc: Loc


@dataclass(frozen=True)
class If:
    """``if c1: b1 elif c2: b2 ... else: orelse`` (first true branch runs)."""

    branches: tuple[tuple[Expr, tuple[Stmt, ...]], ...]
    orelse: tuple[Stmt, ...]
    loc: Loc


Stmt = Assign | Apply | If

#: Every statement form, in the order of :data:`Stmt`; a :class:`StmtVisitor` has a
#: ``visit_<ClassName>`` method for each.
STMT_TYPES: tuple[type[Assign] | type[Apply] | type[If], ...] = (Assign, Apply, If)
_STMT_METHOD: dict[type, str] = {t: "visit_" + t.__name__ for t in STMT_TYPES}

C = TypeVar("C")


class StmtVisitor(Generic[C]):
    """Dispatch a statement on its class to ``visit_<ClassName>(stmt, ctx)``.

    Statements are run for their effect: the methods return nothing. ``ctx`` is what a
    backend passes down the nesting of :class:`If` bodies (a row mask, a path condition, an
    indentation...; ``None`` where nothing is). A node of another class, or a subclass lacking
    the method for a form, raises NotImplementedError naming both (not TypeError, which the
    interpreter's defensive tick handler would turn into a fail-safe tick);
    ``tests/pss_spec/test_visitors.py`` checks every backend is complete.
    """

    def visit_stmt(self, s: Stmt, ctx: C) -> None:
        name = _STMT_METHOD.get(type(s))
        if name is None:
            forms = ", ".join(t.__name__ for t in STMT_TYPES)
            raise NotImplementedError(f"{type(self).__name__}: {type(s).__name__} is not a statement form "
                                      f"({forms})")
        try:
            method: Callable[[Any, C], None] = getattr(self, name)
        except AttributeError:
            raise NotImplementedError(f"{type(self).__name__} has no {name}: a statement visitor needs one "
                                      "method per form of pss_spec.model.STMT_TYPES") from None
        method(s, ctx)

    def visit_body(self, body: tuple[Stmt, ...], ctx: C) -> None:
        """Every statement of ``body`` in order, each with ``ctx``."""
        for s in body:
            self.visit_stmt(s, ctx)


@dataclass(frozen=True)
class Output:
    """An override y1..y6: assignments to command channels; ``state`` is reported as mode."""

    name: str
    state: str
    assigns: tuple[Assign, ...]
    description: str
    loc: Loc
    paper: str = ""
    note: str = ""


@dataclass(frozen=True)
class Rule:
    """One stage of the tick, run in declared order; later rules overwrite earlier ones."""

    id: str
    body: tuple[Stmt, ...]
    description: str
    loc: Loc
    note: str = ""
    paper: str = ""


@dataclass(frozen=True)
class FailSafe:
    """The command for NaN, infinite or out-of-range inputs. The discrete state is held."""

    assigns: tuple[Assign, ...]
    loc: Loc
    mode: str = "failsafe"


@dataclass(frozen=True)
class Property:
    """A property for ``pss-check``.

    ``invariant``: ``expr`` holds on every tick. ``response``: whenever ``trigger`` holds,
    ``expr`` holds within ``within`` ticks (that tick included). ``reachable``: some input
    sequence makes ``expr`` hold. ``expect`` is the verdict the author expects, if stated.
    Fail-safe ticks (an input NaN, infinite or outside its range) belong to the checked input
    sequences unless ``assume`` is ``"valid_inputs"``: the property is then claimed only for
    input sequences whose every tick is valid.
    """

    id: str
    kind: str
    expr: Expr
    description: str
    loc: Loc
    trigger: Expr | None = None
    within: int = 0
    expect: str = ""
    assume: str = ""

    @property
    def assumes_valid_inputs(self) -> bool:
        return self.assume == "valid_inputs"


@dataclass(frozen=True)
class Spec:
    """A loaded, valid spec. Immutable; lookups by name via the ``*_by_name`` maps."""

    name: str
    version: str
    tick_s: Fraction
    file: str
    sha256: str
    format: int
    description: str
    parameters: tuple[Parameter, ...]
    inputs: tuple[Input, ...]
    derived: tuple[Derived, ...]
    variables: tuple[Variable, ...]
    commands: tuple[str, ...]
    states: tuple[OpState, ...]
    default_state: str
    guards: tuple[Guard, ...]
    outputs: tuple[Output, ...]
    rules: tuple[Rule, ...]
    failsafe: FailSafe
    properties: tuple[Property, ...] = field(default=())

    @cached_property
    def param_by_name(self) -> dict[str, Parameter]:
        return {p.name: p for p in self.parameters}

    @cached_property
    def input_by_name(self) -> dict[str, Input]:
        return {i.name: i for i in self.inputs}

    @cached_property
    def variable_by_name(self) -> dict[str, Variable]:
        return {v.name: v for v in self.variables}

    @cached_property
    def guard_by_name(self) -> dict[str, Guard]:
        return {g.name: g for g in self.guards}

    @cached_property
    def output_by_name(self) -> dict[str, Output]:
        return {o.name: o for o in self.outputs}

    @cached_property
    def derived_by_name(self) -> dict[str, Derived]:
        return {d.name: d for d in self.derived}

    @property
    def modes(self) -> tuple[str, ...]:
        """Mode names as reported by ``step``: the states, then ``failsafe``."""
        return (*(s.name for s in self.states), self.failsafe.mode)
