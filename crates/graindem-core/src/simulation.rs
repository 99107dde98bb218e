//! The simulation: materials, particles, walls and the step loop.
//!
//! One step is velocity Verlet: half kick, drift (walls move too), neighbour-list check, forces,
//! half kick, in two parallel passes over parts of whole bodies (see [`crate::sphere_view::refresh`]
//! and [`crate::forces::contact_forces`]). Every body's forces are summed in a fixed order, so
//! results are bit-identical whatever the number of threads.
use serde::{Deserialize, Serialize};

use crate::breakage::{self, progeny, rng, BreakageEvent};
use crate::contact::MaterialPair;
use crate::forces::{self, ContactScratch};
use crate::wall_contacts::{self, SphereWallContacts, WallStep};
use crate::error::{check_finite_vec, check_range, SimError};
use crate::geometry::{MeshScratch, Wall, WallShape};
use crate::integrate;
use crate::io::vtk::VtkOutput;
use crate::material::{Interaction, Material};
use crate::math::*;
use crate::neighbor::{CellGrid, NeighborList};
use crate::parallel::{LoopPieces, Team};
use crate::part_balance::PartBalance;
use crate::shape::MassProperties;
use crate::sphere_view::{self, SphereView};
use crate::state::{move_in_place, BodySpec, ParticleState};

/// Default time step as a fraction of the smallest Rayleigh time.
pub const DEFAULT_RAYLEIGH_FRACTION: f64 = 0.2;
/// The same when multi-sphere clumps are present. A thin clump pressed by many contacts at once
/// (a grain between plates: 10 sphere–plate contacts act on its spin about the long axis) has
/// a stiff, strongly damped rotational mode; at 20 % a 5-sphere wheat grain starts to spin up
/// numerically near 50 N, at 10 % it stays still beyond 500 N (measured).
pub const DEFAULT_RAYLEIGH_FRACTION_CLUMPS: f64 = 0.1;
/// Rebuilds between spatial reorderings of the particle arrays.
const REORDER_EVERY: u64 = 16;
/// A list update moves the reference of each sphere that has used more than this share of its
/// skin/2 (those beyond it), so the ones halfway there do not ask for the next update at once.
const MOVED_SHARE: f64 = 0.5;
/// A list update searches around its moved spheres only while they are at most one in this
/// many: a build searches around every sphere, but in one parallel pass.
const UPDATE_AT_MOST: usize = 8;

#[derive(Clone, Serialize, Deserialize)]
pub struct Simulation {
    pub gravity: Vec3,
    pub time: f64,
    pub step: u64,
    pub seed: u64,
    dt: f64,
    dt_user: bool,
    skin: f64,
    /// Largest overlap allowed, as a fraction of the smaller radius, before the run stops.
    pub max_overlap_fraction: f64,
    /// Smallest pieces of the step's loops handed to another thread (a speed setting only).
    #[serde(skip)]
    pub pieces: LoopPieces,
    materials: Vec<Material>,
    interactions: Vec<Option<Interaction>>,
    pub particles: ParticleState,
    pub walls: Vec<Wall>,
    nlist: NeighborList,
    wall_contacts: Vec<SphereWallContacts>,
    /// Static walls within reach of each sphere until the next list rebuild (derived from the
    /// list's reference positions, so not stored in checkpoints).
    #[serde(skip)]
    wall_near: wall_contacts::NearWalls,
    /// Tests set this to have every wall pass visit every sphere ([`wall_contacts::NearWalls::swept`]).
    #[cfg(test)]
    #[serde(skip)]
    every_wall_sphere: bool,
    /// Tests set these to build the whole list at every update, and to keep the arrays' order.
    #[cfg(test)]
    #[serde(skip)]
    whole_lists: bool,
    #[cfg(test)]
    #[serde(skip)]
    keep_order: bool,
    rebuild_requested: bool,
    /// Whether `bodies.force`/`torque` hold the forces of the current state (else computed
    /// before the first kick; computing twice would advance the tangential springs twice).
    forces_valid: bool,
    /// Free-form facts the caller records with the state (seed as given, input hash, ...),
    /// carried through checkpoints.
    pub metadata: std::collections::BTreeMap<String, String>,
    /// Breakages so far, and the mass that left as fines (kg).
    pub breakage_log: Vec<BreakageEvent>,
    pub fines_mass: f64,
    /// ParaView frames written during `run`, if enabled.
    pub vtk: Option<VtkOutput>,
    #[serde(skip)]
    contact_scratch: ContactScratch,
    /// Where the refresh cuts its parts, and what they took.
    #[serde(skip)]
    refresh_balance: PartBalance,
    /// What the contacts read of each sphere, refreshed every step.
    #[serde(skip)]
    views: Vec<SphereView>,
    #[serde(skip)]
    pair_table: Vec<Option<MaterialPair>>,
    /// Strain energy each body holds in its contacts (J), from the last force computation.
    #[serde(skip)]
    absorbed: Vec<f64>,
}

impl Simulation {
    pub fn new(gravity: Vec3, seed: u64) -> Result<Self, SimError> {
        check_finite_vec("gravity", gravity)?;
        Ok(Simulation {
            gravity,
            time: 0.0,
            step: 0,
            seed,
            dt: 0.0,
            dt_user: false,
            skin: 0.0,
            max_overlap_fraction: 0.5,
            pieces: LoopPieces::default(),
            materials: Vec::new(),
            interactions: Vec::new(),
            particles: ParticleState::default(),
            walls: Vec::new(),
            nlist: NeighborList::default(),
            wall_contacts: Vec::new(),
            wall_near: Default::default(),
            #[cfg(test)]
            every_wall_sphere: false,
            #[cfg(test)]
            whole_lists: false,
            #[cfg(test)]
            keep_order: false,
            rebuild_requested: true,
            forces_valid: false,
            metadata: Default::default(),
            breakage_log: Vec::new(),
            fines_mass: 0.0,
            vtk: None,
            contact_scratch: ContactScratch::default(),
            refresh_balance: PartBalance::default(),
            views: Vec::new(),
            pair_table: Vec::new(),
            absorbed: Vec::new(),
        })
    }

    // ----- materials -----

    pub fn add_material(&mut self, m: Material) -> Result<u32, SimError> {
        if let Some(b) = &m.breakage {
            b.validate()?;
        }
        let n = self.materials.len();
        let mut table = vec![None; (n + 1) * (n + 1)];
        for a in 0..n {
            for b in 0..n {
                table[a * (n + 1) + b] = self.interactions[a * n + b].clone();
            }
        }
        self.materials.push(m);
        self.interactions = table;
        self.pair_table.clear();
        Ok(n as u32)
    }

    pub fn material(&self, id: u32) -> &Material {
        &self.materials[id as usize]
    }

    pub fn set_interaction(&mut self, a: u32, b: u32, it: Interaction) -> Result<(), SimError> {
        let n = self.materials.len();
        for (name, m) in [("first material", a), ("second material", b)] {
            if m as usize >= n {
                return Err(SimError::InvalidInput(format!("{name} id {m} is not a material of this simulation")));
            }
        }
        self.interactions[a as usize * n + b as usize] = Some(it.clone());
        self.interactions[b as usize * n + a as usize] = Some(it);
        self.pair_table.clear();
        self.forces_valid = false;
        Ok(())
    }

    fn prepare_pair_table(&mut self) {
        let n = self.materials.len();
        if self.pair_table.len() == n * n {
            return;
        }
        self.pair_table = (0..n * n)
            .map(|k| {
                self.interactions[k]
                    .as_ref()
                    .map(|it| MaterialPair::new(&self.materials[k / n], &self.materials[k % n], it))
            })
            .collect();
        self.nlist.set_keep_rolling(self.pair_table.iter().flatten().any(MaterialPair::has_rolling_spring));
    }

    // ----- particles -----

