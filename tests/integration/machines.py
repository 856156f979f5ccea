"""Running a stateful machine of the property suite once per session, whatever the test order.

A machine's fast-profile run is shared by its own test and by the coverage test
(``test_stateful_coverage.py``): :func:`run_once` runs it the first time either asks and hands
both the same record (its coverage, or the failure it raised), so neither depends on the other
having run first (``PSS_TEST_ORDER=reverse``) and the run is not paid twice.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from hypothesis import HealthCheck, settings
from hypothesis.stateful import RuleBasedStateMachine, run_state_machine_as_test

from tests.integration.closed_loop import SESSION, Coverage

#: thorough profile: ``PSS_PROPERTY_PROFILE=thorough`` scales the slow tests' budgets by this factor
THOROUGH_SCALE = int(os.environ.get("PSS_PROPERTY_SCALE", "1"))


def fast_settings(max_examples: int, steps: int) -> settings:
    """The CI profile of a machine: derandomized and without a database, whatever profile the
    conftest loaded, so a run draws the same examples alone, after other modules or reversed."""
    return settings(max_examples=max_examples, stateful_step_count=steps, derandomize=True, database=None,
                    deadline=None, print_blob=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.data_too_large])


def thorough_settings(max_examples: int, steps: int) -> settings:
    """The thorough profile: more examples and longer runs; derandomization follows the loaded
    Hypothesis profile (``ci``: reproducible, ``dev``: new examples each run)."""
    return settings(max_examples=max_examples * THOROUGH_SCALE, stateful_step_count=steps, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.data_too_large])


@dataclass
class RunRecord:
    coverage: Coverage = field(default_factory=Coverage)
    error: BaseException | None = None
    examples: int = 0
    seconds: float = 0.0

    def reraise(self) -> None:
        if self.error is not None:
            raise self.error


_RUNS: dict[str, RunRecord] = {}


def run_machine(machine: type[RuleBasedStateMachine], cfg: settings, spec_key: str, driver: str) -> RunRecord:
    """Run `machine` under `cfg`; its per-example coverage goes to the record and to ``SESSION``."""
    rec = RunRecord()
    machine.history = rec.coverage  # type: ignore[attr-defined]
    machine.examples = 0  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    try:
        run_state_machine_as_test(machine, settings=cfg)
    except BaseException as exc:  # kept, re-raised by every test that asks for this run
        rec.error = exc
    rec.seconds = time.perf_counter() - t0
    rec.examples = machine.examples  # type: ignore[attr-defined]
    SESSION.setdefault((spec_key, driver), Coverage()).merge(rec.coverage)
    return rec


def run_once(key: str, make: Callable[[], RunRecord]) -> RunRecord:
    if key not in _RUNS:
        _RUNS[key] = make()
    return _RUNS[key]
