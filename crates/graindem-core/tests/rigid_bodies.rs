//! Rigid multi-sphere bodies: free rotation, walls and meshes, determinism and restart.
mod common;
use common::*;
use graindem_core::geometry::{Plane, TriMesh, WallShape};
use graindem_core::io::checkpoint;
use graindem_core::math::*;
use graindem_core::shape::{union_mass_properties, DEFAULT_RESOLUTION};
use graindem_core::{Interaction, Material, RollingModel, Simulation};

fn wheat() -> Material {
    Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap()
}

/// An asymmetric clump (three unequal spheres, not collinear) spinning torque-free keeps |L|
/// (exactly: no torque ever changes it) and its kinetic energy to O((ω dt)²): with ω dt ≈ 2π/2000
/// that is ≤ 1e-5 (measured 1.7e-7); the bound 1e-4 over 50 rotation periods allows for the constant.
#[test]
fn torque_free_asymmetric_body_conserves_energy_and_momentum() {
    let spheres = [[0.0, 0.0, 0.0, 1.0e-3], [1.2e-3, 0.0, 0.0, 0.7e-3], [0.0, 0.9e-3, 0.3e-3, 0.5e-3]];
    let props = union_mass_properties(&spheres, DEFAULT_RESOLUTION).unwrap();
    let pm = props.principal_moments;
    assert!(pm[1] - pm[0] > 0.05 * pm[0] && pm[2] - pm[1] > 0.05 * pm[1], "moments must differ: {pm:?}");
    let mut sim = Simulation::new(ZERO, 1).unwrap();
    // No contacts here: a soft material only lifts the Rayleigh bound on dt.
    let m = sim.add_material(Material::new("soft", 1300.0, 1e4, 0.3).unwrap()).unwrap();
    // Spin mostly about the intermediate axis plus a perturbation: the hardest, tumbling case.
    let w0 = [3.0, 20.0, 2.0];
    sim.add_clump(&spheres, &props, ZERO, QUAT_IDENTITY, m, ZERO, w0).unwrap();
    let period = 2.0 * PI / norm(w0);
    sim.set_dt(period / 2000.0).unwrap();
    let l0 = sim.particles.bodies.ang_mom[0];
    let e0 = sim.kinetic_energy();
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        sim.run(2000, |_, _| true).unwrap();
        worst = worst.max(rel(sim.kinetic_energy(), e0));
    }
    let l1 = sim.particles.bodies.ang_mom[0];
    assert!(norm(sub(l1, l0)) <= 1e-14 * norm(l0), "L drifted: {l0:?} -> {l1:?}");
    assert!(worst < 1e-4, "kinetic energy error {worst}");
    // And the body really tumbled: ω changed direction in the world frame.
    let w1 = sim.particles.bodies.omega[0];
    assert!(norm(sub(w1, w0)) > 0.1 * norm(w0), "ω {w0:?} -> {w1:?}: the body should tumble");
    println!("worst relative kinetic-energy error over 50 periods: {worst:.2e}");
}

/// The union's mass properties converge: an ellipsoid-like 5-sphere clump at the default
/// resolution agrees with a 4× finer grid to 1e-5 (volume) and 1e-4 (inertia).
#[test]
fn union_integration_converges() {
    let s: Vec<[f64; 4]> = (0..5).map(|k| [(k as f64 - 2.0) * 1e-3, 0.0, 0.0, 1.5e-3 - 0.2e-3 * (k as f64 - 2.0).abs()]).collect();
    let a = union_mass_properties(&s, DEFAULT_RESOLUTION).unwrap();
    let b = union_mass_properties(&s, 4 * DEFAULT_RESOLUTION).unwrap();
    assert!(rel(a.volume, b.volume) < 1e-5);
    for k in 0..3 {
        assert!(rel(a.principal_moments[k], b.principal_moments[k]) < 1e-4);
    }
}

