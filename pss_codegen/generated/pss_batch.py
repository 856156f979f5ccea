"""Batch (numpy) runtime of the PSS spec 'pss_released' 1.0.0.

generated: edit the spec, not this file
source:    pss_spec/specs/pss.yaml
sha256:    e49784d8ed6e9f545fac42aa960ec1544bd063de04ee0cebad09d8632bed3ef6
generator: pss_codegen 0.1.0

Discrete-time (10 Hz) output supervisor of the end-to-end parking policy: states z1-z6, guards
u1-u5, overrides y1-y6, as released. Every guard reads the working command as already modified
by the rules before it in the same tick.

``BatchShield(n)`` steps n independent shields at once: lane i of every output equals
what the scalar ``Shield.step`` returns for element i of every input array (bit for bit).
``step(arrays)`` takes one array (or scalar, broadcast) per name in ``INPUTS``; a missing
or unknown name raises :class:`InputNameError`. Lanes with NaN, infinite, out-of-range,
non-integral (int) or non-0/1 (bool) inputs, or a non-finite derived signal, get the
fail-safe command, mode index ``MODES.index("failsafe")`` and ``failsafe`` True, and keep
their discrete state. ``mode`` is an int8 array of indices into ``MODES``. Counters are
int64 (a Python int in the scalar shield).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from itertools import pairwise
from typing import Any

import numpy as np

__all__ = [
    "INPUTS",
    "MODES",
    "OUTPUTS",
    "PARAMETERS",
    "VARIABLES",
    "BatchShield",
    "InputNameError",
    "InputShapeError",
]

SPEC_NAME = "pss_released"
SPEC_VERSION = "1.0.0"
SPEC_FILE = "pss_spec/specs/pss.yaml"
SPEC_SHA256 = "e49784d8ed6e9f545fac42aa960ec1544bd063de04ee0cebad09d8632bed3ef6"
GENERATOR = "pss_codegen 0.1.0"

# ---- parameters ----------------------------------------------------------------------------------
# Kinematic velocity upper bound [km/h] (pss.yaml:17)
v_limit = 7.5  # km/h
# Low-velocity stall threshold [km/h] (pss.yaml:19)
v_stall = 2.0  # km/h
# Longitudinal alignment tolerance [m] (pss.yaml:20)
delta_x = 0.075  # m
# Spatial boundary of the parking lot (low-y edge) [m] (pss.yaml:21)
Y_boundary = -239.4  # m
# Lateral velocity run-off threshold [m/s] (pss.yaml:22)
v_y_th = -0.01  # m/s
# Numerical deadband floating zero (command units) (pss.yaml:24)
eps_f = 1e-05
# Throttle lower bound in reverse mode (pss.yaml:25)
alpha_rev_th = 0.11
# Stall prevention micro-throttle input (pss.yaml:26)
alpha_boost = 0.3
# Forced recovery throttle input (pss.yaml:27)
alpha_recover = 0.3
# Terminal alignment braking input (pss.yaml:28)
P_stop = 0.9
# Boundary guarding braking input (pss.yaml:29)
P_edge = 0.3
# Maximum allowable stall duration [ticks] (pss.yaml:30)
T_stall = 21  # ticks
# Boost torque injection duration [ticks] (pss.yaml:32)
T_boost = 10  # ticks
# Hold duration for terminal stop [ticks] (pss.yaml:34)
T_stop = 21  # ticks
# Reaction buffer at spatial edge [ticks] (pss.yaml:36)
T_edge = 4  # ticks
# Forced recovery phase duration [ticks] (pss.yaml:38)
T_recover = 25  # ticks
# Recovery steering magnitude (normalised steer) (pss.yaml:41)
theta_max = 0.7
# Throttle forced while the reported gear is 0 (pss.yaml:43)
alpha_init = 0.5
# Heading band around the x axis that keeps the stop latch [deg] (pss.yaml:45)
psi_band = 10.0  # deg
# Brake of the fail-safe command for invalid inputs (toolkit addition) (pss.yaml:47)
P_failsafe = 1.0

INPUTS: tuple[str, ...] = (
    "x",
    "y",
    "yaw",
    "vx",
    "vy",
    "vz",
    "x_goal",
    "gear",
    "throttle",
    "brake",
    "steer",
    "reverse",
)
OUTPUTS: tuple[str, ...] = ("throttle", "brake", "steer", "reverse", "mode", "failsafe")
COMMANDS: tuple[str, ...] = ("throttle", "brake", "steer", "reverse")
MODES: tuple[str, ...] = ("z1", "z2", "z3", "z4", "z5", "z6", "failsafe")
VARIABLES: tuple[str, ...] = (
    "stop_count",
    "boost",
    "boot_step",
    "stop_intent_step",
    "stop_intent",
    "wait_step",
    "near_edge_step",
    "near_edge",
    "avoid_out_step",
    "steer_set",
    "forced_reverse",
    "forced_reverse_step",
)
PARAMETERS: dict[str, float | int | bool] = {
    "v_limit": v_limit,
    "v_stall": v_stall,
    "delta_x": delta_x,
    "Y_boundary": Y_boundary,
    "v_y_th": v_y_th,
    "eps_f": eps_f,
    "alpha_rev_th": alpha_rev_th,
    "alpha_boost": alpha_boost,
    "alpha_recover": alpha_recover,
    "P_stop": P_stop,
    "P_edge": P_edge,
    "T_stall": T_stall,
    "T_boost": T_boost,
    "T_stop": T_stop,
    "T_edge": T_edge,
    "T_recover": T_recover,
    "theta_max": theta_max,
    "alpha_init": alpha_init,
    "psi_band": psi_band,
    "P_failsafe": P_failsafe,
}
MODE_DTYPE = np.int8
_BRANCH_FREE_MIN = 4096  # lanes; below this a masked copy is cheaper
#: lanes from which ``step`` splits the batch across threads (numpy releases the GIL);
#: the environment variable PSS_BATCH_THREADS sets the thread count (1 disables it)
_PARALLEL_MIN = 32768
_POOL: list[ThreadPoolExecutor] = []


def _threads(n: int) -> int:
    """How many threads step n lanes: 1 below _PARALLEL_MIN lanes."""
    if n < _PARALLEL_MIN:
        return 1
    env = os.environ.get("PSS_BATCH_THREADS", "")
    k = int(env) if env.isdigit() else (os.cpu_count() or 1)
    return max(1, min(k, 8, n // (_PARALLEL_MIN // 2)))


def _pool(k: int) -> ThreadPoolExecutor:
    if not _POOL or _POOL[0]._max_workers < k:
        _POOL[:] = [ThreadPoolExecutor(max_workers=k, thread_name_prefix="pss-batch")]
    return _POOL[0]


class InputNameError(KeyError):
    """``step`` was called with a missing or unknown input name."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "input name error"


