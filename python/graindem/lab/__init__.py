"""Reduce physical lab measurements to DEM parameters."""
from graindem.lab import compression, drop_weight, friction, readers, repose_image, restitution, rolling, size, units
from graindem.lab.readers import Column, LabDataError, read_table
from graindem.lab.units import UnitError, parse_quantity

__all__ = ["compression", "drop_weight", "friction", "readers", "repose_image", "restitution", "rolling", "size",
           "units", "Column", "LabDataError", "read_table", "UnitError", "parse_quantity"]
