"""Read lab tables from CSV or Excel (.xlsx) with validation.

Headers carry units in brackets ("force [N]", "displacement [mm]"); values come back in SI.
Leading lines (CSV) or rows (xlsx) whose first cell starts with "#" are comments.
Every error names the file, the row (as the file numbers it: CSV line, Excel row),
the column, the value and what is allowed.
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from graindem.lab.units import UnitError, unit_factor

__all__ = ["Column", "LabDataError", "read_table", "comment_lines"]

_HEADER = re.compile(r"^\s*(.*?)\s*(?:[\[(]\s*(.*?)\s*[\])])?\s*$")
_TRUE = {"1", "true", "yes", "y", "valid"}
_FALSE = {"0", "false", "no", "n", "invalid"}


class LabDataError(ValueError):
    """Bad lab input, located by file, row and column."""

    def __init__(self, file, message, row=None, column=None, value=None, allowed=None):
        self.file, self.row, self.column, self.value, self.allowed = file, row, column, value, allowed
        where = f"{file}"
        if row is not None:
            where += f", row {row}"
        if column is not None:
            where += f", column {column!r}"
        text = f"{where}: {message}"
        if value is not None:
            text += f" (value {value!r})"
        if allowed is not None:
            text += f"; allowed: {allowed}"
        super().__init__(text)


@dataclass(frozen=True)
class Column:
    """One expected column: kind is "number", "integer", "boolean" or "text".

    default_unit is the unit of a header without one and the unit min/max are written in.
    """

    name: str
    kind: str = "number"
    dimension: str = "dimensionless"
    default_unit: str | None = None
    min: float = -math.inf
    max: float = math.inf
    min_exclusive: bool = False

    def allowed(self) -> str:
        if self.kind == "boolean":
            return "one of 1/0, true/false, yes/no, valid/invalid"
        if self.kind == "text":
            return "non-empty text"
        lo = "(" if self.min_exclusive else "["
        what = "an integer" if self.kind == "integer" else "a number"
        unit = f" {self.default_unit}" if self.default_unit else ""
        return f"{what} in {lo}{self.min:g}, {self.max:g}]{unit}"


def _raw_rows(path: Path, sheet: str | None):
    """(row_number, cells) for the header and the data rows, comments skipped."""
    if path.suffix.lower() == ".csv":
        with path.open(newline="", encoding="utf-8-sig") as fh:
            rows = [(i + 1, r) for i, r in enumerate(csv.reader(fh))]
    elif path.suffix.lower() in (".xlsx", ".xlsm"):
        from openpyxl import load_workbook

        wb = load_workbook(path, read_only=True, data_only=True)
        if sheet is not None and sheet not in wb.sheetnames:
            raise LabDataError(path, f"no sheet {sheet!r}", allowed=f"one of {wb.sheetnames}")
        ws = wb[sheet] if sheet is not None else wb.worksheets[0]
        rows = [(i + 1, ["" if c is None else c for c in r]) for i, r in enumerate(ws.iter_rows(values_only=True))]
        wb.close()
    else:
        raise LabDataError(path, "unsupported file type", value=path.suffix, allowed=".csv or .xlsx")
    rows = [(n, r) for n, r in rows if any(str(c).strip() for c in r)]
    while rows and str(rows[0][1][0]).lstrip().startswith("#"):
        rows.pop(0)
    if not rows:
        raise LabDataError(path, "no header row found")
    return rows[0], rows[1:]


def comment_lines(path) -> list[str]:
    """The leading '#' comment lines of a CSV file (provenance notes such as 'SYNTHETIC')."""
    out = []
    with Path(path).open(encoding="utf-8-sig") as fh:
        for line in fh:
            if not line.lstrip().startswith("#"):
                break
            out.append(line.strip().lstrip("#").strip())
    return out


def _convert(cell, col: Column, factor: float, range_factor: float, path: Path, row: int):
    """One cell to SI; the range is checked in the column's default unit."""
    def fail(message):
        return LabDataError(path, message, row=row, column=col.name, value=cell, allowed=col.allowed())

    text = str(cell).strip()
    if col.kind == "text":
        if not text:
            raise fail("empty cell")
        return text
    if col.kind == "boolean":
        if text.lower() in _TRUE:
            return True
        if text.lower() in _FALSE:
            return False
        raise fail("not a yes/no value")
    try:
        number = float(text) if isinstance(cell, str) else float(cell)
    except ValueError:
        raise fail("not a number") from None
    in_range_unit = number * factor / range_factor
    above_min = in_range_unit > col.min if col.min_exclusive else in_range_unit >= col.min
    if not (math.isfinite(number) and above_min and in_range_unit <= col.max):
        raise fail("out of range")
    if col.kind == "integer":
        if not number.is_integer():
            raise fail("not an integer")
        return int(number)
    return number * factor


def read_table(path, columns: list[Column], sheet: str | None = None) -> pd.DataFrame:
    """Read and validate a lab table; returns SI values indexed by the file's row numbers."""
    path = Path(path)
    if not path.is_file():
        raise LabDataError(path, "file not found")
    (header_row, header), body = _raw_rows(path, sheet)
    parsed = {}
    for j, cell in enumerate(header):
        name, unit = _HEADER.match(str(cell)).groups()
        if name:
            parsed[name] = (j, unit)
    out, factors, range_factors = {}, {}, {}
    for col in columns:
        if col.name not in parsed:
            raise LabDataError(path, f"missing column {col.name!r}", row=header_row,
                               allowed=f"columns found: {list(parsed)}")
        j, unit = parsed[col.name]
        unit = unit or col.default_unit or ""
        if col.kind == "number" and col.dimension != "dimensionless" and not unit:
            raise LabDataError(path, f"column {col.name!r} has no unit in its header", row=header_row,
                               allowed=f"a header like '{col.name} [unit]' with a {col.dimension} unit")
        try:
            numeric = col.kind == "number"
            factors[col.name] = unit_factor(unit, col.dimension) if numeric else 1.0
            range_factors[col.name] = unit_factor(col.default_unit or "", col.dimension) if numeric else 1.0
        except UnitError as exc:
            raise LabDataError(path, str(exc), row=header_row, column=col.name) from None
        out[col.name] = j
    data = {c.name: [] for c in columns}
    for row_number, cells in body:
        for col in columns:
            j = out[col.name]
            cell = cells[j] if j < len(cells) else ""
            data[col.name].append(_convert(cell, col, factors[col.name], range_factors[col.name], path, row_number))
    if not body:
        raise LabDataError(path, "no data rows")
    frame = pd.DataFrame(data, index=pd.Index([r for r, _ in body], name="row"))
    frame.attrs["source"] = str(path)
    return frame
