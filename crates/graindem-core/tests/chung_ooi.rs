//! Chung & Ooi (2011), "Benchmark tests for verifying discrete element modelling codes at
//! particle impact level", Granular Matter 13:643–656 — all eight tests against their analytic
//! references. Tolerance 2 % unless a test says otherwise; every contact is resolved with
//! ≥ 100 steps (the references are continuum solutions, the step error is then < 0.1 %).
mod common;
use common::*;
use graindem_core::math::*;
use graindem_core::Simulation;

/// Test 1: two equal spheres head-on at ±10 m/s, elastic; force, overlap and duration vs Hertz.
#[test]
fn test1_elastic_head_on_spheres() {
    for (young, nu, rho, published) in [(48e9, 0.20, 2800.0, Some((10.70e3, 274.1e-6, 40.3e-6))), (20e9, 0.25, 2500.0, None)] {
        let r = 0.010;
        let mut sim = Simulation::new(ZERO, 1).unwrap();
        let m = sim.add_material(material("m", young, nu, rho)).unwrap();
        sim.set_interaction(m, m, interaction(1.0, 0.35)).unwrap();
        sim.add_sphere([-r * (1.0 + 1e-9), 0.0, 0.0], r, m, [10.0, 0.0, 0.0], ZERO).unwrap();
        sim.add_sphere([r * (1.0 + 1e-9), 0.0, 0.0], r, m, [-10.0, 0.0, 0.0], ZERO).unwrap();
        let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
        let (fref, dref, tref) = hertz_impact(e_star(young, nu, young, nu), r / 2.0, mass / 2.0, 20.0);
        if let Some((fp, dp, tp)) = published {
            assert!(rel(fref, fp) < 0.005 && rel(dref, dp) < 0.005 && rel(tref, tp) < 0.005, "reference off the paper's values");
        }
        sim.set_dt(tref / 400.0).unwrap();
        let mut steps = 0;
        let (mut fmax, mut dmax): (f64, f64) = (0.0, 0.0);
        let mut touched = false;
        for _ in 0..2000 {
            sim.run(1, |_, _| true).unwrap();
            let b = &sim.particles.bodies;
            let overlap = 2.0 * r - (b.pos[1][0] - b.pos[0][0]);
            if overlap > 0.0 {
                touched = true;
                steps += 1;
                fmax = fmax.max(norm(b.force[0]));
                dmax = dmax.max(overlap);
            } else if touched {
                break;
            }
        }
        let tc = steps as f64 * sim.dt();
        assert!(rel(fmax, fref) < 0.02, "max force {fmax} vs {fref}");
        assert!(rel(dmax, dref) < 0.02, "max overlap {dmax} vs {dref}");
        assert!(rel(tc, tref) < 0.02, "contact time {tc} vs {tref}");
        // Elastic: speeds come back.
        let v = sim.particles.bodies.vel[0][0];
        assert!(rel(-v, 10.0) < 1e-3, "rebound speed {v}");
    }
}

/// Test 2: sphere R = 0.1 m on a rigid plane at 0.2 m/s, elastic.
#[test]
fn test2_elastic_sphere_on_rigid_plane() {
    for (young, nu, rho, published) in [(70e9, 0.30, 2699.0, Some((11.37e3, 49.7e-6, 732e-6))), (40e9, 0.35, 1800.0, None)] {
        let r = 0.1;
        let mut imp = sphere_on_plane(material("m", young, nu, rho), r, [0.0, 0.0, -0.2], ZERO, 1.0, 0.0);
        let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
        let es = e_star(young, nu, 2.0 * 1e15 * 1.3, 0.3);
        let (fref, dref, tref) = hertz_impact(es, r, mass, 0.2);
        if let Some((fp, dp, tp)) = published {
            assert!(rel(fref, fp) < 0.005 && rel(dref, dp) < 0.005 && rel(tref, tp) < 0.005);
        }
        imp.sim.set_dt(tref / 400.0).unwrap();
        let (steps, fmax, dmax) = run_through_contact(&mut imp.sim, 5000);
        let tc = steps as f64 * imp.sim.dt();
        assert!(rel(fmax, fref) < 0.02, "max force {fmax} vs {fref}");
        assert!(rel(dmax, dref) < 0.02, "max overlap {dmax} vs {dref}");
        assert!(rel(tc, tref) < 0.02, "contact time {tc} vs {tref}");
    }
}

/// Test 3: normal impact at 3.9 m/s with restitution 0.2 … 1: the rebound ratio is the input e.
/// The 1 % at ≥ 50 steps per contact is checked here at 100 steps and in
/// `restitution.rs` at exactly 50.
#[test]
fn test3_restitution_is_returned() {
    for (young, nu, rho) in [(380e9, 0.23, 4000.0), (100e9, 0.25, 7000.0)] {
        for &e in &[0.2, 0.4, 0.6, 0.8, 1.0] {
            let r = 2.5e-3;
            let mut imp = sphere_on_plane(material("m", young, nu, rho), r, [0.0, 0.0, -3.9], ZERO, e, 0.0);
            let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
            let (_, _, tref) = hertz_impact(e_star(young, nu, 2.6e15, 0.3), r, mass, 3.9);
            imp.sim.set_dt(tref / 100.0).unwrap();
            run_through_contact(&mut imp.sim, 5000);
            let vz = imp.sim.particles.bodies.vel[0][2];
            assert!(rel(vz / 3.9, e) < 0.01, "e = {e}: rebound ratio {}", vz / 3.9);
        }
    }
}

