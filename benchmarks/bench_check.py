"""SPIN vs pss-check's exploration on the same model, side by side in one run.

    python benchmarks/bench_check.py [--spec pss.yaml] [--spin-timeout 600] [--json results/bench_check.json]

For the spec: pss-check's abstraction and exploration (``explore``), then the Promela export
with the caps the exploration used (so both explore the same finite graph), ``spin -o2 -a``,
``gcc -O2 -DSAFETY -DNOREDUCE -DMEMLIM=...`` and ``pan -A -m...`` (assertions ignored: a pure
state count). Prints states, transitions, time and memory of both and the ratios, and the full
``pss-check --timings`` run; writes JSON. A step that exceeds ``--spin-timeout`` is reported as
``timeout``, not waited for.

Transitions are not the same quantity: SPIN takes every (state, input class) pair (+1, the
initial state); pss-check's exploration groups the classes that have the same effect in a
state (per-state class reduction) and counts one edge per group.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pss_check.explore import explore  # noqa: E402
from pss_check.export_promela import build_model, export_promela, property_exprs  # noqa: E402
from pss_spec import load  # noqa: E402

SPECS = ROOT / "pss_spec" / "specs"


def resolve_spec(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    if (SPECS / name).exists():
        return SPECS / name
    raise SystemExit(f"bench_check: no spec {name!r} (path, or a name in {SPECS})")


def _run(cmd: list[str], cwd: Path, timeout: float) -> tuple[str, float, int | None]:
    """(output, seconds, returncode or None on timeout); ``ru_maxrss`` is read by the caller.

    On timeout the process gets SIGINT first (pan then prints its statistics so far), then
    SIGKILL if it does not exit within 30 s.
    """
    t = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGINT)
        try:
            out, _ = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
        return out or "", time.perf_counter() - t, None
    return out or "", time.perf_counter() - t, p.returncode


def parse_pan(out: str) -> dict[str, Any]:
    """states/transitions/memory/time from pan's report."""
    def num(pat: str) -> float | None:
        m = re.search(pat, out)
        return float(m.group(1)) if m else None
    return {
        "states": num(r"([\d.e+]+) states, stored"),
        "matched": num(r"([\d.e+]+) states, matched"),
        "transitions": num(r"([\d.e+]+) transitions \(= stored\+matched\)"),
        "atomic_steps": num(r"([\d.e+]+) atomic steps"),
        "state_vector_bytes": num(r"State-vector (\d+) byte"),
        "memory_mb": num(r"([\d.]+)\s+total actual memory usage"),
        "pan_seconds": num(r"pan: elapsed time ([\d.e+-]+) seconds"),
        "errors": num(r"errors: (\d+)"),
        "depth_exceeded": "max search depth too small" in out,
        "out_of_memory": "out of memory" in out.lower(),
    }


def run_spin(pml: str, workdir: Path, timeout: float, memlim_mb: int, depth: int,
             hash_bits: int = 24) -> dict[str, Any]:
    res: dict[str, Any] = {"status": "ok"}
    (workdir / "model.pml").write_text(pml)
    deadline = time.perf_counter() + timeout

    def left() -> float:
        return max(1.0, deadline - time.perf_counter())

    out, s_gen, rc = _run(["spin", "-o2", "-a", "model.pml"], workdir, left())
    res["spin_a_seconds"] = round(s_gen, 3)
    if rc is None:
        return {**res, "status": "timeout", "stage": "spin -a"}
    if rc != 0:
        return {**res, "status": "error", "stage": "spin -a", "output": out[-2000:]}
    cc = ["gcc", "-O2", "-DSAFETY", "-DNOREDUCE", f"-DMEMLIM={memlim_mb}", "-o", "pan", "pan.c"]
    out, s_cc, rc = _run(cc, workdir, left())
    res["gcc_seconds"] = round(s_cc, 3)
    res["gcc"] = " ".join(cc)
    if rc is None:
        return {**res, "status": "timeout", "stage": "gcc"}
    if rc != 0:
        return {**res, "status": "error", "stage": "gcc", "output": out[-2000:]}
    pan = ["./pan", "-A", f"-m{depth}", f"-w{hash_bits}"]
    out, s_pan, rc = _run(pan, workdir, left())
    res["pan"] = " ".join(pan)
    res["pan_wall_seconds"] = round(s_pan, 3)
    res.update(parse_pan(out))
    if rc is None:  # interrupted: the statistics are those reached so far
        return {**res, "status": "timeout (partial: interrupted)", "stage": "pan"}
    if res["depth_exceeded"]:
        res["status"] = "depth-limit"
    elif res["out_of_memory"]:
        res["status"] = "out-of-memory"
    elif res["states"] is None:
        res["status"] = "error"
        res["output"] = out[-2000:]
    return res


