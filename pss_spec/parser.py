"""Expression text -> untyped AST. A small precedence-climbing parser; nothing is evaluated.

Grammar (lowest precedence first)::

    expr     := 'if' expr 'then' expr 'else' expr | implies
    implies  := or ('implies' implies)?
    or       := and ('or' and)*
    and      := not ('and' not)*
    not      := 'not' not | compare
    compare  := sum (('<'|'<='|'>'|'>='|'=='|'!=') sum)?
    sum      := term (('+'|'-') term)*
    term     := unary (('*'|'/') unary)*
    unary    := '-' unary | atom
    atom     := NUMBER [UNIT] | 'true' | 'false' | NAME | NAME '(' expr (',' expr)* ')'
              | '(' expr ')'

A number may be followed by a unit (``7.5 km/h``, ``0.075 m``, ``21 ticks``). Attribute
access, indexing, strings, lambdas and anything else Python would accept are syntax errors.
Numbers, units, length and depth are bounded (:mod:`pss_spec.limits`); a bound is checked on
the text before anything is converted, so no literal computes a huge integer or Fraction.
"""

from __future__ import annotations

import bisect
import math
import re
from dataclasses import dataclass
from typing import TypedDict

from .errors import Diagnostic, SpecLimitError, SpecSyntaxError
from .expr import BinOp, Call, Compare, Cond, Const, Expr, Logic, Name, Neg, Not
from .limits import (
    MAX_DECIMAL_EXPONENT,
    MAX_EXPR_CHARS,
    MAX_EXPR_DEPTH,
    MAX_EXPR_TREE_DEPTH,
    MAX_INT,
    MAX_NUMBER_CHARS,
    MAX_TICK_COUNT,
)
from .units import UNIT_ATOMS, UnitLimitError, UnitParseError, parse_unit

__all__ = ["MAX_EXPR_CHARS", "MAX_EXPR_DEPTH", "Source", "check_number_text", "parse_expr", "tree_depth"]

