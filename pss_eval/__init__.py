"""pss_eval: the paper's closed-loop study rerun in the simulator (`pss-eval`), with statistics.

Modules: :mod:`pss_eval.configs` (the configurations), :mod:`pss_eval.engine` (one unit of work,
with the exact speculative execution of the carried supervisor state), :mod:`pss_eval.executor`
(local processes or Ray), :mod:`pss_eval.study` (the driver), :mod:`pss_eval.stats` (Wilson,
McNemar, per-round variability, interference), :mod:`pss_eval.report` (Markdown, CSV, PNG, JSON)
and :mod:`pss_eval.cli`. docs/eval.md describes the study.
"""

from __future__ import annotations

from .configs import Config, standard_configs
from .engine import ShieldSpec, UnitTask, run_unit
from .executor import LocalExecutor, make_executor
from .stats import Interference, mcnemar_exact, wilson
from .study import StudyPlan, StudyResult, run_study

__all__ = [
    "Config",
    "Interference",
    "LocalExecutor",
    "ShieldSpec",
    "StudyPlan",
    "StudyResult",
    "UnitTask",
    "make_executor",
    "mcnemar_exact",
    "run_study",
    "run_unit",
    "standard_configs",
    "wilson",
]
