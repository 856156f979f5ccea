"""Per-lane world arrays for a batch of attempts, and the observation handed to policies."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from sim.bev import BevConfig, render_bev, world_to_ego
from sim.geometry import rects_overlap
from sim.protocol import Attempt
from sim.vehicle import VehicleParams
from sim.world import Layout, LotMap, Obstacles, make_layout

__all__ = ["BatchWorld", "Observation"]


def _pad(rows: list[np.ndarray], width: int, fill: float) -> np.ndarray:
    out = np.full((len(rows), max(width, 1)), fill, dtype=float)
    for i, r in enumerate(rows):
        out[i, : r.shape[0]] = r
    return out


@dataclass
class BatchWorld:
    """Static data of N lanes: start poses, targets, obstacles and free slots (padded)."""

    lot: LotMap
    attempts: list[Attempt]
    layouts: list[Layout]
    obstacles: list[Obstacles]
    start: np.ndarray  # (N, 3) x [m], y [m], yaw [rad]
    target_xy: np.ndarray  # (N, 2)
    target_yaw: np.ndarray  # (N,) rad, fed as 180 deg (reference 2.4)
    obs_rect: tuple[np.ndarray, ...]  # cx, cy, yaw, hl, hw (N, K)
    obs_valid: np.ndarray  # (N, K)
    obs_kind: np.ndarray  # (N, K) 0 vehicle, 1 lamp post, 2 curb, -1 padding
    free_xy: np.ndarray  # (N, F, 2)
    free_valid: np.ndarray  # (N, F)
    free_is_target: np.ndarray  # (N, F)
    _bev_cfg: BevConfig = field(default_factory=BevConfig)
    _reach2: np.ndarray | None = None  # (N, K) squared broad-phase radii, -1 for padding
    _reach_key: VehicleParams | None = None

    @property
    def n(self) -> int:
        return len(self.attempts)

    @classmethod
    def build(cls, lot: LotMap, attempts: list[Attempt]) -> BatchWorld:
        cache: dict[tuple[int, int], Layout] = {}
        layouts = []
        for a in attempts:
            key = (a.seed, a.target_index)
            if key not in cache:
                cache[key] = make_layout(lot, a.seed, a.target_index)
            layouts.append(cache[key])
        obstacles = [_obstacles(lot, lay) for lay in layouts]
        k = max(len(o) for o in obstacles)
        rect = tuple(_pad([getattr(o, f) for o in obstacles], k, 0.0)
                     for f in ("cx", "cy", "yaw", "hl", "hw"))
        kind = _pad([o.kind.astype(float) for o in obstacles], k, -1.0).astype(np.int8)
        valid = kind >= 0
        f = max(len(lay.free) for lay in layouts)
        free_xy = np.zeros((len(attempts), f, 2))
        free_valid = np.zeros((len(attempts), f), dtype=bool)
        free_t = np.zeros((len(attempts), f), dtype=bool)
        for i, lay in enumerate(layouts):
            for j, s in enumerate(lay.free):
                free_xy[i, j] = lot.slot_xy_m[s]
                free_valid[i, j] = True
                free_t[i, j] = s == lay.target_index
        start = np.array([[a.x0_m, a.y0_m, np.deg2rad(a.yaw0_deg)] for a in attempts], float)
        txy = np.array([lot.slot_xy_m[a.target_index] for a in attempts], float)
        return cls(lot, list(attempts), layouts, obstacles, start, txy,
                   np.full(len(attempts), np.pi), rect, valid, kind, free_xy, free_valid, free_t)

    def collides(self, x, y, yaw, p: VehicleParams) -> np.ndarray:
        """(N,) True where the ego box touches any obstacle of its lane."""
        bx = x + p.box_offset_x_m * np.cos(yaw)
        by = y + p.box_offset_x_m * np.sin(yaw)
        cx, cy, oyaw, hl, hw = self.obs_rect
        # broad phase: bounding circles; narrow phase: SAT on the candidate pairs only
        if self._reach2 is None or self._reach_key != p:
            reach = math.hypot(p.half_length_m, p.half_width_m) + np.hypot(hl, hw)
            self._reach2 = np.where(self.obs_valid, reach * reach, -1.0)
            self._reach_key = p
        d2 = (cx - bx[:, None]) ** 2 + (cy - by[:, None]) ** 2
        i, k = np.nonzero(d2 <= self._reach2)
        out = np.zeros(bx.shape[0], dtype=bool)
        if i.size:
            hit = rects_overlap((bx[i], by[i], yaw[i], p.half_length_m, p.half_width_m),
                                (cx[i, k], cy[i, k], oyaw[i, k], hl[i, k], hw[i, k]))
            out[i[hit]] = True
        return out

    def out_of_bounds(self, x, y) -> np.ndarray:
        lot = self.lot
        return (x < lot.x_min_m) | (x > lot.x_max_m) | (y < lot.y_min_m) | (y > lot.y_max_m)

    def bev(self, x, y, yaw, lanes: np.ndarray | None = None) -> np.ndarray:
        """BEV rasters (len(lanes), 200, 200) at ego poses (x, y, yaw [rad]) of those lanes."""
        idx = np.arange(self.n) if lanes is None else np.asarray(lanes)
        veh = self.obs_kind[idx] == 0
        rect = tuple(r[idx] for r in self.obs_rect)
        return render_bev(x, y, yaw, (*rect, veh), self.target_xy[idx],
                          target_yaw=self.target_yaw[idx], cfg=self._bev_cfg)


@lru_cache(maxsize=256)
def _obstacles_cached(lot: LotMap, seed: int, target: int) -> Obstacles:
    return make_layout(lot, seed, target).obstacles(lot)


def _obstacles(lot: LotMap, lay: Layout) -> Obstacles:
    return _obstacles_cached(lot, lay.seed, lay.target_index)


@dataclass
class Observation:
    """What a policy sees at a decision: the state one tick old, in CARLA conventions.

    Arrays have one entry per lane of the batch; `lanes` lists the lanes deciding now.
    """

    world: BatchWorld
    step: int  # agent step of the attempt (30, 33, ...)
    x: np.ndarray  # m
    y: np.ndarray  # m
    yaw: np.ndarray  # deg
    vx: np.ndarray  # m/s world frame
    vy: np.ndarray
    vz: np.ndarray
    v_long: np.ndarray  # m/s signed body-x speed (not seen by the reference policy)
    ax: np.ndarray  # m/s^2 body frame (IMU)
    ay: np.ndarray
    gear: np.ndarray
    steer_actual: np.ndarray

    @property
    def speed_kmh(self) -> np.ndarray:
        return 3.6 * np.sqrt(self.vx**2 + self.vy**2 + self.vz**2)

    @property
    def x_goal(self) -> np.ndarray:
        return self.world.target_xy[:, 0]

    @property
    def target_point(self) -> np.ndarray:
        """(N, 3) ground-truth target in the ego frame: x [m], y [m], yaw_diff [deg]."""
        yaw = np.deg2rad(self.yaw)
        tx, ty = world_to_ego(self.x, self.y, yaw, self.world.target_xy[:, 0],
                              self.world.target_xy[:, 1])
        yd = (180.0 - self.yaw + 180.0) % 360.0 - 180.0
        return np.stack([tx, ty, yd], axis=1)

    @property
    def ego_motion(self) -> np.ndarray:
        """(N, 3) [speed km/h, IMU accel x, accel y] (reference 7.4)."""
        return np.stack([self.speed_kmh, self.ax, self.ay], axis=1)

    def bev(self, lanes: np.ndarray | None = None) -> np.ndarray:
        idx = np.arange(self.world.n) if lanes is None else np.asarray(lanes)
        return self.world.bev(self.x[idx], self.y[idx], np.deg2rad(self.yaw[idx]), idx)
