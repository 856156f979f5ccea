"""The Ray executor (optional extra) gives the same numbers as the local one (slow profile)."""

from __future__ import annotations

import pytest

from pss_eval.configs import select, standard_configs
from pss_eval.executor import LocalExecutor, RayExecutor
from pss_eval.study import StudyPlan, run_study

pytestmark = pytest.mark.slow


def test_tiny_sweep_on_local_ray_matches_local_processes():
    pytest.importorskip("ray", reason="ray is not installed: pip install 'pss-toolkit[ray]'")
    plan = StudyPlan(tuple(select(standard_configs(), ["policy", "pss", "vlimit_5.0"])), "expert", rounds=2,
                     tasks=1, poses=(0, 4))
    results = {}
    for name, make in (("local", lambda: LocalExecutor(2)), ("ray", lambda: RayExecutor("local"))):
        ex = make()
        try:
            results[name] = run_study(plan, ex, progress=False)
        finally:
            ex.close()
    assert results["ray"].executor.startswith("ray")
    for cfg in ("policy", "pss", "vlimit_5.0"):
        a = [(r.round, r.slot, r.pose, r.outcome, r.time_s, r.x, r.y, r.yaw, r.overrides)
             for r in results["local"].runs[cfg].records]
        b = [(r.round, r.slot, r.pose, r.outcome, r.time_s, r.x, r.y, r.yaw, r.overrides)
             for r in results["ray"].runs[cfg].records]
        assert a == b and len(a) == 4
    ia = results["local"].runs["vlimit_5.0"].interference.summary()
    ib = results["ray"].runs["vlimit_5.0"].interference.summary()
    assert ia["per_mode"] == ib["per_mode"] and ia["per_mode"]["z2"]["decisions"] > 0
