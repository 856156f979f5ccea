"""The parking lot as data: map file loading and the per-seed static-vehicle layout.

Reference: e2e_parking_reference.md sections 1.1-1.5. The lot is described by a YAML file
(`sim/data/town04_lot.yaml`), loaded into frozen dataclasses, so another lot needs no code.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "DEFAULT_LOT",
    "Footprint",
    "Layout",
    "LotMap",
    "Obstacles",
    "load_lot",
    "make_layout",
]

DEFAULT_LOT = "town04_lot.yaml"


@dataclass(frozen=True)
class Footprint:
    """Bounding-box size of one static-vehicle blueprint."""

    name: str
    kind: str  # car | van | truck
    length_m: float
    width_m: float


@dataclass(frozen=True)
class EvalRange:
    """Reference 2.1: initial-pose range of the evaluation."""

    first_target_index: int
    target_step: int
    num_tasks: int
    attempts_per_slot: int
    half_range_m: float
    low_y_g_min_m: float
    low_y_g_max_m: float
    low_y_y_min_m: float
    yaw_first_half_deg: float
    yaw_second_half_deg: float


@dataclass(frozen=True)
class LotMap:
    """Static description of a parking lot (all lengths in metres, angles in degrees)."""

    name: str
    slot_xy_m: tuple[tuple[float, float], ...]  # list index = 16*(row-1) + (slot-1)
    slot_ids: tuple[str, ...]  # "row-slot"
    slot_z_m: float
    slot_along_x_m: float
    slot_across_y_m: float
    x_min_m: float
    x_max_m: float
    y_min_m: float
    y_max_m: float
    aisle_x_m: float
    sidewalk_side: str
    ego_start_z_m: float
    eval: EvalRange
    count_min: int
    count_max: int
    yaw_choices_deg: tuple[int, ...]
    min_bev_side_m: float
    footprints: tuple[Footprint, ...]
    lamp_posts_enabled: bool
    lamp_side_m: float
    lamp_xy_m: tuple[tuple[float, float], ...]
    curbs_enabled: bool
    curb_y_edge_m: float
    curb_depth_m: float
    curb_segments_x_m: tuple[tuple[float, float], ...]

    @property
    def num_slots(self) -> int:
        return len(self.slot_xy_m)

    def slot_index(self, slot_id: str) -> int:
        return self.slot_ids.index(slot_id)

    def with_obstacles(self, *, lamp_posts: bool, curbs: bool) -> LotMap:
        """A copy with the assumed lamp posts and curbs switched on or off."""
        from dataclasses import replace

        return replace(self, lamp_posts_enabled=lamp_posts, curbs_enabled=curbs)


def load_lot(path: str | Path | None = None) -> LotMap:
    """Load a lot map file; `None` loads the packaged Town04 replica."""
    src = resources.files("sim.data").joinpath(DEFAULT_LOT) if path is None else Path(path)
    text = src.read_text()
    raw: dict[str, Any] = yaml.safe_load(text)
    rows_x = [float(v) for v in raw["rows_x_m"]]
    slots_y = [float(v) for v in raw["slots_y_m"]]
    xy = tuple((x, y) for x in rows_x for y in slots_y)
    ids = tuple(f"{r + 1}-{s + 1}" for r in range(len(rows_x)) for s in range(len(slots_y)))
    ev = raw["eval"]
    sv = raw["static_vehicles"]
    lamps = raw.get("lamp_posts", {"enabled": False, "side_m": 0.3, "positions_m": []})
    curbs = raw.get("curbs", {"enabled": False, "y_edge_m": 0.0, "depth_m": 0.0,
                              "segments_x_m": []})
    b = raw["bounds_m"]
    return LotMap(
        name=str(raw["name"]),
        slot_xy_m=xy,
        slot_ids=ids,
        slot_z_m=float(raw["slot_z_m"]),
        slot_along_x_m=float(raw["slot_size_m"]["along_x"]),
        slot_across_y_m=float(raw["slot_size_m"]["across_y"]),
        x_min_m=float(b["x_min"]),
        x_max_m=float(b["x_max"]),
        y_min_m=float(b["y_min"]),
        y_max_m=float(b["y_max"]),
        aisle_x_m=float(raw["aisle_x_m"]),
        sidewalk_side=str(raw["sidewalk_side"]),
        ego_start_z_m=float(raw["ego_start_z_m"]),
        eval=EvalRange(
            first_target_index=int(ev["first_target_index"]),
            target_step=int(ev["target_step"]),
            num_tasks=int(ev["num_tasks"]),
            attempts_per_slot=int(ev["attempts_per_slot"]),
            half_range_m=float(ev["half_range_m"]),
            low_y_g_min_m=float(ev["low_y_special"]["g_min"]),
            low_y_g_max_m=float(ev["low_y_special"]["g_max"]),
            low_y_y_min_m=float(ev["low_y_special"]["y_min"]),
            yaw_first_half_deg=float(ev["yaw_first_half_deg"]),
            yaw_second_half_deg=float(ev["yaw_second_half_deg"]),
        ),
        count_min=int(sv["count_min"]),
        count_max=int(sv["count_max"]),
        yaw_choices_deg=tuple(int(v) for v in sv["yaw_choices_deg"]),
        min_bev_side_m=float(sv["min_bev_side_m"]),
        footprints=tuple(
            Footprint(str(f["name"]), str(f["kind"]), float(f["length_m"]), float(f["width_m"]))
            for f in sv["footprints"]
        ),
        lamp_posts_enabled=bool(lamps["enabled"]),
        lamp_side_m=float(lamps["side_m"]),
        lamp_xy_m=tuple((float(p["x"]), float(p["y"])) for p in lamps["positions_m"]),
        curbs_enabled=bool(curbs["enabled"]),
        curb_y_edge_m=float(curbs["y_edge_m"]),
        curb_depth_m=float(curbs["depth_m"]),
        curb_segments_x_m=tuple((float(a), float(b)) for a, b in curbs["segments_x_m"]),
    )


@dataclass(frozen=True)
class Obstacles:
    """Oriented rectangles, as arrays: centre (x, y) [m], yaw [rad], half length/width [m].

    `kind` is 0 for a static vehicle, 1 for a lamp post, 2 for a curb.
    """

    cx: np.ndarray
    cy: np.ndarray
    yaw: np.ndarray
    hl: np.ndarray
    hw: np.ndarray
    kind: np.ndarray

    def __len__(self) -> int:
        return int(self.cx.shape[0])


@dataclass(frozen=True)
class Layout:
    """Static vehicles of one (seed, target) pair, exactly as `World.init_static_npc` draws."""

    seed: int
    target_index: int
    count: int  # N = randint(21, 63)
    occupied: tuple[int, ...]  # slot indices holding a static car, in spawn order
    car_yaw_deg: tuple[int, ...]
    car_footprint: tuple[Footprint, ...]
    free: tuple[int, ...]  # `all_parking_goals`: target first-seen order, then the rest

    def occupancy_strings(self, lot: LotMap, slots_per_row: int = 16) -> list[str]:
        """One 'X'/'T'/'.' string per row, as in the reference table (reference 1.4)."""
        occ = set(self.occupied)
        rows = []
        for r in range(lot.num_slots // slots_per_row):
            chars = []
            for s in range(slots_per_row):
                i = r * slots_per_row + s
                chars.append("T" if i == self.target_index else "X" if i in occ else ".")
            rows.append("".join(chars))
        return rows

    def obstacles(self, lot: LotMap) -> Obstacles:
        """Rectangles of static cars plus the enabled lamp posts and curbs."""
        cx, cy, yaw, hl, hw, kind = [], [], [], [], [], []
        for i, y_deg, fp in zip(self.occupied, self.car_yaw_deg, self.car_footprint, strict=True):
            sx, sy = lot.slot_xy_m[i]
            cx.append(sx)
            cy.append(sy)
            yaw.append(np.deg2rad(y_deg))
            hl.append(fp.length_m / 2.0)
            hw.append(fp.width_m / 2.0)
            kind.append(0)
        if lot.lamp_posts_enabled:
            for px, py in lot.lamp_xy_m:
                cx.append(px)
                cy.append(py)
                yaw.append(0.0)
                hl.append(lot.lamp_side_m / 2.0)
                hw.append(lot.lamp_side_m / 2.0)
                kind.append(1)
        if lot.curbs_enabled:
            for x0, x1 in lot.curb_segments_x_m:
                cx.append((x0 + x1) / 2.0)
                cy.append(lot.curb_y_edge_m - lot.curb_depth_m / 2.0)
                yaw.append(0.0)
                hl.append((x1 - x0) / 2.0)
                hw.append(lot.curb_depth_m / 2.0)
                kind.append(2)
        f = np.asarray
        return Obstacles(f(cx, float), f(cy, float), f(yaw, float), f(hl, float), f(hw, float),
                         f(kind, np.int8))


def make_layout(lot: LotMap, seed: int, target_index: int) -> Layout:
    """Replay `World.init_static_npc` (reference 1.4) with Python's `random`.

    Every spawn is assumed to succeed. The blueprint draw uses this replica's footprint
    table in place of CARLA's blueprint list, so the occupied set is exact while the
    yaws and footprints are a documented approximation.
    """
    rng = random.Random()
    rng.seed(seed)
    n = rng.randint(lot.count_min, lot.count_max)
    order = list(range(lot.num_slots))
    rng.shuffle(order)
    free: list[int] = []
    occupied: list[int] = []
    yaws: list[int] = []
    fps: list[Footprint] = []
    for i in order[:n]:
        if i == target_index:
            free.append(i)
            continue
        yaws.append(rng.choice(list(lot.yaw_choices_deg)))
        fps.append(rng.choice(list(lot.footprints)))
        occupied.append(i)
    free.extend(order[n:])
    return Layout(seed, target_index, n, tuple(occupied), tuple(yaws), tuple(fps), tuple(free))
