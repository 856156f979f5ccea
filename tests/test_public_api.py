"""The public API of every package: `__all__` names exist, `py.typed` ships, and the core
(pss_spec, pss_codegen, pss_check) imports without torch."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGES = ["pss_spec", "pss_codegen", "pss_check", "sim", "policy", "pss_eval"]


@pytest.mark.parametrize("name", PACKAGES)
def test_all_names_exist_and_py_typed_ships(name):
    mod = importlib.import_module(name)
    assert isinstance(mod.__all__, list | tuple)
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert missing == []
    assert len(set(mod.__all__)) == len(mod.__all__)
    assert (Path(mod.__file__).parent / "py.typed").is_file()


def test_core_imports_without_torch_or_the_simulator():
    code = ("import sys; import pss_spec, pss_codegen, pss_check; "
            "bad = [m for m in ('torch', 'sim', 'gymnasium', 'matplotlib') if m in sys.modules]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


def test_only_one_module_of_pss_check_imports_z3():
    root = Path(importlib.import_module("pss_check").__file__).parent
    importers = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")
                       if any(line.strip().startswith(("import z3", "from z3")) for line in p.read_text().splitlines()))
    assert importers == ["engine/solver.py"]