    fn check_material(&self, material: u32) -> Result<(), SimError> {
        if material as usize >= self.materials.len() {
            return Err(SimError::InvalidInput(format!("material id {material} is not a material of this simulation")));
        }
        Ok(())
    }

    pub fn add_sphere(&mut self, center: Vec3, radius: f64, material: u32, vel: Vec3, omega: Vec3) -> Result<u64, SimError> {
        check_finite_vec("center", center)?;
        check_finite_vec("velocity", vel)?;
        check_finite_vec("angular_velocity", omega)?;
        check_range("radius", radius, 1e-9, 100.0, "m")?;
        self.check_material(material)?;
        let rho = self.materials[material as usize].density;
        let mass = rho * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        let i = 0.4 * mass * radius * radius;
        Ok(self.push_body(BodySpec {
            pos: center,
            vel,
            omega,
            orient: QUAT_IDENTITY,
            mass,
            inertia: [i, i, i],
            material,
            diameter: 2.0 * radius,
            fracture_energy: f64::INFINITY,
            spheres: vec![(ZERO, radius)],
        }))
    }

    /// Add a clump with world centre of mass `center`; `orientation` rotates the clump's own frame
    /// (the frame `spheres` are given in) into the world.
    pub fn add_clump(
        &mut self,
        spheres: &[[f64; 4]],
        props: &MassProperties,
        center: Vec3,
        orientation: Quat,
        material: u32,
        vel: Vec3,
        omega: Vec3,
    ) -> Result<u64, SimError> {
        check_finite_vec("center", center)?;
        check_finite_vec("velocity", vel)?;
        check_finite_vec("angular_velocity", omega)?;
        self.check_material(material)?;
        let qn = (orientation.iter().map(|x| x * x).sum::<f64>()).sqrt();
        if !(qn > 0.0) || !qn.is_finite() {
            return Err(SimError::InvalidInput(format!("orientation = {orientation:?} must be a non-zero quaternion (w, x, y, z)")));
        }
        let q_user = quat_normalize(orientation);
        let qp = props.principal_orientation;
        let rho = self.materials[material as usize].density;
        let mass = rho * props.volume;
        let inertia = scale(props.principal_moments, rho);
        let offsets = spheres
            .iter()
            .map(|s| (rotate_inv(qp, sub([s[0], s[1], s[2]], props.center_of_mass)), s[3]))
            .collect();
        let d = (6.0 * props.volume / std::f64::consts::PI).cbrt();
        Ok(self.push_body(BodySpec {
            pos: center,
            vel,
            omega,
            orient: quat_mul(q_user, qp),
            mass,
            inertia,
            material,
            diameter: d,
            fracture_energy: f64::INFINITY,
            spheres: offsets,
        }))
    }

    fn push_body(&mut self, spec: BodySpec) -> u64 {
        let n_new = spec.spheres.len();
        let (material, d) = (spec.material, spec.diameter);
        let id = self.particles.push(spec);
        // Fracture energy drawn from the body's own stream; below d_min a body never breaks.
        if let Some(t) = &self.materials[material as usize].breakage {
            if d >= t.d_min {
                let z = rng::normal(self.seed, id, rng::STREAM_FRACTURE_ENERGY, 0);
                let last = self.particles.bodies.len() - 1;
                self.particles.bodies.fracture_energy[last] = t.fracture_energy(d, z);
            }
        }
        for _ in 0..n_new {
            self.wall_contacts.push(SphereWallContacts::new());
        }
        self.rebuild_requested = true;
        self.forces_valid = false;
        self.follow_default_dt();
        id
    }

