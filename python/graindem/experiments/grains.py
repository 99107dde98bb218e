"""Wheat grains as multi-sphere clumps, from length × width × thickness.

A grain is `Clump.ellipsoid(L, W, T, n)`: n spheres on the long axis whose union has the
ellipsoid's volume and exact length; being a body of revolution it has width = thickness =
√(W·T)-ish, so for the paper's mean grain (6.35 × 3.50 × 2.83 mm, n = 5) the width comes out
11 % narrow and the thickness 10 % thick at 0.003 % volume error. Each grain's errors are
kept (`Grain.fit`) and summarised in the results.

Sizes are either all alike or sampled from the paper's four size classes (Table 6): a class
by its share of the batch, then L, W, T from normals with the class SDs, truncated at 2 SD.
Table 6 prints W < T for three classes; the two cross dimensions are sorted so W ≥ T.
Sampled dimensions are rounded to 0.01 mm so clumps can be reused (≤ 0.2 % of a dimension).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import graindem as gd
from graindem.experiments.config import Field, read_section

__all__ = ["PAPER_SIZE_CLASSES", "GRAIN_FIELDS", "Grain", "GrainFactory", "random_orientations",
           "rotation_matrix"]

# Table 6: (length, SD, width, SD, thickness, SD) in mm and the share of the batch (12, 22, 26, 20 of 80)
PAPER_SIZE_CLASSES = (
    (5.6, 0.2, 3.18, 0.05, 2.79, 0.05, 0.15),
    (6.0, 0.2, 3.06, 0.05, 3.49, 0.05, 0.28),
    (6.4, 0.2, 3.21, 0.05, 3.78, 0.05, 0.32),
    (6.8, 0.2, 3.32, 0.05, 3.86, 0.05, 0.25),
)

GRAIN_FIELDS = {
    "shape": Field(kind="choice", choices=("wheat", "sphere"), default="wheat"),
    "sizes": Field(kind="choice", choices=("alike", "table6"), default="alike",
                   help="all grains alike, or sampled from the paper's Table 6 classes"),
    "length": Field(dimension="length", unit="mm", min=0.1e-3, max=50e-3, default=6.35e-3),
    "width": Field(dimension="length", unit="mm", min=0.1e-3, max=50e-3, default=3.50e-3),
    "thickness": Field(dimension="length", unit="mm", min=0.1e-3, max=50e-3, default=2.83e-3),
    "diameter": Field(dimension="length", unit="mm", min=0.1e-3, max=50e-3, default=4.0e-3,
                      help="sphere diameter when shape = 'sphere'"),
    "spheres_per_grain": Field(kind="integer", min=1, max=15, default=5),
}


@dataclass(frozen=True)
class Grain:
    clump: gd.Clump | None      # None: a plain sphere of `radius`
    radius: float               # sphere radius, or the half-length (bounding sphere) of a clump
    volume: float
    half_thickness: float       # half its extent across the long axis (resting height on a plate)

    @property
    def fit(self):
        return None if self.clump is None else self.clump.fit

    def spheres_at(self, center, orientation) -> np.ndarray:
        """World (x, y, z, r) of its spheres at `center` and unit quaternion (w, x, y, z). The
        ellipsoid clumps are symmetric about their centre of mass, so body frame = clump frame."""
        if self.clump is None:
            return np.array([[*center, self.radius]])
        local = self.clump.spheres
        return np.column_stack([np.asarray(center) + local[:, :3] @ rotation_matrix(orientation).T, local[:, 3]])

    def add(self, sim: gd.Simulation, center, material: gd.Material, orientation=(1.0, 0.0, 0.0, 0.0)) -> int:
        if self.clump is None:
            return sim.add_sphere(center=center, radius=self.radius, material=material)
        return sim.add_clump(self.clump, center=center, orientation=orientation, material=material)


def rotation_matrix(q) -> np.ndarray:
    """The rotation of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def random_orientations(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniformly distributed unit quaternions (w, x, y, z), Shoemake's method."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    return np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                            b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])


class GrainFactory:
    """Grains of the [grains] section: `next(rng)` gives one, alike or sampled."""

    def __init__(self, config: dict):
        self.cfg = read_section(config, "grains", GRAIN_FIELDS)
        c = self.cfg
        if c["shape"] == "wheat" and not c["length"] >= c["width"] >= c["thickness"]:
            raise ValueError(f"grains: length >= width >= thickness is required; got {c['length'] * 1e3:g}, "
                             f"{c['width'] * 1e3:g}, {c['thickness'] * 1e3:g} mm")
        if c["shape"] == "sphere" and c["sizes"] != "alike":
            raise ValueError("grains.sizes = 'table6' needs grains.shape = 'wheat'")
        self._cache: dict[tuple, Grain] = {}
        self.made: list[Grain] = []

    def _wheat(self, length: float, width: float, thickness: float) -> Grain:
        key = tuple(round(x * 1e5) for x in (length, width, thickness))
        if key not in self._cache:
            clump = gd.Clump.ellipsoid(*(k * 1e-5 for k in key), n=self.cfg["spheres_per_grain"])
            self._cache[key] = Grain(clump, 0.5 * float(clump.extent()[0]), clump.volume,
                                     float(clump.spheres[:, 3].max()))
        return self._cache[key]

    def next(self, rng: np.random.Generator) -> Grain:
        c = self.cfg
        if c["shape"] == "sphere":
            r = 0.5 * c["diameter"]
            grain = Grain(None, r, 4.0 / 3.0 * math.pi * r**3, r)
        elif c["sizes"] == "alike":
            grain = self._wheat(c["length"], c["width"], c["thickness"])
        else:
            weights = np.array([k[6] for k in PAPER_SIZE_CLASSES])
            k = PAPER_SIZE_CLASSES[rng.choice(len(weights), p=weights / weights.sum())]
            dims = [m + s * float(np.clip(rng.standard_normal(), -2.0, 2.0))
                    for m, s in ((k[0], k[1]), (k[2], k[3]), (k[4], k[5]))]
            length, width, thickness = dims[0] * 1e-3, max(dims[1:]) * 1e-3, min(dims[1:]) * 1e-3
            grain = self._wheat(length, width, thickness)
        self.made.append(grain)
        return grain

    def max_length(self) -> float:
        """The longest grain this factory can make (m): Table 6 samples are truncated at 2 SD."""
        c = self.cfg
        if c["shape"] == "sphere":
            return c["diameter"]
        if c["sizes"] == "alike":
            return c["length"]
        return 1e-3 * max(k[0] + 2.0 * k[1] for k in PAPER_SIZE_CLASSES)

    def fit_summary(self) -> dict | None:
        """Mean and worst signed relative errors of volume and extents over the grains made."""
        fits = [g.fit for g in self.made if g.fit is not None]
        if not fits:
            return None
        out = {}
        for name in ("volume_error", "length_error", "width_error", "thickness_error"):
            v = np.array([getattr(f, name) for f in fits], dtype=float)
            out[name] = {"mean": float(v.mean()), "worst": float(v[np.argmax(np.abs(v))])}
        return out
