"""Expert policy: rear-in Reeds-Shepp plan per attempt, tracked by a reversing-capable
path-following controller with a speed profile under the 7.5 km/h shield limit.

Lateral law (rear-axle reference, arc length sigma): forward kappa = kappa_ref - k_lat*e_lat
- k_yaw*e_yaw; reverse kappa = kappa_ref - k_lat*e_lat + k_yaw*e_yaw (both stable for
k_lat, k_yaw > 0); steer = atan(L*kappa) / max_steer. Vectorised over lanes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.batch import BatchWorld, Observation
from sim.planner import Path, PlannerConfig, plan_rear_in
from sim.vehicle import VehicleParams, new_commands

__all__ = ["ExpertConfig", "ExpertPolicy"]


@dataclass(frozen=True)
class ExpertConfig:
    k_lat_per_m2: float = 1.2
    k_yaw_per_m: float = 2.2
    v_forward_mps: float = 1.6  # 5.8 km/h
    v_reverse_mps: float = 1.1  # 4.0 km/h
    v_min_mps: float = 0.3
    decel_plan_mps2: float = 0.6
    stop_tol_m: float = 0.12  # a run counts as completed this close to its end
    predict_s: float = 2.5 / 30.0  # one tick old input + half of the 3-tick hold
    # the human expert's command grid (reference 5.2): the policy learns from these values
    throttle_max: float = 0.5
    throttle_step: float = 0.05
    brake_step: float = 0.2  # brake in {0, 0.2, ..., 1.0}
    steer_max: float = 0.7
    steer_step: float = 0.1
    # Labelling a learner's states (policy.dagger): what the expert's command depends on should be
    # what the learner perceives (one BEV frame, the *unsigned* speed). Both off: the demonstrator.
    # go_at_cusp: on the decision a run is completed standing, command the next run's first
    # command instead of one more full brake (a standing car at a cusp is otherwise labelled
    # "brake" once and "go" once from the same frame).
    go_at_cusp: bool = False
    # wrong_way_throttle: moving against the run's direction, throttle in the run's direction (in
    # sim.vehicle this decelerates the car to a stop and then drives it) instead of a full brake,
    # whose trigger is the sign of the velocity the learner cannot see.
    wrong_way_throttle: bool = False
    planner: PlannerConfig = field(default_factory=PlannerConfig)


_PLAN_CACHE: dict[tuple, Path] = {}


class ExpertPolicy:
    """BatchPolicy that parks rear-in from every evaluation pose."""

    def __init__(self, cfg: ExpertConfig | None = None, vehicle: VehicleParams | None = None
                 ) -> None:
        self.cfg = cfg or ExpertConfig()
        self.p = vehicle or VehicleParams()
        self.paths: list[Path] = []

    # -- planning ------------------------------------------------------------------------
    def _plan(self, world: BatchWorld, i: int) -> Path:
        a = world.attempts[i]
        lot = world.lot
        key = (a.x0_m, a.y0_m, a.yaw0_deg, a.seed, a.target_index, lot.lamp_posts_enabled,
               lot.curbs_enabled, self.cfg.planner, self.p)
        if key not in _PLAN_CACHE:
            _PLAN_CACHE[key] = plan_rear_in(lot, world.obstacles[i], self.p,
                                            tuple(world.start[i]),
                                            target_xy=tuple(world.target_xy[i]),
                                            cfg=self.cfg.planner)
        return _PLAN_CACHE[key]

    def reset(self, world: BatchWorld, lanes: np.ndarray) -> None:
        n = world.n
        if len(self.paths) != n:
            self.paths = [None] * n  # type: ignore[list-item]
            self.px = np.zeros((n, 0))
        for i in lanes:
            self.paths[int(i)] = self._plan(world, int(i))
        m = max(len(pth.x) for pth in self.paths if pth is not None)
        if m > self.px.shape[1]:  # grow the padded arrays; every lane is re-installed below
            m = max(m, 2 * self.px.shape[1])
            self.px, self.py, self.pyaw = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
            self.pdir, self.pk = np.zeros((n, m)), np.zeros((n, m))
            self.ps = np.full((n, m), np.inf)
            self.run_id = np.full((n, m), -1, dtype=np.int64)
            self.run_end = np.zeros((n, m), dtype=np.int64)  # last index of each point's run
            self.n_runs = np.zeros(n, dtype=np.int64)
            self.run = np.zeros(n, dtype=np.int64)
            self.idx = np.zeros(n, dtype=np.int64)
            self.finished = np.zeros(n, dtype=bool)
            lanes = np.array([i for i, pth in enumerate(self.paths) if pth is not None], dtype=np.int64)
        for i in lanes:
            self._install(int(i), self.paths[int(i)])

    def _install(self, i: int, pth: Path) -> None:
        """Write lane `i`'s path into the padded arrays and start it at its first run."""
        k = len(pth.x)
        if k > self.px.shape[1]:  # a re-planned path longer than every path so far
            extra = max(k, 2 * self.px.shape[1]) - self.px.shape[1]
            for name, fill in (("px", 0.0), ("py", 0.0), ("pyaw", 0.0), ("pdir", 0.0), ("pk", 0.0),
                               ("ps", np.inf), ("run_id", -1), ("run_end", 0)):
                a = getattr(self, name)
                setattr(self, name, np.concatenate([a, np.full((a.shape[0], extra), fill, a.dtype)], axis=1))
        self.paths[i] = pth
        self.px[i], self.py[i], self.pyaw[i], self.pdir[i], self.pk[i] = 0.0, 0.0, 0.0, 0.0, 0.0
        self.ps[i], self.run_id[i], self.run_end[i] = np.inf, -1, 0
        self.px[i, :k], self.py[i, :k], self.pyaw[i, :k] = pth.x, pth.y, pth.yaw
        self.pdir[i, :k], self.pk[i, :k], self.ps[i, :k] = pth.direction, pth.kappa, pth.s
        # a run is a maximal stretch of one direction; the cusp point ends the run
        change = np.nonzero(np.diff(pth.direction) != 0)[0]
        ends = np.concatenate([change, [k - 1]])
        rid = np.searchsorted(ends, np.arange(k))
        self.run_id[i, :k] = rid
        self.run_end[i, :k] = ends[rid]
        self.n_runs[i] = len(ends)
        self.run[i] = 0
        self.idx[i] = 0
        self.finished[i] = False

    def _v_forward(self, lanes: np.ndarray) -> np.ndarray | float:
        """Cruise speed of the forward runs of `lanes` [m/s]."""
        return self.cfg.v_forward_mps

    # -- tracking ------------------------------------------------------------------------
    def act(self, obs: Observation, lanes: np.ndarray) -> np.ndarray:
        c, p = self.cfg, self.p
        li = np.asarray(lanes)
        yaw = np.deg2rad(obs.yaw[li])
        v = obs.v_long[li]
        tan_d = np.tan(obs.steer_actual[li] * math.radians(p.max_steer_deg))
        # predict the pose at the middle of the coming hold
        yaw_p = yaw + v * tan_d / p.wheelbase_m * c.predict_s
        xo = obs.x[li] + obs.vx[li] * c.predict_s
        yo = obs.y[li] + obs.vy[li] * c.predict_s
        rx = xo - p.wheelbase_m / 2 * np.cos(yaw_p)
        ry = yo - p.wheelbase_m / 2 * np.sin(yaw_p)
        # project on the current run only
        in_run = self.run_id[li] == self.run[li, None]
        d2 = (self.px[li] - rx[:, None]) ** 2 + (self.py[li] - ry[:, None]) ** 2
        d2 = np.where(in_run, d2, np.inf)
        idx = np.argmin(d2, axis=1)
        ppx, ppy, ppyaw = self.px[li, idx], self.py[li, idx], self.pyaw[li, idx]
        pdir, pk = self.pdir[li, idx], self.pk[li, idx]
        end = self.run_end[li, idx]
        tx, ty = np.cos(ppyaw), np.sin(ppyaw)
        ex, ey = rx - ppx, ry - ppy
        along = (ex * tx + ey * ty) * pdir  # + ahead in the travel direction
        e_lat = -ex * ty + ey * tx
        e_yaw = (yaw_p - ppyaw + np.pi) % (2 * np.pi) - np.pi
        d_rem = self.ps[li, end] - self.ps[li, idx] - along
        self.e_lat, self.e_yaw = e_lat, e_yaw  # of the lanes just decided (subclasses re-plan on them)
        last_run = self.run[li] >= self.n_runs[li] - 1
        speed = np.abs(v)
        # run switching: at the end of a run and (nearly) stopped
        at_end = d_rem < c.stop_tol_m
        switch = at_end & ~last_run & (speed < 0.05)
        self.run[li] = np.where(switch, self.run[li] + 1, self.run[li])
        self.finished[li] |= at_end & last_run
        if c.go_at_cusp and switch.any():  # the next run's command, on this decision
            e_lat, e_yaw = e_lat.copy(), e_yaw.copy()
            nxt = ExpertPolicy.act(self, obs, li[switch])
            e_lat[switch], e_yaw[switch] = self.e_lat, self.e_yaw
            self.e_lat, self.e_yaw = e_lat, e_yaw
        else:
            nxt = None
        kappa = np.where(pdir > 0, pk - c.k_lat_per_m2 * e_lat - c.k_yaw_per_m * e_yaw,
                         pk - c.k_lat_per_m2 * e_lat + c.k_yaw_per_m * e_yaw)
        steer = np.clip(np.arctan(p.wheelbase_m * kappa) / math.radians(p.max_steer_deg),
                        -1.0, 1.0)
        v_cruise = np.where(pdir > 0, self._v_forward(li), c.v_reverse_mps)
        v_ref = np.minimum(v_cruise, np.maximum(
            c.v_min_mps, np.sqrt(2 * c.decel_plan_mps2 * np.maximum(d_rem - 0.05, 0.0))))
        stop = at_end | self.finished[li]
        wrong_way = v * pdir < -0.02
        err = v_ref - speed
        if c.wrong_way_throttle:  # progress along the run is negative: drive toward it
            err = np.where(wrong_way, v_ref + speed, err)
            wrong_way = np.zeros_like(wrong_way)
        cmd = new_commands(li.size)
        throttle = np.clip(0.12 + 0.8 * err, 0.0, c.throttle_max)
        throttle = np.where(err < -0.15, 0.0, throttle)
        brake = np.where(err < -0.15, np.clip(-0.8 * err, 0.1, 0.8), 0.0)
        hard = stop | wrong_way
        # on the human grid (reference 5.2): throttle in 0.05 steps up to 0.5 (the keyboard
        # ramps by 0.05), brake in 0.2 steps, steer rounded to 0.1 within +-0.7
        throttle = np.minimum(np.round(throttle / c.throttle_step) * c.throttle_step, c.throttle_max)
        brake = np.where(brake > 0, np.maximum(np.round(brake / c.brake_step), 1.0) * c.brake_step, 0.0)
        steer = np.clip(np.round(steer / c.steer_step) * c.steer_step, -c.steer_max, c.steer_max)
        cmd["throttle"] = np.where(hard, 0.0, throttle)
        cmd["brake"] = np.where(hard, 1.0, np.minimum(brake, 1.0))
        cmd["steer"] = np.where(self.finished[li], 0.0, steer)
        cmd["reverse"] = np.where(self.finished[li], True, pdir < 0)
        if nxt is not None:
            cmd[switch] = nxt
        return cmd
