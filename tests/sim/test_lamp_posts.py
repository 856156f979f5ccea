"""Lamp-post placement (docs/sim.md, "Lamp posts"): an overshoot past the end of slot 2-9 / 3-9
hits the post before anything else, a correctly parked car keeps clear of it, and no post
overlaps a static car of any evaluation layout."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim.batch import BatchWorld
from sim.protocol import eval_targets, protocol
from sim.vehicle import VehicleParams
from sim.world import load_lot

LOT = load_lot()
P = VehicleParams()


def _world(slot: str) -> BatchWorld:
    atts = [a for a in protocol(LOT, 1) if a.slot_id == slot and a.pose == 0]
    return BatchWorld.build(LOT, atts)


def _first_hit(world: BatchWorld, slot: str, lateral_m: float = 0.0) -> tuple[float, int]:
    """Reverse a car parked on the slot centre (nose to the aisle) straight past the slot end,
    in 1 cm steps; returns the overshoot at first contact and the obstacle kind touched."""
    sx, sy = LOT.slot_xy_m[LOT.slot_index(slot)]
    yaw = np.pi if sx > LOT.aisle_x_m else 0.0  # nose toward the aisle
    back = -np.cos(yaw)  # +x for row 2, -x for row 3
    d = np.arange(0.0, 4.0, 0.01)
    x = sx + back * d
    y = np.full_like(d, sy + lateral_m)
    for k in range(d.size):
        hit = world.collides(np.array([x[k]]), np.array([y[k]]), np.array([yaw]), P)
        if hit[0]:
            # which obstacle: test each valid one alone
            for j in np.nonzero(world.obs_valid[0])[0]:
                only = np.zeros_like(world.obs_valid)
                only[0, j] = True
                one = replace(world, obs_valid=only, _reach2=None)
                if one.collides(np.array([x[k]]), np.array([y[k]]), np.array([yaw]), P)[0]:
                    return float(d[k]), int(world.obs_kind[0, j])
    return float("inf"), -1


@pytest.mark.parametrize("slot", ["2-9", "3-9"])
def test_overshoot_hits_the_lamp_post_first(slot):
    world = _world(slot)
    # parked correctly: no contact, and about 1.2-1.3 m of clearance to the post
    d, kind = _first_hit(world, slot)
    assert kind == 1, "a centred overshoot must touch the lamp post, not a parked car"
    assert 1.1 < d < 1.4
    # still the post with the car half a metre off the slot axis either way
    for lat in (-0.5, 0.5):
        assert _first_hit(world, slot, lat)[1] == 1
    # without the posts the same overshoot runs on (into the next row's car, if any)
    bare = BatchWorld.build(LOT.with_obstacles(lamp_posts=False, curbs=True), world.attempts)
    d_bare, kind_bare = _first_hit(bare, slot)
    assert kind_bare != 1 and d_bare > d + 0.5


def test_no_post_overlaps_a_static_car_in_any_evaluation_layout():
    half = LOT.lamp_side_m / 2
    for seed in range(16):
        for t in eval_targets(LOT):
            atts = [a for a in protocol(LOT, 1, random_seed=seed) if a.target_index == t][:1]
            w = BatchWorld.build(LOT, atts)
            cx, cy, _yaw, hl, hw = (r[0] for r in w.obs_rect)
            veh = (w.obs_kind[0] == 0) & w.obs_valid[0]
            for px, py in LOT.lamp_xy_m:
                # static cars stand at yaw 0 or 180, so their boxes are axis-aligned
                overlap = (np.abs(cx - px) < hl + half) & (np.abs(cy - py) < hw + half) & veh
                assert not overlap.any(), (seed, t, px, py)
