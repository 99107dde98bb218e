"""Materials and contact laws of an experiment from the config ([wheat], [wall], [contact.*])."""
from __future__ import annotations

import math
from dataclasses import dataclass

import graindem as gd
from graindem.experiments.config import Field, read_section

__all__ = ["SECTIONS", "TAVARES_FIELDS", "Physics", "read_physics"]

SECTIONS = {"wheat", "wall", "contact"}

_SOLID = {
    "density": Field(dimension="density", unit="kg/m^3", min=1.0, max=30000.0, min_exclusive=True),
    "shear_modulus": Field(dimension="pressure", unit="Pa", min=1e3, max=1e15),
    "poisson": Field(min=-0.99, max=0.49),
    "breakage": Field(kind="boolean", default=False, help="Tavares breakage from [wheat.tavares]"),
}
TAVARES_FIELDS = {
    "e_inf": Field(dimension="specific_energy", unit="J/kg", min=0.0, max=1e7),
    "d0": Field(dimension="length", unit="mm", min=0.0, max=1.0),
    "phi": Field(min=0.0, max=50.0),
    "sigma": Field(min=0.0, max=5.0, min_exclusive=True),
    "gamma": Field(min=0.0, max=100.0, default=5.0),
    "a": Field(min=0.0, max=1.0, min_exclusive=True, default=0.5),
    "b": Field(min=0.0, max=100.0, min_exclusive=True, default=0.1808),
    "e_max_ratio": Field(min=1.0, max=math.inf, default=math.inf),
    "d_min": Field(dimension="length", unit="mm", min=0.0, max=0.05, default=0.3e-3),
    "e_min": Field(dimension="specific_energy", unit="J/kg", min=0.0, max=1e6, default=1e-4),
    "shear_fraction": Field(min=0.0, max=1.0, default=0.0),
    "kp_over_ks": Field(min=0.0, max=1e3, default=0.0),
}
_CONTACT = {
    "restitution": Field(min=0.01, max=1.0),
    "friction": Field(min=0.0, max=10.0),
    "rolling_friction": Field(min=0.0, max=10.0, default=0.0),
    "rolling_model": Field(kind="choice", choices=("cdt", "epsd"), default="cdt"),
}


@dataclass(frozen=True)
class Physics:
    wheat: gd.Material
    wall: gd.Material
    wheat_wheat: dict
    wheat_wall: dict

    def apply(self, sim: gd.Simulation) -> None:
        sim.set_interaction(self.wheat, self.wheat, **self.wheat_wheat)
        sim.set_interaction(self.wheat, self.wall, **self.wheat_wall)


def read_physics(config: dict) -> Physics:
    """[wheat] and [wall] solids, [wheat.tavares] if breakage is on, [contact.wheat_wheat] and
    [contact.wheat_wall]. The wall material serves every wall (plate, boxes, indenter)."""
    wheat_cfg = {k: v for k, v in config.get("wheat", {}).items() if k != "tavares"}
    wheat = read_section({"wheat": wheat_cfg}, "wheat", _SOLID)
    wall = read_section(config, "wall", {k: f for k, f in _SOLID.items() if k != "breakage"})
    breakage = None
    if wheat["breakage"]:
        breakage = gd.Tavares(**read_section(config, "wheat.tavares", TAVARES_FIELDS))
    contacts = config.get("contact", {})
    unknown = sorted(set(contacts) - {"wheat_wheat", "wheat_wall"})
    if unknown:
        raise ValueError(f"[contact] has unknown table(s) {', '.join(unknown)}; allowed: wheat_wheat, wheat_wall")
    return Physics(
        wheat=gd.Material("wheat", wheat["density"], wheat["shear_modulus"], wheat["poisson"], breakage),
        wall=gd.Material("wall", wall["density"], wall["shear_modulus"], wall["poisson"]),
        wheat_wheat=read_section(config, "contact.wheat_wheat", _CONTACT),
        wheat_wall=read_section(config, "contact.wheat_wall", _CONTACT),
    )
