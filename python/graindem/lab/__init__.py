"""Reduce physical lab measurements to DEM parameters.

The submodules load when first named (`graindem.lab.friction`, `from graindem.lab import size`):
every config reader needs `graindem.lab.units`, and importing it must not bring in pandas and
SciPy with the other submodules (100 MB more in a process that only runs the engine).
"""
import importlib

_SUBMODULES = ("compression", "drop_weight", "friction", "readers", "repose_image", "restitution", "rolling",
               "size", "stats", "units")
# Names kept at the package level, and the submodule each comes from.
_NAMES = {"Column": "readers", "LabDataError": "readers", "read_table": "readers",
          "UnitError": "units", "parse_quantity": "units"}

__all__ = [m for m in _SUBMODULES if m != "stats"] + list(_NAMES)


def __getattr__(name: str):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_SUBMODULES) | set(_NAMES))
