"""pss_check: guard overlaps, exact reachability, property proofs and counterexamples.

Modules: ``solver`` (the only z3 importer), ``abstract`` (input classes), ``vec`` (numpy
tick), ``explore`` (BFS with counter saturation), ``props`` (proofs/counterexamples),
``check`` (all analyses -> findings), ``report`` (text/JSON/SARIF/JUnit), ``traces``
(``--save-traces``), ``promela`` (SPIN export), ``cli``.
"""

from __future__ import annotations

from .check import ANALYSES, Result, run_check
from .findings import Finding

__all__ = ["ANALYSES", "Finding", "Result", "run_check"]
