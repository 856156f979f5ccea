"""pss_check.limits holds every checker limit: the entry points take their defaults from it, and
no other module of pss_check writes a state budget as a literal default."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pytest

from pss_check import check, cli, compose, diff, limits, reach, robustness, sources
from pss_check.engine import exact, explore, solver


@pytest.mark.parametrize(("func", "param", "value"), [
    (check.run_check, "max_states", limits.RUN_CHECK_MAX_STATES),
    (check.run_check, "timeout_ms", limits.TIMEOUT_MS),
    (check.run_check, "exact_max_states", limits.EXACT_MAX_STATES),
    (exact.ExactGraph, "max_states", limits.EXACT_MAX_STATES),
    (exact.ExactGraph, "max_bytes", limits.EXACT_MAX_BYTES),
    (exact.state_budget, "max_states", limits.EXACT_MAX_STATES),
    (exact.state_budget, "max_bytes", limits.EXACT_MAX_BYTES),
    (explore.explore, "max_states", limits.EXPLORE_MAX_STATES),
    (explore.explore, "chunk_rows", limits.CHUNK_ROWS),
    (explore.explore, "max_cap", limits.MAX_CAP),
    (compose.compositional, "max_states", limits.COMPONENT_MAX_STATES),
    (compose.compositional, "max_product", limits.COMPOSITIONAL_MAX_PRODUCT),
    (compose.response_check, "max_states", limits.CONE_MAX_STATES),
    (compose.response_check, "max_alts", limits.FREE_MAX_ALTS),
    (reach.closed_cone, "max_states", limits.CONE_MAX_STATES),
    (reach.free_cone, "max_states", limits.CONE_MAX_STATES),
    (reach.calming_class, "max_classes", limits.LIVENESS_MAX_CLASSES),
    (sources.CompositionalSource, "max_classes", limits.LIVENESS_MAX_CLASSES),
    (robustness.analyse, "max_states", limits.CLI_MAX_STATES),
    (robustness.analyse, "timeout_ms", limits.TIMEOUT_MS),
    (diff.diff_specs, "max_states", limits.DIFF_MAX_STATES),
    (diff.diff_specs, "max_depth", limits.DIFF_MAX_DEPTH),
    (solver.enumerate_classes, "limit", limits.ENUMERATE_MAX_CLASSES),
], ids=lambda x: getattr(x, "__qualname__", str(x)))
def test_defaults_come_from_limits(func, param, value) -> None:
    assert inspect.signature(func).parameters[param].default == value


def test_the_cli_defaults(capsys) -> None:
    """pss-check's --max-states is CLI_MAX_STATES (the budget of its baselines and goldens)."""
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default {limits.CLI_MAX_STATES})" in text and f"(default {limits.TIMEOUT_MS})" in text
    assert f"(default {limits.EXACT_MAX_STATES}," in text
    assert solver.timeout_ms_default == limits.TIMEOUT_MS


def test_no_literal_budget_outside_limits() -> None:
    root = Path(limits.__file__).parent
    pat = re.compile(r"\b(max_states|max_product|max_alts|max_cap|chunk_rows|max_classes|timeout_ms|max_depth)"
                     r"\s*(:\s*int\s*)?=\s*[0-9]")
    bad = [f"{p.relative_to(root)}:{i}" for p in sorted(root.rglob("*.py")) if p.name != "limits.py"
           for i, line in enumerate(p.read_text().splitlines(), 1) if pat.search(line)]
    assert bad == []