def _input_name_error(arrays: Mapping[str, Any]) -> InputNameError:
    missing = [n for n in INPUTS if n not in arrays]
    unknown = sorted(k for k in arrays if k not in INPUTS)
    parts = []
    if missing:
        parts.append(f"missing input(s) {', '.join(map(repr, missing))}")
    if unknown:
        parts.append(f"unknown input(s) {', '.join(map(repr, unknown))}")
    return InputNameError(f"{'; '.join(parts)}; expected exactly: {', '.join(INPUTS)}")


class InputShapeError(ValueError):
    """An input is neither one value nor one value per lane (an API mistake, not a value)."""


def _objects(a: Any) -> np.ndarray:
    """One object per element of a sequence numpy cannot stack (ragged, or raising)."""
    try:
        items = list(a)
    except Exception:  # not a sequence at all: one value for every lane
        out = np.empty((), dtype=object)
        out[()] = a
        return out
    out = np.empty(len(items), dtype=object)
    for i, x in enumerate(items):
        out[i] = x
    return out


def _plain(a: list[Any] | tuple[Any, ...]) -> bool:
    """A list numpy reads item for item: every item a number of one and the same type."""
    kinds = {type(x) for x in a}
    return len(kinds) <= 1 and all(issubclass(k, (int, float, np.generic)) for k in kinds)


def _lanes(a: Any, n: int, name: str = "") -> np.ndarray:
    """One value per lane, or one value broadcast; any other shape is an InputShapeError."""
    if isinstance(a, (list, tuple)) and not _plain(a):
        v = _objects(a)  # one item per lane; numpy would coerce mixed items to one type
    else:
        try:
            v = np.asarray(a)
        except Exception:  # a ragged sequence, or elements whose conversion raises
            v = _objects(a)
    if v.shape == (n,):
        return v
    if v.ndim == 0:
        return np.broadcast_to(v, (n,))
    raise InputShapeError(f"input {name!r} has shape {v.shape}; expected ({n},) or one value")


