"""graindem: DEM engine and calibration toolkit for agricultural grains (Tavares breakage model).

SI units throughout. `Simulation` runs the Rust core; `graindem.tavares` and
`graindem.calibrate` hold the model equations and the fits.
"""
from graindem._core import __version__
from graindem.clump import Clump, EllipsoidFit
from graindem.materials import Material, Tavares
from graindem.simulation import Simulation, SimulationError, Wall

__all__ = ["__version__", "Clump", "EllipsoidFit", "Material", "Tavares", "Simulation", "SimulationError", "Wall"]
