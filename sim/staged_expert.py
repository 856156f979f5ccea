"""The policy's demonstrator: ExpertPolicy with one staging pose per slot, re-planned off its path.

:class:`sim.expert.ExpertPolicy` with a *canonical* staging pose, re-planning from the current
pose when the car is off its path.

Why (docs/policy.md): the planner behind :class:`ExpertPolicy` picks its staging pose (where the
rear-in manoeuvre stops and reverses) by the cost of the whole path from the attempt's start, so
two attempts passing the same pose may go on or stop and reverse there. A memoryless imitator
(the Transformer sees one BEV frame, the target and the unsigned speed) cannot learn that, and
DAgger labels from a plan the car is metres away from are poor. Here:

* the staging pose is fixed per slot, travel direction and layout — the cheapest staging pose of
  the planner's grid from which a cusp-free reverse reaches the slot, reached from a *canonical*
  approach pose ``approach_m`` before the slot in the aisle, never from the start — so every
  attempt at a slot reverses at the same place;
* the plan is start -> staging pose -> slot (the planner's rules: collision margins large first,
  the approach rule of the released supervisor), the full planner only where that is infeasible;
* where the opposite row's parked cars block every plain swing (the narrow end slots, 72 of the
  384 evaluation poses), ``fallback_pre_arc_deg`` (off by default) tries a swing after a first arc
  toward the row instead of the full planner, driven at ``fallback_v_forward_mps`` (at the
  expert's 1.6 m/s the lag at the inflection between the arcs hit a parked car in 20 of those 72);
* when the tracked pose is more than ``replan_lat_m`` or ``replan_yaw_deg`` off the path (the
  states DAgger visits), the expert re-plans from where the car is: through the staging pose while
  on the first run, straight into the slot after it (staging pose as fall-back); where neither is
  collision-free it keeps its path and tries again ``retry_decisions`` later (the full planner
  is too slow to run per decision, ~0.1 s).

Tracking, speed profile and the human command grid are ExpertPolicy's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from sim.batch import BatchWorld, Observation
from sim.expert import ExpertConfig, ExpertPolicy
from sim.planner import (
    Path,
    _approach_ok,
    _collision_free,
    _concat,
    _rs,
    sample_rs,
)
from sim.vehicle import VehicleParams

__all__ = ["StagedExpert", "StagedExpertConfig"]


@dataclass(frozen=True)
class _Stage:
    """A staging pose and the arc that reaches it from the aisle line (rear-axle frame)."""

    pose: tuple[float, float, float]
    x_line: float  # rear-axle x of the aisle line [m]
    y_arc: float  # rear-axle y where the arc starts [m]
    radius_m: float
    theta_rad: float  # the turn away from the row
    sgn: float  # +1: turning away from the row is a left turn
    travel: float  # +1 toward +y
    pre_rad: float = 0.0  # a first arc toward the row (room for the swing in a narrow aisle)
    fallback: bool = False  # found by the fallback_pre_arc_deg pass: driven at fallback_v_forward_mps


@dataclass(frozen=True)
class _Seg:
    """A path segment in rsplan's shape, for sim.planner.sample_rs."""

    type: str
    direction: int
    length: float
    turn_radius: float


@dataclass(frozen=True)
class StagedExpertConfig:
    approach_m: float = 5.0  # canonical approach pose: this far before the slot, in the aisle [m]
    replan_lat_m: float = 0.5  # re-plan when this far off the path [m]
    replan_yaw_deg: float = 15.0  # ... or this far off its heading [deg]
    retry_decisions: int = 5  # after a failed re-plan, wait this many decisions before the next
    # staging poses tried: one arc away from the row, starting this far past the slot centre
    # along the travel direction [m] (every start is before the slot), turning by this much [deg]
    arc_starts_m: tuple[float, ...] = tuple(float(v) for v in np.arange(0.0, 7.01, 0.5))
    arc_deg: tuple[float, ...] = (20.0, 30.0, 40.0, 50.0, 60.0)
    # ... optionally after a first arc toward the row of this much [deg] (room in a narrow aisle).
    # Off: with it, tracking lag at the inflection
    # hit a parked car in 2 of the 96 evaluation poses (8 of 384); without it every evaluation
    # attempt parks and the poses with no such staging fall back to the start-pose plan.
    pre_arc_deg: tuple[float, ...] = (0.0,)
    # ... and only where none of those is collision-free (the opposite row occupied beside the
    # slot): the swing after a first arc toward the row of this much [deg]
    fallback_pre_arc_deg: tuple[float, ...] = ()
    fallback_margins_m: tuple[float, ...] = ()  # their collision margins; () = the planner's
    # forward cruise speed through such a staging pose: the expert's 1.6 m/s lags at the
    # inflection between the two arcs
    fallback_v_forward_mps: float = 1.0
    nominal_arc_m: float = 2.5  # preferred arc start past the slot [m]
    stage_radii_m: tuple[float, ...] = (4.0, 3.3)  # the manoeuvre's arcs, large first
    expert: ExpertConfig = field(default_factory=ExpertConfig)


