"""The CI profile does not depend on test order or on which test modules were loaded first."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests import conftest

ROOT = Path(__file__).resolve().parents[1]


def test_every_project_module_is_imported_before_collection() -> None:
    """A module the conftest misses would add its constants to Hypothesis's pool mid-run."""
    on_disk: set[str] = set()
    for pkg in conftest.PROJECT_PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            parts = p.relative_to(ROOT).with_suffix("").parts
            on_disk.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    missing = on_disk - set(conftest.PROJECT_MODULES)
    # only modules of an optional extra that is not installed may be missing
    for name in sorted(missing):
        with pytest.raises(ImportError):
            __import__(name)


def _probe(*selection: str, reverse: bool, tmp_path: Path) -> list[str]:
    out = tmp_path / f"draws-{len(selection)}-{int(reverse)}.jsonl"
    env = {**os.environ, "PSS_PROBE_OUT": str(out), "CI": "true", "HYPOTHESIS_PROFILE": "ci"}
    env.pop("PSS_TEST_ORDER", None)
    if reverse:
        env["PSS_TEST_ORDER"] = "reverse"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *selection, "tests/order_probe.py"]
    r = subprocess.run(cmd, check=False, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out.read_text(encoding="utf-8").splitlines()


def test_draws_are_the_same_alone_after_other_modules_and_reversed(tmp_path: Path) -> None:
    alone = _probe(reverse=False, tmp_path=tmp_path)
    # modules the probe itself never imports (pss_check, sim): their constants must not leak in
    others = ["tests/pss_check/test_state_exprs.py", "tests/sim/test_geometry.py"]
    after = _probe(*others, reverse=False, tmp_path=tmp_path)
    before = _probe(*others, reverse=True, tmp_path=tmp_path)
    assert len(alone) == 30
    assert alone == after == before
