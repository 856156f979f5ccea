"""interpreter == generated scalar == generated batch, tick for tick (Hypothesis)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import pss_spec
from tests.pss_codegen.diffrun import built, run_lanes
from tests.strategies import discrete_states, input_traces, spec_texts

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))

PACKAGED = [pytest.param(pss_spec.DEFAULT_SPEC, id="default"),
            pytest.param(pss_spec.PAPER_SPEC, id="paper")]


def packaged(path: Path) -> tuple[pss_spec.Spec, object]:
    if not Path(path).exists():
        pytest.skip(f"{path} not written yet")
    return built(Path(path).read_text(encoding="utf-8"))


@pytest.mark.parametrize("path", PACKAGED)
def test_packaged_specs_agree(path: Path) -> None:
    spec, mod = packaged(path)

    @SETTINGS
    @given(st.data())
    def check(data: st.DataObject) -> None:
        traces = data.draw(st.lists(input_traces(spec), min_size=1, max_size=4))
        run_lanes(spec, mod, traces, branch_free=data.draw(st.booleans()))

    check()


@pytest.mark.parametrize("path", PACKAGED)
def test_packaged_specs_agree_from_any_state(path: Path) -> None:
    """The checker restores arbitrary states: the three runtimes agree from there too."""
    spec, mod = packaged(path)

    @SETTINGS
    @given(st.data())
    def check(data: st.DataObject) -> None:
        n = data.draw(st.integers(1, 4))
        traces = [data.draw(input_traces(spec, max_segments=3)) for _ in range(n)]
        states = [data.draw(discrete_states(spec)) for _ in range(n)]
        run_lanes(spec, mod, traces, states=states, branch_free=data.draw(st.booleans()))

    check()


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_random_specs_agree(data: st.DataObject) -> None:
    spec, mod = built(data.draw(spec_texts()))
    traces = data.draw(st.lists(input_traces(spec, max_segments=5), min_size=1, max_size=3))
    run_lanes(spec, mod, traces, branch_free=data.draw(st.booleans()))


def test_long_dwell_reaches_every_mode_of_the_default_spec() -> None:
    """The trace strategy is strong enough: over a fixed seed, every mode shows up."""
    spec, mod = packaged(pss_spec.DEFAULT_SPEC)
    seen: set[str] = set()

    # A fixed seed, not derandomize: derandomized generation walks the choice tree from its
    # simplest end and never builds the long conjunctive dwells z5 needs. The seed fixes the
    # draws; the conftest fixes Hypothesis's constant pool, so the run is the same whatever
    # other test modules were loaded first.
    @seed(20261215)
    @settings(max_examples=400, deadline=None, database=None, derandomize=False,
              suppress_health_check=list(HealthCheck))
    @given(input_traces(spec, invalid=True))
    def collect(trace: list[dict[str, object]]) -> None:
        sh = mod.Shield()
        for tick in trace:
            seen.add(sh.step(tick)["mode"])

    collect()
    assert set(spec.modes) <= seen, f"modes never reached: {set(spec.modes) - seen}"
