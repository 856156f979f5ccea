"""Closed-loop candidate selection: checkpoints side by side on layout sets other than the protocol's.

Validation loss does not rank ``bev_small`` candidates (docs/policy.md: a 1.4 % weight change cost
19 points of closed-loop TSR while the loss improved), and the reported protocol (``--seed 0``)
replays one set of 16 layouts, so a candidate is judged here the way it is used: driving alone
(no shield) through one round of the protocol on each of several layout sets ``--seed S``
(reference 2.3: task t's layout is seed S + t). Every checkpoint meets the same attempts, so the
comparison with the first (baseline) is paired: per layout set, and as an exact McNemar test over
the attempts. Each attempt is also split by :func:`sim.layout_features.attempt_features`: where the
demonstrator's plain staging swing is blocked (``blocked``) and where it is not (``open``).

Outputs in ``out``: ``select.csv`` (one row per checkpoint and seed), ``attempts.csv`` (one row per
attempt: outcome and layout features), ``select.json`` (summary per checkpoint) and ``select.png``
(TSR per layout set). Never select on the reported protocol's seed 0.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pss_eval.stats import mcnemar_exact, wilson
from sim.evaluate import EvalConfig, evaluate
from sim.judge import OUTCOMES, Outcome
from sim.layout_features import AttemptFeatures, attempt_features
from sim.metrics import AttemptRecord
from sim.protocol import protocol
from sim.world import load_lot

__all__ = ["SelectConfig", "select"]

RATES = ("TSR", "CR", "TR", "NTSR", "OR")  # per-seed columns, percent of the seed's attempts


@dataclass(frozen=True)
class SelectConfig:
    checkpoints: tuple[str, ...]  # the first is the baseline of the paired comparisons
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5)  # layout sets (--seed S); never 0, the reported protocol
    tasks: int | None = None  # first N target slots only (smoke runs)
    attempts_per_slot: int | None = None  # None: the protocol's 6
    target: str = "tracked"  # the transformer's target mode (sim_policy.make_policy)
    threads: int = 2  # torch CPU threads


def _pct(k: int, n: int) -> float:
    return round(100.0 * k / n, 2) if n else math.nan


def _rates(records: Sequence[AttemptRecord], feats: Sequence[AttemptFeatures]) -> dict[str, object]:
    n = len(records)
    row: dict[str, object] = {"attempts": n}
    for name in RATES:
        code = OUTCOMES.index(name)
        row[name] = _pct(sum(r.outcome == code for r in records), n)
    for part, want in (("blocked", True), ("open", False)):
        sel = [r for r, f in zip(records, feats, strict=True) if f.staging_blocked is want]
        ok = sum(r.outcome == Outcome.TARGET_SUCCESS for r in sel)
        row[f"n_{part}"] = len(sel)
        row[f"TSR_{part}"] = _pct(ok, len(sel))
    return row


def _summary(name: str, per_seed: list[dict[str, object]], success: np.ndarray, feats: list[AttemptFeatures],
             base: tuple[list[dict[str, object]], np.ndarray] | None) -> dict[str, object]:
    n, k = len(success), int(success.sum())
    lo, hi = wilson(k, n)
    tsr = np.array([float(r["TSR"]) for r in per_seed])  # type: ignore[arg-type]
    blocked = np.array([f.staging_blocked for f in feats])
    out: dict[str, object] = {
        "checkpoint": name, "attempts": n, "target_successes": k, "TSR": _pct(k, n),
        "TSR_wilson95": [round(100 * lo, 2), round(100 * hi, 2)],
        "TSR_per_seed": [float(t) for t in tsr],
        # the spread that matters: layout sets, not attempts (attempts share layouts)
        "TSR_seed_std": round(float(tsr.std(ddof=1)), 2) if len(tsr) > 1 else math.nan,
        "TSR_min_seed": float(tsr.min()), "TSR_blocked": _pct(int(success[blocked].sum()), int(blocked.sum())),
        "TSR_open": _pct(int(success[~blocked].sum()), int((~blocked).sum())),
    }
    if base is not None:
        base_rows, base_success = base
        only_this = int((success & ~base_success).sum())
        only_base = int((base_success & ~success).sum())
        diff = tsr - np.array([float(r["TSR"]) for r in base_rows])  # type: ignore[arg-type]
        out["vs_baseline"] = {"only_this": only_this, "only_baseline": only_base,
                              "mcnemar_p": float(f"{mcnemar_exact(only_this, only_base):.6g}"),
                              "seeds_better": int((diff > 0).sum()), "seeds_worse": int((diff < 0).sum()),
                              "TSR_diff_mean": round(float(diff.mean()), 2)}
    return out


def _json_safe(obj: object) -> object:
    """NaN -> null (strict JSON), recursively."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _plot(summaries: list[dict[str, object]], seeds: Sequence[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for s in summaries:
        ax.plot(list(seeds), s["TSR_per_seed"], marker="o",  # type: ignore[arg-type]
                label=f"{s['checkpoint']} (mean {s['TSR']:.1f} %)")
    ax.set_xlabel("layout set (--seed S)")
    ax.set_ylabel("TSR without shield [%]")
    ax.set_xticks(list(seeds))
    ax.set_ylim(0, 100)
    ax.axhspan(80, 95, color="tab:green", alpha=0.08, label="issue 9 target band")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _write_rows(path: Path, rows: list[dict[str, object]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def select(cfg: SelectConfig, out_dir: Path, *, progress: bool = True) -> list[dict[str, object]]:
    """Evaluate every checkpoint on every seed; write the four outputs; return the summaries."""
    import torch

    from policy.sim_policy import make_policy

    if not cfg.checkpoints:
        raise ValueError("select needs at least one checkpoint")
    if 0 in cfg.seeds:
        raise ValueError("seed 0 is the reported protocol's layout set: never select on it")
    torch.set_num_threads(cfg.threads)
    out_dir.mkdir(parents=True, exist_ok=True)
    lot = load_lot().with_obstacles(lamp_posts=True, curbs=True)
    feats: dict[int, list[AttemptFeatures]] = {
        s: attempt_features(lot, protocol(lot, 1, s, cfg.tasks, cfg.attempts_per_slot)) for s in cfg.seeds}
    rows: list[dict[str, object]] = []
    att_rows: list[dict[str, object]] = []
    summaries: list[dict[str, object]] = []
    base: tuple[list[dict[str, object]], np.ndarray] | None = None
    names = [Path(c).as_posix() for c in cfg.checkpoints]
    bar = tqdm(total=len(names) * len(cfg.seeds), desc="select", unit="run", disable=not progress)
    for name, ck in zip(names, cfg.checkpoints, strict=True):
        per_seed: list[dict[str, object]] = []
        success: list[bool] = []
        all_feats: list[AttemptFeatures] = []
        for s in cfg.seeds:
            ecfg = EvalConfig(rounds=1, random_seed=s, tasks=cfg.tasks, attempts_per_slot=cfg.attempts_per_slot,
                              shield=None, progress=False)
            run = evaluate(lambda ck=ck, s=s: make_policy(seed=s, checkpoint=ck, target=cfg.target), ecfg, lot)
            fs = feats[s]
            row = {"checkpoint": name, "seed": s, **_rates(run.records, fs)}
            per_seed.append(row)
            for r, f in zip(run.records, fs, strict=True):
                success.append(r.outcome == Outcome.TARGET_SUCCESS)
                att_rows.append({"checkpoint": name, "seed": s, "slot": r.slot, "pose": r.pose,
                                 "outcome": OUTCOMES[r.outcome], **asdict(f)})
            all_feats.extend(fs)
            bar.update(1)
            bar.set_postfix(ck=Path(ck).name, seed=s, TSR=row["TSR"])
        rows.extend(per_seed)
        arr = np.array(success, dtype=bool)
        summaries.append(_summary(name, per_seed, arr, all_feats, base))
        if base is None:
            base = (per_seed, arr)
    bar.close()
    _write_rows(out_dir / "select.csv", rows)
    _write_rows(out_dir / "attempts.csv", att_rows)
    doc = {"config": asdict(cfg), "summaries": summaries}
    (out_dir / "select.json").write_text(json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n",
                                         encoding="utf-8")
    _plot(summaries, cfg.seeds, out_dir / "select.png")
    return summaries
