"""pss_codegen: generate the runtime shields from a PSS spec.

Public API: :func:`generate_scalar` / :func:`generate_batch` (module source text),
:func:`build` (generate and import both in memory), :data:`GENERATOR_VERSION`.
The command line is ``pss-codegen SPEC [-o OUT] [--batch] [--check]`` (:mod:`pss_codegen.cli`).
"""

from __future__ import annotations

from .build import build
from .emit import GENERATOR_VERSION
from .scalar import generate_scalar

__all__ = ["GENERATOR_VERSION", "build", "generate_batch", "generate_scalar"]


def __getattr__(name: str) -> object:
    if name == "generate_batch":
        from .batch import generate_batch

        return generate_batch
    raise AttributeError(name)
