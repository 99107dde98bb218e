//! Python bindings of graindem-core: argument conversion and error mapping only.
use pyo3::create_exception;
use pyo3::exceptions::{PyIOError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{IntoPyDict, PyByteArray, PyDict};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use graindem_core::breakage::TavaresParams;
use graindem_core::geometry::{BoxInside, Cylinder, Plane, Rectangle, TriMesh, Velocity, WallShape};
use graindem_core::io::{checkpoint, vtk::VtkOutput};
use graindem_core::math::normalized;
use graindem_core::shape::{union_mass_properties, MassProperties, DEFAULT_RESOLUTION};
use graindem_core::{Interaction, Material, RollingModel, SimError, Simulation};

create_exception!(_core, SimulationError, PyRuntimeError, "The run cannot go on: NaN, excessive overlap.");

fn to_py(e: SimError) -> PyErr {
    match e {
        SimError::InvalidInput(m) => PyValueError::new_err(m),
        SimError::Unstable(m) => SimulationError::new_err(m),
        SimError::Io(m) => PyIOError::new_err(m),
    }
}

/// Whether the engine has started threads in this process (rayon's pool or a simulation's).
static THREADS_STARTED: AtomicBool = AtomicBool::new(false);
/// Whether this process was forked after that: a fork copies no thread, so a run here would
/// wait for ever on threads that do not exist.
static FORKED_AFTER_THREADS: AtomicBool = AtomicBool::new(false);

/// Called before each engine call that may use threads: refused in a child forked after the
/// engine's threads started, else noted that they may start.
fn engine_threads() -> PyResult<()> {
    if FORKED_AFTER_THREADS.load(Ordering::Relaxed) {
        return Err(PyRuntimeError::new_err(
            "graindem: this process was forked from one whose engine had started its threads, and a fork copies no \
             thread: the run would wait on them for ever. Start worker processes with multiprocessing's 'spawn' or \
             'forkserver' method (multiprocessing.get_context(\"spawn\")), or fork before the first run",
        ));
    }
    THREADS_STARTED.store(true, Ordering::Relaxed);
    Ok(())
}

/// `os.register_at_fork`'s hook in the child.
#[pyfunction]
fn _after_fork_in_child() {
    if THREADS_STARTED.load(Ordering::Relaxed) {
        FORKED_AFTER_THREADS.store(true, Ordering::Relaxed);
    }
}

/// Per-body values as the bytes of a native f64 array, in a bytearray that the wrapper's numpy
/// array then uses as its own (writable) memory: one copy of the engine's values, where a list
/// of Python floats would cost four times the array (~5 MB for the positions of 50 000 bodies)
/// and immutable bytes a second copy.
fn f64_bytes<'py>(py: Python<'py>, len: usize, values: impl Iterator<Item = f64>) -> PyResult<Bound<'py, PyByteArray>> {
    PyByteArray::new_with(py, 8 * len, |buf| {
        for (b, x) in buf.chunks_exact_mut(8).zip(values) {
            b.copy_from_slice(&x.to_ne_bytes());
        }
        Ok(())
    })
}

/// Rows of N values (vectors, quaternions), flat.
fn rows_bytes<'py, const N: usize>(py: Python<'py>, v: &[[f64; N]]) -> PyResult<Bound<'py, PyByteArray>> {
    f64_bytes(py, N * v.len(), v.iter().flatten().copied())
}

fn slice_bytes<'py>(py: Python<'py>, v: &[f64]) -> PyResult<Bound<'py, PyByteArray>> {
    f64_bytes(py, v.len(), v.iter().copied())
}

#[pyclass(name = "Simulation", module = "graindem._core")]
struct PySimulation {
    sim: Simulation,
    pool: Option<rayon::ThreadPool>,
    threads: usize,
}

