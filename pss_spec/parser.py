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
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TypedDict

from .errors import Diagnostic, SpecLimitError, SpecSyntaxError
from .expr import BinOp, Call, Compare, Cond, Const, Expr, Logic, Name, Neg, Not
from .units import UNIT_ATOMS, UnitParseError, parse_unit

__all__ = ["MAX_EXPR_CHARS", "MAX_EXPR_DEPTH", "Source", "parse_expr"]

MAX_EXPR_CHARS = 4000
MAX_EXPR_DEPTH = 60

KEYWORDS = {"and", "or", "not", "implies", "if", "then", "else", "true", "false"}

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><=|>=|==|!=|[-+*/<>(),])
    """,
    re.VERBOSE,
)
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
        self.toks = self._tokenize()
        self.i = 0
        self.depth = 0

    # -- positions -------------------------------------------------------------------------
    def where(self, pos: int) -> tuple[int, int]:
        if self.src.positions:
            return self.src.positions[min(pos, len(self.src.positions) - 1)]
        before = self.text[:pos]
        nl = before.count("\n")
        if nl == 0:
            return self.src.line, self.src.col + pos
        return self.src.line + nl, pos - before.rfind("\n")

    def error(self, pos: int, msg: str, hint: str = "", code: str = "syntax") -> SpecSyntaxError:
        line, col = self.where(pos)
        return SpecSyntaxError([Diagnostic(self.src.file, line, col, code, msg, hint=hint)])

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
        value: float | int = int(t.text) if t.text.isdigit() else float(t.text)
        if t.unit:
            try:
                parse_unit(t.unit)
            except UnitParseError as exc:
                raise self.error(t.pos, str(exc), code="unit") from None
        return Const(value, t.text, t.unit, **self.pos_of(t))


def parse_expr(text: str, src: Source) -> Expr:
    """Parse one expression; raises :class:`SpecSyntaxError` / :class:`SpecLimitError`."""
    if len(text) > MAX_EXPR_CHARS:
        raise SpecLimitError(
            [Diagnostic(src.file, src.line, src.col, "limit", f"expression longer than {MAX_EXPR_CHARS} characters")]
        )
    return _Parser(text, src).parse()
