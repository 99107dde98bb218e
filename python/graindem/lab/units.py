"""Quantities with units in files people write: "6.35 mm", "15 mm/min" -> SI floats.

A unit expression is a product of known units with optional integer powers, joined
by "*", "." or "/" ("J/kg", "m/s^2", "mm/min"). Values come back in SI (m, kg, s, rad).
"""
from __future__ import annotations

import math
import re

__all__ = ["UnitError", "parse_quantity", "unit_factor", "DIMENSIONS"]

# dimension vectors: (length, mass, time, angle)
_L, _M, _T, _A = (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1)
_NONE = (0, 0, 0, 0)

_UNITS: dict[str, tuple[float, tuple[int, int, int, int]]] = {
    "m": (1.0, _L), "cm": (1e-2, _L), "mm": (1e-3, _L), "um": (1e-6, _L), "µm": (1e-6, _L),
    "kg": (1.0, _M), "g": (1e-3, _M), "mg": (1e-6, _M),
    "s": (1.0, _T), "ms": (1e-3, _T), "min": (60.0, _T), "h": (3600.0, _T),
    "rad": (1.0, _A), "deg": (math.pi / 180.0, _A), "°": (math.pi / 180.0, _A),
    "N": (1.0, (1, 1, -2, 0)), "kN": (1e3, (1, 1, -2, 0)), "mN": (1e-3, (1, 1, -2, 0)),
    "J": (1.0, (2, 1, -2, 0)), "kJ": (1e3, (2, 1, -2, 0)), "mJ": (1e-3, (2, 1, -2, 0)),
    "Pa": (1.0, (-1, 1, -2, 0)), "kPa": (1e3, (-1, 1, -2, 0)), "MPa": (1e6, (-1, 1, -2, 0)),
    "GPa": (1e9, (-1, 1, -2, 0)),
    "%": (1e-2, _NONE), "1": (1.0, _NONE),
    "rev": (2.0 * math.pi, _A), "rpm": (2.0 * math.pi / 60.0, (0, 0, -1, 1)),
}

DIMENSIONS: dict[str, tuple[int, int, int, int]] = {
    "length": _L, "mass": _M, "time": _T, "angle": _A, "dimensionless": _NONE,
    "speed": (1, 0, -1, 0), "acceleration": (1, 0, -2, 0), "force": (1, 1, -2, 0),
    "energy": (2, 1, -2, 0), "specific_energy": (2, 0, -2, 0), "pressure": (-1, 1, -2, 0),
    "density": (-3, 1, 0, 0), "angular_speed": (0, 0, -1, 1), "mass_flow": (0, 1, -1, 0),
}

_EXAMPLE_UNIT = {"length": "mm", "mass": "g", "time": "s", "angle": "deg", "speed": "mm/min",
                 "acceleration": "m/s^2", "force": "N", "energy": "mJ", "specific_energy": "J/kg",
                 "pressure": "Pa", "density": "kg/m^3", "angular_speed": "rpm", "mass_flow": "kg/h"}

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_QUANTITY = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")
_FACTOR = re.compile(r"^([^\^\s]+)(?:\^([-+]?\d+))?$")


class UnitError(ValueError):
    """A quantity or unit that cannot be read, or has the wrong dimension."""


def _dimension_name(dim) -> str:
    for name, vec in DIMENSIONS.items():
        if vec == dim:
            return name
    return str(dim)


def unit_factor(unit: str, dimension: str) -> float:
    """SI factor of a unit expression, checked against the expected dimension name."""
    if dimension not in DIMENSIONS:
        raise UnitError(f"unknown dimension {dimension!r}; allowed: {sorted(DIMENSIONS)}")
    text = unit.strip().replace("·", "*").replace(".", "*")
    factor, dim = 1.0, [0, 0, 0, 0]
    if text:
        numerator, *denominators = text.split("/")
        parts = [(p, 1) for p in numerator.split("*")] + [
            (p, -1) for d in denominators for p in d.split("*")
        ]
        for part, sign in parts:
            match = _FACTOR.match(part.strip())
            if not match or match.group(1) not in _UNITS:
                raise UnitError(f"unknown unit {part.strip()!r} in {unit!r}; known units: "
                                f"{' '.join(sorted(_UNITS))}")
            scale, vec = _UNITS[match.group(1)]
            power = sign * int(match.group(2) or 1)
            factor *= scale ** power
            dim = [a + power * b for a, b in zip(dim, vec)]
    expected = DIMENSIONS[dimension]
    if tuple(dim) != expected:
        raise UnitError(f"unit {unit!r} is a {_dimension_name(tuple(dim))}, expected a {dimension}")
    return factor


def parse_quantity(value, dimension: str, default_unit: str | None = None, field: str = "value") -> float:
    """Read "6.35 mm" (or a bare number in default_unit) as an SI float.

    A bare number without a default unit is refused unless the dimension is dimensionless,
    so that nobody has to guess what "6.35" meant.
    """
    if isinstance(value, bool):
        raise UnitError(f"{field}: expected a {dimension}, got {value!r}")
    if isinstance(value, (int, float)):
        number, unit = float(value), None
    else:
        match = _QUANTITY.match(str(value))
        if not match:
            raise UnitError(f"{field}: cannot read {value!r} as a number with a unit, e.g. '6.35 mm'")
        number, unit = float(match.group(1)), match.group(2) or None
    if unit is None:
        if default_unit is None and dimension != "dimensionless":
            raise UnitError(f"{field}: {value!r} has no unit; write it with a {dimension} unit, e.g. "
                            f"'{number} {_EXAMPLE_UNIT.get(dimension, '')}'".rstrip())
        unit = default_unit or ""
    try:
        result = number * unit_factor(unit, dimension)
    except UnitError as exc:
        raise UnitError(f"{field}: {exc}") from None
    if not math.isfinite(result):
        raise UnitError(f"{field}: {value!r} is not finite")
    return result

