"""Benchmark: the Transformer policy's decision latency and closed-loop evaluation time.

    python benchmarks/bench_policy.py [--json PATH] [--repeat N] [--threads 2] [--no-e2e] [--closed-loop]
                                      [--against REV]

Rows (median over --repeat after a warm-up, torch on --threads CPU threads):
* AIT — the paper's average inference time: wall time of one ``predict`` at batch 1 (bev_small);
  target <= 10 ms;
* bev_small per-sample time at batch 384 (one decision tick of the whole protocol); target <= 1 ms;
  both for ``policy.inference.FastPredictor`` (what the simulator runs) and the training module's
  ``ParkingModel.predict``, interleaved in one run, with their ratio;
* the whole decision at batch 384 as the simulator runs it (raster rendering + predict +
  tracking), per sample;
* e2e_parking forward at batch 1 (4 cameras, for reference; not a target);
* with --closed-loop: the 384-attempt protocol without shield, wall time; target <= 300 s;
* with --against REV (a git revision): ``FastPredictor`` of ``policy/inference.py`` as it was at
  REV, interleaved with today's in 8 alternating pairs per batch size, the same tokens asserted;
  the best of each and the median of the pairwise ratios (this machine is shared: a single ratio
  can be off by 10 %).
Prints a table and writes JSON (default: results/bench_policy.json).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import torch


def _median_s(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _small_batch(b: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {"raster": (torch.rand(b, 2, 64, 64, generator=g) < 0.2).float(),
            "target_point": torch.randn(b, 3, generator=g) * 4, "ego_motion": torch.randn(b, 1, 3, generator=g),
            "target_noise": torch.randint(-4, 5, (b, 2), generator=g)}


def _inference_at(rev: str):
    """``policy/inference.py`` as it was at git revision ``rev``, imported as its own module."""
    import importlib.util
    import subprocess
    import sys
    import tempfile

    src = subprocess.run(["git", "show", f"{rev}:policy/inference.py"], check=True, capture_output=True,
                         text=True, cwd=Path(__file__).resolve().parents[1]).stdout
    path = Path(tempfile.mkdtemp()) / "inference_at_rev.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("inference_at_rev", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["inference_at_rev"] = mod
    spec.loader.exec_module(mod)
    return mod


def _against(model, fast, rev: str, repeat: int) -> list[dict]:
    old = _inference_at(rev).FastPredictor(model)
    rows = []
    for b in (1, 384):
        d = _small_batch(b)
        assert torch.equal(old.predict(d)[0], fast.predict(d)[0]), f"tokens differ from {rev}'s"
        reps = 4 * repeat if b == 1 else max(3, repeat // 3)
        t_old, t_new = [], []
        for _ in range(8):
            t_old.append(_median_s(lambda d=d: old.predict(d), reps))
            t_new.append(_median_s(lambda d=d: fast.predict(d), reps))
        rows.append({"row": f"FastPredictor at {rev}, batch {b}, per sample", "value_ms": 1e3 * min(t_old) / b,
                     "target_ms": None})
        rows.append({"row": f"  this FastPredictor / {rev}'s at batch {b} (median of 8 pairs)", "value_ms": None,
                     "ratio": statistics.median(n / o for n, o in zip(t_new, t_old, strict=True)), "target_ms": None})
    return rows


def main() -> None:
    warnings.filterwarnings("ignore")
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", default="results/bench_policy.json")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-e2e", action="store_true", help="skip the camera model")
    ap.add_argument("--closed-loop", action="store_true", help="also time the 384-attempt protocol")
    ap.add_argument("--against", metavar="REV", help="also time FastPredictor as it was at this git revision")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from policy.sim_policy import load_model

    model = load_model()
    rows = []
    from policy.inference import FastPredictor

    fast = FastPredictor(model)
    for b, target in ((1, 10.0), (384, 1.0)):
        d = _small_batch(b)
        reps = args.repeat if b == 1 else max(3, args.repeat // 3)
        # interleaved, so both paths see the same machine load; the fast path is what the
        # simulator runs (policy.sim_policy.TransformerPolicy(fast=True), the default)
        t_fast, t_eager = [], []
        for _ in range(2):
            t_fast.append(_median_s(lambda d=d: fast.predict(d), reps))
            t_eager.append(_median_s(lambda d=d: model.predict(d), reps))
        tf, te = min(t_fast), min(t_eager)
        label = "AIT: bev_small predict, batch 1" if b == 1 else "bev_small predict, batch 384, per sample"
        rows.append({"row": f"{label} (FastPredictor)", "value_ms": 1e3 * tf / b, "target_ms": target})
        rows.append({"row": f"{label} (ParkingModel.predict)", "value_ms": 1e3 * te / b, "target_ms": None})
        rows.append({"row": f"  ParkingModel.predict / FastPredictor at batch {b}", "value_ms": None,
                     "ratio": te / tf, "target_ms": None})

    if args.against:
        rows += _against(model, fast, args.against, args.repeat)

    from policy.sim_policy import TransformerPolicy
    from sim.batch import BatchWorld
    from sim.protocol import protocol
    from sim.runner import _observe
    from sim.vehicle import VehicleParams, new_states
    from sim.world import load_lot

    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    world = BatchWorld.build(lot, protocol(lot, 4))
    st = new_states(world.n)
    st["x"], st["y"], st["yaw"] = world.start[:, 0], world.start[:, 1], world.start[:, 2]
    obs = _observe(st, VehicleParams(), world, 30)
    pol = TransformerPolicy(model, seed=0, threads=args.threads)
    lanes = np.arange(world.n)
    pol.reset(world, lanes)
    tdec = _median_s(lambda: pol.act(obs, lanes), max(3, args.repeat // 3))
    rows.append({"row": "decision (raster + predict + tracking), batch 384, per sample",
                 "value_ms": 1e3 * tdec / 384, "target_ms": None})
    if not args.no_e2e:
        from policy import build_model
        from policy.camera import default_extrinsics, default_intrinsics

        e2e = build_model("e2e_parking").eval()
        de = {"image": torch.randn(1, 4, 3, 256, 256), "intrinsics": default_intrinsics()[None],
              "extrinsics": default_extrinsics()[None], "target_point": torch.tensor([[3.0, -2.0, 90.0]]),
              "ego_motion": torch.zeros(1, 1, 3)}
        te = _median_s(lambda: e2e.predict(de), max(2, args.repeat // 5))
        rows.append({"row": "e2e_parking predict, batch 1 (reference)", "value_ms": 1e3 * te, "target_ms": None})
    if args.closed_loop:
        from policy.sim_policy import make_policy
        from sim.evaluate import EvalConfig, evaluate

        t0 = time.perf_counter()
        run = evaluate(lambda: make_policy(seed=0), EvalConfig(rounds=4, shield=None, progress=True))
        rows.append({"row": f"closed loop, {len(run.records)} attempts, no shield", "value_ms":
                     1e3 * (time.perf_counter() - t0), "target_ms": 300_000.0})
    print(f"{'row':<66} {'ms':>10} {'target':>8}")
    for r in rows:
        tgt = "" if r["target_ms"] is None else f"{r['target_ms']:.0f}"
        val = f"{r['ratio']:>9.2f}x" if r.get("ratio") is not None else f"{r['value_ms']:>10.3f}"
        print(f"{r['row']:<66} {val} {tgt:>8}")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "policy", "threads": args.threads, "rows": rows}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
