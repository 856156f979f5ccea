"""`pss-policy` and `pss-sim eval --policy transformer`: usage errors exit 2 with one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")

from policy.cli import main


def test_version_and_info(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert main(["info", "--model", "bev_small"]) == 0
    out = capsys.readouterr().out
    assert "bev_small:" in out and '"d_model": 64' in out


@pytest.mark.parametrize("argv", [
    ["train", "--data", "no/such/dir"],
    ["gen-data", "--train-rounds", "0"],
    ["ship", "--from", "missing.safetensors"],
    ["info", "--checkpoint", "missing.safetensors"],
    ["dagger", "--data", "no/such/dir"],
    ["select", "--seeds", "0-5"],
    ["select", "--checkpoints", "missing.safetensors"],
    ["select", "--tasks", "0"],
])
def test_usage_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pss-policy: error:")


def test_train_lr_schedule_is_a_choice(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        main(["train", "--lr-schedule", "linear"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lr-schedule" in err[0] and "'step'" in err[0]


def test_out_must_be_a_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["gen-data", "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_pss_sim_eval_transformer_bad_values_exit_2(tmp_path: Path) -> None:
    for extra in (["--faults", "sun_glare"], ["--checkpoint", str(tmp_path / "none.safetensors")]):
        r = subprocess.run([sys.executable, "-m", "sim.cli", "eval", "--policy", "transformer", "--rounds", "1",
                            "--tasks", "1", "--out", str(tmp_path / "o"), *extra],
                           capture_output=True, text=True, check=False, timeout=120)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr and r.stderr.startswith("pss-sim: error:")
