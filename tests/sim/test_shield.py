"""The shield path: runs only where the PSS runtimes import (skips with the reason)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.evaluate import EvalConfig, evaluate
from sim.expert import ExpertPolicy
from sim.judge import Outcome
from sim.shield import INPUT_NAMES, ShieldAdapter, ShieldUnavailable, spec_modes

# the expert plans with rsplan (to be declared in pyproject); skip loudly until it is
RSPLAN = pytest.importorskip("rsplan", reason="rsplan not installed: pip install rsplan")


def _adapter(n: int, backend: str = "auto") -> ShieldAdapter:
    try:
        return ShieldAdapter("default", n, backend)
    except ShieldUnavailable as exc:
        pytest.skip(f"shield runtime not available: {exc}")


def _inputs(n, **kw):
    base = {"x": 285.6, "y": -230.0, "yaw": 90.0, "vx": 0.0, "vy": 0.0, "vz": 0.0,
            "x_goal": 290.9, "gear": 0, "throttle": 0.0, "brake": 0.0, "steer": 0.0,
            "reverse": False}
    base.update(kw)
    return {k: np.full(n, v) for k, v in base.items()}


def test_gear_rule_and_speed_limit():
    sh = _adapter(2)
    cmd, mode, fs = sh.step(_inputs(2))
    assert cmd["throttle"].tolist() == [0.5, 0.5]  # R0: gear 0 -> throttle 0.5
    inp = _inputs(2, gear=1, throttle=0.4, vy=2.5)  # 9 km/h >= 7.5 km/h
    cmd, mode, fs = sh.step(inp)
    assert cmd["throttle"].tolist() == [0.0, 0.0]
    assert mode.shape == (2,) and not fs.any()


def test_backends_agree():
    try:
        a = ShieldAdapter("default", 3, "codegen")
    except ShieldUnavailable as exc:
        pytest.skip(f"pss_codegen not available: {exc}")
    b = _adapter(3, "interpreter")
    rng = np.random.default_rng(0)
    for _ in range(50):
        inp = _inputs(3, gear=1)
        inp["throttle"] = rng.uniform(0, 0.5, 3)
        inp["vy"] = rng.uniform(-3, 3, 3)
        inp["x"] = rng.uniform(289.0, 291.0, 3)
        ca, ma, _ = a.step(inp)
        cb, mb, _ = b.step(inp)
        assert ca.tolist() == cb.tolist()
        assert [a.modes[i] for i in ma] == [b.modes[i] for i in mb]


@pytest.mark.parametrize("reset", [True, False])
def test_expert_with_shield_parks(reset):
    _adapter(1)
    run = evaluate(ExpertPolicy, EvalConfig(rounds=1, tasks=3, poses=(0, 4), shield="default",
                                            reset_shield_per_attempt=reset, progress=False),
                   record_decisions=True)
    assert run.mode == ("batch" if reset else "sequential")
    assert all(r.outcome == Outcome.TARGET_SUCCESS for r in run.records)
    # the gear rule (R0, z3) fires on every attempt's first decision; its throttle 0.5 equals the
    # expert's own first command (the human grid's maximum), so it need not count as an override
    z3 = spec_modes("default").index("z3")
    firsts = [res.decisions[0]["mode"] for res in run.results]
    assert all((m == z3).all() for m in firsts)


@pytest.mark.parametrize("backend", ["codegen", "interpreter"])
def test_inputs_and_modes_come_from_the_spec(backend, tmp_path):
    import pss_spec

    spec = pss_spec.load(pss_spec.DEFAULT_SPEC)
    sh = ShieldAdapter("default", 2, backend)
    assert sh.modes == tuple(spec.modes) and sh.inputs == tuple(i.name for i in spec.inputs)
    # a spec input the simulator does not provide is refused when the adapter is built
    extra = "  wheel_speed: {type: real, unit: m/s, range: [0, 40], description: not simulated}\n"
    text = pss_spec.DEFAULT_SPEC.read_text().replace("\ninputs:\n", "\ninputs:\n" + extra, 1)
    path = tmp_path / "extra_input.yaml"
    path.write_text(text)
    assert "wheel_speed" in [i.name for i in pss_spec.load(path).inputs]
    with pytest.raises(ShieldUnavailable, match="wheel_speed"):
        ShieldAdapter(str(path), 2, backend)
    assert "wheel_speed" not in INPUT_NAMES
