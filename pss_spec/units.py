"""Physical units as exact rationals over four base dimensions.

A :class:`Unit` is a dimension vector (length, time, angle, tick) and an exact scale to the
base unit of that dimension (m, s, deg, tick). ``km/h`` is length/time with scale 5/18, so
converting 7.5 km/h to m/s multiplies by exactly 5/18. The tick is its own dimension: a
duration in seconds never silently becomes a count of ticks.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction

from .limits import MAX_UNIT_ATOMS, MAX_UNIT_EXPONENT, MAX_UNIT_SCALE_EXP10

__all__ = ["DIMENSIONLESS", "TICK", "Unit", "UnitLimitError", "UnitParseError", "check_unit", "parse_unit"]

_DIM_NAMES = ("m", "s", "deg", "tick")


@dataclass(frozen=True)
class Unit:
    """A unit: exponents of (m, s, deg, tick) and a scale factor to those base units."""

    dims: tuple[int, int, int, int] = (0, 0, 0, 0)
    scale: Fraction = Fraction(1)
    text: str = "1"

    def same_dimension(self, other: Unit) -> bool:
        return self.dims == other.dims

    @property
    def dimensionless(self) -> bool:
        return self.dims == (0, 0, 0, 0)

    def factor_to(self, other: Unit) -> Fraction:
        """Exact factor f with value_in_other = value_in_self * f (same dimension required)."""
        if not self.same_dimension(other):
            raise ValueError(f"cannot convert {self.text} to {other.text}")
        return self.scale / other.scale

    def __mul__(self, other: Unit) -> Unit:
        dims = tuple(a + b for a, b in zip(self.dims, other.dims, strict=True))
        return Unit(dims, self.scale * other.scale, _join(self.text, "*", other.text))  # type: ignore[arg-type]

    def __truediv__(self, other: Unit) -> Unit:
        dims = tuple(a - b for a, b in zip(self.dims, other.dims, strict=True))
        return Unit(dims, self.scale / other.scale, _join(self.text, "/", other.text))  # type: ignore[arg-type]

    def power(self, n: int) -> Unit:
        dims = tuple(a * n for a in self.dims)
        return Unit(dims, self.scale**n, f"({self.text})^{n}")  # type: ignore[arg-type]

    def describe(self) -> str:
        """The dimension in words, for error messages ('speed', 'length', ...)."""
        return _DIM_WORDS.get(
            self.dims, "/".join(f"{n}^{e}" for n, e in zip(_DIM_NAMES, self.dims, strict=True) if e) or "dimensionless"
        )

    def __str__(self) -> str:
        return self.text

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Unit) and self.dims == other.dims and self.scale == other.scale

    def __hash__(self) -> int:
        return hash((self.dims, self.scale))


def _join(a: str, op: str, b: str) -> str:
    if a == "1":
        return b if op == "*" else f"1/{b}"
    if b == "1":
        return a
    return f"{a}{op}{b}"


DIMENSIONLESS = Unit()
TICK = Unit((0, 0, 0, 1), Fraction(1), "tick")

_DIM_WORDS: dict[tuple[int, int, int, int], str] = {
    (0, 0, 0, 0): "dimensionless",
    (1, 0, 0, 0): "length",
    (0, 1, 0, 0): "time",
    (0, 0, 1, 0): "angle",
    (0, 0, 0, 1): "tick count",
    (1, -1, 0, 0): "speed",
    (1, -2, 0, 0): "acceleration",
    (0, -1, 1, 0): "angular rate",
}

_L, _T, _A, _K = (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1)
#: Base unit names accepted in specs, with their dimension and exact scale.
UNIT_ATOMS: dict[str, tuple[tuple[int, int, int, int], Fraction]] = {
    "m": (_L, Fraction(1)),
    "km": (_L, Fraction(1000)),
    "cm": (_L, Fraction(1, 100)),
    "mm": (_L, Fraction(1, 1000)),
    "s": (_T, Fraction(1)),
    "ms": (_T, Fraction(1, 1000)),
    "min": (_T, Fraction(60)),
    "h": (_T, Fraction(3600)),
    "deg": (_A, Fraction(1)),
    "tick": (_K, Fraction(1)),
    "ticks": (_K, Fraction(1)),
    "step": (_K, Fraction(1)),
    "steps": (_K, Fraction(1)),
}

_ATOM_RE = re.compile(r"\s*([A-Za-z]+)(?:\^(-?\d+))?\s*")


class UnitParseError(ValueError):
    """A unit string that is not a product/quotient of known unit names."""


class UnitLimitError(UnitParseError):
    """A unit past a limit of :mod:`pss_spec.limits` (exponent, number of names, scale)."""


_SCALE_HI = Fraction(10) ** MAX_UNIT_SCALE_EXP10
_SCALE_LO = 1 / _SCALE_HI


def check_unit(u: Unit) -> Unit:
    """``u`` itself, or :class:`UnitLimitError` when a dimension's exponent or the scale is
    past the limits (so that no unit conversion factor overflows a float64)."""
    if any(abs(d) > MAX_UNIT_EXPONENT for d in u.dims):
        raise UnitLimitError(f"unit {_short(u.text)} has an exponent beyond {MAX_UNIT_EXPONENT} (limit)")
    if not _SCALE_LO <= u.scale <= _SCALE_HI:
        raise UnitLimitError(f"unit {_short(u.text)} has a scale beyond 1e{MAX_UNIT_SCALE_EXP10} (limit)")
    return u


def parse_unit(text: str) -> Unit:
    """Parse ``m``, ``km/h``, ``m/s^2``, ``1``, ``ticks`` ... into a :class:`Unit`."""
    src = text.strip()
    if src in ("", "1", "-"):
        return DIMENSIONLESS
    dims = [0, 0, 0, 0]
    scale = Fraction(1)
    pos = 0
    sign = 1
    first = True
    atoms = 0
    while pos < len(src):
        if not first:
            op = src[pos]
            if op not in "*/":
                raise UnitParseError(f"unexpected {op!r} in unit {_short(text)}")
            sign = 1 if op == "*" else -1
            pos += 1
        if first and src.startswith("1/"):
            sign = -1
            pos = 2
        m = _ATOM_RE.match(src, pos)
        if not m:
            raise UnitParseError(f"cannot read unit {_short(text)} at {_short(src[pos:])}")
        name, exp_text = m.group(1), m.group(2)
        if name not in UNIT_ATOMS:
            raise UnitParseError(f"unknown unit {_short(name)} (known: {', '.join(sorted(UNIT_ATOMS))})")
        atoms += 1
        if atoms > MAX_UNIT_ATOMS:
            raise UnitLimitError(f"unit {_short(text)} has more than {MAX_UNIT_ATOMS} unit names (limit)")
        # the digits are bounded before int(): no huge exponent is ever computed
        if exp_text and len(exp_text.lstrip("-")) > 3:
            raise UnitLimitError(f"unit exponent in {_short(text)} beyond {MAX_UNIT_EXPONENT} (limit)")
        exp = int(exp_text) if exp_text else 1
        if abs(exp) > MAX_UNIT_EXPONENT:
            raise UnitLimitError(f"unit exponent {exp} in {_short(text)} beyond {MAX_UNIT_EXPONENT} (limit)")
        d, s = UNIT_ATOMS[name]
        for i in range(4):
            dims[i] += sign * exp * d[i]
        scale *= s ** (sign * exp)
        pos = m.end()
        first = False
    canon = "ticks" if src in ("tick", "step", "steps") else src
    return check_unit(Unit((dims[0], dims[1], dims[2], dims[3]), scale, canon))


def _short(text: str) -> str:
    return repr(text if len(text) <= 40 else text[:37] + "...")
