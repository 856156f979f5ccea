"""Every console script: a user mistake is one line on stderr and exit 2, never a traceback; an
internal error is exit 4 (its own code) in one line, with the traceback only under PSS_DEBUG=1;
a closed output pipe is quiet (issue 8 section 5, issue 12 section 3).

Mains run in-process (``main(argv)``, stderr through capsys); only the broken pipe needs a
subprocess. Every case is cheap: the checks happen before any work, and the tests that prove
it replace the work with a function that fails the test if it is reached.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from pss_spec import DEFAULT_SPEC
from pss_spec.clitools import EXIT_INTERNAL, EXIT_PIPE, EXIT_USAGE

ROOT = Path(__file__).resolve().parents[1]

# console script -> module holding its main (pyproject.toml [project.scripts])
TOOLS = {
    "pss-spec": "pss_spec.cli",
    "pss-codegen": "pss_codegen.cli",
    "pss-check": "pss_check.cli",
    "pss-check-export": "pss_check.export_cli",
    "pss-sim": "sim.cli",
    "pss-eval": "pss_eval.cli",
    "pss-policy": "policy.cli",
}


def _main(tool: str) -> Callable[..., int]:
    return importlib.import_module(TOOLS[tool]).main  # type: ignore[no-any-return]


def _run(tool: str, argv: list[str]) -> int:
    """The exit status main(argv) gives the process: its return value or its SystemExit code."""
    try:
        return _main(tool)(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.fixture
def paths(tmp_path: Path) -> dict[str, str]:
    """FILE (a plain file), DIR, MISSING, OUT (not there yet), BAD (a spec with an unknown
    name), SPEC (the packaged spec), DATA (a folder with a manifest.json)."""
    (tmp_path / "file.txt").write_text("not a spec, not an npz\n")
    (tmp_path / "dir").mkdir()
    bad = DEFAULT_SPEC.read_text().replace("when: ", "when: nosuchname and ", 1)
    (tmp_path / "bad.yaml").write_text(bad)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "manifest.json").write_text("{}")
    return {"FILE": str(tmp_path / "file.txt"), "DIR": str(tmp_path / "dir"),
            "MISSING": str(tmp_path / "missing.yaml"), "OUT": str(tmp_path / "out"),
            "BAD": str(tmp_path / "bad.yaml"), "SPEC": str(DEFAULT_SPEC), "DATA": str(tmp_path / "data")}


def _fill(argv: list[str], paths: dict[str, str]) -> list[str]:
    out = []
    for a in argv:
        for k, v in paths.items():
            a = a.replace("{" + k + "}", v)
        out.append(a)
    return out


# (tool, argv, a piece of the one line); {NAME} is a path of the `paths` fixture
USAGE_CASES: list[tuple[str, list[str], str]] = [
    # pss-sim eval
    ("pss-sim", ["eval", "--shield", "{BAD}", "--out", "{OUT}"], "unknown name 'nosuchname'"),
    ("pss-sim", ["eval", "--shield", "{DIR}", "--out", "{OUT}"], "is a directory"),
    ("pss-sim", ["eval", "--shield", "{MISSING}", "--out", "{OUT}"], "no such file"),
    ("pss-sim", ["eval", "--rounds", "0", "--out", "{OUT}"], "--rounds must be at least 1, not 0"),
    ("pss-sim", ["eval", "--rounds", "-1", "--out", "{OUT}"], "--rounds must be at least 1, not -1"),
    ("pss-sim", ["eval", "--rounds", "x", "--out", "{OUT}"], "invalid int value"),
    ("pss-sim", ["eval", "--tasks", "0", "--out", "{OUT}"], "--tasks must be between 1 and 16, not 0"),
    ("pss-sim", ["eval", "--tasks", "17", "--out", "{OUT}"], "--tasks must be between 1 and 16"),
    ("pss-sim", ["eval", "--seed", "-1", "--out", "{OUT}"], "--seed must be at least 0"),
    ("pss-sim", ["eval", "--out", "{FILE}"], "exists and is not a directory"),
    ("pss-sim", ["eval", "--out", "{FILE}/sub"], "cannot be created"),
    ("pss-sim", ["eval", "--policy", "nope", "--out", "{OUT}"], "unknown policy 'nope'"),
    ("pss-sim", ["eval", "--policy", "expert", "--faults", "target_drift", "--out", "{OUT}"],
     "apply to --policy transformer only"),
    ("pss-sim", ["eval", "--policy", "expert", "--target", "ground_truth", "--out", "{OUT}"],
     "apply to --policy transformer only"),
    ("pss-sim", ["eval", "--policy", "transformer", "--target", "psychic", "--out", "{OUT}"], "invalid choice"),
    # pss-sim plot / record
    ("pss-sim", ["plot", "controls", "--slot", "9-99", "--out", "{OUT}"], "'9-99' is not an evaluation slot"),
    ("pss-sim", ["plot", "controls", "--slot", "3-10", "--out", "{OUT}"], "'3-10' is not an evaluation slot"),
    ("pss-sim", ["plot", "controls", "--pose", "99", "--out", "{OUT}"], "--pose must be between 0 and 5, not 99"),
    ("pss-sim", ["plot", "gif", "--pose", "-1", "--out", "{OUT}"], "--pose must be between 0 and 5"),
    ("pss-sim", ["plot", "lot", "--run", "nope.npz", "--out", "{OUT}"], "--run nope.npz: no such file"),
    ("pss-sim", ["plot", "lot", "--run", "{FILE}", "--out", "{OUT}"], "not an .npz archive"),
    ("pss-sim", ["plot", "lot", "--out", "{FILE}"], "exists and is not a directory"),
    ("pss-sim", ["plot", "controls", "--shield", "{BAD}", "--out", "{OUT}"], "is not a valid spec"),
    ("pss-sim", ["plot", "nothing"], "invalid choice"),
    ("pss-sim", ["record", "--out", "{DIR}"], "is a directory"),
    ("pss-sim", ["record", "--samples", "0", "--out", "{OUT}/d.npz"], "--samples must be at least 1"),
    ("pss-sim", ["record", "--rounds", "0", "--out", "{OUT}/d.npz"], "--rounds must be at least 1"),
    ("pss-sim", ["record", "--seed", "-3", "--out", "{OUT}/d.npz"], "--seed must be at least 0"),
    # pss-check
    ("pss-check", ["-o", "{FILE}/x.txt"], "cannot be created"),
    ("pss-check", ["-o", "{DIR}"], "is a directory"),
    ("pss-check", ["--save-traces", "{FILE}"], "--save-traces"),
    ("pss-check", ["--max-states", "-5"], "--max-states must be at least 1, not -5"),
    ("pss-check", ["--max-states", "0"], "--max-states must be at least 1"),
    ("pss-check", ["--timeout-ms", "0"], "--timeout-ms must be at least 1"),
    ("pss-check", ["--max-states", "many"], "invalid int value"),
    ("pss-check", ["--diagram", "{OUT}/modes.txt"], "must end in .svg, .png or .pdf"),
    ("pss-check", ["--diagram", "{FILE}/modes.svg"], "cannot be created"),
    ("pss-check", ["--set", "v_limit"], "--set expects NAME=VALUE"),
    ("pss-check", ["--format", "nope"], "invalid choice"),
    ("pss-check", ["{DIR}"], "directory"),
    ("pss-check", ["{MISSING}"], "No such file"),
    # pss-codegen
    ("pss-codegen", ["{SPEC}", "-o", "{FILE}/x.py"], "cannot be created"),
    ("pss-codegen", ["{SPEC}", "-o", "{DIR}"], "is a directory"),
    ("pss-codegen", ["{SPEC}", "--check"], "--check needs -o OUT"),
    ("pss-codegen", ["{DIR}"], "directory"),
    ("pss-codegen", ["{MISSING}"], "No such file"),
    ("pss-codegen", [], "required"),
    # pss-check-export
    ("pss-check-export", ["--to", "promela", "-o", "{FILE}/x.pml"], "cannot be created"),
    ("pss-check-export", ["--to", "uppaal", "-o", "{DIR}"], "is a directory"),
    ("pss-check-export", ["--to", "nusmv"], "invalid choice"),
    ("pss-check-export", ["{DIR}", "--to", "promela"], "directory"),
    # pss-spec
    ("pss-spec", ["{DIR}"], "directory"),
    ("pss-spec", ["{MISSING}"], "No such file"),
    ("pss-spec", ["--bogus"], "unrecognized arguments"),
    # pss-eval
    ("pss-eval", ["--policy", "expert", "--seed", "-1", "--out", "{OUT}"], "--seed must be at least 0"),
    ("pss-eval", ["--policy", "expert", "--rounds", "0", "--out", "{OUT}"], "--rounds must be at least 1"),
    ("pss-eval", ["--policy", "expert", "--tasks", "0", "--out", "{OUT}"], "--tasks must be at least 1"),
    ("pss-eval", ["--policy", "expert", "--rounds-per-unit", "-2", "--out", "{OUT}"], "--rounds-per-unit"),
    ("pss-eval", ["--policy", "expert", "--out", "{FILE}"], "exists and is not a directory"),
    ("pss-eval", ["--policy", "expert", "--checkpoint", "{MISSING}", "--out", "{OUT}"], "takes no checkpoint"),
]

POLICY_CASES: list[tuple[str, list[str], str]] = [
    ("pss-policy", ["gen-data", "--train-rounds", "0", "--out", "{OUT}"], "--train-rounds must be at least 1"),
    ("pss-policy", ["gen-data", "--val-rounds", "-1", "--out", "{OUT}"], "--val-rounds must be at least 0"),
    ("pss-policy", ["gen-data", "--seed", "-1", "--out", "{OUT}"], "--seed must be at least 0"),
    ("pss-policy", ["gen-data", "--save-rot-deg", "0", "--out", "{OUT}"], "--save-rot-deg must be a finite"),
    ("pss-policy", ["gen-data", "--out", "{FILE}"], "exists and is not a directory"),
    ("pss-policy", ["gen-data", "--out", "{FILE}/sub"], "cannot be created"),
    ("pss-policy", ["train", "--data", "{DATA}", "--epochs", "0", "--out", "{OUT}"], "--epochs must be at least 1"),
    ("pss-policy", ["train", "--data", "{DATA}", "--lr", "nan", "--out", "{OUT}"], "--lr must be a finite number"),
    ("pss-policy", ["train", "--data", "{DATA}", "--threads", "0", "--out", "{OUT}"], "--threads must be at least 1"),
    ("pss-policy", ["train", "--data", "{DATA}", "--hint-jitter-p", "1.5", "--out", "{OUT}"],
     "--hint-jitter-p must be within [0, 1]"),
    ("pss-policy", ["train", "--data", "{DATA}", "--train-only", "segmentation_head", "--out", "{OUT}"],
     "--train-only fine-tunes part of a trained model: give --init"),
    ("pss-policy", ["train", "--data", "{DATA}", "--max-steps", "0", "--out", "{OUT}"], "--max-steps must be"),
    ("pss-policy", ["train", "--data", "{DATA}", "--hint-jitter", "-1", "--out", "{OUT}"], "--hint-jitter must"),
    ("pss-policy", ["train", "--data", "{DATA}", "--init", "{MISSING}", "--out", "{OUT}"], "no such file"),
    ("pss-policy", ["train", "--data", "{DATA}", "--out", "{FILE}"], "exists and is not a directory"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--epochs", "0", "--out", "{OUT}"],
     "--epochs must be at least 1"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--rounds", "0", "--out", "{OUT}"],
     "must be >= 1"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--lr", "0", "--out", "{OUT}"],
     "--lr must be"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--hint", "psychic", "--out", "{OUT}"],
     "invalid choice"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--beta", "1.5", "--out", "{OUT}"],
     "--beta must be within [0, 1]"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--dagger-repeat", "-1", "--out", "{OUT}"],
     "--dagger-repeat must be"),
    ("pss-policy", ["train", "--data", "{DATA}", "--dagger-repeat", "-1", "--out", "{OUT}"], "--dagger-repeat must be"),
    ("pss-policy", ["dagger", "--data", "{DATA}", "--checkpoint", "{FILE}", "--out", "{OUT}"],
     "--checkpoint {FILE} does not load as a policy checkpoint"),
    ("pss-policy", ["ship", "--from", "{FILE}", "--to", "{DIR}"], "is a directory"),
    ("pss-policy", ["ship", "--from", "{FILE}", "--to", "{OUT}/w.safetensors"], "does not load as a policy"),
    ("pss-policy", ["info", "--checkpoint", "{FILE}"], "does not load as a policy checkpoint"),
    ("pss-policy", ["info", "--model", "gpt"], "invalid choice"),
]


def _assert_one_line(err: str, tool: str, needle: str) -> None:
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    line = lines[0]
    # the tool's own words, or a loader diagnostic `file:line:col: error[code]: ...`
    assert line.startswith(f"{tool}") or ": error[" in line, line
    assert needle in line, line


def _case_id(case: tuple[str, list[str], str]) -> str:
    return f"{case[0]} {' '.join(case[1])}"


@pytest.mark.parametrize("case", USAGE_CASES, ids=_case_id)
def test_a_user_mistake_is_one_line_and_exit_2(case, paths, capsys, tmp_path):
    tool, argv, needle = case
    assert _run(tool, _fill(argv, paths)) == EXIT_USAGE
    _assert_one_line(capsys.readouterr().err, tool, _fill([needle], paths)[0])
    assert not (tmp_path / "out").exists()  # nothing was written before the error


@pytest.mark.parametrize("case", POLICY_CASES, ids=_case_id)
def test_a_pss_policy_mistake_is_one_line_and_exit_2(case, paths, capsys):
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    tool, argv, needle = case
    assert _run(tool, _fill(argv, paths)) == EXIT_USAGE
    _assert_one_line(capsys.readouterr().err, tool, _fill([needle], paths)[0])


@pytest.mark.parametrize("tool, argv", [
    ("pss-spec", ["{BAD}"]),
    ("pss-check", ["{BAD}"]),
    ("pss-codegen", ["{BAD}"]),
    ("pss-check-export", ["{BAD}", "--to", "promela"]),
])
def test_an_invalid_spec_is_compiler_style_and_exit_2(tool, argv, paths, capsys):
    assert _run(tool, _fill(argv, paths)) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.splitlines()[0].startswith(f"{paths['BAD']}:") and "error[unknown-name]" in err


# ---- checked before the work starts ---------------------------------------------------------
def _never(*_a: Any, **_k: Any) -> Any:
    raise AssertionError("the work started before the command line was checked")


@pytest.mark.parametrize("tool, target, argv", [
    ("pss-sim", "sim.cli.evaluate", ["eval", "--out", "{FILE}", "--rounds", "1", "--tasks", "1"]),
    ("pss-sim", "sim.cli.evaluate", ["eval", "--shield", "{BAD}", "--out", "{OUT}"]),
    ("pss-check", "pss_check.cli.run_check", ["-o", "{FILE}/report.txt"]),
    ("pss-check", "pss_check.cli.run_check", ["--save-traces", "{FILE}"]),
    ("pss-check", "pss_check.cli.run_check", ["--diagram", "{DIR}"]),
    ("pss-codegen", "pss_codegen.cli.generate_scalar", ["{SPEC}", "-o", "{FILE}/x.py"]),
    ("pss-check-export", "pss_check.export_cli.export", ["--to", "promela", "-o", "{FILE}/x.pml"]),
])
def test_outputs_are_checked_before_the_work(tool, target, argv, paths, capsys, monkeypatch):
    monkeypatch.setattr(target, _never)
    assert _run(tool, _fill(argv, paths)) == EXIT_USAGE
    _assert_one_line(capsys.readouterr().err, tool, "")
    assert Path(paths["FILE"]).read_text() == "not a spec, not an npz\n"


@pytest.mark.parametrize("tool, argv", [
    ("pss-check", ["--only", "overlap", "-o", "{OUT}/a/b/report.txt"]),
    ("pss-codegen", ["{SPEC}", "-o", "{OUT}/a/b/shield.py"]),
    ("pss-check-export", ["--to", "promela", "-o", "{OUT}/a/b/model.pml"]),
])
def test_o_makes_missing_folders(tool, argv, paths, capsys):
    argv = _fill(argv, paths)
    assert _run(tool, argv) == 0, capsys.readouterr().err
    assert Path(argv[-1]).stat().st_size > 0


# ---- pss-check: a spec error still gives the document asked for -----------------------------
@pytest.mark.parametrize("spec", ["{BAD}", "{MISSING}"])
@pytest.mark.parametrize("fmt", ["json", "sarif", "junit"])
def test_check_spec_error_still_writes_the_format(fmt, spec, paths, tmp_path, capsys):
    out = tmp_path / "reports" / f"r.{fmt}"
    assert _run("pss-check", [_fill([spec], paths)[0], "--format", fmt, "-o", str(out)]) == EXIT_USAGE
    assert "Traceback" not in capsys.readouterr().err
    text = out.read_text()
    if fmt == "json":
        import jsonschema

        from pss_check.report import JSON_SCHEMA

        doc = json.loads(text)
        jsonschema.validate(doc, JSON_SCHEMA)
        assert doc["exit_code"] == 2 and doc["findings"][0]["severity"] == "error" and doc["properties"] == []
    elif fmt == "sarif":
        doc = json.loads(text)
        run = doc["runs"][0]
        assert doc["version"] == "2.1.0" and run["tool"]["driver"]["name"] == "pss-check"
        assert run["invocations"][0]["executionSuccessful"] is False
        res = run["results"][0]
        assert res["level"] == "error" and res["locations"][0]["physicalLocation"]["region"]["startLine"] >= 1
        assert {r["ruleId"] for r in run["results"]} <= {r["id"] for r in run["tool"]["driver"]["rules"]}
    else:
        root = ET.fromstring(text)
        assert root.tag == "testsuite" and root.get("errors") == "1"
        assert root.find("testcase/error") is not None


# ---- internal errors: exit 4, one line, traceback only with PSS_DEBUG=1 -----------------------
INTERNAL_CASES = [
    ("pss-spec", "pss_spec.cli.summary", []),
    ("pss-check", "pss_check.cli.run_check", []),
    ("pss-codegen", "pss_codegen.cli.generate_scalar", ["{SPEC}"]),
    ("pss-check-export", "pss_check.export_cli.export", ["--to", "promela"]),
    ("pss-sim", "sim.cli.evaluate", ["eval", "--rounds", "1", "--tasks", "1", "--out", "{OUT}"]),
    ("pss-eval", "pss_eval.cli._configs", ["--policy", "expert", "--out", "{OUT}"]),
    ("pss-policy", "policy.cli._cmd_info", ["info"]),
]


def _boom(*_a: Any, **_k: Any) -> Any:
    raise RuntimeError("boom\nsecond line")


@pytest.mark.parametrize("tool, target, argv", INTERNAL_CASES, ids=[c[0] for c in INTERNAL_CASES])
def test_an_internal_error_is_exit_4_in_one_line(tool, target, argv, paths, capsys, monkeypatch):
    monkeypatch.delenv("PSS_DEBUG", raising=False)
    monkeypatch.setattr(target, _boom)
    assert _run(tool, _fill(argv, paths)) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{tool}: internal error: RuntimeError: boom second line (please report at ")
    assert "rerun with PSS_DEBUG=1 for the traceback" in err

    monkeypatch.setenv("PSS_DEBUG", "1")
    assert _run(tool, _fill(argv, paths)) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and "RuntimeError: boom" in err
    assert err.strip().splitlines()[-1].startswith(f"{tool}: internal error: RuntimeError")


@pytest.mark.parametrize("tool", list(TOOLS))
def test_help_lists_the_exit_codes(tool, capsys):
    assert _run(tool, ["--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "exit codes: 0 success" in out and f"{EXIT_INTERNAL} internal error" in out


# ---- a closed pipe -----------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [["pss_spec.cli"], ["pss_spec.cli", "--json"],
                                  ["pss_codegen.cli", str(DEFAULT_SPEC)]])
def test_a_closed_pipe_is_quiet(argv):
    """`pss-spec | head -1`: the reader is gone; no BrokenPipeError, no traceback, exit 141."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         cwd=ROOT, env=env)
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # before the child writes a byte
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == EXIT_PIPE
    assert err == ""


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_every_console_script_prints_its_version(tool: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 8 §4: every console script accepts --version (one line: PROG VERSION, exit 0)."""
    from pss_spec.clitools import toolkit_version

    if tool == "pss-policy":
        pytest.importorskip("torch")
    assert _run(tool, ["--version"]) == 0
    assert capsys.readouterr().out == f"{tool} {toolkit_version()}\n"
