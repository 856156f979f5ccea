"""Benchmark: time to load the packaged specs (target: default spec < 200 ms).

    python benchmarks/bench_spec.py [--json PATH] [--repeat N]

Prints a table and writes JSON (default: results/bench_spec.json).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import pss_spec


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", default="results/bench_spec.json")
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    rows = []
    for path in sorted(pss_spec.SPECS_DIR.glob("*.yaml")):
        pss_spec.load(path)  # warm caches (imports, unit tables)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            pss_spec.load(path)
            times.append(time.perf_counter() - t0)
        rows.append({"spec": path.name, "median_ms": 1e3 * statistics.median(times), "max_ms": 1e3 * max(times),
                     "target_ms": 200.0})
    t0 = time.perf_counter()
    import subprocess
    import sys

    cold = subprocess.run([sys.executable, "-c", "import time,pss_spec;t=time.perf_counter();"
                           "pss_spec.load(pss_spec.DEFAULT_SPEC);print(time.perf_counter()-t)"],
                          capture_output=True, text=True, check=True)
    rows.append({"spec": "pss.yaml (fresh process, first load)", "median_ms": 1e3 * float(cold.stdout),
                 "max_ms": 1e3 * float(cold.stdout), "target_ms": 200.0})
    print(f"{'spec':<40} {'median ms':>10} {'max ms':>8} {'target':>8}")
    for r in rows:
        print(f"{r['spec']:<40} {r['median_ms']:>10.1f} {r['max_ms']:>8.1f} {r['target_ms']:>8.0f}")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": "spec_load", "rows": rows}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
