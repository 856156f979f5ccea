"""Scalar runtime of the PSS spec 'pss_released' 1.0.0.

generated: edit the spec, not this file
source:    pss_spec/specs/pss.yaml
sha256:    e49784d8ed6e9f545fac42aa960ec1544bd063de04ee0cebad09d8632bed3ef6
generator: pss_codegen 0.1.0

Discrete-time (10 Hz) output supervisor of the end-to-end parking policy: states z1-z6, guards
u1-u5, overrides y1-y6, as released. Every guard reads the working command as already modified
by the rules before it in the same tick.

Behaviour of ``Shield.step(inputs)`` (the semantics of ``pss_spec.interp``):

* ``inputs`` must hold exactly the names in ``INPUTS``; a missing or unknown name raises
  :class:`InputNameError` (a ``KeyError``) naming the key and the expected names.
* A value that is NaN, infinite, outside its physical range, non-integral for an int
  input or not 0/1 for a bool input, or a non-finite derived signal, never raises: the
  tick returns the fail-safe command with ``mode`` "failsafe" and ``failsafe`` True, and
  the discrete state is held unchanged.
* Otherwise the rules run in order on the working command (the nominal command inputs);
  the result holds the command channels, ``mode`` (the state of the last output applied)
  and ``failsafe`` False.
"""

from __future__ import annotations

from collections.abc import Mapping
from math import copysign, inf, isfinite, isnan, nan, sqrt
from types import MappingProxyType
from typing import Any

__all__ = [
    "INPUTS",
    "MODES",
    "OUTPUTS",
    "PARAMETERS",
    "VARIABLES",
    "InputNameError",
    "Shield",
    "failsafe_command",
]

SPEC_NAME = "pss_released"
SPEC_VERSION = "1.0.0"
SPEC_FILE = "pss_spec/specs/pss.yaml"
SPEC_SHA256 = "e49784d8ed6e9f545fac42aa960ec1544bd063de04ee0cebad09d8632bed3ef6"
GENERATOR = "pss_codegen 0.1.0"
TICK_S = 0.1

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
PARAMETERS: Mapping[str, float | int | bool] = MappingProxyType({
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
})


class InputNameError(KeyError):
    """``step`` was called with a missing or unknown input name."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "input name error"


def _input_name_error(inputs: Mapping[str, Any]) -> InputNameError:
    missing = [n for n in INPUTS if n not in inputs]
    unknown = sorted(k for k in inputs if k not in INPUTS)
    parts = []
    if missing:
        parts.append(f"missing input(s) {', '.join(map(repr, missing))}")
    if unknown:
        parts.append(f"unknown input(s) {', '.join(map(repr, unknown))}")
    return InputNameError(f"{'; '.join(parts)}; expected exactly: {', '.join(INPUTS)}")


def _number(v: Any) -> float | None:
    """A numeric input value as a finite float, or None (strings and flags are not numbers)."""
    if isinstance(v, (str, bytes, bool)) or type(v).__name__ in ("bool_", "bool"):
        return None
    try:
        r = float(v)
    except Exception:  # an object whose conversion raises fails safe
        return None
    return r if isfinite(r) else None


def _real(v: Any, lo: float, hi: float) -> float | None:
    """A real input: finite and within [lo, hi], else None."""
    r = _number(v)
    return r if r is not None and lo <= r <= hi else None


def _int(v: Any, lo: float, hi: float) -> int | None:
    """An int input: integral, finite and within [lo, hi], else None."""
    r = _number(v)
    if r is None or r != int(r):
        return None
    i = int(r)
    return i if lo <= i <= hi else None


def _bool(v: Any) -> bool | None:
    """A bool input: anything equal to 0 or 1 except a string, else None."""
    if isinstance(v, (str, bytes)):
        return None
    try:
        if v == 0 or v == 1:
            return bool(v)
    except Exception:  # an object whose comparison raises fails safe
        pass
    return None


def _div(a: float, b: float) -> float:
    """IEEE division: x/0 is +-inf (NaN for 0/0) instead of an exception."""
    try:
        return a / b
    except ZeroDivisionError:
        if a == 0 or isnan(a):
            return nan
        return copysign(inf, a) * copysign(1.0, b)


# pss.yaml:237
def failsafe_command() -> dict[str, Any]:
    """The command for invalid inputs; the discrete state is held."""
    return {
        "throttle": 0.0,
        "brake": P_failsafe,
        "steer": 0.0,
        "reverse": False,
        "mode": "failsafe",
        "failsafe": True,
    }


# ---- guards --------------------------------------------------------------------------------------


# pss.yaml:113
def u1(speed: float) -> bool:
    """Speed at or above the limit"""
    return speed >= v_limit


# pss.yaml:117
def u2(reverse: bool, throttle: float, brake: float, speed: float) -> bool:
    """Stalled — commanded throttle too small, no brake, speed below v_stall"""
    return (
        ((not reverse and throttle < eps_f) or (reverse and throttle < alpha_rev_th)) and brake <
        eps_f and speed < v_stall
    )


# pss.yaml:124
def u3(brake: float) -> bool:
    """The policy brakes"""
    return brake > eps_f


# pss.yaml:128
def u4(x: float, x_goal: float, aligned: bool, stop_intent: bool) -> bool:
    """At the target's x, or still latched and heading along the slot axis"""
    return abs(x - x_goal) < delta_x or (aligned and stop_intent)


