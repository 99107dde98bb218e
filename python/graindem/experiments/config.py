"""Experiment configs: TOML (or a dict) with quantities like "6.35 mm", checked field by field.

Each experiment declares a schema, {name: Field}, per section; `read_section` turns a section
into SI floats (or ints, booleans, choices, paths) and refuses unknown names, missing values and
values out of range with a message naming the field, the value and what is allowed.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from graindem.lab.units import UnitError, parse_quantity, unit_factor

__all__ = ["REQUIRED", "Field", "load_config", "read_section", "quick_scale"]

REQUIRED = object()
_SOURCE_KEY = "_source"   # where a config read from a file came from (paths are relative to it)


@dataclass(frozen=True)
class Field:
    """One config value. kind: "number", "integer", "boolean", "choice", "path" or "text".

    min/max are in SI; `unit` is the unit a bare number is read in and errors are written in.
    """

    kind: str = "number"
    dimension: str = "dimensionless"
    unit: str | None = None
    min: float = -math.inf
    max: float = math.inf
    min_exclusive: bool = False
    default: object = REQUIRED
    choices: tuple = ()
    help: str = ""

    def allowed(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "boolean":
            return "true or false"
        if self.kind in ("path", "text"):
            return "a string"
        scale = unit_factor(self.unit, self.dimension) if self.unit else 1.0
        unit = f" {self.unit}" if self.unit else ""
        lo = "(" if self.min_exclusive else "["
        return f"{lo}{self.min / scale:g}, {self.max / scale:g}]{unit}"


def load_config(source) -> dict:
    """A deep copy of a config dict, or a TOML file read into one (its path kept for relative paths)."""
    if isinstance(source, dict):
        return copy.deepcopy(source)
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    data[_SOURCE_KEY] = str(path.resolve())
    return data


def base_dir(config: dict) -> Path:
    """Folder relative paths in the config are taken from (the TOML file's, else the working one)."""
    src = config.get(_SOURCE_KEY)
    return Path(src).parent if src else Path.cwd()


def _number(where: str, field: Field, value) -> float:
    try:
        x = parse_quantity(value, field.dimension, field.unit, field=where)
    except UnitError as exc:
        raise ValueError(f"{exc}; allowed: {field.allowed()}") from None
    below = x <= field.min if field.min_exclusive else x < field.min
    if math.isnan(x) or below or x > field.max:
        raise ValueError(f"{where} = {value!r} is out of range; allowed: {field.allowed()}")
    return x


def _value(where: str, field: Field, value, config: dict):
    if field.kind == "number":
        return _number(where, field, value)
    if field.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} = {value!r} must be an integer; allowed: {field.allowed()}")
        return int(_number(where, field, value))
    if field.kind == "boolean":
        if not isinstance(value, bool):
            raise ValueError(f"{where} = {value!r} must be true or false")
        return value
    if field.kind == "choice":
        if value not in field.choices:
            raise ValueError(f"{where} = {value!r} is not allowed; allowed: {field.allowed()}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"{where} = {value!r} must be a string")
    if field.kind == "path":
        path = Path(value)
        return path if path.is_absolute() else base_dir(config) / path
    return value


def read_section(config: dict, section: str, schema: dict[str, Field]) -> dict:
    """Values of config[section] (dotted for nested tables, "contact.wheat_wall") in SI, defaults filled."""
    raw = config
    for part in section.split("."):
        raw = raw.get(part, {}) if isinstance(raw, dict) else None
    if not isinstance(raw, dict):
        raise ValueError(f"[{section}] must be a table")
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise ValueError(f"[{section}] has unknown field(s) {', '.join(unknown)}; allowed: {', '.join(schema)}")
    out = {}
    for name, field in schema.items():
        where = f"{section}.{name}"
        if name in raw:
            out[name] = _value(where, field, raw[name], config)
        elif field.default is REQUIRED:
            raise ValueError(f"{where} is missing; allowed: {field.allowed()}")
        else:
            out[name] = field.default
    return out


def quick_scale(config: dict, default: float) -> float:
    """The "quick" key: absent/false -> 1 (full run), true -> `default`, a number in (0, 1] -> itself."""
    q = config.get("quick", False)
    if q is False:
        return 1.0
    if q is True:
        return default
    if isinstance(q, (int, float)) and 0 < q <= 1:
        return float(q)
    raise ValueError(f"quick = {q!r}: allowed true, false or a scale in (0, 1]")


def known_sections(config: dict, allowed: set[str]) -> None:
    """Refuse top-level tables or keys an experiment does not read (typos would be silently ignored)."""
    extra = sorted(k for k in config if k not in allowed and k not in (_SOURCE_KEY, "quick"))
    if extra:
        raise ValueError(f"unknown config section(s) {', '.join(extra)}; allowed: {', '.join(sorted(allowed))}, quick")
