"""pss_eval.stats against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pss_eval.stats import Interference, mcnemar_exact, pair_outcomes, per_round, rate_intervals, wilson
from sim.judge import Outcome
from sim.metrics import AttemptRecord


def _rec(rnd, slot, pose, outcome, t=15.0):
    return AttemptRecord(slot, pose, rnd, 0, 285.6, -230.0, 90.0, int(outcome), 290.9, -229.5, 180.0, t, 0,
                         0.1, 0.5, 0.0, 10)


def test_wilson_hand_computed():
    # 97/100: centre (0.97 + z^2/200) / (1 + z^2/100), half-width z sqrt(p q / n + z^2 / 4n^2) / (1 + z^2/n)
    lo, hi = wilson(97, 100)
    assert lo == pytest.approx(0.915481, abs=1e-6) and hi == pytest.approx(0.989745, abs=1e-6)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.277533, abs=1e-6)  # z^2 / (n + z^2)
    lo, hi = wilson(10, 10)
    assert lo == pytest.approx(0.722467, abs=1e-6) and hi == 1.0
    assert all(math.isnan(v) for v in wilson(0, 0))
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_mcnemar_exact_hand_computed():
    assert mcnemar_exact(1, 9) == 22 / 1024  # 2 * (C(10,0) + C(10,1)) / 2^10
    assert mcnemar_exact(9, 1) == 22 / 1024
    assert mcnemar_exact(0, 6) == 2 / 64
    assert mcnemar_exact(0, 48) == pytest.approx(2 / 2**48)
    assert mcnemar_exact(5, 5) == 1.0  # capped
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(2, 5) == pytest.approx(2 * (1 + 7 + 21) / 128)


def test_pair_outcomes_counts_the_discordant_attempts():
    ok, bad = Outcome.TARGET_SUCCESS, Outcome.COLLISION
    a = [_rec(0, "2-1", k, ok if k < 4 else bad) for k in range(6)]
    b = [_rec(0, "2-1", k, ok if k != 0 else bad) for k in range(6)]
    m = pair_outcomes(a, b)
    assert (m.n, m.both, m.only_a, m.only_b, m.neither) == (6, 3, 1, 2, 0)
    assert m.p_value == 1.0
    with pytest.raises(ValueError):
        pair_outcomes(a, b[:5])


def test_rate_intervals_and_per_round():
    recs = [_rec(0, "2-1", k, Outcome.TARGET_SUCCESS) for k in range(5)] + [_rec(0, "2-1", 5, Outcome.TIMEOUT)]
    iv = rate_intervals(recs)
    assert iv["TSR"]["k"] == 5 and iv["TSR"]["rate"] == pytest.approx(500 / 6)
    assert (iv["TSR"]["lo"], iv["TSR"]["hi"]) == pytest.approx(tuple(100 * v for v in wilson(5, 6)))
    assert iv["TR"]["k"] == 1 and iv["CR"]["k"] == 0
    t1 = np.zeros((3, 11))
    t2 = np.zeros((3, 11))
    t1[-1, 0], t2[-1, 0] = 90.0, 100.0
    pr = per_round([t1, t2])
    assert pr["TSR"]["mean"] == 95.0 and pr["TSR"]["sd"] == pytest.approx(math.sqrt(50.0))
    assert math.isnan(per_round([t1])["TSR"]["sd"])


def test_interference_sums_and_rates():
    modes = ("z1", "z2", "failsafe")
    a = Interference(modes, 10, 4, [6, 4, 0], [0, 4, 0], [4, 0, 0, 0], [-1.2, 0.0, 0.0, 0.0], [1.2, 0, 0, 0],
                     [30], [30])
    b = Interference(modes, 10, 1, [9, 0, 1], [0, 0, 1], [1, 1, 1, 0], [-0.4, 1.0, 0.2, 0.0], [0.4, 1, 0.2, 0],
                     [-1], [-1])
    tot = Interference(modes)
    tot.add(a)
    tot.add(b)
    s = tot.summary()
    assert s["decisions"] == 20 and s["override_rate_pct"] == 25.0
    assert s["per_mode"]["z2"] == {"decisions": 4, "share_pct": 20.0, "overrides": 4, "override_rate_pct": 100.0}
    assert s["per_channel"]["throttle"]["override_rate_pct"] == 25.0
    assert s["per_channel"]["throttle"]["mean_change"] == pytest.approx(-0.08)
    assert s["per_channel"]["throttle"]["mean_change_when_changed"] == pytest.approx(-0.32)
    assert s["first_override"]["with_override"] == 1 and s["first_override"]["mean_ticks"] == 30.0
    with pytest.raises(ValueError):
        tot.add(Interference(("z1",)))
