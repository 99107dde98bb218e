"""graindem: DEM engine and calibration toolkit for agricultural grains."""
from graindem._core import __version__

__all__ = ["__version__"]
