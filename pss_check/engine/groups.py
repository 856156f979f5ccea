"""Per sigma, the input classes grouped by their effect on the state, each group as bit masks on the packed state.

The grouping is :mod:`pss_check.engine.explore`'s: the term DAG evaluated on all classes at once, the
classes keyed by (selected leaf of every variable, mode), one group per distinct key in key
order, represented by its first class. A group acts on a packed state ``x`` as
``((x & and_mask) | or_mask) + (inc & not_at_cap(x)) - dec + Σ general(x)``: constant and
boolean leaves are written by the masks, *hold* leaves kept, *inc* leaves add one below the cap,
*dec* leaves subtract one, and
*table*/*multi* leaves (see :mod:`pss_check.engine.leaves`) select a column (``slot``) of a
per-state table of successor codes.
"""

from __future__ import annotations

import numpy as np

from .layout import Layout
from .leaves import LeafPlan
from .sigma import SigmaEngine

__all__ = ["GroupTable"]

#: (sigma x class) cells evaluated per batch of new sigmas (as explore's sig_chunk)
CELLS_PER_BATCH = 150_000


class GroupTable:
    """Groups of every sigma seen so far (sigma ids in discovery order)."""

    def __init__(self, eng: SigmaEngine, lay: Layout, plan: LeafPlan) -> None:
        self.eng = eng
        self.lay = lay
        self.plan = plan
        nf = len(lay.names)
        self.start = np.zeros(0, dtype=np.int64)     # sigma -> first group
        self.count = np.zeros(0, dtype=np.int64)     # sigma -> number of groups
        self.and_mask = np.zeros(0, dtype=np.uint64)
        self.or_mask = np.zeros(0, dtype=np.uint64)
        self.inc = np.zeros(0, dtype=np.uint64)
        self.dec = np.zeros(0, dtype=np.uint64)
        self.slot = np.zeros((0, nf), dtype=np.int16)  # group x field -> table/multi slot (0: none)
        self.cls = np.zeros(0, dtype=np.int32)       # group -> representative class
        self.mode = np.zeros(0, dtype=np.int8)
        self.raw_above = np.zeros((0, nf), dtype=bool)  # group x field -> constant above the cap
        self.or_dec = np.zeros(0, dtype=np.uint64)   # or_mask - dec (wrapping): one gather for both
        self.sig_inc = np.zeros(0, dtype=np.uint64)  # sigma -> inc bits of any of its groups
        self.sig_dec = np.zeros(0, dtype=np.uint64)  # sigma -> dec bits of any of its groups

    @property
    def n_groups(self) -> int:
        return len(self.cls)

    def add(self, bits: np.ndarray) -> None:
        """Append the groups of new sigmas (``bits``: n_new x n_preds, in sigma-id order)."""
        step = max(1, CELLS_PER_BATCH // max(self.eng.K, 1))
        for c0 in range(0, len(bits), step):
            self._add_batch(bits[c0:c0 + step])

    def _add_batch(self, bits: np.ndarray) -> None:
        eng = self.eng
        ns = len(bits)
        memo = eng.evaluate(bits)
        lc = eng.leaf_codes(memo, ns)
        mode = eng.mode_of(memo, ns)
        gk = np.zeros((ns, eng.K), dtype=np.int64)
        m = 1
        for j, rad in enumerate(eng.radix):
            gk += lc[:, :, j] * m
            m *= rad
        gk += mode * m
        if m * len(eng.spec.modes) >= 2**62:  # pragma: no cover
            raise OverflowError("too many guarded values to key the class groups")
        firsts = [np.unique(gk[i], return_index=True)[1] for i in range(ns)]
        counts = np.array([len(f) for f in firsts], dtype=np.int64)
        sig = np.repeat(np.arange(ns), counts)
        cls = np.concatenate(firsts).astype(np.int64) if ns else np.zeros(0, dtype=np.int64)
        codes = lc[sig, cls, :]
        base = self.n_groups
        self.start = np.concatenate([self.start, base + np.cumsum(counts) - counts])
        self.count = np.concatenate([self.count, counts])
        self.cls = np.concatenate([self.cls, cls.astype(np.int32)])
        self.mode = np.concatenate([self.mode, mode[sig, cls].astype(np.int8)])
        a, o, inc, dec, slot, above = self._masks(codes)
        self.and_mask = np.concatenate([self.and_mask, a])
        self.or_mask = np.concatenate([self.or_mask, o])
        self.inc = np.concatenate([self.inc, inc])
        self.dec = np.concatenate([self.dec, dec])
        self.or_dec = np.concatenate([self.or_dec, o - dec])
        starts = np.cumsum(counts) - counts
        self.sig_inc = np.concatenate([self.sig_inc, np.bitwise_or.reduceat(inc, starts) if ns else inc[:0]])
        self.sig_dec = np.concatenate([self.sig_dec, np.bitwise_or.reduceat(dec, starts) if ns else dec[:0]])
        self.slot = np.concatenate([self.slot, slot])
        self.raw_above = np.concatenate([self.raw_above, above])
        self._observe(memo, gk)

    def _observe(self, memo: dict[int, np.ndarray], gk: np.ndarray) -> None:
        """A hook for what a subclass records per group of the new sigmas (``memo``: their term DAG,
        ``gk``: sigma x class -> group key; a sigma's groups are its distinct keys, ascending)."""

    def _masks(self, codes: np.ndarray) -> tuple[np.ndarray, ...]:
        """Masks of groups from their leaf codes (groups x fields: 2 * leaf index + bit)."""
        lay = self.lay
        n, nf = codes.shape
        full = np.uint64((1 << 64) - 1)
        a = np.full(n, full, dtype=np.uint64)
        o = np.zeros(n, dtype=np.uint64)
        inc = np.zeros(n, dtype=np.uint64)
        dec = np.zeros(n, dtype=np.uint64)
        slot = np.zeros((n, nf), dtype=np.int16)
        above = np.zeros((n, nf), dtype=bool)
        for j in range(nf):
            li = codes[:, j] // 2
            bit = (codes[:, j] % 2).astype(np.uint64)
            sh = np.uint64(lay.shift[j])
            clear = full ^ np.uint64(lay.mask(j))
            for i, p in enumerate(self.plan.leaves[j]):
                rows = li == i
                if not rows.any() or p.kind == "hold":
                    continue
                if p.kind in ("inc", "dec"):
                    (inc if p.kind == "inc" else dec)[rows] |= np.uint64(1) << sh
                    continue
                a[rows] &= clear
                if p.kind == "const":
                    if p.code < 0:
                        raise OverflowError(f"{lay.names[j]} takes a value outside {lay.domains[j][:8]}")
                    o[rows] |= np.uint64(p.code) << sh
                    above[rows, j] = p.raw_above_cap
                elif p.kind == "bit":
                    o[rows] |= bit[rows] << sh
                else:
                    slot[rows, j] = p.slot
        return a, o, inc, dec, slot, above
