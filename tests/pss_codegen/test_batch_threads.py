"""Large batches are split across threads; the result is bit-identical to one thread."""

from __future__ import annotations

import numpy as np
import pytest

import pss_codegen
import pss_spec


@pytest.fixture(scope="module")
def mod():
    return pss_codegen.build(pss_spec.DEFAULT_SPEC)


def random_inputs(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    """Values next to the default spec's thresholds, so that every rule fires somewhere."""
    return {
        "x": rng.choice([290.9, 290.95, 290.9 + 0.075, 285.6], n),
        "y": rng.choice([-239.5, -239.4, -220.0], n),
        "yaw": rng.choice([0.0, 9.99, 90.0, -90.0, 175.0], n),
        "vx": rng.choice([0.0, 7.5 / 3.6, 0.3, np.nan], n, p=[0.4, 0.3, 0.29, 0.01]),
        "vy": rng.choice([-0.5, 0.0, 0.5], n),
        "vz": np.zeros(n),
        "x_goal": np.full(n, 290.9),
        "gear": rng.choice([0, 1, 1, 1], n),
        "throttle": rng.choice([0.0, 0.05, 0.3], n),
        "brake": rng.choice([0.0, 0.0, 0.5], n),
        "steer": rng.uniform(-1, 1, n),
        "reverse": rng.random(n) < 0.3,
    }


def test_threaded_step_equals_single_thread(mod, monkeypatch):
    n = 2 * mod.batch._PARALLEL_MIN + 7  # uneven split
    rng = np.random.default_rng(7)
    a, b = mod.BatchShield(n), mod.BatchShield(n)
    seen_modes = set()
    for _ in range(80):
        inputs = random_inputs(rng, n)
        monkeypatch.setenv("PSS_BATCH_THREADS", "3")
        assert mod.batch._threads(n) == 3
        out_a = a.step(inputs)
        monkeypatch.setenv("PSS_BATCH_THREADS", "1")
        assert mod.batch._threads(n) == 1
        out_b = b.step(inputs)
        for key in out_a:
            assert np.array_equal(out_a[key], out_b[key], equal_nan=out_a[key].dtype.kind == "f"), key
        seen_modes |= set(np.unique(out_a["mode"]).tolist())
    sa, sb = a.snapshot(), b.snapshot()
    assert all(np.array_equal(sa[k], sb[k]) for k in sa)
    assert len(seen_modes) >= 5  # the comparison exercised most of the rules
    # a scalar shield agrees with one lane of the threaded batch
    shield = mod.Shield()
    lane = 12345
    shield.restore({k: v[lane].item() for k, v in sa.items()})
    one = {k: v[lane].item() for k, v in random_inputs(np.random.default_rng(1), n).items()}
    monkeypatch.setenv("PSS_BATCH_THREADS", "2")
    batch_in = {k: np.full(n, v) for k, v in one.items()}
    out = a.step(batch_in)
    want = shield.step(one)
    assert out["throttle"][lane] == want["throttle"] and bool(out["reverse"][lane]) == want["reverse"]
    assert mod.BatchShield.MODES[out["mode"][lane]] == want["mode"]


def test_threaded_step_reports_input_name_errors(mod, monkeypatch):
    monkeypatch.setenv("PSS_BATCH_THREADS", "2")
    n = 2 * mod.batch._PARALLEL_MIN
    inputs = random_inputs(np.random.default_rng(0), n)
    inputs["thrott1e"] = inputs.pop("throttle")
    with pytest.raises(mod.batch.InputNameError, match="thrott1e"):
        mod.BatchShield(n).step(inputs)
