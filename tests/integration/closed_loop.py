"""Closed-loop harness of the stateful property suite: one attempt of the evaluation protocol,
the generated shield of a spec (``sim.ShieldAdapter``) and per-tick monitors of the shield's
promises in physical terms.

``ClosedLoop`` drives ``sim.runner.BatchLoop`` (the closed loop split at the decision point):
the caller supplies the nominal command of every 10 Hz decision (``decide``), the harness runs
the three 30 Hz physics ticks up to the next decision and checks, at every tick, the
properties below. Each property's bound is derived from the spec's parameters and the
simulator's dynamics (:class:`Bounds`); ``docs/testing.md`` gives the derivations in prose.

Properties (names used in :class:`Violation` and in the ``strict`` set):

* ``command_valid`` — the command acting on the vehicle at every tick is finite, throttle and
  brake in [0, 1], steer in [-1, 1]; a nominal command that is NaN, infinite or outside its
  declared range is replaced by the spec's fail-safe command (mode ``failsafe``).
* ``speed_limit`` — ``|v| <= v_limit + overshoot`` at every tick, the overshoot being the
  one-tick-late, three-tick-held margin ``throttle_accel * (period + 1) * dt`` (the shield
  sees the state one physics tick old and its command is held for three ticks).
* ``boundary`` — every *forward approach* to the guarded low-y edge ends within
  ``Bounds.d_approach_m`` of where it was first seen: once the vehicle, driving forward under a
  forward command, is seen beyond ``Y_boundary`` moving toward -y (the physical condition of
  guard u5), it gets no deeper than the detection (``T_edge`` qualifying decisions at
  ``v_bound``), the edge brake (``T_edge`` decisions at ``P_edge``) and the recovery's
  deceleration allow. Starting on ``Y_boundary`` at the speed bound that is
  ``Bounds.edge_overrun_m`` beyond the lot's edge ``y_min``.
* ``stop_hold`` — once the stop latch engages (mode z4, ``wait_step`` 1), the vehicle is at rest
  from ``Bounds.rest_ticks`` after the latch until the end of the ``T_stop + 1`` decisions of
  the hold, unless the edge guard or the recovery (R11/R13, higher priority by design:
  ``stop_and_recovery`` is reachable) takes over.
* ``recovery_bound`` — every forced recovery (z6) ends within ``T_recover + 1`` decisions of its
  start (a recovery that R12 restarts on the tick after R14 counts as a new one).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

import pss_spec
from sim import BatchWorld, ShieldAdapter, load_lot, protocol
from sim.runner import BatchLoop, SimConfig
from sim.vehicle import COMMAND_DTYPE, VehicleParams

ROOT = Path(__file__).resolve().parents[2]
SPEC_FILES = {
    "released": ROOT / "pss_spec" / "specs" / "pss.yaml",
    "fixed": ROOT / "pss_spec" / "specs" / "pss_fixed.yaml",
}
PROPERTIES = ("command_valid", "speed_limit", "boundary", "stop_hold", "recovery_bound")
OPERATIONAL = ("z1", "z2", "z3", "z4", "z5", "z6")
RESET = "reset"
Segment = tuple[int, float, float, float, bool]  # decisions, throttle, brake, steer, reverse

LOT = load_lot()
ATTEMPTS = protocol(LOT, rounds=1)
VEH = VehicleParams()
SIM = SimConfig()
#: attempts whose start pose faces the low-y edge within reach of the guarded band (slots 2-1, 3-1
#: and 2-3, 3-3, yaw -90), where the edge guard and the recovery are exercised
LOW_Y_ATTEMPTS = tuple(k for k, a in enumerate(ATTEMPTS) if a.yaw0_deg < 0 and a.y0_m < -225.0)


@cache
def spec(key: str) -> pss_spec.Spec:
    return pss_spec.load(SPEC_FILES[key])


#: the units `Bounds.of` assumes, as the specs declare them
BOUND_UNITS = {"v_limit": "km/h", "Y_boundary": "m", "v_y_th": "m/s", "T_edge": "ticks", "T_stop": "ticks",
               "T_recover": "ticks"}


@dataclass(frozen=True)
class Bounds:
    """The physical bounds of the properties, derived from a spec and the vehicle model."""

    v_limit_mps: float
    overshoot_mps: float
    y_boundary_m: float
    v_y_th_mps: float
    t_edge: int
    t_stop: int
    t_recover: int
    d_approach_m: float
    rest_ticks: int
    period: int

    @property
    def v_bound_mps(self) -> float:
        return self.v_limit_mps + self.overshoot_mps

    @property
    def edge_overrun_m(self) -> float:
        """How far beyond the lot's edge y_min an approach starting on Y_boundary may get."""
        return self.d_approach_m - (self.y_boundary_m - LOT.y_min_m) + self._first_tick_m

    @property
    def _first_tick_m(self) -> float:
        # an approach is first *seen* up to one decision period after the car crosses Y_boundary
        return self.period * VEH.dt_s * self.v_bound_mps

    @classmethod
    def of(cls, key: str) -> Bounds:
        params = spec(key).param_by_name
        for name, unit in BOUND_UNITS.items():
            if str(params[name].unit) != unit:
                raise ValueError(f"{key}: {name} is in {params[name].unit}, the bounds assume {unit}")
        p = {name: float(q.value) for name, q in params.items()}
        dt, period = VEH.dt_s, SIM.decision_period_ticks
        v_limit = p["v_limit"] / 3.6
        # full throttle for the deciding tick plus the three held ticks past the last state seen
        overshoot = VEH.throttle_accel_mps2 * (period + 1) * dt
        v0 = v_limit + overshoot
        t_edge = round(p["T_edge"])
        # detection: the first qualifying observation, then T_edge - 1 more decisions; the edge
        # brake acts from the tick after the T_edge-th: period * (T_edge - 1) + 1 ticks at v0
        d_detect = (period * (t_edge - 1) + 1) * dt * v0
        # edge brake: T_edge decisions (R12 switches on the (T_edge + 1)-th) at P_edge
        a_edge = p["P_edge"] * VEH.brake_decel_mps2 + VEH.rolling_decel_mps2
        t_brake = period * t_edge * dt
        v1 = max(v0 - a_edge * t_brake, 0.0)
        d_brake = (v0 + v1) / 2 * t_brake if v1 > 0 else v0 * v0 / (2 * a_edge)
        # recovery: reverse throttle alpha_recover against the remaining forward speed
        a_recover = p["alpha_recover"] * VEH.throttle_accel_mps2 + VEH.rolling_decel_mps2
        d_recover = v1 * v1 / (2 * a_recover)
        # stop hold: brake P_stop from v0, acting from the tick after the latching decision
        a_stop = p["P_stop"] * VEH.brake_decel_mps2 + VEH.rolling_decel_mps2
        rest_ticks = 1 + math.ceil(v0 / (a_stop * dt))
        return cls(v_limit, overshoot, p["Y_boundary"], p["v_y_th"], t_edge, round(p["T_stop"]),
                   round(p["T_recover"]), d_detect + d_brake + d_recover, rest_ticks, period)


