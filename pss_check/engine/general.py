"""Per-state successor codes of the *table* and *multi* leaves (:mod:`pss_check.engine.leaves`), for a batch of states.

For a field with such leaves, an n x (slots + 1) table gives, per state and slot, the field's
successor bits (column 0: none, adds nothing), the number of ω count-down successors and
whether the raw value exceeds the cap at ω (explore's increment-at-ω edges).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pss_spec.expr import Expr
from pss_spec.model import Spec

from .layout import Layout
from .leaves import LeafPlan
from .vec import VecEval

__all__ = ["INVALID", "GeneralTables", "general_tables"]

#: marks a successor code outside its field's codes (packed states use at most 63 bits)
INVALID = np.uint64(1 << 63)


@dataclass
class GeneralTables:
    bits: np.ndarray      # n x (slots + 1) uint64: successor field bits (INVALID: no code)
    extras: np.ndarray | None   # n x (slots + 1) ω count-down successors (None: none)
    above: np.ndarray | None    # n x (slots + 1) raw value above the cap at ω (None: none)
    invalid: bool


def general_tables(spec: Spec, lay: Layout, plan: LeafPlan, f: int, ks: np.ndarray,
                   env: dict[str, np.ndarray] | None) -> GeneralTables:
    """The tables of field ``f`` for states ``ks`` (``env``: their decoded values, for multi leaves)."""
    n = len(ks)
    code = lay.field(ks, f)
    cap = lay.caps.get(lay.names[f])
    at = code == cap if cap is not None else np.zeros(n, dtype=bool)
    cols = plan.n_slots[f] + 1
    tbl = np.zeros((n, cols), dtype=np.uint64)
    ext = np.zeros((n, cols), dtype=np.int64)
    above = np.zeros((n, cols), dtype=bool)
    invalid = False
    for p in plan.leaves[f]:
        if p.kind == "table":
            assert p.table is not None
            c = p.table[code]
            if p.extra:
                ext[at, p.slot] = p.extra
            above[at, p.slot] = p.inc_omega
        elif p.kind == "multi":
            assert env is not None and p.expr is not None
            c, e, a = _multi(spec, lay, f, p.expr, env, at)
            ext[:, p.slot] = e
            above[:, p.slot] = a
        else:
            continue
        tbl[:, p.slot] = np.where(c >= 0, c.astype(np.uint64) << np.uint64(lay.shift[f]), INVALID)
        invalid |= bool((c < 0).any())
    return GeneralTables(tbl, ext if ext.any() else None, above if above.any() else None, invalid)


def _multi(spec: Spec, lay: Layout, f: int, expr: Expr, env: dict[str, np.ndarray],
           at: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(codes, ω extras, raw above the cap at ω) of a leaf reading several variables."""
    v = lay.names[f]
    n = len(at)
    raw = np.broadcast_to(np.asarray(VecEval(spec, state=dict(env)).visit(expr)), (n,))
    codes = lay.codes_of(f, raw)
    ext = np.zeros(n, dtype=np.int64)
    above = np.zeros(n, dtype=bool)
    if at.any():
        cap = lay.caps[v]
        sub = {k: a[at] for k, a in env.items()}
        sub[v] = sub[v] + 1
        p1 = raw[at].astype(np.int64)
        p2 = np.broadcast_to(np.asarray(VecEval(spec, state=sub).visit(expr)), (int(at.sum()),)).astype(np.int64)
        ext[at] = np.where((p2 == p1 + 1) & (p1 < cap), cap - p1, 0)
        above[at] = p1 > cap
    return codes, ext, above
