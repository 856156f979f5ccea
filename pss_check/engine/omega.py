"""Whether the counters' saturation is sound on a packed graph: explore's ``omega_unsound`` check, on the states at ω.

A counter at its cap (ω) stands for "cap or more". That is sound where the tick cannot tell
the values apart: every state predicate has the same value at cap + 1, + 2, + 3 as at the cap,
and every selectable state-expression update of the counter gives, at cap + 1, its value at
the cap or one more (a count-down from ω: :mod:`pss_check.engine.leaves`). The counters for
which a state at ω breaks either are returned; their verdicts rest on nothing.
"""

from __future__ import annotations

import numpy as np

from .packed import PackedResult
from .sigma import SigmaEngine
from .vec import VecEval

__all__ = ["omega_unsound"]

#: states at ω checked at once
STATES_PER_CHUNK = 1 << 18
#: the values above the cap the state predicates are compared at
OFFSETS = (1, 2, 3)
#: (sigma x class) cells of one term-DAG evaluation
CELLS_PER_BATCH = 150_000


def omega_unsound(res: PackedResult, eng: SigmaEngine) -> list[str]:
    """The capped counters whose saturation changes a branch decision or an update (see the module doc)."""
    lay = res.layout
    out = []
    for v, cap in sorted(lay.caps.items()):
        at = np.flatnonzero(lay.raw_field(res.keys, lay.names.index(v)) == np.uint64(cap))
        for a in range(0, len(at), STATES_PER_CHUNK):
            env = lay.values(res.keys[at[a:a + STATES_PER_CHUNK]])
            if _branches_change(eng, env, v) or _update_jumps(eng, env, v):
                out.append(v)
                break
    return out


def _shifted(env: dict[str, np.ndarray], v: str, off: int) -> dict[str, np.ndarray]:
    e2 = dict(env)
    e2[v] = env[v] + off
    return e2


def _branches_change(eng: SigmaEngine, env: dict[str, np.ndarray], v: str) -> bool:
    n = len(env[v])
    bits = eng.sigma_bits(env, n)
    return any(not np.array_equal(eng.sigma_bits(_shifted(env, v, off), n), bits) for off in OFFSETS)


def _update_jumps(eng: SigmaEngine, env: dict[str, np.ndarray], v: str) -> bool:
    """A state-expression update of v, selectable in one of the states, whose value at cap + 1
    is neither its value at the cap nor one more."""
    n = len(env[v])
    up = _shifted(env, v, 1)
    for g, leaf in eng.leaves[v]:
        if leaf[0] != "s":
            continue
        p1 = np.broadcast_to(np.asarray(VecEval(eng.spec, state=dict(env)).visit(leaf[1])), (n,))
        p2 = np.broadcast_to(np.asarray(VecEval(eng.spec, state=up).visit(leaf[1])), (n,))
        rows = np.flatnonzero((p2 != p1) & (p2 != p1 + 1))
        if not len(rows):
            continue
        bits = _distinct_rows(eng.sigma_bits({k: a[rows] for k, a in env.items()}, len(rows)))
        step = max(1, CELLS_PER_BATCH // max(eng.K, 1))
        if any(np.asarray(eng.evaluate(bits[c:c + step])[g]).any() for c in range(0, len(bits), step)):
            return True  # some class selects the update in one of those states
    return False


def _distinct_rows(bits: np.ndarray) -> np.ndarray:
    """The distinct rows of a boolean matrix (packed to bytes, compared as one opaque value per row)."""
    if not bits.shape[1]:
        return bits[:1]
    packed = np.ascontiguousarray(np.packbits(bits, axis=1))
    _u, first = np.unique(packed.view(np.dtype((np.void, packed.shape[1]))).ravel(), return_index=True)
    return bits[first]
