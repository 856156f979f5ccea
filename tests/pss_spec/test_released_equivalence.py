"""The interpreter on pss.yaml reproduces the released supervisor tick for tick.

Traces are built from segments that dwell on one input valuation for up to 40 ticks, with
values drawn next to every threshold of the released rules, so that every counter crosses
its limit (stall 22, boost 11, stop hold 22, edge 4, recovery 26).
"""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pss_spec
from tests.released_supervisor import Control, ReleasedSupervisor

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)
X_GOAL = 290.9

NEAR = {
    "x": (
        [
            X_GOAL,
            X_GOAL + 0.074,
            X_GOAL - 0.0749,
            X_GOAL + 0.075,
            X_GOAL - 0.076,
            X_GOAL + 0.5,
            X_GOAL - 5.3,
            280.0,
            285.6,
        ]
    ),
    "y": ([-239.4, -239.41, -239.39, -240.5, -235.0, -210.0]),
    "yaw": ([0.0, 9.99, 10.0, -10.0, 170.0, 170.01, -179.5, 180.0, 90.0, -90.0, 45.0]),
    "vx": ([0.0, 7.5 / 3.6, 7.5 / 3.6 - 1e-9, 2.0 / 3.6, 2.0 / 3.6 + 1e-9, 0.3, -1.0, 3.0]),
    "vy": ([0.0, -0.01, -0.0101, -0.009, -0.5, 0.5, -2.5]),
    "vz": ([0.0, 0.01]),
    "gear": ([1, 1, 1, 0, -1, 2]),
    "throttle": ([0.0, 0.0, 1e-5, 0.99e-5, 0.1, 0.11, 0.1099, 0.3, 0.5, 1.0]),
    "brake": ([0.0, 0.0, 0.0, 1e-5, 1.1e-5, 0.2, 0.9, 1.0]),
    "steer": ([0.0, 0.7, -0.7, 1.0, -0.3]),
}
values = {k: st.sampled_from(v) for k, v in NEAR.items()}
values["reverse"] = st.booleans()
segment = st.tuples(st.fixed_dictionaries(values), st.integers(1, 40))
traces = st.lists(segment, min_size=1, max_size=12)


def run_both(trace: list[tuple[dict, int]]) -> None:
    interp = pss_spec.Interpreter(SPEC)
    oracle = ReleasedSupervisor()
    t = 0
    for inp, n in trace:
        for _ in range(n):
            full = dict(inp, x_goal=X_GOAL)
            got = interp.step(full)
            want = oracle.step(
                inp["x"],
                inp["y"],
                inp["yaw"],
                inp["vx"],
                inp["vy"],
                inp["vz"],
                X_GOAL,
                inp["gear"],
                Control(inp["throttle"], inp["brake"], inp["steer"], inp["reverse"]),
            )
            assert (got["throttle"], got["brake"], got["steer"], got["reverse"]) == (
                want.throttle,
                want.brake,
                want.steer,
                want.reverse,
            ), f"tick {t}: {full}"
            assert got["failsafe"] is False
            t += 1
    # the discrete state matches too
    names = [v.name for v in SPEC.variables]
    assert {n: interp.state[n] for n in names} == {n: getattr(oracle, n) for n in names}


@settings(max_examples=150, deadline=None)
@given(traces)
def test_matches_released_on_threshold_traces(trace):
    run_both(trace)


def test_matches_released_on_long_uniform_random_traces():
    rng = random.Random(20261212)
    keys = list(values)
    for _ in range(5):
        trace = []
        for _ in range(400):
            seg = (
                {k: rng.choice(NEAR[k]) if k != "reverse" else rng.random() < 0.5 for k in keys}
                if rng.random() < 0.5
                else {
                    "x": rng.uniform(270, 300),
                    "y": rng.uniform(-242, -180),
                    "yaw": rng.uniform(-180, 180),
                    "vx": rng.uniform(-3, 3),
                    "vy": rng.uniform(-3, 3),
                    "vz": rng.uniform(-0.05, 0.05),
                    "gear": rng.choice([-1, 0, 1, 1, 2]),
                    "throttle": rng.uniform(0, 1),
                    "brake": rng.choice([0.0, rng.uniform(0, 1)]),
                    "steer": rng.uniform(-1, 1),
                    "reverse": rng.random() < 0.5,
                }
            )
            trace.append((seg, rng.randint(1, 30)))
        run_both(trace)


@pytest.mark.parametrize("speed_kmh", [7.5, 7.5 - 1e-12, 2.0, math.nextafter(2.0, 0)])
def test_speed_thresholds_bit_exact(speed_kmh):
    vx = speed_kmh / 3.6
    run_both(
        [
            (
                {
                    "x": 285.6,
                    "y": -220.0,
                    "yaw": 90.0,
                    "vx": vx,
                    "vy": 0.0,
                    "vz": 0.0,
                    "gear": 1,
                    "throttle": 0.4,
                    "brake": 0.0,
                    "steer": 0.0,
                    "reverse": False,
                },
                30,
            )
        ]
    )
