"""The study's report: ``summary.json`` (every number), one CSV per table, ``report.md``, and the
figures ``pareto.png`` (TSR vs APT of the v_limit sweep, the other configurations as points)
and ``tsr_bars.png`` (TSR per configuration with Wilson 95 % error bars)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.judge import Outcome
from sim.metrics import COLUMNS, OUTCOME_NAMES

from .configs import PAPER, SWEEP_KMH
from .stats import CHANNELS, RATE_NAMES, pair_outcomes, per_round, rate_intervals, slot_table
from .study import ConfigRun, StudyResult

__all__ = ["build_summary", "comparisons", "write_report"]

PAPER_TABLE_COLUMNS = COLUMNS  # TSR TFR NTSR NTFR CR OR TR APE AOE APT AIT (the paper's Table)


def _sig(v: Any) -> Any:
    """A p-value to 6 significant digits: rounding to 6 decimals would write 1.3e-7 as 0."""
    if not isinstance(v, float | np.floating):
        return v
    return None if math.isnan(v) else float(f"{float(v):.6g}")


def _num(v: Any, nd: int = 6) -> Any:
    if isinstance(v, float):
        return None if math.isnan(v) else round(v, nd)
    if isinstance(v, dict):
        return {k: _sig(x) if k == "p_value" else _num(x, nd) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_num(x, nd) for x in v]
    if isinstance(v, np.floating):
        return _num(float(v), nd)
    if isinstance(v, np.integer):
        return int(v)
    return v


def comparisons(res: StudyResult) -> list[tuple[str, str]]:
    """The paired comparisons reported: the policy alone vs every shielded configuration of the
    same faults, and the released PSS vs pss_fixed, the ablations and the sweep."""
    names = list(res.runs)
    out: list[tuple[str, str]] = []
    for n in names:
        c = res.runs[n].config
        if c.shield is None:
            continue
        base = "policy" if c.faults is None else f"fault_{c.faults}"
        if base in res.runs:
            out.append((base, n))
    if "pss" in res.runs:
        for n in names:
            c = res.runs[n].config
            if n != "pss" and c.shield is not None and c.faults is None:
                out.append(("pss", n))
    return out


def _slot_rows(run: ConfigRun, res: StudyResult) -> dict[str, Any]:
    mean, std, tables = slot_table(run.records, res.slots, res.plan.rounds, res.attempts_per_slot)
    per_slot: dict[str, Any] = {}
    for i, sid in enumerate([*res.slots, "Avg"]):
        row = {c: float(mean[i, j]) for j, c in enumerate(COLUMNS)}
        recs = run.records if sid == "Avg" else [r for r in run.records if r.slot == sid]
        if sid != "Avg":
            for name, iv in rate_intervals(recs).items():
                row[f"{name}_lo"], row[f"{name}_hi"] = float(iv["lo"]), float(iv["hi"])
        row.update({f"std_{c}": float(std[i, j]) for j, c in enumerate(COLUMNS)})
        per_slot[sid] = row
    return {"per_slot": per_slot, "per_round": per_round(tables), "tables": tables}


def build_summary(res: StudyResult, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Every number of the study as one JSON-ready document."""
    p = res.plan
    doc: dict[str, Any] = {
        "meta": {
            "command": ["pss-eval", *argv] if argv is not None else None,
            "policy": p.policy, "seed": p.seed, "rounds": p.rounds, "tasks": p.tasks or len(res.slots),
            "attempts_per_configuration": len(res.attempts), "slots": res.slots,
            "shield_state": p.shield_state, "exec_mode": p.exec_mode, "executor": res.executor,
            "lamp_posts": p.lamp_posts, "curbs": p.curbs, "wall_s": res.wall_s, **res.meta,
            "conventions": {
                "rates": "percent of attempts; Wilson 95 % score intervals (lo, hi)",
                "per_slot": "mean over rounds of count/6 per slot, Avg = plain mean of the slot rows "
                            "(network_evaluator.py); std = population std over rounds / sqrt(6)",
                "per_round": "mean and sample sd (ddof=1) over rounds of each round's Avg row",
                "mcnemar": "exact two-sided binomial test on the discordant target-success pairs",
                "interference": "per 10 Hz decision; ticks at 30 Hz from the end of the 1 s hold",
            },
        },
        "configs": {},
        "mcnemar": [],
        "sweep": [],
    }
    for name, run in res.runs.items():
        c = run.config
        rows = _slot_rows(run, res)
        counts = {OUTCOME_NAMES[code]: sum(r.outcome == code for r in run.records)
                  for code in OUTCOME_NAMES if code != Outcome.RUNNING}
        doc["configs"][name] = {
            "label": c.label, "group": c.group, "faults": c.faults, "v_limit_kmh": c.v_limit_kmh,
            "shield": None if c.shield is None else {"spec": c.shield.spec, "ablate": list(c.shield.ablate),
                                                     "set": dict(c.shield.params)},
            "attempts": len(run.records), "counts": counts,
            "rates": rate_intervals(run.records),
            "avg": rows["per_slot"]["Avg"], "per_slot": rows["per_slot"], "per_round": rows["per_round"],
            "interference": run.interference.summary() if run.interference is not None else None,
            "execution": {"passes": run.passes, "lanes_run": run.lanes_run, "unit_runs": run.unit_runs,
                          "busy_s": run.busy_s, "memo_hits": run.memo_hits, "memo_misses": run.memo_misses},
            "paper": PAPER.get(name),
            # means over all target successes: defined where the reference's Avg (a mean of
            # per-slot means) is NaN because some slot has no target success
            "pooled": _pooled(run.records),
        }
    for a, b in comparisons(res):
        m = pair_outcomes(res.runs[a].records, res.runs[b].records)
        doc["mcnemar"].append({"a": a, "b": b, **m.__dict__})
    for v in SWEEP_KMH:
        name = "pss" if v == 7.5 else f"vlimit_{v:.1f}"
        if name in doc["configs"]:
            cfg = doc["configs"][name]
            doc["sweep"].append({"v_limit_kmh": v, "config": name, "TSR": cfg["rates"]["TSR"]["rate"],
                                 "TSR_lo": cfg["rates"]["TSR"]["lo"], "TSR_hi": cfg["rates"]["TSR"]["hi"],
                                 "APT": _apt(cfg), "APT_pooled": _undefined(cfg["avg"]["APT"]),
                                 "paper": PAPER.get(name)})
    return _num(doc)


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if v is None else v for v in r])


