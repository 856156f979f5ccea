"""One unit of the study: one configuration's attempts of one round, with the released
supervisor's carried state reproduced exactly.

The released supervisor is one instance for the whole run: an attempt starts in the discrete
state the previous attempt ended in (reference 6.2), so the attempts form a chain. Run in
sequence (`exec_mode="sequential"`, as `sim.evaluate` does), each attempt is a one-lane batch.
The default, `exec_mode="speculative"`, computes the same chain with lanes:

1. every attempt whose start state is not known yet is guessed (`_Carry.guess`: its
   predecessor's guessed start, with the variables that the predecessor's closest earlier run
   changed taken from that run's final state, and a carried variable that does not hold over an
   attempt - a stop or recovery latch, cleared during its hold - replaced as that run replaced
   it); all guessed attempts run as lanes of one batch, each shield lane restored to its guessed
   start state;
2. each lane's final shield state is taken after its last decision (`BatchShield.snapshot`);
3. a forward sweep accepts attempt i when its start equals attempt i-1's accepted final state
   (attempt 0 starts from the unit's given state); every attempt after the first mismatch is
   guessed again and rerun, unless a run from exactly that start is already cached;
4. repeat until every attempt is accepted.

Each pass accepts at least the first mismatching attempt (its predecessor is accepted, so its
start is exact), so the loop ends after at most n passes, and at the fixpoint every attempt
ran from the state the sequential run would hand it: the records equal the sequential ones.
This needs a policy whose commands for a lane depend only on that lane's attempt and
observations (true of the expert; a batched network must not mix lanes), the same condition
under which a batch evaluation equals one attempt at a time.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim.batch import BatchWorld
from sim.evaluate import records_from
from sim.metrics import AttemptRecord
from sim.protocol import Attempt
from sim.runner import BatchLoop, BatchPolicy, SimConfig, run_batch
from sim.shield import ShieldAdapter
from sim.world import LotMap, load_lot

from .stats import CHANNELS, Interference

__all__ = ["AttemptResult", "ShieldSpec", "StateKey", "UnitResult", "UnitTask", "build_policy", "run_unit"]

#: a shield's discrete state as a hashable tuple of Python scalars, in the spec's variable order
StateKey = tuple[Any, ...]
#: a cached run: (index of the attempt in its unit, start state)
RunKey = tuple[int, "StateKey | None"]
#: progress callback: (unit id, event, value); events "pass" (lanes in the new pass), "lanes"
#: (lanes finished since the last report), "frame" (the pass's simulated frame, every 30th)
Progress = Callable[[str, str, int], None]


@dataclass(frozen=True)
class ShieldSpec:
    """How a configuration's shield is made: a spec, then ablations, then parameter values."""

    spec: str = "default"  # "default" (pss.yaml), "fixed" (pss_fixed.yaml), or a spec path
    ablate: tuple[str, ...] = ()
    params: tuple[tuple[str, str], ...] = ()

    def build(self) -> Any:
        """The transformed `pss_spec.Spec` (raises `pss_spec.SpecError`)."""
        import pss_spec

        path = {"default": pss_spec.DEFAULT_SPEC, "fixed": pss_spec.FIXED_SPEC}.get(self.spec, self.spec)
        spec = pss_spec.load(path)
        spec = pss_spec.ablate(spec, self.ablate, origin="--ablate")
        return pss_spec.with_parameters(spec, dict(self.params), origin="--set")


@dataclass(frozen=True)
class UnitTask:
    """Everything a worker needs to run one unit (picklable)."""

    unit_id: str
    policy: str
    faults: str | None
    seed: int
    shield: ShieldSpec | None
    attempts: tuple[Attempt, ...]
    first_start: StateKey | None = None  # None: the spec's initial state
    shield_state: str = "carried"  # or "reset" (every attempt from the initial state)
    exec_mode: str = "speculative"  # or "sequential"
    lamp_posts: bool = True
    curbs: bool = True
    checkpoint: str | None = None  # passed to a policy factory that takes 'checkpoint'
    cache: dict[RunKey, AttemptResult] = field(default_factory=dict)


