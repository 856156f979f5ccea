"""The sigma (valuation of the tick's state predicates) of packed states, by table look-up.

The state predicates of :class:`pss_check.engine.sigma.SigmaEngine` are split into components of
variables that occur together in a predicate. Each component is tabulated once over the product
of its fields' codes; its distinct predicate valuations get *local ids*. A state's sigma is then
the mixed-radix combination of its components' local ids, and a dense table maps it to the
sigma id (-1: not seen yet). Where a component's product or the combination is too large to
tabulate, every predicate is evaluated on the states instead (``SigmaEngine.sigma_bits``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import Layout
from .leaves import state_support
from .sigma import SigmaEngine
from .vec import VecEval

__all__ = ["SigmaIndex"]

#: largest product of field codes a component is tabulated over (entries)
GRID_LIMIT = 1 << 20
#: largest number of combined local ids kept in the dense sigma table (int32 entries, 4 bytes each)
DENSE_LIMIT = 1 << 24


@dataclass
class _Component:
    fields: list[int]        # field indices
    preds: list[int]         # predicate positions
    mult: np.ndarray         # field -> multiplier of the grid index
    local: np.ndarray        # grid index -> local id
    bits: np.ndarray         # local id -> predicate valuation (n_local x len(preds))


class SigmaIndex:
    """Sigma ids of packed states (see the module doc); sigmas are numbered in discovery order."""

    def __init__(self, eng: SigmaEngine, lay: Layout, dense_limit: int | None = None) -> None:
        dense_limit = DENSE_LIMIT if dense_limit is None else dense_limit
        self.eng = eng
        self.lay = lay
        self.n_preds = len(eng.pred_keys)
        self.n_sigmas = 0
        self.comps = _components(eng, lay)
        sizes = [len(c.bits) for c in self.comps] if self.comps is not None else []
        total = float(np.prod(np.array(sizes, dtype=float))) if sizes else 1.0
        self.dense = self.comps is not None and total <= dense_limit
        self.lut = np.full(int(total) if self.dense else 0, -1, dtype=np.int32)
        self.gmult = np.ones(len(sizes), dtype=np.int64)
        for c in range(len(sizes) - 2, -1, -1):
            self.gmult[c] = self.gmult[c + 1] * sizes[c + 1]
        self.slow: dict[bytes, int] = {}
        #: component -> grid index -> its term of the combined index
        self.contrib = [c.local.astype(np.int64) * int(m) for c, m in zip(self.comps or [], self.gmult, strict=True)]
        self.chunks = lay.chunks()
        #: chunk -> chunk bits -> the terms of the components inside it; the components that
        #: span chunks are combined field by field
        self.chunk_terms: list[np.ndarray | None] = [None] * len(self.chunks)
        self.spanning: list[int] = []
        self.offset = 0
        for c, comp in enumerate(self.comps or []):
            self._place(c, comp)

    def _place(self, c: int, comp: _Component) -> None:
        if not comp.fields:
            self.offset += int(self.contrib[c][0])
            return
        for k, ch in enumerate(self.chunks):
            if set(comp.fields) <= set(ch[2]):
                codes = self.lay.chunk_codes(ch)
                grid = sum(codes[f] * int(m) for f, m in zip(comp.fields, comp.mult.tolist(), strict=True))
                term = self.contrib[c][grid]
                prev = self.chunk_terms[k]
                self.chunk_terms[k] = term if prev is None else prev + term
                return
        self.spanning.append(c)

    def ids(self, keys: np.ndarray, cvals: list[np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(sigma id per state, predicate bits of the sigmas first seen here: n_new x n_preds);
        the new sigmas get the ids n_sigmas_before .. in the order of the returned bits.
        ``cvals``: the chunks' bits of ``keys`` (uint64, one array per chunk), if extracted."""
        if not self.dense:
            return self._slow_ids(keys)
        assert self.comps is not None
        gidx = np.full(len(keys), self.offset, dtype=np.int64)
        for k, (sh, w, _fs) in enumerate(self.chunks):
            term = self.chunk_terms[k]
            if term is not None:
                cv = cvals[k] if cvals is not None else (keys >> np.uint64(sh)) & np.uint64((1 << w) - 1)
                gidx += term[cv]
        for c in self.spanning:
            comp = self.comps[c]
            grid = np.zeros(len(keys), dtype=np.int64)
            for f, m in zip(comp.fields, comp.mult.tolist(), strict=True):
                grid += self.lay.field(keys, f) * int(m)
            gidx += self.contrib[c][grid]
        sid = self.lut[gidx]
        miss = sid < 0
        if not miss.any():
            return sid, np.zeros((0, self.n_preds), dtype=bool)
        new = np.unique(gidx[miss])
        self.lut[new] = np.arange(self.n_sigmas, self.n_sigmas + len(new), dtype=np.int32)
        self.n_sigmas += len(new)
        bits = np.zeros((len(new), self.n_preds), dtype=bool)
        for c, comp in enumerate(self.comps):
            lid = (new // self.gmult[c]) % len(comp.bits)
            bits[:, comp.preds] = comp.bits[lid]
        return self.lut[gidx], bits

    def _slow_ids(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bits = self.eng.sigma_bits(self.lay.values(keys), len(keys))
        packed = np.packbits(bits, axis=1) if self.n_preds else np.zeros((len(keys), 1), dtype=np.uint8)
        pv = np.ascontiguousarray(packed).view(np.dtype((np.void, packed.shape[1]))).ravel()
        _u, first, inv = np.unique(pv, return_index=True, return_inverse=True)
        uid = np.empty(len(first), dtype=np.int32)
        new_rows: list[int] = []
        for k, row in enumerate(first.tolist()):
            key = bytes(pv[row])
            got = self.slow.get(key)
            if got is None:
                got = self.slow[key] = self.n_sigmas
                self.n_sigmas += 1
                new_rows.append(row)
            uid[k] = got
        return uid[inv.reshape(-1)], bits[np.asarray(new_rows, dtype=np.int64)]


def _components(eng: SigmaEngine, lay: Layout) -> list[_Component] | None:
    """Tabulated predicate components, or None where one is too large to tabulate."""
    col = {v: j for j, v in enumerate(lay.names)}
    parent = list(range(len(lay.names)))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    supports = [sorted(col[v] for v in state_support(k)) for k in eng.pred_keys]
    for s in supports:
        for f in s[1:]:
            parent[find(f)] = find(s[0])
    groups: dict[int, list[int]] = {}
    for p, s in enumerate(supports):
        groups.setdefault(find(s[0]) if s else -1, []).append(p)
    comps = []
    for root, preds in sorted(groups.items()):
        fields = [f for f in range(len(lay.names)) if root >= 0 and find(f) == root]
        size = int(np.prod([lay.radix[f] for f in fields])) if fields else 1
        if size > GRID_LIMIT:
            return None
        comps.append(_tabulate(eng, lay, fields, preds, size))
    return comps


def _tabulate(eng: SigmaEngine, lay: Layout, fields: list[int], preds: list[int], size: int) -> _Component:
    radix = [lay.radix[f] for f in fields]
    mult = np.ones(len(fields), dtype=np.int64)
    for i in range(len(fields) - 2, -1, -1):
        mult[i] = mult[i + 1] * radix[i + 1]
    grid = np.arange(size, dtype=np.int64)
    env = {}
    for i, f in enumerate(fields):
        code = (grid // mult[i]) % radix[i]
        kind = lay.kinds[f]
        env[lay.names[f]] = (code.astype(bool) if kind == "flag" else code if kind == "counter"
                             else np.asarray(lay.domains[f], dtype=float)[code])
    ev = VecEval(eng.spec, state=env)
    vals = np.stack([np.broadcast_to(np.asarray(ev.visit(eng.pred_keys[p]), dtype=bool), (size,))
                     for p in preds], axis=1)
    bits, local = np.unique(vals, axis=0, return_inverse=True)
    return _Component(fields, preds, mult, local.reshape(-1).astype(np.int32), bits)