def _pooled(records: list[Any]) -> dict[str, float | None]:
    ts = [r for r in records if r.outcome == Outcome.TARGET_SUCCESS]
    if not ts:
        return {"APE": None, "AOE": None, "APT": None}
    return {"APE": float(np.mean([r.pos_err_m for r in ts])), "AOE": float(np.mean([r.orient_err_deg for r in ts])),
            "APT": float(np.mean([r.time_s for r in ts]))}


def _undefined(v: Any) -> bool:
    """None, or NaN (the reference's mean over per-slot means where a slot has no success)."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def _apt(c: dict[str, Any]) -> float | None:
    """The reference's APT (`Avg` row), or the pooled mean where that is undefined (NaN in the
    document being built, None once it is serialised)."""
    return c["pooled"]["APT"] if _undefined(c["avg"]["APT"]) else c["avg"]["APT"]


def _succ(c: dict[str, Any], key: str, nd: int) -> str:
    """A success mean for the headline: the reference's Avg, else the pooled mean marked *."""
    if not _undefined(c["avg"][key]):
        return _fmt(c["avg"][key], nd)
    return "–" if c["pooled"][key] is None else f"{_fmt(c['pooled'][key], nd)}*"


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _p(v: float | None) -> str:
    if v is None:
        return "–"
    return f"{v:.3g}" if v >= 1e-3 else f"{v:.1e}"


