"""The engine: input abstraction, one-tick symbolic and vectorised evaluation, the z3 door, and the state-space search.

Nothing here decides a verdict on its own terms; the sources of evidence (:mod:`pss_check.sources`)
and the analyses (:mod:`pss_check.analyses`) build on it:

* :mod:`~pss_check.engine.solver` — the only z3 importer; :mod:`~pss_check.engine.abstract` — the
  input classes and the symbolic tick; :mod:`~pss_check.engine.vec` — the vectorised tick;
  :mod:`~pss_check.engine.sigma` — per-state class reduction (state-predicate valuations);
* :mod:`~pss_check.engine.explore` — the budgeted breadth-first search (a graph with its edges);
* the packed engine (issue 11 §2): ``explore_packed(spec_or_abstraction)`` explores the same
  graph as :func:`pss_check.engine.explore.explore` (same states, same transition count) without
  storing the transitions (:mod:`~pss_check.engine.packed` and the modules it uses), and
  :mod:`~pss_check.engine.exact` decides on that whole graph (the exact fallback).
"""

from __future__ import annotations

from .packed import PackedResult, explore_packed

__all__ = ["PackedResult", "explore_packed"]
