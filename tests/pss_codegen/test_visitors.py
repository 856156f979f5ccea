"""Every backend visitor implements every AST node type."""

from __future__ import annotations

import pytest

from pss_codegen.npexpr import NpExpr
from pss_codegen.pyexpr import PyExpr
from pss_spec.expr import NODE_TYPES


@pytest.mark.parametrize("backend", [PyExpr, NpExpr])
@pytest.mark.parametrize("node", NODE_TYPES, ids=lambda t: t.__name__)
def test_backend_handles_node_type(backend: type, node: type) -> None:
    assert callable(getattr(backend, f"visit_{node.__name__}", None)), f"{backend.__name__} lacks visit_{node.__name__}"
