"""Kinematic replica of the E2E Parking Town04 lot and its evaluation protocol.

Modules: `world` (lot map + per-seed layout), `vehicle` (bicycle + longitudinal model),
`geometry` (oriented-rectangle SAT), `judge` (reference section 4), `protocol` (targets,
poses, seeds), `batch`/`runner` (vectorised closed loop), `shield` (PSS runtime adapter),
`metrics` (TSR..AIT and CSVs), `evaluate` (driver), `planner`/`expert` (rear-in expert),
`staged_expert` (the policy's demonstrator), `layout_features` (what a layout asks of a policy),
`bev` (semantic raster), `env` (gymnasium), `record`, `plots`, `cli`.
"""

from sim.batch import BatchWorld, Observation
from sim.bev import BevConfig, render_bev
from sim.env import ENV_ID, PSSParkingEnv
from sim.evaluate import EvalConfig, EvalRun, evaluate
from sim.expert import ExpertConfig, ExpertPolicy
from sim.geometry import points_in_rects, rect_corners, rects_overlap
from sim.judge import OUTCOMES, JudgeConfig, Outcome
from sim.metrics import COLUMNS, AttemptRecord, aggregate, round_table, write_outputs
from sim.planner import Path, PlannerConfig, PlanningFailed, plan_rear_in
from sim.protocol import Attempt, eval_targets, initial_poses, protocol, training_targets
from sim.runner import BatchPolicy, BatchResult, SimConfig, run_batch
from sim.shield import ShieldAdapter, ShieldUnavailable
from sim.vehicle import COMMAND_DTYPE, STATE_DTYPE, VehicleParams
from sim.world import Footprint, Layout, LotMap, Obstacles, load_lot, make_layout

__all__ = [
    "COLUMNS",
    "COMMAND_DTYPE",
    "ENV_ID",
    "OUTCOMES",
    "STATE_DTYPE",
    "Attempt",
    "AttemptRecord",
    "BatchPolicy",
    "BatchResult",
    "BatchWorld",
    "BevConfig",
    "EvalConfig",
    "EvalRun",
    "ExpertConfig",
    "ExpertPolicy",
    "Footprint",
    "JudgeConfig",
    "Layout",
    "LotMap",
    "Observation",
    "Obstacles",
    "Outcome",
    "PSSParkingEnv",
    "Path",
    "PlannerConfig",
    "PlanningFailed",
    "ShieldAdapter",
    "ShieldUnavailable",
    "SimConfig",
    "VehicleParams",
    "aggregate",
    "eval_targets",
    "evaluate",
    "initial_poses",
    "load_lot",
    "make_layout",
    "plan_rear_in",
    "points_in_rects",
    "protocol",
    "rect_corners",
    "rects_overlap",
    "render_bev",
    "round_table",
    "run_batch",
    "training_targets",
    "write_outputs",
]
