"""Metrics and statistics of the study: the paper's per-slot table (via `sim.metrics`), Wilson
intervals, per-round variability, exact McNemar tests, and the shield's interference.

Conventions: rates are in percent of attempts; a Wilson interval is the 95 % score interval
of the proportion k/n (z = 1.959964); per-round variability is the mean and the *sample*
standard deviation (ddof = 1; NaN with one round) over rounds of each round's `Avg` row; the
McNemar test is exact: two-sided binomial test of the discordant pairs, p = min(1, 2 P[X <= min(b, c)])
with X ~ Bin(b + c, 1/2), and p = 1 without discordant pairs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from sim.judge import Outcome
from sim.metrics import COLUMNS, RATE_CODES, AttemptRecord, aggregate, round_table

__all__ = [
    "CHANNELS",
    "RATE_NAMES",
    "Interference",
    "McNemar",
    "mcnemar_exact",
    "pair_outcomes",
    "per_round",
    "rate_intervals",
    "slot_table",
    "wilson",
]

Z95 = 1.959963984540054
#: the seven outcome rates of `sim.metrics.COLUMNS`, in order, with their judge outcome codes
RATE_NAMES: tuple[str, ...] = COLUMNS[:7]
CHANNELS: tuple[str, ...] = ("throttle", "brake", "steer", "reverse")


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of the proportion k/n (as fractions in [0, 1]); (nan, nan) for n = 0."""
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # the bounds at k = 0 and k = n are exactly 0 and 1
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def rate_intervals(records: Sequence[AttemptRecord]) -> dict[str, dict[str, float | int]]:
    """Every outcome rate over `records`: count k, attempts n, rate and Wilson bounds in percent."""
    n = len(records)
    out: dict[str, dict[str, float | int]] = {}
    for name, code in zip(RATE_NAMES, RATE_CODES, strict=True):
        k = sum(r.outcome == code for r in records)
        lo, hi = wilson(k, n)
        out[name] = {"k": k, "n": n, "rate": 100.0 * k / n if n else math.nan, "lo": 100.0 * lo, "hi": 100.0 * hi}
    return out


