"""How each guarded value (leaf) of the symbolic tick acts on a packed field: constant, hold, +1, -1, table or general.

:class:`pss_check.engine.sigma.SigmaEngine` gives, per variable, the leaves the tick may select
(``("k", const)``, ``("b", term)``: a boolean decided by the class, ``("s", expr)``: a state
expression). A state expression that reads only its own variable is tabulated over the
field's codes (and, for a capped counter, one code past ω) and classified: *hold* (the
identity), *inc* (+1 saturating at the cap), *dec* (-1; 0 has no successor code) or *table*
(any other map);
one that reads other variables is *multi*, evaluated per state by :class:`pss_check.engine.vec.VecEval`.

At ω (a capped counter at its cap), :mod:`pss_check.engine.explore` adds, for a leaf that counts down
(raw value ``p1 < cap`` and ``p2 = p1 + 1`` one above ω), the successors with the counter at
``p1 + 1 .. cap`` ("a count-down from ω yields every value up to cap"), and records the edges
whose raw value exceeds the cap (``inc_at_omega``, for the adaptive caps); the plan carries both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pss_spec.expr import Expr, Name, walk
from pss_spec.model import Spec

from .layout import Layout
from .vec import VecEval

__all__ = ["LeafPlan", "PlanLeaf", "plan_leaves", "state_support"]


@dataclass
class PlanLeaf:
    kind: str                      # "const" | "bit" | "hold" | "inc" | "dec" | "table" | "multi"
    code: int = 0                  # const: the code (-1: outside the field's codes)
    raw_above_cap: bool = False    # const: the raw value exceeds the cap (an increment at ω)
    slot: int = 0                  # table/multi: 1-based column of the per-state value table
    table: np.ndarray | None = None  # table: field code -> successor code (-1 invalid)
    extra: int = 0                 # table: successors added at ω (count-down from ω)
    inc_omega: bool = False        # table: raw value at ω exceeds the cap
    expr: Expr | None = None       # multi: the state expression


@dataclass
class LeafPlan:
    leaves: list[list[PlanLeaf]]   # field -> leaf index -> plan
    n_slots: list[int] = field(default_factory=list)  # field -> number of table/multi leaves

    def has(self, j: int, *kinds: str) -> bool:
        return any(lf.kind in kinds for lf in self.leaves[j])


def state_support(e: Expr) -> set[str]:
    """State variables a state expression reads."""
    return {n.name for n in walk(e) if isinstance(n, Name) and n.kind == "var"}


def plan_leaves(spec: Spec, lay: Layout, leaves: dict[str, list[tuple[int, Any]]]) -> LeafPlan:
    """Classify every leaf of every variable (see the module doc)."""
    out: list[list[PlanLeaf]] = []
    n_slots: list[int] = []
    for j, v in enumerate(lay.names):
        row: list[PlanLeaf] = []
        slot = 0
        for _g, leaf in leaves[v]:
            p = _plan_one(spec, lay, j, leaf)
            if p.kind in ("table", "multi"):
                slot += 1
                p.slot = slot
            row.append(p)
        out.append(row)
        n_slots.append(slot)
    return LeafPlan(out, n_slots)


def _plan_one(spec: Spec, lay: Layout, j: int, leaf: tuple[str, Any]) -> PlanLeaf:
    v = lay.names[j]
    cap = lay.caps.get(v)
    if leaf[0] == "k":
        raw = np.array([leaf[1]])
        code = int(lay.codes_of(j, raw)[0])
        above = cap is not None and float(leaf[1]) > cap
        return PlanLeaf("const", code=code, raw_above_cap=above)
    if leaf[0] == "b":
        if lay.kinds[j] != "flag":  # pragma: no cover - the symbolic tick gives booleans to flags only
            raise RuntimeError(f"boolean leaf for the non-boolean variable {v}")
        return PlanLeaf("bit")
    expr = leaf[1]
    if not state_support(expr) <= {v}:
        return PlanLeaf("multi", expr=expr)
    n = lay.radix[j]
    if lay.kinds[j] == "flag":
        arg: np.ndarray = np.array([False, True])
    elif lay.kinds[j] == "counter":
        arg = np.arange(n + (1 if cap is not None else 0), dtype=np.int64)
    else:
        arg = np.asarray(lay.domains[j], dtype=float)
    raw = np.broadcast_to(np.asarray(VecEval(spec, state={v: arg}).visit(expr)), arg.shape)
    codes = lay.codes_of(j, raw[:n])
    ident = np.arange(n)
    integral = lay.kinds[j] == "counter" and raw.dtype.kind in "iu"
    if integral and np.array_equal(raw, np.arange(len(arg)) - 1):
        return PlanLeaf("dec")
    if cap is None:
        return PlanLeaf("hold") if np.array_equal(codes, ident) else PlanLeaf("table", table=codes)
    p1, p2 = int(raw[cap]), int(raw[cap + 1])
    if integral and np.array_equal(raw, np.arange(n + 1) + 1):
        return PlanLeaf("inc")
    if np.array_equal(codes, ident) and p1 == cap:
        return PlanLeaf("hold")
    extra = cap - p1 if (p2 == p1 + 1 and p1 < cap) else 0
    return PlanLeaf("table", table=codes, extra=extra, inc_omega=p1 > cap)
