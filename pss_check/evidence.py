"""Evidence: one protocol for a source of verdicts, typed queries, and one fusion rule (:func:`decide`).

Every analysis of :mod:`pss_check.analyses` asks its questions as **queries** — is a mode ever
reported (:class:`ModeQuery`), does a statement ever run (:class:`StmtQuery`), can a counter
grow without bound (:class:`CounterQuery`), is a property violated / satisfied
(:class:`PropertyQuery`), is there a reachable state from which the default mode never returns
(:class:`ReturnQuery`) — and hands them to :func:`decide` with its **sources** of evidence in
order (cheapest, or most precise, first). A source (:class:`EvidenceSource`) answers a query in
one of three ways:

* ``witness(query)``: a :class:`Witness` — the event happens, shown by input classes from reset
  that the source has replayed through the reference semantics (or a replayed trace in its
  ``data``); it is real whatever else the source over-approximates;
* ``excludes(query)``: a :class:`Proof` — the event never happens; only a source that is
  exhaustive or soundly over-approximating may answer so;
* neither (``None`` from both), with ``why_not(query)``: a :class:`Note` saying why (budget,
  unsound saturation, a spurious counterexample), which the analysis may print.

:func:`decide` asks the sources in order, each first for a witness and then for an exclusion,
and the first answer decides; the :class:`Decision` names the source (``decided_by``). Sources
are asked lazily: a source after the deciding one is never asked (so an expensive one, such as
the whole exact graph, runs only for what the cheaper ones left open). Since a witness is real
and a proof is sound, two sources can never disagree; the order chooses only which one speaks
(and so the report's wording and the shortest trace shown).

The sources themselves (the budgeted exact search, the compositional product, the cones and
component graphs, the whole exact graph) are in :mod:`pss_check.sources`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from pss_spec.model import Property

__all__ = ["CounterQuery", "Decision", "EvidenceSource", "ModeQuery", "Note", "Proof", "PropertyQuery", "Query",
           "ReturnQuery", "StmtQuery", "Witness", "decide"]


# ---- queries: "does this ever happen?" --------------------------------------------------------------
@dataclass(frozen=True)
class ModeQuery:
    """Is operational state ``mode`` (its index in ``spec.modes``) ever reported?"""

    mode: int
    name: str

    @property
    def label(self) -> str:
        return f"mode {self.name}"


@dataclass(frozen=True)
class StmtQuery:
    """Does statement ``sid`` (its number in :func:`pss_check.engine.vec.number_statements`) ever run?"""

    sid: int
    rule: str  # its label (``R14/branch0``)

    @property
    def label(self) -> str:
        return self.rule


@dataclass(frozen=True)
class CounterQuery:
    """Can counter ``counter`` grow without bound? A witness is an input pattern (prefix, cycle)
    whose replay grows it; an exclusion is an upper bound."""

    counter: str

    @property
    def label(self) -> str:
        return f"counter {self.counter}"


@dataclass(frozen=True)
class PropertyQuery:
    """Does a run violate property ``prop`` (an invariant or a response), or satisfy it (a
    reachable property)? A witness is a counterexample (a witness for ``reachable``), an
    exclusion a proof (unreachability); both carry the :class:`pss_check.props.Verdict`."""

    prop: Property = field(compare=False, hash=False)
    pid: str = ""

    def __post_init__(self) -> None:
        if not self.pid:
            object.__setattr__(self, "pid", self.prop.id)

    @property
    def label(self) -> str:
        return f"property {self.pid}"


@dataclass(frozen=True)
class ReturnQuery:
    """Is some reachable state a trap: the default operational state is never reported again from it?"""

    @property
    def label(self) -> str:
        return "return to the default state"


Query = ModeQuery | StmtQuery | CounterQuery | PropertyQuery | ReturnQuery


# ---- answers ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Witness:
    """The event happens. ``classes``: input classes from reset whose last tick shows it
    (replayed by the source before it answers; empty where ``data`` holds the replayed trace, or
    where the explored graph shows it without a trace being needed). ``data``: the source's
    details (a :class:`pss_check.props.Verdict`, a counter's input pattern, trap states...)."""

    classes: tuple[int, ...] = ()
    data: Any = None


@dataclass(frozen=True)
class Proof:
    """The event never happens (soundly). ``data``: the source's details (a Verdict, a bound...)."""

    data: Any = None


@dataclass(frozen=True)
class Note:
    """Why a source decided nothing (``text``), and what it found meanwhile (``data``)."""

    text: str
    data: Any = None


@runtime_checkable
class EvidenceSource(Protocol):
    """A source of evidence (see the module doc). Every method returns ``None`` for a query the
    source cannot answer; no method raises for an unsupported query type."""

    name: str

    def witness(self, query: Query) -> Witness | None:
        """A real occurrence (replayed), or None."""
        ...

    def excludes(self, query: Query) -> Proof | None:
        """A sound proof that it never occurs, or None."""
        ...

    def why_not(self, query: Query) -> Note | None:
        """Why neither (after both were asked), or None."""
        ...


@dataclass(frozen=True)
class Decision:
    """The fused answer to a query: ``outcome`` is ``witnessed``, ``excluded`` or ``unknown``;
    ``decided_by`` the name of the source that answered (None when unknown); ``notes`` the
    abstaining sources' notes, in the order they were asked."""

    query: Query
    outcome: str
    decided_by: str | None = None
    witness: Witness | None = None
    proof: Proof | None = None
    notes: tuple[tuple[str, Note], ...] = ()

    @property
    def known(self) -> bool:
        return self.outcome != "unknown"

    def why(self, default: str) -> str:
        """The first abstaining source's note, or ``default`` when none left one."""
        return self.notes[0][1].text if self.notes else default

    def note_of(self, source: str) -> Note | None:
        """The note of the abstaining source named ``source``, if it left one."""
        return next((n for s, n in self.notes if s == source), None)


def decide(query: Query, sources: Sequence[EvidenceSource | None]) -> Decision:
    """The fusion rule: the first source (in order; ``None`` entries are skipped) with a witness
    or a proof decides — a witness first, then a proof, per source; else unknown, with every
    asked source's note."""
    notes: list[tuple[str, Note]] = []
    for src in sources:
        if src is None:
            continue
        w = src.witness(query)
        if w is not None:
            return Decision(query, "witnessed", src.name, witness=w, notes=tuple(notes))
        p = src.excludes(query)
        if p is not None:
            return Decision(query, "excluded", src.name, proof=p, notes=tuple(notes))
        n = src.why_not(query)
        if n is not None:
            notes.append((src.name, n))
    return Decision(query, "unknown", notes=tuple(notes))