fn rolling_sphere(use_mesh: bool) -> Vec3 {
    let r = 2e-3;
    let mut sim = Simulation::new([0.0, 0.0, -9.81], 1).unwrap();
    let a = sim.add_material(wheat()).unwrap();
    let b = sim.add_material(rigid(0.3)).unwrap();
    sim.set_interaction(a, b, Interaction::new(0.4, 0.4, 0.05, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    // Rolls along x, crossing the diagonal edge x = y of the two triangles.
    sim.add_sphere([-0.02, -0.01, r], r, a, [0.3, 0.0, 0.0], [0.0, 0.3 / r, 0.0]).unwrap();
    if use_mesh {
        let v = vec![[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]];
        let t = vec![[0, 1, 2], [0, 2, 3]];
        sim.add_wall(WallShape::Mesh(TriMesh::new(v, t).unwrap()), b).unwrap();
    } else {
        sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
    }
    sim.run(40_000, |_, _| true).unwrap();
    sim.particles.bodies.pos[0]
}

/// A sphere rolling across the shared edge of a flat two-triangle mesh follows the plane's
/// trajectory: one contact at a time, no double count at the edge (a double contact would
/// double the normal force and throw the sphere up).
#[test]
fn sphere_rolls_across_mesh_edge_as_on_plane() {
    let on_plane = rolling_sphere(false);
    let on_mesh = rolling_sphere(true);
    assert!(on_plane[0] > 0.0, "the sphere must have crossed the edge: {on_plane:?}");
    assert!(norm(sub(on_plane, on_mesh)) < 1e-9, "{on_plane:?} vs {on_mesh:?}");
}

/// A bed of settling clumps and spheres in a box, its rolling resistance by `rolling`.
fn bed(seed: u64, rolling: RollingModel) -> Simulation {
    let mut sim = Simulation::new([0.0, 0.0, -9.81], seed).unwrap();
    let m = sim.add_material(wheat()).unwrap();
    let w = sim.add_material(rigid(0.25)).unwrap();
    let it = Interaction::new(0.405, 0.322, 0.039, rolling, 0.3).unwrap();
    sim.set_interaction(m, m, it.clone()).unwrap();
    sim.set_interaction(m, w, it).unwrap();
    let grain = [[-1.5e-3, 0.0, 0.0, 1.1e-3], [0.0, 0.0, 0.0, 1.4e-3], [1.5e-3, 0.0, 0.0, 1.1e-3]];
    let props = union_mass_properties(&grain, 100).unwrap();
    let mut k = 0u64;
    for ix in 0..5 {
        for iy in 0..5 {
            for iz in 0..6 {
                let p = [ix as f64 * 5e-3 + 3e-3, iy as f64 * 5e-3 + 3e-3, iz as f64 * 5e-3 + 3e-3];
                let jitter = ((k * 2654435761) % 1000) as f64 * 1e-6;
                let q = quat_normalize([1.0, jitter * 300.0, 0.3, -0.2]);
                if k % 2 == 0 {
                    sim.add_clump(&grain, &props, add(p, [jitter, 0.0, 0.0]), q, m, ZERO, ZERO).unwrap();
                } else {
                    sim.add_sphere(add(p, [0.0, jitter, 0.0]), 1.4e-3, m, [0.0, 0.0, -0.1], ZERO).unwrap();
                }
                k += 1;
            }
        }
    }
    sim.add_wall(WallShape::Box(graindem_core::geometry::BoxInside { lo: ZERO, hi: [0.026, 0.026, 0.05], open: [false; 6] }), w).unwrap();
    sim
}

/// Bit-identical results with 1, 2 and 3 threads (one thread walks the pair list once, adding
/// each pair to its bodies; more cut it into parts, with pairs crossing between parts computed
/// apart: every body must see the same additions in the same order), with the constant rolling
/// torque and with the elastic one, whose list keeps a rolling history per pair.
#[test]
fn results_do_not_depend_on_thread_count() {
    for rolling in [RollingModel::Cdt, RollingModel::Epsd] {
        thread_counts_agree(rolling);
    }
}

fn thread_counts_agree(rolling: RollingModel) {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sim = bed(3, rolling);
            // Pieces this small split a bed of 150 bodies between the threads.
            sim.pieces = graindem_core::parallel::LoopPieces { pairs: 16, items: 16 };
            sim.run(4000, |_, _| true).unwrap();
            (sim.particles.bodies.pos.clone(), sim.particles.bodies.omega.clone())
        })
    };
    let (p1, w1) = run(1);
    for threads in [2, 3] {
        let (p, w) = run(threads);
        assert!(p1 == p && w1 == w, "positions or spins differ between 1 and {threads} threads ({rolling:?})");
    }
}

