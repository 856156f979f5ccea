"""`policy.average`: the mean of snapshots' weights, and `pss-policy average`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from safetensors import safe_open  # noqa: E402
from safetensors.torch import load_file, save_file  # noqa: E402

from policy import build_model  # noqa: E402
from policy.average import average_weights  # noqa: E402
from policy.cli import main  # noqa: E402
from policy.sim_policy import load_model  # noqa: E402


def _write(model, path: Path, cfg_json: str) -> Path:
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(path), metadata={"config": cfg_json})
    return path


@pytest.fixture(scope="module")
def snapshots(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[Path], list[dict[str, torch.Tensor]]]:
    d = tmp_path_factory.mktemp("avg")
    cfg_json = json.dumps(build_model("bev_small").cfg.to_dict())
    paths, states = [], []
    for i in range(3):
        torch.manual_seed(100 + i)
        m = build_model("bev_small")
        for name, buf in m.named_buffers():
            if name.endswith("num_batches_tracked"):
                buf.fill_(10 * (i + 1))
            elif name.endswith("running_mean"):
                buf.normal_()
        paths.append(_write(m, d / f"s{i}.safetensors", cfg_json))
        states.append({k: v.clone() for k, v in m.state_dict().items()})
    return paths, states


def test_mean_of_every_float_tensor_last_integer(snapshots, tmp_path: Path) -> None:
    paths, states = snapshots
    out = average_weights(paths, tmp_path / "soup.safetensors")
    got = load_file(str(out))
    assert got.keys() == states[0].keys()
    n_float = 0
    for k, v in got.items():
        if v.is_floating_point():
            n_float += 1
            want = (states[0][k].double() + states[1][k].double() + states[2][k].double()) / 3
            assert torch.allclose(v.double(), want, atol=1e-6), k
            assert v.dtype == states[0][k].dtype
        else:
            assert torch.equal(v, states[2][k]), k  # num_batches_tracked: the last file's (30)
    assert n_float > 50
    assert any(not v.is_floating_point() and int(v) == 30 for v in got.values())
    with safe_open(str(out), framework="pt") as fh:
        meta = fh.metadata()
    assert json.loads(meta["averaged_from"]) == [str(p) for p in paths]
    model = load_model(out)  # loads strictly, with the snapshots' config
    assert model.cfg == build_model("bev_small").cfg


def test_average_of_one_file_twice_is_that_file(snapshots, tmp_path: Path) -> None:
    paths, states = snapshots
    got = load_file(str(average_weights([paths[1], paths[1]], tmp_path / "same.safetensors")))
    assert all(torch.equal(got[k], states[1][k]) for k in got)


def test_other_config_or_too_few_files_refused(snapshots, tmp_path: Path) -> None:
    paths, _ = snapshots
    other = build_model("bev_small")
    raw = other.cfg.to_dict()
    raw["dropout"] = 0.3  # same shapes, another configuration
    odd = _write(other, tmp_path / "odd.safetensors", json.dumps(raw))
    with pytest.raises(ValueError, match="another model configuration"):
        average_weights([paths[0], odd], tmp_path / "x.safetensors")
    with pytest.raises(ValueError, match="at least two"):
        average_weights([paths[0]], tmp_path / "x.safetensors")
    assert not (tmp_path / "x.safetensors").exists()


def test_cli_average(snapshots, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    paths, states = snapshots
    out = tmp_path / "cli.safetensors"
    assert main(["average", "--from", str(paths[0]), str(paths[2]), "--out", str(out)]) == 0
    assert "the mean of 2 weight files" in capsys.readouterr().out
    k = next(k for k, v in states[0].items() if v.is_floating_point() and v.numel() > 10)
    assert torch.allclose(load_file(str(out))[k], (states[0][k] + states[2][k]) / 2, atol=1e-6)
    assert main(["average", "--from", str(paths[0]), "--out", str(tmp_path / "y.safetensors")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at least two" in err[0]
    assert main(["average", "--from", str(paths[0]), str(tmp_path / "missing.safetensors"),
                 "--out", str(tmp_path / "z.safetensors")]) == 2
