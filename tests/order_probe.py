"""A probe for tests/test_order_independence.py, collected only when named on the command line:
a seeded Hypothesis test that writes every example it draws to $PSS_PROBE_OUT."""

from __future__ import annotations

import json
import os

from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import pss_spec
from tests.strategies import input_traces

SPEC = pss_spec.load(pss_spec.DEFAULT_SPEC)


@seed(7)
@settings(max_examples=30, deadline=None, database=None, derandomize=False,
          suppress_health_check=list(HealthCheck))
@given(input_traces(SPEC, max_segments=3), st.floats(-1e3, 1e3), st.integers(-10**6, 10**6))
def test_probe_draws(trace: list[dict[str, object]], f: float, i: int) -> None:
    with open(os.environ["PSS_PROBE_OUT"], "a", encoding="utf-8") as fh:
        fh.write(json.dumps([trace, f, i], default=repr) + "\n")
    assert isinstance(trace, list)
