"""Type stubs of the compiled core (crates/graindem-py/src/lib.rs). SI units throughout.

Bodies are referred to by id (int, stable across reorderings), materials and walls by the index
the `add_*` call returned. Per-body arrays come back flat, in the order of `ids()`: three
numbers per body for vectors, four (w, x, y, z) for quaternions.
"""
from os import PathLike
from typing import Any, Callable, Sequence

__version__: str

_Vec3 = tuple[float, float, float] | Sequence[float]
_Path = str | PathLike[str]

class SimulationError(RuntimeError):
    """The run cannot go on: NaN, or an overlap beyond `max_overlap_fraction`; the message names
    the step, the time and the body id."""

class Simulation:
    """The engine's simulation; `graindem.Simulation` is the public wrapper.

    gravity: m/s². seed: random stream seed, 0 … 2⁶⁴ − 1.
    """

    def __init__(self, gravity: _Vec3, seed: int) -> None: ...

    # -- materials and interactions --
    def add_material(
        self, name: str, density: float, shear_modulus: float, poisson: float, breakage: dict[str, float] | None = None
    ) -> int:
        """Add a material (density kg/m³, shear modulus Pa, Poisson ratio) and return its index.
        `breakage`: Tavares parameters keyed as `graindem.Tavares` fields (e_inf J/kg, d0 m, …)."""
    def set_interaction(
        self,
        a: int,
        b: int,
        restitution: float,
        friction: float,
        rolling_friction: float,
        rolling_model: str,
        rolling_damping: float,
    ) -> None:
        """Contact parameters of material pair (a, b), both orders: coefficient of restitution,
        sliding and rolling friction (dimensionless); rolling_model "cdt" (constant torque,
        also "standard", "a") or "epsd" (also "c"); rolling_damping: fraction of critical (EPSD)."""
    def material_names(self) -> list[str]:
        """Material names in index order."""
    def set_metadata(self, key: str, value: str) -> None:
        """Record a fact with the state (seed as given, input hash, ...); kept in checkpoints."""
    def metadata(self) -> dict[str, str]:
        """The recorded facts, by key."""

    # -- particles --
    def add_sphere(
        self, center: _Vec3, radius: float, material: int, velocity: _Vec3, angular_velocity: _Vec3
    ) -> int:
        """Add a sphere: centre m, radius m, velocity m/s, angular velocity rad/s; returns its id."""
    def add_clump(
        self,
        spheres: Sequence[tuple[float, float, float, float]],
        center: _Vec3,
        orientation: tuple[float, float, float, float] | Sequence[float],
        material: int,
        velocity: _Vec3,
        angular_velocity: _Vec3,
        props: dict[str, Any],
    ) -> int:
        """Add a rigid clump of spheres (x, y, z, r in m, clump frame); `center`: world position
        of its centre of mass (m); `orientation`: quaternion (w, x, y, z) clump frame to world;
        `props`: its mass properties per unit density, as `clump_mass_properties` gives them.
        Returns its id."""
    def remove_bodies(self, ids: list[int]) -> float:
        """Take the bodies out of the run; returns their total mass (kg)."""
    def set_body_state(
        self,
        id: int,
        position: _Vec3 | None = None,
        velocity: _Vec3 | None = None,
        angular_velocity: _Vec3 | None = None,
    ) -> None:
        """Overwrite a body's position (m), velocity (m/s) or angular velocity (rad/s)."""

    # -- walls --
    def add_plane(self, point: _Vec3, normal: _Vec3, material: int) -> int:
        """Infinite one-sided plane through `point` (m); particles stay on the side `normal`
        points to. Returns the wall index."""
    def add_box(self, lo: _Vec3, hi: _Vec3, material: int, open_faces: Sequence[str] = ...) -> int:
        """Axis-aligned box (corners m) holding particles inside; open_faces from
        "-x", "+x", "-y", "+y", "-z", "+z". Returns the wall index."""
    def add_cylinder(
        self, base: _Vec3, axis: _Vec3, radius: float, length: float, material: int, capped: bool
    ) -> int:
        """Finite cylinder from `base` (m) along `axis`, radius and length m, optionally capped
        with end discs. Returns the wall index."""
    def add_rectangle(self, corner: _Vec3, edge_a: _Vec3, edge_b: _Vec3, material: int) -> int:
        """Flat rectangle from `corner` (m) spanned by two perpendicular edge vectors (m),
        contactable from both sides. Returns the wall index."""
    def add_mesh(self, vertices: Sequence[_Vec3], triangles: Sequence[tuple[int, int, int]], material: int) -> int:
        """Triangle mesh: vertices m, triangles as vertex indices. Returns the wall index."""
    def remove_wall(self, w: int) -> None:
        """Take wall `w` out of the run; it stops interacting at once."""
    def wall_enabled(self, w: int) -> bool:
        """False once the wall is removed."""
    def wall_count(self) -> int:
        """Number of walls ever added (removed ones included)."""
    def wall_set_velocity(self, w: int, velocity: _Vec3) -> None:
        """Constant translation velocity of the wall from now on, m/s."""
    def wall_set_velocity_profile(self, w: int, knots: Sequence[tuple[float, _Vec3]]) -> None:
        """Piecewise-linear velocity: knots (time s, velocity m/s) with non-decreasing times,
        linear in between, held constant outside."""
    def wall_velocity(self, w: int) -> tuple[float, float, float]:
        """Translation velocity at the current time, m/s."""
    def wall_set_rotation(self, w: int, pivot: _Vec3, omega: _Vec3) -> None:
        """Rotation at angular velocity `omega` (rad/s) about the axis through `pivot` (m, rest frame)."""
    def wall_angular_velocity(self, w: int) -> tuple[float, float, float]:
        """Angular velocity, rad/s."""
    def wall_displacement(self, w: int) -> tuple[float, float, float]:
        """Translation since the wall was added, m."""
    def wall_pivot(self, w: int) -> tuple[float, float, float]:
        """Current position of the pivot torques are reported about, m."""
    def wall_force(self, w: int) -> tuple[float, float, float]:
        """Net force the particles exert on the wall, N."""
    def wall_torque(self, w: int) -> tuple[float, float, float]:
        """Net torque the particles exert on the wall about its pivot, N m."""

    # -- running --
    def run(self, steps: int, callback: Callable[[int], Any] | None = None, every: int = 1000) -> int:
        """Advance `steps` steps; `callback(steps_done)` every `every` steps may return False to
        stop. Returns the steps done."""
    @property
    def threads(self) -> int:
        """Worker threads (0 = all cores); results do not depend on it."""
    @threads.setter
    def threads(self, n: int) -> None: ...
    @property
    def loop_pieces(self) -> tuple[int, int]:
        """Smallest pieces (pair-list entries, bodies) of the step's loops given to another thread."""
    @loop_pieces.setter
    def loop_pieces(self, pieces: tuple[int, int]) -> None: ...
    @property
    def time(self) -> float:
        """Simulated time, s."""
    @property
    def step(self) -> int:
        """Steps done since the start."""
    @property
    def seed(self) -> int:
        """Seed of the random streams."""
    @property
    def dt(self) -> float:
        """Time step, s; defaults to 0.2 x `rayleigh_time()`; a step above the Rayleigh time is refused."""
    @dt.setter
    def dt(self, dt: float) -> None: ...
    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity, m/s²; a new value acts from the next step (its first half kick
        still uses the force computed before)."""
    @gravity.setter
    def gravity(self, g: _Vec3) -> None: ...
    def rayleigh_time(self) -> float:
        """Smallest Rayleigh time over all spheres, s (infinite without particles)."""
    @property
    def skin(self) -> float:
        """Verlet-list skin, m (0 picks 20 % of the largest radius)."""
    @skin.setter
    def skin(self, s: float) -> None: ...
    @property
    def max_overlap_fraction(self) -> float:
        """Largest overlap allowed, as a fraction of the smaller radius, in (0, 1]."""
    @max_overlap_fraction.setter
    def max_overlap_fraction(self, f: float) -> None: ...
    @property
    def count(self) -> int:
        """Number of bodies."""
    @property
    def sphere_count(self) -> int:
        """Number of spheres (a clump counts each of its spheres)."""

    # -- observables, per body in the order of ids() unless said; the float arrays come as the
    # bytes of a native float64 array (numpy.frombuffer reads them), flat --
    def ids(self) -> list[int]:
        """Body ids."""
    def positions(self) -> bytes:
        """Centres of mass, m, (x, y, z) per body."""
    def velocities(self) -> bytes:
        """Velocities, m/s."""
    def angular_velocities(self) -> bytes:
        """Angular velocities, rad/s."""
    def angular_momenta(self) -> bytes:
        """Angular momenta about the centre of mass, kg m²/s."""
    def orientations(self) -> bytes:
        """Orientation quaternions (w, x, y, z)."""
    def forces(self) -> bytes:
        """Net force on each body (contacts and gravity), N."""
    def masses(self) -> bytes:
        """Masses, kg."""
    def diameters(self) -> bytes:
        """Volume-equivalent diameters, m."""
    def principal_inertia(self) -> bytes:
        """Principal moments of inertia, kg m²."""
    def sphere_positions(self) -> bytes:
        """Sphere centres, m, per sphere."""
    def sphere_radii(self) -> bytes:
        """Sphere radii, m, per sphere."""
    def sphere_bodies(self) -> list[int]:
        """Id of the body each sphere belongs to."""
    def fracture_energy(self, ids: Sequence[int]) -> list[float]:
        """Mass-specific fracture energy of the given bodies, J/kg (inf: unbreakable)."""
    def damage(self, ids: Sequence[int]) -> list[float]:
        """Accumulated Tavares damage of the given bodies, 0 … 1."""
    def breakage_events(self) -> list[tuple[float, int, float, float, float, int, float]]:
        """One row per breakage: (time s, parent_id, parent_diameter m (volume-equivalent),
        absorbed_energy J/kg, t10 (mass fraction finer than a tenth of the parent), n_fragments,
        fines_mass kg (below d_min, removed))."""
    @property
    def fines_mass(self) -> float:
        """Mass that left the domain as fines below d_min so far, kg."""
    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy, J."""
    def contact_statistics(self) -> tuple[int, float]:
        """(sphere pairs in contact, their mean overlap in m)."""

    # -- output and restart --
    def enable_vtk(self, directory: _Path, interval: int, prefix: str = "graindem", plane_size: float = 0.1) -> None:
        """Write ParaView frames every `interval` steps into `directory`: particle and wall VTU
        files and `prefix`.pvd; `plane_size`: side of the square drawn for a plane, m."""
    def write_vtk_frame(self) -> None:
        """Write one frame now (VTK output must be enabled)."""
    def save(self, path: _Path) -> None:
        """Write a checkpoint (versioned CBOR, written atomically)."""
    @staticmethod
    def load(path: _Path) -> Simulation:
        """Restore a checkpoint; the run continues bit-identically."""

def clump_mass_properties(spheres: Sequence[tuple[float, float, float, float]], resolution: int = ...) -> dict[str, Any]:
    """Mass properties per unit density of the union of spheres (x, y, z, r in m): keys
    "volume" (m³), "center_of_mass" (m), "inertia" (3x3 about the centre of mass, m⁵),
    "principal_moments" (m⁵), "principal_orientation" (quaternion w, x, y, z)."""

def read_stl(path: _Path, scale: float) -> tuple[list[tuple[float, float, float]], list[tuple[int, int, int]], int]:
    """Read an ASCII or binary STL, multiplying coordinates by `scale` (file units to m):
    (welded vertices m, triangles, number of facets whose stored normal opposes their winding)."""

def mesh_check(vertices: Sequence[_Vec3], triangles: Sequence[tuple[int, int, int]]) -> tuple[int, int, float]:
    """(open edges, inconsistently wound edges, signed volume in m³) of a triangle mesh."""

def restitution_for_damping(g: float) -> float:
    """Restitution an isolated impact gives with the engine's dashpot at damping coefficient g (>= 0)."""
