"""The exact engines and SPIN on the same model, side by side in one run: the whole graph of pss.yaml.

    python benchmarks/bench_check.py [--spec pss.yaml] [--explore-max-states 2000000]
        [--spin-timeout 300] [--no-cli] [--json results/bench_check.json]

Each engine runs in a child process of its own, so its peak memory (``ru_maxrss``) is its own:

- ``packed``: ``pss_check.engine.explore_packed`` on the **whole graph** (no budget), and on the
  budget below (same graph as explore's, asserted);
- ``explore``: today's engine (``pss_check.engine.explore.explore``) **within a state budget**
  (``--explore-max-states``: the BFS stops after the first level that passes it, so the graph is
  complete to a depth); its whole graph needs about 15 GB and 224 s (docs/check.md);
- SPIN (if ``spin`` and ``gcc`` are installed): the Promela export with the caps the packed engine
  used, ``spin -o2 -a``, ``gcc -O2 -DSAFETY -DNOREDUCE``, ``pan -A`` (a pure state count), cut
  off at ``--spin-timeout`` seconds (pan then reports the states so far);
- unless ``--no-cli``: the full ``pss-check --timings`` run.

Times are wall clock and CPU (the machine may be shared: the load average is recorded); memory is
the child's peak resident set (``resource.getrusage``). Transitions are not the same quantity in
SPIN: it takes every (state, input class) pair (+1, the initial state); the pss-check engines
group the classes that have the same effect in a state and count one transition per group.
Targets (issue 11 §2): the whole graph of pss.yaml in at most 60 s and 2 GB; aim at 10 s.
"""

from __future__ import annotations

import argparse
import json
import os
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

from pss_check.export_promela import build_model, export_promela, property_exprs  # noqa: E402
from pss_spec import load  # noqa: E402

SPECS = ROOT / "pss_spec" / "specs"
#: targets of issue 11 §2 for the whole graph of pss.yaml
TARGET_SECONDS = 60.0
TARGET_MB = 2048.0
AIM_SECONDS = 10.0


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


def child(engine: str, spec_path: Path, max_states: int | None) -> dict[str, Any]:
    """One engine run in this process (the ``--child`` mode); the record the parent prints."""
    spec = load(spec_path)
    t = time.perf_counter()
    m = build_model(spec)
    t_abs = time.perf_counter() - t
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t, c = time.perf_counter(), time.process_time()
    if engine == "packed":
        from pss_check.engine import explore_packed
        r = explore_packed(m.ab, max_states=max_states)
        rec: dict[str, Any] = {"states": r.n_states, "transitions": r.n_transitions, "depth": r.depth,
                               "truncated": r.truncated, "caps": r.caps, "rounds": r.rounds,
                               "sigmas": r.n_sigmas, "groups": r.n_groups,
                               "phases_seconds": {k: round(v, 3) for k, v in r.timings.items()}}
    else:
        from pss_check.engine.explore import explore
        g = explore(m.ab, property_exprs(spec), max_states=max_states or 5_000_000)
        rec = {"states": g.n_states, "transitions": g.n_edges, "depth": int(g.depth.max()),
               "truncated": bool(g.truncated), "caps": dict(g.caps)}
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {**rec, "engine": engine, "max_states": max_states, "classes": len(m.ab.classes),
            "abstraction_seconds": round(t_abs, 3), "seconds": round(wall, 3), "cpu_seconds": round(cpu, 3),
            "max_rss_mb": round(rss1 / 1024, 1), "rss_before_mb": round(rss0 / 1024, 1)}