def _write_csvs(out: Path, doc: dict[str, Any], res: StudyResult) -> list[str]:
    written = []
    cfgs = doc["configs"]
    head = ["config", "label", "attempts"]
    for n in RATE_NAMES:
        head += [n, f"{n}_lo", f"{n}_hi"]
    head += ["APE", "AOE", "APT", "AIT", "TSR_round_mean", "TSR_round_sd", "paper_TSR", "paper_APT"]
    rows = []
    for name, c in cfgs.items():
        row = [name, c["label"], c["attempts"]]
        for n in RATE_NAMES:
            row += [c["rates"][n]["rate"], c["rates"][n]["lo"], c["rates"][n]["hi"]]
        row += [c["avg"][k] for k in ("APE", "AOE", "APT", "AIT")]
        row += [c["per_round"]["TSR"]["mean"], c["per_round"]["TSR"]["sd"]]
        row += [(c["paper"] or {}).get("TSR"), (c["paper"] or {}).get("APT")]
        rows.append(row)
    _write_csv(out / "configs.csv", head, rows)
    written.append("configs.csv")
    for name, c in cfgs.items():
        head = ["slot", *PAPER_TABLE_COLUMNS, *(f"{n}_{s}" for n in RATE_NAMES for s in ("lo", "hi"))]
        rows = [[sid, *(r.get(k) for k in PAPER_TABLE_COLUMNS), *(r.get(f"{n}_{s}") for n in RATE_NAMES
                                                                  for s in ("lo", "hi"))]
                for sid, r in c["per_slot"].items()]
        _write_csv(out / f"slots_{name}.csv", head, rows)
        written.append(f"slots_{name}.csv")
    rows = [[name, k, *(c["per_round"][col]["rounds"][k] for col in COLUMNS)]
            for name, c in cfgs.items() for k in range(res.plan.rounds)]
    _write_csv(out / "rounds.csv", ["config", "round", *COLUMNS], rows)
    written.append("rounds.csv")
    _write_csv(out / "mcnemar.csv", ["a", "b", "n", "both", "only_a", "only_b", "neither", "p_value"],
               [[m["a"], m["b"], m["n"], m["both"], m["only_a"], m["only_b"], m["neither"], m["p_value"]]
                for m in doc["mcnemar"]])
    written.append("mcnemar.csv")
    mode_rows, ch_rows, first_rows = [], [], []
    for name, c in cfgs.items():
        it = c["interference"]
        if it is None:
            continue
        for mode, v in it["per_mode"].items():
            mode_rows.append([name, mode, v["decisions"], v["share_pct"], v["overrides"], v["override_rate_pct"]])
        for ch, v in it["per_channel"].items():
            ch_rows.append([name, ch, v["overrides"], v["override_rate_pct"], v["mean_change"],
                            v["mean_abs_change"], v["mean_change_when_changed"]])
        for kind in ("first_override", "first_override_gear_engaged"):
            v = it[kind]
            first_rows.append([name, kind, v["attempts"], v["with_override"], v["share_pct"], v["mean_ticks"],
                               v["median_ticks"], v["min_ticks"], v["max_ticks"]])
    _write_csv(out / "interference_modes.csv",
               ["config", "mode", "decisions", "share_pct", "overrides", "override_rate_pct"], mode_rows)
    _write_csv(out / "interference_channels.csv",
               ["config", "channel", "overrides", "override_rate_pct", "mean_change", "mean_abs_change",
                "mean_change_when_changed"], ch_rows)
    _write_csv(out / "first_override.csv",
               ["config", "kind", "attempts", "with_override", "share_pct", "mean_ticks", "median_ticks",
                "min_ticks", "max_ticks"], first_rows)
    written += ["interference_modes.csv", "interference_channels.csv", "first_override.csv"]
    _write_csv(out / "sweep.csv", ["v_limit_kmh", "config", "TSR", "TSR_lo", "TSR_hi", "APT"],
               [[s["v_limit_kmh"], s["config"], s["TSR"], s["TSR_lo"], s["TSR_hi"], s["APT"]] for s in doc["sweep"]])
    written.append("sweep.csv")
    rows = [[name, r.round, r.slot, r.pose, r.seed, OUTCOME_NAMES[r.outcome], r.time_s, r.overrides,
             r.pos_err_m, r.orient_err_deg, r.x, r.y, r.yaw]
            for name, run in res.runs.items() for r in run.records]
    _write_csv(out / "attempts.csv", ["config", "round", "slot", "pose", "seed", "outcome", "time_s", "overrides",
                                      "pos_err_m", "orient_err_deg", "x", "y", "yaw"], rows)
    written.append("attempts.csv")
    return written