def run_pss_check_cli(spec: Path, timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "pss_check.cli", str(spec), "--timings"]
    out, secs, rc = _run(cmd, ROOT, timeout)
    timings = {}
    for m in re.finditer(r"^\s*time ([\w -]+?): ([\d.]+) s$", out, re.M):
        timings[m.group(1).strip()] = float(m.group(2))
    status = "timeout" if rc is None else ("ok" if rc in (0, 1, 3) else "crashed")
    rec: dict[str, Any] = {"command": "pss-check " + str(spec) + " --timings", "seconds": round(secs, 3),
                           "exit_code": rc, "status": status, "timings": timings}
    if status == "crashed":
        rec["output_tail"] = out[-600:]
    return rec


def fmt(x: Any, nd: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}f}" if abs(x) < 1e5 else f"{x:.4g}"
    return str(x)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="pss.yaml", help="spec path or packaged name (default pss.yaml)")
    ap.add_argument("--spin-timeout", type=float, default=600.0, help="seconds for spin+gcc+pan together")
    ap.add_argument("--check-timeout", type=float, default=600.0, help="seconds for the full pss-check run")
    ap.add_argument("--memlim", type=int, default=8192, help="pan -DMEMLIM in MB")
    ap.add_argument("--depth", type=int, default=10_000_000, help="pan -m (search depth)")
    ap.add_argument("--max-states", type=int, default=5_000_000, help="pss-check exploration budget")
    ap.add_argument("--no-cli", action="store_true", help="skip the full pss-check --timings run")
    ap.add_argument("--json", type=Path, default=ROOT / "results" / "bench_check.json")
    args = ap.parse_args(argv)
    spec_path = resolve_spec(args.spec)
    spec = load(spec_path)
    rec: dict[str, Any] = {"spec": str(spec_path.relative_to(ROOT) if spec_path.is_absolute()
                                       and ROOT in spec_path.parents else spec_path),
                           "machine": {"python": platform.python_version(), "cpus": _cpus()}}

    # pss-check: abstraction + exploration (the same calls as run_check)
    t = time.perf_counter()
    m = build_model(spec)
    t_abs = time.perf_counter() - t
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    g = explore(m.ab, property_exprs(spec), max_states=args.max_states)
    t_exp = time.perf_counter() - t
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rec["pss_check"] = {"classes": len(m.ab.classes), "states": g.n_states, "transitions": g.n_edges,
                        "caps": dict(g.caps), "truncated": bool(g.truncated),
                        "abstraction_seconds": round(t_abs, 3), "exploration_seconds": round(t_exp, 3),
                        "max_rss_mb": round(rss1 / 1024, 1), "rss_growth_mb": round((rss1 - rss0) / 1024, 1)}
    # SPIN on the same finite graph
    m2 = build_model(spec, m.ab, g.caps)
    t = time.perf_counter()
    pml = export_promela(spec, m2)
    rec["export_seconds"] = round(time.perf_counter() - t, 3)
    rec["promela_bytes"] = len(pml)
    if shutil.which("spin") is None or shutil.which("gcc") is None:
        rec["spin"] = {"status": "not installed (apt-get install -y spin; gcc)"}
    else:
        with tempfile.TemporaryDirectory(prefix="bench_check_") as d:
            # size pan's DFS stack and hash table from the expected state count (memory fairness)
            depth = min(args.depth, max(10_000, 2 * g.n_states + 10))
            bits = min(28, max(18, (2 * g.n_states).bit_length()))
            rec["spin"] = run_spin(pml, Path(d), args.spin_timeout, args.memlim, depth, bits)
        ver = subprocess.run(["spin", "-V"], capture_output=True, text=True, check=False)
        rec["spin"]["version"] = ver.stdout.strip()
    sp = rec["spin"]
    pc = rec["pss_check"]
    if sp.get("states") is not None:
        rec["same_states"] = int(sp["states"]) == pc["states"] and not pc["truncated"]
        rec["ratio_time_spin_over_check"] = (sp["pan_seconds"] or sp["pan_wall_seconds"]) / max(t_exp, 1e-9)
        rec["ratio_memory_spin_over_check"] = (sp["memory_mb"] or 0) / max(pc["max_rss_mb"], 1e-9)
        rec["spin_transitions_per_check_edge"] = (sp["transitions"] or 0) / max(pc["transitions"], 1)
    if sp.get("states") and pc["states"]:
        # both may be cut off (budget / timeout): compare throughput on the same model
        spin_s = sp.get("pan_seconds") or sp.get("pan_wall_seconds") or 0.0
        rec["states_per_second"] = {"pss_check": pc["states"] / max(t_exp, 1e-9),
                                    "spin": float(sp["states"]) / max(spin_s, 1e-9)}
        rec["ratio_throughput_check_over_spin"] = (rec["states_per_second"]["pss_check"]
                                                   / max(rec["states_per_second"]["spin"], 1e-9))
    if not args.no_cli:
        rec["pss_check_cli"] = run_pss_check_cli(spec_path, args.check_timeout)

    print(f"spec {rec['spec']}: {pc['classes']} input classes; Promela {rec['promela_bytes']} bytes")
    print(f"{'':12s} {'states':>10s} {'transitions':>12s} {'time s':>9s} {'memory MB':>10s}  note")
    print(f"{'pss-check':12s} {pc['states']:>10d} {pc['transitions']:>12d} {t_exp:>9.3f} {pc['max_rss_mb']:>10.1f}"
          f"  explore(); process max RSS; abstraction {t_abs:.2f} s{'; TRUNCATED' if pc['truncated'] else ''}")
    st = sp.get("status")
    print(f"{'SPIN':12s} {fmt(sp.get('states'), 0):>10s} {fmt(sp.get('transitions'), 0):>12s} "
          f"{fmt(sp.get('pan_seconds')):>9s} {fmt(sp.get('memory_mb'), 1):>10s}  pan ({st}); "
          f"spin -a {fmt(sp.get('spin_a_seconds'))} s, gcc {fmt(sp.get('gcc_seconds'))} s, "
          f"pan wall {fmt(sp.get('pan_wall_seconds'))} s")
    if "same_states" in rec:
        print(f"ratio SPIN/pss-check: time {rec['ratio_time_spin_over_check']:.2f}, memory "
              f"{rec['ratio_memory_spin_over_check']:.2f}, transitions {rec['spin_transitions_per_check_edge']:.2f}; "
              f"same state count: {rec['same_states']}")
    if "states_per_second" in rec:
        r = rec["states_per_second"]
        print(f"throughput (states/s): pss-check {r['pss_check']:.0f}, SPIN {r['spin']:.0f}; "
              f"ratio pss-check/SPIN {rec['ratio_throughput_check_over_spin']:.1f}")
    if "pss_check_cli" in rec:
        c = rec["pss_check_cli"]
        print(f"pss-check --timings: {c['seconds']} s, exit {c['exit_code']} ({c['status']}) {c['timings']}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rec, indent=2, sort_keys=True, default=str) + "\n")
    print(f"wrote {args.json}")
    return 0


def _cpus() -> int:
    import os
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


if __name__ == "__main__":
    raise SystemExit(main())
