"""Coverage of the stateful property suite: operational states and mode edges visited vs reachable.

The reachable ones come from pss-check's exact exploration (``pss_check.check.run_check`` with
the ``reach`` analysis: the "entered" finding and the ``mode_transitions`` table of its JSON
stats). The visited ones are counted over every decision of the fast-profile machine runs
(``test_stateful_shield.py``, and ``test_stateful_policy.py`` when the policy's weights exist),
which run once per session whichever test asks first. The test fails below 100 % of the
reachable operational states z1-z6, or when a property was never exercised (no forward approach
to the edge, no completed stop hold, no completed recovery, no fail-safe decision).

``PSS_COVERAGE_JSON=FILE`` also writes the numbers as JSON; the terminal summary prints them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.integration.closed_loop import OPERATIONAL, Bounds, Coverage, coverage_data, coverage_text, reachable

pytest.importorskip("rsplan", reason="the adversarial machine's expert rule needs rsplan")

from tests.integration.test_stateful_shield import adversarial_run

#: events showing each monitored property was exercised, per spec (pss.yaml's stop hold is a
#: documented violation, so completing one is not required there)
EXERCISED = {
    "fixed": ("forward approach", "recovery completed", "stop hold checked", "failsafe"),
    "released": ("forward approach", "recovery completed", "stop hold", "failsafe"),
}


def _policy_coverage(spec_key: str) -> Coverage | None:
    try:
        from tests.integration import test_stateful_policy as tp
    except (ImportError, pytest.skip.Exception):
        return None
    if spec_key != "fixed" or not tp.CHECKPOINT.is_file():
        return None
    return tp.policy_run(spec_key).coverage


@pytest.mark.parametrize("spec_key", ["fixed", "released"])
def test_the_suite_visits_every_reachable_operational_state(spec_key: str) -> None:
    reach = reachable(spec_key)
    # pss-check: every operational state z1-z6 is entered (README, "Reachability")
    assert reach.states == set(OPERATIONAL)
    cov = Coverage()
    cov.merge(adversarial_run(spec_key).coverage)
    pol = _policy_coverage(spec_key)
    if pol is not None:
        cov.merge(pol)
    data = coverage_data(cov, reach)
    report = coverage_text(f"{spec_key} (adversarial{' + policy' if pol is not None else ''})", data)
    print(report)
    if os.environ.get("PSS_COVERAGE_JSON"):
        out = Path(os.environ["PSS_COVERAGE_JSON"])
        old = json.loads(out.read_text()) if out.is_file() else {}
        out.write_text(json.dumps({**old, spec_key: data}, indent=2))
    assert data["states_coverage"] == 1.0, report
    for ev in EXERCISED[spec_key]:
        assert cov.events[ev] > 0, f"never exercised: {ev}\n{report}"
    # a valid nominal command never sends the shield into its fail-safe
    assert cov.events["failsafe on a valid command"] == 0, report
    # every mode edge the simulator shows is in pss-check's graph, or leaves a mode that takes
    # longer to leave than the exact search is deep: z6 after a recovery (T_recover + 1 ticks) or
    # z4 after a full stop hold (T_stop + 1 ticks)
    b = Bounds.of(spec_key)
    late = {"z4": b.t_stop + 1, "z6": b.t_recover + 1}
    for e in data["edges_beyond_exact_search"]:
        a = e.split("->")[0]
        assert a in late and late[a] >= reach.depth, f"{e} is not in pss-check's graph\n{report}"
