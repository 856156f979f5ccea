"""``--save-traces``: counterexamples as JSON lines and as a ready-to-paste pytest regression.

Each ``<property>.jsonl`` holds one JSON object per tick: ``{"tick", "inputs", "expected"}``
where ``expected`` are the outputs (command channels, ``mode``, ``failsafe``) the shield must
produce from reset. :func:`replay_file` runs it through the generated Shield
(``pss_codegen.build``) when it imports, else through the reference interpreter.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pss_spec.interp import Interpreter
from pss_spec.model import Spec
from pss_spec.quoting import py_doc, py_str

from .props import Verdict

__all__ = ["replay_file", "shield_for", "write_traces"]


def shield_for(spec: Spec) -> Any:
    """The generated scalar Shield if pss_codegen is available, else the interpreter."""
    try:
        import pss_codegen  # type: ignore[import-not-found,unused-ignore]
        mod = pss_codegen.build(spec)  # type: ignore[attr-defined,unused-ignore]
        return mod.Shield()
    except Exception:
        return Interpreter(spec)


def write_traces(spec: Spec, verdicts: list[Verdict], out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for v in verdicts:
        if not v.trace:
            continue
        p = out_dir / f"{v.prop.id}.jsonl"
        with p.open("w") as fh:
            for i, t in enumerate(v.trace):
                fh.write(json.dumps({"tick": i + 1, "inputs": t.inputs, "expected": t.outputs}) + "\n")
        written.append(p)
        inputs = [t.inputs for t in v.trace]
        test = out_dir / f"test_{v.prop.id}_regression.py"
        test.write_text(_regression(spec, v, inputs, _relative_spec(spec, out_dir)))
        written.append(test)
    return written


def _relative_spec(spec: Spec, out_dir: Path) -> str | None:
    """The spec's path relative to the folder of the saved test, or None (a spec given as text)."""
    if spec.file.startswith("<") or not Path(spec.file).is_file():
        return None
    return Path(os.path.relpath(Path(spec.file).resolve(), out_dir.resolve())).as_posix()


def _regression(spec: Spec, v: Verdict, inputs: list[dict[str, Any]], rel: str | None = None) -> str:
    lines = ",\n        ".join(repr(i) for i in inputs)
    expected = v.trace[-1].outputs
    head = py_doc(f"Regression for property {v.prop.id} ({v.verdict}), found by pss-check on {spec.file}.")
    spec_expr = (f"Path(__file__).resolve().parent / {py_str(rel)}" if rel is not None
                 else f"Path({py_str(spec.file)})")
    return f'''"""{head}

Ready-to-paste Hypothesis decorator for a test taking ``trace`` (a list of input dicts):

    @example(trace=TRACE)
"""
from pathlib import Path

from pss_spec import load
from pss_check.traces import shield_for

# the spec, found relative to this file (so the test runs from any working directory)
SPEC = {spec_expr}
TRACE = [
        {lines},
]
EXPECTED_LAST = {expected!r}


def test_{v.prop.id.replace("-", "_")}_replays():
    shield = shield_for(load(SPEC))
    out = None
    for tick in TRACE:
        out = shield.step(tick)
    assert {{k: out[k] for k in EXPECTED_LAST}} == EXPECTED_LAST
'''


def replay_file(spec: Spec, path: Path) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """(expected, got) per tick of a saved trace."""
    sh = shield_for(spec)
    out = []
    for line in path.read_text().splitlines():
        rec = json.loads(line)
        got = sh.step(rec["inputs"])
        out.append((rec["expected"], dict(got)))
    return out
