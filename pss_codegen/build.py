"""Generate and import a spec's shields in memory (no files written).

The generated source is registered with :mod:`linecache` under a pseudo file name, so
tracebacks and ``inspect.getsource`` show the generated lines.
"""

from __future__ import annotations

import hashlib
import linecache
import os
import sys
import types

from pss_spec import load
from pss_spec.model import Spec
from pss_spec.quoting import one_line

from .scalar import generate_scalar

__all__ = ["build", "import_source"]


def import_source(source: str, module_name: str, filename: str) -> types.ModuleType:
    """Execute ``source`` as a fresh module, its lines registered with linecache."""
    linecache.cache[filename] = (len(source), None, source.splitlines(keepends=True), filename)
    mod = types.ModuleType(module_name)
    mod.__file__ = filename
    code = compile(source, filename, "exec")
    # registered under a name derived from the source's hash, so inspect, pickle and typing find
    # it; the same spec built twice yields the same name (bounded by the distinct specs built)
    sys.modules[module_name] = mod
    try:
        exec(code, mod.__dict__)  # the text was just generated from a validated spec
    except BaseException:
        del sys.modules[module_name]
        raise
    return mod


def build(spec_or_path: Spec | str | os.PathLike[str]) -> types.ModuleType:
    """Generate the scalar and batch shields for a spec and import them in memory.

    Returns a module holding ``Shield`` (scalar, standard library only) and ``BatchShield``
    (numpy), plus the scalar module's metadata (``INPUTS``, ``OUTPUTS``, ``PARAMETERS``,
    ``MODES``...). The batch module itself is ``module.batch``.
    """
    spec = spec_or_path if isinstance(spec_or_path, Spec) else load(spec_or_path)
    src = generate_scalar(spec)
    tag = hashlib.sha256(src.encode()).hexdigest()[:12]
    mod = import_source(src, f"pss_codegen._built_{tag}", f"<pss_codegen {one_line(spec.name)} {tag}>")
    from .batch import generate_batch

    bsrc = generate_batch(spec)
    btag = hashlib.sha256(bsrc.encode()).hexdigest()[:12]
    bmod = import_source(bsrc, f"pss_codegen._built_batch_{btag}", f"<pss_codegen batch {one_line(spec.name)} {btag}>")
    mod.batch = bmod  # type: ignore[attr-defined]
    mod.BatchShield = bmod.BatchShield  # type: ignore[attr-defined]
    return mod