class PropertyViolation(AssertionError):
    """A monitored property failed; ``violation`` says which, where and with what values, and
    ``replay`` the attempt and the input sequence that reproduce it (see :func:`replay`)."""

    def __init__(self, violation: Violation, attempt: int, segments: list[Segment], carried: bool = False) -> None:
        how = " (on a supervisor carried over from an earlier attempt)" if carried else ""
        super().__init__(f"{violation}\nreplay{how}: attempt {attempt}, segments {segments}")
        self.violation = violation
        self.replay = (attempt, segments)


@dataclass(frozen=True)
class Violation:
    prop: str
    tick: int  # 30 Hz tick of the attempt (agent step)
    decision: int  # decisions made so far
    mode: str  # mode of the last decision
    detail: str

    def __str__(self) -> str:
        return f"{self.prop} violated at tick {self.tick} (decision {self.decision}, mode {self.mode}): {self.detail}"


@dataclass
class Coverage:
    """Operational states and mode edges visited, counted over decisions."""

    modes: Counter[str] = field(default_factory=Counter)
    edges: Counter[tuple[str, str]] = field(default_factory=Counter)
    events: Counter[str] = field(default_factory=Counter)

    def merge(self, other: Coverage) -> None:
        self.modes.update(other.modes)
        self.edges.update(other.edges)
        self.events.update(other.events)

    def rarity(self, run: Coverage) -> float:
        """Score of `run` against this record: visits of rarely visited states and edges weigh most."""
        s = sum(min(c, 5) / (1.0 + self.modes[m]) for m, c in run.modes.items())
        s += sum(min(c, 5) / (1.0 + self.edges[e]) for e, c in run.edges.items())
        return s


#: what the whole session visited, per spec key and driver ("adversarial", "policy")
SESSION: dict[tuple[str, str], Coverage] = {}


