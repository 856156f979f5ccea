"""The discrete state as one uint64: a bit field per variable (flags, counters up to their caps, value indices).

Field ``j`` holds the *code* of variable ``j``: a flag 0/1, a counter 0..cap (the value ``cap``
stands for "cap or more", ω, exactly as in :mod:`pss_check.engine.explore`), a value variable the index
of its value in the variable's finite domain (``SymTick.value_domain``: init first). A counter
without a saturation cap gets :data:`UNCAPPED_CODES` codes, the bound today's engine uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pss_spec.expr import BOOL
from pss_spec.model import Spec

from .abstract import Abstraction

__all__ = ["KEY_BITS", "UNCAPPED_CODES", "Layout", "layout_for"]

#: codes of a counter without a saturation cap (0..65535, as in explore's domains)
UNCAPPED_CODES = 65_536
#: bits available for the packed state (the top bit marks an invalid successor)
KEY_BITS = 63
#: widest chunk of consecutive fields tabulated as one (2^16 table entries)
CHUNK_BITS = 16


@dataclass(frozen=True)
class Layout:
    """Bit layout of the packed state (see the module doc)."""

    names: tuple[str, ...]
    kinds: tuple[str, ...]          # "flag" | "counter" | "value"
    radix: tuple[int, ...]          # number of codes per field
    shift: tuple[int, ...]          # bit offset per field
    width: tuple[int, ...]          # bits per field
    domains: tuple[tuple[Any, ...], ...]  # code -> value, per field
    caps: dict[str, int]            # saturation caps (ω = cap) of the capped counters

    @property
    def bits(self) -> int:
        return self.shift[-1] + self.width[-1] if self.names else 0

    def mask(self, j: int) -> int:
        return ((1 << self.width[j]) - 1) << self.shift[j]

    def field(self, keys: np.ndarray, j: int) -> np.ndarray:
        """Codes of field ``j`` (int64) of packed states."""
        return self.raw_field(keys, j).astype(np.int64)

    def raw_field(self, keys: np.ndarray, j: int) -> np.ndarray:
        """Codes of field ``j`` as uint64 (an index array; no signed arithmetic on it)."""
        return (keys >> np.uint64(self.shift[j])) & np.uint64((1 << self.width[j]) - 1)

    def chunks(self) -> list[tuple[int, int, list[int]]]:
        """Consecutive fields in chunks of at most :data:`CHUNK_BITS` bits (a wider field alone):
        (shift, width, fields). A look-up table indexed by a chunk's bits decides, at once,
        anything that depends on its fields only."""
        out: list[tuple[int, int, list[int]]] = []
        for j in range(len(self.names)):
            if out and out[-1][1] + self.width[j] <= CHUNK_BITS:
                sh, w, fs = out[-1]
                out[-1] = (sh, w + self.width[j], [*fs, j])
            else:
                out.append((self.shift[j], self.width[j], [j]))
        return out

    def chunk_codes(self, chunk: tuple[int, int, list[int]]) -> dict[int, np.ndarray]:
        """For every value of a chunk's bits, each of its fields' codes (clipped to the valid codes)."""
        sh, w, fields = chunk
        v = np.arange(1 << w, dtype=np.int64)
        return {f: np.minimum((v >> (self.shift[f] - sh)) & ((1 << self.width[f]) - 1), self.radix[f] - 1)
                for f in fields}

    def pack(self, codes: dict[str, np.ndarray]) -> np.ndarray:
        """Packed keys (uint64) from per-variable code arrays."""
        out: np.ndarray | None = None
        for j, v in enumerate(self.names):
            c = np.asarray(codes[v], dtype=np.uint64) << np.uint64(self.shift[j])
            out = c if out is None else out | c
        return out if out is not None else np.zeros(0, dtype=np.uint64)

    def values(self, keys: np.ndarray) -> dict[str, np.ndarray]:
        """Decoded values per variable: flags bool, counters int64 (ω = cap), values float —
        the environment :class:`pss_check.engine.vec.VecEval` evaluates state expressions in."""
        out: dict[str, np.ndarray] = {}
        for j, v in enumerate(self.names):
            c = self.field(keys, j)
            if self.kinds[j] == "flag":
                out[v] = c.astype(bool)
            elif self.kinds[j] == "counter":
                out[v] = c
            else:
                out[v] = np.asarray(self.domains[j], dtype=float)[c]
        return out

    def state(self, key: int) -> dict[str, Any]:
        """One packed state as a dict of Python values (the domain values of explore's Graph)."""
        k = int(key)
        return {v: self.domains[j][(k >> self.shift[j]) & ((1 << self.width[j]) - 1)]
                for j, v in enumerate(self.names)}

    def codes_of(self, j: int, raw: np.ndarray) -> np.ndarray:
        """Codes (int64, -1 where invalid) of raw post-tick values of field ``j``: counters are
        clipped at their cap (ω), values must be in the domain (exactly, as explore's to_codes)."""
        kind = self.kinds[j]
        if kind == "flag":
            return np.asarray(raw).astype(bool).astype(np.int64)
        if kind == "counter":
            x = np.asarray(raw).astype(np.int64)
            cap = self.caps.get(self.names[j])
            if cap is not None:
                x = np.minimum(x, cap)
            return np.where((x >= 0) & (x < self.radix[j]), x, -1)
        tbl = np.asarray(self.domains[j], dtype=float)
        x = np.asarray(raw, dtype=float)
        idx = np.argmin(np.abs(x[:, None] - tbl[None, :]), axis=1) if len(x) else np.zeros(0, dtype=np.int64)
        return np.where(tbl[idx] == x, idx, -1).astype(np.int64)


def layout_for(ab: Abstraction, caps: dict[str, int]) -> Layout:
    """The layout of ``ab``'s spec with the given counter caps."""
    spec: Spec = ab.spec
    names: list[str] = []
    kinds: list[str] = []
    radix: list[int] = []
    doms: list[tuple[Any, ...]] = []
    for var in spec.variables:
        names.append(var.name)
        if var.type == BOOL:
            kinds.append("flag")
            doms.append((False, True))
        elif var.kind == "counter":
            kinds.append("counter")
            doms.append(tuple(range(caps[var.name] + 1 if var.name in caps else UNCAPPED_CODES)))
        else:
            kinds.append("value")
            doms.append(tuple(ab.sym.value_domain(var.name, var.init)))
        radix.append(len(doms[-1]))
    width = [max(1, (r - 1).bit_length()) for r in radix]
    shift = [int(s) for s in np.concatenate([[0], np.cumsum(width)[:-1]])] if width else []
    lay = Layout(tuple(names), tuple(kinds), tuple(radix), tuple(shift), tuple(width), tuple(doms), dict(caps))
    if lay.bits > KEY_BITS:
        raise OverflowError(f"discrete state needs {lay.bits} bits, more than {KEY_BITS}")
    return lay
