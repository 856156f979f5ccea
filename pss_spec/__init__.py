"""pss_spec: the PSS spec language — load a YAML spec into a typed, immutable model.

Public API: :func:`load`, :data:`DEFAULT_SPEC`, :data:`PAPER_SPEC`, :class:`SpecError`,
:class:`Interpreter` (the reference semantics), the model types in :mod:`pss_spec.model`, and
the spec transformations :func:`ablate` / :func:`with_parameters` (:mod:`pss_spec.transform`).
"""

from __future__ import annotations

from pathlib import Path

from .errors import Diagnostic, SpecError, SpecLimitError, SpecSyntaxError, SpecTypeError
from .interp import InputNameError, Interpreter
from .loader import FORMAT_VERSION, load
from .model import Spec
from .transform import ABLATION_SETS, ablate, with_parameters

__all__ = [
    "ABLATION_SETS",
    "DEFAULT_SPEC",
    "FIXED_SPEC",
    "FORMAT_VERSION",
    "PAPER_SPEC",
    "SPECS_DIR",
    "Diagnostic",
    "InputNameError",
    "Interpreter",
    "Spec",
    "SpecError",
    "SpecLimitError",
    "SpecSyntaxError",
    "SpecTypeError",
    "ablate",
    "load",
    "with_parameters",
]

SPECS_DIR = Path(__file__).resolve().parent / "specs"
#: The released supervisor's exact semantics (the default everywhere).
DEFAULT_SPEC = SPECS_DIR / "pss.yaml"
#: The paper's formal guards and outputs taken literally.
PAPER_SPEC = SPECS_DIR / "pss_paper.yaml"
#: The released supervisor, minimally changed so that every property is proved.
FIXED_SPEC = SPECS_DIR / "pss_fixed.yaml"
