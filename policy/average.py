"""Weight averaging of one fine-tune's snapshots: the mean of their floating-point tensors.

A "uniform soup", as in stochastic weight averaging (Izmailov et al. 2018), of several safetensors
files of one model configuration.

The snapshots of one run (``pss-policy train --snapshot-every``) lie along one trajectory of the
optimiser at a constant learning rate; their mean sits nearer the centre of the basin they move
in than any one of them. Integer tensors (BatchNorm's ``num_batches_tracked``) are taken from the
last file. BatchNorm's running mean and variance are averaged like the weights (SWA recomputes
them on the data instead; with snapshots this close the difference is small, and the closed-loop
selection judges the result either way).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

__all__ = ["average_weights"]


def average_weights(paths: Sequence[str | Path], out: str | Path) -> Path:
    """Write the mean of the weights in ``paths`` (at least two files of one model config) to ``out``.

    Raises ValueError when the files' configs, keys, shapes or dtypes differ."""
    import torch
    from safetensors import safe_open
    from safetensors.torch import save_file

    if len(paths) < 2:
        raise ValueError("average at least two weight files")
    metas, states = [], []
    for p in paths:
        with safe_open(str(p), framework="pt") as fh:
            metas.append(fh.metadata() or {})
            states.append({k: fh.get_tensor(k) for k in fh.keys()})  # noqa: SIM118 (a safe_open handle, not a dict)
    if "config" not in metas[0]:
        raise ValueError(f"{paths[0]}: no model config in the safetensors metadata")
    first_cfg = json.loads(metas[0]["config"])
    for p, meta, sd in zip(paths[1:], metas[1:], states[1:], strict=True):
        if "config" not in meta or json.loads(meta["config"]) != first_cfg:
            raise ValueError(f"{p}: another model configuration than {paths[0]}")
        if sd.keys() != states[0].keys():
            raise ValueError(f"{p}: other state_dict keys than {paths[0]}")
        for k, v in sd.items():
            if v.shape != states[0][k].shape or v.dtype != states[0][k].dtype:
                raise ValueError(f"{p}: {k} is {tuple(v.shape)} {v.dtype}, "
                                 f"{paths[0]} has {tuple(states[0][k].shape)} {states[0][k].dtype}")
    mean = {k: (torch.stack([sd[k] for sd in states]).to(torch.float64).mean(0).to(v0.dtype)
                if v0.is_floating_point() else states[-1][k]).contiguous()
            for k, v0 in states[0].items()}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_file(mean, str(out), metadata={"config": metas[0]["config"],
                                        "averaged_from": json.dumps([str(p) for p in paths])})
    return out
