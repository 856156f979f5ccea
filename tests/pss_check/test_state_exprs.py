"""State expressions of the symbolic tick are typed ``pss_spec.expr`` trees (not text).

The values that depend on the discrete state and the keys of the state predicates are built by
:class:`pss_check.engine.abstract.SymTick` from the spec's own node types, with every position 0, so
the same expression written in two rules is one hash-consed key; they are evaluated by the
numpy backend (:func:`pss_check.engine.sigma.state_eval`) and their variables found with ``walk``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import pss_check
from pss_check.compose import _names
from pss_check.engine.abstract import abstract, state_const, term_text
from pss_check.engine.sigma import SigmaEngine, state_eval
from pss_check.show import show
from pss_spec import DEFAULT_SPEC, load
from pss_spec.expr import INT, Const, Expr, Name, walk
from pss_spec.model import Spec

TINY = Path(__file__).parent / "specs" / "tiny.yaml"
# tiny.yaml plus a second rule reading ``c > N`` (another line and column than R2's)
TWICE = TINY.read_text().replace("failsafe:", """  - id: R5
    description: again
    when: c > N
    do: [{apply: y2}]
failsafe:""")


def _engine(spec: Spec) -> SigmaEngine:
    props = [(p.id, p.expr) for p in spec.properties if p.kind != "response"]
    return SigmaEngine(abstract(spec, [e for _i, e in props]), props, set())


def _state_exprs(eng: SigmaEngine) -> list[Expr]:
    leaves = [leaf[1] for ls in eng.leaves.values() for _g, leaf in ls if leaf[0] == "s"]
    return list(eng.pred_keys) + leaves


def test_state_exprs_are_typed_trees_at_position_zero() -> None:
    for spec in (load(TINY), load(DEFAULT_SPEC)):
        exprs = _state_exprs(_engine(spec))
        assert exprs
        for e in exprs:
            assert isinstance(e, Expr)
            hash(e)
            for n in walk(e):
                assert (n.line, n.col) == (0, 0), show(e)
                assert n.ty is not None, show(e)
                if isinstance(n, Name):
                    assert n.kind == "var" and n.name in spec.variable_by_name


def test_same_state_predicate_from_two_rules_is_one_key() -> None:
    eng = _engine(load(TWICE))
    texts = [show(k) for k in eng.pred_keys]
    assert texts.count("(c + 1) > 3") == 1
    assert len(set(texts)) == len(texts)
    eng = _engine(load(DEFAULT_SPEC))
    texts = [show(k) for k in eng.pred_keys]
    assert len(set(texts)) == len(texts)


def test_state_constants_keep_their_python_type_apart() -> None:
    like = Const(0, ty=INT)
    assert state_const(1, like) == state_const(1, like)
    assert hash(state_const(1, like)) == hash(state_const(1, like))
    assert state_const(1, like) != state_const(1.0, like)
    assert state_const(1, like) != state_const(True, like)
    assert state_const(1, like).ty == INT


def test_state_eval_on_arrays_and_variable_names() -> None:
    spec = load(TINY)
    eng = _engine(spec)
    keys = {show(k): k for k in eng.pred_keys}
    env = {"c": np.arange(6, dtype=np.int64), "latch": np.array([True, False] * 3)}
    assert state_eval(spec, keys["(c + 1) > 3"], env).tolist() == [False, False, False, True, True, True]
    assert state_eval(spec, keys["latch"], env).tolist() == env["latch"].tolist()
    (inc,) = [leaf[1] for _g, leaf in eng.leaves["c"] if leaf[0] == "s"]
    assert state_eval(spec, inc, env).tolist() == [1, 2, 3, 4, 5, 6]
    assert _names(keys["(c + 1) > 3"], {"c", "latch"}) == {"c"}
    bits = eng.sigma_bits(env, 6)
    assert bits.tolist() == [[state_eval(spec, k, env)[i] for k in eng.pred_keys] for i in range(6)]
    sid = eng.pred_ids[eng.pred_keys.index(keys["(c + 1) > 3"])]
    assert term_text(eng.ab.sym, sid) == "(c + 1) > 3"


def test_no_python_parser_in_pss_check() -> None:
    pkg = Path(pss_check.__file__).parent
    for f in sorted(pkg.rglob("*.py")):
        text = f.read_text()
        assert not re.search(r"^\s*(import ast\b|from ast import)", text, re.M), f.name
        assert "ast.parse" not in text, f.name
