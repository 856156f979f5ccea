"""Rear-in parking planner: Reeds-Shepp curves (rsplan) via aisle staging poses,
collision-checked against the lot.

Poses here are rear-axle poses (x [m], y [m], yaw [rad]); the ego origin lies half a wheelbase
ahead of the rear axle. Curvature is d(yaw)/d(signed arc length): + turns yaw up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.geometry import rects_overlap
from sim.vehicle import VehicleParams
from sim.world import LotMap, Obstacles

__all__ = ["Path", "PlannerConfig", "PlanningFailed", "plan_rear_in", "sample_rs"]


class PlanningFailed(RuntimeError):
    """No collision-free rear-in path was found from the start pose."""


@dataclass(frozen=True)
class PlannerConfig:
    radii_m: tuple[float, ...] = (4.0, 3.3)  # rear-axle turning radii tried, large first
    margins_m: tuple[float, ...] = (0.35, 0.25, 0.15)  # box inflation tried, large first
    step_m: float = 0.05  # sampling of the path
    stage_offsets_m: tuple[float, ...] = tuple(np.arange(2.0, 9.01, 0.5))
    stage_dx_m: tuple[float, ...] = (0.0, 0.8, -0.8)  # + away from the target row
    stage_dyaw_deg: tuple[float, ...] = (0.0, 20.0, 35.0)  # heading turned away from the row
    cusp_cost_m: float = 3.0
    keep_first: int = 6  # stop after this many feasible candidates per margin


@dataclass(frozen=True)
class Path:
    """A sampled path: arrays of rear-axle x, y, yaw, direction (+1/-1), curvature, arc s."""

    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    direction: np.ndarray
    kappa: np.ndarray
    s: np.ndarray
    margin_m: float

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    @property
    def cusps(self) -> int:
        return int(np.count_nonzero(np.diff(self.direction) != 0))


def sample_rs(start: tuple[float, float, float], segments, step_m: float) -> Path:
    """Sample rsplan segments from `start` into a Path (vectorised per segment)."""
    x0, y0, yaw0 = start
    xs, ys, yaws, ds, ks = [], [], [], [], []
    for seg in segments:
        length = abs(float(seg.length))
        if length < 1e-9:
            continue
        n = max(2, math.ceil(length / step_m) + 1)
        u = np.linspace(0.0, length, n)
        d = float(seg.direction)
        r = float(seg.turn_radius)
        if seg.type == "straight":
            lx, ly, lyaw, k = d * u, np.zeros(n), np.zeros(n), 0.0
        else:
            sgn = 1.0 if seg.type == "left" else -1.0
            lx = d * r * np.sin(u / r)
            ly = sgn * r * (1.0 - np.cos(u / r))
            lyaw = sgn * d * u / r
            k = sgn / r
        c, s = math.cos(yaw0), math.sin(yaw0)
        gx = x0 + lx * c - ly * s
        gy = y0 + lx * s + ly * c
        gyaw = yaw0 + lyaw
        sl = slice(1, None) if xs else slice(None)
        xs.append(gx[sl])
        ys.append(gy[sl])
        yaws.append(gyaw[sl])
        ds.append(np.full(n, d)[sl])
        ks.append(np.full(n, k)[sl])
        x0, y0, yaw0 = float(gx[-1]), float(gy[-1]), float(gyaw[-1])
    x = np.concatenate(xs)
    y = np.concatenate(ys)
    seglen = np.hypot(np.diff(x), np.diff(y))
    return Path(x, y, np.concatenate(yaws), np.concatenate(ds), np.concatenate(ks),
                np.concatenate([[0.0], np.cumsum(seglen)]), 0.0)


def _concat(a: Path, b: Path) -> Path:
    return Path(np.concatenate([a.x, b.x[1:]]), np.concatenate([a.y, b.y[1:]]),
                np.concatenate([a.yaw, b.yaw[1:]]), np.concatenate([a.direction, b.direction[1:]]),
                np.concatenate([a.kappa, b.kappa[1:]]), np.concatenate([a.s, a.s[-1] + b.s[1:]]),
                a.margin_m)


def _collision_free(path: Path, obs: Obstacles, p: VehicleParams, margin: float,
                    lot: LotMap) -> bool:
    fwd = p.wheelbase_m / 2.0 + p.box_offset_x_m  # rear axle -> box centre
    cx = path.x[::2] + fwd * np.cos(path.yaw[::2])
    cy = path.y[::2] + fwd * np.sin(path.yaw[::2])
    # stay inside the lot's x bounds and no deeper than 3 m past its y bounds
    if (cx.min() < lot.x_min_m + 1.5 or cx.max() > lot.x_max_m - 1.5
            or cy.min() < lot.y_min_m - 3.0 or cy.max() > lot.y_max_m - 1.0):
        return False
    ego = (cx[:, None], cy[:, None], path.yaw[::2, None], p.half_length_m + margin,
           p.half_width_m + margin)
    other = (obs.cx[None], obs.cy[None], obs.yaw[None], obs.hl[None], obs.hw[None])
    return not bool(rects_overlap(ego, other).any())


def _approach_ok(path: Path, gx: float, half_wb: float, tail_m: float = 0.3) -> bool:
    """True when the ego origin stays on the aisle side of the goal x until the last
    `tail_m` of the path: the released supervisor latches its stop on |x - x_goal| alone."""
    xo = path.x + half_wb * np.cos(path.yaw)
    side = np.sign(xo[0] - gx)
    head = path.s < path.s[-1] - tail_m
    return bool(np.all((xo[head] - gx) * side > 0.1))


def _rs(start, goal, radius: float, step: float) -> Path:
    import rsplan

    return sample_rs(start, rsplan.path(start, goal, radius, 0.0, step).segments, step)


def plan_rear_in(lot: LotMap, obs: Obstacles, p: VehicleParams, start_xyyaw: tuple, *,
                 target_xy: tuple[float, float], cfg: PlannerConfig | None = None) -> Path:
    """Plan from the ego origin pose `start_xyyaw` (x, y, yaw [rad]) to a rear-in stop with
    the ego origin on the slot centre, facing the aisle."""
    cfg = cfg or PlannerConfig()
    half_wb = p.wheelbase_m / 2.0
    x0, y0, yaw0 = start_xyyaw
    start = (x0 - half_wb * math.cos(yaw0), y0 - half_wb * math.sin(yaw0), yaw0)
    gx, gy = target_xy
    row_side = 1.0 if gx > lot.aisle_x_m else -1.0  # +1: row on the +x side of the aisle
    gyaw = math.pi if row_side > 0 else 0.0  # nose toward the aisle
    goal = (gx - half_wb * math.cos(gyaw), gy - half_wb * math.sin(gyaw), gyaw)
    travel = 1.0 if math.sin(yaw0) > 0 else -1.0  # +1: driving toward +y
    def ok(path: Path, margin: float, strict: bool) -> bool:
        return _collision_free(path, obs, p, margin, lot) and (
            not strict or _approach_ok(path, gx, half_wb))

    for strict, margin in [(st, m) for st in (True, False) for m in cfg.margins_m]:
        best: tuple[float, Path] | None = None
        found = 0
        for radius in cfg.radii_m:
            cand = _rs(start, goal, radius, cfg.step_m)
            if cand.direction[-1] < 0 and ok(cand, margin, strict):
                cost = cand.length_m + cfg.cusp_cost_m * cand.cusps
                if best is None or cost < best[0]:
                    best = (cost, cand)
        for off in cfg.stage_offsets_m:
            for ddx in cfg.stage_dx_m:
                for dyaw in cfg.stage_dyaw_deg:
                    if found >= cfg.keep_first:
                        break
                    syaw = travel * math.pi / 2 + travel * row_side * math.radians(dyaw)
                    sx = lot.aisle_x_m - row_side * ddx - half_wb * math.cos(syaw)
                    sy = gy + travel * off - half_wb * math.sin(syaw)
                    for radius in cfg.radii_m:
                        a = _rs(start, (sx, sy, syaw), radius, cfg.step_m)
                        if not _collision_free(a, obs, p, margin, lot):
                            continue
                        b = _rs((sx, sy, syaw), goal, radius, cfg.step_m)
                        if b.direction[-1] > 0:
                            continue
                        cand = _concat(a, b)
                        if not ok(cand, margin, strict):
                            continue
                        cost = cand.length_m + cfg.cusp_cost_m * cand.cusps
                        found += 1
                        if best is None or cost < best[0]:
                            best = (cost, cand)
                        break
        if best is not None:
            c = best[1]
            return Path(c.x, c.y, c.yaw, c.direction, c.kappa, c.s, margin)
    raise PlanningFailed(f"no rear-in path from {start_xyyaw} to slot at {target_xy}")
