"""pss_spec/schema.json stays in sync with the loader and accepts the packaged specs."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
import yaml

import pss_spec
from pss_spec.loader import KEYS

SCHEMA = json.loads((Path(pss_spec.__file__).parent / "schema.json").read_text())


def section(name: str) -> dict:
    return SCHEMA if name == "spec" else SCHEMA["$defs"][name]


@pytest.mark.parametrize("name", sorted(KEYS))
def test_schema_keys_match_loader(name):
    d = section(name)
    assert set(d["properties"]) == set(KEYS[name])
    assert set(d["required"]) == {k for k, req in KEYS[name].items() if req}
    assert d["additionalProperties"] is False


@pytest.mark.parametrize("path", sorted(pss_spec.SPECS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_packaged_specs_validate_against_schema(path):
    jsonschema.validate(yaml.safe_load(path.read_text()), SCHEMA)
    pss_spec.load(path)


def test_schema_rejects_an_unknown_key():
    doc = yaml.safe_load(pss_spec.DEFAULT_SPEC.read_text())
    doc["guards"]["u1"]["exprr"] = "x"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, SCHEMA)
