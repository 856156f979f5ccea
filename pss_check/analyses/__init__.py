"""The analyses of ``pss-check``, one module each, and their registry (:data:`REGISTRY`).

Each module (``modes``, ``dead``, ``overlap``, ``counters``, ``liveness``, ``properties``) holds
one analysis: its queries to the sources of evidence (:mod:`pss_check.evidence`), its finding
texts, and an ``ANALYSIS`` (:class:`pss_check.analyses.base.Analysis`) naming it. The driver
(:func:`pss_check.check.run_check`) runs :data:`REGISTRY` in order, timing each; a new analysis is
a new module here and its entry in :data:`REGISTRY` (see docs/extending.md).
"""

from __future__ import annotations

from . import counters, dead, liveness, modes, overlap, properties
from .base import Analysis, Context

__all__ = ["ANALYSES", "REGISTRY", "Analysis", "Context"]

#: the analyses in the order run_check runs them (findings are sorted by location afterwards;
#: findings at one location with one code keep this order)
REGISTRY: tuple[Analysis, ...] = (modes.ANALYSIS, dead.ANALYSIS, overlap.ANALYSIS, counters.ANALYSIS,
                                  liveness.ANALYSIS, properties.ANALYSIS)

#: ``pss-check --only``'s choices, in the order its help lists them
ANALYSES: tuple[str, ...] = ("reach", "overlap", "dead", "counters", "liveness", "properties")
