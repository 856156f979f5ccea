"""Metrics TSR..AIT per slot and round, aggregated as `network_evaluator.py` does (ref. 4.4/4.5)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.judge import Outcome

__all__ = ["COLUMNS", "OUTCOME_NAMES", "AttemptRecord", "aggregate", "round_table",
           "write_outputs"]

COLUMNS = ("TSR", "TFR", "NTSR", "NTFR", "CR", "OR", "TR", "APE", "AOE", "APT", "AIT")
RATE_CODES = (Outcome.TARGET_SUCCESS, Outcome.TARGET_FAIL, Outcome.NON_TARGET_SUCCESS,
              Outcome.NON_TARGET_FAIL, Outcome.COLLISION, Outcome.OUTBOUND, Outcome.TIMEOUT)
OUTCOME_NAMES = {
    Outcome.RUNNING: "running", Outcome.TARGET_SUCCESS: "target_success",
    Outcome.TARGET_FAIL: "target_fail", Outcome.NON_TARGET_SUCCESS: "non_target_success",
    Outcome.NON_TARGET_FAIL: "non_target_fail", Outcome.COLLISION: "collision",
    Outcome.OUTBOUND: "outbound", Outcome.TIMEOUT: "timeout",
}


@dataclass(frozen=True)
class AttemptRecord:
    """One row of attempts.csv."""

    slot: str
    pose: int
    round: int
    seed: int
    x0: float
    y0: float
    yaw0: float
    outcome: int
    x: float
    y: float
    yaw: float
    time_s: float
    overrides: int
    pos_err_m: float
    orient_err_deg: float
    infer_time_s: float  # summed over the attempt's inferences
    infer_count: int


def _mean(v: list[float]) -> float:
    return float(np.mean(v)) if v else math.nan


def round_table(records: Sequence[AttemptRecord], slots: Sequence[str], attempts_per_slot: int
                ) -> np.ndarray:
    """(len(slots) + 1, 11): per-slot rates in percent and means, then the `Avg` row."""
    rows = []
    for sid in slots:
        rs = [r for r in records if r.slot == sid]
        rates = [100.0 * sum(r.outcome == c for r in rs) / attempts_per_slot for c in RATE_CODES]
        ts = [r for r in rs if r.outcome == Outcome.TARGET_SUCCESS]
        n_inf = sum(r.infer_count for r in rs)
        ait = sum(r.infer_time_s for r in rs) / n_inf if n_inf else math.nan
        rows.append([*rates, _mean([r.pos_err_m for r in ts]),
                     _mean([r.orient_err_deg for r in ts]), _mean([r.time_s for r in ts]), ait])
    table = np.array(rows, dtype=float)
    return np.vstack([table, np.mean(table, axis=0)])  # np.mean: NaN if any slot is NaN


def aggregate(tables: Sequence[np.ndarray], attempts_per_slot: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """result_mean and result_std (population std / sqrt(P)) over rounds, each with `Avg`."""
    stack = np.stack([t[:-1] for t in tables])
    mean = np.mean(stack, axis=0)
    std = np.std(stack, axis=0, ddof=0) / math.sqrt(attempts_per_slot)
    return (np.vstack([mean, np.mean(mean, axis=0)]), np.vstack([std, np.mean(std, axis=0)]))


def _write_table(path: Path, table: np.ndarray, slots: Sequence[str]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["", *COLUMNS])
        for label, row in zip([*slots, "Avg"], table, strict=True):
            w.writerow([label, *(repr(float(v)) for v in row)])


def _json_value(v: float) -> float | None:
    return None if math.isnan(v) else round(float(v), 6)


def write_outputs(out: Path, records: Sequence[AttemptRecord], slots: Sequence[str], *,
                  rounds: int, attempts_per_slot: int, extra: dict | None = None) -> dict:
    """Write per-round CSVs, result_mean/std.csv, attempts.csv and metrics.json into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    tables = []
    for k in range(rounds):
        t = round_table([r for r in records if r.round == k], slots, attempts_per_slot)
        _write_table(out / f"eva_epoch_{k}_result.csv", t, slots)
        tables.append(t)
    mean, std = aggregate(tables, attempts_per_slot)
    _write_table(out / "result_mean.csv", mean, slots)
    _write_table(out / "result_std.csv", std, slots)
    with (out / "attempts.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["slot", "pose", "round", "seed", "x0", "y0", "yaw0", "outcome", "x", "y",
                    "yaw", "time_s", "overrides"])
        for r in records:
            w.writerow([r.slot, r.pose, r.round, r.seed, f"{r.x0:.3f}", f"{r.y0:.3f}",
                        f"{r.yaw0:.1f}", OUTCOME_NAMES[r.outcome], f"{r.x:.4f}", f"{r.y:.4f}",
                        f"{r.yaw:.3f}", f"{r.time_s:.4f}", r.overrides])
    metrics = {label: {c: _json_value(v) for c, v in zip(COLUMNS, row, strict=True)}
               for label, row in zip([*slots, "Avg"], mean, strict=True)}
    counts = {OUTCOME_NAMES[c]: int(sum(r.outcome == c for r in records)) for c in RATE_CODES}
    doc = {**metrics, "std": {label: {c: _json_value(v) for c, v in
                                               zip(COLUMNS, row, strict=True)}
                                       for label, row in zip([*slots, "Avg"], std, strict=True)},
           "counts": counts, "attempts": len(records), "rounds": rounds,
           "units": {"rates": "percent", "APE": "m", "AOE": "deg", "APT": "s", "AIT": "s"},
           **(extra or {})}
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, sort_keys=False))
    return doc