def _figures(out: Path, doc: dict[str, Any]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfgs = doc["configs"]
    # -- Pareto: TSR vs APT --------------------------------------------------------------
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    sweep = [s for s in doc["sweep"] if s["APT"] is not None]
    if sweep:
        xs, ys = [s["APT"] for s in sweep], [s["TSR"] for s in sweep]
        err = [[s["TSR"] - s["TSR_lo"] for s in sweep], [s["TSR_hi"] - s["TSR"] for s in sweep]]
        ax.errorbar(xs, ys, yerr=err, fmt="o-", color="tab:blue", capsize=3, label="PSS, v_limit sweep")
        for i, s in enumerate(sweep):
            ax.annotate(f"{s['v_limit_kmh']:g} km/h", (s["APT"], s["TSR"]), textcoords="offset points",
                        xytext=(6, -12 - 10 * i), fontsize=8, color="tab:blue")
        pap = [(s["paper"]["APT"], s["paper"]["TSR"]) for s in doc["sweep"] if s.get("paper")]
        if pap:
            ax.plot(*zip(*sorted(pap), strict=True), "x--", color="grey", label="paper (sweep)")
    in_sweep = {s["config"] for s in doc["sweep"]}
    markers = iter("sD^v<>phH*P")
    pooled = any(s["APT_pooled"] for s in sweep)
    for name, c in cfgs.items():
        if name in in_sweep or _apt(c) is None:
            continue
        pooled = pooled or c["avg"]["APT"] is None
        r = c["rates"]["TSR"]
        ax.errorbar([_apt(c)], [r["rate"]], yerr=[[r["rate"] - r["lo"]], [r["hi"] - r["rate"]]],
                    fmt=next(markers, "o"), capsize=3, label=c["label"])
    ax.set_xlabel("APT: mean parking time of target successes [s]"
                  + ("\n(pooled over all of them where some slot has none)" if pooled else ""))
    ax.set_ylabel("TSR [%] (Wilson 95 % interval)")
    ax.set_title("TSR vs APT")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=120)
    plt.close(fig)
    # -- TSR bars ------------------------------------------------------------------------
    names = list(cfgs)
    fig, ax = plt.subplots(figsize=(7.0, 0.45 * len(names) + 1.5))
    rates = [cfgs[n]["rates"]["TSR"] for n in names]
    y = np.arange(len(names))[::-1]
    ax.barh(y, [r["rate"] for r in rates], color="tab:blue", alpha=0.7,
            xerr=[[r["rate"] - r["lo"] for r in rates], [r["hi"] - r["rate"] for r in rates]], capsize=3)
    pap = [(yy, (cfgs[n]["paper"] or {}).get("TSR")) for yy, n in zip(y, names, strict=True)]
    pap = [(yy, v) for yy, v in pap if v is not None]
    if pap:
        ax.plot([v for _, v in pap], [yy for yy, _ in pap], "kx", label="paper")
        ax.legend(fontsize=8, loc="lower left")
    ax.set_yticks(y)
    ax.set_yticklabels([cfgs[n]["label"] for n in names], fontsize=8)
    ax.set_xlabel("TSR [%] with Wilson 95 % interval")
    ax.set_xlim(0, 100)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "tsr_bars.png", dpi=120)
    plt.close(fig)
    return ["pareto.png", "tsr_bars.png"]


