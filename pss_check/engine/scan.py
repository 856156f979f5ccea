"""First hits on a packed graph: per query, the shallowest states where some input class makes a tick term true.

A query is a tick term of :class:`pss_check.engine.sigma.SigmaEngine` given as a function of the
evaluated term DAG (``memo``: term -> sigma x class booleans): an invariant's negation, a
reachable property's expression, "the tick reports mode m", a statement's path condition. The
states of a :class:`pss_check.engine.packed.PackedResult` are scanned once, in BFS order, chunk
by chunk; each state's sigma comes from :class:`pss_check.engine.sigma_index.SigmaIndex`, each
new sigma's term DAG is evaluated once on all classes. A hit is (state, class): the tick from
that state under that class makes the term true, so ``path(state) + [class]`` is a shortest
trace to it on the explored graph (states are stored level by level).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .packed import PackedResult
from .sigma import SigmaEngine
from .sigma_index import SigmaIndex

__all__ = ["FailsafeQuery", "Query", "ScanResult", "scan"]

#: states looked up at once (their sigma ids and hits: a few int64 arrays of this length)
STATES_PER_CHUNK = 1 << 20
#: sigmas whose term DAG is evaluated at once (x the number of classes: booleans per term)
CELLS_PER_BATCH = 150_000

#: a query: evaluated term DAG (term -> n_sigmas x K booleans) -> n_sigmas x K "the term holds"
Query = Callable[[dict[int, np.ndarray]], np.ndarray]
#: a query's fail-safe part: the fail-safe property values (id -> n_sigmas x valuations, see
#: SigmaEngine.evaluate_failsafe) -> n_sigmas "the fail-safe tick makes the term true"; its hit
#: is the class K = eng.K (the fail-safe class), taken only where no valid class hits
FailsafeQuery = Callable[[dict[str, np.ndarray]], np.ndarray]


@dataclass
class ScanResult:
    #: query name -> up to ``candidates`` hits (state, class), in BFS order of the states
    hits: dict[str, list[tuple[int, int]]]
    n_sigmas: int


def scan(res: PackedResult, eng: SigmaEngine, queries: dict[str, Query], candidates: int = 1,
         failsafe: dict[str, FailsafeQuery] | None = None) -> ScanResult:
    """Every query's first ``candidates`` hits over all states of ``res`` (see the module doc).
    ``eng`` must be built on ``res.ab``; its predicates decide the queries' terms. ``failsafe``:
    the queries that a fail-safe tick (class ``eng.K``) can also hit."""
    failsafe = failsafe or {}
    index = SigmaIndex(eng, res.layout)
    first: dict[str, list[np.ndarray]] = {q: [] for q in queries}   # per sigma batch: sigma -> class (-1)
    table: dict[str, np.ndarray] = {q: np.zeros(0, dtype=np.int64) for q in queries}
    hits: dict[str, list[tuple[int, int]]] = {q: [] for q in queries}
    step = max(1, CELLS_PER_BATCH // max(eng.K, 1))
    for a in range(0, res.n_states, STATES_PER_CHUNK):
        sid, new_bits = index.ids(res.keys[a:a + STATES_PER_CHUNK])
        if len(new_bits):
            for c0 in range(0, len(new_bits), step):
                memo = eng.evaluate(new_bits[c0:c0 + step])
                fsv = eng.evaluate_failsafe(new_bits[c0:c0 + step]) if failsafe else {}
                for q, fn in queries.items():
                    hit = np.asarray(fn(memo), dtype=bool)
                    if q in failsafe:
                        hit = np.concatenate([hit, np.asarray(failsafe[q](fsv), dtype=bool)[:, None]], axis=1)
                    first[q].append(np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1))
            for q in queries:
                table[q] = np.concatenate([table[q], *first[q]])
                first[q] = []
        for q in queries:
            need = candidates - len(hits[q])
            if need <= 0:
                continue
            cls = table[q][sid]
            at = np.flatnonzero(cls >= 0)[:need]
            hits[q] += [(a + int(i), int(cls[i])) for i in at]
    return ScanResult(hits, index.n_sigmas)
