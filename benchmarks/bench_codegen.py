"""Benchmark: the generated shields against hand-written baselines, side by side in one run.

    python benchmarks/bench_codegen.py [--json PATH] [--quick]

Baselines are written here only, as straightforwardly as the released supervisor
(``rule_based_control``: attribute counters and an if-chain), with the same interface as
the generated code (dict in, dict out; arrays in, arrays out) and the same input contract
(range / finiteness checks and the fail-safe command). The scalar baseline is also measured
without input checks (the released supervisor has none) for reference.

Targets (issue 3): scalar ratio generated/baseline time <= 1.0; batch >= 0.8x the numpy
baseline's shield-steps/s at n = 384 and >= 10 million shield-steps/s at n = 100 000.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np

# ---- hand-written baselines -----------------------------------------------------------------

RANGES = {
    "x": (-100000.0, 100000.0), "y": (-100000.0, 100000.0), "yaw": (-720.0, 720.0),
    "vx": (-200.0, 200.0), "vy": (-200.0, 200.0), "vz": (-200.0, 200.0),
    "x_goal": (-100000.0, 100000.0), "gear": (-1, 100), "throttle": (0.0, 1.0),
    "brake": (0.0, 1.0), "steer": (-1.0, 1.0),
}
FAILSAFE = {"throttle": 0.0, "brake": 1.0, "steer": 0.0, "reverse": False, "mode": "failsafe", "failsafe": True}


class HandScalar:
    """The released supervisor written by hand: attribute counters and an if-chain."""

    def __init__(self, check: bool = True) -> None:
        self.check = check
        self.stop_count = 0
        self.boost = False
        self.boot_step = 0
        self.stop_intent_step = 0
        self.stop_intent = False
        self.wait_step = 0
        self.near_edge_step = 0
        self.near_edge = False
        self.avoid_out_step = 0
        self.steer_set = 0.0
        self.forced_reverse = False
        self.forced_reverse_step = 0

    def step(self, inp: dict[str, Any]) -> dict[str, Any]:
        if self.check:
            for name, (lo, hi) in RANGES.items():
                v = inp[name]
                if not (lo <= v <= hi):
                    return dict(FAILSAFE)
            if inp["reverse"] not in (True, False):
                return dict(FAILSAFE)
        throttle, brake, steer, reverse = inp["throttle"], inp["brake"], inp["steer"], inp["reverse"]
        x, y, yaw, vy = inp["x"], inp["y"], inp["yaw"], inp["vy"]
        speed = 3.6 * math.sqrt(inp["vx"] ** 2 + vy**2 + inp["vz"] ** 2)
        mode = "z1"
        if inp["gear"] == 0:
            throttle = 0.5
            mode = "z3"
        if not reverse and speed >= 7.5:
            throttle = 0.0
            mode = "z2"
        if reverse and speed >= 7.5:
            throttle = 0.0
            mode = "z2"
        if not reverse and throttle < 1e-5 and brake < 1e-5 and speed < 2.0:  # noqa: SIM114 - as released
            self.stop_count += 1
        elif reverse and throttle < 0.11 and brake < 1e-5 and speed < 2.0:
            self.stop_count += 1
        else:
            self.stop_count = 0
        if self.stop_count > 21:
            self.boost = True
        if self.boost:
            throttle = 0.3
            mode = "z3"
            self.boot_step += 1
        if self.boot_step > 10 or brake > 1e-5:
            self.boot_step = 0
            self.boost = False
            self.stop_count = 0
        if abs(x - inp["x_goal"]) < 0.075 or ((abs(yaw) < 10 or abs(yaw) > 170) and self.stop_intent):
            self.stop_intent_step += 1
        else:
            if self.stop_intent_step > 0:
                self.stop_intent_step -= 1
            if self.stop_intent_step == 0:
                self.stop_intent = False
                self.wait_step = 0
        if self.stop_intent_step > 0:
            self.stop_intent = True
        if self.stop_intent:
            throttle, brake, steer, reverse = 0.0, 0.9, 0.0, True
            mode = "z4"
            self.wait_step += 1
        if self.wait_step > 21:
            self.stop_intent_step = 0
            self.stop_intent = False
            self.wait_step = 0
        if not reverse and y < -239.4 and vy < -0.01:
            self.near_edge_step += 1
        elif self.near_edge_step > 0:
            self.near_edge_step -= 1
        else:
            self.near_edge_step = 0
            self.near_edge = False
        if self.near_edge_step > 3:
            self.near_edge = True
        if self.near_edge:
            throttle, brake, reverse = 0.0, 0.3, True
            mode = "z5"
            self.avoid_out_step += 1
        if self.avoid_out_step > 4:
            self.avoid_out_step = 0
            self.steer_set = 0.7 if x < inp["x_goal"] else -0.7
            self.near_edge = False
            self.forced_reverse = True
        if self.forced_reverse:
            reverse, throttle, steer, brake = True, 0.3, self.steer_set, 0.0
            mode = "z6"
            self.forced_reverse_step += 1
        elif self.forced_reverse_step > 0:
            self.forced_reverse_step -= 1
        else:
            self.forced_reverse_step = 0
            self.forced_reverse = False
        if self.forced_reverse_step > 25:
            self.forced_reverse = False
            self.forced_reverse_step = 0
        return {"throttle": throttle, "brake": brake, "steer": steer, "reverse": reverse, "mode": mode,
                "failsafe": False}


class HandBatch:
    """The same supervisor written by hand in numpy (np.where per rule, mode as int8 indices)."""

    def __init__(self, n: int) -> None:
        self.n = n
        z = np.zeros(n, np.int64)
        f = np.zeros(n, bool)
        self.stop_count, self.boot_step, self.stop_intent_step = z.copy(), z.copy(), z.copy()
        self.wait_step, self.near_edge_step, self.avoid_out_step = z.copy(), z.copy(), z.copy()
        self.forced_reverse_step = z.copy()
        self.boost, self.stop_intent, self.near_edge, self.forced_reverse = f.copy(), f.copy(), f.copy(), f.copy()
        self.steer_set = np.zeros(n)

    def step(self, a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        ok = np.ones(self.n, bool)
        for name, (lo, hi) in RANGES.items():
            v = a[name]
            ok &= (v >= lo) & (v <= hi)
        ok &= a["gear"] == np.trunc(a["gear"])
        x, y, yaw, vx, vy, vz = a["x"], a["y"], a["yaw"], a["vx"], a["vy"], a["vz"]
        throttle, brake = a["throttle"].astype(float), a["brake"].astype(float)
        steer, reverse = a["steer"].astype(float), a["reverse"].astype(bool)
        speed = 3.6 * np.sqrt(vx * vx + vy * vy + vz * vz)
        ok &= np.isfinite(speed)
        mode = np.zeros(self.n, np.int8)
        g0 = a["gear"] == 0
        throttle = np.where(g0, 0.5, throttle)
        mode[g0] = 2
        lim = speed >= 7.5
        throttle = np.where(lim, 0.0, throttle)
        mode[lim] = 1
        stall = np.where(reverse, throttle < 0.11, throttle < 1e-5) & (brake < 1e-5) & (speed < 2.0)
        sc = np.where(stall, self.stop_count + 1, 0)
        boost = self.boost | (sc > 21)
        throttle = np.where(boost, 0.3, throttle)
        mode[boost] = 2
        bs = np.where(boost, self.boot_step + 1, self.boot_step)
        rel = (bs > 10) | (brake > 1e-5)
        bs = np.where(rel, 0, bs)
        boost = boost & ~rel
        sc = np.where(rel, 0, sc)
        c6 = (np.abs(x - a["x_goal"]) < 0.075) | (((np.abs(yaw) < 10) | (np.abs(yaw) > 170)) & self.stop_intent)
        sis = np.where(c6, self.stop_intent_step + 1, np.maximum(self.stop_intent_step - 1, 0))
        clear = ~c6 & (sis == 0)
        si = self.stop_intent & ~clear
        ws = np.where(clear, 0, self.wait_step)
        si = si | (sis > 0)
        throttle = np.where(si, 0.0, throttle)
        brake = np.where(si, 0.9, brake)
        steer = np.where(si, 0.0, steer)
        reverse = reverse | si
        mode[si] = 3
        ws = np.where(si, ws + 1, ws)
        to = ws > 21
        sis = np.where(to, 0, sis)
        si = si & ~to
        ws = np.where(to, 0, ws)
        u5 = ~reverse & (y < -239.4) & (vy < -0.01)
        nes = np.where(u5, self.near_edge_step + 1, np.maximum(self.near_edge_step - 1, 0))
        ne = self.near_edge & ~(~u5 & (self.near_edge_step <= 0))
        ne = ne | (nes > 3)
        throttle = np.where(ne, 0.0, throttle)
        brake = np.where(ne, 0.3, brake)
        reverse = reverse | ne
        mode[ne] = 4
        aos = np.where(ne, self.avoid_out_step + 1, self.avoid_out_step)
        sw = aos > 4
        aos = np.where(sw, 0, aos)
        ss = np.where(sw, np.where(x < a["x_goal"], 0.7, -0.7), self.steer_set)
        ne = ne & ~sw
        fr = self.forced_reverse | sw
        reverse = reverse | fr
        throttle = np.where(fr, 0.3, throttle)
        steer = np.where(fr, ss, steer)
        brake = np.where(fr, 0.0, brake)
        mode[fr] = 5
        frs = np.where(fr, self.forced_reverse_step + 1, np.maximum(self.forced_reverse_step - 1, 0))
        fr = fr & ~(~fr & (self.forced_reverse_step <= 0))
        tr = frs > 25
        fr = fr & ~tr
        frs = np.where(tr, 0, frs)
        bad = ~ok
        keep = lambda new, old: np.where(ok, new, old)  # noqa: E731 - hold the state on bad lanes
        self.stop_count, self.boost = keep(sc, self.stop_count), keep(boost, self.boost)
        self.boot_step = keep(bs, self.boot_step)
        self.stop_intent_step, self.stop_intent = keep(sis, self.stop_intent_step), keep(si, self.stop_intent)
        self.wait_step, self.near_edge_step = keep(ws, self.wait_step), keep(nes, self.near_edge_step)
        self.near_edge, self.avoid_out_step = keep(ne, self.near_edge), keep(aos, self.avoid_out_step)
        self.steer_set, self.forced_reverse = keep(ss, self.steer_set), keep(fr, self.forced_reverse)
        self.forced_reverse_step = keep(frs, self.forced_reverse_step)
        throttle = np.where(bad, 0.0, throttle)
        brake = np.where(bad, 1.0, brake)
        steer = np.where(bad, 0.0, steer)
        reverse = np.where(bad, False, reverse)
        mode[bad] = 6
        return {"throttle": throttle, "brake": brake, "steer": steer, "reverse": reverse, "mode": mode,
                "failsafe": bad}


# ---- workload ---------------------------------------------------------------------------------


def trace(ticks: int, seed: int = 0) -> list[dict[str, Any]]:
    """A parking-like trace that visits every mode (stall, boost, stop, edge, recovery)."""
    rng = np.random.default_rng(seed)
    out = []
    for t in range(ticks):
        phase = (t // 40) % 5
        out.append({
            "x": 280.0 + (0.02 if phase == 2 else float(rng.uniform(-3, 3))),
            "y": -245.0 if phase == 3 else float(rng.uniform(-235, -200)),
            "yaw": float(rng.choice([0.0, 90.0, -90.0, 178.0])),
            "vx": float(rng.uniform(0.0, 0.3)) if phase == 1 else float(rng.uniform(0.5, 3.0)),
            "vy": -0.5 if phase == 3 else float(rng.uniform(-0.3, 0.3)),
            "vz": 0.0, "x_goal": 280.0, "gear": int(rng.integers(0, 2)) if t % 50 == 0 else 1,
            "throttle": 0.0 if phase == 1 else float(rng.uniform(0, 1)),
            "brake": 0.0 if phase in (1, 3) else float(rng.choice([0.0, 0.2])),
            "steer": float(rng.uniform(-1, 1)), "reverse": bool(phase == 4 and t % 3 == 0),
        })
    return out


def best_of(fn: Callable[[], None], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_scalar(Shield: type, ticks: int, repeat: int) -> dict[str, float]:
    tr = trace(ticks)
    res = {}
    for label, make in (("generated", Shield), ("hand", lambda: HandScalar(True)),
                        ("hand_nocheck", lambda: HandScalar(False))):
        def run(make: Callable[[], Any] = make) -> None:
            sh = make()
            step = sh.step
            for inp in tr:
                step(inp)
        res[label] = best_of(run, repeat) / ticks * 1e6  # us per step
    return res


def lanes(n: int, ticks: int, seed: int = 1) -> list[dict[str, np.ndarray]]:
    base = trace(ticks, seed)
    rng = np.random.default_rng(seed)
    out = []
    for t in range(ticks):
        d = {}
        for k, v in base[t].items():
            if isinstance(v, bool):
                d[k] = rng.random(n) < (0.3 if v else 0.05)
            elif isinstance(v, int):
                d[k] = np.where(rng.random(n) < 0.02, 0, 1).astype(np.int64)
            else:
                d[k] = v + rng.normal(0, 0.05, n) * (0 if k in ("x_goal", "vz") else 1)
                if k in ("throttle", "brake"):
                    d[k] = np.clip(d[k], 0, 1)
                if k == "steer":
                    d[k] = np.clip(d[k], -1, 1)
        out.append(d)
    return out


def bench_batch(BatchShield: type, n: int, ticks: int, repeat: int) -> dict[str, float]:
    data = lanes(n, ticks)
    res = {}
    for label, cls in (("generated", BatchShield), ("hand", HandBatch)):
        def run(cls: type = cls) -> None:
            sh = cls(n)
            for d in data:
                sh.step(d)
        res[label] = n * ticks / best_of(run, repeat)  # shield-steps per second
    return res


def agree(Shield: type, BatchShield: type, ticks: int = 400, n: int = 64) -> dict[str, bool]:
    """Sanity: the hand-written baselines compute what the generated shields compute."""
    tr = trace(ticks)
    g, h = Shield(), HandScalar(True)
    scalar_ok = all(g.step(i) == h.step(i) for i in tr)
    data = lanes(n, ticks)
    gb, hb = BatchShield(n), HandBatch(n)
    batch_ok = True
    for d in data:
        a, b = gb.step(d), hb.step(d)
        batch_ok &= all(np.array_equal(a[k], b[k]) for k in a)
    return {"scalar": scalar_ok, "batch": bool(batch_ok)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", metavar="PATH", default="results/bench_codegen.json",
                    help="write the figures as JSON here (default results/bench_codegen.json)")
    ap.add_argument("--quick", action="store_true", help="fewer ticks and repeats (a smoke run)")
    args = ap.parse_args(argv)
    from pss_codegen.generated.pss import Shield
    from pss_codegen.generated.pss_batch import BatchShield

    q = args.quick
    same = agree(Shield, BatchShield)
    sc = bench_scalar(Shield, 2000 if q else 20000, 3 if q else 7)
    rows = [("scalar step (us)", "generated", sc["generated"], "hand", sc["hand"],
             sc["generated"] / sc["hand"], "<= 1.0")]
    rows.append(("scalar step (us)", "generated", sc["generated"], "hand, no input checks", sc["hand_nocheck"],
                 sc["generated"] / sc["hand_nocheck"], "(info)"))
    result: dict[str, Any] = {"python": platform.python_version(), "numpy": np.__version__,
                              "machine": platform.machine(), "scalar_us_per_step": sc}
    batch = {}
    for n, ticks in ((384, 100 if q else 600), (100_000, 5 if q else 30)):
        b = bench_batch(BatchShield, n, ticks, 3 if q else 5)
        batch[str(n)] = b
        target = ">= 0.8" if n == 384 else ">= 0.8 (info)"
        rows.append((f"batch n={n} (steps/s)", "generated", b["generated"], "hand numpy", b["hand"],
                     b["generated"] / b["hand"], target))
    result["batch_steps_per_s"] = batch
    result["baselines_agree_with_generated"] = same
    result["ratios"] = {
        "scalar_time_generated_over_hand": sc["generated"] / sc["hand"],
        "scalar_time_generated_over_hand_nocheck": sc["generated"] / sc["hand_nocheck"],
        "batch384_speed_generated_over_hand": batch["384"]["generated"] / batch["384"]["hand"],
        "batch100000_speed_generated_over_hand": batch["100000"]["generated"] / batch["100000"]["hand"],
    }
    result["targets_met"] = {
        "scalar_ratio_le_1": result["ratios"]["scalar_time_generated_over_hand"] <= 1.0,
        "batch384_ge_0.8x": result["ratios"]["batch384_speed_generated_over_hand"] >= 0.8,
        "batch100000_ge_10M": batch["100000"]["generated"] >= 10e6,
    }
    print(f"{'measure':<24} {'generated':>14} {'baseline':>14}  {'ratio':>6}  target   baseline")
    for what, _, g, bl, bv, ratio, target in rows:
        print(f"{what:<24} {g:>14,.2f} {bv:>14,.2f}  {ratio:>6.3f}  {target:<8} {bl}")
    print(f"batch n=100000 generated: {batch['100000']['generated'] / 1e6:.1f} M shield-steps/s (target >= 10 M)")
    print("baselines compute the same outputs as the generated code:", same)
    print("targets met:", ", ".join(f"{k}={v}" for k, v in result["targets_met"].items()))
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2, sort_keys=True)
            fh.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
