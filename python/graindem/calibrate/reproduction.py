"""Rows of a reproduction table: a published figure, graindem's value and whether they agree.

Tolerance rule, fixed before comparing (never tuned to the outcome):
- "arithmetic": a figure computed from other printed figures agrees when the difference is
  within half a unit of its last printed digit plus the worst-case effect of rounding of the
  printed inputs (first-order, from finite differences).
- "fit": a statistic fitted to published data (regression coefficients, sums of squares,
  F, p, fitted parameters) agrees within 1 % relative, or half a printed unit if larger.
- "synthetic": a figure recovered from the synthetic raw files agrees within the stated
  tolerance of the generator (these check the reduction chain, not the paper).
"""
from __future__ import annotations

import re
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Row", "half_unit", "rounding_tolerance", "compare", "FIT_REL_TOL", "printed_literals"]

FIT_REL_TOL = 0.01


def half_unit(text) -> float:
    """Half a unit of the last printed digit of a number as printed ("73.40" -> 0.005)."""
    s = str(text).strip().lstrip("<>+-")
    mantissa = s.lower().split("e")[0]
    exponent = int(s.lower().split("e")[1]) if "e" in s.lower() else 0
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 0.5 * 10.0 ** (exponent - decimals)


def rounding_tolerance(f, inputs, input_texts) -> float:
    """First-order worst case |df| when each input is off by half a unit of its printed digit."""
    x = np.asarray(inputs, dtype=float)
    h = np.array([half_unit(t) for t in input_texts])
    total = 0.0
    for i in range(x.size):
        step = np.zeros_like(x)
        step[i] = h[i]
        total += abs(f(x + step) - f(x - step)) / 2.0
    return float(total)


def printed_literals(toml_text: str) -> dict[str, str]:
    """'section.key' -> the number exactly as written (keeps trailing zeros that TOML drops)."""
    out, section = {}, ""
    for line in toml_text.splitlines():
        line = line.split("#")[0].strip()
        if m := re.match(r"^\[(.+)\]$", line):
            section = m.group(1).strip()
        elif m := re.match(r"^(\w+)\s*=\s*(.+)$", line):
            out[f"{section}.{m.group(1)}"] = m.group(2).strip()
    return out


@dataclass
class Row:
    section: str          # "published data" or "synthetic data"
    step: str
    quantity: str
    unit: str
    published: float | None
    graindem: float | None
    tolerance: float | None
    basis: str
    reproduces: bool | None   # None: cannot be checked from what was published
    note: str = ""

    def as_dict(self):
        return asdict(self)


def compare(section, step, quantity, published, value, unit="", *, basis="fit", printed=None,
            tolerance=None, note="", bound=None) -> Row:
    """Build a row. printed: the published figure as printed (for its rounding unit).

    tolerance overrides the rule's tolerance (used for propagated rounding); bound "<" means
    the paper printed only an upper bound such as "P < 0.0001".
    """
    if value is None or published is None:
        return Row(section, step, quantity, unit, published, value, None, basis, None, note)
    hu = half_unit(printed if printed is not None else repr(published))
    if tolerance is None:
        tolerance = max(hu, FIT_REL_TOL * abs(published)) if basis == "fit" else hu
    elif basis == "arithmetic":
        tolerance = tolerance + hu
    # the 1e-9 keeps a difference of exactly the tolerance (0.325 printed as 0.32) from failing on float noise
    ok = value < published if bound == "<" else abs(value - published) <= tolerance * (1 + 1e-9)
    return Row(section, step, quantity, unit, float(published), float(value), float(tolerance), basis, bool(ok), note)