# pss.yaml:133
def u5(reverse: bool, y: float, vy: float) -> bool:
    """Moving forward toward -y beyond the low-y boundary"""
    return not reverse and y < Y_boundary and vy < v_y_th


# ---- outputs -------------------------------------------------------------------------------------


# pss.yaml:139
def y1() -> None:
    """No intervention (pass-through) (state z1)."""
    return None


# pss.yaml:140
def y0() -> float:
    """Gear-init throttle while the reported gear is 0 (state z3)."""
    return alpha_init  # pss.yaml:140


# pss.yaml:142
def y2() -> float:
    """Throttle cut (state z2)."""
    return 0.0  # pss.yaml:142


# pss.yaml:143
def y3() -> float:
    """Stall boost (state z3)."""
    return alpha_boost  # pss.yaml:143


# pss.yaml:144
def y4() -> tuple[float, float, float, bool]:
    """Terminal stop (state z4)."""
    throttle = 0.0  # pss.yaml:144
    brake = P_stop  # pss.yaml:144
    steer = 0.0  # pss.yaml:144
    reverse = True  # pss.yaml:144
    return throttle, brake, steer, reverse


# pss.yaml:145
def y5() -> tuple[float, float, bool]:
    """Edge brake (steer untouched) (state z5)."""
    throttle = 0.0  # pss.yaml:145
    brake = P_edge  # pss.yaml:145
    reverse = True  # pss.yaml:145
    return throttle, brake, reverse


# pss.yaml:146
def y6(steer_set: float) -> tuple[bool, float, float, float]:
    """Forced recovery (state z6)."""
    reverse = True  # pss.yaml:146
    throttle = alpha_recover  # pss.yaml:146
    steer = steer_set  # pss.yaml:146
    brake = 0.0  # pss.yaml:146
    return reverse, throttle, steer, brake


