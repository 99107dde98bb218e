"""Rigid multi-sphere grains and their construction from grain dimensions."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from graindem import _core


@dataclass(frozen=True)
class EllipsoidFit:
    """How well a clump approximates its target ellipsoid (relative errors, signed)."""

    volume_error: float
    length_error: float
    width_error: float
    thickness_error: float


class Clump:
    """Overlapping spheres (x, y, z, r) in the clump's own frame, metres.

    Mass properties are those of the union of the spheres (overlaps counted once), per unit
    density; `resolution` sets the quadrature grid (400: ~1e-5 relative accuracy).
    """

    def __init__(self, spheres, resolution: int = 400):
        arr = np.array(spheres, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 4 or len(arr) == 0:
            raise ValueError(f"Clump.spheres must be a non-empty list of (x, y, z, r); got shape {arr.shape}")
        if not np.all(arr[:, 3] > 0):
            bad = int(np.argmin(arr[:, 3]))
            raise ValueError(f"Clump.spheres[{bad}] radius = {arr[bad, 3]} m must be > 0")
        # A clump's shape is fixed: its mass properties are computed once and reused by every
        # body made from it, so the spheres are a read-only copy.
        arr.setflags(write=False)
        self._spheres = arr
        self._resolution = int(resolution)
        self.fit: EllipsoidFit | None = None

    @property
    def spheres(self) -> np.ndarray:
        return self._spheres

    @property
    def resolution(self) -> int:
        return self._resolution

    @cached_property
    def _props(self) -> dict:
        return _core.clump_mass_properties([tuple(s) for s in self.spheres], self.resolution)

    @property
    def volume(self) -> float:
        """Volume of the union of the spheres, m³."""
        return self._props["volume"]

    @property
    def center_of_mass(self) -> np.ndarray:
        return np.array(self._props["center_of_mass"])

    @property
    def inertia(self) -> np.ndarray:
        """Inertia tensor about the centre of mass per unit density (m⁵), clump frame."""
        return np.array(self._props["inertia"])

    @property
    def principal_moments(self) -> np.ndarray:
        return np.array(self._props["principal_moments"])

    @property
    def equivalent_diameter(self) -> float:
        """Diameter of the sphere of equal volume, m."""
        return (6.0 * self.volume / math.pi) ** (1.0 / 3.0)

    def extent(self) -> np.ndarray:
        """Size of the bounding box along x, y, z (m)."""
        s = self.spheres
        return (s[:, :3] + s[:, 3:]).max(axis=0) - (s[:, :3] - s[:, 3:]).min(axis=0)

    @classmethod
    def ellipsoid(cls, length: float, width: float, thickness: float, n: int = 5, resolution: int = 400) -> "Clump":
        """N spheres on the long (x) axis approximating an ellipsoid of the given full axes (m).

        Sphere i sits at x_i on [−p, p] with radius s·√(w·t)/2·√(1 − (x_i/a)²) (a = length/2),
        the elliptic profile of the grain's mean half-width. The end spheres touch the tips
        (p + r_end = a), so the length is exact, and s is solved so the union has the
        ellipsoid's volume; width and thickness then come out as close as a body of revolution
        allows (both equal 2·max r). `fit` holds the signed relative errors.
        """
        for name, v in (("length", length), ("width", width), ("thickness", thickness)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"Clump.ellipsoid {name} = {v} m must be a positive length")
        if not (isinstance(n, int) and 1 <= n <= 50):
            raise ValueError(f"Clump.ellipsoid n = {n} must be an integer in [1, 50]")
        if not (length >= width >= thickness):
            raise ValueError(
                f"Clump.ellipsoid expects length >= width >= thickness; got {length}, {width}, {thickness} m"
            )
        a = 0.5 * length
        target = math.pi / 6.0 * length * width * thickness
        r_mean = 0.5 * math.sqrt(width * thickness)
        if n == 1:
            c = cls([(0.0, 0.0, 0.0, (3.0 * target / (4.0 * math.pi)) ** (1.0 / 3.0))], resolution)
            c.fit = _fit_errors(c, length, width, thickness, target)
            return c

        def spheres_for(s: float) -> np.ndarray:
            # End position p from p + r_end(p) = a, with r_end = s·r_mean·√(1 − (p/a)²).
            # p = a is a spurious root (a sphere of radius 0 at the tip); bracket below it.
            p = _bracketed_root(lambda p: p + s * r_mean * math.sqrt(max(0.0, 1 - (p / a) ** 2)) - a, 0.0, a * (1 - 1e-10))
            x = np.linspace(-p, p, n)
            r = s * r_mean * np.sqrt(np.clip(1 - (x / a) ** 2, 0.0, None))
            return np.column_stack([x, np.zeros(n), np.zeros(n), r])

        def volume_gap(s: float) -> float:
            return cls(spheres_for(s), 200).volume - target

        # s·r_mean < a keeps the end spheres inside the length (root bracket above exists).
        s = _bracketed_root(volume_gap, 0.3, 0.999 * a / r_mean, xtol=1e-6)
        c = cls(spheres_for(s), resolution)
        c.fit = _fit_errors(c, length, width, thickness, target)
        return c


def _bracketed_root(f, lo: float, hi: float, xtol: float = 1e-15) -> float:
    """Root of f in [lo, hi], where f changes sign: regula falsi with the Illinois correction
    (superlinear, ~10 evaluations of the clump volume), bisection where a step would leave the
    bracket. Here rather than scipy's brentq, so a simulation with clumps does not load scipy
    (~50 MB of resident memory)."""
    f_lo, f_hi = f(lo), f(hi)
    if f_lo == 0.0:
        return lo
    if f_hi == 0.0:
        return hi
    if (f_lo > 0) == (f_hi > 0):
        raise ValueError(f"no sign change of the fit residual on [{lo}, {hi}]: {f_lo}, {f_hi}")
    x_prev, last = math.inf, 0
    for _ in range(200):
        x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        f_x = f(x)
        if f_x == 0.0 or abs(x - x_prev) <= xtol or hi - lo <= xtol:
            return x
        x_prev = x
        if (f_x > 0) == (f_hi > 0):
            hi, f_hi = x, f_x
            f_lo = 0.5 * f_lo if last == 1 else f_lo  # the same end twice: halve the other's weight
            last = 1
        else:
            lo, f_lo = x, f_x
            f_hi = 0.5 * f_hi if last == -1 else f_hi
            last = -1
    return 0.5 * (lo + hi)


def _fit_errors(c: Clump, length: float, width: float, thickness: float, target: float) -> EllipsoidFit:
    ext = c.extent()
    return EllipsoidFit(
        volume_error=c.volume / target - 1.0,
        length_error=ext[0] / length - 1.0,
        width_error=ext[1] / width - 1.0,
        thickness_error=ext[2] / thickness - 1.0,
    )
