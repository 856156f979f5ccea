"""Promela export: visitor completeness, determinism, and SPIN's state count == pss-check's."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pss_check.engine.explore import explore
from pss_check.export_promela import (
    CaseVisitor,
    ExportError,
    PromelaExpr,
    build_model,
    export_promela,
    property_exprs,
)
from pss_check.export_uppaal import UppaalExpr
from pss_spec import load
from pss_spec.expr import INT, NODE_TYPES, Call, Name

ROOT = Path(__file__).resolve().parents[2]
SMALL = [*sorted((ROOT / "tests" / "pss_check" / "specs").glob("*.yaml")),
         ROOT / "pss_spec" / "specs" / "pss_paper.yaml"]
HAVE_SPIN = shutil.which("spin") is not None and shutil.which("gcc") is not None


@pytest.mark.parametrize("cls", [CaseVisitor, PromelaExpr, UppaalExpr])
def test_visitor_covers_every_node_type(cls: type) -> None:
    missing = [t.__name__ for t in NODE_TYPES if not hasattr(cls, "visit_" + t.__name__)]
    assert not missing


def test_nodes_impossible_after_abstraction_raise_clearly() -> None:
    spec = load(ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml")
    m = build_model(spec)
    vis = PromelaExpr(m, lambda n: "w_" + n, lambda n: "v_" + n, lambda c: "ch_" + c)
    c = Name("c", kind="var", ty=INT)
    with pytest.raises(ExportError, match="real arithmetic"):
        vis.visit(Call("sqrt", (c,), ty=INT))
    v = Name("v", kind="input", ty=spec.input_by_name["v"].type)
    from pss_spec.expr import BOOL, Compare
    with pytest.raises(ExportError, match="mixes an input and the discrete state"):
        vis.visit(Compare("<", c, v, ty=BOOL))
    with pytest.raises(ExportError, match="name kind"):
        vis.visit(Name("x", kind="bogus", ty=INT))


@pytest.mark.parametrize("path", SMALL, ids=lambda p: p.name)
def test_export_is_deterministic(path: Path, tmp_path: Path) -> None:
    # fresh processes: the text depends only on the spec (no timestamps, no hash order);
    # within one process z3's enumeration of the classes may differ between calls
    outs = []
    for i in range(2):
        f = tmp_path / f"m{i}.pml"
        subprocess.run([sys.executable, "-m", "pss_check.export_cli", str(path), "--to", "promela", "-o", str(f)],
                       cwd=ROOT, check=True, env={**os.environ, "PYTHONHASHSEED": str(i)})
        outs.append(f.read_text())
    assert outs[0] == outs[1]
    assert "hidden byte mode;" in outs[0] and "active proctype shield()" in outs[0]
    assert "time" not in outs[0].split("*/")[0].lower()


def _pan(pml: str, tmp: Path, defines: tuple[str, ...] = (), pan_args: tuple[str, ...] = ("-A",)) -> str:
    (tmp / "m.pml").write_text(pml)
    subprocess.run(["spin", "-o2", *defines, "-a", "m.pml"], cwd=tmp, check=True, capture_output=True)
    subprocess.run(["gcc", "-O2", "-DSAFETY", "-DNOREDUCE", "-o", "pan", "pan.c"], cwd=tmp, check=True,
                   capture_output=True)
    return subprocess.run(["./pan", "-m1000000", *pan_args], cwd=tmp, capture_output=True, text=True,
                          timeout=120, check=False).stdout


@pytest.mark.skipif(not HAVE_SPIN, reason="spin/gcc not installed (apt-get install -y spin)")
@pytest.mark.parametrize("path", SMALL, ids=lambda p: p.name)
def test_spin_state_count_equals_pss_check(path: Path, tmp_path: Path) -> None:
    spec = load(path)
    m = build_model(spec)
    g = explore(m.ab, property_exprs(spec))
    assert not g.truncated
    out = _pan(export_promela(spec, build_model(spec, m.ab, g.caps)), tmp_path)
    stored = int(re.search(r"(\d+) states, stored", out).group(1))  # type: ignore[union-attr]
    trans = int(re.search(r"(\d+) transitions", out).group(1))  # type: ignore[union-attr]
    assert stored == g.n_states
    # SPIN takes every (state, class) pair once, plus the initial state
    assert trans >= g.n_states * len(m.ab.classes) + 1


@pytest.mark.skipif(not HAVE_SPIN, reason="spin/gcc not installed (apt-get install -y spin)")
def test_refuted_invariant_is_an_assertion_violation(tmp_path: Path) -> None:
    src = (ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml").read_text()
    # without R4 the speed cut is gone: 'cut' (v >= v_lim implies throttle == 0) is refuted
    bad = src.replace("  - id: R4\n    description: cut\n    when: u1\n    do: [{apply: y2}]\n", "")
    assert bad != src
    (tmp_path / "bad.yaml").write_text(bad)
    spec = load(tmp_path / "bad.yaml")
    out = _pan(export_promela(spec), tmp_path, pan_args=())
    assert "assertion violated" in out and "errors: 1" in out
    # the released tiny spec proves it: no violation
    ok = _pan(export_promela(load(ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml")), tmp_path, pan_args=())
    assert "errors: 0" in ok


@pytest.mark.skipif(not HAVE_SPIN, reason="spin/gcc not installed (apt-get install -y spin)")
def test_reachable_property_witness(tmp_path: Path) -> None:
    spec = load(ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml")
    out = _pan(export_promela(spec), tmp_path, defines=("-DREACH_latch_reach", "-DNO_INVARIANTS"), pan_args=())
    assert "assertion violated" in out  # z3 (the latch) is reachable