class Shield:
    """The shield of 'pss_released': one instance per vehicle; see the module docstring."""

    INPUTS = INPUTS
    OUTPUTS = OUTPUTS
    COMMANDS = COMMANDS
    PARAMETERS = PARAMETERS
    MODES = MODES
    VARIABLES = VARIABLES

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Return the discrete state to its declared initial values."""
        self.stop_count = 0  # pss.yaml:87
        self.boost = False  # pss.yaml:88
        self.boot_step = 0  # pss.yaml:89
        self.stop_intent_step = 0  # pss.yaml:90
        self.stop_intent = False  # pss.yaml:91
        self.wait_step = 0  # pss.yaml:92
        self.near_edge_step = 0  # pss.yaml:93
        self.near_edge = False  # pss.yaml:94
        self.avoid_out_step = 0  # pss.yaml:95
        self.steer_set = 0.0  # pss.yaml:96
        self.forced_reverse = False  # pss.yaml:97
        self.forced_reverse_step = 0  # pss.yaml:98

    def snapshot(self) -> dict[str, Any]:
        """A copy of the whole discrete state."""
        return {
            "stop_count": self.stop_count,
            "boost": self.boost,
            "boot_step": self.boot_step,
            "stop_intent_step": self.stop_intent_step,
            "stop_intent": self.stop_intent,
            "wait_step": self.wait_step,
            "near_edge_step": self.near_edge_step,
            "near_edge": self.near_edge,
            "avoid_out_step": self.avoid_out_step,
            "steer_set": self.steer_set,
            "forced_reverse": self.forced_reverse,
            "forced_reverse_step": self.forced_reverse_step,
        }

    def restore(self, snapshot: Mapping[str, Any]) -> None:
        """Set the whole discrete state (every name in ``VARIABLES``)."""
        self.stop_count = int(snapshot["stop_count"])
        self.boost = bool(snapshot["boost"])
        self.boot_step = int(snapshot["boot_step"])
        self.stop_intent_step = int(snapshot["stop_intent_step"])
        self.stop_intent = bool(snapshot["stop_intent"])
        self.wait_step = int(snapshot["wait_step"])
        self.near_edge_step = int(snapshot["near_edge_step"])
        self.near_edge = bool(snapshot["near_edge"])
        self.avoid_out_step = int(snapshot["avoid_out_step"])
        self.steer_set = float(snapshot["steer_set"])
        self.forced_reverse = bool(snapshot["forced_reverse"])
        self.forced_reverse_step = int(snapshot["forced_reverse_step"])

    def step(self, inputs: Mapping[str, Any]) -> dict[str, Any]:
        """Run one tick: the command channels, ``mode`` and ``failsafe``."""
        try:
            x = inputs["x"]
            y = inputs["y"]
            yaw = inputs["yaw"]
            vx = inputs["vx"]
            vy = inputs["vy"]
            vz = inputs["vz"]
            x_goal = inputs["x_goal"]
            gear = inputs["gear"]
            throttle = inputs["throttle"]
            brake = inputs["brake"]
            steer = inputs["steer"]
            reverse = inputs["reverse"]
        except KeyError:
            raise _input_name_error(inputs) from None
        if len(inputs) != 12:
            raise _input_name_error(inputs)
        if x.__class__ is not float or not 164.0 <= x <= 404.0:
            x = _real(x, 164.0, 404.0)  # type: ignore[assignment]
            if x is None:
                return failsafe_command()
        if y.__class__ is not float or not -341.0 <= y <= -78.0:
            y = _real(y, -341.0, -78.0)  # type: ignore[assignment]
            if y is None:
                return failsafe_command()
        if yaw.__class__ is not float or not -180.0 <= yaw <= 180.0:
            yaw = _real(yaw, -180.0, 180.0)  # type: ignore[assignment]
            if yaw is None:
                return failsafe_command()
        if vx.__class__ is not float or not -40.0 <= vx <= 40.0:
            vx = _real(vx, -40.0, 40.0)  # type: ignore[assignment]
            if vx is None:
                return failsafe_command()
        if vy.__class__ is not float or not -40.0 <= vy <= 40.0:
            vy = _real(vy, -40.0, 40.0)  # type: ignore[assignment]
            if vy is None:
                return failsafe_command()
        if vz.__class__ is not float or not -10.0 <= vz <= 10.0:
            vz = _real(vz, -10.0, 10.0)  # type: ignore[assignment]
            if vz is None:
                return failsafe_command()
        if x_goal.__class__ is not float or not 164.0 <= x_goal <= 404.0:
            x_goal = _real(x_goal, 164.0, 404.0)  # type: ignore[assignment]
            if x_goal is None:
                return failsafe_command()
        if gear.__class__ is not int or not -1.0 <= gear <= 8.0:
            gear = _int(gear, -1.0, 8.0)  # type: ignore[assignment]
            if gear is None:
                return failsafe_command()
        if throttle.__class__ is not float or not 0.0 <= throttle <= 1.0:
            throttle = _real(throttle, 0.0, 1.0)  # type: ignore[assignment]
            if throttle is None:
                return failsafe_command()
        if brake.__class__ is not float or not 0.0 <= brake <= 1.0:
            brake = _real(brake, 0.0, 1.0)  # type: ignore[assignment]
            if brake is None:
                return failsafe_command()
        if steer.__class__ is not float or not -1.0 <= steer <= 1.0:
            steer = _real(steer, -1.0, 1.0)  # type: ignore[assignment]
            if steer is None:
                return failsafe_command()
        if reverse.__class__ is not bool:
            reverse = _bool(reverse)  # type: ignore[assignment]
            if reverse is None:
                return failsafe_command()
        # speed [km/h]: Speed as 3.6 times the 3-D magnitude of the world velocity (pss.yaml:78)
        speed = (sqrt(_t1) if (_t1 := vx * vx + vy * vy + vz * vz) >= 0 else nan) * 3.6
        if not isfinite(speed):
            return failsafe_command()
        # aligned: Heading within psi_band of the world x axis, either direction (pss.yaml:83)
        aligned = abs(yaw) < psi_band or abs(yaw) > 180 - psi_band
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
        mode = "z1"
        try:
            # R0 (pss.yaml:149): Gear init — push throttle until the gearbox reports a gear
            if gear == 0:  # pss.yaml:151
                # apply y0 (pss.yaml:152): Gear-init throttle while the reported gear is 0
                throttle = alpha_init  # pss.yaml:140
                mode = "z3"
            # R1 (pss.yaml:153): Speed limit (both released branches are identical)
            # u1 (pss.yaml:113): Speed at or above the limit
            if speed >= v_limit:  # pss.yaml:155
                # apply y2 (pss.yaml:156): Throttle cut
                throttle = 0.0  # pss.yaml:142
                mode = "z2"
            # R2 (pss.yaml:157): Stall counter, no hysteresis
            # u2 (pss.yaml:117): Stalled — commanded throttle too small, no brake, speed below
            # v_stall
            # pss.yaml:159,160,161
            stop_count = (
                stop_count + 1 if ((not reverse and throttle < eps_f) or (reverse and throttle <
                alpha_rev_th)) and brake < eps_f and speed < v_stall else 0
            )
            # R3 (pss.yaml:162): Boost trigger (latched)
            if stop_count > T_stall:  # pss.yaml:164
                boost = True  # pss.yaml:165
            # R4 (pss.yaml:166): Boost output
            if boost:  # pss.yaml:168
                # apply y3 (pss.yaml:169): Stall boost
                throttle = alpha_boost  # pss.yaml:143
                mode = "z3"
                boot_step = boot_step + 1  # pss.yaml:169
            # R5 (pss.yaml:170): Boost release on duration or on the policy's brake; resets the
            # stall counter
            # u3 (pss.yaml:124): The policy brakes
            if boot_step > T_boost or brake > eps_f:  # pss.yaml:172
                boot_step = 0  # pss.yaml:173
                boost = False  # pss.yaml:173
                stop_count = 0  # pss.yaml:173
            # R6 (pss.yaml:175): Target-alignment hysteresis counter and latch
            # u4 (pss.yaml:128): At the target's x, or still latched and heading along the slot axis
            if abs(x - x_goal) < delta_x or (aligned and stop_intent):  # pss.yaml:177
                stop_intent_step = stop_intent_step + 1  # pss.yaml:178
            else:
                if stop_intent_step > 0:  # pss.yaml:180
                    stop_intent_step = stop_intent_step - 1  # pss.yaml:181
                if stop_intent_step == 0:  # pss.yaml:182
                    stop_intent = False  # pss.yaml:183
                    wait_step = 0  # pss.yaml:183
            # R6b (pss.yaml:184): Latch the stop while the hysteresis counter is positive
            if stop_intent_step > 0:  # pss.yaml:186
                stop_intent = True  # pss.yaml:187
            # R7 (pss.yaml:188): Stop output
            if stop_intent:  # pss.yaml:190
                # apply y4 (pss.yaml:191): Terminal stop
                throttle = 0.0  # pss.yaml:144
                brake = P_stop  # pss.yaml:144
                steer = 0.0  # pss.yaml:144
                reverse = True  # pss.yaml:144
                mode = "z4"
                wait_step = wait_step + 1  # pss.yaml:191
            # R8 (pss.yaml:192): Stop hold timeout
            if wait_step > T_stop:  # pss.yaml:194
                stop_intent_step = 0  # pss.yaml:195
                stop_intent = False  # pss.yaml:195
                wait_step = 0  # pss.yaml:195
            # R9 (pss.yaml:196): Edge hysteresis counter (reads reverse after R7)
            # u5 (pss.yaml:133): Moving forward toward -y beyond the low-y boundary
            if not reverse and y < Y_boundary and vy < v_y_th:  # pss.yaml:198
                near_edge_step = near_edge_step + 1  # pss.yaml:199
            elif near_edge_step > 0:  # pss.yaml:201
                near_edge_step = near_edge_step - 1  # pss.yaml:202
            else:
                near_edge_step = 0  # pss.yaml:203
                near_edge = False  # pss.yaml:203
            # R10 (pss.yaml:204): Edge trigger (latched), on the T_edge-th qualifying tick
            if near_edge_step >= T_edge:  # pss.yaml:206
                near_edge = True  # pss.yaml:207
            # R11 (pss.yaml:208): Edge output
            if near_edge:  # pss.yaml:210
                # apply y5 (pss.yaml:211): Edge brake (steer untouched)
                throttle = 0.0  # pss.yaml:145
                brake = P_edge  # pss.yaml:145
                reverse = True  # pss.yaml:145
                mode = "z5"
                avoid_out_step = avoid_out_step + 1  # pss.yaml:211
            # R12 (pss.yaml:212): Switch to recovery; the steer is chosen once, here
            if avoid_out_step > T_edge:  # pss.yaml:214
                avoid_out_step = 0  # pss.yaml:217
                steer_set = theta_max if x < x_goal else -theta_max  # pss.yaml:218
                near_edge = False  # pss.yaml:219
                forced_reverse = True  # pss.yaml:220
            # R13 (pss.yaml:222): Recovery output (highest priority)
            if forced_reverse:  # pss.yaml:224
                # apply y6 (pss.yaml:225): Forced recovery
                reverse = True  # pss.yaml:146
                throttle = alpha_recover  # pss.yaml:146
                steer = steer_set  # pss.yaml:146
                brake = 0.0  # pss.yaml:146
                mode = "z6"
                forced_reverse_step = forced_reverse_step + 1  # pss.yaml:225
            elif forced_reverse_step > 0:  # pss.yaml:227
                forced_reverse_step = forced_reverse_step - 1  # pss.yaml:228
            else:
                forced_reverse_step = 0  # pss.yaml:229
                forced_reverse = False  # pss.yaml:229
            # R14 (pss.yaml:231): Recovery timeout
            if forced_reverse_step > T_recover:  # pss.yaml:233
                forced_reverse = False  # pss.yaml:234
                forced_reverse_step = 0  # pss.yaml:234
        except (OverflowError, ValueError, TypeError):  # defensive, as the interpreter
            return failsafe_command()
        self.stop_count = stop_count
        self.boost = boost
        self.boot_step = boot_step
        self.stop_intent_step = stop_intent_step
        self.stop_intent = stop_intent
        self.wait_step = wait_step
        self.near_edge_step = near_edge_step
        self.near_edge = near_edge
        self.avoid_out_step = avoid_out_step
        self.steer_set = steer_set
        self.forced_reverse = forced_reverse
        self.forced_reverse_step = forced_reverse_step
        return {
            "throttle": throttle,
            "brake": brake,
            "steer": steer,
            "reverse": reverse,
            "mode": mode,
            "failsafe": False,
        }
