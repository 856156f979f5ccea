"""What an analysis is (:class:`Analysis`) and what it is given (:class:`Context`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pss_spec.model import Spec

from ..engine.abstract import Abstraction
from ..engine.explore import Graph
from ..findings import Finding
from ..props import Verdict
from ..sources import Sources

__all__ = ["Analysis", "Context"]


@dataclass
class Context:
    """One run of :func:`pss_check.check.run_check`: the abstraction, the budgeted search, the
    sources of evidence (:class:`pss_check.sources.Sources`; ask them with ``src.decide(query)``),
    the run's statistics, and where an analysis writes: ``findings``, ``verdicts`` (properties),
    ``side_timings`` (time inside the analysis reported under its own key, e.g. the response cones)."""

    spec: Spec
    ab: Abstraction
    g: Graph
    src: Sources
    stats: dict[str, Any]
    findings: list[Finding] = field(default_factory=list)
    verdicts: list[Verdict] = field(default_factory=list)
    side_timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Analysis:
    """An analysis: ``name`` is its ``--only`` choice and its key in the report's timings; ``run``
    appends its findings to the context and returns True if it left something unknown (exit code 3)."""

    name: str
    run: Callable[[Context], bool]
    description: str = ""
