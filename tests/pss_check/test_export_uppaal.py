"""UPPAAL export: well-formed XML, structurally sound (templates, locations, init, declarations)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from pss_check.export_promela import build_model
from pss_check.export_uppaal import export_uppaal
from pss_spec import load

ROOT = Path(__file__).resolve().parents[2]
SPECS = [*sorted((ROOT / "tests" / "pss_check" / "specs").glob("*.yaml")),
         ROOT / "pss_spec" / "specs" / "pss_paper.yaml", ROOT / "pss_spec" / "specs" / "pss.yaml"]


@pytest.mark.parametrize("path", SPECS, ids=lambda p: p.name)
def test_uppaal_xml_is_sound(path: Path) -> None:
    spec = load(path)
    m = build_model(spec)
    text = export_uppaal(spec, m)
    assert text.startswith('<?xml version="1.0" encoding="utf-8"?>')
    assert "<!DOCTYPE nta" in text
    root = ET.fromstring(text.split("\n", 2)[2])  # past the declaration and the DOCTYPE
    assert root.tag == "nta"
    assert [c.tag for c in root][:2] == ["declaration", "template"]
    assert root.find("system") is not None and "system shield;" in (root.findtext("system") or "")
    decl = root.findtext("declaration") or ""
    # every state variable is declared, with its bounded type
    for v in spec.variables:
        assert re.search(rf"^(bool|int(\[0,\d+\])?) v_{v.name} = ", decl, re.M), v.name
        if v.name in m.caps:
            assert f"int[0,{m.caps[v.name]}] v_{v.name}" in decl
    assert f"const int K = {len(m.ab.classes)};" in decl
    assert "void tick(int[0,K-1] k) {" in decl
    assert decl.count("{") == decl.count("}")
    templates = root.findall("template")
    assert len(templates) == 1
    t = templates[0]
    assert t.findtext("name") == "Shield"
    locs = {loc.get("id"): loc for loc in t.findall("location")}
    assert locs and all(loc.findtext("name") for loc in locs.values())
    init = t.find("init")
    assert init is not None and init.get("ref") in locs
    trans = t.findall("transition")
    assert trans
    for tr in trans:
        src, dst = tr.find("source"), tr.find("target")
        assert src is not None and dst is not None
        assert src.get("ref") in locs and dst.get("ref") in locs
    # the tick: one edge from the initial location selecting the input class
    tick = [tr for tr in trans if tr.find("source").get("ref") == init.get("ref")]  # type: ignore[union-attr]
    assert len(tick) == 1
    labels = {lab.get("kind"): lab.text for lab in tick[0].findall("label")}
    assert labels["select"] == f"k : int[0,{len(m.ab.classes) - 1}]"
    assert labels["update"] == "tick(k)"
    # every location is reachable back to the tick location (a loop)
    back = {tr.find("source").get("ref") for tr in trans  # type: ignore[union-attr]
            if tr.find("target").get("ref") == init.get("ref")}  # type: ignore[union-attr]
    assert set(locs) <= back | {init.get("ref")} or set(locs) == {init.get("ref")}
    # committed intermediate location only where counters come down from their cap
    if m.countdown_counters():
        assert any(loc.find("committed") is not None for loc in locs.values())
    # one query per property (+ deadlock freedom)
    q = root.find("queries")
    assert q is not None and len(q.findall("query")) == len(spec.properties) + 1


def test_uppaal_deterministic() -> None:
    spec = load(ROOT / "tests" / "pss_check" / "specs" / "tiny.yaml")
    m = build_model(spec)
    assert export_uppaal(spec, m) == export_uppaal(spec, m)
