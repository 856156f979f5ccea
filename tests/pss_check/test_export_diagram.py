"""The operational-state diagrams (DOT, Mermaid): golden files, path conditions, CLI.

Regenerate the golden files after an intended change with
``PSS_UPDATE_GOLDEN=1 pytest tests/pss_check/test_export_diagram.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pss_check.export_cli import main
from pss_check.export_diagram import entries, export_dot, export_mermaid
from pss_spec import load

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("golden")
TINY = Path(__file__).with_name("specs") / "tiny.yaml"
UPDATE = os.environ.get("PSS_UPDATE_GOLDEN") == "1"


@pytest.mark.parametrize("name", ["pss", "pss_paper", "pss_fixed"])
@pytest.mark.parametrize(("fmt", "ext"), [("dot", "dot"), ("mermaid", "mmd")])
def test_golden(name: str, fmt: str, ext: str) -> None:
    spec = load(ROOT / "pss_spec" / "specs" / f"{name}.yaml")
    text = export_dot(spec) if fmt == "dot" else export_mermaid(spec)
    path = GOLDEN / f"{name}.{ext}"
    if UPDATE:
        path.write_text(text)
    assert path.read_text() == text, f"{path} is stale: run PSS_UPDATE_GOLDEN=1 pytest {__file__}"


def test_every_apply_becomes_one_labelled_way_into_its_state() -> None:
    spec = load(TINY)
    got = [(e.state, e.rule, e.output, e.condition) for e in entries(spec)]
    assert got == [("z3", "R3", "y3", "latch"), ("z2", "R4", "y2", "u1")]
    dot = export_dot(spec)
    assert 'z1 -> z3 [label="R3: latch / y3"];' in dot and 'z1 -> z2 [label="R4: u1 / y2"];' in dot
    assert "z1 -> failsafe" in dot and "penwidth=2" in dot.split("z1 [", 1)[1].split("\n", 1)[0]


def test_else_branches_carry_the_negated_conditions() -> None:
    text = TINY.read_text().replace(
        "    when: latch\n    do: [{apply: y3}]",
        "    when: latch\n    do: [{if: u1, then: [{apply: y2}], else: [{apply: y3}]}]")
    spec = load(text)
    conds = {(e.rule, e.output): e.condition for e in entries(spec)}
    assert conds[("R3", "y2")] == "latch and u1"
    assert conds[("R3", "y3")] == "latch and not (u1)"


def test_the_cli_writes_both_formats(tmp_path: Path) -> None:
    for fmt, ext in (("dot", "dot"), ("mermaid", "mmd")):
        out = tmp_path / "sub" / f"pss.{ext}"
        assert main([str(ROOT / "pss_spec" / "specs" / "pss.yaml"), "--to", fmt, "-o", str(out)]) == 0
        assert out.read_text() == (GOLDEN / f"pss.{ext}").read_text()
