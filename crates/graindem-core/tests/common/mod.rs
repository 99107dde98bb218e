//! Builders shared by the verification tests.
#![allow(dead_code)]
use graindem_core::geometry::{Plane, WallShape};
use graindem_core::math::*;
use graindem_core::{Interaction, Material, RollingModel, Simulation};

pub const PI: f64 = std::f64::consts::PI;

/// Material from Young's modulus (Pa), Poisson ratio and density, as Chung & Ooi give them.
pub fn material(name: &str, young: f64, poisson: f64, density: f64) -> Material {
    Material::new(name, density, young / (2.0 * (1.0 + poisson)), poisson).unwrap()
}

/// A wall that does not deform: shear modulus 1e15 Pa (the largest accepted).
pub fn rigid(poisson: f64) -> Material {
    Material::new("rigid", 7800.0, 1e15, poisson).unwrap()
}

pub fn interaction(e: f64, mu: f64) -> Interaction {
    Interaction::new(e, mu, 0.0, RollingModel::Cdt, 0.0).unwrap()
}

pub struct Impact {
    pub sim: Simulation,
    pub sphere: u64,
}

/// A sphere of radius r touching (not yet overlapping) a rigid plane z = 0 from above, moving
/// with velocity v and spin w; no gravity.
pub fn sphere_on_plane(m: Material, r: f64, v: Vec3, w: Vec3, e: f64, mu: f64) -> Impact {
    let mut sim = Simulation::new(ZERO, 1).unwrap();
    let a = sim.add_material(m).unwrap();
    let b = sim.add_material(rigid(0.3)).unwrap();
    sim.set_interaction(a, b, interaction(e, mu)).unwrap();
    let sphere = sim.add_sphere([0.0, 0.0, r * (1.0 + 1e-9)], r, a, v, w).unwrap();
    sim.add_wall(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), b).unwrap();
    Impact { sim, sphere }
}

/// Hertz reference for an elastic impact: (max force N, max overlap m, contact time s).
pub fn hertz_impact(e_star: f64, r_star: f64, m_star: f64, v: f64) -> (f64, f64, f64) {
    let dmax = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let fmax = 4.0 / 3.0 * e_star * r_star.sqrt() * dmax.powf(1.5);
    // t_c = 2 δmax/v ∫₀¹ dx/√(1 − x^2.5); the integrable edge at x = 1 is removed by x = 1 − u².
    let n = 200_000;
    let mut integral = 0.0;
    for k in 0..n {
        let u = (k as f64 + 0.5) / n as f64;
        let x: f64 = 1.0 - u * u;
        integral += 2.0 * u / (1.0 - x.powf(2.5)).sqrt() / n as f64;
    }
    (fmax, dmax, 2.0 * dmax / v * integral)
}

/// Effective modulus of two materials given by Young's modulus.
pub fn e_star(y1: f64, n1: f64, y2: f64, n2: f64) -> f64 {
    1.0 / ((1.0 - n1 * n1) / y1 + (1.0 - n2 * n2) / y2)
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Run until the body has separated from every contact after touching one; returns the
/// (steps in contact, peak |force on body|, peak overlap with the plane z = 0 or None).
pub fn run_through_contact(sim: &mut Simulation, max_steps: u64) -> (u64, f64, f64) {
    let mut in_contact = 0u64;
    let mut peak_f: f64 = 0.0;
    let mut peak_overlap: f64 = 0.0;
    let mut touched = false;
    for _ in 0..max_steps {
        sim.run(1, |_, _| true).unwrap();
        let b = &sim.particles.bodies;
        let f = norm(b.force[0]);
        let touching = f > 0.0;
        if touching {
            touched = true;
            in_contact += 1;
            peak_f = peak_f.max(f);
            let r = sim.particles.spheres.radius[0];
            peak_overlap = peak_overlap.max(r - b.pos[0][2]);
        } else if touched {
            break;
        }
    }
    (in_contact, peak_f, peak_overlap)
}