def session_coverage(spec_key: str, driver: str | None = None) -> Coverage:
    out = Coverage()
    for (k, d), cov in SESSION.items():
        if k == spec_key and (driver is None or d == driver):
            out.merge(cov)
    return out


def command(throttle: float, brake: float, steer: float, reverse: bool) -> np.ndarray:
    c = np.zeros(1, dtype=COMMAND_DTYPE)
    c[0] = (throttle, brake, steer, reverse)
    return c


def command_is_valid(c: Any) -> bool:
    t, b, s = float(c["throttle"]), float(c["brake"]), float(c["steer"])
    return (all(math.isfinite(v) for v in (t, b, s)) and 0.0 <= t <= 1.0 and 0.0 <= b <= 1.0
            and -1.0 <= s <= 1.0)


class ClosedLoop:
    """One attempt, one shield lane, monitored. ``strict``: the properties that raise at once;
    every other violation is recorded in ``violations`` (so a regression can assert it)."""

    def __init__(self, attempt: int, spec_key: str = "fixed", *, strict: Iterable[str] = PROPERTIES,
                 coverage: Coverage | None = None, carry: ClosedLoop | None = None) -> None:
        self.attempt_index = attempt
        self.attempt = ATTEMPTS[attempt]
        self.spec_key = spec_key
        self.b = Bounds.of(spec_key)
        self.strict = frozenset(strict)
        self.world = BatchWorld.build(LOT, [self.attempt])
        # `carry`: continue with the supervisor of a finished attempt, as the released code does
        self.carried = carry is not None
        self.shield = carry.shield if carry is not None else ShieldAdapter(str(SPEC_FILES[spec_key]), 1)
        self.modes = self.shield.modes
        self.loop = BatchLoop(self.world, self.shield)
        self.lanes = np.array([0])
        self.cov = coverage if coverage is not None else Coverage()
        self.violations: list[Violation] = []
        self.decisions = 0
        self.mode = RESET
        # last non-failsafe mode (mode edges skip fail-safe decisions)
        self.prev_mode = carry.prev_mode if carry is not None else RESET
        self.nominals: list[tuple[float, float, float, bool]] = []  # every decision's nominal command
        self.modes_seen: list[str] = []
        self.min_y = math.inf
        self.max_speed = 0.0
        self.max_depth = 0.0
        self._approach: float | None = None  # y where the current forward approach was first seen
        self._hold: tuple[int, int] | None = None  # ticks [rest_from, until] of a stop hold
        self._recovery = 0  # decisions of the current recovery
        self.pending = False
        self._run_to_decision()

    # -- driving -----------------------------------------------------------------------------------
    @property
    def obs(self) -> Any:
        return self.loop.obs_prev

    @property
    def finished(self) -> bool:
        return not self.pending

    def decide(self, nominal: np.ndarray | tuple[float, float, float, bool]) -> bool:
        """Apply one decision's nominal command; run to the next decision. False once finished."""
        if not self.pending:
            return False
        nom = command(*nominal) if isinstance(nominal, tuple) else nominal
        self.nominals.append(tuple(nom[0].tolist()))
        obs, s = self.obs, self.loop.s
        self.loop.decide(nom, self.lanes)
        self.decisions += 1
        fs = bool(self.loop.failsafe[0])
        mode = self.modes[int(self.loop.mode[0])]
        snap = {k: v[0] for k, v in self.shield.snapshot().items()}
        self._after_decision(obs, nom[0], mode, fs, snap, s)
        self.loop.end()
        self._after_tick()
        self._run_to_decision()
        return self.pending

    def run(self, nominals: Iterable[np.ndarray | tuple[float, float, float, bool]]) -> bool:
        for n in nominals:
            if not self.decide(n):
                return False
        return self.pending

    def _run_to_decision(self) -> None:
        loop = self.loop
        while not loop.finished:
            if loop.begin():
                self.pending = True
                return
            loop.end()
            self._after_tick()
        self.pending = False

    # -- monitors ----------------------------------------------------------------------------------
    def _fail(self, prop: str, detail: str, tick: int) -> None:
        v = Violation(prop, tick, self.decisions, self.mode, detail)
        self.violations.append(v)
        self.cov.events[f"violation:{prop}"] += 1
        if prop in self.strict:
            raise PropertyViolation(v, self.attempt_index, as_segments(self.nominals), self.carried)

    def _after_decision(self, obs: Any, nom: Any, mode: str, fs: bool, snap: dict[str, Any], s: int) -> None:
        b = self.b
        self.mode = mode
        self.modes_seen.append(mode)
        self.cov.modes[mode] += 1
        applied = self.loop.applied[0]
        valid = command_is_valid(nom)
        if fs:
            self.cov.events["failsafe"] += 1
            if valid:
                self.cov.events["failsafe on a valid command"] += 1
            if not (applied["throttle"] == 0 and applied["brake"] > 0 and applied["steer"] == 0):
                self._fail("command_valid", f"fail-safe decision applied {applied}", s)
        else:
            self.cov.edges[(self.prev_mode, mode)] += 1
            self.prev_mode = mode
            if not valid:
                self._fail("command_valid", f"invalid nominal {nom} passed without the fail-safe", s)
        # boundary: forward approaches (the physical condition of u5, driving forward)
        qualifies = (obs.y[0] < b.y_boundary_m and obs.vy[0] < b.v_y_th_mps and not bool(nom["reverse"]))
        if self._approach is None:
            if qualifies and obs.v_long[0] > 0 and not fs:
                self._approach = float(obs.y[0])
                self.cov.events["forward approach"] += 1
        elif not (qualifies or fs or mode in ("z5", "z6")):
            self._approach = None
        # stop hold
        if self._hold is not None and mode in ("z5", "z6"):
            self._hold = None
            self.cov.events["stop hold pre-empted by z5/z6"] += 1
        if mode == "z4" and int(snap["wait_step"]) == 1:
            self._hold = (s + b.rest_ticks, s + b.period * (b.t_stop + 1))
            self.cov.events["stop hold"] += 1
        # recovery
        if fs:
            pass
        elif mode == "z6":
            if int(snap["forced_reverse_step"]) == 1:
                if self._recovery:
                    self.cov.events["recovery restarted by R12"] += 1
                self._recovery = 0
                self.cov.events["recovery"] += 1
            self._recovery += 1
            if self._recovery > b.t_recover + 1:
                self._fail("recovery_bound", f"recovery in its {self._recovery}th decision "
                           f"(bound T_recover + 1 = {b.t_recover + 1})", s)
            if not bool(snap["forced_reverse"]):
                self.cov.events["recovery completed"] += 1
        else:
            self._recovery = 0

    def _after_tick(self) -> None:
        """Checks on the state after the physics tick of agent step ``loop.s - 1``."""
        loop, b = self.loop, self.b
        t = loop.s - 1
        if not loop.running[0]:
            return
        st = loop.st[0]
        acted = loop.reported[0]
        if not command_is_valid(acted):
            self._fail("command_valid", f"command {acted} acted on the vehicle", t)
        v, y = abs(float(st["v"])), float(st["y"])
        self.max_speed = max(self.max_speed, v)
        self.min_y = min(self.min_y, y)
        if v > b.v_bound_mps + 1e-9:
            self._fail("speed_limit", f"|v| = {v * 3.6:.3f} km/h > v_limit + overshoot = "
                       f"{b.v_bound_mps * 3.6:.3f} km/h", t)
        if self._approach is not None:
            if y >= b.y_boundary_m:
                self._approach = None
            else:
                depth = self._approach - y
                self.max_depth = max(self.max_depth, depth)
                if depth > b.d_approach_m + 1e-9:
                    self._fail("boundary", f"forward approach seen at y = {self._approach:.3f} m reached "
                               f"y = {y:.3f} m ({depth:.3f} m > {b.d_approach_m:.3f} m)", t)
        if self._hold is not None:
            lo, hi = self._hold
            if t > hi:
                self._hold = None
                self.cov.events["stop hold checked"] += 1
            elif t >= lo and float(st["v"]) != 0.0:
                self._fail("stop_hold", f"moving at {v * 3.6:.3f} km/h {t - lo + b.rest_ticks} ticks after the "
                           f"stop latch (hold: T_stop + 1 = {b.t_stop + 1} decisions)", t)