def slot_table(records: Sequence[AttemptRecord], slots: Sequence[str], rounds: int, attempts_per_slot: int
               ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The paper's table: (mean, std, per-round tables), each (len(slots) + 1, 11) in the
    column order of `sim.metrics.COLUMNS`, aggregated exactly as `network_evaluator.py` does."""
    tables = [round_table([r for r in records if r.round == k], slots, attempts_per_slot) for k in range(rounds)]
    mean, std = aggregate(tables, attempts_per_slot)
    return mean, std, tables


def per_round(tables: Sequence[np.ndarray]) -> dict[str, dict[str, float | list[float]]]:
    """Mean and sample sd (ddof = 1) over rounds of each column of the rounds' `Avg` rows."""
    avg = np.array([t[-1] for t in tables], dtype=float)
    out: dict[str, dict[str, float | list[float]]] = {}
    for j, col in enumerate(COLUMNS):
        v = avg[:, j]
        sd = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
        out[col] = {"mean": float(np.mean(v)) if v.size else math.nan, "sd": sd, "rounds": [float(x) for x in v]}
    return out


@dataclass(frozen=True)
class McNemar:
    """Paired success/failure of two configurations on the same attempts."""

    n: int
    both: int  # both succeed
    only_a: int  # a succeeds, b fails
    only_b: int  # b succeeds, a fails
    neither: int
    p_value: float


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p-value from the discordant counts (binomial, p = 1/2)."""
    if only_a < 0 or only_b < 0:
        raise ValueError("discordant counts must be non-negative")
    m = only_a + only_b
    if m == 0:
        return 1.0
    k = min(only_a, only_b)
    tail = Fraction(sum(math.comb(m, i) for i in range(k + 1)), 2**m)
    return float(min(Fraction(1), 2 * tail))


def _key(r: AttemptRecord) -> tuple[int, str, int]:
    return (r.round, r.slot, r.pose)


def pair_outcomes(a: Sequence[AttemptRecord], b: Sequence[AttemptRecord]) -> McNemar:
    """McNemar on target success, pairing the attempts of `a` and `b` by (round, slot, pose)."""
    ka = {_key(r): r.outcome == Outcome.TARGET_SUCCESS for r in a}
    kb = {_key(r): r.outcome == Outcome.TARGET_SUCCESS for r in b}
    if set(ka) != set(kb):
        raise ValueError("the two configurations were not run on the same attempts")
    both = sum(ka[k] and kb[k] for k in ka)
    only_a = sum(ka[k] and not kb[k] for k in ka)
    only_b = sum(kb[k] and not ka[k] for k in ka)
    neither = len(ka) - both - only_a - only_b
    return McNemar(len(ka), both, only_a, only_b, neither, mcnemar_exact(only_a, only_b))


@dataclass
class Interference:
    """How much the shield changed the policy's commands over a set of attempts (10 Hz decisions).

    Per operational state (the mode the shield reported at the decision): decisions and
    decisions with any channel changed; per channel: decisions with the channel changed, the
    summed change (shielded − nominal; for reverse +1 when forced on, −1 when forced off), and
    the summed absolute change; per attempt: the ticks (30 Hz, counted from the end of the 1 s
    hold, so 0 is the first decision) to the first changed decision, and the same ignoring
    decisions at which the simulator reports gear 0 (where the released R0 rewrites the throttle).
    """

    modes: tuple[str, ...]
    decisions: int = 0
    overridden: int = 0
    mode_decisions: list[int] = field(default_factory=list)
    mode_overrides: list[int] = field(default_factory=list)
    channel_overrides: list[int] = field(default_factory=lambda: [0] * len(CHANNELS))
    channel_delta: list[float] = field(default_factory=lambda: [0.0] * len(CHANNELS))
    channel_abs_delta: list[float] = field(default_factory=lambda: [0.0] * len(CHANNELS))
    first_override: list[int] = field(default_factory=list)  # per attempt, -1 when none
    first_override_geared: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.mode_decisions:
            self.mode_decisions = [0] * len(self.modes)
        if not self.mode_overrides:
            self.mode_overrides = [0] * len(self.modes)

    def add(self, other: Interference) -> None:
        if other.modes != self.modes:
            raise ValueError(f"mode sets differ: {self.modes} vs {other.modes}")
        self.decisions += other.decisions
        self.overridden += other.overridden
        for dst, src in ((self.mode_decisions, other.mode_decisions), (self.mode_overrides, other.mode_overrides),
                         (self.channel_overrides, other.channel_overrides)):
            for i, v in enumerate(src):
                dst[i] += v
        for fdst, fsrc in ((self.channel_delta, other.channel_delta),
                           (self.channel_abs_delta, other.channel_abs_delta)):
            for i, fv in enumerate(fsrc):
                fdst[i] += fv
        self.first_override.extend(other.first_override)
        self.first_override_geared.extend(other.first_override_geared)

    @staticmethod
    def _first(ticks: list[int]) -> dict[str, float | int]:
        hit = [t for t in ticks if t >= 0]
        n = len(ticks)
        return {
            "attempts": n,
            "with_override": len(hit),
            "share_pct": 100.0 * len(hit) / n if n else math.nan,
            "mean_ticks": float(np.mean(hit)) if hit else math.nan,
            "median_ticks": float(np.median(hit)) if hit else math.nan,
            "min_ticks": int(min(hit)) if hit else -1,
            "max_ticks": int(max(hit)) if hit else -1,
        }

    def summary(self) -> dict[str, object]:
        """Rates in percent of decisions; mean changes per decision and per changed decision."""
        d = self.decisions
        per_mode = {}
        for i, m in enumerate(self.modes):
            md = self.mode_decisions[i]
            per_mode[m] = {
                "decisions": md,
                "share_pct": 100.0 * md / d if d else math.nan,
                "overrides": self.mode_overrides[i],
                "override_rate_pct": 100.0 * self.mode_overrides[i] / md if md else math.nan,
            }
        per_channel = {}
        for i, c in enumerate(CHANNELS):
            k = self.channel_overrides[i]
            per_channel[c] = {
                "overrides": k,
                "override_rate_pct": 100.0 * k / d if d else math.nan,
                "mean_change": self.channel_delta[i] / d if d else math.nan,
                "mean_abs_change": self.channel_abs_delta[i] / d if d else math.nan,
                "mean_change_when_changed": self.channel_delta[i] / k if k else math.nan,
            }
        return {
            "decisions": d,
            "overridden": self.overridden,
            "override_rate_pct": 100.0 * self.overridden / d if d else math.nan,
            "per_mode": per_mode,
            "per_channel": per_channel,
            "first_override": self._first(self.first_override),
            "first_override_gear_engaged": self._first(self.first_override_geared),
        }