KEYWORDS = {"and", "or", "not", "implies", "if", "then", "else", "true", "false"}

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<num>(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][-+]?[0-9]+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><=|>=|==|!=|[-+*/<>(),])
    """,
    re.VERBOSE,
)
_NUMBER_RE = re.compile(r"[-+]?(?P<mant>[0-9]*\.?[0-9]*)(?:[eE](?P<exp>[-+]?[0-9]+))?")
_UNIT_RE = re.compile(r"[ \t]*([A-Za-z]+(?:\^-?\d+)?(?:/[A-Za-z]+(?:\^-?\d+)?)*)")


@dataclass(frozen=True)
class Source:
    """Where an expression string sits in the spec file (1-based line/col of its first char)."""

    file: str
    line: int
    col: int
    #: optional exact (line, col) of each character of the text (multi-line YAML scalars)
    positions: tuple[tuple[int, int], ...] | None = None


class _Pos(TypedDict):
    line: int
    col: int


@dataclass(frozen=True)
class _Tok:
    kind: str  # num, name, op, kw, end
    text: str
    pos: int
    unit: str = ""


class _Parser:
    def __init__(self, text: str, src: Source) -> None:
        self.text = text
        self.src = src
        # offsets of the line starts: where() is a bisection, not a count over the text
        self.line_starts = [0] + [m.end() for m in re.finditer("\n", text)] if "\n" in text else [0]
        self.toks = self._tokenize()
        self.i = 0
        self.depth = 0

    # -- positions -------------------------------------------------------------------------
    def where(self, pos: int) -> tuple[int, int]:
        if self.src.positions:
            return self.src.positions[min(pos, len(self.src.positions) - 1)]
        nl = bisect.bisect_right(self.line_starts, pos) - 1
        if nl == 0:
            return self.src.line, self.src.col + pos
        return self.src.line + nl, pos - self.line_starts[nl] + 1

    def error(self, pos: int, msg: str, hint: str = "", code: str = "syntax") -> SpecSyntaxError | SpecLimitError:
        line, col = self.where(pos)
        cls = SpecLimitError if code == "limit" else SpecSyntaxError
        return cls([Diagnostic(self.src.file, line, col, code, msg, hint=hint)])

    # -- lexing ----------------------------------------------------------------------------
    def _tokenize(self) -> list[_Tok]:
        toks: list[_Tok] = []
        pos = 0
        text = self.text
        while pos < len(text):
            if text.startswith("**", pos):
                raise self.error(pos, "unexpected '**'", "write x*x instead of a power")
            m = _TOKEN_RE.match(text, pos)
            if not m:
                ch = text[pos]
                hint = ""
                if ch == ".":
                    hint = "attribute access is not part of the expression language"
                elif ch in "'\"":
                    hint = "strings are not part of the expression language"
                elif ch == "[":
                    hint = "indexing is not part of the expression language"
                elif ch == "^" or text.startswith("**", pos):
                    hint = "write x*x instead of a power"
                raise self.error(pos, f"unexpected character {ch!r}", hint)
            kind = m.lastgroup or ""
            if kind == "ws":
                pos = m.end()
                continue
            if kind == "num":
                end = m.end()
                unit = ""
                um = _UNIT_RE.match(text, end)
                if um and um.group(1).split("/")[0].split("^")[0] in UNIT_ATOMS:
                    unit = um.group(1)
                    end = um.end()
                toks.append(_Tok("num", m.group(0), pos, unit))
                pos = end
                continue
            value = m.group(0)
            if kind == "name" and value in KEYWORDS:
                kind = "kw"
            toks.append(_Tok(kind, value, pos))
            pos = m.end()
        toks.append(_Tok("end", "", len(text)))
        return toks

    # -- helpers ---------------------------------------------------------------------------
    @property
    def tok(self) -> _Tok:
        return self.toks[self.i]

    def at(self, kind: str, text: str | None = None) -> bool:
        t = self.tok
        return t.kind == kind and (text is None or t.text == text)

    def take(self) -> _Tok:
        t = self.tok
        self.i += 1
        return t

    def expect(self, kind: str, text: str) -> _Tok:
        if not self.at(kind, text):
            t = self.tok
            found = "end of expression" if t.kind == "end" else repr(t.text)
            raise self.error(t.pos, f"expected {text!r}, found {found}")
        return self.take()

    def pos_of(self, tok: _Tok) -> _Pos:
        line, col = self.where(tok.pos)
        return {"line": line, "col": col}

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_EXPR_DEPTH:
            line, col = self.where(self.tok.pos)
            raise SpecLimitError(
                [
                    Diagnostic(
                        self.src.file, line, col, "limit", f"expression nested deeper than {MAX_EXPR_DEPTH} levels"
                    )
                ]
            )

    # -- grammar ---------------------------------------------------------------------------
    def parse(self) -> Expr:
        if self.at("end"):
            raise self.error(0, "empty expression")
        e = self.expr()
        if not self.at("end"):
            t = self.tok
            hint = "expressions are combined with 'and', 'or', 'implies'" if t.kind in ("name", "num") else ""
            raise self.error(t.pos, f"unexpected {t.text!r} after a complete expression", hint)
        return e

    def expr(self) -> Expr:
        self.enter()
        try:
            if self.at("kw", "if"):
                t = self.take()
                c = self.expr()
                self.expect("kw", "then")
                a = self.expr()
                self.expect("kw", "else")
                b = self.expr()
                return Cond(c, a, b, **self.pos_of(t))
            return self.implies()
        finally:
            self.depth -= 1

    def implies(self) -> Expr:
        lhs = self.or_()
        if self.at("kw", "implies"):
            t = self.take()
            self.enter()
            try:
                rhs = self.implies()
            finally:
                self.depth -= 1
            return Logic("implies", lhs, rhs, **self.pos_of(t))
        return lhs

    def or_(self) -> Expr:
        lhs = self.and_()
        while self.at("kw", "or"):
            t = self.take()
            lhs = Logic("or", lhs, self.and_(), **self.pos_of(t))
        return lhs

    def and_(self) -> Expr:
        lhs = self.not_()
        while self.at("kw", "and"):
            t = self.take()
            lhs = Logic("and", lhs, self.not_(), **self.pos_of(t))
        return lhs

    def not_(self) -> Expr:
        if self.at("kw", "not"):
            t = self.take()
            self.enter()
            try:
                return Not(self.not_(), **self.pos_of(t))
            finally:
                self.depth -= 1
        return self.compare()

    def compare(self) -> Expr:
        lhs = self.sum()
        if self.tok.kind == "op" and self.tok.text in ("<", "<=", ">", ">=", "==", "!="):
            t = self.take()
            rhs = self.sum()
            if self.tok.kind == "op" and self.tok.text in ("<", "<=", ">", ">=", "==", "!="):
                raise self.error(self.tok.pos, "chained comparison", "write 'a < b and b < c'")
            return Compare(t.text, lhs, rhs, **self.pos_of(t))
        return lhs

    def sum(self) -> Expr:
        lhs = self.term()
        while self.tok.kind == "op" and self.tok.text in ("+", "-"):
            t = self.take()
            lhs = BinOp(t.text, lhs, self.term(), **self.pos_of(t))
        return lhs

    def term(self) -> Expr:
        lhs = self.unary()
        while self.tok.kind == "op" and self.tok.text in ("*", "/"):
            t = self.take()
            lhs = BinOp(t.text, lhs, self.unary(), **self.pos_of(t))
        return lhs

    def unary(self) -> Expr:
        if self.at("op", "-"):
            t = self.take()
            self.enter()
            try:
                operand = self.unary()
            finally:
                self.depth -= 1
            return Neg(operand, **self.pos_of(t))
        if self.at("op", "+"):
            self.take()
            return self.unary()
        return self.atom()

    def atom(self) -> Expr:
        t = self.tok
        if t.kind == "num":
            self.take()
            return self.number(t)
        if t.kind == "kw" and t.text in ("true", "false"):
            self.take()
            return Const(t.text == "true", t.text, **self.pos_of(t))
        if t.kind == "name":
            self.take()
            if self.at("op", "("):
                self.take()
                args: list[Expr] = []
                if not self.at("op", ")"):
                    args.append(self.expr())
                    while self.at("op", ","):
                        self.take()
                        args.append(self.expr())
                self.expect("op", ")")
                return Call(t.text, tuple(args), **self.pos_of(t))
            return Name(t.text, **self.pos_of(t))
        if self.at("op", "("):
            self.take()
            e = self.expr()
            self.expect("op", ")")
            return e
        found = "end of expression" if t.kind == "end" else repr(t.text)
        raise self.error(t.pos, f"expected a number, name or '(', found {found}")

    def number(self, t: _Tok) -> Expr:
        problem = check_number_text(t.text)
        if problem:
            raise self.error(t.pos, problem, code="limit", hint=_number_hint(t.text))
        value: float | int = int(t.text) if t.text.isdigit() else float(t.text)
        if isinstance(value, int) and abs(value) > MAX_INT:
            raise self.error(t.pos, f"integer {_short(t.text)} beyond 2^53 (limit)", _number_hint(t.text), "limit")
        if t.unit:
            try:
                unit = parse_unit(t.unit)
            except UnitParseError as exc:
                raise self.error(t.pos, str(exc), code="limit" if isinstance(exc, UnitLimitError) else "unit") from None
            if unit.dims[3] != 0 and abs(value) > MAX_TICK_COUNT:
                raise self.error(t.pos, f"{t.text} {t.unit} is more than {MAX_TICK_COUNT} ticks (limit)", code="limit")
        return Const(value, t.text, t.unit, **self.pos_of(t))


def check_number_text(text: str) -> str:
    """'' when the decimal literal ``text`` is within the limits, else the problem.

    Bounded before any conversion: at most MAX_NUMBER_CHARS characters, a written exponent of
    at most MAX_DECIMAL_EXPONENT (so an exact ``Fraction(text)`` stays small), finite as a
    float64, and not a nonzero number that rounds to 0.0.
    """
    if len(text) > MAX_NUMBER_CHARS:
        return f"number {_short(text)} longer than {MAX_NUMBER_CHARS} characters (limit)"
    m = _NUMBER_RE.fullmatch(text.strip())
    if m is None:
        return ""  # not a decimal literal: the caller's own parsing reports it
    if m.group("exp") is not None and abs(int(m.group("exp"))) > MAX_DECIMAL_EXPONENT:
        return f"number {_short(text)} has an exponent beyond {MAX_DECIMAL_EXPONENT} (limit)"
    try:
        v = float(text)
    except ValueError:
        return ""
    if not math.isfinite(v):
        return f"number {_short(text)} is beyond the float64 range (limit)"
    if v == 0 and any(c in "123456789" for c in m.group("mant")):
        return f"number {_short(text)} is too small: it rounds to 0 (limit)"
    return ""


def _number_hint(text: str) -> str:
    return "write large reals in exponent form, e.g. 1e20" if text.isdigit() else ""


def _short(text: str) -> str:
    return text if len(text) <= 24 else text[:21] + "..."


def tree_depth(e: Expr) -> tuple[int, Expr]:
    """The depth of a tree (a leaf is 1) and its deepest node, computed without recursion."""
    best, deepest = 0, e
    stack: list[tuple[Expr, int]] = [(e, 1)]
    while stack:
        n, d = stack.pop()
        if d > best:
            best, deepest = d, n
        stack.extend((c, d + 1) for c in n.children())
    return best, deepest


def parse_expr(text: str, src: Source) -> Expr:
    """Parse one expression; raises :class:`SpecSyntaxError` / :class:`SpecLimitError`."""
    if len(text) > MAX_EXPR_CHARS:
        raise SpecLimitError(
            [Diagnostic(src.file, src.line, src.col, "limit", f"expression longer than {MAX_EXPR_CHARS} characters")]
        )
    p = _Parser(text, src)
    e = p.parse()
    # every node has a token of its own, so a short expression cannot be deep (fast path)
    depth, deepest = tree_depth(e) if len(p.toks) > MAX_EXPR_TREE_DEPTH else (0, e)
    if depth > MAX_EXPR_TREE_DEPTH:
        raise SpecLimitError(
            [
                Diagnostic(
                    src.file,
                    deepest.line,
                    deepest.col,
                    "limit",
                    f"expression nested deeper than {MAX_EXPR_TREE_DEPTH} levels (its tree is {depth} deep)",
                )
            ]
        )
    return e