impl PySimulation {
    fn index(&self, id: u64) -> PyResult<usize> {
        self.sim.body_index(id).ok_or_else(|| PyValueError::new_err(format!("no body with id {id}")))
    }
    /// One value per id from a per-body array, through an id → index map built once.
    fn per_body(&self, ids: &[u64], values: &[f64]) -> PyResult<Vec<f64>> {
        let index: std::collections::HashMap<u64, usize> =
            self.sim.particles.bodies.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        ids.iter()
            .map(|id| index.get(id).map(|&i| values[i]).ok_or_else(|| PyValueError::new_err(format!("no body with id {id}"))))
            .collect()
    }
    fn wall_check(&self, w: u32) -> PyResult<()> {
        if w as usize >= self.sim.walls.len() {
            return Err(PyValueError::new_err(format!("wall {w} does not exist ({} walls)", self.sim.walls.len())));
        }
        Ok(())
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (gravity, seed))]
    fn new(gravity: [f64; 3], seed: u64) -> PyResult<Self> {
        Ok(PySimulation { sim: Simulation::new(gravity, seed).map_err(to_py)?, pool: None, threads: 0 })
    }

    #[pyo3(signature = (name, density, shear_modulus, poisson, breakage=None))]
    fn add_material(&mut self, name: &str, density: f64, shear_modulus: f64, poisson: f64, breakage: Option<&Bound<'_, PyDict>>) -> PyResult<u32> {
        let mut m = Material::new(name, density, shear_modulus, poisson).map_err(to_py)?;
        if let Some(d) = breakage {
            let get = |k: &str| -> PyResult<f64> {
                d.get_item(k)?.ok_or_else(|| PyValueError::new_err(format!("breakage parameter '{k}' is missing")))?.extract()
            };
            m.breakage = Some(TavaresParams {
                e_inf: get("e_inf")?,
                d0: get("d0")?,
                phi: get("phi")?,
                sigma: get("sigma")?,
                gamma: get("gamma")?,
                a: get("a")?,
                b: get("b")?,
                e_max_ratio: get("e_max_ratio")?,
                d_min: get("d_min")?,
                e_min: get("e_min")?,
                shear_fraction: get("shear_fraction")?,
                kp_over_ks: get("kp_over_ks")?,
                t10_max: get("t10_max")?,
            });
        }
        self.sim.add_material(m).map_err(to_py)
    }

    #[pyo3(signature = (a, b, restitution, friction, rolling_friction, rolling_model, rolling_damping))]
    fn set_interaction(&mut self, a: u32, b: u32, restitution: f64, friction: f64, rolling_friction: f64, rolling_model: &str, rolling_damping: f64) -> PyResult<()> {
        let model = match rolling_model.to_ascii_lowercase().as_str() {
            "cdt" | "standard" | "a" => RollingModel::Cdt,
            "epsd" | "c" => RollingModel::Epsd,
            other => return Err(PyValueError::new_err(format!("rolling_model = '{other}': allowed are 'cdt' (constant torque, EDEM standard) and 'epsd' (elastic-plastic spring-dashpot)"))),
        };
        let it = Interaction::new(restitution, friction, rolling_friction, model, rolling_damping).map_err(to_py)?;
        self.sim.set_interaction(a, b, it).map_err(to_py)
    }

    fn add_sphere(&mut self, center: [f64; 3], radius: f64, material: u32, velocity: [f64; 3], angular_velocity: [f64; 3]) -> PyResult<u64> {
        self.sim.add_sphere(center, radius, material, velocity, angular_velocity).map_err(to_py)
    }

    /// `props`: the clump's mass properties as `clump_mass_properties` gives them, computed once
    /// per clump shape (the quadrature takes milliseconds; a repose test adds 500 alike grains).
    #[allow(clippy::too_many_arguments)]
    fn add_clump(&mut self, spheres: Vec<[f64; 4]>, center: [f64; 3], orientation: [f64; 4], material: u32, velocity: [f64; 3], angular_velocity: [f64; 3], props: &Bound<'_, PyDict>) -> PyResult<u64> {
        let props = mass_properties_of(props)?;
        self.sim.add_clump(&spheres, &props, center, orientation, material, velocity, angular_velocity).map_err(to_py)
    }

    fn add_plane(&mut self, point: [f64; 3], normal: [f64; 3], material: u32) -> PyResult<u32> {
        let n = normalized(normal);
        if n == [0.0; 3] || !n.iter().all(|x| x.is_finite()) {
            return Err(PyValueError::new_err(format!("normal = {normal:?} must be a non-zero finite vector")));
        }
        self.sim.add_wall(WallShape::Plane(Plane { point, normal: n }), material).map_err(to_py)
    }

    fn add_rectangle(&mut self, corner: [f64; 3], edge_a: [f64; 3], edge_b: [f64; 3], material: u32) -> PyResult<u32> {
        let q = Rectangle::new(corner, edge_a, edge_b).map_err(to_py)?;
        self.sim.add_wall(WallShape::Rectangle(q), material).map_err(to_py)
    }

    #[pyo3(signature = (lo, hi, material, open_faces=Vec::new()))]
    fn add_box(&mut self, lo: [f64; 3], hi: [f64; 3], material: u32, open_faces: Vec<String>) -> PyResult<u32> {
        for k in 0..3 {
            if !(hi[k] > lo[k]) {
                return Err(PyValueError::new_err(format!("box hi = {hi:?} must exceed lo = {lo:?} on every axis")));
            }
        }
        let names = ["-x", "+x", "-y", "+y", "-z", "+z"];
        let mut open = [false; 6];
        for f in &open_faces {
            let k = names.iter().position(|n| n == f).ok_or_else(|| PyValueError::new_err(format!("open face '{f}': allowed are {names:?}")))?;
            open[k] = true;
        }
        self.sim.add_wall(WallShape::Box(BoxInside { lo, hi, open }), material).map_err(to_py)
    }

    fn add_cylinder(&mut self, base: [f64; 3], axis: [f64; 3], radius: f64, length: f64, material: u32, capped: bool) -> PyResult<u32> {
        if !(radius > 0.0) || !(length > 0.0) {
            return Err(PyValueError::new_err(format!("cylinder radius = {radius} m and length = {length} m must be > 0")));
        }
        let a = normalized(axis);
        if a == [0.0; 3] {
            return Err(PyValueError::new_err(format!("axis = {axis:?} must be a non-zero vector")));
        }
        self.sim.add_wall(WallShape::Cylinder(Cylinder { base, axis: a, radius, length, capped }), material).map_err(to_py)
    }

    fn add_mesh(&mut self, vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>, material: u32) -> PyResult<u32> {
        let m = TriMesh::new(vertices, triangles).map_err(to_py)?;
        self.sim.add_wall(WallShape::Mesh(m), material).map_err(to_py)
    }

    fn set_metadata(&mut self, key: String, value: String) {
        self.sim.metadata.insert(key, value);
    }
    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        self.sim.metadata.clone()
    }

    fn material_names(&self) -> Vec<String> {
        self.sim.materials().iter().map(|m| m.name.clone()).collect()
    }

    fn remove_wall(&mut self, w: u32) -> PyResult<()> {
        self.sim.remove_wall(w).map_err(to_py)
    }
    fn wall_enabled(&self, w: u32) -> PyResult<bool> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].enabled)
    }
    fn wall_set_velocity(&mut self, w: u32, velocity: [f64; 3]) -> PyResult<()> {
        self.sim.wall_mut(w).map_err(to_py)?.motion.velocity = Velocity::Constant(velocity);
        Ok(())
    }
    /// Knots (time s, velocity) of a piecewise-linear velocity; times must increase.
    fn wall_set_velocity_profile(&mut self, w: u32, knots: Vec<(f64, [f64; 3])>) -> PyResult<()> {
        if knots.is_empty() || knots.windows(2).any(|k| !(k[1].0 >= k[0].0)) {
            return Err(PyValueError::new_err("velocity profile: needs at least one knot and non-decreasing times"));
        }
        self.sim.wall_mut(w).map_err(to_py)?.motion.velocity = Velocity::PiecewiseLinear(knots);
        Ok(())
    }
    fn wall_velocity(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].motion.velocity_at(self.sim.time))
    }
    /// Rotation at angular velocity `omega` (rad/s) about the axis through `pivot` (rest frame).
    fn wall_set_rotation(&mut self, w: u32, pivot: [f64; 3], omega: [f64; 3]) -> PyResult<()> {
        let m = &mut self.sim.wall_mut(w).map_err(to_py)?.motion;
        m.set_pivot(pivot);
        m.omega = omega;
        Ok(())
    }
    fn wall_angular_velocity(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].motion.omega)
    }
    fn wall_displacement(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].motion.displacement)
    }
    fn wall_force(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].force)
    }
    fn wall_torque(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].torque)
    }
    fn wall_pivot(&self, w: u32) -> PyResult<[f64; 3]> {
        self.wall_check(w)?;
        Ok(self.sim.walls[w as usize].motion.pivot_world())
    }
    fn wall_count(&self) -> usize {
        self.sim.walls.len()
    }

    /// Advance `steps` steps, calling `callback(steps_done)` every `every` steps (GIL released
    /// in between); the callback may read the simulation and may return False to stop. Ctrl-C
    /// stops between chunks.
    #[pyo3(signature = (steps, callback=None, every=1000))]
    fn run(slf: &Bound<'_, Self>, steps: u64, callback: Option<PyObject>, every: u64) -> PyResult<u64> {
        engine_threads()?;
        let py = slf.py();
        let every = every.max(1);
        let mut done = 0u64;
        while done < steps {
            let chunk = every.min(steps - done);
            {
                // Borrowed only for the chunk, so the callback can read the simulation.
                let mut this = slf.borrow_mut();
                let PySimulation { sim, pool, .. } = &mut *this;
                let r = py.allow_threads(|| match pool {
                    Some(p) => p.install(|| sim.run(chunk, |_, _| true)),
                    None => sim.run(chunk, |_, _| true),
                });
                r.map_err(to_py)?;
            }
            done += chunk;
            py.check_signals()?;
            if let Some(cb) = &callback {
                let go = cb.call1(py, (done,))?;
                if !go.is_none(py) && !go.bind(py).is_truthy()? {
                    break;
                }
            }
        }
        Ok(done)
    }

    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }
    #[setter]
    fn set_threads(&mut self, n: usize) -> PyResult<()> {
        if n == 0 {
            self.pool = None;
        } else {
            engine_threads()?;
            let p = rayon::ThreadPoolBuilder::new().num_threads(n).build().map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            self.pool = Some(p);
        }
        self.threads = n;
        Ok(())
    }

    #[getter]
    fn loop_pieces(&self) -> (usize, usize) {
        (self.sim.pieces.pairs, self.sim.pieces.items)
    }
    #[setter]
    fn set_loop_pieces(&mut self, pieces: (usize, usize)) -> PyResult<()> {
        let (pairs, items) = pieces;
        if pairs == 0 || items == 0 {
            return Err(PyValueError::new_err(format!("loop_pieces = ({pairs}, {items}): both must be >= 1")));
        }
        self.sim.pieces = graindem_core::parallel::LoopPieces { pairs, items };
        Ok(())
    }

    #[getter]
    fn gravity(&self) -> [f64; 3] {
        self.sim.gravity
    }
    /// A new gravity acts from the next step, whose first half kick still uses the force
    /// computed before it (a tilting-table test turns it).
    #[setter]
    fn set_gravity(&mut self, g: [f64; 3]) -> PyResult<()> {
        graindem_core::error::check_finite_vec("gravity", g).map_err(to_py)?;
        self.sim.gravity = g;
        Ok(())
    }
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time
    }
    #[getter]
    fn step(&self) -> u64 {
        self.sim.step
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.sim.seed
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.sim.dt()
    }
    #[setter]
    fn set_dt(&mut self, dt: f64) -> PyResult<()> {
        self.sim.set_dt(dt).map_err(to_py)
    }
    fn rayleigh_time(&self) -> f64 {
        self.sim.rayleigh_time()
    }
    #[getter]
    fn skin(&self) -> f64 {
        self.sim.skin()
    }
    #[setter]
    fn set_skin(&mut self, s: f64) -> PyResult<()> {
        self.sim.set_skin(s).map_err(to_py)
    }
    #[getter]
    fn max_overlap_fraction(&self) -> f64 {
        self.sim.max_overlap_fraction
    }
    #[setter]
    fn set_max_overlap_fraction(&mut self, f: f64) -> PyResult<()> {
        if !(f > 0.0 && f <= 1.0) {
            return Err(PyValueError::new_err(format!("max_overlap_fraction = {f} must be in (0, 1]")));
        }
        self.sim.max_overlap_fraction = f;
        Ok(())
    }
    #[getter]
    fn count(&self) -> usize {
        self.sim.particles.bodies.len()
    }
    #[getter]
    fn sphere_count(&self) -> usize {
        self.sim.particles.spheres.pos.len()
    }

    fn ids(&self) -> Vec<u64> {
        self.sim.particles.bodies.id.to_vec()
    }
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.pos)
    }
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.vel)
    }
    fn angular_velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.omega)
    }
    fn angular_momenta<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.ang_mom)
    }
    fn orientations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.orient)
    }
    fn forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.force)
    }
    fn masses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        slice_bytes(py, &self.sim.particles.bodies.mass)
    }
    fn diameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        slice_bytes(py, &self.sim.particles.bodies.diameter)
    }
    fn principal_inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.bodies.inertia)
    }
    fn sphere_positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        rows_bytes(py, &self.sim.particles.spheres.pos)
    }
    fn sphere_radii<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyByteArray>> {
        slice_bytes(py, &self.sim.particles.spheres.radius)
    }
    fn sphere_bodies(&self) -> Vec<u64> {
        let s = &self.sim.particles.spheres;
        s.body.iter().map(|&b| self.sim.particles.bodies.id[b as usize]).collect()
    }
    fn fracture_energy(&self, ids: Vec<u64>) -> PyResult<Vec<f64>> {
        self.per_body(&ids, &self.sim.particles.bodies.fracture_energy)
    }
    fn damage(&self, ids: Vec<u64>) -> PyResult<Vec<f64>> {
        self.per_body(&ids, &self.sim.particles.bodies.damage)
    }
    /// (time, parent_id, parent_diameter, absorbed_energy, t10, n_fragments, fines_mass) per breakage.
    fn breakage_events(&self) -> Vec<(f64, u64, f64, f64, f64, u32, f64)> {
        self.sim
            .breakage_log
            .iter()
            .map(|e| (e.time, e.parent_id, e.parent_diameter, e.absorbed_energy, e.t10, e.n_fragments, e.fines_mass))
            .collect()
    }
    #[getter]
    fn fines_mass(&self) -> f64 {
        self.sim.fines_mass
    }
    fn kinetic_energy(&self) -> f64 {
        self.sim.kinetic_energy()
    }
    /// (number of sphere pairs in contact, their mean overlap in m)
    fn contact_statistics(&self) -> (usize, f64) {
        self.sim.contact_statistics()
    }

    #[pyo3(signature = (id, position=None, velocity=None, angular_velocity=None))]
    fn set_body_state(&mut self, id: u64, position: Option<[f64; 3]>, velocity: Option<[f64; 3]>, angular_velocity: Option<[f64; 3]>) -> PyResult<()> {
        let i = self.index(id)?;
        engine_threads()?;
        self.sim.set_body_state(i, position, velocity, angular_velocity).map_err(to_py)
    }

    /// Takes the bodies out of the run; returns their total mass (kg).
    fn remove_bodies(&mut self, ids: Vec<u64>) -> PyResult<f64> {
        self.sim.remove_bodies(&ids).map_err(to_py)
    }

    #[pyo3(signature = (directory, interval, prefix="graindem", plane_size=0.1))]
    fn enable_vtk(&mut self, directory: PathBuf, interval: u64, prefix: &str, plane_size: f64) -> PyResult<()> {
        self.sim.vtk = Some(VtkOutput::new(directory, prefix, interval, plane_size).map_err(to_py)?);
        Ok(())
    }
    fn write_vtk_frame(&mut self) -> PyResult<()> {
        let mut v = self.sim.vtk.take().ok_or_else(|| PyValueError::new_err("VTK output is not enabled: call enable_vtk first"))?;
        let r = v.write_frame(&self.sim);
        self.sim.vtk = Some(v);
        r.map_err(to_py)
    }

    fn save(&self, path: PathBuf) -> PyResult<()> {
        checkpoint::save(&self.sim, &path).map_err(to_py)
    }
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        engine_threads()?;
        Ok(PySimulation { sim: checkpoint::load(&path).map_err(to_py)?, pool: None, threads: 0 })
    }
}

