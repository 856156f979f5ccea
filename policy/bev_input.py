"""What ``bev_small`` sees and what it is taught to segment, rendered from the simulator.

Input (``raster``: two binary channels in the ego frame — axis 0 = ego x forward, increasing;
axis 1 = ego y right — ``size`` x ``size`` pixels over +-10 m):

0. obstacles: everything a camera would show as an obstacle — static vehicles (each side at
   least 1 m, reference 8.3), lamp posts and curbs;
1. slot markings: the painted separator lines of *every* slot of the lot (5.5 m long, along the
   slot axis, between neighbouring slot centres and at the row ends), as the cameras see them
   (the reference's BEV ground truth has a lane-marking channel, 8.3). Without them a free slot
   is only a gap between cars, and the tracked target — re-encoded one row ahead every decision
   (7.4 step 12) — drifts away with nothing to snap back to.

The target slot is *not* in the input: the model gets the target only through the target channel
at the tracked point (reference 7.4 step 6).

Label (``segmentation``): classes 0 background, 1 vehicle (static cars only, as the reference's
grey-75 class), 2 the ground-truth target slot rectangle (5.5 m x 3.1 m, reference 8.4), drawn
over the vehicles.

Rendering: each distinct layout of a batch is painted once into a world-frame code raster at
5 cm (bit 0 obstacle, bit 1 vehicle, bit 2 marking, bit 3 target; pixel centres inside each
rotated rectangle), and every lane's ego grid samples it at its pixel centres (nearest cell).
One gather per decision for all lanes, the same for data generation and inference.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["WorldRaster", "marking_rects", "render_inputs"]

MARK_HALF_LENGTH_M = 2.75  # separator lines run the slot's 5.5 m length
MARK_HALF_WIDTH_M = 0.16  # 0.32 m: every 0.3125 m ego grid sees the line (real paint is ~0.15 m)
TARGET_HALF_ALONG_M = 2.75  # 55 px at 0.1 m (reference 8.4)
TARGET_HALF_ACROSS_M = 1.55  # 31 px
MIN_HALF_SIDE_M = 0.5  # vehicles drawn at least 1 m a side
WORLD_RES_M = 0.05
MARGIN_M = 15.0  # beyond the lot bounds, covers the +-10 m grid (diagonal 14.2 m)
OBSTACLE, VEHICLE_BIT, MARKING, TARGET_BIT = 1, 2, 4, 8


def marking_rects(lot) -> list[tuple[float, float, float, float, float]]:
    """(cx, cy, yaw, half_length, half_width) of every slot separator line (world frame)."""
    xy = np.asarray(lot.slot_xy_m, float)
    out = []
    for x in sorted(set(xy[:, 0].tolist())):
        ys = np.sort(xy[xy[:, 0] == x, 1])
        seps = np.concatenate([[ys[0] - TARGET_HALF_ACROSS_M], (ys[1:] + ys[:-1]) / 2,
                               [ys[-1] + TARGET_HALF_ACROSS_M]])
        out.extend((x, float(y), 0.0, MARK_HALF_LENGTH_M, MARK_HALF_WIDTH_M) for y in seps)
    return out


class WorldRaster:
    """Per-layout world-frame code rasters of one lot."""

    def __init__(self, lot) -> None:
        self.lot = lot
        self.x0 = lot.x_min_m - MARGIN_M
        self.y0 = lot.y_min_m - MARGIN_M
        self.nx = math.ceil((lot.x_max_m - lot.x_min_m + 2 * MARGIN_M) / WORLD_RES_M)
        self.ny = math.ceil((lot.y_max_m - lot.y_min_m + 2 * MARGIN_M) / WORLD_RES_M)
        base = np.zeros((self.nx, self.ny), dtype=np.uint8)
        for r in marking_rects(lot):
            self._paint(base, r, MARKING)
        self.base = base
        self.cache: dict[tuple[int, int], np.ndarray] = {}

    def _paint(self, grid: np.ndarray, rect: tuple[float, float, float, float, float], bits: int) -> None:
        cx, cy, yaw, hl, hw = rect
        c, s = math.cos(yaw), math.sin(yaw)
        ext_x = abs(hl * c) + abs(hw * s)
        ext_y = abs(hl * s) + abs(hw * c)
        i0 = max(0, int((cx - ext_x - self.x0) / WORLD_RES_M))
        i1 = min(self.nx, int((cx + ext_x - self.x0) / WORLD_RES_M) + 2)
        j0 = max(0, int((cy - ext_y - self.y0) / WORLD_RES_M))
        j1 = min(self.ny, int((cy + ext_y - self.y0) / WORLD_RES_M) + 2)
        if i0 >= i1 or j0 >= j1:
            return
        px = self.x0 + WORLD_RES_M * (np.arange(i0, i1) + 0.5) - cx
        py = self.y0 + WORLD_RES_M * (np.arange(j0, j1) + 0.5) - cy
        along = px[:, None] * c + py[None, :] * s
        across = -px[:, None] * s + py[None, :] * c
        inside = (np.abs(along) <= hl) & (np.abs(across) <= hw)
        grid[i0:i1, j0:j1] |= np.where(inside, bits, 0).astype(np.uint8)

    def layout(self, world, lane: int) -> np.ndarray:
        a = world.attempts[lane]
        key = (a.seed, a.target_index)
        if key not in self.cache:
            grid = self.base.copy()
            cx, cy, yaw, hl, hw = (r[lane] for r in world.obs_rect)
            kind = world.obs_kind[lane]
            for k in np.nonzero(kind >= 0)[0]:
                is_car = kind[k] == 0
                h_l = max(hl[k], MIN_HALF_SIDE_M) if is_car else hl[k]
                h_w = max(hw[k], MIN_HALF_SIDE_M) if is_car else hw[k]
                self._paint(grid, (cx[k], cy[k], yaw[k], h_l, h_w), OBSTACLE | (VEHICLE_BIT if is_car else 0))
            tx, ty = world.target_xy[lane]
            self._paint(grid, (tx, ty, float(world.target_yaw[lane]), TARGET_HALF_ALONG_M, TARGET_HALF_ACROSS_M),
                        TARGET_BIT)
            if len(self.cache) >= 48:  # 2.6 MB a layout
                self.cache.pop(next(iter(self.cache)))
            self.cache[key] = grid
        return self.cache[key]

    def sample(self, world, x, y, yaw_rad, lanes: Iterable[int], size_px: int, res_m: float) -> np.ndarray:
        """(B, size, size) codes at the ego grids of the given poses."""
        lanes = np.asarray(list(lanes) if not isinstance(lanes, np.ndarray) else lanes, dtype=np.int64)
        g = -size_px * res_m / 2 + res_m * (np.arange(size_px) + 0.5)
        gx, gy = g[:, None], g[None, :]
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        wx = x[:, None, None] + gx[None] * c[:, None, None] - gy[None] * s[:, None, None]
        wy = y[:, None, None] + gx[None] * s[:, None, None] + gy[None] * c[:, None, None]
        ix = np.floor((wx - self.x0) / WORLD_RES_M).astype(np.int64)
        iy = np.floor((wy - self.y0) / WORLD_RES_M).astype(np.int64)
        ok = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        np.clip(ix, 0, self.nx - 1, out=ix)
        np.clip(iy, 0, self.ny - 1, out=iy)
        out = np.zeros((lanes.size, size_px, size_px), dtype=np.uint8)
        for k, lane in enumerate(lanes):
            grid = self.layout(world, int(lane))
            out[k] = np.where(ok[k], grid[ix[k], iy[k]], 0)
        return out


_RASTERS: dict[int, WorldRaster] = {}


def _world_raster(lot) -> WorldRaster:
    key = id(lot)
    if key not in _RASTERS or _RASTERS[key].lot is not lot:
        _RASTERS.clear()
        _RASTERS[key] = WorldRaster(lot)
    return _RASTERS[key]


def render_inputs(world, x: np.ndarray, y: np.ndarray, yaw_rad: np.ndarray, lanes: np.ndarray,
                  *, size_px: int, res_m: float, with_label: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(raster (B, 2, size, size) uint8 in {0, 1}: obstacles and slot markings; segmentation label
    (B, size, size) uint8 in {0, 1, 2}, or None)."""
    codes = _world_raster(world.lot).sample(world, x, y, np.asarray(yaw_rad, float), lanes, size_px, res_m)
    raster = np.stack([(codes & OBSTACLE) > 0, (codes & MARKING) > 0], axis=1).astype(np.uint8)
    if not with_label:
        return raster, None
    label = np.where((codes & TARGET_BIT) > 0, 2, np.where((codes & VEHICLE_BIT) > 0, 1, 0)).astype(np.uint8)
    return raster, label
