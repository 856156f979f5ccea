"""pss-codegen SPEC [-o OUT] [--batch] [--check]."""

from __future__ import annotations

from pathlib import Path

import pytest

import pss_spec
from pss_codegen import generate_batch, generate_scalar
from pss_codegen.cli import main

SPEC = str(pss_spec.DEFAULT_SPEC)


def test_write_then_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pss.py"
    assert main([SPEC, "-o", str(out)]) == 0
    assert out.read_text() == generate_scalar(pss_spec.load(SPEC))
    assert main([SPEC, "-o", str(out), "--check"]) == 0
    out.write_text(out.read_text().replace("v_limit = 7.5", "v_limit = 9.9"))
    assert main([SPEC, "-o", str(out), "--check"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is not what" in err and "line" in err
    assert main([SPEC, "-o", str(tmp_path / "missing.py"), "--check"]) == 1
    assert "missing" in capsys.readouterr().err


def test_batch_and_stdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([SPEC, "--batch"]) == 0
    assert capsys.readouterr().out == generate_batch(pss_spec.load(SPEC))
    out = tmp_path / "b.py"
    assert main([SPEC, "--batch", "-o", str(out)]) == 0
    assert main([SPEC, "--batch", "-o", str(out), "--check"]) == 0
    assert main([SPEC, "-o", str(out), "--check"]) == 1  # the scalar module is something else


def test_invalid_spec_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(Path(SPEC).read_text().replace("expr: speed >= v_limit", "expr: speed >= v_limmit"))
    assert main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert "v_limmit" in err and "bad.yaml" in err
    assert main([SPEC, "--check"]) == 2


def test_committed_runtime_is_current() -> None:
    root = Path(__file__).resolve().parents[2]
    assert main(["pss_spec/specs/pss.yaml" if (root / "pss_spec").exists() else SPEC,
                 "-o", str(root / "pss_codegen/generated/pss.py"), "--check"]) == 0