    /// Smallest Rayleigh time over all spheres (infinite without particles). A single-sphere
    /// body uses its own density m/V: a fragment's mass sits in a smaller contact sphere.
    pub fn rayleigh_time(&self) -> f64 {
        let s = &self.particles.spheres;
        let b = &self.particles.bodies;
        s.radius
            .iter()
            .zip(&s.body)
            .map(|(&r, &bi)| {
                let bi = bi as usize;
                let m = &self.materials[b.material[bi] as usize];
                let t = m.rayleigh_time(r);
                if b.count[bi] == 1 {
                    t * (b.mass[bi] / (4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * m.density)).sqrt()
                } else {
                    t
                }
            })
            .fold(f64::INFINITY, f64::min)
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// 20 % of the smallest Rayleigh time, 10 % when clumps are present.
    pub fn default_dt(&self) -> f64 {
        let clumps = self.particles.bodies.count.iter().any(|&c| c > 1);
        let f = if clumps { DEFAULT_RAYLEIGH_FRACTION_CLUMPS } else { DEFAULT_RAYLEIGH_FRACTION };
        f * self.rayleigh_time()
    }

    pub fn set_dt(&mut self, dt: f64) -> Result<(), SimError> {
        let tr = self.rayleigh_time();
        if !(dt > 0.0) || !dt.is_finite() {
            return Err(SimError::InvalidInput(format!("dt = {dt} s must be positive and finite")));
        }
        if dt > tr {
            return Err(SimError::InvalidInput(format!(
                "dt = {dt:.4e} s is above the Rayleigh time {tr:.4e} s of the smallest sphere; allowed: (0, {tr:.4e}] s, default {:.4e} s",
                self.default_dt()
            )));
        }
        self.dt = dt;
        self.dt_user = true;
        Ok(())
    }

    /// The neighbour list's skin (m).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Set the neighbour list's skin (m; 0 picks 20 % of the largest radius at the next run).
    /// The list is then built anew: one built with a thinner skin would miss the pairs that
    /// spheres close in on before the thicker skin's next build.
    pub fn set_skin(&mut self, skin: f64) -> Result<(), SimError> {
        if !(skin >= 0.0) || !skin.is_finite() {
            return Err(SimError::InvalidInput(format!("skin = {skin} m must be >= 0 and finite (0 picks 20 % of the largest radius)")));
        }
        self.skin = skin;
        self.rebuild_requested = true;
        Ok(())
    }

    /// Overwrite a body's position, velocity or angular velocity (e.g. to set up an impact).
    pub fn set_body_state(&mut self, i: usize, pos: Option<Vec3>, vel: Option<Vec3>, omega: Option<Vec3>) -> Result<(), SimError> {
        let b = &mut self.particles.bodies;
        if let Some(p) = pos {
            check_finite_vec("position", p)?;
            b.pos[i] = p;
            self.rebuild_requested = true;
        }
        if let Some(v) = vel {
            check_finite_vec("velocity", v)?;
            b.vel[i] = v;
        }
        if let Some(w) = omega {
            check_finite_vec("angular_velocity", w)?;
            b.omega[i] = w;
            b.ang_mom[i] = crate::state::Bodies::momentum_from_omega(b.orient[i], b.inertia[i], w);
        }
        integrate::update_sphere_positions(&mut self.particles);
        self.forces_valid = false;
        Ok(())
    }

    /// Take the bodies `ids` out of the run (product leaving a mill through its outlet); returns
    /// their total mass (kg). The other bodies keep their state and their contacts' histories.
    /// An id not in the run is refused, and nothing is removed.
    pub fn remove_bodies(&mut self, ids: &[u64]) -> Result<f64, SimError> {
        let wanted: std::collections::HashSet<u64> = ids.iter().copied().collect();
        let b = &self.particles.bodies;
        let (mut keep, mut mass) = (Vec::with_capacity(b.len()), 0.0);
        for i in 0..b.len() {
            if wanted.contains(&b.id[i]) {
                mass += b.mass[i];
            } else {
                keep.push(i);
            }
        }
        if b.len() - keep.len() != wanted.len() {
            let missing = ids.iter().find(|&&id| self.body_index(id).is_none()).expect("a wanted id is missing");
            return Err(SimError::InvalidInput(format!("remove_bodies: no body with id {missing} is in the run ({} bodies)", b.len())));
        }
        if wanted.is_empty() {
            return Ok(0.0);
        }
        self.keep_bodies(&keep);
        self.rebuild_requested = true;
        self.forces_valid = false;
        // Fragments gone, the default step grows back.
        self.follow_default_dt();
        Ok(mass)
    }

    /// Keep only the bodies `keep`, in that order, with the list rebuilt through the index map:
    /// the remaining pairs carry their histories.
    fn keep_bodies(&mut self, keep: &[usize]) {
        let map = self.apply_order(keep);
        let s = &self.particles.spheres;
        self.nlist.rebuild(&s.pos, &s.radius, &s.body, self.skin, Some(&map));
    }

    /// Unless the user set it, the step follows the smallest sphere (an empty run keeps its
    /// step: it has no Rayleigh time).
    fn follow_default_dt(&mut self) {
        if !self.dt_user && !self.particles.bodies.is_empty() {
            self.dt = self.default_dt();
        }
    }

    pub fn body_index(&self, id: u64) -> Option<usize> {
        // Bodies are kept sorted only spatially, so look the id up; ids are unique.
        self.particles.bodies.id.iter().position(|&x| x == id)
    }

    // ----- walls -----

    pub fn add_wall(&mut self, shape: WallShape, material: u32) -> Result<u32, SimError> {
        self.check_material(material)?;
        self.walls.push(Wall::new(shape, material));
        self.forces_valid = false;
        self.rebuild_requested = true;
        Ok((self.walls.len() - 1) as u32)
    }

    /// A wall to change (its motion, say); the per-sphere wall masks are rebuilt before the next
    /// step, since a wall that stops moving is only tested where it was in reach.
    pub fn wall_mut(&mut self, w: u32) -> Result<&mut Wall, SimError> {
        self.rebuild_requested = true;
        let n = self.walls.len();
        self.walls.get_mut(w as usize).ok_or_else(|| SimError::InvalidInput(format!("wall {w} does not exist ({n} walls)")))
    }

    /// Remove a wall from the run (a baffle pulled out); it stops interacting at once.
    pub fn remove_wall(&mut self, w: u32) -> Result<(), SimError> {
        self.wall_mut(w)?.enabled = false;
        self.forces_valid = false;
        for wc in &mut self.wall_contacts {
            wc.retain(|c| c.wall != w);
        }
        Ok(())
    }

    // ----- running -----

    fn check_ready(&mut self) -> Result<(), SimError> {
        let tr = self.rayleigh_time();
        if self.dt > tr {
            return Err(SimError::InvalidInput(format!(
                "dt = {:.4e} s is above the Rayleigh time {tr:.4e} s of the smallest sphere (a smaller sphere was added after dt was set)",
                self.dt
            )));
        }
        let n = self.materials.len();
        let mut used_by = vec![0usize; n];
        for &m in &self.particles.bodies.material {
            used_by[m as usize] += 1;
        }
        let used: Vec<bool> = used_by.iter().map(|&c| c > 0).collect();
        let missing = |a: usize, b: usize| -> SimError {
            SimError::InvalidInput(format!(
                "no interaction set between materials '{}' and '{}': call set_interaction for this pair",
                self.materials[a].name, self.materials[b].name
            ))
        };
        for a in 0..n {
            for b in 0..n {
                if used[a] && used[b] && self.interactions[a * n + b].is_none() && (a != b || used_by[a] > 1) {
                    return Err(missing(a, b));
                }
            }
        }
        for w in self.walls.iter().filter(|w| w.enabled) {
            for a in 0..n {
                if used[a] && self.interactions[a * n + w.material as usize].is_none() {
                    return Err(missing(a, w.material as usize));
                }
            }
        }
        if self.skin == 0.0 {
            // Default skin: 20 % of the largest radius.
            let r_max = self.particles.spheres.radius.iter().cloned().fold(0.0, f64::max);
            self.skin = 0.2 * r_max;
        }
        self.prepare_pair_table();
        Ok(())
    }

    /// Advance `steps` steps; `on_step` is called after each with the step count so far and may
    /// stop the run early by returning false.
    pub fn run(&mut self, steps: u64, on_step: impl FnMut(&Simulation, u64) -> bool + Send) -> Result<(), SimError> {
        // The step's loops run on a team of the pool's size whose threads spin between loops
        // ([`Team`]). The run itself is on a thread of the pool, so the list rebuild's loops
        // start inside it: called from outside, each would hand its work to the pool and sleep
        // until it is done (more than half the wall time of a 750-sphere run, measured).
        rayon::scope(|_| self.run_steps(&Team::of_pool(), steps, on_step))
    }

    fn run_steps(&mut self, team: &Team, steps: u64, mut on_step: impl FnMut(&Simulation, u64) -> bool) -> Result<(), SimError> {
        if self.particles.bodies.is_empty() {
            for _ in 0..steps {
                self.advance_walls();
                self.time += self.dt.max(0.0);
                self.step += 1;
            }
            return Ok(());
        }
        self.check_ready()?;
        if !self.forces_valid {
            // The steps' own probe is in their kicks, which these forces go without.
            if self.first_non_finite().is_some() || self.compute_forces(team, None)? {
                return Err(self.non_finite_error());
            }
            self.forces_valid = true;
        }
        for k in 0..steps {
            self.one_step(team)?;
            self.write_output()?;
            if !on_step(self, k + 1) {
                break;
            }
        }
        Ok(())
    }

    fn write_output(&mut self) -> Result<(), SimError> {
        if let Some(mut v) = self.vtk.take() {
            let r = if self.step % v.interval == 0 { v.write_frame(self) } else { Ok(()) };
            self.vtk = Some(v);
            r?;
        }
        Ok(())
    }

    fn advance_walls(&mut self) {
        let (t, dt) = (self.time, self.dt);
        for w in self.walls.iter_mut() {
            w.motion.advance(t, dt);
        }
    }

    #[inline(never)] // the peer bench counts the instructions of its calls (benches/peer)
    fn one_step(&mut self, team: &Team) -> Result<(), SimError> {
        // The bodies' first half kick and drift happen in the force computation's first pass.
        self.advance_walls();
        self.time += self.dt;
        self.step += 1;
        if self.compute_forces(team, Some(0.5 * self.dt))? {
            return Err(self.non_finite_error());
        }
        if self.update_breakage() && self.dt_user && self.dt > self.rayleigh_time() {
            return Err(SimError::Unstable(format!(
                "breakage at step {}, time {:.6e} s made fragments whose Rayleigh time {:.4e} s is below dt = {:.4e} s: set a smaller dt (or leave it to the default, which follows the smallest fragment) or raise Tavares.d_min",
                self.step, self.time, self.rayleigh_time(), self.dt
            )));
        }
        Ok(())
    }

    /// The first body whose position, velocity, spin or orientation is not finite.
    fn first_non_finite(&self) -> Option<usize> {
        let b = &self.particles.bodies;
        let finite = |i: usize| is_finite(b.pos[i]) && is_finite(b.vel[i]) && is_finite(b.omega[i]) && b.orient[i].iter().all(|x| x.is_finite());
        (0..b.len()).find(|&i| !finite(i))
    }

    fn non_finite_error(&self) -> SimError {
        let b = &self.particles.bodies;
        let i = self.first_non_finite().unwrap_or(0);
        SimError::Unstable(format!(
            "non-finite state at step {}, time {:.6e} s: body id {} has position {:?}, velocity {:?}, spin {:?}",
            self.step, self.time, b.id[i], b.pos[i], b.vel[i], b.omega[i]
        ))
    }

    /// A new neighbour list: updated around the spheres that moved when they are few (most of
    /// a settling pile's updates are for its last rolling grains), else built anew, every
    /// [`REORDER_EVERY`]th time with the arrays reordered. Returns whether it was built anew
    /// (the spheres may then be in another order).
    fn rebuild_list(&mut self) -> bool {
        // A loaded state, or bodies added since the last build, may have arrays of their own.
        self.particles.pack();
        let s = &self.particles.spheres;
        #[cfg(test)]
        let (whole, keep_order) = (self.whole_lists, self.keep_order);
        #[cfg(not(test))]
        let (whole, keep_order) = (false, false);
        let reorder = !keep_order && self.nlist.builds % REORDER_EVERY == 0;
        if !whole && !reorder && !self.rebuild_requested && self.nlist.ref_pos.len() == s.pos.len() {
            let lim2 = (MOVED_SHARE * 0.5 * self.skin).powi(2);
            let moved: Vec<u32> = (0..s.pos.len() as u32).filter(|&k| norm2(sub(s.pos[k as usize], self.nlist.ref_pos[k as usize])) > lim2).collect();
            if moved.len() * UPDATE_AT_MOST <= s.pos.len() {
                self.nlist.update(&s.pos, &s.radius, &s.body, self.skin, &moved);
                self.wall_near.update(&moved, &self.nlist.ref_pos, &s.radius, &self.walls, self.skin);
                return false;
            }
        }
        let map = reorder.then(|| self.reorder_spatially());
        let s = &self.particles.spheres;
        self.nlist.rebuild(&s.pos, &s.radius, &s.body, self.skin, map.as_deref());
        self.wall_near = wall_contacts::near_walls(&self.nlist.ref_pos, &s.radius, &self.walls, self.skin);
        self.rebuild_requested = false;
        true
    }

    /// Sort bodies by grid cell so neighbours sit close in memory; returns the sphere index map.
    fn reorder_spatially(&mut self) -> Vec<u32> {
        let b = &self.particles.bodies;
        let mut order: Vec<usize> = (0..b.len()).collect();
        // The grid is dropped before the state is permuted: its arrays would add to that peak.
        {
            let grid = CellGrid::new(&b.pos, &self.particles.spheres.radius, self.skin);
            order.sort_by_key(|&i| (grid.cell_index(b.pos[i]), b.id[i]));
        }
        self.apply_order(&order)
    }

    /// Keep the bodies in `order` (dropping the others) and carry the per-sphere wall contacts.
    fn apply_order(&mut self, order: &[usize]) -> Vec<u32> {
        let map = self.particles.reorder(order);
        move_in_place(&mut self.wall_contacts, &map);
        map
    }

    /// Forces and torques of the current state; with `kick = Some(h)` a velocity-Verlet step
    /// around them: each body first gets its half kick and drift, and its second half kick in
    /// the pass that sums its forces. Returns true if a body's state is no longer finite.
    fn compute_forces(&mut self, team: &Team, kick: Option<f64>) -> Result<bool, SimError> {
        let drift = kick.map(|h| sphere_view::Drift { half_kick: h, dt: self.dt });
        let (items, skin) = (self.pieces.items, self.skin);
        let stale = sphere_view::refresh(team, &mut self.particles, &mut self.views, &self.nlist.ref_pos, skin, items, false, drift, self.gravity, &mut self.refresh_balance, self.nlist.builds);
        // A build may have reordered the spheres, or bodies changed before it: their views
        // are then made anew. An update moves no sphere. A body flung to infinity by a
        // blown-up contact leaves its spheres stale at once, and no grid of cells holds them:
        // the step ends there as non-finite (the body is named by the caller).
        if stale || self.rebuild_requested {
            if self.first_non_finite().is_some() {
                return Ok(true);
            }
            if self.rebuild_list() {
                sphere_view::refresh(team, &mut self.particles, &mut self.views, &self.nlist.ref_pos, skin, items, true, None, self.gravity, &mut self.refresh_balance, self.nlist.builds);
            }
        }
        let ctx = forces::Context {
            views: &self.views,
            table: &self.pair_table,
            nmat: self.materials.len(),
            all_fit_lanes: self.pair_table.iter().flatten().all(|m| m.fits_lanes()),
            all_single: crate::state::all_lone(&self.particles.bodies.count),
            one_material: one_material(&self.particles.bodies.material),
            any_breakable: self.pair_table.iter().flatten().any(|m| m.breakable),
            dt: self.dt,
            pieces: self.pieces,
            max_overlap: self.max_overlap_fraction,
            kick,
        };
        let (b, s) = (&mut self.particles.bodies, &self.particles.spheres);
        #[cfg(test)]
        if self.every_wall_sphere {
            self.wall_near.swept = false;
        }
        let ws = WallStep::new(&self.walls, self.time, &self.wall_near);
        let (too_deep, non_finite) =
            forces::contact_forces(team, &ctx, b, &mut self.absorbed, &s.body, &mut self.nlist, &mut self.contact_scratch, &ws, &mut self.wall_contacts);
        self.wall_near.swept = ws.sweeps();
        if too_deep {
            return Err(self.overlap_error());
        }
        wall_contacts::wall_loads(&mut self.walls, self.contact_scratch.walls());
        Ok(non_finite)
    }

    /// Tavares: break bodies whose contact energy reached their fracture energy; damage those
    /// whose stressing event has ended (energy below half its peak). True if any body broke.
    fn update_breakage(&mut self) -> bool {
        // Only bodies of a breakable material have a finite fracture energy: without one, the
        // loop over every body (serial, ~1 % of a two-thread step of a bed) has nothing to test.
        if self.materials.iter().all(|m| m.breakage.is_none()) {
            return false;
        }
        let b = &mut self.particles.bodies;
        let mut broken = Vec::new();
        for i in 0..b.len() {
            if !b.fracture_energy[i].is_finite() {
                continue;
            }
            let t = self.materials[b.material[i] as usize].breakage.as_ref().unwrap();
            let e_now = self.absorbed[i] / b.mass[i];
            // event_peak ≥ 0: an event is loading or holding, with that peak; < 0: the last
            // event has ended and the energy is still falling from −event_peak. Only rising
            // energy can break or start an event, so unloading is never counted twice.
            let p = b.event_peak[i];
            let rising = if p >= 0.0 { e_now > p } else { e_now > -p };
            if rising && e_now >= b.fracture_energy[i] {
                broken.push((i, e_now));
            } else if rising {
                b.event_peak[i] = e_now;
            } else if p < 0.0 {
                b.event_peak[i] = -e_now;
            } else if e_now < 0.5 * p {
                if p >= t.e_min {
                    let d = breakage::damage(p / b.fracture_energy[i], t.gamma);
                    b.fracture_energy[i] *= 1.0 - d;
                    b.damage[i] = 1.0 - (1.0 - b.damage[i]) * (1.0 - d);
                }
                b.event_peak[i] = -e_now;
            }
        }
        !broken.is_empty() && self.break_bodies(&broken)
    }

    /// Replace each broken body by its fragments (fines leave the domain); true if any was replaced.
    fn break_bodies(&mut self, broken: &[(usize, f64)]) -> bool {
        struct Replacement {
            fragments: Vec<progeny::Fragment>,
            vel: Vec3,
            omega: Vec3,
            com: Vec3,
            material: u32,
        }
        let mut replacements: Vec<Replacement> = Vec::new();
        let mut taken: Vec<(Vec3, f64)> = Vec::new();
        let mut removed = vec![false; self.particles.bodies.len()];
        for &(i, e_abs) in broken {
            let b = &self.particles.bodies;
            let s = &self.particles.spheres;
            let mat = &self.materials[b.material[i] as usize];
            let t = mat.breakage.as_ref().unwrap();
            let d = b.diameter[i];
            let t10 = t.t10(d, e_abs);
            let (masses, _) = progeny::fragment_masses(b.mass[i], d, t10, t.d_min);
            let first = b.first[i] as usize;
            let own: Vec<usize> = (first..first + b.count[i] as usize).collect();
            let parent: Vec<(Vec3, f64)> = own.iter().map(|&k| (s.pos[k], s.radius[k])).collect();
            // Spheres near the parent: its neighbour-list partners, both directions.
            let mut near: Vec<usize> = Vec::new();
            self.nlist.reverse_index();
            for &k in &own {
                let nl = &self.nlist;
                near.extend(nl.partner[nl.start[k] as usize..nl.start[k + 1] as usize].iter().map(|&j| j as usize));
                near.extend(nl.rslot[nl.rstart[k] as usize..nl.rstart[k + 1] as usize].iter().map(|&q| nl.owner[q as usize] as usize));
            }
            let mut counter = 0u64;
            let (seed, id) = (self.seed, b.id[i]);
            let rand = || {
                counter += 1;
                rng::uniform(seed, id, rng::STREAM_PROGENY, counter)
            };
            let walls = &self.walls;
            // Allowed overlap of a new fragment with anything around it: 1 % of its radius.
            let clear = |p: Vec3, r: f64| {
                let tol = 0.01 * r;
                let spheres_ok = near.iter().all(|&j| norm(sub(p, s.pos[j])) >= r + s.radius[j] - tol)
                    && taken.iter().all(|(q, rq)| norm(sub(p, *q)) >= r + rq - tol);
                let mut hits = Vec::new();
                let mut scratch = MeshScratch::default();
                let walls_ok = walls.iter().filter(|w| w.enabled).all(|w| {
                    hits.clear();
                    w.hits(p, r, &mut scratch, &mut hits);
                    hits.iter().all(|h| h.overlap <= tol)
                });
                spheres_ok && walls_ok
            };
            let Some(fragments) = progeny::place(&masses, mat.density, &parent, rand, clear) else {
                continue;
            };
            taken.extend(fragments.iter().map(|f| (f.center, f.contact_radius)));
            let fines = b.mass[i] - fragments.iter().map(|f| f.mass).sum::<f64>();
            self.fines_mass += fines;
            self.breakage_log.push(BreakageEvent {
                time: self.time,
                parent_id: id,
                parent_diameter: d,
                absorbed_energy: e_abs,
                t10,
                n_fragments: fragments.len() as u32,
                fines_mass: fines,
            });
            removed[i] = true;
            replacements.push(Replacement { fragments, vel: b.vel[i], omega: b.omega[i], com: b.pos[i], material: b.material[i] });
        }
        if replacements.is_empty() {
            return false;
        }
        let keep: Vec<usize> = (0..removed.len()).filter(|&i| !removed[i]).collect();
        self.keep_bodies(&keep);
        for r in replacements {
            // Fragments move with the parent's rigid motion: no kinetic energy is created beyond
            // the difference in how the parent's mass is spread among them.
            for f in r.fragments {
                let v = add(r.vel, cross(r.omega, sub(f.center, r.com)));
                let inertia = 0.4 * f.mass * f.contact_radius * f.contact_radius;
                self.push_fragment(f.center, f.contact_radius, f.mass, inertia, f.diameter, r.material, v, r.omega);
            }
        }
        true
    }

    #[allow(clippy::too_many_arguments)]
    fn push_fragment(&mut self, c: Vec3, r: f64, mass: f64, inertia: f64, d: f64, material: u32, v: Vec3, w: Vec3) {
        self.push_body(BodySpec {
            pos: c,
            vel: v,
            omega: w,
            orient: QUAT_IDENTITY,
            mass,
            inertia: [inertia; 3],
            material,
            diameter: d,
            fracture_energy: f64::INFINITY,
            spheres: vec![(ZERO, r)],
        });
        let last = self.particles.bodies.len() - 1;
        self.particles.bodies.force[last] = scale(self.gravity, mass);
        // Fragments join a run whose forces are otherwise valid.
        self.forces_valid = true;
    }

    fn overlap_error(&self) -> SimError {
        let s = &self.particles.spheres;
        let b = &self.particles.bodies;
        let frac = self.max_overlap_fraction;
        for k in 0..self.nlist.len() {
            let (i, j) = (self.nlist.owner[k] as usize, self.nlist.partner[k] as usize);
            let ov = s.radius[i] + s.radius[j] - norm(sub(s.pos[i], s.pos[j]));
            if ov > frac * s.radius[i].min(s.radius[j]) {
                return SimError::Unstable(format!(
                    "overlap {:.3e} m between body ids {} and {} exceeds {} of the smaller radius at step {}, time {:.6e} s: lower dt or check the input",
                    ov, b.id[s.body[i] as usize], b.id[s.body[j] as usize], frac, self.step, self.time
                ));
            }
        }
        for (si, contacts) in self.wall_contacts.iter().enumerate() {
            for c in contacts {
                let ov = c.history.overlap;
                if ov > frac * s.radius[si] {
                    return SimError::Unstable(format!(
                        "overlap {:.3e} m between body id {} and wall {} exceeds {} of its radius at step {}, time {:.6e} s: lower dt, slow the wall, or check the geometry",
                        ov, b.id[s.body[si] as usize], c.wall, frac, self.step, self.time
                    ));
                }
            }
        }
        SimError::Unstable(format!("excessive overlap at step {}", self.step))
    }

    // ----- observables -----

    pub fn kinetic_energy(&self) -> f64 {
        let b = &self.particles.bodies;
        let mut e = 0.0;
        for i in 0..b.len() {
            e += 0.5 * b.mass[i] * norm2(b.vel[i]) + 0.5 * dot(b.omega[i], b.ang_mom[i]);
        }
        e
    }

    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    pub fn wall_contacts(&self) -> &[SphereWallContacts] {
        &self.wall_contacts
    }

    /// Neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.nlist.builds
    }

