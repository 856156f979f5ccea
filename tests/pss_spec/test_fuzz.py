"""load() on arbitrary input: a Spec or a SpecError, never anything else; nothing executes."""

from __future__ import annotations

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pss_spec
from pss_spec import SpecError
from tests.pss_spec.mini import MINI


def load_or_spec_error(text: str) -> None:
    try:
        spec = pss_spec.load(text, name="fuzz.yaml")
    except SpecError as exc:
        assert exc.diagnostics, "a SpecError always carries a diagnostic"
        assert all(d.line >= 1 and d.col >= 1 for d in exc.diagnostics)
        # a one-line str ending in .yaml/.yml is read as a path (documented in load())
        assert str(exc).startswith("fuzz.yaml:") or exc.first.code == "io"
    else:
        assert isinstance(spec, pss_spec.Spec)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(max_size=400))
def test_arbitrary_text(text):
    load_or_spec_error(text)


yaml_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=True),
    st.text(max_size=30),
    st.sampled_from(["speed >= v_limit", "count + 1 tick", "z1", "u1", "not reverse", "__import__('os')", "1e400"]),
)
yaml_trees = st.recursive(
    yaml_scalars,
    lambda kids: st.one_of(st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=12), kids, max_size=5)),
    max_leaves=30,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(yaml_trees)
def test_arbitrary_yaml_trees(tree):
    load_or_spec_error(yaml.safe_dump(tree, allow_unicode=True))


SECTION_KEYS = [
    "parameters",
    "inputs",
    "derived",
    "variables",
    "states",
    "guards",
    "outputs",
    "rules",
    "failsafe",
    "commands",
    "tick",
    "default_state",
    "properties",
]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(SECTION_KEYS), yaml_trees)
def test_mini_spec_with_one_section_replaced(key, tree):
    base = yaml.safe_load(MINI)
    base[key] = tree
    load_or_spec_error(yaml.safe_dump(base, sort_keys=False))


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet="()+-*/<>=!., abcdeinorstuvxz_0123456789kmh", max_size=60))
def test_arbitrary_guard_expression(expr):
    base = yaml.safe_load(MINI)
    base["guards"]["u1"]["expr"] = expr
    load_or_spec_error(yaml.safe_dump(base, sort_keys=False))


CANARY_PAYLOADS = [
    "name: !!python/object/apply:os.system ['touch {canary}']",
    "name: !!python/object/new:os.system ['touch {canary}']",
    "name: !!python/name:os.system",
    "guards:\n  u1: {{expr: \"__import__('os').system('touch {canary}')\"}}",
    "guards:\n  u1: {{expr: \"open('{canary}', 'w')\"}}",
    "guards:\n  u1: {{expr: \"exec('open(\\\\'{canary}\\\\', \\\\'w\\\\')')\"}}",
    "guards:\n  u1: {{expr: \"(lambda: open('{canary}', 'w'))()\"}}",
    "derived:\n  speed: {{expr: \"eval('1')\", unit: km/h}}",
]


def test_loading_never_executes_anything(tmp_path):
    canary = tmp_path / "canary"
    for payload in CANARY_PAYLOADS:
        text = payload.format(canary=canary)
        head, _, _ = text.partition(":")
        base_lines = [ln for ln in MINI.splitlines() if not ln.startswith(head + ":")]
        if head in ("guards", "derived"):
            # replace that whole section
            out, skip = [], False
            for ln in MINI.splitlines():
                if ln.startswith(head + ":"):
                    skip = True
                    out.append(text)
                    continue
                if skip and ln.startswith("  "):
                    continue
                skip = False
                out.append(ln)
            spec_text = "\n".join(out) + "\n"
        else:
            spec_text = "\n".join([*base_lines, text]) + "\n"
        try:
            pss_spec.load(spec_text)
        except SpecError:
            pass
        else:  # pragma: no cover
            raise AssertionError(f"payload accepted: {payload}")
        assert not canary.exists(), payload