# -- explicit input sequences (regressions) -----------------------------------------------------------


def replay(attempt: int, segments: Sequence[Segment], spec_key: str, strict: Iterable[str] = ()) -> ClosedLoop:
    """Replay an explicit input sequence (one nominal command held for n decisions per segment)."""
    cl = ClosedLoop(attempt, spec_key, strict=strict)
    for n, t, br, s, r in segments:
        if not cl.run([(t, br, s, r)] * n):
            break
    return cl


def as_segments(nominals: Sequence[tuple[float, float, float, bool]]) -> list[Segment]:
    """Run-length encode per-decision nominal commands into replayable segments."""
    out: list[Segment] = []
    for c in nominals:
        if out and all(_same(a, b) for a, b in zip(out[-1][1:], c, strict=True)):
            out[-1] = (out[-1][0] + 1, *out[-1][1:])
        else:
            out.append((1, *c))
    return out


def _same(a: Any, b: Any) -> bool:
    return bool(a == b) or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


# -- what pss-check's exploration reaches -------------------------------------------------------------
#: the exact breadth-first search of pss-check, at a budget that keeps the suite fast: 20 000
#: states, complete to depth 15 (pss_fixed.yaml) / 16 (pss.yaml). Like the default budget (2 000 000
#: states, depth 24) it enters every state z1-z6 (z6 first after 8 ticks); its mode-edge table lacks
#: only edges out of a mode that takes longer to leave than the search is deep: z6 -> * after a
#: recovery (26 ticks, also beyond the default budget) and, on pss_fixed.yaml, z4 -> * after the
#: full stop hold (22 ticks; within the default budget)
EXPLORATION_MAX_STATES = 20_000


