"""The one exception hierarchy for user mistakes in a spec, and diagnostics as data.

Every invalid spec raises :class:`SpecError` (or a subclass) and nothing else. A
:class:`SpecError` carries one or more :class:`Diagnostic` records; ``str(error)`` renders
them compiler-style (``pss.yaml:12:9: error[unknown-name]: ...``) with the offending spec
line and a caret under the column.
"""

from __future__ import annotations

import bisect
import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from .limits import MAX_SUGGEST_CANDIDATES

__all__ = [
    "Diagnostic",
    "SpecError",
    "SpecLimitError",
    "SpecSyntaxError",
    "SpecTypeError",
    "suggest",
]


@dataclass(frozen=True, order=True)
class Diagnostic:
    """One finding about a spec: where it is (1-based line and column) and what is wrong."""

    file: str
    line: int
    col: int
    code: str
    message: str
    severity: str = "error"
    hint: str = ""

    def render(self, source: str | None = None) -> str:
        head = f"{self.file}:{self.line}:{self.col}: {self.severity}[{self.code}]: {self.message}"
        parts = [head]
        if source is not None:
            lines = source.splitlines()
            if 1 <= self.line <= len(lines):
                text = lines[self.line - 1]
                parts.append(f"    {text}")
                parts.append("    " + " " * max(self.col - 1, 0) + "^")
        if self.hint:
            parts.append(f"    hint: {self.hint}")
        return "\n".join(parts)


class SpecError(Exception):
    """An invalid spec. ``diagnostics`` lists every problem found, sorted by position."""

    def __init__(self, diagnostics: Sequence[Diagnostic], source: str | None = None) -> None:
        self.diagnostics: tuple[Diagnostic, ...] = tuple(sorted(diagnostics))
        self.source = source
        super().__init__(self._render())

    def _render(self) -> str:
        return "\n".join(d.render(self.source) for d in self.diagnostics)

    @property
    def first(self) -> Diagnostic:
        """The first diagnostic by position (every SpecError has at least one)."""
        return self.diagnostics[0]

    @property
    def line(self) -> int:
        return self.first.line

    @property
    def col(self) -> int:
        return self.first.col


class SpecSyntaxError(SpecError):
    """The text is not well-formed: YAML syntax, an expression that does not parse."""


class SpecTypeError(SpecError):
    """Names, types or units do not check: unknown name, bool used as number, m vs km/h."""


class SpecLimitError(SpecError):
    """A safety limit of the loader was hit: file size, nesting depth, alias expansion."""


def suggest(name: str, candidates: Iterable[str]) -> str:
    """A 'did you mean ...?' hint for a misspelled name, or '' when nothing is close.

    Bounded: of many candidates, only names of similar length sharing the first character,
    at most MAX_SUGGEST_CANDIDATES of them next to ``name`` in sorted order, are compared (a
    hint stays cheap in a spec with 20 000 names).
    """
    pool = set(candidates)
    if len(pool) > MAX_SUGGEST_CANDIDATES:
        pool = {c for c in pool if c[:1] == name[:1] and abs(len(c) - len(name)) <= 2}
    ordered = sorted(pool)
    if len(ordered) > MAX_SUGGEST_CANDIDATES:  # the names next to it in sorted order
        i = max(0, bisect.bisect_left(ordered, name) - MAX_SUGGEST_CANDIDATES // 2)
        ordered = ordered[i : i + MAX_SUGGEST_CANDIDATES]
    close = difflib.get_close_matches(name, ordered, n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else ""
