//! Contact-law checks beyond Chung & Ooi: restitution over its whole range, rolling
//! resistance, energy conservation and the series stiffness of a sphere between two plates.
mod common;
use common::*;
use graindem_core::geometry::{Plane, WallShape};
use graindem_core::math::*;
use graindem_core::{Interaction, Material, RollingModel, Simulation};

fn wheat() -> Material {
    Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap()
}

/// Restitution of a drop on a plane and the number of steps the contact lasted, with dt the
/// elastic contact time over `steps_per_contact` (None: the default step, 20 % of the Rayleigh
/// time). Also checks the force is never attractive.
fn drop_restitution(e: f64, steps_per_contact: Option<f64>) -> (f64, u32) {
    let r = 2e-3;
    let v = 1.0;
    let mut imp = sphere_on_plane(wheat(), r, [0.0, 0.0, -v], ZERO, e, 0.3);
    if let Some(n) = steps_per_contact {
        let wall = rigid(0.3);
        let es = e_star(wheat().young(), 0.42, wall.young(), 0.3);
        let mass = 1300.0 * 4.0 / 3.0 * PI * r.powi(3);
        let (_, _, tc) = hertz_impact(es, r, mass, v);
        imp.sim.set_dt(tc / n).unwrap();
    }
    let mut touched = 0;
    for _ in 0..200_000 {
        imp.sim.run(1, |_, _| true).unwrap();
        let fz = imp.sim.particles.bodies.force[0][2];
        assert!(fz >= 0.0, "attractive normal force {fz} at e = {e}");
        if fz > 0.0 {
            touched += 1;
        } else if touched > 0 {
            break;
        }
    }
    (imp.sim.particles.bodies.vel[0][2] / v, touched)
}

/// The measured coefficient is what users calibrate: within 1 % for e = 0.2 … 1.0 at 50 steps
/// per contact. e = 0.1 needs 65: the dashpot force ∝ δ^¼·v rises with infinite slope at
/// first touch, so the step error of the impulse falls only like dt^1.25 and, relative to a
/// rebound of 0.1·v, is ten times larger than at e = 1 (measured: −1.15 % at 49 steps,
/// −0.96 % at 66, −0.57 % at 133).
#[test]
fn restitution_within_one_percent_when_contact_is_resolved() {
    for k in 1..=10 {
        let e = k as f64 / 10.0;
        let min_steps = if k == 1 { 65 } else { 50 };
        // Damped contacts are shorter than the elastic one: refine until enough steps are taken.
        let mut n = 50.0;
        let (got, steps) = loop {
            let (got, steps) = drop_restitution(e, Some(n));
            if steps >= min_steps {
                break (got, steps);
            }
            n *= min_steps as f64 / steps as f64 * 1.02;
        };
        assert!(steps < min_steps + 10, "e = {e}: resolution overshoot ({steps} steps)");
        assert!(rel(got, e) < 0.01, "e = {e}: got {got} with {steps} steps in contact");
    }
}

/// At the default step (20 % of T_R, about 8 steps per wheat–steel contact at 1 m/s) the error
/// grows; it is printed for the record and bounded at 10 %, above which the default would mislead.
#[test]
fn restitution_at_default_step() {
    for k in 1..=10 {
        let e = k as f64 / 10.0;
        let (got, steps) = drop_restitution(e, None);
        println!("default dt: e = {e:.1} -> {got:.4} ({:+.2} %, {steps} steps in contact)", 100.0 * (got / e - 1.0));
        assert!(rel(got, e) < 0.10, "e = {e}: got {got}");
    }
}

/// Sphere–sphere head-on impact gives back e too (same law through m* and R*).
#[test]
fn restitution_between_spheres() {
    for &e in &[0.1, 0.405, 0.9] {
        let r = 2e-3;
        let mut sim = Simulation::new(ZERO, 1).unwrap();
        let m = sim.add_material(wheat()).unwrap();
        sim.set_interaction(m, m, Interaction::new(e, 0.3, 0.0, RollingModel::Cdt, 0.0).unwrap()).unwrap();
        sim.add_sphere([-r * (1.0 + 1e-9), 0.0, 0.0], r, m, [0.5, 0.0, 0.0], ZERO).unwrap();
        sim.add_sphere([0.5 * r * (1.0 + 1e-9), 0.0, 0.0], 0.5 * r, m, [-0.5, 0.0, 0.0], ZERO).unwrap();
        let (m1, m2) = (1300.0 * 4.0 / 3.0 * PI * r.powi(3), 1300.0 * 4.0 / 3.0 * PI * (0.5 * r).powi(3));
        let (_, _, tc) = hertz_impact(e_star(wheat().young(), 0.42, wheat().young(), 0.42), r / 3.0, m1 * m2 / (m1 + m2), 1.0);
        sim.set_dt(tc / 100.0).unwrap();
        sim.run(400, |_, _| true).unwrap();
        let b = &sim.particles.bodies;
        let (i, j) = (sim.body_index(0).unwrap(), sim.body_index(1).unwrap());
        let got = (b.vel[j][0] - b.vel[i][0]) / 1.0;
        assert!(rel(got, e) < 0.01, "e = {e}: got {got}");
    }
}