/// A checkpoint taken mid-run continues bit-identically to the uninterrupted run.
#[test]
fn checkpoint_continues_bit_identically() {
    let dir = std::env::temp_dir().join(format!("graindem-ck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bed.ckpt");
    let mut a = bed(5, RollingModel::Cdt);
    a.run(2500, |_, _| true).unwrap();
    assert!(a.contact_statistics().0 > 0, "contacts must exist at the save point");
    checkpoint::save(&a, &path).unwrap();
    a.run(1500, |_, _| true).unwrap();
    let mut b = checkpoint::load(&path).unwrap();
    b.run(1500, |_, _| true).unwrap();
    assert!(a.particles.bodies.pos == b.particles.bodies.pos);
    assert!(a.particles.bodies.ang_mom == b.particles.bodies.ang_mom);
    assert_eq!(a.time, b.time);
    std::fs::remove_dir_all(&dir).ok();
}

/// A step above the Rayleigh time is refused; an exploding overlap stops the run with the body id.
#[test]
fn unsafe_steps_are_refused_or_stopped() {
    let mut sim = bed(1, RollingModel::Cdt);
    let tr = sim.rayleigh_time();
    let err = sim.set_dt(1.01 * tr).unwrap_err().to_string();
    assert!(err.contains("Rayleigh") && err.contains("dt"), "{err}");
    // Two spheres placed almost on top of each other at speed: overlap beyond half a radius.
    let mut s2 = Simulation::new(ZERO, 1).unwrap();
    let m = s2.add_material(wheat()).unwrap();
    s2.set_interaction(m, m, Interaction::new(0.5, 0.3, 0.0, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    s2.add_sphere(ZERO, 1e-3, m, ZERO, ZERO).unwrap();
    s2.add_sphere([1.2e-3, 0.0, 0.0], 1e-3, m, ZERO, ZERO).unwrap();
    let err = s2.run(1, |_, _| true).unwrap_err().to_string();
    assert!(err.contains("overlap") && err.contains("body ids 0 and 1") && err.contains("step"), "{err}");
}

/// Regression: a 5-sphere wheat grain squeezed between plates at the default step spun up about
/// its long axis (10 dashpots on one low-inertia mode) and the plate forces stopped balancing.
/// Up to 500 N it must stay still, with equal and opposite plate loads.
#[test]
fn clump_between_plates_does_not_spin_up() {
    let grain = [
        [-0.00194935, 0.0, 0.0, 0.00122565],
        [-0.000974676, 0.0, 0.0, 0.00147779],
        [0.0, 0.0, 0.0, 0.00155277],
        [0.000974676, 0.0, 0.0, 0.00147779],
        [0.00194935, 0.0, 0.0, 0.00122565],
    ];
    let props = union_mass_properties(&grain, 200).unwrap();
    let mut sim = Simulation::new([0.0, 0.0, -9.81], 1).unwrap();
    let m = sim.add_material(Material::new("wheat", 3050.0, 6.484e7, 0.42).unwrap()).unwrap();
    let iron = sim.add_material(Material::new("iron", 7500.0, 4.5e10, 0.25).unwrap()).unwrap();
    sim.set_interaction(m, iron, Interaction::new(0.399, 0.426, 0.179, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    let t = 0.00155277;
    sim.add_clump(&grain, &props, [0.0, 0.0, t], QUAT_IDENTITY, m, ZERO, ZERO).unwrap();
    let bottom = sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), iron).unwrap();
    let top = sim.add_wall(WallShape::Plane(Plane { point: [0.0, 0.0, 2.0 * t + 2e-5], normal: [0.0, 0.0, -1.0] }), iron).unwrap();
    sim.wall_mut(top).unwrap().motion.velocity = graindem_core::geometry::Velocity::Constant([0.0, 0.0, -0.025]);
    sim.max_overlap_fraction = 0.9;
    while sim.walls[top as usize].force[2] < 500.0 {
        sim.run(100, |_, _| true).unwrap();
        let w = norm(sim.particles.bodies.omega[0]);
        assert!(w < 1.0, "spin {w} rad/s at {} N", sim.walls[top as usize].force[2]);
        let (ft, fb) = (sim.walls[top as usize].force[2], sim.walls[bottom as usize].force[2]);
        // Quasi-static once loaded: the loads differ by the grain's weight and inertia only.
        if ft > 1.0 {
            assert!((ft + fb).abs() < 0.01 * ft, "plate loads {ft} and {fb} do not balance");
        }
    }
}