/// Mass properties per unit density of the union of spheres (x, y, z, r).
#[pyfunction]
#[pyo3(signature = (spheres, resolution=DEFAULT_RESOLUTION))]
fn clump_mass_properties<'py>(py: Python<'py>, spheres: Vec<[f64; 4]>, resolution: usize) -> PyResult<Bound<'py, PyDict>> {
    let p = union_mass_properties(&spheres, resolution).map_err(to_py)?;
    let d = PyDict::new(py);
    d.set_item("volume", p.volume)?;
    d.set_item("center_of_mass", p.center_of_mass)?;
    d.set_item("inertia", p.inertia)?;
    d.set_item("principal_moments", p.principal_moments)?;
    d.set_item("principal_orientation", p.principal_orientation)?;
    Ok(d)
}

/// Mass properties from the dict of [`clump_mass_properties`].
fn mass_properties_of(d: &Bound<'_, PyDict>) -> PyResult<MassProperties> {
    let get = |key: &str| d.get_item(key)?.ok_or_else(|| PyValueError::new_err(format!("clump mass properties lack '{key}'")));
    Ok(MassProperties {
        volume: get("volume")?.extract()?,
        center_of_mass: get("center_of_mass")?.extract()?,
        inertia: get("inertia")?.extract()?,
        principal_moments: get("principal_moments")?.extract()?,
        principal_orientation: get("principal_orientation")?.extract()?,
    })
}