/// Elastic, frictionless bouncing under gravity: total energy after ten bounces within 0.1 %
/// at the default step (velocity Verlet has no secular drift; the residual is the O(dt²)
/// error of each contact).
#[test]
fn elastic_bouncing_conserves_energy() {
    let r = 2e-3;
    let mut sim = Simulation::new([0.0, 0.0, -9.81], 1).unwrap();
    let a = sim.add_material(wheat()).unwrap();
    let b = sim.add_material(rigid(0.3)).unwrap();
    sim.set_interaction(a, b, Interaction::new(1.0, 0.0, 0.0, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    sim.add_sphere([0.0, 0.0, 0.02], r, a, ZERO, ZERO).unwrap();
    sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
    let energy = |s: &Simulation| s.kinetic_energy() + s.particles.bodies.mass[0] * 9.81 * s.particles.bodies.pos[0][2];
    let e0 = energy(&sim);
    let mut bounces = 0;
    let mut was_touching = false;
    while bounces < 10 {
        sim.run(1, |_, _| true).unwrap();
        let touching = sim.particles.bodies.force[0][2] > sim.particles.bodies.mass[0] * -9.81 + 1e-12;
        if was_touching && !touching {
            bounces += 1;
            let err = (energy(&sim) - e0).abs() / e0;
            assert!(err < 1e-3, "bounce {bounces}: energy error {err}");
        }
        was_touching = touching;
    }
}

/// A sphere rolling on a plane under the constant-torque model decelerates at (5/7) μr g.
#[test]
fn cdt_rolling_deceleration() {
    let (r, mu_r, g, v0): (f64, f64, f64, f64) = (2e-3, 0.05, 9.81, 0.2);
    let mut sim = Simulation::new([0.0, 0.0, -g], 1).unwrap();
    let a = sim.add_material(wheat()).unwrap();
    let b = sim.add_material(rigid(0.3)).unwrap();
    sim.set_interaction(a, b, Interaction::new(0.3, 0.5, mu_r, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    // Resting on the plane with its static overlap, rolling without slip.
    let kn_overlap = (1300.0 * 4.0 / 3.0 * PI * r.powi(3) * g / (4.0 / 3.0 * e_star(wheat().young(), 0.42, rigid(0.3).young(), 0.3) * r.sqrt())).powf(2.0 / 3.0);
    sim.add_sphere([0.0, 0.0, r - kn_overlap], r, a, [v0, 0.0, 0.0], [0.0, v0 / r, 0.0]).unwrap();
    sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
    let dt = sim.dt();
    sim.run((0.02 / dt) as u64, |_, _| true).unwrap();
    let (t0, v_a) = (sim.time, sim.particles.bodies.vel[0][0]);
    sim.run((0.2 / dt) as u64, |_, _| true).unwrap();
    let (t1, v_b) = (sim.time, sim.particles.bodies.vel[0][0]);
    let decel = (v_a - v_b) / (t1 - t0);
    let expected = 5.0 / 7.0 * mu_r * g;
    assert!(rel(decel, expected) < 0.02, "deceleration {decel} vs {expected}");
}

/// EPSD: a ball on a slope stays when tanθ ≤ μr and rolls away when tanθ > μr.
#[test]
fn epsd_ball_on_slope() {
    let (r, mu_r, g): (f64, f64, f64) = (2e-3, 0.1, 9.81);
    for (tan_theta, should_rest) in [(0.08, true), (0.12, false)] {
        let th = f64::atan(tan_theta);
        let mut sim = Simulation::new([g * th.sin(), 0.0, -g * th.cos()], 1).unwrap();
        let a = sim.add_material(wheat()).unwrap();
        let b = sim.add_material(rigid(0.3)).unwrap();
        sim.set_interaction(a, b, Interaction::new(0.3, 0.8, mu_r, RollingModel::Epsd, 0.3).unwrap()).unwrap();
        sim.add_sphere([0.0, 0.0, r * 0.999], r, a, ZERO, ZERO).unwrap();
        sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
        let dt = sim.dt();
        sim.run((0.3 / dt) as u64, |_, _| true).unwrap();
        let v = sim.particles.bodies.vel[0][0];
        if should_rest {
            assert!(v.abs() < 1e-4, "tanθ = {tan_theta}: still moving at {v} m/s");
        } else {
            // Rolling freely would reach (5/7) g sinθ t; resisted it still accelerates.
            assert!(v > 0.01, "tanθ = {tan_theta}: should roll, v = {v} m/s");
        }
    }
}

/// A sphere squeezed quasi-statically between two plates: two Hertz contacts in series,
/// F = (√2/3) E* √R Δ^1.5 with Δ the total approach.
#[test]
fn sphere_between_two_plates_is_hertz_in_series() {
    let r = 2e-3;
    let mut sim = Simulation::new(ZERO, 1).unwrap();
    let a = sim.add_material(wheat()).unwrap();
    let b = sim.add_material(rigid(0.3)).unwrap();
    sim.set_interaction(a, b, Interaction::new(0.5, 0.3, 0.0, RollingModel::Cdt, 0.0).unwrap()).unwrap();
    sim.add_sphere([0.0, 0.0, r], r, a, ZERO, ZERO).unwrap();
    sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
    let top = sim.add_wall(WallShape::Plane(Plane { point: [0.0, 0.0, 2.0 * r], normal: [0.0, 0.0, -1.0] }), b).unwrap();
    let speed = 2e-3; // m/s: the damping force stays < 1e-3 of the elastic one.
    sim.wall_mut(top).unwrap().motion.velocity = graindem_core::geometry::Velocity::Constant([0.0, 0.0, -speed]);
    let es = e_star(wheat().young(), 0.42, rigid(0.3).young(), 0.3);
    let dt = sim.dt();
    let mut checked = 0;
    for _ in 0..40 {
        sim.run((0.01 * r / speed / dt) as u64, |_, _| true).unwrap();
        let approach = -sim.walls[top as usize].motion.displacement[2];
        let expected = 2f64.sqrt() / 3.0 * es * r.sqrt() * approach.powf(1.5);
        let f = sim.walls[top as usize].force[2];
        if approach > 0.05 * r {
            assert!(rel(f, expected) < 0.02, "approach {approach}: force {f} vs {expected}");
            checked += 1;
        }
    }
    assert!(checked > 20);
}