/// Oblique impact on a rigid plane: tangential restitution and spin after the contact.
fn oblique(young: f64, nu: f64, rho: f64, r: f64, e: f64, mu: f64, vn: f64, vt: f64, w0: f64) -> (f64, f64, f64) {
    // Sphere moving along +x, spinning about y.
    let mut imp = sphere_on_plane(material("m", young, nu, rho), r, [vt, 0.0, -vn], [0.0, w0, 0.0], e, mu);
    let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
    let (_, _, tref) = hertz_impact(e_star(young, nu, 2.6e15, 0.3), r, mass, vn);
    imp.sim.set_dt(tref / 200.0).unwrap();
    run_through_contact(&mut imp.sim, 20_000);
    let b = &imp.sim.particles.bodies;
    (b.vel[0][0], b.vel[0][2], b.omega[0][1])
}

/// Test 4: impact at angles 5 … 85° from the normal; in gross sliding (tanθ ≥ 3.5μ(1+e))
/// e_t = 1 − μ(1+e)/tanθ and ω' = 2.5μ(1+e)v cosθ/R (spin in the rolling sense).
#[test]
fn test4_oblique_impact_sliding_regime() {
    let mu = 0.092;
    for (young, nu, rho, e) in [(380e9, 0.23, 4000.0, 0.98), (70e9, 0.33, 2700.0, 0.5)] {
        for deg in [5.0f64, 15.0, 25.0, 35.0, 45.0, 55.0, 65.0, 75.0, 85.0] {
            let th = deg.to_radians();
            let (v, r) = (3.9, 2.5e-3);
            let (vn, vt) = (v * th.cos(), v * th.sin());
            let (vx, vz, wy) = oblique(young, nu, rho, r, e, mu, vn, vt, 0.0);
            assert!(rel(vz / vn, e) < 0.01, "normal restitution at {deg}°");
            if th.tan() >= 3.5 * mu * (1.0 + e) * 1.05 {
                let et = 1.0 - mu * (1.0 + e) / th.tan();
                let wref = 2.5 * mu * (1.0 + e) * vn / r;
                assert!(rel(vx / vt, et) < 0.02, "{deg}°: e_t {} vs {et}", vx / vt);
                assert!(rel(wy, wref) < 0.02, "{deg}°: ω' {wy} vs {wref}");
            } else {
                // Sticking at the end: the contact point leaves rolling or slower (|vx − Rω| small).
                assert!(wy > 0.0 && vx > 0.0, "{deg}°: rebound must keep the sense of motion");
            }
        }
    }
}

/// Test 5: vn = 5 m/s, vt = 0.1 … 21 m/s, elastic (e = 1), μ = 0.3; in gross sliding the
/// normalised spin Rω'/(μ vn) reaches 2.5(1 + e) = 5 (the paper's −5 is its sign convention).
/// The friction acts at R − δ/2 from the centre, so the soft polyethylene sphere (δ/R ≈ 2 %)
/// sits about 1 % under the rigid-body limit.
#[test]
fn test5_spin_limit_in_gross_sliding() {
    let (mu, e, vn, r) = (0.3, 1.0, 5.0, 10e-6);
    for (young, nu, rho) in [(208e9, 0.30, 7850.0), (1e9, 0.40, 1400.0)] {
        for vt in [0.1, 1.0, 5.0, 10.0, 15.0, 21.0] {
            let (_, _, wy) = oblique(young, nu, rho, r, e, mu, vn, vt, 0.0);
            let norm_spin = r * wy / (mu * vn);
            if vt / vn >= 3.5 * mu * (1.0 + e) * 1.05 {
                assert!(rel(norm_spin, 2.5 * (1.0 + e)) < 0.02, "vt = {vt}: {norm_spin}");
            } else {
                assert!(norm_spin > 0.0 && norm_spin <= 2.5 * (1.0 + e) * 1.001, "vt = {vt}: {norm_spin}");
            }
        }
    }
}

/// β = −(contact-point tangential velocity after)/(before) for a spinning sphere dropped
/// normally; in the sliding branch β = χ − 1 with χ = 3.5μ(1+e)vn/(Rω0).
fn check_spin_sliding_branch(young: f64, nu: f64, rho: f64) {
    let (mu, e, vn, r) = (0.4, 0.5, 0.2, 0.1);
    for w0 in [0.175, 1.0, 4.0, 8.0, 15.0, 21.0] {
        let (vx, _, wy) = oblique(young, nu, rho, r, e, mu, vn, 0.0, w0);
        // Contact point (bottom) velocity along x: vx − R ω_y.
        let beta = -(vx - r * wy) / (0.0 - r * w0);
        let chi = 3.5 * mu * (1.0 + e) * vn / (r * w0);
        if chi < 0.95 {
            assert!((beta - (chi - 1.0)).abs() < 0.02 * (1.0 - chi).max(0.1), "ω0 = {w0}: β = {beta}, χ − 1 = {}", chi - 1.0);
        } else {
            assert!(beta.abs() < 1.0, "ω0 = {w0}: |β| = {beta} must stay below 1 when sticking");
        }
    }
}