_STAGE_CACHE: dict[tuple, _Stage | None] = {}


class StagedExpert(ExpertPolicy):
    """BatchPolicy: rear-in through a canonical staging pose, re-planned when off the path."""

    def __init__(self, cfg: StagedExpertConfig | None = None, vehicle: VehicleParams | None = None) -> None:
        self.staged = cfg or StagedExpertConfig()
        super().__init__(self.staged.expert, vehicle)
        self.stage: dict[int, _Stage | None] = {}
        self.replans = 0
        self._retry: dict[int, int] = {}  # lane -> decisions to wait before the next re-plan

    # -- geometry of one lane -------------------------------------------------------------------
    def _goal(self, world: BatchWorld, i: int) -> tuple[tuple[float, float, float], float, float]:
        """(rear-axle goal pose, slot x, row side)."""
        half_wb = self.p.wheelbase_m / 2.0
        gx, gy = (float(v) for v in world.target_xy[i])
        row_side = 1.0 if gx > world.lot.aisle_x_m else -1.0
        gyaw = math.pi if row_side > 0 else 0.0
        return (gx - half_wb * math.cos(gyaw), gy - half_wb * math.sin(gyaw), gyaw), gx, row_side

    def staging_pose(self, world: BatchWorld, i: int) -> tuple[float, float, float] | None:
        """Lane ``i``'s staging pose (rear axle x, y [m], yaw [rad]) as this configuration finds it
        (cached per slot, travel direction and layout), or None where every swing is blocked and the
        expert falls back to the start-pose plan."""
        st = self._stage(world, i)
        return None if st is None else st.pose

    def _stage(self, world: BatchWorld, i: int) -> _Stage | None:
        a, lot = world.attempts[i], world.lot
        travel = 1.0 if math.sin(float(world.start[i][2])) > 0 else -1.0  # +1: toward +y
        key = (tuple(world.target_xy[i]), travel, a.seed, lot.lamp_posts_enabled, lot.curbs_enabled,
               self.staged, self.p)
        if key not in _STAGE_CACHE:
            _STAGE_CACHE[key] = self._search_stage(world, i, travel)
        return _STAGE_CACHE[key]

    def _search_stage(self, world: BatchWorld, i: int, travel: float) -> _Stage | None:
        """The staging pose: the end of a fixed manoeuvre entered from the aisle line at a fixed
        point past the slot — an optional arc toward the row (room in a narrow aisle), then an arc
        away from it — so that from every start on that line the forward run is straight + the
        same manoeuvre; the preferred such pose with a cusp-free reverse into the slot."""
        pc, lot, obs = self.cfg.planner, world.lot, world.obstacles[i]
        half_wb = self.p.wheelbase_m / 2.0
        goal, gx, row_side = self._goal(world, i)
        gy = float(world.target_xy[i][1])
        yaw_a = travel * math.pi / 2
        x_line = lot.aisle_x_m - half_wb * math.cos(yaw_a)  # rear axle on the aisle line
        # the approach pose (ego origin) stays inside the lot's y bounds, where attempts start
        y_app = min(max(gy - travel * self.staged.approach_m, lot.y_min_m), lot.y_max_m)
        app = (x_line, y_app - half_wb * math.sin(yaw_a), yaw_a)
        sgn = travel * row_side  # +1: the turn away from the row is a left turn
        # preference, not cost: the gentlest swing (smallest turn, larger radius) starting nearest
        # nominal_arc_m past the slot — so most layouts of a slot share one manoeuvre and the
        # policy can tell from the BEV where the others differ
        def order(pres: tuple[float, ...]) -> list[tuple[float, float, float, float]]:
            return sorted(((pre, dyaw, radius, a_m) for pre in pres for dyaw in self.staged.arc_deg
                           for radius in self.staged.stage_radii_m for a_m in self.staged.arc_starts_m),
                          key=lambda t: (t[0] + t[1], -t[2], abs(t[3] - self.staged.nominal_arc_m), t[3]))

        for fallback, pres, margins in (
                (False, self.staged.pre_arc_deg, pc.margins_m),
                (True, self.staged.fallback_pre_arc_deg, self.staged.fallback_margins_m or pc.margins_m)):
            for margin in margins:
                for pre, dyaw, radius, a_m in order(pres):
                    y0 = gy + travel * a_m - half_wb * math.sin(yaw_a)
                    st = _Stage((0.0, 0.0, 0.0), x_line, y0, radius, math.radians(pre + dyaw), sgn, travel,
                                math.radians(pre), fallback)
                    arc = self._line_arc(st, (x_line, y0, yaw_a))
                    st = dataclasses.replace(st, pose=(float(arc.x[-1]), float(arc.y[-1]), float(arc.yaw[-1])))
                    b = _rs(st.pose, goal, radius, pc.step_m)
                    if b.cusps or b.direction[-1] > 0 or not _approach_ok(b, gx, half_wb):
                        continue
                    if _collision_free(_concat(self._line_arc(st, app), b), obs, self.p, margin, lot):
                        return st
        return None

    def _line_arc(self, st: _Stage, start: tuple[float, float, float]) -> Path:
        """Straight along the aisle line to the arc, then the arc to the staging pose."""
        ahead = (st.y_arc - start[1]) * st.travel
        away, toward = ("left", "right") if st.sgn > 0 else ("right", "left")
        segs = [_Seg("straight", 1, max(ahead, 0.0), st.radius_m),
                _Seg(toward, 1, st.radius_m * st.pre_rad, st.radius_m),
                _Seg(away, 1, st.radius_m * st.theta_rad, st.radius_m)]
        return sample_rs(start, segs, self.cfg.planner.step_m)

    def _on_line(self, st: _Stage, start: tuple[float, float, float]) -> bool:
        """On the aisle line, heading along it, before the arc (0.05 m, 1 degree)."""
        dyaw = (start[2] - st.travel * math.pi / 2 + math.pi) % (2 * math.pi) - math.pi
        return (abs(start[0] - st.x_line) < 0.05 and abs(dyaw) < math.radians(1.0)
                and (st.y_arc - start[1]) * st.travel > 0.0)

    def _via(self, world: BatchWorld, i: int, start: tuple[float, float, float], through_stage: bool
             ) -> Path | None:
        """Collision-free path from the rear-axle pose `start`: through the staging pose, or
        straight into the slot; None when neither radius nor margin gives one."""
        pc, lot, obs = self.cfg.planner, world.lot, world.obstacles[i]
        goal, gx, _ = self._goal(world, i)
        st = self.stage.get(i)
        for margin in pc.margins_m:
            for radius in pc.radii_m:
                if through_stage and st is not None:
                    first = (self._line_arc(st, start) if self._on_line(st, start)
                             else _rs(start, st.pose, radius, pc.step_m))
                    cand = _concat(first, _rs(st.pose, goal, st.radius_m, pc.step_m))
                elif not through_stage:
                    cand = _rs(start, goal, radius, pc.step_m)
                else:
                    return None
                if (cand.direction[-1] < 0 and _collision_free(cand, obs, self.p, margin, lot)
                        and _approach_ok(cand, gx, self.p.wheelbase_m / 2.0)):
                    return Path(cand.x, cand.y, cand.yaw, cand.direction, cand.kappa, cand.s, margin)
        return None

    # -- ExpertPolicy hooks ---------------------------------------------------------------------
    def _v_forward(self, lanes: np.ndarray) -> np.ndarray | float:
        slow = np.array([(st := self.stage.get(int(i))) is not None and st.fallback for i in lanes], dtype=bool)
        return np.where(slow, self.staged.fallback_v_forward_mps, self.cfg.v_forward_mps)

    def _plan(self, world: BatchWorld, i: int) -> Path:
        self.stage[i] = self._stage(world, i)
        x0, y0, yaw0 = (float(v) for v in world.start[i])
        half_wb = self.p.wheelbase_m / 2.0
        start = (x0 - half_wb * math.cos(yaw0), y0 - half_wb * math.sin(yaw0), yaw0)
        path = self._via(world, i, start, through_stage=True)
        return path if path is not None else super()._plan(world, i)

    def act(self, obs: Observation, lanes: np.ndarray) -> np.ndarray:
        cmd = super().act(obs, lanes)
        li = np.asarray(lanes, dtype=np.int64)
        off = (~self.finished[li]) & ((np.abs(self.e_lat) > self.staged.replan_lat_m)
                                      | (np.abs(self.e_yaw) > math.radians(self.staged.replan_yaw_deg)))
        if not off.any():
            return cmd
        p, world = self.p, obs.world
        half_wb = p.wheelbase_m / 2.0
        replanned = []
        for j in np.nonzero(off)[0]:
            i = int(li[j])
            yaw = math.radians(float(obs.yaw[i]))
            start = (float(obs.x[i]) - half_wb * math.cos(yaw), float(obs.y[i]) - half_wb * math.sin(yaw), yaw)
            if self._retry.get(i, 0) > 0:  # the last re-plan from near here failed: wait
                self._retry[i] -= 1
                continue
            first = self.run[i] == 0 and self.n_runs[i] > 1
            path = self._via(world, i, start, through_stage=bool(first))
            if path is None:
                path = self._via(world, i, start, through_stage=not first)
            if path is None:  # keep tracking the old path; the full planner is too slow per decision
                self._retry[i] = self.staged.retry_decisions
                continue
            self._install(i, path)
            replanned.append(j)
        if replanned:
            self.replans += len(replanned)
            sel = np.array(replanned, dtype=np.int64)
            again = super().act(obs, li[sel])
            cmd[sel] = again
        return cmd
