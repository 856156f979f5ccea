"""The Transformer policy in the simulator's closed loop: a batched ``sim.runner.BatchPolicy``.

One forward pass per decision tick for all deciding lanes: render the obstacle raster at each
lane's pose (policy.bev_input), build the target channel at the lane's *tracked* target point
with the reference's integer noise, decode [BOS, a, s, r] greedily, detokenise, and track the
target for the next decision from the predicted segmentation (reference 7.4 steps 6, 11, 12):
the ground-truth point only on an attempt's first decision, the centroid of class 2 one decision
late and not motion-compensated, the previous point kept when nothing is predicted.

Randomness: the target noise (unseeded in the reference, so rounds differ) and any perception
fault draw from one generator per attempt, seeded by (seed, round, task, pose): a run is
reproducible and rounds still differ.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from policy.bev_input import render_inputs
from policy.decision_memo import DecisionMemo, world_digest
from policy.ensemble import EnsemblePredictor
from policy.faults import FaultConfig, apply_raster_faults, fault_config
from policy.inference import FastPredictor
from policy.model import ParkingModel
from policy.target import draw_target_noise, track_target
from policy.tokenizer import detokenize

__all__ = ["DEFAULT_CHECKPOINT", "ENSEMBLE_SEP", "TARGET_MODES", "TransformerPolicy", "ensemble_members", "make_policy"]

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "weights" / "bev_small.safetensors"
#: ``make_policy(checkpoint="A+B+C")``: an ensemble of the three files (policy.ensemble)
ENSEMBLE_SEP = "+"
#: where the target point fed to the model comes from (TransformerPolicy's ``target``)
TARGET_MODES = ("tracked", "ground_truth", "oracle_segmentation")


class TransformerPolicy:
    """``act(obs, lanes) -> COMMAND_DTYPE`` with the model's own target tracking."""

    def __init__(self, model: ParkingModel, *, faults: FaultConfig | None = None, seed: int = 0,
                 threads: int | None = 2, target: str = "tracked", memo: DecisionMemo | None = None,
                 fast: bool = True, members: Sequence[ParkingModel] = ()) -> None:
        """``target``: "tracked" (the reference: the model's own segmentation after the first
        decision), "ground_truth" (every decision; reference 9.9's alternative, a diagnostic) or
        "oracle_segmentation" (a diagnostic: tracked with the reference's arithmetic, one decision
        late, but from the ground-truth label instead of the predicted segmentation, so what
        remains of the tracking error is the lag and the truncations, not the model's mask).
        ``memo``: reuse the network's output for a lane input seen before (policy.decision_memo;
        what `pss-eval` uses across configurations and speculative reruns); None: every decision
        runs the network.
        ``fast``: decide with ``policy.inference.FastPredictor`` (the same function with folded
        BatchNorm, channels-last convolutions and batch-first attention; identical tokens in the
        tests, logits to float32 rounding); False: the training module's own ``predict``.
        ``members``: more models of the same configuration; the policy then decides with
        ``policy.ensemble.EnsemblePredictor`` of ``model`` and them (the argmax of their mean token
        distribution, the target tracked on their mean segmentation; every member a ``FastPredictor``,
        whatever ``fast``)."""
        if target not in TARGET_MODES:
            raise ValueError(f"target must be one of {', '.join(TARGET_MODES)}, not {target!r}")
        self.target = target
        if model.cfg.input != "raster":
            raise ValueError("the simulator feeds a BEV raster; the camera model needs CARLA images")
        self.model = model.eval()
        self.cfg = model.cfg
        self.faults = faults or FaultConfig()
        self.seed = seed
        if threads is not None:
            torch.set_num_threads(threads)
        self.last_infer_s = 0.0
        self.last_tokens = np.zeros((0, 3), np.int64)  # [a, s, r] of the last act()'s lanes
        self.memo = memo
        self.predictor: ParkingModel | FastPredictor | EnsemblePredictor
        if members:
            self.predictor = EnsemblePredictor([self.model, *(m.eval() for m in members)])
        else:
            self.predictor = FastPredictor(self.model) if fast else self.model

    # -- BatchPolicy -----------------------------------------------------------------------------
    def reset(self, world, lanes: np.ndarray) -> None:
        n = world.n
        if getattr(self, "_n", None) != n:
            self._n = n
            self.tracked = np.zeros((n, 2))
            self.first = np.ones(n, dtype=bool)
            self.rngs: list[np.random.Generator] = [np.random.default_rng(0)] * n
            self.drift = np.zeros((n, 2))
            self.phantom = np.zeros(n, dtype=bool)
            self.found = np.zeros(n, dtype=bool)
            self.world_keys: list[bytes] = [b""] * n
        for i in np.asarray(lanes, dtype=np.int64):
            a = world.attempts[int(i)]
            if self.memo is not None:
                self.world_keys[int(i)] = world_digest(world, int(i))
            self.rngs[int(i)] = np.random.default_rng([self.seed, a.round, a.task, a.pose, a.target_index])
            self.tracked[i] = 0.0
            self.first[i] = True
            self.drift[i] = 0.0
            self.phantom[i] = False

    def act(self, obs, lanes: np.ndarray) -> np.ndarray:
        from sim.vehicle import new_commands

        li = np.asarray(lanes, dtype=np.int64)
        fcfg = self.faults
        yaw = np.deg2rad(obs.yaw[li])
        rngs = [self.rngs[int(i)] for i in li]
        raster = None
        if self.memo is None or fcfg.bev_noise:  # the raster faults draw first, as always
            raster = apply_raster_faults(self._render(obs, li, yaw), fcfg, rngs)
        point = self._point_faults(obs, li, self.hint(obs, li), rngs)
        noise = np.concatenate([draw_target_noise(r, 1) for r in rngs]) if li.size else np.zeros((0, 2), np.int64)
        self.last_infer_s = 0.0
        tokens, tracked, found = self._decide(obs, li, yaw, raster, point, noise)
        if fcfg.mask_loss_edge:
            lost = (obs.y[li] < fcfg.edge_y_m) & np.array([r.random() < fcfg.p_loss for r in rngs], dtype=bool)
            tracked = np.where(lost[:, None], point, tracked)
            found = found & ~lost
        # a lane whose first decision found nothing keeps the ground-truth point it was given
        self.tracked[li] = np.where(found[:, None], tracked, point)
        self.found[li] = found
        self.first[li] = False
        self.last_tokens = tokens
        sig = detokenize(tokens)
        cmd = new_commands(li.size)
        for k in ("throttle", "brake", "steer", "reverse"):
            cmd[k] = sig[k]
        return cmd

    def hint(self, obs, lanes: np.ndarray) -> np.ndarray:
        """(B, 2) the target point the next decision of ``lanes`` feeds the model, before any
        perception fault and the integer noise: the ground truth on a lane's first decision (and
        always with ``target="ground_truth"``), else the point tracked at its previous decision."""
        li = np.asarray(lanes, dtype=np.int64)
        use_gt = self.first[li] | (self.target == "ground_truth")
        return np.where(use_gt[:, None], obs.target_point[li][:, :2], self.tracked[li])

    def _render(self, obs, li: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        raster, _ = render_inputs(obs.world, obs.x[li], obs.y[li], yaw, li, size_px=self.cfg.bev_size_px,
                                  res_m=self.cfg.bev_res_m, with_label=False)
        return raster

    def _decide(self, obs, li: np.ndarray, yaw: np.ndarray, raster: np.ndarray | None, point: np.ndarray,
                noise: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(tokens (B, 3), tracked points (B, 2), found (B,)), from the memo where it has them."""
        prev = self.tracked[li]
        if self.memo is None:
            return self._forward(obs, li, yaw, raster, point, noise, prev)
        keys = DecisionMemo.keys(
            [self.world_keys[int(i)] for i in li],
            [np.asarray(obs.x[li], np.float64), np.asarray(obs.y[li], np.float64), np.asarray(yaw, np.float64),
             np.asarray(obs.ego_motion[li], np.float32), point.astype(np.float32), np.asarray(noise, np.int64),
             np.asarray(prev, np.float64)],
            raster if self.faults.bev_noise else None)
        cached = self.memo.lookup(keys)
        tokens = np.zeros((li.size, 3), np.int64)
        tracked = np.zeros((li.size, 2))
        found = np.zeros(li.size, dtype=bool)
        for k, c in enumerate(cached):
            if c is not None:
                tokens[k], tracked[k], found[k] = c
        m = np.flatnonzero([c is None for c in cached])
        if m.size:
            t, tr, f = self._forward(obs, li[m], yaw[m], raster[m] if raster is not None else None,
                                     point[m], noise[m], prev[m])
            tokens[m], tracked[m], found[m] = t, tr, f
            self.memo.store([keys[j] for j in m], t, tr, f)
        return tokens, tracked, found

    def _forward(self, obs, li: np.ndarray, yaw: np.ndarray, raster: np.ndarray | None, point: np.ndarray,
                 noise: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if raster is None:
            raster = self._render(obs, li, yaw)
        data = {"raster": torch.from_numpy(raster).to(torch.float32),
                "target_point": torch.from_numpy(point.astype(np.float32)),
                "target_noise": torch.from_numpy(noise),
                "ego_motion": torch.from_numpy(obs.ego_motion[li].astype(np.float32))[:, None, :]}
        t0 = time.perf_counter()
        seq, seg = self.predictor.predict(data)
        self.last_infer_s += time.perf_counter() - t0
        if self.target == "oracle_segmentation":
            _, label = render_inputs(obs.world, obs.x[li], obs.y[li], yaw, li, size_px=self.cfg.bev_size_px,
                                     res_m=self.cfg.bev_res_m, with_label=True)
            assert label is not None
            seg = torch.nn.functional.one_hot(torch.from_numpy(label).long(), seg.shape[1]).permute(0, 3, 1, 2)
        tracked, found = track_target(seg, prev, self.cfg.bev_res_m)
        return seq[:, 1:4].numpy().astype(np.int64), tracked, found

    def _point_faults(self, obs, li: np.ndarray, point: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        fcfg = self.faults
        if fcfg.target_drift:
            step = np.stack([r.normal(0.0, fcfg.drift_step_m, 2) for r in rngs]) if li.size else np.zeros((0, 2))
            self.drift[li] += np.where(self.first[li, None], 0.0, step)
            point = point + self.drift[li]
        if fcfg.phantom_target:
            near = obs.y[li] < fcfg.edge_y_m
            jump = np.array([r.random() < fcfg.p_phantom for r in rngs], dtype=bool)
            self.phantom[li] = near & (self.phantom[li] | (jump & ~self.first[li]))
            if self.phantom[li].any():
                from sim.bev import world_to_ego

                px = obs.world.target_xy[li, 0]
                py = np.full(li.size, fcfg.slot_x1_y_m - fcfg.phantom_offset_m)
                ex, ey = world_to_ego(obs.x[li], obs.y[li], np.deg2rad(obs.yaw[li]), px, py)
                point = np.where(self.phantom[li, None], np.stack([ex, ey], axis=1), point)
        return point


def load_model(path: str | Path | None = None) -> ParkingModel:
    """A ``bev_small`` (or any raster config) model from a safetensors file with its config."""
    import json

    from safetensors import safe_open
    from safetensors.torch import load_file

    from policy.config import ModelConfig

    p = Path(path) if path is not None else DEFAULT_CHECKPOINT
    if not p.is_file():
        raise FileNotFoundError(f"policy checkpoint not found: {p}")
    with safe_open(str(p), framework="pt") as fh:
        meta = fh.metadata() or {}
    if "config" not in meta:
        raise ValueError(f"{p}: no model config in the safetensors metadata")
    raw = json.loads(meta["config"])
    for k in ("encoder_widths", "motion_hidden", "seg_weights"):
        raw[k] = tuple(raw[k])
    model = ParkingModel(ModelConfig(**raw))
    model.load_state_dict(load_file(str(p)), strict=True)
    return model.eval()


def ensemble_members(checkpoint: str | Path | None) -> list[Path | None]:
    """The files of a checkpoint argument: ``"A+B+C"`` (``ENSEMBLE_SEP``) names an ensemble of
    three, unless a file of that very name exists; ``"shipped"`` in an ensemble is the packaged
    file; None is the packaged file alone."""
    if checkpoint is None:
        return [None]
    text = str(checkpoint)
    if ENSEMBLE_SEP not in text or Path(text).is_file():
        return [Path(text)]
    return [None if part == "shipped" else Path(part) for part in text.split(ENSEMBLE_SEP)]


def make_policy(faults: str | None = None, seed: int = 0, checkpoint: str | Path | None = None,
                target: str = "tracked", memo: bool | DecisionMemo = False, fast: bool = True) -> TransformerPolicy:
    """The factory ``pss-sim eval --policy transformer`` and ``pss-eval`` (with ``memo``) call.

    ``checkpoint``: a safetensors file, None for the packaged one, or ``"A+B+C"`` for an ensemble
    (:func:`ensemble_members`).
    ``memo``: True for a memo of this policy's own, or a :class:`DecisionMemo` to share. Its
    values are a function of its keys for one set of weights and one ``target`` mode whatever
    the perception faults and the seed (the fault and noise draws are in the key, the
    ``mask_loss_edge`` fault acts on the looked-up value), so policies with the same checkpoint
    and target mode may share one."""
    shared = memo if isinstance(memo, DecisionMemo) else (DecisionMemo() if memo else None)
    first, *rest = (load_model(p) for p in ensemble_members(checkpoint))
    return TransformerPolicy(first, faults=fault_config(faults), seed=seed, target=target,
                             memo=shared, fast=fast, members=rest)
