"""Adapter from the simulator to the PSS shield runtimes (imported lazily).

Prefers the generated batch runtime `pss_codegen.build(spec).BatchShield(n)`; falls back to
one `pss_spec.Interpreter` per lane when `pss_codegen` is not importable. Inputs use the
canonical names: x, y [m], yaw [deg], vx, vy, vz [m/s, world frame], x_goal [m], gear [int],
throttle, brake [0..1], steer [-1..1], reverse [bool].
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sim.vehicle import COMMAND_DTYPE

__all__ = ["INPUT_NAMES", "ShieldAdapter", "ShieldUnavailable", "resolve_spec", "spec_modes"]

#: the signals the simulator offers a shield (`sim.runner`): a spec's inputs must be among them;
#: the adapter feeds each spec the inputs it declares, and reads its modes from the spec
INPUT_NAMES = ("x", "y", "yaw", "vx", "vy", "vz", "x_goal", "gear",
               "throttle", "brake", "steer", "reverse")


def spec_modes(spec: str | Any = "default") -> tuple[str, ...]:
    """The operational states of a spec (path, 'default' or a loaded Spec), in the spec's order."""
    import pss_spec

    loaded = pss_spec.load(resolve_spec(spec)) if isinstance(spec, str) else spec
    return tuple(loaded.modes)


class ShieldUnavailable(RuntimeError):
    """The shield packages (pss_spec / pss_codegen) cannot be imported or built."""


def resolve_spec(spec: str) -> str:
    """'default' names `pss_spec.DEFAULT_SPEC`; anything else is a path to a spec file."""
    if spec != "default":
        if not Path(spec).exists():
            raise ShieldUnavailable(f"shield spec file not found: {spec!r}")
        return spec
    try:
        import pss_spec

        return str(pss_spec.DEFAULT_SPEC)
    except (ImportError, AttributeError) as exc:
        raise ShieldUnavailable(
            "--shield default needs the pss_spec package, which is not importable "
            f"({exc}); pass --shield none to run without a shield") from exc


class ShieldAdapter:
    """N shield lanes behind one `step(inputs) -> (command, mode, failsafe)` call.

    `spec` is a spec path, 'default', or a loaded (possibly transformed) `pss_spec.Spec`.
    """

    def __init__(self, spec: str | Any, n: int, backend: str = "auto") -> None:
        spec_obj = None if isinstance(spec, str) else spec
        self.spec_path = resolve_spec(spec) if spec_obj is None else str(getattr(spec_obj, "file", "<spec>"))
        self.n = n
        self._batch: Any = None
        self._scalar: list[Any] = []
        self.backend = ""
        errors: list[str] = []
        if backend in ("auto", "codegen"):
            try:
                import pss_codegen

                mod = pss_codegen.build(self.spec_path) if spec_obj is None else _built(spec_obj)
                self._batch = mod.BatchShield(n)
                self.modes: tuple[str, ...] = tuple(mod.BatchShield.MODES)
                self.inputs: tuple[str, ...] = tuple(mod.BatchShield.INPUTS)
                self.backend = "codegen"
            except (ImportError, AttributeError) as exc:  # absent, or a bare namespace
                errors.append(f"pss_codegen: {exc}")
        if self._batch is None and backend in ("auto", "interpreter"):
            try:
                import pss_spec

                loaded = pss_spec.load(self.spec_path) if spec_obj is None else spec_obj
                self._scalar = [pss_spec.Interpreter(loaded) for _ in range(n)]
                self.modes = tuple(loaded.modes)
                self.inputs = tuple(i.name for i in loaded.inputs)
                self.backend = "interpreter"
            except (ImportError, AttributeError) as exc:
                errors.append(f"pss_spec: {exc}")
        if not self.backend:
            raise ShieldUnavailable("no shield runtime importable: " + "; ".join(errors))
        unknown = [k for k in self.inputs if k not in INPUT_NAMES]
        if unknown:  # refused before the drive, never a KeyError mid-drive
            raise ShieldUnavailable(f"{self.spec_path}: input(s) {', '.join(unknown)} are not signals the "
                                    f"simulator provides ({', '.join(INPUT_NAMES)})")
        self.reset()

    @property
    def variables(self) -> tuple[str, ...]:
        """Names of the discrete state variables, in the spec's order."""
        if self._batch is not None:
            return tuple(self._batch.VARIABLES)
        return tuple(self._scalar[0].snapshot()) if self._scalar else ()

    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of every lane's discrete state: one array of n lanes per variable."""
        if self._batch is not None:
            return dict(self._batch.snapshot())
        snaps = [sh.snapshot() for sh in self._scalar]
        return {v: np.array([sn[v] for sn in snaps]) for v in self.variables}

    def restore(self, snapshot: dict[str, Any]) -> None:
        """Set every lane's discrete state (arrays of n lanes, or scalars for all lanes)."""
        if self._batch is not None:
            self._batch.restore(snapshot)
            return
        for i, sh in enumerate(self._scalar):
            sh.restore({v: _scalar(np.broadcast_to(np.asarray(a), (self.n,))[i]) for v, a in snapshot.items()})

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Reset the lanes in `mask` (all lanes when None)."""
        if self._batch is not None:
            self._batch.reset(mask)
            return
        for i, sh in enumerate(self._scalar):
            if mask is None or bool(mask[i]):
                sh.reset()

    def _mode_index(self, mode: Any) -> int:
        if isinstance(mode, str):
            return self.modes.index(mode) if mode in self.modes else len(self.modes) - 1
        return int(mode)

    def step(self, inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One 10 Hz supervisor step on all lanes; returns (commands, mode index, failsafe)."""
        cmd = np.zeros(self.n, dtype=COMMAND_DTYPE)
        if self._batch is not None:
            out = self._batch.step({k: np.asarray(inputs[k]) for k in self.inputs})
            cmd["throttle"] = np.asarray(out["throttle"], dtype=float)
            cmd["brake"] = np.asarray(out["brake"], dtype=float)
            cmd["steer"] = np.asarray(out["steer"], dtype=float)
            cmd["reverse"] = np.asarray(out["reverse"], dtype=bool)
            mode = np.asarray(out["mode"], dtype=np.int64)
            fs = np.asarray(out.get("failsafe", np.zeros(self.n, bool)), dtype=bool)
            return cmd, mode, fs
        mode = np.zeros(self.n, dtype=np.int64)
        fs = np.zeros(self.n, dtype=bool)
        for i, sh in enumerate(self._scalar):
            row = {k: _scalar(inputs[k][i]) for k in self.inputs}
            out = sh.step(row)
            cmd[i] = (float(out["throttle"]), float(out["brake"]), float(out["steer"]),
                      bool(out["reverse"]))
            mode[i] = self._mode_index(out["mode"])
            fs[i] = bool(out.get("failsafe", False))
        return cmd, mode, fs


_BUILT: dict[str, Any] = {}


def _built(spec: Any) -> Any:
    """`pss_codegen.build(spec)` for a loaded Spec, once per spec content (its sha256)."""
    key = f"{spec.name}:{spec.sha256}"
    if key not in _BUILT:
        import pss_codegen

        _BUILT[key] = pss_codegen.build(spec)
    return _BUILT[key]


def _scalar(v: Any) -> Any:
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v
