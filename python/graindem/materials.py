"""Materials and the Tavares breakage parameters attached to them (SI units)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class Tavares:
    """Tavares (UFRJ) breakage parameters (paper Table 7).

    e_inf: E∞, J/kg · d0: m · phi: size-effect exponent · sigma: log-normal spread ·
    gamma: damage coefficient · a, b: t10 parameters (a as a fraction, 0.50 = 50 %) ·
    e_max_ratio: Emax/E50 (inf = untruncated) · d_min: m, fragments below leave as fines ·
    e_min: J/kg, smaller stressing events are ignored · shear_fraction: share of tangential
    work counted · kp_over_ks: stiffness ratio of the grain to the material e_inf was measured against ·
    t10_max: cap on t10 (fraction; the paper's "Max t10" of 4.97 % is 0.0497; inf = none).
    """

    e_inf: float
    d0: float
    phi: float
    sigma: float
    gamma: float = 5.0
    a: float = 0.5
    b: float = 0.1808
    e_max_ratio: float = math.inf
    d_min: float = 0.3e-3
    e_min: float = 1e-4
    shear_fraction: float = 0.0
    kp_over_ks: float = 0.0
    t10_max: float = math.inf

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Material:
    """An elastic solid: density kg/m³, shear modulus Pa, Poisson ratio; optionally breakable.

    A near-rigid wall is a material with a very large shear modulus (up to 1e15 Pa is accepted).
    """

    name: str
    density: float
    shear_modulus: float
    poisson: float
    breakage: Tavares | None = field(default=None)

    @property
    def young(self) -> float:
        """Young's modulus Y = 2G(1 + ν), Pa."""
        return 2.0 * self.shear_modulus * (1.0 + self.poisson)

    def rayleigh_time(self, radius: float) -> float:
        """T_R = πR√(ρ/G)/(0.1631ν + 0.8766), s."""
        return math.pi * radius * math.sqrt(self.density / self.shear_modulus) / (0.1631 * self.poisson + 0.8766)
