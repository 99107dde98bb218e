"""The public simulation API over the compiled core (`graindem._core`)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from graindem import _core
from graindem.clump import Clump
from graindem.materials import Material
from graindem.progress import Progress

SimulationError = _core.SimulationError


def _array(native: bytearray) -> np.ndarray:
    """A writable float64 array of the core's per-body values, on the bytearray they come in
    (the bytes of a native array: no copy)."""
    return np.frombuffer(native, dtype=np.float64)


def _vec3(name: str, v) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} = {v!r} must be three finite numbers")
    return (float(a[0]), float(a[1]), float(a[2]))


class Wall:
    """Handle of a wall: prescribed motion and the load the particles put on it.

    `velocity` (m/s) is a constant translation from now on; `set_velocity_profile` gives a
    piecewise-linear one; `set_rotation(pivot, angular_velocity)` spins it (rad/s) about an axis
    through `pivot`. `force` (N) and `torque` (N m, about `pivot`) are what the particles exert.
    """

    def __init__(self, sim: "Simulation", index: int):
        self._sim = sim
        self.index = index

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self._sim._core.wall_velocity(self.index))

    @velocity.setter
    def velocity(self, v) -> None:
        self._sim._core.wall_set_velocity(self.index, _vec3("Wall.velocity", v))

    def set_velocity_profile(self, knots) -> None:
        """knots: [(time s, (vx, vy, vz)), ...], linear in between, constant outside."""
        self._sim._core.wall_set_velocity_profile(self.index, [(float(t), _vec3("velocity", v)) for t, v in knots])

    @property
    def angular_velocity(self) -> np.ndarray:
        return np.array(self._sim._core.wall_angular_velocity(self.index))

    def set_rotation(self, pivot, angular_velocity) -> None:
        self._sim._core.wall_set_rotation(self.index, _vec3("pivot", pivot), _vec3("angular_velocity", angular_velocity))

    @property
    def pivot(self) -> np.ndarray:
        return np.array(self._sim._core.wall_pivot(self.index))

    @property
    def displacement(self) -> np.ndarray:
        return np.array(self._sim._core.wall_displacement(self.index))

    @property
    def force(self) -> np.ndarray:
        return np.array(self._sim._core.wall_force(self.index))

    @property
    def torque(self) -> np.ndarray:
        return np.array(self._sim._core.wall_torque(self.index))

    @property
    def enabled(self) -> bool:
        return self._sim._core.wall_enabled(self.index)

    def remove(self) -> None:
        """Take the wall out of the run (a baffle pulled out)."""
        self._sim._core.remove_wall(self.index)


class Simulation:
    """A DEM simulation. SI units throughout (m, s, kg, N, Pa).

    `dt` defaults to 20 % of the Rayleigh time of the smallest sphere (10 % once multi-sphere
    clumps are present: their spin under many simultaneous contacts needs it); setting a larger step
    than the Rayleigh time is refused. `threads` (0 = all cores) does not change results: runs
    are bit-identical whatever the thread count.
    """

    def __init__(self, gravity=(0.0, 0.0, -9.81), seed: int = 0, *, _core_sim=None):
        if _core_sim is None:
            if not isinstance(seed, (int, np.integer)):
                raise ValueError(f"seed = {seed!r} must be an integer")
            # Any integer is accepted; it is folded into 64 bits and recorded as given.
            _core_sim = _core.Simulation(_vec3("gravity", gravity), int(seed) % (1 << 64))
            _core_sim.set_metadata("seed", str(int(seed)))
            _core_sim.set_metadata("graindem_version", _core.__version__)
        self._core = _core_sim
        self._materials: dict[str, tuple[Material, int]] = {}
        self.seed = int(seed)

    # -- materials --
    def _material_id(self, m: Material) -> int:
        if not isinstance(m, Material):
            raise ValueError(f"material must be a graindem.Material, got {type(m).__name__}")
        known = self._materials.get(m.name)
        if known is not None:
            if known[0] != m:
                raise ValueError(f"a different material named '{m.name}' is already in this simulation")
            return known[1]
        breakage = m.breakage.as_dict() if m.breakage is not None else None
        mid = self._core.add_material(m.name, float(m.density), float(m.shear_modulus), float(m.poisson), breakage)
        self._materials[m.name] = (m, mid)
        return mid

    def set_interaction(self, a: Material, b: Material, *, restitution: float, friction: float,
                        rolling_friction: float = 0.0, rolling_model: str = "cdt", rolling_damping: float = 0.3) -> None:
        """Contact parameters of a material pair: coefficient of restitution (what a drop test
        measures; the engine returns it exactly for an isolated impact), sliding friction,
        rolling friction and its model: "cdt" (constant torque, EDEM standard) or "epsd"
        (Ai et al. 2011, with `rolling_damping` as fraction of critical). The constant torque's
        lever is each sphere's radius; EPSD's limit uses the pair's effective radius R*, so two
        equal spheres hold half the torque under EPSD at the same μr (on a wall, the same)."""
        self._core.set_interaction(self._material_id(a), self._material_id(b), float(restitution), float(friction),
                                   float(rolling_friction), str(rolling_model), float(rolling_damping))

    # -- particles --
    def add_sphere(self, center, radius: float, material: Material, velocity=(0, 0, 0), angular_velocity=(0, 0, 0)) -> int:
        return self._core.add_sphere(_vec3("center", center), float(radius), self._material_id(material),
                                     _vec3("velocity", velocity), _vec3("angular_velocity", angular_velocity))

    def add_clump(self, clump: Clump, center, orientation=(1, 0, 0, 0), material: Material | None = None,
                  velocity=(0, 0, 0), angular_velocity=(0, 0, 0)) -> int:
        """Add a rigid clump; `center` is the world position of its centre of mass and
        `orientation` the unit quaternion (w, x, y, z) from the clump frame to the world."""
        if material is None:
            raise ValueError("add_clump needs material=")
        q = np.asarray(orientation, dtype=float).reshape(-1)
        if q.shape != (4,):
            raise ValueError(f"orientation = {orientation!r} must be a quaternion (w, x, y, z)")
        return self._core.add_clump([tuple(s) for s in clump.spheres], _vec3("center", center), tuple(map(float, q)),
                                    self._material_id(material), _vec3("velocity", velocity),
                                    _vec3("angular_velocity", angular_velocity), clump._props)

    def set_body_state(self, body_id: int, position=None, velocity=None, angular_velocity=None) -> None:
        conv = lambda n, v: None if v is None else _vec3(n, v)  # noqa: E731
        self._core.set_body_state(int(body_id), conv("position", position), conv("velocity", velocity),
                                  conv("angular_velocity", angular_velocity))

    def remove_bodies(self, ids) -> float:
        """Take the bodies out of the run (product leaving through an outlet); returns their
        total mass (kg). The others keep their state and contact histories; an id not in the run
        is refused (ValueError naming it) and nothing is removed."""
        return self._core.remove_bodies([int(i) for i in np.atleast_1d(ids)])

    # -- walls --
    def add_plane(self, point, normal, material: Material) -> Wall:
        """Infinite one-sided plane; particles stay on the side `normal` points to."""
        return Wall(self, self._core.add_plane(_vec3("point", point), _vec3("normal", normal), self._material_id(material)))

    def add_rectangle(self, corner, edge_a, edge_b, material: Material) -> Wall:
        """Flat rectangle spanned by two perpendicular edge vectors (m) from a corner (m),
        contactable from both sides (a floor beside a slot, a baffle); for other flat shapes use
        add_mesh."""
        return Wall(self, self._core.add_rectangle(_vec3("corner", corner), _vec3("edge_a", edge_a),
                                                   _vec3("edge_b", edge_b), self._material_id(material)))

    def add_box(self, lo, hi, material: Material, open_faces=()) -> Wall:
        """Axis-aligned box holding particles inside; open_faces from "-x","+x","-y","+y","-z","+z".
        Each side ends at the box's edges: a particle out through an open face meets a side only
        at its rim, and boxes stacked open end on open end do not reach into each other."""
        return Wall(self, self._core.add_box(_vec3("lo", lo), _vec3("hi", hi), self._material_id(material), list(open_faces)))

    def add_cylinder(self, base, axis, radius: float, length: float, material: Material, capped: bool = False) -> Wall:
        """Finite cylinder surface (contact from inside or outside), optionally with end discs."""
        return Wall(self, self._core.add_cylinder(_vec3("base", base), _vec3("axis", axis), float(radius), float(length),
                                                  self._material_id(material), bool(capped)))

    def add_mesh(self, vertices, triangles, material: Material) -> Wall:
        """Triangle mesh wall: vertices (n, 3) in m, triangles (m, 3) vertex indices."""
        v = np.asarray(vertices, dtype=float)
        t = np.asarray(triangles, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"vertices must have shape (n, 3); got {v.shape}")
        if t.ndim != 2 or t.shape[1] != 3 or (t.size and t.min() < 0):
            raise ValueError(f"triangles must have shape (m, 3) with non-negative indices; got {t.shape}")
        return Wall(self, self._core.add_mesh([tuple(x) for x in v], [tuple(map(int, x)) for x in t], self._material_id(material)))

    def add_stl(self, path, scale: float, material: Material, require_closed: bool = False) -> Wall:
        """STL wall; STL carries no units, so `scale` converts file units to metres (0.001 for mm).

        Refuses a file whose facet normals disagree with their winding (flipped normals), and a
        closed mesh that is inside out; `require_closed` also refuses meshes with open edges."""
        vertices, triangles, flipped = _core.read_stl(str(path), float(scale))
        if flipped > len(triangles) // 2:
            raise ValueError(f"{path}: {flipped} of {len(triangles)} facets have normals opposite to their vertex winding (flipped normals)")
        open_edges, inconsistent, volume = _core.mesh_check(vertices, triangles)
        if inconsistent:
            raise ValueError(f"{path}: {inconsistent} edges are wound the same way by two facets: inconsistent normals")
        if open_edges == 0 and volume < 0:
            raise ValueError(f"{path}: closed mesh with inward normals (signed volume {volume:.3e} m³)")
        if require_closed and open_edges:
            raise ValueError(f"{path}: mesh is not watertight: {open_edges} open edges")
        return self.add_mesh(vertices, triangles, material)

    # -- running --
    def run(self, steps: int | None = None, duration: float | None = None, progress: bool | None = None,
            callback=None, every: int = 1000) -> int:
        """Advance by `steps` or by `duration` seconds (rounded to whole steps).

        progress: True shows a bar (terminal) or periodic lines (log); callback(sim) is called
        every `every` steps and may return False to stop. Returns the steps done."""
        if (steps is None) == (duration is None):
            raise ValueError("run needs exactly one of steps= or duration=")
        if duration is not None:
            if not (duration >= 0 and math.isfinite(duration)):
                raise ValueError(f"duration = {duration} s must be >= 0")
            if not self.dt > 0:
                raise ValueError("run(duration=...) needs a time step: add particles first (dt defaults to "
                                 "20 % of their Rayleigh time) or set sim.dt")
            steps = int(round(duration / self.dt))
        if int(steps) < 0:
            raise ValueError(f"steps = {steps} must be >= 0")
        steps = int(steps)
        bar = Progress(steps, "steps") if progress else None
        start = self._core.step

        def hook(done: int):
            if bar is not None:
                bar.update(done, f"t = {self.time:.4g} s")
            if callback is not None:
                return callback(self)
            return True

        try:
            self._core.run(steps, hook if (bar or callback) else None, int(every))
        finally:
            if bar is not None:
                bar.close()
        return self._core.step - start

    @property
    def threads(self) -> int:
        return self._core.threads

    @threads.setter
    def threads(self, n: int) -> None:
        if not (isinstance(n, int) and n >= 0):
            raise ValueError(f"threads = {n!r} must be an integer >= 0 (0 = all cores)")
        self._core.threads = n

    @property
    def loop_pieces(self) -> tuple[int, int]:
        """Smallest pieces (pair-list entries, spheres) of a step's loops that are handed
        to another thread; smaller loops run on one. A speed setting only: results are the same."""
        return self._core.loop_pieces

    @loop_pieces.setter
    def loop_pieces(self, pieces) -> None:
        pairs, items = pieces
        for name, v in (("pairs", pairs), ("items", items)):
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"loop_pieces {name} = {v!r} must be an integer >= 1")
        self._core.loop_pieces = (pairs, items)

    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity (m/s²); a new value acts from the next step
        (whose first half kick still uses the force computed before it); a tilting-table test turns it."""
        return tuple(self._core.gravity)

    @gravity.setter
    def gravity(self, value) -> None:
        self._core.gravity = _vec3("gravity", value)

    @property
    def time(self) -> float:
        return self._core.time

    @property
    def step(self) -> int:
        return self._core.step

    @property
    def dt(self) -> float:
        return self._core.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self._core.dt = float(value)

    def rayleigh_time(self) -> float:
        return self._core.rayleigh_time()

    @property
    def skin(self) -> float:
        return self._core.skin

    @skin.setter
    def skin(self, value: float) -> None:
        self._core.skin = float(value)

    @property
    def max_overlap_fraction(self) -> float:
        return self._core.max_overlap_fraction

    @max_overlap_fraction.setter
    def max_overlap_fraction(self, value: float) -> None:
        self._core.max_overlap_fraction = float(value)

    @property
    def count(self) -> int:
        """Number of bodies (spheres and clumps)."""
        return self._core.count

    # -- observables (numpy arrays, one row per body, in the order of ids()) --
    def ids(self) -> np.ndarray:
        return np.array(self._core.ids(), dtype=np.int64)

    def positions(self) -> np.ndarray:
        return _array(self._core.positions()).reshape(-1, 3)

    def velocities(self) -> np.ndarray:
        return _array(self._core.velocities()).reshape(-1, 3)

    def angular_velocities(self) -> np.ndarray:
        return _array(self._core.angular_velocities()).reshape(-1, 3)

    def angular_momenta(self) -> np.ndarray:
        return _array(self._core.angular_momenta()).reshape(-1, 3)

    def orientations(self) -> np.ndarray:
        return _array(self._core.orientations()).reshape(-1, 4)

    def forces(self) -> np.ndarray:
        return _array(self._core.forces()).reshape(-1, 3)

    def masses(self) -> np.ndarray:
        return _array(self._core.masses())

    def radii(self) -> np.ndarray:
        """Volume-equivalent radius of each body (the sphere radius for a sphere), m."""
        return 0.5 * _array(self._core.diameters())

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy, J."""
        return self._core.kinetic_energy()

    def contact_statistics(self) -> tuple[int, float]:
        """(sphere pairs in contact, mean overlap in m)."""
        return self._core.contact_statistics()

    def breakage_events(self):
        """Breakages so far: a DataFrame with columns time (s), parent_id, parent_diameter (m,
        volume-equivalent), absorbed_energy (J/kg), t10 (fraction), n_fragments, fines_mass (kg
        leaving the domain below d_min)."""
        import pandas as pd

        cols = ["time", "parent_id", "parent_diameter", "absorbed_energy", "t10", "n_fragments", "fines_mass"]
        return pd.DataFrame(self._core.breakage_events(), columns=cols)

    @property
    def fines_mass(self) -> float:
        """Mass that left the domain as fines (kg)."""
        return self._core.fines_mass

    def size_distribution(self, sizes) -> np.ndarray:
        """Cumulative mass fraction passing each size (m): bodies by their mass-equivalent
        diameter, with the fines (all below d_min) counted as passing every size."""
        d = _array(self._core.diameters())
        m = self.masses()
        total = m.sum() + self.fines_mass
        if total <= 0:
            raise ValueError("size_distribution: the simulation holds no mass")
        sizes = np.atleast_1d(np.asarray(sizes, dtype=float))
        order = np.argsort(d)
        cum = np.concatenate([[0.0], np.cumsum(m[order])])
        passing = cum[np.searchsorted(d[order], sizes, side="left")]
        return (passing + self.fines_mass) / total

    def fracture_energy(self, ids) -> np.ndarray:
        """Current fracture energy (J/kg; inf when unbreakable or below d_min) of the bodies."""
        return np.array(self._core.fracture_energy([int(i) for i in np.atleast_1d(ids)]))

    def damage(self, ids) -> np.ndarray:
        """Accumulated damage 1 − E/E0 of the bodies."""
        return np.array(self._core.damage([int(i) for i in np.atleast_1d(ids)]))

    # -- output and restart --
    def write_vtk(self, directory, every: int, prefix: str = "graindem", plane_size: float = 0.1) -> None:
        """Write ParaView frames every `every` steps during run(): VTU per frame plus `prefix`.pvd."""
        self._core.enable_vtk(str(directory), int(every), prefix, float(plane_size))
        self._core.write_vtk_frame()

    def save(self, path) -> None:
        """Checkpoint (portable, versioned; written atomically). Continues bit-identically."""
        self._core.save(str(Path(path)))

    @classmethod
    def load(cls, path, materials=()) -> "Simulation":
        """Restore a checkpoint; pass the Material objects to use them again by object."""
        core = _core.Simulation.load(str(Path(path)))
        sim = cls(_core_sim=core, seed=int(core.metadata().get("seed", core.seed)))
        names = core.material_names()
        for m in materials:
            if m.name not in names:
                raise ValueError(f"material '{m.name}' is not in checkpoint {path} (it has {names})")
            sim._materials[m.name] = (m, names.index(m.name))
        return sim
