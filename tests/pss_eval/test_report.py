"""pss_eval.report: success means where the reference's Avg is undefined."""

from __future__ import annotations

import math

from pss_eval.report import _apt, _num, _pooled, _succ
from pss_eval.stats import mcnemar_exact
from sim.judge import Outcome
from sim.metrics import AttemptRecord


def _rec(outcome: int, t: float, pe: float) -> AttemptRecord:
    return AttemptRecord("2-2", 0, 0, 0, 0.0, 0.0, 0.0, int(outcome), 0.0, 0.0, 0.0, t, 0, pe, 1.0, 0.0, 1)


def test_pooled_means_use_target_successes_only() -> None:
    recs = [_rec(Outcome.TARGET_SUCCESS, 20.0, 0.2), _rec(Outcome.TARGET_SUCCESS, 22.0, 0.4),
            _rec(Outcome.COLLISION, 5.0, math.nan)]
    p = _pooled(recs)
    assert p["APT"] == 21.0 and math.isclose(p["APE"], 0.3) and p["AOE"] == 1.0
    assert _pooled([_rec(Outcome.COLLISION, 5.0, math.nan)]) == {"APE": None, "AOE": None, "APT": None}


def test_the_reference_avg_wins_and_the_pooled_mean_is_marked() -> None:
    defined = {"avg": {"APT": 19.5}, "pooled": {"APT": 21.0}}
    undefined = {"avg": {"APT": None}, "pooled": {"APT": 21.0}}
    assert _apt(defined) == 19.5 and _succ(defined, "APT", 2) == "19.50"
    assert _apt(undefined) == 21.0 and _succ(undefined, "APT", 2) == "21.00*"
    assert _succ({"avg": {"APT": None}, "pooled": {"APT": None}}, "APT", 2) == "–"


def test_an_undefined_reference_mean_is_nan_while_the_summary_is_built() -> None:
    """Inside build_summary the reference's Avg is NaN (None only once serialised): the sweep
    entry and the Pareto figure must still get the pooled APT (they were empty for the
    Transformer's study, where some slot has no target success)."""
    nan_avg = {"avg": {"APT": math.nan}, "pooled": {"APT": 21.0}}
    assert _apt(nan_avg) == 21.0
    assert _succ(nan_avg, "APT", 2) == "21.00*"
    assert _apt({"avg": {"APT": 19.5}, "pooled": {"APT": 21.0}}) == 19.5


def test_summary_keeps_small_p_values() -> None:
    """The summary rounds to 6 decimals, but a McNemar p of 2 / 31 discordant pairs is ~1e-7:
    it must keep its significant digits instead of becoming 0."""
    p = mcnemar_exact(2, 31)
    assert 0.0 < p < 1e-6
    doc = _num({"mcnemar": [{"p_value": p, "rate": 57.81249999}]})
    assert doc["mcnemar"][0]["p_value"] == float(f"{p:.6g}") > 0.0
    assert doc["mcnemar"][0]["rate"] == 57.8125