    /// Number of sphere pairs in contact and their mean overlap (m).
    pub fn contact_statistics(&self) -> (usize, f64) {
        let s = &self.particles.spheres;
        let mut n = 0;
        let mut sum = 0.0;
        for k in 0..self.nlist.len() {
            let (i, j) = (self.nlist.owner[k] as usize, self.nlist.partner[k] as usize);
            let ov = s.radius[i] + s.radius[j] - norm(sub(s.pos[i], s.pos[j]));
            if ov > 0.0 {
                n += 1;
                sum += ov;
            }
        }
        (n, if n > 0 { sum / n as f64 } else { 0.0 })
    }

    /// Rebuild derived caches after loading from a checkpoint.
    pub(crate) fn after_load(&mut self) {
        self.particles.centre_lone_spheres();
        self.particles.pack();
        self.pair_table.clear();
        self.prepare_pair_table();
        self.contact_scratch = ContactScratch::default();
        self.refresh_balance = PartBalance::default();
        let radius = &self.particles.spheres.radius;
        self.wall_near = if self.nlist.ref_pos.len() == radius.len() {
            wall_contacts::near_walls(&self.nlist.ref_pos, radius, &self.walls, self.skin)
        } else {
            wall_contacts::NearWalls::of(vec![u64::MAX; radius.len()])
        };
    }
}

