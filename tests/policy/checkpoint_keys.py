"""The released checkpoint's state-dict listing (a copy of
../shared/reference/e2e_parking_state_dict.tsv), read once for every policy test."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

TSV = Path(__file__).resolve().parent / "data" / "e2e_parking_state_dict.tsv"


def tsv_rows(prefix: str = "") -> list[tuple[str, tuple[int, ...], str]]:
    """(key without prefix, shape, dtype) of the reference state dict rows under ``prefix``."""
    if not TSV.exists():
        pytest.skip(f"reference state-dict listing not found at {TSV}")
    rows = []
    for line in TSV.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        key, shape, dtype = line.split("\t")
        if key.startswith(prefix):
            rows.append((key[len(prefix) :], tuple(ast.literal_eval(shape)), dtype))
    return rows