/// Test 6: sphere R = 0.1 m at vn = 0.2 m/s with spin ω0 0.175 … 21 rad/s on a rigid plane.
#[test]
fn test6_spinning_sphere_on_plane() {
    check_spin_sliding_branch(70e9, 0.33, 2700.0);
    check_spin_sliding_branch(2.5e9, 0.40, 1000.0);
}

/// Test 7: two equal spheres at ±0.2 m/s with opposite spins: their contact points move
/// together, so no tangential force: spins unchanged and no tangential velocity.
#[test]
fn test7_opposite_spins_no_tangential_force() {
    for (young, nu, rho) in [(70e9, 0.33, 2700.0), (120e9, 0.35, 8900.0)] {
        let r = 0.1;
        let w = 5.0;
        let mut sim = Simulation::new(ZERO, 1).unwrap();
        let m = sim.add_material(material("m", young, nu, rho)).unwrap();
        sim.set_interaction(m, m, interaction(0.5, 0.4)).unwrap();
        // Along x; spins about z: sphere 1 +ω, sphere 2 −ω moves both contact points along +y.
        sim.add_sphere([-r * (1.0 + 1e-9), 0.0, 0.0], r, m, [0.2, 0.0, 0.0], [0.0, 0.0, w]).unwrap();
        sim.add_sphere([r * (1.0 + 1e-9), 0.0, 0.0], r, m, [-0.2, 0.0, 0.0], [0.0, 0.0, -w]).unwrap();
        let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
        let (_, _, tref) = hertz_impact(e_star(young, nu, young, nu), r / 2.0, mass / 2.0, 0.4);
        sim.set_dt(tref / 200.0).unwrap();
        sim.run(600, |_, _| true).unwrap();
        let b = &sim.particles.bodies;
        assert!(rel(b.omega[0][2], w) < 1e-9 && rel(b.omega[1][2], -w) < 1e-9, "spins {:?}", b.omega);
        assert!(b.vel[0][1].abs() < 1e-9 && b.vel[1][1].abs() < 1e-9, "tangential velocities {:?}", b.vel);
        assert!(rel(-b.vel[0][0], 0.5 * 0.2) < 0.01, "normal restitution");
    }
}

/// Test 8: a R = 0.1 m sphere (0.2 m/s normal, spin ω0) on a R = 0.5 m sphere of 1000× the
/// density at rest; the big sphere is ~10⁵ times heavier, so the sliding branch is test 6's.
#[test]
fn test8_sphere_on_heavy_sphere() {
    for (young, nu, rho) in [(70e9, 0.33, 2700.0), (2.5e9, 0.40, 1000.0)] {
        let (mu, e, vn, r, big) = (0.4, 0.5, 0.2, 0.1, 0.5);
        for w0 in [8.0, 15.0, 21.0] {
            let mut sim = Simulation::new(ZERO, 1).unwrap();
            let a = sim.add_material(material("small", young, nu, rho)).unwrap();
            let b = sim.add_material(material("big", young, nu, 1000.0 * rho)).unwrap();
            sim.set_interaction(a, b, interaction(e, mu)).unwrap();
            sim.add_sphere([0.0, 0.0, (r + big) * (1.0 + 1e-9)], r, a, [0.0, 0.0, -vn], [0.0, w0, 0.0]).unwrap();
            sim.add_sphere([0.0, 0.0, 0.0], big, b, ZERO, ZERO).unwrap();
            let mass = rho * 4.0 / 3.0 * PI * r.powi(3);
            let (_, _, tref) = hertz_impact(e_star(young, nu, young, nu), r * big / (r + big), mass, vn);
            sim.set_dt(tref / 200.0).unwrap();
            sim.run((3.0 * 200.0) as u64, |_, _| true).unwrap();
            let bd = &sim.particles.bodies;
            let i = bd.id.iter().position(|&x| x == 0).unwrap();
            let j = 1 - i;
            // Relative tangential velocity of the small sphere's bottom point against the big one's top.
            let vc = (bd.vel[i][0] - r * bd.omega[i][1]) - (bd.vel[j][0] + big * bd.omega[j][1]);
            let beta = -vc / (-r * w0);
            let chi = 3.5 * mu * (1.0 + e) * vn / (r * w0);
            assert!((beta - (chi - 1.0)).abs() < 0.02 * (1.0 - chi), "ω0 = {w0}: β = {beta}, χ − 1 = {}", chi - 1.0);
        }
    }
}