/// Whether every body is of the same material (`body_material`, one a body).
fn one_material(body_material: &[u32]) -> bool {
    let first = body_material.first().copied().unwrap_or(0);
    // Folded rather than short-circuited, as `all_lone` is.
    body_material.iter().fold(true, |all, &k| all & (k == first))
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;
    use crate::geometry::{BoxInside, Plane, Velocity};
    use crate::material::RollingModel;
    use crate::part_balance::PASSES;
    use crate::shape::union_mass_properties;

    /// A simulation under gravity with wheat (material 0) and steel (1), and a three-sphere
    /// grain with its mass properties.
    fn wheat_and_steel() -> (Simulation, [[f64; 4]; 3], MassProperties) {
        let mut sim = Simulation::new([0.0, 0.0, -9.81], 3).unwrap();
        let m = sim.add_material(Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap()).unwrap();
        let w = sim.add_material(Material::new("steel", 7800.0, 8e10, 0.3).unwrap()).unwrap();
        let it = Interaction::new(0.405, 0.322, 0.039, RollingModel::Cdt, 0.0).unwrap();
        sim.set_interaction(m, m, it.clone()).unwrap();
        sim.set_interaction(m, w, it).unwrap();
        let grain = [[-1.5e-3, 0.0, 0.0, 1.1e-3], [0.0, 0.0, 0.0, 1.4e-3], [1.5e-3, 0.0, 0.0, 1.1e-3]];
        let props = union_mass_properties(&grain, 100).unwrap();
        (sim, grain, props)
    }

    #[test]
    fn a_lone_sphere_sits_at_its_bodys_centre_however_it_was_made() {
        // A one-sphere clump off the origin of its own frame: its centre of mass, worked out as
        // the first moment over the volume, is a rounding away from the sphere's centre.
        let (mut sim, _, _) = wheat_and_steel();
        let lone = [[0.123456, -0.3, 0.7, 1.3e-3]];
        let props = union_mass_properties(&lone, 100).unwrap();
        assert_ne!(sub([0.123456, -0.3, 0.7], props.center_of_mass), ZERO, "the case this guards against");
        sim.add_clump(&lone, &props, [0.01, 0.0, 0.1], quat_normalize([1.0, 0.2, 0.3, 0.1]), 0, [0.1, 0.0, 0.0], [3.0, -2.0, 5.0]).unwrap();
        sim.add_sphere([0.02, 0.0, 0.1], 1e-3, 0, ZERO, [0.0, 40.0, 0.0]).unwrap();
        assert_eq!(sim.particles.spheres.offset, vec![ZERO; 2]);
        sim.run(20, |_, _| true).unwrap();
        assert_eq!(sim.particles.spheres.pos, sim.particles.bodies.pos, "each sphere at its body's centre");
        // A state kept before offsets were zeroed: zeroed as it is loaded.
        sim.particles.spheres.offset[0] = [1e-19, 0.0, -2e-19];
        let dir = std::env::temp_dir().join(format!("graindem-lone-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("lone.ckpt");
        crate::io::checkpoint::save(&sim, &path).unwrap();
        let loaded = crate::io::checkpoint::load(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(loaded.particles.spheres.offset, vec![ZERO; 2]);
    }

    #[test]
    fn the_states_arrays_lie_in_one_region_once_stepped_added_to_or_loaded() {
        let (mut sim, grain, props) = wheat_and_steel();
        let add = |sim: &mut Simulation, k: usize| {
            sim.add_clump(&grain, &props, [0.01 * k as f64, 0.0, 0.1], [1.0, 0.0, 0.0, 0.0], 0, ZERO, ZERO).unwrap();
        };
        (0..20).for_each(|k| add(&mut sim, k));
        assert!(!sim.particles.is_packed());
        sim.run(2, |_, _| true).unwrap();
        assert!(sim.particles.is_packed());
        (20..40).for_each(|k| add(&mut sim, k)); // past the room of an eighth: the arrays leave
        assert!(!sim.particles.is_packed());
        sim.run(2, |_, _| true).unwrap();
        assert!(sim.particles.is_packed());
        let dir = std::env::temp_dir().join(format!("graindem-packed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("packed.ckpt");
        crate::io::checkpoint::save(&sim, &path).unwrap();
        let mut loaded = crate::io::checkpoint::load(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(loaded.particles.is_packed());
        assert_eq!(loaded.particles.bodies.pos, sim.particles.bodies.pos);
    }

    /// Three-sphere grains and single spheres (body k a grain where `is_grain(k)`) falling into a
    /// box, in parts of a few spheres.
    fn falling_grains(is_grain: impl Fn(u32) -> bool) -> Simulation {
        let (mut sim, grain, props) = wheat_and_steel();
        let (m, w) = (0, 1);
        for k in 0..90u32 {
            let (ix, iy, iz) = (k % 4, (k / 4) % 4, k / 16);
            let p = [ix as f64 * 5e-3 + 3e-3, iy as f64 * 5e-3 + 3e-3, iz as f64 * 4e-3 + 3e-3];
            if is_grain(k) {
                sim.add_clump(&grain, &props, p, quat_normalize([1.0, 0.1 * k as f64, 0.3, -0.2]), m, ZERO, ZERO).unwrap();
            } else {
                sim.add_sphere(p, 1.4e-3, m, [0.0, 0.0, -0.1], ZERO).unwrap();
            }
        }
        sim.add_wall(WallShape::Box(BoxInside { lo: ZERO, hi: [0.021, 0.021, 0.05], open: [false; 6] }), w).unwrap();
        sim.pieces = LoopPieces { pairs: 16, items: 16 };
        sim
    }

    /// Each sphere's key that survives a reorder (its body's id and its place in the body), with
    /// the tangential histories of its pairs and its wall contacts' histories.
    fn histories(sim: &Simulation) -> (std::collections::BTreeMap<((u64, u32), (u64, u32)), Vec3>, std::collections::BTreeMap<(u64, u32), Vec<(u32, Vec3)>>) {
        let (b, s, nl) = (&sim.particles.bodies, &sim.particles.spheres, &sim.nlist);
        let key = |k: usize| {
            let i = s.body[k] as usize;
            (b.id[i], k as u32 - b.first[i])
        };
        let pairs = (0..nl.len()).filter(|&e| nl.history[e].tangential != ZERO).map(|e| ((key(nl.owner[e] as usize), key(nl.partner[e] as usize)), nl.history[e].tangential)).collect();
        let walls = (0..s.pos.len()).filter(|&k| !sim.wall_contacts[k].is_empty()).map(|k| (key(k), sim.wall_contacts[k].iter().map(|c| (c.wall, c.history.tangential)).collect())).collect();
        (pairs, walls)
    }

    #[test]
    fn removed_bodies_leave_the_others_with_their_contact_histories() {
        // Grains and spheres settling in a box, mid-way: many pairs and wall contacts carry a
        // tangential displacement. Taking out every fifth body keeps each other pair's and wall
        // contact's history as it was, and drops those of the removed bodies.
        let mut sim = falling_grains(|k| k % 2 == 0);
        let steps = (0.12 / sim.dt()) as u64;
        sim.run(steps, |_, _| true).unwrap();
        let (pairs, walls) = histories(&sim);
        let b = &sim.particles.bodies;
        let gone: Vec<u64> = b.id.iter().copied().filter(|id| id % 5 == 0).collect();
        let mass: f64 = (0..b.len()).filter(|&i| b.id[i] % 5 == 0).map(|i| b.mass[i]).sum();
        let n = b.len();
        assert_eq!(sim.remove_bodies(&gone).unwrap(), mass);
        assert_eq!(sim.particles.bodies.len(), n - gone.len());
        assert!(sim.particles.bodies.id.iter().all(|id| id % 5 != 0));
        let kept = |id: u64| id % 5 != 0;
        let expected_pairs: std::collections::BTreeMap<_, _> = pairs.iter().filter(|(k, _)| kept(k.0 .0) && kept(k.1 .0)).map(|(k, v)| (*k, *v)).collect();
        let expected_walls: std::collections::BTreeMap<_, _> = walls.iter().filter(|(k, _)| kept(k.0)).map(|(k, v)| (*k, v.clone())).collect();
        assert!(expected_pairs.len() > 5 && expected_pairs.len() < pairs.len(), "{} of {} pairs with a history kept", expected_pairs.len(), pairs.len());
        assert!(!expected_walls.is_empty() && expected_walls.len() < walls.len());
        let (after_pairs, after_walls) = histories(&sim);
        assert_eq!(after_pairs, expected_pairs);
        assert_eq!(after_walls, expected_walls);
        sim.run(100, |_, _| true).unwrap();
        // An id not in the run: refused by number, nothing removed.
        let n = sim.particles.bodies.len();
        let err = sim.remove_bodies(&[1, 5]).unwrap_err().to_string();
        assert!(err.contains("id 5"), "{err}");
        assert_eq!(sim.particles.bodies.len(), n);
        assert_eq!(sim.remove_bodies(&[]).unwrap(), 0.0);
        // The default time step follows the smallest sphere left.
        let (mut sim, _, _) = wheat_and_steel();
        sim.add_sphere([0.0, 0.0, 0.0], 2e-3, 0, ZERO, ZERO).unwrap();
        let small = sim.add_sphere([0.1, 0.0, 0.0], 0.2e-3, 0, ZERO, ZERO).unwrap();
        let dt_small = sim.dt();
        sim.remove_bodies(&[small]).unwrap();
        assert!(sim.dt() > 5.0 * dt_small && sim.dt() == sim.default_dt(), "dt {} after {}", sim.dt(), dt_small);
        let dt = sim.dt();
        let last = sim.particles.bodies.id.clone();
        sim.remove_bodies(&last).unwrap();
        assert_eq!(sim.dt(), dt, "an empty run keeps its step");
    }

    #[test]
    fn a_thicker_skin_builds_the_list_anew() {
        // Two spheres 0.5 mm apart closing at 0.2 m/s, the list built with a 0.1 mm skin, which
        // leaves their pair out; then a 2 mm skin, which lets each move 1 mm before the next
        // build. Kept, the thin list would let them pass through each other.
        let (mut sim, _, _) = wheat_and_steel();
        sim.gravity = ZERO;
        let r = 1e-3;
        sim.add_sphere([0.0, 0.0, 0.0], r, 0, [0.1, 0.0, 0.0], ZERO).unwrap();
        sim.add_sphere([2.0 * r + 0.5e-3, 0.0, 0.0], r, 0, [-0.1, 0.0, 0.0], ZERO).unwrap();
        sim.set_skin(0.1e-3).unwrap();
        sim.run(1, |_, _| true).unwrap();
        assert_eq!(sim.nlist.len(), 0);
        sim.set_skin(2e-3).unwrap();
        // 0.25 mm each to meet, at 0.1 m/s: 2.5 ms; the contact lasts well under a millisecond
        let steps = (5e-3 / sim.dt()) as u64;
        sim.run(steps, |_, _| true).unwrap();
        let v = &sim.particles.bodies.vel;
        assert!(v[0][0] < 0.0 && v[1][0] > 0.0, "the spheres bounced: {v:?}");
        assert!(sim.set_skin(-1e-3).is_err() && sim.set_skin(f64::NAN).is_err());
    }

    #[test]
    fn results_do_not_depend_on_where_the_parts_are_cut() {
        // On two threads, before each chunk the first part of both passes is said to have
        // taken nine times as long as the second: the next pass cuts it shorter, and the cuts
        // then drift back with the measured times. One thread has no cuts at all.
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut sim = falling_grains(|k| k % 2 == 0);
                let skew = |balance: &mut PartBalance, build| {
                    let cuts = balance.current().to_vec();
                    if cuts.len() == 3 {
                        balance.restart(&cuts, build, threads);
                        for _ in 0..PASSES {
                            balance.add([Duration::from_millis(9), Duration::from_millis(1)]);
                        }
                    }
                };
                let mut first_cuts = Vec::new();
                for _ in 0..30 {
                    skew(sim.contact_scratch.balance_mut(), sim.nlist.builds);
                    skew(&mut sim.refresh_balance, sim.nlist.builds);
                    sim.run(1, |_, _| true).unwrap();
                    first_cuts.extend(sim.contact_scratch.balance_mut().current().get(1).copied().filter(|_| threads > 1));
                    sim.run(99, |_, _| true).unwrap();
                }
                (sim.particles.bodies.pos.clone(), sim.particles.bodies.ang_mom.clone(), first_cuts)
            })
        };
        let (p1, l1, _) = run(1);
        let (p2, l2, cuts) = run(2);
        assert!(p1 == p2 && l1 == l2, "positions or angular momenta differ with the cuts moved");
        let (lo, hi) = (cuts.iter().min().unwrap(), cuts.iter().max().unwrap());
        // Half way to a cut at 5/9 of the first part: about 0.78 of it.
        assert!(cuts.len() == 30 && lo * 8 < hi * 7, "the cuts moved: {cuts:?}");
    }

    #[test]
    fn wall_passes_over_the_spheres_in_reach_give_the_bits_of_passes_over_all() {
        // A lid above the grains, out of every sphere's reach at the first list build, comes
        // down onto the top ones (a moving wall: every sphere is tested), stops, and is then
        // removed; on two threads, each wall pass once over every sphere and once over the
        // spheres in reach where it may.
        let run = |every: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
            let mut sim = falling_grains(|k| k % 3 != 0);
            sim.every_wall_sphere = every;
            let s = &sim.particles.spheres;
            let top = (0..s.pos.len()).map(|k| s.pos[k][2] + s.radius[k]).fold(0.0, f64::max);
            let lid = sim.add_wall(WallShape::Plane(Plane { point: [0.0, 0.0, top + 2.5e-4], normal: [0.0, 0.0, -1.0] }), 1).unwrap();
            let mut loads = Vec::new();
            pool.install(|| {
                sim.run(1, |_, _| true).unwrap();
                assert!(sim.wall_near.mask.iter().all(|m| m & (1 << lid) == 0), "the lid starts out of reach");
                sim.wall_mut(lid).unwrap().motion.velocity = Velocity::Constant([0.0, 0.0, -0.2]);
                sim.run(1000, |s, _| { loads.push(s.walls[lid as usize].force); true }).unwrap();
                sim.wall_mut(lid).unwrap().motion.velocity = Velocity::Constant(ZERO);
                sim.run(500, |s, _| { loads.push(s.walls[lid as usize].force); true }).unwrap();
                let near = &sim.wall_near;
                assert!(every || (near.swept && near.spheres.len() < near.mask.len() / 2), "the static walls' passes skip the spheres out of reach");
                sim.remove_wall(lid).unwrap();
                sim.run(300, |s, _| { loads.push(s.walls[0].force); true }).unwrap();
            });
            let b = &sim.particles.bodies;
            (b.pos.clone(), b.vel.clone(), b.ang_mom.clone(), loads)
        };
        let (every, near) = (run(true), run(false));
        let touched = |steps: std::ops::Range<usize>| near.3[steps].iter().filter(|f| f[2] > 0.0).count();
        assert!(touched(0..1000) > 10 && touched(1000..1500) > 10, "grains hit the lid, moving and stopped");
        assert_eq!(every, near);
    }

    #[test]
    fn list_updates_give_the_bits_of_whole_builds() {
        // Three layers of spheres resting in a box, just touching, and three grains thrown
        // into them from above: most list updates are then for the grains and the spheres
        // they push. With the list updated around the moved spheres and with it built whole
        // at every update, on one thread and on two, the same bits (the arrays kept in their
        // order: reorders come every so many updates, and updates are more frequent).
        let (mut bed, grain, props) = wheat_and_steel();
        let (m, w) = (0, 1);
        let (r, gap) = (1.4e-3, 2.0 * 1.4e-3 * (1.0 - 1e-4));
        for k in 0..147 {
            let (ix, iy, iz) = (k % 7, (k / 7) % 7, k / 49);
            bed.add_sphere([r + gap * ix as f64, r + gap * iy as f64, r * (1.0 - 1e-4) + gap * iz as f64], r, m, ZERO, ZERO).unwrap();
        }
        for n in 0..3 {
            let at = [5e-3 + 4e-3 * n as f64, 6e-3 + 3e-3 * n as f64, 3.0 * gap + 2.5e-3];
            bed.add_clump(&grain, &props, at, quat_normalize([1.0, 0.2 * n as f64, 0.3, 0.1]), m, [0.3, 0.2 - 0.2 * n as f64, -0.6], ZERO).unwrap();
        }
        let side = 7.0 * gap;
        bed.add_wall(WallShape::Box(BoxInside { lo: ZERO, hi: [side, side, 0.05], open: [false; 6] }), w).unwrap();
        bed.pieces = LoopPieces { pairs: 16, items: 16 };
        bed.keep_order = true;
        let run = |whole: bool, threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut sim = bed.clone();
            sim.whole_lists = whole;
            pool.install(|| sim.run(3000, |_, _| true)).unwrap();
            let b = &sim.particles.bodies;
            ((b.pos.clone(), b.vel.clone(), b.ang_mom.clone(), sim.walls[0].force), sim.nlist.ref_pos.clone())
        };
        let (whole, whole_refs) = run(true, 1);
        for threads in [1, 2] {
            let (updated, refs) = run(false, threads);
            assert_eq!(updated, whole, "{threads} threads");
            // A whole build moves every reference: had no update been partial, the spheres
            // would end with the same references.
            assert!(refs != whole_refs, "the list was updated around the moved spheres");
        }
    }

    #[test]
    fn every_spheres_orientation_is_normalised_at_every_step() {
        // Spinning spheres in free flight, grains among them, in parts that end on a sphere:
        // each sphere's orientation is its turns of every step, each normalised, as taken one
        // at a time.
        let (mut sim, grain, props) = wheat_and_steel();
        for k in 0..11 {
            let (p, f) = ([0.01 * k as f64, 0.0, 0.1], k as f64);
            if k % 4 == 3 {
                sim.add_clump(&grain, &props, p, QUAT_IDENTITY, 0, ZERO, [f, 2.0, -1.0]).unwrap();
            } else {
                sim.add_sphere(p, 1e-3, 0, [0.0, 0.0, 0.1], [40.0 * f - 150.0, 30.0, 7.0 * f]).unwrap();
            }
        }
        sim.pieces = LoopPieces { pairs: 1, items: 3 };
        let steps = 40;
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut run = sim.clone();
            pool.install(|| run.run(steps, |_, _| true)).unwrap();
            let b = &run.particles.bodies;
            for i in (0..b.len()).filter(|&i| b.count[i] == 1) {
                // No torque in flight: L and so ω = L / I are those of the start.
                let w = scale(sim.particles.bodies.ang_mom[i], 1.0 / b.inertia[i][0]);
                let q = (0..steps).fold(QUAT_IDENTITY, |q, _| quat_renormalize(quat_mul(quat_from_rotvec(scale(w, run.dt)), q)));
                assert_eq!(b.orient[i], q, "sphere body {i}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_body_whose_state_is_no_longer_finite_stops_the_run() {
        // Eleven spheres apart in free flight, in parts of three, on one and two threads: one
        // of them is given an infinite or NaN velocity or spin (past the checks of
        // set_body_state, as a blown-up contact would); the step says which body.
        let (mut sim, _, _) = wheat_and_steel();
        for k in 0..11 {
            sim.add_sphere([0.01 * k as f64, 0.0, 0.1], 1e-3, 0, ZERO, ZERO).unwrap();
        }
        sim.pieces = LoopPieces { pairs: 1, items: 3 };
        sim.run(2, |_, _| true).unwrap();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            for (body, bad) in [(0, [f64::INFINITY, 0.0, 0.0]), (5, [0.0, f64::NAN, 0.0]), (10, [0.0, 0.0, f64::NEG_INFINITY])] {
                for spin in [false, true] {
                    let mut run = sim.clone();
                    let b = &mut run.particles.bodies;
                    if spin {
                        b.ang_mom[body] = bad;
                    } else {
                        b.vel[body] = bad;
                    }
                    let id = b.id[body];
                    match pool.install(|| run.run(3, |_, _| true)) {
                        Err(SimError::Unstable(m)) => assert!(m.contains("non-finite") && m.contains(&format!("body id {id} ")), "{m}"),
                        other => panic!("body {body} (spin {spin}, {threads} threads): {:?}", other.map(|_| ())),
                    }
                }
                // A position no longer finite before the run's first forces (they are worked
                // out anew, as after bodies were removed): refused before any step is taken.
                let mut run = sim.clone();
                run.particles.bodies.pos[body] = bad;
                run.forces_valid = false;
                let (id, step) = (run.particles.bodies.id[body], run.step);
                match pool.install(|| run.run(3, |_, _| true)) {
                    Err(SimError::Unstable(m)) => assert!(m.contains("non-finite") && m.contains(&format!("body id {id} ")) && run.step == step, "{m} (step {})", run.step),
                    other => panic!("body {body} (position, {threads} threads): {:?}", other.map(|_| ())),
                }
            }
        }
    }

    #[test]
    fn pairs_of_two_materials_side_by_side_in_the_lanes_each_get_their_own_law() {
        // Two touching pairs at rest, one of wheat and one of a material ten times stiffer, so
        // that both fall in one vector of the lanes: each pair's force is the Hertz force of
        // its own materials, 4/3 E* √R* δ^1.5 (no damping at rest). The overlap, from
        // positions of ~1e-2 m, is known to ~1e-18 m of its 1e-6: 1e-9 leaves room for that.
        let mut sim = Simulation::new(ZERO, 1).unwrap();
        let soft = Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap();
        let hard = Material::new("pea", 1300.0, 6.484e8, 0.3).unwrap();
        let (ms, mh) = (sim.add_material(soft.clone()).unwrap(), sim.add_material(hard.clone()).unwrap());
        let it = Interaction::new(0.405, 0.322, 0.039, RollingModel::Cdt, 0.0).unwrap();
        for (a, b) in [(ms, ms), (mh, mh), (ms, mh)] {
            sim.set_interaction(a, b, it.clone()).unwrap();
        }
        let (r, delta) = (2e-3, 1e-6);
        // Each pair's first sphere, by id: the list's build may reorder the bodies.
        let firsts = [(0.01, ms), (0.03, mh)].map(|(x, m)| {
            let id = sim.add_sphere([x, 0.01, 0.01], r, m, ZERO, ZERO).unwrap();
            sim.add_sphere([x + 2.0 * r - delta, 0.01, 0.01], r, m, ZERO, ZERO).unwrap();
            id
        });
        sim.run(0, |_, _| true).unwrap();
        for (id, m) in firsts.into_iter().zip([&soft, &hard]) {
            let (e_star, _) = crate::contact::effective_moduli(m, m);
            let hertz = 4.0 / 3.0 * e_star * (0.5 * r).sqrt() * delta.powf(1.5);
            let k = sim.particles.bodies.id.iter().position(|&i| i == id).unwrap();
            let f = sim.particles.bodies.force[k];
            assert!((f[0] + hertz).abs() < 1e-9 * hertz && f[1] == 0.0 && f[2] == 0.0, "{}: {f:?} against -{hertz:e} N", m.name);
        }
    }

    #[test]
    fn one_material_is_every_body_of_the_same() {
        assert!(one_material(&[1, 1, 1]) && one_material(&[0]) && one_material(&[]));
        assert!(!one_material(&[0, 0, 1, 0]) && !one_material(&[2, 0]));
    }

    #[test]
    fn passes_built_for_avx2_give_the_bits_of_the_portable_build() {
        // Runs of four grains (turned side by side) between single spheres, on two threads.
        let run = |portable: bool| {
            crate::lanes::PORTABLE.store(portable, std::sync::atomic::Ordering::SeqCst);
            let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
            let mut sim = falling_grains(|k| k % 5 != 4);
            pool.install(|| sim.run(600, |_, _| true)).unwrap();
            crate::lanes::PORTABLE.store(false, std::sync::atomic::Ordering::SeqCst);
            let b = &sim.particles.bodies;
            (b.pos.clone(), b.vel.clone(), b.ang_mom.clone(), b.orient.clone(), sim.walls[0].force)
        };
        let (portable, built) = (run(true), run(false));
        assert!(built.4 != ZERO, "the box is reached");
        assert_eq!(portable, built);
    }
}
