"""Memoised decisions: the network's output for an input it has already seen, without a forward pass.

A study runs the same attempts under many configurations (policy alone, + PSS, ablations, the
v_limit sweep) and reruns attempts speculatively (`pss_eval.engine`). Until a shield first changes
a command, a lane's whole state is bit-identical to the same attempt's state in every other
configuration, so the network sees bit-identical inputs and, being a function of them, returns
the same output. `DecisionMemo` keeps that output per lane input:

* the **key** is the exact bytes of everything the forward pass and the target tracking read for
  one lane: a digest of the lane's static world (obstacles, target slot), the pose x, y, yaw and
  the ego motion as float64/float32 bytes, the target point fed to the target channel, its
  integer noise, and the previously tracked point; where a raster fault changed the BEV, a
  BLAKE2b digest of the raster itself. Equal keys mean equal inputs (no tolerance);
* the **value** is what the policy keeps from the forward pass: the first frame's three tokens
  (acceleration, steer, reverse) and the tracked target point with its found flag.

Randomness is untouched: every generator draw (target noise, perception faults) happens before
the lookup, hit or miss, so a memoised run draws the same numbers as an unmemoised one. The one
difference a memo can make: a forward pass is computed at one batch composition and reused at
another, and float results of a batched network can differ in the last bits between batch sizes;
a greedy argmax at an exact tie could then differ. `tests/policy/test_decision_memo.py` checks
that memoised and unmemoised runs give equal records.

Bounded: past `max_entries` the memo is cleared (a study of 12 configurations x 384 attempts
stays well below the default; about 200 bytes per entry).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DecisionMemo", "world_digest"]


def world_digest(world, lane: int) -> bytes:
    """16 bytes identifying lane `lane`'s static world: obstacles (rectangles, kinds, validity)
    and the target slot."""
    h = hashlib.blake2b(digest_size=16)
    for arr in (*world.obs_rect, world.obs_valid, world.obs_kind):
        h.update(np.ascontiguousarray(arr[lane]).tobytes())
    h.update(np.ascontiguousarray(world.target_xy[lane], dtype=np.float64).tobytes())
    h.update(np.float64(world.target_yaw[lane]).tobytes())
    return h.digest()


@dataclass
class DecisionMemo:
    """lane input bytes -> (tokens (3,) int64, tracked point (2,) float64, found)."""

    max_entries: int = 2_000_000
    hits: int = 0
    misses: int = 0
    _table: dict[bytes, tuple[np.ndarray, np.ndarray, bool]] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self._table)

    @staticmethod
    def keys(world_keys: list[bytes], parts: list[np.ndarray], raster: np.ndarray | None = None) -> list[bytes]:
        """One key per lane: the world digest, then each of `parts` (arrays with the lanes on
        axis 0) as raw bytes, then a digest of the lane's raster when given."""
        rows = np.concatenate([np.ascontiguousarray(p).reshape(len(world_keys), -1).view(np.uint8)
                               for p in parts], axis=1)
        out = []
        for k, wk in enumerate(world_keys):
            key = wk + rows[k].tobytes()
            if raster is not None:
                key += hashlib.blake2b(np.ascontiguousarray(raster[k]).tobytes(), digest_size=16).digest()
            out.append(key)
        return out

    def lookup(self, keys: list[bytes]) -> list[tuple[np.ndarray, np.ndarray, bool] | None]:
        found = [self._table.get(k) for k in keys]
        n_hit = sum(v is not None for v in found)
        self.hits += n_hit
        self.misses += len(keys) - n_hit
        return found

    def store(self, keys: list[bytes], tokens: np.ndarray, tracked: np.ndarray, found: np.ndarray) -> None:
        if len(self._table) + len(keys) > self.max_entries:
            self._table.clear()
        for k, key in enumerate(keys):
            self._table[key] = (tokens[k].copy(), tracked[k].copy(), bool(found[k]))

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0