@dataclass(frozen=True)
class AttemptResult:
    index: int  # position in the unit's attempts
    start: StateKey | None  # shield state before the first decision (None without a shield)
    final: StateKey | None  # shield state after the last decision
    record: AttemptRecord
    interference: Interference


@dataclass
class UnitResult:
    unit_id: str
    first_start: StateKey | None
    chain: list[AttemptResult]  # the accepted result of every attempt, in order
    cache: dict[RunKey, AttemptResult]
    passes: int
    lanes_run: int
    wall_s: float
    modes: tuple[str, ...]
    variables: tuple[str, ...]
    memo_hits: int = 0  # lane decisions answered by the policy's decision memo in this run
    memo_misses: int = 0  # lane decisions that ran the network

    @property
    def final(self) -> StateKey | None:
        return self.chain[-1].final if self.chain else self.first_start


# ---- per-process caches (a worker runs many units) -----------------------------------------
_POLICIES: dict[tuple[str, str | None, int, str | None], BatchPolicy] = {}
_LOTS: dict[tuple[bool, bool], LotMap] = {}
_SPECS: dict[ShieldSpec, Any] = {}
_MEMOS: dict[str | None, Any] = {}  # checkpoint -> the transformer's shared memo


def build_policy(name: str, faults: str | None, seed: int, checkpoint: str | None = None,
                 memo: Any = True) -> BatchPolicy:
    """`sim.cli.load_policy_factory(name)` called with the `faults`, `seed` and `checkpoint`
    it accepts (faults or a checkpoint it does not accept are an error), and `memo` where it
    takes one (the transformer: True, or a `policy.decision_memo.DecisionMemo` to share)."""
    from sim.cli import load_policy_factory

    factory = load_policy_factory(name)
    kw: dict[str, Any] = {}
    params = _parameters(factory)
    if "seed" in params:
        kw["seed"] = seed
    if faults is not None:
        if "faults" not in params:
            raise ValueError(f"policy {name!r} takes no perception faults (its factory has no 'faults' argument)")
        kw["faults"] = faults
    if checkpoint is not None:
        if "checkpoint" not in params:
            raise ValueError(f"policy {name!r} takes no checkpoint")
        kw["checkpoint"] = checkpoint
    if "memo" in params:
        kw["memo"] = memo
    return factory(**kw)


