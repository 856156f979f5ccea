"""Aggregation exactly as reference 4.4/4.5: rates, NaN means, Avg, mean/std over rounds."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sim.judge import Outcome
from sim.metrics import COLUMNS, AttemptRecord, aggregate, round_table, write_outputs

SLOTS = ["2-1", "2-3"]


def rec(slot, rnd, outcome, err=0.2, t=10.0, inf=(0.01, 1)):
    return AttemptRecord(slot, 0, rnd, 0, 285.6, -230.0, 90.0, outcome, 0.0, 0.0, 180.0, t, 0,
                         err if outcome == Outcome.TARGET_SUCCESS else math.nan,
                         3.0 if outcome == Outcome.TARGET_SUCCESS else math.nan, *inf)


def test_round_table_rates_and_nan():
    rs = [rec("2-1", 0, Outcome.TARGET_SUCCESS, 0.1, 12.0), rec("2-1", 0, Outcome.COLLISION),
          rec("2-3", 0, Outcome.TIMEOUT), rec("2-3", 0, Outcome.OUTBOUND)]
    t = round_table(rs, SLOTS, attempts_per_slot=2)
    assert t.shape == (3, 11)
    assert t[0, :7].tolist() == [50.0, 0, 0, 0, 50.0, 0, 0]
    assert t[0, 7] == pytest.approx(0.1) and t[0, 9] == pytest.approx(12.0)
    assert t[1, 5] == 50.0 and t[1, 6] == 50.0 and math.isnan(t[1, 7])
    assert t[2, 0] == 25.0 and math.isnan(t[2, 7])  # Avg: np.mean, NaN propagates
    assert t[0, 10] == pytest.approx(0.01)


def test_aggregate_mean_std():
    a = np.zeros((3, 11))
    b = np.zeros((3, 11))
    a[0, 0], b[0, 0] = 100.0, 50.0
    mean, std = aggregate([a, b], attempts_per_slot=6)
    assert mean[0, 0] == 75.0 and mean[2, 0] == 37.5
    assert std[0, 0] == pytest.approx(25.0 / math.sqrt(6))
    assert std[2, 0] == pytest.approx(std[0, 0] / 2)


def test_write_outputs(tmp_path):
    rs = [rec(s, r, Outcome.TARGET_SUCCESS) for r in range(2) for s in SLOTS]
    doc = write_outputs(tmp_path, rs, SLOTS, rounds=2, attempts_per_slot=1)
    assert doc["Avg"]["TSR"] == 100.0
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data["2-1"]) == set(COLUMNS)
    with (tmp_path / "eva_epoch_1_result.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["", *COLUMNS] and [r[0] for r in rows[1:]] == [*SLOTS, "Avg"]
    assert (tmp_path / "result_std.csv").exists()
    with (tmp_path / "attempts.csv").open() as f:
        att = list(csv.DictReader(f))
    assert len(att) == 4 and att[0]["outcome"] == "target_success"
