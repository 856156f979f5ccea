"""The study driver: configurations x rounds as units on an executor, the carried supervisor
state chained exactly across the units, progress bars, results per configuration.

A unit is one configuration's attempts of a group of consecutive rounds (`rounds_per_unit`;
by default all rounds when there are at least as many configurations as workers, so every batch
is as large as possible, else fewer, so that every worker has a unit; one round per unit on
Ray). Units run in parallel. With the released (carried) shield state, unit k starts in the
state unit k-1 ended in: it first runs from the initial state (a guess), and when unit k-1's
exact final state is known and differs, unit k runs again from it, reusing every attempt run it
already has (see `pss_eval.engine`), until every unit starts where its predecessor ended. The
records are then those of one sequential run over all rounds.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from tqdm import tqdm

from sim.metrics import AttemptRecord
from sim.protocol import Attempt, eval_targets, protocol
from sim.world import load_lot

from .configs import Config
from .engine import AttemptResult, RunKey, UnitResult, UnitTask, run_unit
from .executor import StudyExecutor
from .stats import Interference

__all__ = ["ConfigRun", "StudyPlan", "StudyResult", "run_study"]


@dataclass(frozen=True)
class StudyPlan:
    configs: tuple[Config, ...]
    policy: str = "transformer"
    rounds: int = 4
    seed: int = 0  # the protocol's random_seed (layouts) and the policy's seed
    tasks: int | None = None  # first N target slots (None: all 16)
    poses: tuple[int, ...] | None = None  # keep only these pose indices (tests)
    shield_state: str = "carried"  # "carried" (released) or "reset" per attempt
    exec_mode: str = "speculative"  # or "sequential"
    lamp_posts: bool = True
    curbs: bool = True
    checkpoint: str | None = None  # passed to a policy factory that takes it
    rounds_per_unit: int | None = None  # None: automatic (see the module docstring)


@dataclass
class ConfigRun:
    config: Config
    records: list[AttemptRecord]
    interference: Interference | None
    passes: int  # summed over the configuration's units and their reruns
    lanes_run: int  # attempt simulations, speculative reruns included
    unit_runs: int  # units submitted, reruns included
    busy_s: float  # summed wall time of the units' runs
    memo_hits: int = 0  # lane decisions the policy's decision memo answered (no forward pass)
    memo_misses: int = 0  # lane decisions that ran the network


@dataclass
class StudyResult:
    plan: StudyPlan
    runs: dict[str, ConfigRun]
    slots: list[str]
    attempts_per_slot: int
    attempts: list[Attempt]
    wall_s: float
    executor: str
    meta: dict[str, Any] = field(default_factory=dict)


def _work(task: UnitTask, q: Any) -> UnitResult:
    """Executor entry point: one unit, reporting progress on the queue."""

    def report(unit_id: str, event: str, value: int) -> None:
        q.put((unit_id, event, value))

    return run_unit(task, report)


@dataclass
class _Unit:
    config: Config
    round: int  # the unit's index within its configuration (its first round is rounds[0])
    attempts: tuple[Attempt, ...]
    result: UnitResult | None = None
    inflight: Any = None
    exact: bool = False
    cache: dict[RunKey, AttemptResult] = field(default_factory=dict)
    submitted: int = 0
    passes: int = 0
    lanes_run: int = 0
    busy_s: float = 0.0
    memo_hits: int = 0
    memo_misses: int = 0

    @property
    def uid(self) -> str:
        return f"{self.config.name}#{self.round}"


class _Bars:
    def __init__(self, configs: Sequence[Config], per_config: dict[str, int], units: int, enabled: bool) -> None:
        self.enabled = enabled
        self.overall = tqdm(total=units, desc="study (units)", unit="unit", position=0, disable=not enabled)
        self.bars = {c.name: tqdm(total=per_config[c.name], desc=f"{c.name:>22}", unit="att", position=i + 1,
                                  leave=False, disable=not enabled) for i, c in enumerate(configs)}
        self.announced = dict.fromkeys(per_config, 0)
        self.passes: dict[str, int] = {}
        self.frames: dict[str, int] = {}

    def event(self, unit_id: str, event: str, value: int) -> None:
        name = unit_id.rsplit("#", 1)[0]
        bar = self.bars.get(name)
        if bar is None:
            return
        if event == "pass":
            self.announced[name] += value
            self.passes[unit_id] = self.passes.get(unit_id, 0) + 1
            self.frames[unit_id] = 0
            if self.announced[name] > (bar.total or 0):
                bar.total = self.announced[name]
        elif event == "lanes":
            bar.update(value)
            return
        elif event == "frame":
            self.frames[unit_id] = value
        mine = [u for u in self.passes if u.rsplit("#", 1)[0] == name]
        passes = max(self.passes[u] for u in mine)
        frame = max(self.frames.get(u, 0) for u in mine)
        bar.set_postfix_str(f"pass {passes}, t={frame / 30:.0f} s", refresh=True)

    def close(self) -> None:
        for b in self.bars.values():
            b.close()
        self.overall.close()


def _drain(q: Any, bars: _Bars) -> None:
    while True:
        try:
            uid, ev, v = q.get_nowait()
        except Exception:  # queue.Empty, or ray.util.queue.Empty (a subclass)
            return
        bars.event(uid, ev, v)


def run_study(plan: StudyPlan, executor: StudyExecutor, *, progress: bool = True) -> StudyResult:
    """Run every configuration of `plan` on `executor`; see the module docstring."""
    t0 = time.perf_counter()
    lot = load_lot().with_obstacles(lamp_posts=plan.lamp_posts, curbs=plan.curbs)
    attempts = protocol(lot, plan.rounds, plan.seed, plan.tasks)
    if plan.poses is not None:
        attempts = [a for a in attempts if a.pose in plan.poses]
    slots = [lot.slot_ids[i] for i in eval_targets(lot)[: plan.tasks]]
    rpu = plan.rounds_per_unit or _auto_rounds_per_unit(plan, getattr(executor, "workers", None))
    groups = [range(g, min(g + rpu, plan.rounds)) for g in range(0, plan.rounds, rpu)]
    by_group = [tuple(a for a in attempts if a.round in grp) for grp in groups]
    n_units = len(groups)
    units: dict[tuple[str, int], _Unit] = {
        (c.name, k): _Unit(c, k, by_group[k]) for c in plan.configs for k in range(n_units)}
    chained = {c.name: c.shield is not None and plan.shield_state == "carried" for c in plan.configs}
    bars = _Bars(plan.configs, {c.name: len(attempts) for c in plan.configs}, len(units), progress)
    pending: dict[Any, _Unit] = {}
    seen_keys: set[str] = set()

    def submit(u: _Unit, first_start: Any) -> None:
        task = UnitTask(u.uid, plan.policy, u.config.faults, plan.seed, u.config.shield, u.attempts,
                        first_start=first_start, shield_state=plan.shield_state, exec_mode=plan.exec_mode,
                        lamp_posts=plan.lamp_posts, curbs=plan.curbs, checkpoint=plan.checkpoint,
                        cache=dict(u.cache))
        key = repr((plan.policy, u.config.faults, plan.seed, plan.checkpoint))
        # the first unit of a policy key fills that worker's decision memo; later ones mostly reuse it
        cost = 0.25 if key in seen_keys else 1.0
        seen_keys.add(key)
        u.inflight = executor.submit(_work, task, affinity=key, cost=cost)
        u.submitted += 1
        pending[u.inflight] = u

    def accept(u: _Unit) -> None:
        if not u.exact:
            u.exact = True
            bars.overall.update(1)

    def resolve(name: str) -> None:
        for r in range(n_units):
            u = units[(name, r)]
            if u.inflight is not None or u.result is None:
                return
            if r == 0 or not chained[name]:
                accept(u)
                continue
            prev = units[(name, r - 1)]
            if not prev.exact or prev.result is None:
                return
            if u.result.first_start == prev.result.final:
                accept(u)
                continue
            submit(u, prev.result.final)
            return

    try:
        for u in units.values():
            submit(u, None)
        while pending:
            done = executor.wait_any(list(pending), timeout=0.2)
            _drain(executor.queue, bars)
            for h in done:
                u = pending.pop(h)
                u.inflight = None
                res: UnitResult = executor.result(h)
                u.result = res
                u.cache.update(res.cache)
                u.passes += res.passes
                u.lanes_run += res.lanes_run
                u.busy_s += res.wall_s
                u.memo_hits += res.memo_hits
                u.memo_misses += res.memo_misses
                resolve(u.config.name)
        _drain(executor.queue, bars)
    finally:
        bars.close()
    runs: dict[str, ConfigRun] = {}
    for c in plan.configs:
        us = [units[(c.name, k)] for k in range(n_units)]
        chain = [a for u in us for a in (u.result.chain if u.result else [])]
        inter = None
        if c.shield is not None and us[0].result is not None:
            inter = Interference(us[0].result.modes)
            for a in chain:
                inter.add(a.interference)
        runs[c.name] = ConfigRun(c, [a.record for a in chain], inter, sum(u.passes for u in us),
                                 sum(u.lanes_run for u in us), sum(u.submitted for u in us),
                                 sum(u.busy_s for u in us), sum(u.memo_hits for u in us),
                                 sum(u.memo_misses for u in us))
    return StudyResult(plan, runs, slots, lot.eval.attempts_per_slot, attempts, time.perf_counter() - t0,
                       executor.name, {"rounds_per_unit": rpu, "units_per_configuration": n_units})


def _auto_rounds_per_unit(plan: StudyPlan, workers: int | None) -> int:
    """All rounds in one unit when every worker gets a configuration; fewer, so that there are
    at least as many units as workers; one round per unit when the worker count is unknown."""
    if workers is None:
        return 1
    n = len(plan.configs)
    if n >= workers:
        return plan.rounds
    return max(1, plan.rounds * n // workers)