def _memo_line(cfgs: dict[str, Any]) -> str:
    hits = sum(c["execution"]["memo_hits"] for c in cfgs.values())
    total = hits + sum(c["execution"]["memo_misses"] for c in cfgs.values())
    if not total:
        return ""
    return (f" The policy's decision memo (`policy.decision_memo`) answered {hits} of {total} lane decisions "
            f"({100 * hits / total:.1f} %) without a forward pass, so the AIT column (act time per decision) "
            "is amortised; the paper's AIT at batch 1 is `benchmarks/bench_policy.py`'s.")


def _markdown(doc: dict[str, Any], res: StudyResult, files: list[str]) -> str:
    m = doc["meta"]
    cfgs = doc["configs"]
    lines = [
        "# PSS study (pss-eval)", "",
        f"`{' '.join(m['command'])}`" if m["command"] else "",
        "",
        f"Policy `{m['policy']}`, seed {m['seed']}, {m['rounds']} round(s) x {m['tasks']} slots x poses = "
        f"{m['attempts_per_configuration']} attempts per configuration, paired across configurations. "
        f"Shield state: {m['shield_state']}; execution: {m['exec_mode']} on {m['executor']}; "
        f"wall time {m['wall_s']:.1f} s.{_memo_line(cfgs)}",
        "",
        "## Headline",
        "",
        "| configuration | TSR [%] (95 % CI) | CR | OR | TR | TFR | NTR | APE [m] | AOE [deg] | APT [s] | "
        "paper TSR | paper APT | vs policy: b/c, p |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    mc = {(x["a"], x["b"]): x for x in doc["mcnemar"]}
    for name, c in cfgs.items():
        r = c["rates"]
        base = "policy" if c["faults"] is None else f"fault_{c['faults']}"
        t = mc.get((base, name))
        test = f"{t['only_a']}/{t['only_b']}, {_p(t['p_value'])}" if t else "–"
        paper = c["paper"] or {}
        ntr = (r["NTSR"]["rate"] or 0.0) + (r["NTFR"]["rate"] or 0.0)
        lines.append(
            f"| {c['label']} | {_fmt(r['TSR']['rate'])} ({_fmt(r['TSR']['lo'], 1)}–{_fmt(r['TSR']['hi'], 1)}) | "
            f"{_fmt(r['CR']['rate'])} | {_fmt(r['OR']['rate'])} | {_fmt(r['TR']['rate'])} | "
            f"{_fmt(r['TFR']['rate'])} | {_fmt(ntr)} | {_succ(c, 'APE', 3)} | {_succ(c, 'AOE', 3)} | "
            f"{_succ(c, 'APT', 2)} | {_fmt(paper.get('TSR'))} | {_fmt(paper.get('APT'))} | {test} |")
    lines += ["", "b/c: attempts only the policy alone / only the configuration parks in the target; p: exact "
              "McNemar (two-sided). Rates are of all attempts; APE/AOE/APT are means of per-slot means over "
              "target successes (as `network_evaluator.py`); * where a slot has no target success that mean "
              "is undefined (NaN, as the reference's), and the value marked * is the mean over all target "
              "successes instead.", ""]
    if m["rounds"] > 1:
        lines += ["## Per-round variability (mean ± sd over rounds of the Avg row)", "",
                  "| configuration | TSR | CR | TR | APT [s] |", "|---|---|---|---|---|"]
        for _name, c in cfgs.items():
            pr = c["per_round"]
            lines.append(f"| {c['label']} | " + " | ".join(
                f"{_fmt(pr[k]['mean'])} ± {_fmt(pr[k]['sd'])}" for k in ("TSR", "CR", "TR", "APT")) + " |")
        lines.append("")
    if doc["mcnemar"]:
        lines += ["## Paired comparisons (exact McNemar on target success)", "",
                  "| a | b | pairs | both | only a | only b | neither | p |", "|---|---|---|---|---|---|---|---|"]
        for x in doc["mcnemar"]:
            lines.append(f"| {x['a']} | {x['b']} | {x['n']} | {x['both']} | {x['only_a']} | {x['only_b']} | "
                         f"{x['neither']} | {_p(x['p_value'])} |")
        lines.append("")
    shielded = [(n, c) for n, c in cfgs.items() if c["interference"] is not None]
    if shielded:
        modes = list(shielded[0][1]["interference"]["per_mode"])
        lines += ["## Shield interference", "",
                  "Share of decisions in each operational state, and in parentheses the share of those "
                  "decisions at which the shield changed the command:", "",
                  "| configuration | overridden | " + " | ".join(modes) + " |",
                  "|---|---|" + "---|" * len(modes)]
        for _name, c in shielded:
            it = c["interference"]
            lines.append(f"| {c['label']} | {_fmt(it['override_rate_pct'], 1)} % | " + " | ".join(
                f"{_fmt(it['per_mode'][z]['share_pct'], 1)} ({_fmt(it['per_mode'][z]['override_rate_pct'], 0)})"
                for z in modes) + " |")
        lines += ["", "Per command channel: share of decisions changed, and the mean change per decision "
                  "(shielded − nominal; reverse: +1 forced on, −1 forced off); then the ticks (30 Hz, from the end "
                  "of the hold) to the first change of an attempt, all changes / ignoring gear-0 decisions (R0):", "",
                  "| configuration | " + " | ".join(CHANNELS) + " | first change [ticks] mean (median) | "
                  "first change, gear engaged |", "|---|" + "---|" * (len(CHANNELS) + 2)]
        for _name, c in shielded:
            it = c["interference"]
            ch = " | ".join(f"{_fmt(it['per_channel'][k]['override_rate_pct'], 1)} % "
                            f"({_fmt(it['per_channel'][k]['mean_change'], 3)})" for k in CHANNELS)
            f1, f2 = it["first_override"], it["first_override_gear_engaged"]
            lines.append(f"| {c['label']} | {ch} | {_fmt(f1['mean_ticks'], 1)} ({_fmt(f1['median_ticks'], 0)}), "
                         f"{f1['with_override']}/{f1['attempts']} | {_fmt(f2['mean_ticks'], 1)} "
                         f"({_fmt(f2['median_ticks'], 0)}), {f2['with_override']}/{f2['attempts']} |")
        lines.append("")
    for name in ("policy", "pss"):
        if name not in cfgs:
            continue
        c = cfgs[name]
        lines += [f"## Per slot: {c['label']} (the paper's layout)", "",
                  "| TaskIdx | " + " | ".join(PAPER_TABLE_COLUMNS) + " |",
                  "|---|" + "---|" * len(PAPER_TABLE_COLUMNS)]
        for sid, row in c["per_slot"].items():
            vals = [_p(row[k]) if k == "AIT" and row[k] is not None else _fmt(row[k], 3 if k in ("APE", "AOE")
                                                                                    else 2)
                    for k in PAPER_TABLE_COLUMNS]
            lab = f"**{sid}**" if sid == "Avg" else sid
            lines.append(f"| {lab} | " + " | ".join(vals) + " |")
        lines.append("")
    lines += ["## Figures", "", "![TSR vs APT](pareto.png)", "", "![TSR per configuration](tsr_bars.png)", "",
              "## Files", "", ", ".join(f"`{f}`" for f in ["summary.json", *files]), ""]
    return "\n".join(lines)


def write_report(out: Path, res: StudyResult, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Write everything into `out` (created); returns the summary document."""
    out.mkdir(parents=True, exist_ok=True)
    doc = build_summary(res, argv)
    files = _write_csvs(out, doc, res)
    files += _figures(out, doc)
    (out / "summary.json").write_text(json.dumps(doc, indent=2))
    (out / "report.md").write_text(_markdown(doc, res, files))
    return doc