def run_child(engine: str, spec_path: Path, max_states: int | None, timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", engine, "--spec", str(spec_path)]
    if max_states is not None:
        cmd += ["--max-states", str(max_states)]
    out, secs, rc = _run(cmd, ROOT, timeout)
    line = next((x for x in reversed(out.splitlines()) if x.startswith("{")), None)
    if rc != 0 or line is None:
        return {"engine": engine, "max_states": max_states, "status": "timeout" if rc is None else f"exit {rc}",
                "seconds": round(secs, 3), "output_tail": out[-1500:]}
    return {**json.loads(line), "status": "ok"}


def spin_record(spec_path: Path, caps: dict[str, int], expect_states: int, args: argparse.Namespace) -> dict[str, Any]:
    if shutil.which("spin") is None or shutil.which("gcc") is None:
        return {"status": "skipped: spin or gcc not installed (apt-get install -y spin gcc)"}
    spec = load(spec_path)
    m = build_model(spec, None, caps)
    pml = export_promela(spec, m)
    with tempfile.TemporaryDirectory(prefix="bench_check_") as d:
        # pan's DFS stack and hash table sized from the expected state count (memory fairness)
        depth = min(args.depth, max(10_000, 2 * expect_states + 10))
        bits = min(28, max(18, (2 * expect_states).bit_length()))
        rec = run_spin(pml, Path(d), args.spin_timeout, args.memlim, depth, bits)
    ver = subprocess.run(["spin", "-V"], capture_output=True, text=True, check=False)
    return {**rec, "version": ver.stdout.strip(), "promela_bytes": len(pml)}


def row(label: str, run: str, r: dict[str, Any], note: str) -> str:
    if r.get("status", "ok") != "ok" and r.get("states") is None:
        return f"{label:16s} {run:24s} {r.get('status')}"
    return (f"{label:16s} {run:24s} {fmt(r.get('states'), 0):>10s} {fmt(r.get('transitions'), 0):>12s} "
            f"{fmt(r.get('depth'), 0):>6s} {fmt(r.get('seconds'), 2):>8s} {fmt(r.get('cpu_seconds'), 2):>8s} "
            f"{fmt(r.get('max_rss_mb'), 0):>8s}  {note}")


def report(rec: dict[str, Any]) -> None:
    pw, pl, ex, sp = rec["packed_whole"], rec["packed_budget"], rec["explore_budget"], rec["spin"]
    print(f"spec {rec['spec']}: {pw.get('classes', '-')} input classes; load average {rec['load_before']} "
          f"-> {rec['load_after']} (2 cores, shared)")
    print(f"{'engine':16s} {'run':24s} {'states':>10s} {'transitions':>12s} {'depth':>6s} {'wall s':>8s} "
          f"{'cpu s':>8s} {'peak MB':>8s}  note")
    tgt = (f"targets <= {TARGET_SECONDS:.0f} s, <= {TARGET_MB:.0f} MB: "
           f"{'met' if rec.get('targets_met') else 'NOT met'}; aim {AIM_SECONDS:.0f} s")
    print(row("packed", "whole graph", pw, tgt))
    budget = f"max-states {rec['budget']}"
    print(row("packed", budget, pl, f"same graph as explore's: {rec.get('same_graph')}"))
    cut = (f"DEPTH-LIMITED: complete to depth {fmt(ex.get('depth'), 0)} only (whole graph not run: on pss.yaml "
           "224 s, 15 GB per docs/check.md)") if ex.get("truncated") else "whole graph (within the budget)"
    print(row("explore (today)", budget, ex, cut))
    if sp.get("states") is not None:
        spin_s = sp.get("pan_seconds") or sp.get("pan_wall_seconds")
        print(f"{'SPIN':16s} {'whole graph':24s} {fmt(sp.get('states'), 0):>10s} {fmt(sp.get('transitions'), 0):>12s} "
              f"{'-':>6s} {fmt(spin_s, 2):>8s} {'-':>8s} {fmt(sp.get('memory_mb'), 0):>8s}  pan ({sp['status']}); "
              f"spin -a {fmt(sp.get('spin_a_seconds'))} s, gcc {fmt(sp.get('gcc_seconds'))} s; pan's memory report")
    else:
        print(f"{'SPIN':16s} {'whole graph':24s} {sp.get('status')} {sp.get('stage', '')}")
    if "pss_check_cli" in rec:
        c = rec["pss_check_cli"]
        print(f"pss-check --timings: {c['seconds']} s, exit {c['exit_code']} ({c['status']}) {c['timings']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default="pss.yaml", help="spec path or packaged name (default pss.yaml)")
    ap.add_argument("--explore-max-states", type=int, default=2_000_000, help="today's engine's budget")
    ap.add_argument("--engine-timeout", type=float, default=900.0, help="seconds per engine run")
    ap.add_argument("--spin-timeout", type=float, default=300.0, help="seconds for spin+gcc+pan together")
    ap.add_argument("--check-timeout", type=float, default=600.0, help="seconds for the full pss-check run")
    ap.add_argument("--memlim", type=int, default=4096, help="pan -DMEMLIM in MB")
    ap.add_argument("--depth", type=int, default=10_000_000, help="pan -m (search depth)")
    ap.add_argument("--no-cli", action="store_true", help="skip the full pss-check --timings run")
    ap.add_argument("--json", type=Path, default=ROOT / "results" / "bench_check.json")
    ap.add_argument("--child", choices=["packed", "explore"], help=argparse.SUPPRESS)
    ap.add_argument("--max-states", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    spec_path = resolve_spec(args.spec)
    if args.child:
        print(json.dumps(child(args.child, spec_path, args.max_states), default=str))
        return 0
    rec: dict[str, Any] = {"spec": str(spec_path.relative_to(ROOT) if spec_path.is_absolute()
                                       and ROOT in spec_path.parents else spec_path),
                           "machine": {"python": platform.python_version(), "cpus": _cpus()},
                           "budget": args.explore_max_states, "load_before": _load()}
    rec["packed_whole"] = run_child("packed", spec_path, None, args.engine_timeout)
    rec["packed_budget"] = run_child("packed", spec_path, args.explore_max_states, args.engine_timeout)
    rec["explore_budget"] = run_child("explore", spec_path, args.explore_max_states, args.engine_timeout)
    pw, pl, ex = rec["packed_whole"], rec["packed_budget"], rec["explore_budget"]
    keys = ("states", "transitions", "depth", "truncated", "caps")
    rec["same_graph"] = all(k in pl and pl[k] == ex.get(k) for k in keys)
    rec["targets_met"] = (pw.get("status") == "ok" and not pw.get("truncated")
                          and pw["seconds"] <= TARGET_SECONDS and pw["max_rss_mb"] <= TARGET_MB)
    caps = pw.get("caps") or pl.get("caps") or {}
    rec["spin"] = spin_record(spec_path, caps, int(pw.get("states") or 1_000_000), args)
    if not args.no_cli:
        rec["pss_check_cli"] = run_pss_check_cli(spec_path, args.check_timeout)
    rec["load_after"] = _load()
    report(rec)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rec, indent=2, sort_keys=True, default=str) + "\n")
    print(f"wrote {args.json}")
    return 0


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


if __name__ == "__main__":
    raise SystemExit(main())
