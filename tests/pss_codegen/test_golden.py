"""The committed generated runtime is what the generator produces (golden files).

Regenerate after an intended change with ``PSS_UPDATE_GOLDEN=1 pytest tests/pss_codegen``.
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import pss_spec
from pss_codegen import GENERATOR_VERSION, generate_batch, generate_scalar

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = {"pss.py": generate_scalar, "pss_batch.py": generate_batch}
UPDATE = os.environ.get("PSS_UPDATE_GOLDEN") == "1"


@pytest.fixture(scope="module")
def spec() -> pss_spec.Spec:
    return pss_spec.load(pss_spec.DEFAULT_SPEC)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_committed_module_is_what_the_spec_generates(spec: pss_spec.Spec, name: str) -> None:
    path = ROOT / "pss_codegen" / "generated" / name
    text = GOLDEN[name](spec)
    if UPDATE:
        path.write_text(text, encoding="utf-8")
    assert path.read_text(encoding="utf-8") == text, (
        f"{path} is stale: run PSS_UPDATE_GOLDEN=1 pytest tests/pss_codegen, or "
        f"pss-codegen pss_spec/specs/pss.yaml -o pss_codegen/generated/{name}{' --batch' if 'batch' in name else ''}")


def test_generation_is_deterministic_and_has_a_provenance_header(spec: pss_spec.Spec) -> None:
    a, b = generate_scalar(spec), generate_scalar(pss_spec.load(pss_spec.DEFAULT_SPEC))
    assert a == b
    head = a[:600]
    sha = hashlib.sha256(Path(pss_spec.DEFAULT_SPEC).read_bytes()).hexdigest()
    assert "generated: edit the spec, not this file" in head
    assert "source:    pss_spec/specs/pss.yaml" in head
    assert f"sha256:    {sha}" in head
    assert f"generator: pss_codegen {GENERATOR_VERSION}" in head
    assert not re.search(r"\d{4}-\d\d-\d\d|\d\d:\d\d:\d\d", a), "no timestamps in generated code"
    assert generate_batch(spec) == generate_batch(spec)


def test_generated_code_is_readable(spec: pss_spec.Spec) -> None:
    text = generate_scalar(spec)
    assert "v_limit = 7.5  # km/h" in text
    assert "T_stall = 21  # ticks" in text
    for g in spec.guards:
        assert f"# pss.yaml:{g.loc.line}\ndef {g.name}(" in text
        assert f'"""{g.description}' in text
    for o in spec.outputs:
        assert f"# pss.yaml:{o.loc.line}\ndef {o.name}(" in text
    for r in spec.rules:
        assert f"# {r.id} (pss.yaml:{r.loc.line}):" in text
    assert max(len(line) for line in text.splitlines()) <= 100


def _imports(text: str) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            mods.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module.split(".")[0])
    return mods


def test_scalar_imports_only_the_standard_library(spec: pss_spec.Spec) -> None:
    mods = _imports(generate_scalar(spec))
    assert mods <= set(sys.stdlib_module_names) | {"__future__"}, mods
    assert _imports(generate_batch(spec)) - set(sys.stdlib_module_names) - {"__future__"} == {"numpy"}


def test_scalar_runs_without_numpy_or_the_toolkit() -> None:
    code = ("import sys; sys.modules['numpy'] = None; sys.modules['pss_spec'] = None\n"
            "import runpy; g = runpy.run_path(sys.argv[1]); sh = g['Shield']()\n"
            "print(sh.step(dict(x=250.0, y=-200.0, yaw=90.0, vx=1.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,"
            " throttle=0.4, brake=0.0, steer=0.1, reverse=False))['mode'])")
    out = subprocess.run([sys.executable, "-c", code, str(ROOT / "pss_codegen/generated/pss.py")],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "z1"


def test_golden_modules_import_and_step() -> None:
    from pss_codegen.generated import pss, pss_batch

    inputs = dict(x=250.0, y=-200.0, yaw=90.0, vx=3.0, vy=0.0, vz=0.0, x_goal=300.0, gear=1,
                  throttle=0.4, brake=0.0, steer=0.1, reverse=False)
    out = pss.Shield().step(inputs)
    assert out == {"throttle": 0.0, "brake": 0.0, "steer": 0.1, "reverse": False, "mode": "z2", "failsafe": False}
    assert tuple(inputs) == pss.Shield.INPUTS
    assert pss.Shield.OUTPUTS == ("throttle", "brake", "steer", "reverse", "mode", "failsafe")
    assert pss.Shield.MODES == ("z1", "z2", "z3", "z4", "z5", "z6", "failsafe")
    assert pss.Shield.PARAMETERS["v_limit"] == 7.5
    b = pss_batch.BatchShield(3)
    res = b.step({k: [v] * 3 for k, v in inputs.items()})
    assert res["mode"].tolist() == [1, 1, 1] and res["mode"].dtype.itemsize <= 2
    assert res["throttle"].tolist() == [0.0] * 3 and not res["failsafe"].any()


@pytest.mark.skipif(shutil.which("ruff") is None and not (ROOT / ".venv/bin/ruff").exists(), reason="ruff absent")
def test_generated_modules_are_ruff_clean() -> None:
    ruff = shutil.which("ruff") or str(ROOT / ".venv/bin/ruff")
    files = [str(ROOT / "pss_codegen/generated" / n) for n in GOLDEN]
    res = subprocess.run([ruff, "check", "--no-cache", "--no-force-exclude", *files], capture_output=True, text=True,
                         check=False,
                         cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
