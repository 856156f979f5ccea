"""The stateful property suite's coverage, printed at the end of a run that exercised it."""

from __future__ import annotations

from typing import Any

from tests.integration import closed_loop


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if not closed_loop.SESSION:
        return
    terminalreporter.section("stateful property suite: modes and mode edges visited")
    for (spec_key, driver), cov in sorted(closed_loop.SESSION.items()):
        # reachable sets only where the coverage test computed them (no exploration at exit)
        reach = closed_loop._REACHABLE.get(spec_key)
        d = closed_loop.coverage_data(cov, reach)
        terminalreporter.write_line(closed_loop.coverage_text(f"{spec_key}, {driver}", d))