/// Read an STL file (ASCII or binary) scaled by `scale` to metres: (vertices, triangles, facets
/// whose stored normal disagrees with their winding). Vertices are welded.
#[pyfunction]
fn read_stl(path: PathBuf, scale: f64) -> PyResult<(Vec<[f64; 3]>, Vec<[u32; 3]>, usize)> {
    let bytes = std::fs::read(&path).map_err(|e| PyIOError::new_err(format!("{}: {e}", path.display())))?;
    TriMesh::read_stl(&bytes, scale, &path.display().to_string()).map_err(to_py)
}

/// (open edges, inconsistently wound edges, signed volume) of a triangle mesh.
#[pyfunction]
fn mesh_check(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> PyResult<(usize, usize, f64)> {
    let m = TriMesh::new(vertices, triangles).map_err(to_py)?;
    let (open, bad) = m.topology_defects();
    Ok((open, bad, m.signed_volume()))
}

/// Restitution an isolated impact gives with the engine's dashpot at damping coefficient g.
#[pyfunction]
fn restitution_for_damping(g: f64) -> f64 {
    graindem_core::material::restitution_for_damping(g)
}

/// Blocks of 128 KiB and more straight from the system (mmap), so that the arrays the engine
/// frees (a rebuilt list's, a reordered state's) go back to it. glibc otherwise raises that
/// threshold each time such a block is freed, serves the next arrays from its heap, and the
/// holes they leave there cannot be given back: 7 MB of a 50 000-sphere bed's peak, measured.
/// A threshold the user set (`MALLOC_MMAP_THRESHOLD_`) is left as it is.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn pin_mmap_threshold() {
    if std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_none() {
        // SAFETY: mallopt only sets a parameter of the allocator; setting this one also stops
        // glibc from moving it (mallopt(3)).
        unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024) };
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    pin_mmap_threshold();
    m.add("__version__", graindem_core::VERSION)?;
    m.add("SimulationError", m.py().get_type::<SimulationError>())?;
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(clump_mass_properties, m)?)?;
    m.add_function(wrap_pyfunction!(read_stl, m)?)?;
    m.add_function(wrap_pyfunction!(mesh_check, m)?)?;
    m.add_function(wrap_pyfunction!(restitution_for_damping, m)?)?;
    let after_fork = wrap_pyfunction!(_after_fork_in_child, m)?;
    m.py().import("os")?.call_method("register_at_fork", (), Some(&[("after_in_child", after_fork)].into_py_dict(m.py())?))?;
    Ok(())
}
