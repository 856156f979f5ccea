"""Semantic bird's-eye-view raster (reference 7.1, 7.4 step 5, 8.4), vectorised over a batch.

200 x 200 pixels at 0.1 m/px, centred on the ego. Axis 0 is ego x (forward) increasing from
-10 m; axis 1 is ego y (right) increasing from -10 m: pixel (i, j) has its centre at
ego (x, y) = (-9.95 + 0.1 i, -9.95 + 0.1 j). Classes: 0 background, 1 vehicle, 2 target slot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BACKGROUND", "TARGET", "VEHICLE", "BevConfig", "paint_rects", "render_bev", "world_to_ego"]

BACKGROUND, VEHICLE, TARGET = 0, 1, 2


@dataclass(frozen=True)
class BevConfig:
    size_px: int = 200
    res_m: float = 0.1  # metres per pixel
    target_half_along_m: float = 2.75  # 55 px target mask along the slot axis
    target_half_across_m: float = 1.55  # 31 px across
    min_side_m: float = 1.0  # each vehicle side drawn at least 1 m (reference 5.1)
    chunk: int = 16  # lanes rendered at once (memory bound)

    @property
    def half_extent_m(self) -> float:
        return self.size_px * self.res_m / 2.0


def world_to_ego(x, y, yaw, px, py):
    """World point(s) (px, py) in the ego frame (x forward, y right) of pose (x, y, yaw[rad])."""
    dx = np.subtract(px, x)
    dy = np.subtract(py, y)
    c, s = np.cos(yaw), np.sin(yaw)
    return dx * c + dy * s, -dx * s + dy * c


def paint_rects(out, rect, *, valid, value, cfg: BevConfig) -> None:
    """Paint rectangles (rx, ry, ryaw, hl, hw) in the ego frame, (B, K), into `out`."""
    rx, ry, ryaw, hl, hw = rect
    h = cfg.half_extent_m
    g = -h + cfg.res_m * (np.arange(cfg.size_px) + 0.5)
    reach = np.hypot(hl, hw)
    near = valid & (np.abs(rx) < h + reach) & (np.abs(ry) < h + reach)
    for k in range(rx.shape[1]):
        lanes = np.nonzero(near[:, k])[0]
        if lanes.size == 0:
            continue
        c = np.cos(ryaw[lanes, k])[:, None, None]
        s = np.sin(ryaw[lanes, k])[:, None, None]
        dx = g[None, :, None] - rx[lanes, k][:, None, None]
        dy = g[None, None, :] - ry[lanes, k][:, None, None]
        inside = (np.abs(dx * c + dy * s) <= hl[lanes, k][:, None, None]) & (
            np.abs(-dx * s + dy * c) <= hw[lanes, k][:, None, None])
        sub = out[lanes]
        sub[inside] = value
        out[lanes] = sub


def render_bev(ego_x, ego_y, ego_yaw, veh, target_xy, *, target_yaw,
               cfg: BevConfig | None = None) -> np.ndarray:
    """Render (B, 200, 200) uint8 class rasters.

    `veh` is (cx, cy, yaw, hl, hw, valid), each (B, K) in the world frame (yaw in rad);
    `target_xy` is (B, 2); `target_yaw` (B,) rad. The target is drawn over vehicles.
    """
    cfg = cfg or BevConfig()
    ego_x = np.atleast_1d(np.asarray(ego_x, float))
    ego_y = np.atleast_1d(np.asarray(ego_y, float))
    ego_yaw = np.atleast_1d(np.asarray(ego_yaw, float))
    b = ego_x.shape[0]
    out = np.zeros((b, cfg.size_px, cfg.size_px), dtype=np.uint8)
    cx, cy, vyaw, hl, hw, valid = (np.asarray(a) for a in veh)
    for lo in range(0, b, cfg.chunk):
        sl = slice(lo, min(b, lo + cfg.chunk))
        ex, ey, eyaw = ego_x[sl, None], ego_y[sl, None], ego_yaw[sl, None]
        rx, ry = world_to_ego(ex, ey, eyaw, cx[sl], cy[sl])
        o = out[sl]
        paint_rects(o, (rx, ry, vyaw[sl] - eyaw, np.maximum(hl[sl], cfg.min_side_m / 2),
                   np.maximum(hw[sl], cfg.min_side_m / 2)), valid=valid[sl], value=VEHICLE, cfg=cfg)
        tx, ty = world_to_ego(ex, ey, eyaw, target_xy[sl, 0:1], target_xy[sl, 1:2])
        ones = np.ones_like(tx, dtype=bool)
        paint_rects(o, (tx, ty, np.asarray(target_yaw)[sl, None] - eyaw,
                   np.full_like(tx, cfg.target_half_along_m),
                   np.full_like(tx, cfg.target_half_across_m)), valid=ones, value=TARGET, cfg=cfg)
        out[sl] = o
    return out