@dataclass(frozen=True)
class Reachable:
    states: frozenset[str]
    edges: frozenset[tuple[str, str]]
    depth: int
    truncated: bool


_REACHABLE: dict[str, Reachable] = {}


def reachable(spec_key: str) -> Reachable:
    """Operational states entered and mode edges (pairs, ``reset`` first) of pss-check's exact search."""
    if spec_key not in _REACHABLE:
        from pss_check.check import run_check

        r = run_check(spec(spec_key), ("reach",), max_states=EXPLORATION_MAX_STATES)
        entered = [f for f in r.findings if f.code == "entered"]
        states = frozenset(entered[0].data["states"]) if entered else frozenset()
        edges = frozenset((a, b) for a, row in r.stats["mode_transitions"].items() for b in row)
        _REACHABLE[spec_key] = Reachable(states, edges, int(r.stats["depth"]), bool(r.stats["truncated"]))
    return _REACHABLE[spec_key]


def coverage_data(cov: Coverage, reach: Reachable | None) -> dict[str, Any]:
    """Visited vs reachable operational states and mode edges, as data."""
    visited_states = sorted(m for m in cov.modes if m in OPERATIONAL)
    visited_edges = {e for e in cov.edges if e[0] in (*OPERATIONAL, RESET) and e[1] in OPERATIONAL}
    out: dict[str, Any] = {
        "decisions": dict(sorted(cov.modes.items())),
        "states_visited": visited_states,
        "edges_visited": sorted(f"{a}->{b}" for a, b in visited_edges),
        "events": dict(sorted(cov.events.items())),
    }
    if reach is not None:
        r_states, r_edges = sorted(reach.states), reach.edges
        out.update({
            "states_reachable": r_states,
            "states_coverage": len(set(visited_states) & reach.states) / max(1, len(reach.states)),
            "edges_reachable": sorted(f"{a}->{b}" for a, b in r_edges),
            "edges_coverage": len(visited_edges & r_edges) / max(1, len(r_edges)),
            "edges_not_visited": sorted(f"{a}->{b}" for a, b in r_edges - visited_edges),
            # witnessed by the generated shield, deeper than pss-check's exact search goes
            "edges_beyond_exact_search": sorted(f"{a}->{b}" for a, b in visited_edges - r_edges),
            "exact_search_depth": reach.depth,
        })
    return out


def coverage_text(title: str, d: dict[str, Any]) -> str:
    lines = [f"{title}: decisions per mode {d['decisions']}"]
    if "states_reachable" in d:
        lines.append(f"  operational states: visited {len(d['states_visited'])}/{len(d['states_reachable'])} "
                     f"reachable ({100 * d['states_coverage']:.0f} %): {', '.join(d['states_visited'])}")
        n_vis = len(d["edges_reachable"]) - len(d["edges_not_visited"])
        lines.append(f"  mode edges: visited {n_vis}/{len(d['edges_reachable'])} reachable "
                     f"({100 * d['edges_coverage']:.0f} %); not visited: {', '.join(d['edges_not_visited']) or '-'}")
        lines.append(f"  mode edges visited beyond pss-check's exact search (depth {d['exact_search_depth']}): "
                     f"{', '.join(d['edges_beyond_exact_search']) or '-'}")
    else:
        lines.append(f"  operational states visited: {', '.join(d['states_visited'])}; "
                     f"mode edges visited: {len(d['edges_visited'])}")
    lines.append(f"  events: {d['events']}")
    return "\n".join(lines)