def _number(x: Any) -> float:
    """One lane of an object array as the scalar runtime reads it: a finite float or NaN."""
    if isinstance(x, (str, bytes, bool)) or type(x).__name__ in ("bool_", "bool"):
        return np.nan
    try:
        r = float(x)
    except Exception:  # objects whose conversion raises fail safe in their lane
        return np.nan
    return r if np.isfinite(r) else np.nan


def _flag(x: Any) -> tuple[bool, bool]:
    """One lane of an object array as a bool input: (value, valid), as the scalar runtime."""
    if isinstance(x, (str, bytes)):
        return False, False
    try:
        if x == 0 or x == 1:
            return bool(x), True
    except Exception:  # objects whose comparison raises fail safe in their lane
        pass
    return False, False


def _real(a: Any, lo: float, hi: float, n: int, name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """A real input as float64 lanes, and where it is finite and within [lo, hi]."""
    v = _lanes(a, n, name)
    if v.dtype.kind == "O":  # mixed lanes (None, Fraction, ...): each lane on its own
        v = np.fromiter((_number(x) for x in v), dtype=np.float64, count=n)
    elif v.dtype.kind not in "iuf":  # flags and strings are not numbers
        return np.zeros(n), np.zeros(n, dtype=np.bool_)
    if v.dtype != np.float64:
        v = v.astype(np.float64)
    ok = v >= lo
    ok &= v <= hi
    return v, ok


def _int(a: Any, lo: float, hi: float, n: int, name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """An int input as int64 lanes, and where it is integral and within [lo, hi]."""
    v = _lanes(a, n, name)
    if v.dtype.kind == "O":  # mixed lanes: each lane on its own
        v = np.fromiter((_number(x) for x in v), dtype=np.float64, count=n)
    elif v.dtype.kind not in "iuf":  # flags and strings are not numbers
        return np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.bool_)
    f = v.astype(np.float64)  # as the interpreter: float(v), then int
    ok = f >= lo
    ok &= f <= hi
    if v.dtype.kind == "f":
        ok &= f == np.trunc(f)
    return np.where(ok, f, 0.0).astype(np.int64), ok


def _bool(a: Any, n: int, name: str = "") -> tuple[np.ndarray, np.ndarray]:
    """A bool input as bool lanes, and where it is a bool or a number equal to 0 or 1."""
    v = _lanes(a, n, name)
    if v.dtype.kind == "b":
        return v, np.ones(n, dtype=np.bool_)
    if v.dtype.kind == "O":  # mixed lanes: each lane on its own
        pairs = np.array([_flag(x) for x in v], dtype=np.bool_).reshape(n, 2)
        return pairs[:, 0].copy(), pairs[:, 1].copy()
    if v.dtype.kind not in "iuf":
        return np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
    one = v == 1
    return one, one | (v == 0)


def _put(dst: np.ndarray, value: Any, mask: np.ndarray) -> None:
    """``dst[mask] = value[mask]`` in place, bit for bit (NaN payloads and -0.0 included).

    Large partial masks take branch-free arithmetic (int: ``dst += mask * (value - dst)``,
    exact modulo 2**64; bool: xor; float: the same on the IEEE bit patterns), which does
    not slow down on random masks the way a masked copy does.
    """
    k = np.count_nonzero(mask)
    if k == 0:
        return
    if k == dst.size:
        np.copyto(dst, value)
    elif dst.size < _BRANCH_FREE_MIN:
        np.copyto(dst, value, where=mask)
    elif dst.dtype.kind == "b":
        dst ^= mask & (dst ^ value)
    elif dst.dtype.kind == "i":
        dst += mask * (value - dst)
    else:
        bits = dst.view(np.int64)
        vbits = np.broadcast_to(np.asarray(value, dtype=np.float64), dst.shape).view(np.int64)
        bits ^= -mask.view(np.int8).astype(np.int64) & (bits ^ vbits)


def _sin_deg(a: Any) -> Any:
    return np.sin(np.radians(a))


def _cos_deg(a: Any) -> Any:
    return np.cos(np.radians(a))


# ---- guards --------------------------------------------------------------------------------------


# pss.yaml:113
def u1(speed: Any) -> Any:
    """Speed at or above the limit"""
    return speed >= v_limit


# pss.yaml:117
def u2(reverse: Any, throttle: Any, brake: Any, speed: Any) -> Any:
    """Stalled — commanded throttle too small, no brake, speed below v_stall"""
    return (
        (np.logical_not(reverse) & (throttle < eps_f) | reverse & (throttle < alpha_rev_th)) &
        (brake < eps_f) & (speed < v_stall)
    )


# pss.yaml:124
def u3(brake: Any) -> Any:
    """The policy brakes"""
    return brake > eps_f


# pss.yaml:128
def u4(x: Any, x_goal: Any, aligned: Any, stop_intent: Any) -> Any:
    """At the target's x, or still latched and heading along the slot axis"""
    return (np.abs(x - x_goal) < delta_x) | aligned & stop_intent


# pss.yaml:133
def u5(reverse: Any, y: Any, vy: Any) -> Any:
    """Moving forward toward -y beyond the low-y boundary"""
    return np.logical_not(reverse) & (y < Y_boundary) & (vy < v_y_th)


class BatchShield:
    """n shields of 'pss_released' stepped together; see the module docstring."""

    INPUTS = INPUTS
    OUTPUTS = OUTPUTS
    COMMANDS = COMMANDS
    PARAMETERS = PARAMETERS
    MODES = MODES
    VARIABLES = VARIABLES

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.reset()

    def reset(self, mask: Any = None) -> None:
        """Return the lanes in ``mask`` (all lanes when None) to the initial state."""
        if mask is None:
            self.stop_count = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:87
            self.boost = np.full(self.n, False, dtype=np.bool_)  # pss.yaml:88
            self.boot_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:89
            self.stop_intent_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:90
            self.stop_intent = np.full(self.n, False, dtype=np.bool_)  # pss.yaml:91
            self.wait_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:92
            self.near_edge_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:93
            self.near_edge = np.full(self.n, False, dtype=np.bool_)  # pss.yaml:94
            self.avoid_out_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:95
            self.steer_set = np.full(self.n, 0.0, dtype=np.float64)  # pss.yaml:96
            self.forced_reverse = np.full(self.n, False, dtype=np.bool_)  # pss.yaml:97
            self.forced_reverse_step = np.full(self.n, 0, dtype=np.int64)  # pss.yaml:98
        else:
            m = _lanes(np.asarray(mask, dtype=np.bool_), self.n)
            self.stop_count[m] = 0
            self.boost[m] = False
            self.boot_step[m] = 0
            self.stop_intent_step[m] = 0
            self.stop_intent[m] = False
            self.wait_step[m] = 0
            self.near_edge_step[m] = 0
            self.near_edge[m] = False
            self.avoid_out_step[m] = 0
            self.steer_set[m] = 0.0
            self.forced_reverse[m] = False
            self.forced_reverse_step[m] = 0

    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of the whole discrete state, one array per name in ``VARIABLES``."""
        return {
            "stop_count": self.stop_count.copy(),
            "boost": self.boost.copy(),
            "boot_step": self.boot_step.copy(),
            "stop_intent_step": self.stop_intent_step.copy(),
            "stop_intent": self.stop_intent.copy(),
            "wait_step": self.wait_step.copy(),
            "near_edge_step": self.near_edge_step.copy(),
            "near_edge": self.near_edge.copy(),
            "avoid_out_step": self.avoid_out_step.copy(),
            "steer_set": self.steer_set.copy(),
            "forced_reverse": self.forced_reverse.copy(),
            "forced_reverse_step": self.forced_reverse_step.copy(),
        }

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Set the whole discrete state (any values; arrays of n lanes or scalars)."""
        self.stop_count = np.array(_lanes(snapshot["stop_count"], self.n), dtype=np.int64)
        self.boost = np.array(_lanes(snapshot["boost"], self.n), dtype=np.bool_)
        self.boot_step = np.array(_lanes(snapshot["boot_step"], self.n), dtype=np.int64)
        self.stop_intent_step = (
            np.array(_lanes(snapshot["stop_intent_step"], self.n), dtype=np.int64)
        )
        self.stop_intent = np.array(_lanes(snapshot["stop_intent"], self.n), dtype=np.bool_)
        self.wait_step = np.array(_lanes(snapshot["wait_step"], self.n), dtype=np.int64)
        self.near_edge_step = np.array(_lanes(snapshot["near_edge_step"], self.n), dtype=np.int64)
        self.near_edge = np.array(_lanes(snapshot["near_edge"], self.n), dtype=np.bool_)
        self.avoid_out_step = np.array(_lanes(snapshot["avoid_out_step"], self.n), dtype=np.int64)
        self.steer_set = np.array(_lanes(snapshot["steer_set"], self.n), dtype=np.float64)
        self.forced_reverse = np.array(_lanes(snapshot["forced_reverse"], self.n), dtype=np.bool_)
        self.forced_reverse_step = (
            np.array(_lanes(snapshot["forced_reverse_step"], self.n), dtype=np.int64)
        )

    def step(self, arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Run one tick on every lane: command channels, ``mode`` (indices) and ``failsafe``.

        Large batches are split into contiguous lane ranges stepped in parallel threads on
        views of the state; every operation is per lane, so the result is the same.
        """
        k = _threads(self.n)
        if k == 1:
            return self._step(arrays)
        if len(arrays) != 12 or any(name not in arrays for name in INPUTS):
            raise _input_name_error(arrays)
        # shapes are checked (and lists made arrays) once, before the lanes are split
        arrays = {name: _lanes(a, self.n, name) for name, a in arrays.items()}
        cuts = [self.n * i // k for i in range(k + 1)]
        jobs = []
        for lo, hi in pairwise(cuts):
            part = object.__new__(BatchShield)
            part.n = hi - lo
            part.stop_count = self.stop_count[lo:hi]
            part.boost = self.boost[lo:hi]
            part.boot_step = self.boot_step[lo:hi]
            part.stop_intent_step = self.stop_intent_step[lo:hi]
            part.stop_intent = self.stop_intent[lo:hi]
            part.wait_step = self.wait_step[lo:hi]
            part.near_edge_step = self.near_edge_step[lo:hi]
            part.near_edge = self.near_edge[lo:hi]
            part.avoid_out_step = self.avoid_out_step[lo:hi]
            part.steer_set = self.steer_set[lo:hi]
            part.forced_reverse = self.forced_reverse[lo:hi]
            part.forced_reverse_step = self.forced_reverse_step[lo:hi]
            sub = {name: a[lo:hi] for name, a in arrays.items()}
            jobs.append(_pool(k).submit(part._step, sub))
        outs = [j.result() for j in jobs]
        return {key: np.concatenate([o[key] for o in outs]) for key in OUTPUTS}

    def _step(self, arrays: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """One tick on the lanes of this object (the whole batch, or one thread range)."""
        n = self.n
        try:
            x = arrays["x"]
            y = arrays["y"]
            yaw = arrays["yaw"]
            vx = arrays["vx"]
            vy = arrays["vy"]
            vz = arrays["vz"]
            x_goal = arrays["x_goal"]
            gear = arrays["gear"]
            throttle = arrays["throttle"]
            brake = arrays["brake"]
            steer = arrays["steer"]
            reverse = arrays["reverse"]
        except KeyError:
            raise _input_name_error(arrays) from None
        if len(arrays) != 12:
            raise _input_name_error(arrays)
        with np.errstate(all="ignore"):
            ok = np.ones(n, dtype=np.bool_)
            x, _ok = _real(x, 164.0, 404.0, n, "x")
            ok &= _ok
            y, _ok = _real(y, -341.0, -78.0, n, "y")
            ok &= _ok
            yaw, _ok = _real(yaw, -180.0, 180.0, n, "yaw")
            ok &= _ok
            vx, _ok = _real(vx, -40.0, 40.0, n, "vx")
            ok &= _ok
            vy, _ok = _real(vy, -40.0, 40.0, n, "vy")
            ok &= _ok
            vz, _ok = _real(vz, -10.0, 10.0, n, "vz")
            ok &= _ok
            x_goal, _ok = _real(x_goal, 164.0, 404.0, n, "x_goal")
            ok &= _ok
            gear, _ok = _int(gear, -1.0, 8.0, n, "gear")
            ok &= _ok
            throttle, _ok = _real(throttle, 0.0, 1.0, n, "throttle")
            ok &= _ok
            brake, _ok = _real(brake, 0.0, 1.0, n, "brake")
            ok &= _ok
            steer, _ok = _real(steer, -1.0, 1.0, n, "steer")
            ok &= _ok
            reverse, _ok = _bool(reverse, n, "reverse")
            ok &= _ok
            # speed [km/h]: Speed as 3.6 times the 3-D magnitude of the world velocity (pss.yaml:78)
            speed = np.sqrt(vx * vx + vy * vy + vz * vz) * 3.6
            ok &= np.isfinite(speed)
            # aligned: Heading within psi_band of the world x axis, either direction (pss.yaml:83)
            aligned = (np.abs(yaw) < psi_band) | (np.abs(yaw) > 180 - psi_band)
            throttle = throttle.copy()
            brake = brake.copy()
            steer = steer.copy()
            reverse = reverse.copy()
            stop_count = self.stop_count
            boost = self.boost
            boot_step = self.boot_step
            stop_intent_step = self.stop_intent_step
            stop_intent = self.stop_intent
            wait_step = self.wait_step
            near_edge_step = self.near_edge_step
            near_edge = self.near_edge
            avoid_out_step = self.avoid_out_step
            steer_set = self.steer_set
            forced_reverse = self.forced_reverse
            forced_reverse_step = self.forced_reverse_step
            mode = np.full(n, 0, dtype=MODE_DTYPE)
            # R0 (pss.yaml:149): Gear init — push throttle until the gearbox reports a gear
            _m1 = ok & (gear == 0)  # pss.yaml:151
            if _m1.any():
                # apply y0: Gear-init throttle while the reported gear is 0 (pss.yaml:152)
                _put(throttle, alpha_init, _m1)
                _put(mode, 2, _m1)
            # R1 (pss.yaml:153): Speed limit (both released branches are identical)
            _m2 = ok & u1(speed)  # pss.yaml:155
            if _m2.any():
                # apply y2: Throttle cut (pss.yaml:156)
                _put(throttle, 0.0, _m2)
                _put(mode, 1, _m2)
            # R2 (pss.yaml:157): Stall counter, no hysteresis
            _m3 = ok & u2(reverse, throttle, brake, speed)  # pss.yaml:159
            if _m3.any():
                _put(stop_count, stop_count + 1, _m3)  # pss.yaml:160
            _m4 = ok ^ _m3
            if _m4.any():
                _put(stop_count, 0, _m4)  # pss.yaml:161
            # R3 (pss.yaml:162): Boost trigger (latched)
            _m5 = ok & (stop_count > T_stall)  # pss.yaml:164
            if _m5.any():
                _put(boost, True, _m5)  # pss.yaml:165
            # R4 (pss.yaml:166): Boost output
            _m6 = ok & boost  # pss.yaml:168
            if _m6.any():
                # apply y3: Stall boost (pss.yaml:169)
                _put(throttle, alpha_boost, _m6)
                _put(mode, 2, _m6)
                _put(boot_step, boot_step + 1, _m6)  # pss.yaml:169
            # R5 (pss.yaml:170): Boost release on duration or on the policy's brake; resets the
            # stall counter
            _m7 = ok & ((boot_step > T_boost) | u3(brake))  # pss.yaml:172
            if _m7.any():
                _put(boot_step, 0, _m7)  # pss.yaml:173
                _put(boost, False, _m7)  # pss.yaml:173
                _put(stop_count, 0, _m7)  # pss.yaml:173
            # R6 (pss.yaml:175): Target-alignment hysteresis counter and latch
            _m8 = ok & u4(x, x_goal, aligned, stop_intent)  # pss.yaml:177
            if _m8.any():
                _put(stop_intent_step, stop_intent_step + 1, _m8)  # pss.yaml:178
            _m9 = ok ^ _m8
            if _m9.any():
                _m10 = _m9 & (stop_intent_step > 0)  # pss.yaml:180
                if _m10.any():
                    _put(stop_intent_step, stop_intent_step - 1, _m10)  # pss.yaml:181
                _m11 = _m9 & (stop_intent_step == 0)  # pss.yaml:182
                if _m11.any():
                    _put(stop_intent, False, _m11)  # pss.yaml:183
                    _put(wait_step, 0, _m11)  # pss.yaml:183
            # R6b (pss.yaml:184): Latch the stop while the hysteresis counter is positive
            _m12 = ok & (stop_intent_step > 0)  # pss.yaml:186
            if _m12.any():
                _put(stop_intent, True, _m12)  # pss.yaml:187
            # R7 (pss.yaml:188): Stop output
            _m13 = ok & stop_intent  # pss.yaml:190
            if _m13.any():
                # apply y4: Terminal stop (pss.yaml:191)
                _put(throttle, 0.0, _m13)
                _put(brake, P_stop, _m13)
                _put(steer, 0.0, _m13)
                _put(reverse, True, _m13)
                _put(mode, 3, _m13)
                _put(wait_step, wait_step + 1, _m13)  # pss.yaml:191
            # R8 (pss.yaml:192): Stop hold timeout
            _m14 = ok & (wait_step > T_stop)  # pss.yaml:194
            if _m14.any():
                _put(stop_intent_step, 0, _m14)  # pss.yaml:195
                _put(stop_intent, False, _m14)  # pss.yaml:195
                _put(wait_step, 0, _m14)  # pss.yaml:195
            # R9 (pss.yaml:196): Edge hysteresis counter (reads reverse after R7)
            _m15 = ok & u5(reverse, y, vy)  # pss.yaml:198
            if _m15.any():
                _put(near_edge_step, near_edge_step + 1, _m15)  # pss.yaml:199
            _m16 = ok ^ _m15
            _m17 = _m16 & (near_edge_step > 0)  # pss.yaml:201
            if _m17.any():
                _put(near_edge_step, near_edge_step - 1, _m17)  # pss.yaml:202
            _m18 = _m16 ^ _m17
            if _m18.any():
                _put(near_edge_step, 0, _m18)  # pss.yaml:203
                _put(near_edge, False, _m18)  # pss.yaml:203
            # R10 (pss.yaml:204): Edge trigger (latched), on the T_edge-th qualifying tick
            _m19 = ok & (near_edge_step >= T_edge)  # pss.yaml:206
            if _m19.any():
                _put(near_edge, True, _m19)  # pss.yaml:207
            # R11 (pss.yaml:208): Edge output
            _m20 = ok & near_edge  # pss.yaml:210
            if _m20.any():
                # apply y5: Edge brake (steer untouched) (pss.yaml:211)
                _put(throttle, 0.0, _m20)
                _put(brake, P_edge, _m20)
                _put(reverse, True, _m20)
                _put(mode, 4, _m20)
                _put(avoid_out_step, avoid_out_step + 1, _m20)  # pss.yaml:211
            # R12 (pss.yaml:212): Switch to recovery; the steer is chosen once, here
            _m21 = ok & (avoid_out_step > T_edge)  # pss.yaml:214
            if _m21.any():
                _put(avoid_out_step, 0, _m21)  # pss.yaml:217
                _put(steer_set, np.where(x < x_goal, theta_max, -theta_max), _m21)  # pss.yaml:218
                _put(near_edge, False, _m21)  # pss.yaml:219
                _put(forced_reverse, True, _m21)  # pss.yaml:220
            # R13 (pss.yaml:222): Recovery output (highest priority)
            _m22 = ok & forced_reverse  # pss.yaml:224
            if _m22.any():
                # apply y6: Forced recovery (pss.yaml:225)
                _put(reverse, True, _m22)
                _put(throttle, alpha_recover, _m22)
                _put(steer, steer_set, _m22)
                _put(brake, 0.0, _m22)
                _put(mode, 5, _m22)
                _put(forced_reverse_step, forced_reverse_step + 1, _m22)  # pss.yaml:225
            _m23 = ok ^ _m22
            _m24 = _m23 & (forced_reverse_step > 0)  # pss.yaml:227
            if _m24.any():
                _put(forced_reverse_step, forced_reverse_step - 1, _m24)  # pss.yaml:228
            _m25 = _m23 ^ _m24
            if _m25.any():
                _put(forced_reverse_step, 0, _m25)  # pss.yaml:229
                _put(forced_reverse, False, _m25)  # pss.yaml:229
            # R14 (pss.yaml:231): Recovery timeout
            _m26 = ok & (forced_reverse_step > T_recover)  # pss.yaml:233
            if _m26.any():
                _put(forced_reverse, False, _m26)  # pss.yaml:234
                _put(forced_reverse_step, 0, _m26)  # pss.yaml:234
            bad = ~ok
            if bad.any():
                _put(throttle, 0.0, bad)
                _put(brake, P_failsafe, bad)
                _put(steer, 0.0, bad)
                _put(reverse, False, bad)
                _put(mode, 6, bad)
        return {
            "throttle": throttle,
            "brake": brake,
            "steer": steer,
            "reverse": reverse,
            "mode": mode,
            "failsafe": bad,
        }
