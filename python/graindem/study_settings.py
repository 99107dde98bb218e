"""The scalar settings of a study file: for each, its [section] key, kind, range and default.

The stages of `graindem study` read their settings through this table, and the study checks
every setting of the stages an invocation runs against it before the first one starts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from graindem.experiments.config import REQUIRED
from graindem.experiments.physics import TAVARES_FIELDS

__all__ = ["SETTINGS", "Setting"]


@dataclass(frozen=True)
class Setting:
    """[section] key: an int, float or str; a number lies in [low, high] (an open end where
    open_low / open_high). Required unless it has a default; `word` is a string allowed in
    place of the number ([doe] target = "lab")."""

    section: str
    key: str
    kind: type = float
    low: float = -math.inf
    high: float = math.inf
    default: object = REQUIRED
    open_low: bool = False
    open_high: bool = False
    word: str | None = None

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}"

    def allowed(self) -> str:
        if self.kind is str:
            return "a string"
        span = f"{'(' if self.open_low else '['}{self.low:g}, {self.high:g}{')' if self.open_high else ']'}"
        return (f"{self.word!r} or " if self.word is not None else "") + f"{self.kind.__name__} in {span}"

    def read(self, path, table: dict):
        """Its value in `table` (the config's [section]), or its default where it is absent."""
        if self.key not in table:
            if self.default is REQUIRED:
                raise ValueError(f"{path}: [{self.section}] {self.key} is missing; allowed: {self.allowed()}")
            return self.default
        value = table[self.key]
        if self.word is not None and value == self.word:
            return value
        if not self._allows(value):
            raise ValueError(f"{path}: [{self.section}] {self.key} = {value!r}; allowed: {self.allowed()}")
        return self.kind(value)

    def _allows(self, value) -> bool:
        if self.kind is str:
            return isinstance(value, str)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        # written as positive tests, so that a NaN fails them
        above = value > self.low if self.open_low else value >= self.low
        below = value < self.high if self.open_high else value <= self.high
        return above and below and (self.kind is float or float(value).is_integer())


def _engine(section: str, key: str, field) -> Setting:
    """A setting the study hands on to the engine as it is: the engine's range and default, so
    that no value the study takes is refused by the runs that get it."""
    return Setting(section, key, float, field.min, field.max, field.default, open_low=field.min_exclusive)


SETTINGS = {s.name: s for s in (
    Setting("study", "seed", int),
    Setting("study", "lab", str, default="."),
    Setting("study", "out", str, default="out/study"),
    Setting("study", "name", str, default=None),
    Setting("doe", "center", int, 1, 50),
    Setting("doe", "target", float, 0, 90, default="lab", open_low=True, open_high=True, word="lab"),
    Setting("doe", "confidence", float, 0, 1, default=0.95, open_low=True, open_high=True),
    Setting("doe", "solution_digits", int, 1, 15, default=4),
    Setting("verification", "replicates", int, 1, 100),
    Setting("verification", "seed_offset", int, 0),
    _engine("tavares", "a", TAVARES_FIELDS["a"]),
    _engine("tavares", "b", TAVARES_FIELDS["b"]),
    Setting("tavares", "t10_source", str, default=""),
    Setting("compression", "replicates", int, 1, 100),
    Setting("compression", "experimental_grain", str, default="median"),
    Setting("mill", "replicates", int, 1, 100),
)}