def _parameters(factory: Callable[..., Any]) -> set[str]:
    try:
        return set(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        return set()


def _cached_policy(task: UnitTask) -> BatchPolicy:
    key = (task.policy, task.faults, task.seed, task.checkpoint)
    if key not in _POLICIES:
        _POLICIES[key] = build_policy(task.policy, task.faults, task.seed, task.checkpoint,
                                      memo=_shared_memo(task.policy, task.checkpoint))
    return _POLICIES[key]


def _shared_memo(policy: str, checkpoint: str | None) -> Any:
    """One decision memo per policy and checkpoint in this process, shared by its fault and seed
    variants (`policy.sim_policy.make_policy`: the memo's values depend on the weights only);
    True (a memo of the policy's own) for a policy that is not the package's transformer."""
    if policy != "transformer":
        return True
    if checkpoint not in _MEMOS:
        from policy.decision_memo import DecisionMemo

        _MEMOS[checkpoint] = DecisionMemo()
    return _MEMOS[checkpoint]


def _cached_lot(task: UnitTask) -> LotMap:
    key = (task.lamp_posts, task.curbs)
    if key not in _LOTS:
        _LOTS[key] = load_lot().with_obstacles(lamp_posts=task.lamp_posts, curbs=task.curbs)
    return _LOTS[key]


def _cached_spec(shield: ShieldSpec) -> Any:
    if shield not in _SPECS:
        _SPECS[shield] = shield.build()
    return _SPECS[shield]


def _key(snap: dict[str, np.ndarray], variables: tuple[str, ...], lane: int) -> StateKey:
    return tuple(np.asarray(snap[v])[lane].item() for v in variables)


class _Collector:
    """`on_decide` hook: per-lane interference counters and the shield state after each lane's
    latest decision."""

    def __init__(self, modes: tuple[str, ...], hold_ticks: int, variables: tuple[str, ...],
                 starts: list[StateKey | None]) -> None:
        n = len(starts)
        self.modes, self.hold, self.variables = modes, hold_ticks, variables
        m, c = len(modes), len(CHANNELS)
        self.decisions = np.zeros(n, np.int64)
        self.overridden = np.zeros(n, np.int64)
        self.mode_dec = np.zeros((n, m), np.int64)
        self.mode_ovr = np.zeros((n, m), np.int64)
        self.ch_ovr = np.zeros((n, c), np.int64)
        self.ch_delta = np.zeros((n, c))
        self.ch_abs = np.zeros((n, c))
        self.first = np.full(n, -1, np.int64)
        self.first_geared = np.full(n, -1, np.int64)
        # a lane's state after its latest decision; its start state until it decides
        self.final: dict[str, np.ndarray] | None = None
        if variables:
            self.final = {v: np.array([s[j] for s in starts]) for j, v in enumerate(variables)}  # type: ignore[index]

    def __call__(self, loop: BatchLoop, lanes: np.ndarray, nominal: np.ndarray, cmd: np.ndarray) -> None:
        self.decisions[lanes] += 1
        if loop.shield is None:
            return
        mode = loop.mode[lanes]
        diff = np.stack([nominal[c] != cmd[c] for c in CHANNELS], axis=1)
        any_diff = diff.any(axis=1)
        delta = np.stack([cmd["throttle"] - nominal["throttle"], cmd["brake"] - nominal["brake"],
                          cmd["steer"] - nominal["steer"],
                          cmd["reverse"].astype(float) - nominal["reverse"].astype(float)], axis=1)
        self.overridden[lanes] += any_diff
        np.add.at(self.mode_dec, (lanes, mode), 1)
        np.add.at(self.mode_ovr, (lanes, mode), any_diff.astype(np.int64))
        self.ch_ovr[lanes] += diff
        self.ch_delta[lanes] += delta
        self.ch_abs[lanes] += np.abs(delta)
        tick = loop.s - self.hold
        first = lanes[any_diff & (self.first[lanes] < 0)]
        self.first[first] = tick
        geared = np.asarray(loop.obs_prev.gear)[lanes] != 0
        fg = lanes[any_diff & geared & (self.first_geared[lanes] < 0)]
        self.first_geared[fg] = tick
        if self.final is not None:
            snap = loop.shield.snapshot()
            for v in self.variables:
                self.final[v][lanes] = snap[v][lanes]

    def interference(self, lane: int) -> Interference:
        return Interference(
            self.modes, int(self.decisions[lane]), int(self.overridden[lane]),
            [int(v) for v in self.mode_dec[lane]], [int(v) for v in self.mode_ovr[lane]],
            [int(v) for v in self.ch_ovr[lane]], [float(v) for v in self.ch_delta[lane]],
            [float(v) for v in self.ch_abs[lane]], [int(self.first[lane])], [int(self.first_geared[lane])])


class _Unit:
    def __init__(self, task: UnitTask, progress: Progress | None) -> None:
        self.task = task
        self.progress = progress
        self.lot = _cached_lot(task)
        self.policy = _cached_policy(task)
        self.spec = _cached_spec(task.shield) if task.shield is not None else None
        self.sim = SimConfig()
        if self.spec is not None:
            probe = ShieldAdapter(self.spec, 1)
            self.modes: tuple[str, ...] = probe.modes
            self.variables: tuple[str, ...] = probe.variables
            self.initial: StateKey | None = _key(probe.snapshot(), self.variables, 0)
            kinds = {v.name: v.kind for v in self.spec.variables}
            self.holds_prior: tuple[bool, ...] = tuple(kinds.get(v) == "value" for v in self.variables)
        else:
            self.holds_prior = ()
            self.modes, self.variables, self.initial = ("z1",), (), None
        self.lanes_run = 0

    def run_lanes(self, idx: list[int], starts: list[StateKey | None]) -> list[AttemptResult]:
        """Run the attempts `idx` as lanes of one batch, shield lanes from `starts`."""
        atts = [self.task.attempts[i] for i in idx]
        world = BatchWorld.build(self.lot, atts)
        shield = None
        if self.spec is not None:
            shield = ShieldAdapter(self.spec, len(atts))
            shield.restore({v: np.array([s[j] for s in starts]) for j, v in enumerate(self.variables)})  # type: ignore[index]
            assert all(_key(shield.snapshot(), self.variables, j) == starts[j] for j in range(len(atts)))
        coll = _Collector(self.modes, self.sim.hold_ticks, self.variables, starts)
        reported = [0]

        def tick(s: int, done: int) -> None:
            if self.progress is None:
                return
            if done > reported[0]:
                self.progress(self.task.unit_id, "lanes", done - reported[0])
                reported[0] = done
            if s % 30 == 0:
                self.progress(self.task.unit_id, "frame", s)

        res = run_batch(world, self.policy, shield, self.sim, on_tick=tick, on_decide=coll)
        self.lanes_run += len(atts)
        recs = records_from(res)
        out = []
        for j, i in enumerate(idx):
            final = _key(coll.final, self.variables, j) if coll.final is not None else starts[j]
            out.append(AttemptResult(i, starts[j], final, recs[j], coll.interference(j)))
        return out

    def run(self) -> UnitResult:
        memo = getattr(self.policy, "memo", None)
        h0, m0 = (memo.hits, memo.misses) if memo is not None else (0, 0)
        res = self._run()
        if memo is not None:
            res.memo_hits, res.memo_misses = memo.hits - h0, memo.misses - m0
        return res

    def _run(self) -> UnitResult:
        t0 = time.perf_counter()
        task = self.task
        n = len(task.attempts)
        first = task.first_start if task.first_start is not None else self.initial
        cache = dict(task.cache)
        passes = 0
        if self.spec is None or task.shield_state == "reset":
            todo = [i for i in range(n) if (i, first) not in cache]
            if todo:
                passes = 1
                self._pass(len(todo))
                for r in self.run_lanes(todo, [first] * len(todo)):
                    cache[(r.index, first)] = r
            chain = [cache[(i, first)] for i in range(n)]
        elif task.exec_mode == "sequential":
            chain = []
            start = first
            for i in range(n):
                if (i, start) not in cache:
                    passes += 1
                    self._pass(1)
                    cache[(i, start)] = self.run_lanes([i], [start])[0]
                chain.append(cache[(i, start)])
                start = chain[-1].final
        elif task.exec_mode == "speculative":
            chain, passes = self._speculate(first, cache)
        else:
            raise ValueError(f"unknown exec_mode {task.exec_mode!r}")
        return UnitResult(task.unit_id, first, chain, cache, passes, self.lanes_run,
                          time.perf_counter() - t0, self.modes, self.variables)

    def _pass(self, lanes: int) -> None:
        if self.progress is not None:
            self.progress(self.task.unit_id, "pass", lanes)

    def _speculate(self, first: StateKey | None, cache: dict[RunKey, AttemptResult]
                   ) -> tuple[list[AttemptResult], int]:
        n = len(self.task.attempts)
        runs: dict[int, list[AttemptResult]] = {}
        for r in cache.values():
            runs.setdefault(r.index, []).append(r)
        carry = _Carry(self.holds_prior, self.initial)
        for r in cache.values():
            carry.observe(r)
        passes = 0
        while True:
            todo: list[int] = []
            starts: list[StateKey | None] = []
            chain: list[AttemptResult] = []
            start, exact = first, True
            for i in range(n):
                hit = cache.get((i, start))
                if hit is not None:
                    if exact:
                        chain.append(hit)
                    start = hit.final
                    continue
                todo.append(i)
                starts.append(start)
                exact = False
                start = carry.guess(runs.get(i, []), start)  # the guess for the next attempt
            if not todo:
                return chain, passes
            passes += 1
            self._pass(len(todo))
            for r in self.run_lanes(todo, starts):
                cache[(r.index, r.start)] = r
                runs.setdefault(r.index, []).append(r)
                carry.observe(r)


#: runs against a variable's prior needed before `_Carry` follows them
MIN_EVIDENCE = 3


class _Carry:
    """How each shield variable behaves when an attempt starts with it away from the value
    its earlier runs started from: kept to the end (``holds``: a value latch such as the
    recovery steer, passed on by an attempt that never sets it) or replaced during the attempt
    (a stop latch and its counter, cleared after the hold). Learnt from the unit's own runs:
    every run that started with a variable away from the spec's initial value and ended with it
    unchanged counts for "holds", one that ended with another value against. The prior is the
    variable's declared kind (``value`` holds; ``flag`` and ``counter`` are replaced), overruled
    only by a clear majority of runs (`holds`). Only a guess: acceptance stays exact."""

    def __init__(self, holds_prior: tuple[bool, ...], initial: StateKey | None) -> None:
        self.prior, self.initial = holds_prior, initial
        self.held = [0] * len(holds_prior)
        self.replaced = [0] * len(holds_prior)

    def observe(self, r: AttemptResult) -> None:
        if r.start is None or r.final is None or self.initial is None:
            return
        for j, (s0, f, i0) in enumerate(zip(r.start, r.final, self.initial, strict=True)):
            if s0 != i0:
                if f == s0:
                    self.held[j] += 1
                else:
                    self.replaced[j] += 1

    def holds(self, j: int) -> bool:
        # a wrong "holds" misleads every later guess of the chain, a wrong "replaced" one attempt:
        # the prior gives way only to a clear majority of at least MIN_EVIDENCE runs
        h, r = self.held[j], self.replaced[j]
        if self.prior[j]:
            return not (r >= MIN_EVIDENCE and r > h)
        return h >= MIN_EVIDENCE and h > 2 * r

    def guess(self, prevs: list[AttemptResult], start: StateKey | None) -> StateKey | None:
        """The guessed final state of an attempt about to run from `start`, from its runs from
        other starts (`prevs`; the one whose start agrees with `start` in most variables)."""
        if not prevs:
            return start  # no run yet: the state is guessed to pass through unchanged
        if start is None:
            return prevs[-1].final
        prev = max(prevs, key=lambda r: sum(a == b for a, b in zip(r.start or (), start, strict=False)))
        return _guess(prev, start, tuple(self.holds(j) for j in range(len(start))))


def _guess(prev: AttemptResult | None, start: StateKey | None,
           holds: tuple[bool, ...] | None = None) -> StateKey | None:
    """The guessed final state of an attempt about to run from `start`, from one run (`prev`,
    from another start): each variable that run changed takes the value it ended with (the
    attempt sets it from any start); each it left alone keeps `start`'s value where that
    variable `holds` (default: all), else the run's final value (the attempt would have
    replaced the carried one too). Only a guess: acceptance is exact (step 3)."""
    if prev is None or start is None or prev.start is None or prev.final is None:
        return start if prev is None else prev.final
    if holds is None:
        holds = (True,) * len(start)
    return tuple(s if (f == s0 and h) else f
                 for f, s0, s, h in zip(prev.final, prev.start, start, holds, strict=True))


def run_unit(task: UnitTask, progress: Progress | None = None) -> UnitResult:
    """Run one unit (in this process); see the module docstring."""
    return _Unit(task, progress).run()
