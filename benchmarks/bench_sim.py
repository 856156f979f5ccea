"""Benchmark of the batch simulator (`python benchmarks/bench_sim.py [--out FILE]`).

Measures, in one run on this machine:
  * vehicle-steps/s of the 384-lane batch loop: physics, SAT collision against the lot, judge,
    with and without the shield (lanes held stopped in forward gear, so all reach frame 901);
  * wall time of the 384-attempt expert evaluation (`--shield none`), cold plan cache;
  * highway-env `parking-v0` per-vehicle-step throughput (skipped with a message when the
    package is not installed: `pip install highway-env`).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from sim.batch import BatchWorld
from sim.evaluate import EvalConfig, evaluate
from sim.expert import ExpertPolicy
from sim.judge import Outcome
from sim.protocol import protocol
from sim.runner import run_batch
from sim.shield import ShieldAdapter, ShieldUnavailable
from sim.vehicle import new_commands
from sim.world import load_lot


class Idle:
    """Brakes with steer sweeping: every lane stays alive until the timeout."""

    def reset(self, world, lanes):
        pass

    def act(self, obs, lanes):
        c = new_commands(len(lanes))
        c["brake"] = 0.2
        c["steer"] = np.sin(obs.step / 10.0)
        return c


def bench_batch(shield_spec: str | None) -> dict:
    lot = load_lot()
    world = BatchWorld.build(lot, protocol(lot, rounds=4))
    shield = None
    backend = "none"
    if shield_spec is not None:
        try:
            shield = ShieldAdapter(shield_spec, world.n)
            backend = shield.backend
        except ShieldUnavailable as exc:
            return {"skipped": str(exc)}
    t0 = time.perf_counter()
    res = run_batch(world, Idle(), shield)
    wall = time.perf_counter() - t0
    steps = int(res.judge.frames.sum())
    assert np.all(res.judge.outcome == Outcome.TIMEOUT)
    return {"lanes": world.n, "vehicle_steps": steps, "wall_s": round(wall, 3),
            "vehicle_steps_per_s": round(steps / wall, 1), "shield_backend": backend}


def bench_expert() -> dict:
    from sim import expert

    expert._PLAN_CACHE.clear()
    t0 = time.perf_counter()
    run = evaluate(ExpertPolicy, EvalConfig(rounds=4, progress=False))
    wall = time.perf_counter() - t0
    oc = np.array([r.outcome for r in run.records])
    return {"attempts": len(oc), "wall_s": round(wall, 3),
            "TSR": round(100.0 * float(np.mean(oc == Outcome.TARGET_SUCCESS)), 2),
            "CR": round(100.0 * float(np.mean(oc == Outcome.COLLISION)), 2)}


def bench_highway(steps: int = 2000) -> dict:
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401
    except ImportError as exc:
        return {"skipped": f"highway-env not installed ({exc}); pip install highway-env"}
    env = gym.make("parking-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    n = 0
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        n += 1
        if term or trunc:
            env.reset()
    wall = time.perf_counter() - t0
    cfg = env.unwrapped.config
    sub = int(cfg["simulation_frequency"] // cfg["policy_frequency"])
    env.close()
    # one env step advances the ego `sub` simulation frames: count those as vehicle-steps
    return {"env_steps": n, "sim_frames_per_env_step": sub, "wall_s": round(wall, 3),
            "vehicle_steps_per_s": round(n * sub / wall, 1),
            "env_steps_per_s": round(n / wall, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="results/bench_sim.json")
    ap.add_argument("--shield", default="default", help="spec for the shielded run, or none")
    args = ap.parse_args()
    res = {"machine": {"python": platform.python_version(), "cpu": platform.processor(),
                       "machine": platform.machine()},
           "batch_no_shield": bench_batch(None),
           "batch_shield": bench_batch(None if args.shield == "none" else args.shield),
           "expert_eval_384": bench_expert(),
           "highway_env_parking_v0": bench_highway()}
    ours = res["batch_shield"].get("vehicle_steps_per_s") or res["batch_no_shield"][
        "vehicle_steps_per_s"]
    hw = res["highway_env_parking_v0"].get("vehicle_steps_per_s")
    if hw:
        res["speedup_vs_highway_env"] = {
            "no_shield": round(res["batch_no_shield"]["vehicle_steps_per_s"] / hw, 1),
            "with_shield": round(ours / hw, 1)}
    print(f"{'measurement':44s} {'value':>16s}")
    rows = [("batch sim, no shield [vehicle-steps/s]", res["batch_no_shield"].get(
                "vehicle_steps_per_s")),
            (f"batch sim, shield ({res['batch_shield'].get('shield_backend', 'skipped')}) "
             "[veh-steps/s]", res["batch_shield"].get("vehicle_steps_per_s")),
            ("expert eval 384 attempts [s]", res["expert_eval_384"]["wall_s"]),
            ("expert TSR / CR [%]", f"{res['expert_eval_384']['TSR']} / "
             f"{res['expert_eval_384']['CR']}"),
            ("highway-env parking-v0 [vehicle-steps/s]", hw or "skipped"),
            ("speed-up vs highway-env (no shield / shield)",
             " / ".join(str(v) for v in res.get("speedup_vs_highway_env", {}).values())
             or "n/a")]
    for name, val in rows:
        print(f"{name:44s} {val!s:>16s}")
    if "skipped" in res["highway_env_parking_v0"]:
        print("highway-env column skipped:", res["highway_env_parking_v0"]["skipped"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
