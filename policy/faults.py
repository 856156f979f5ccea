"""Seeded perception-fault models on the policy's input path (off by default).

Each fault reproduces a failure the paper (../shared/paper/journal.tex) reports for the
camera-based model, for experiments where the trained ``bev_small`` does not show it by itself:

* ``target_drift`` — Sec. "Closed-Loop Evaluation Results", Fig. BEV_timeout: "the segmentation
  output of the target parking slot disappears and moves". The tracked target point takes a
  random walk (``drift_step_m`` per decision, both axes) away from the model's own estimate.
* ``mask_loss_edge`` — Fig. accident_all (target 2-1): "it cannot track the target slot" at the
  edge of the lot. Within ``edge_band_m`` of the low-y lot edge (world y below
  ``edge_y_m``) the predicted target mask is lost with probability ``p_loss`` per decision, so
  the stale point of the previous frame is kept (reference 7.4 step 12: not motion-compensated).
* ``phantom_target`` — Figs. accident2/3: the car stops "as if there were an additional slot
  between slot 3-1 and the sidewalk". Near the low-y edge the tracked point jumps, with
  probability ``p_phantom`` per decision, to a phantom slot centre ``phantom_offset_m`` beyond
  the target row's slot x-1 toward the sidewalk (world -y), and stays there while the car is near
  the edge.
* ``bev_noise`` — Fig. BEV_collision ("the segmentation result is distorted"): every obstacle
  raster pixel is flipped with probability ``p_flip`` and whole obstacle pixels dropped with
  probability ``p_drop``.

The faults draw from the policy's per-attempt generator, so a run is reproducible and every
round differs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["FAULT_NAMES", "FaultConfig", "fault_config"]


@dataclass(frozen=True)
class FaultConfig:
    target_drift: bool = False
    drift_step_m: float = 0.15
    mask_loss_edge: bool = False
    p_loss: float = 0.7
    edge_y_m: float = -226.0  # world y below which the low-y edge confuses the segmentation
    phantom_target: bool = False
    p_phantom: float = 0.25
    phantom_offset_m: float = 3.3  # one slot pitch beyond slot x-1 (y = -235.73) toward -y
    slot_x1_y_m: float = -235.73
    bev_noise: bool = False
    p_flip: float = 0.01
    p_drop: float = 0.15

    @property
    def any(self) -> bool:
        return self.target_drift or self.mask_loss_edge or self.phantom_target or self.bev_noise


FAULT_NAMES = ("target_drift", "mask_loss_edge", "phantom_target", "bev_noise")


def fault_config(names: str | tuple[str, ...] | None) -> FaultConfig:
    """'target_drift', 'a+b', a tuple of names, or None (no fault) -> FaultConfig."""
    if names is None or names == "" or names == "none":
        return FaultConfig()
    parts = tuple(names.split("+")) if isinstance(names, str) else tuple(names)
    unknown = [p for p in parts if p not in FAULT_NAMES]
    if unknown:
        raise ValueError(f"unknown perception fault(s) {unknown}; known: {', '.join(FAULT_NAMES)}")
    return replace(FaultConfig(), **{p: True for p in parts})


def apply_raster_faults(raster: np.ndarray, cfg: FaultConfig, rngs: list[np.random.Generator]) -> np.ndarray:
    """BEV noise per lane on the obstacle channel (raster (B, C, H, W) uint8 {0,1})."""
    if not cfg.bev_noise:
        return raster
    out = raster.copy()
    shape = raster.shape[2:]
    for k, rng in enumerate(rngs):
        drop = (out[k, 0] == 1) & (rng.random(shape) < cfg.p_drop)
        flip = rng.random(shape) < cfg.p_flip
        out[k, 0] = np.where(drop, 0, out[k, 0]) ^ flip.astype(np.uint8)
    return out
