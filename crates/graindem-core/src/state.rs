//! Particle state as structures of arrays: rigid bodies and the spheres they are made of.
//!
//! A body is a single sphere or a multi-sphere clump. Its frame is the principal frame (the
//! inertia tensor is diagonal there), so rotation needs only the three principal moments.
use serde::{Deserialize, Serialize};

use crate::math::*;

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct Bodies {
    /// Stable handle: never reused, survives reordering.
    pub id: Vec<u64>,
    pub pos: Vec<Vec3>,
    pub vel: Vec<Vec3>,
    pub orient: Vec<Quat>,
    /// Angular momentum in the world frame; ω is derived from it.
    pub ang_mom: Vec<Vec3>,
    pub omega: Vec<Vec3>,
    pub mass: Vec<f64>,
    /// Principal moments of inertia (kg m²).
    pub inertia: Vec<Vec3>,
    pub material: Vec<u32>,
    pub force: Vec<Vec3>,
    pub torque: Vec<Vec3>,
    /// First sphere and number of spheres of the body in [`Spheres`].
    pub first: Vec<u32>,
    pub count: Vec<u32>,
    /// Volume-equivalent diameter (m).
    pub diameter: Vec<f64>,
    /// Tavares state: current fracture energy (J/kg, infinite when unbreakable) and damage.
    pub fracture_energy: Vec<f64>,
    pub damage: Vec<f64>,
    /// Peak specific energy (J/kg) of the stressing event in progress.
    pub event_peak: Vec<f64>,
}

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct Spheres {
    pub body: Vec<u32>,
    /// Centre in the body's principal frame, relative to its centre of mass.
    pub offset: Vec<Vec3>,
    pub radius: Vec<f64>,
    /// Centre in the world frame (updated after every drift).
    pub pos: Vec<Vec3>,
}

/// Everything needed to create one body.
pub struct BodySpec {
    pub pos: Vec3,
    pub vel: Vec3,
    pub omega: Vec3,
    pub orient: Quat,
    pub mass: f64,
    pub inertia: Vec3,
    pub material: u32,
    pub diameter: f64,
    pub fracture_energy: f64,
    /// (offset in principal frame, radius)
    pub spheres: Vec<(Vec3, f64)>,
}

impl Bodies {
    pub fn len(&self) -> usize {
        self.id.len()
    }
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// ω = Q I⁻¹ Qᵀ L.
    #[inline]
    pub fn omega_from_momentum(orient: Quat, inertia: Vec3, l: Vec3) -> Vec3 {
        Self::omega_from_body_momentum(orient, inertia, rotate_inv(orient, l))
    }
    /// The same from L already in the body frame.
    #[inline]
    pub fn omega_from_body_momentum(orient: Quat, inertia: Vec3, lb: Vec3) -> Vec3 {
        rotate(orient, [lb[0] / inertia[0], lb[1] / inertia[1], lb[2] / inertia[2]])
    }
    /// L = Q I Qᵀ ω.
    #[inline]
    pub fn momentum_from_omega(orient: Quat, inertia: Vec3, w: Vec3) -> Vec3 {
        let wb = rotate_inv(orient, w);
        rotate(orient, [wb[0] * inertia[0], wb[1] * inertia[1], wb[2] * inertia[2]])
    }
}

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct ParticleState {
    pub bodies: Bodies,
    pub spheres: Spheres,
    pub next_id: u64,
}

impl ParticleState {
    pub fn push(&mut self, s: BodySpec) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        let b = &mut self.bodies;
        b.id.push(id);
        b.pos.push(s.pos);
        b.vel.push(s.vel);
        b.orient.push(s.orient);
        b.ang_mom.push(Bodies::momentum_from_omega(s.orient, s.inertia, s.omega));
        b.omega.push(s.omega);
        b.mass.push(s.mass);
        b.inertia.push(s.inertia);
        b.material.push(s.material);
        b.force.push(ZERO);
        b.torque.push(ZERO);
        b.first.push(self.spheres.body.len() as u32);
        b.count.push(s.spheres.len() as u32);
        b.diameter.push(s.diameter);
        b.fracture_energy.push(s.fracture_energy);
        b.damage.push(0.0);
        b.event_peak.push(0.0);
        let bi = (b.id.len() - 1) as u32;
        for (off, r) in s.spheres {
            self.spheres.body.push(bi);
            self.spheres.offset.push(off);
            self.spheres.radius.push(r);
            self.spheres.pos.push(add(s.pos, rotate(s.orient, off)));
        }
        id
    }

    /// Keep the bodies listed in `order` (indices into the current arrays), in that order.
    /// Returns the map old sphere index → new sphere index (u32::MAX for a dropped body's).
    /// The arrays are permuted one at a time, each into one allocation of its final size: a
    /// reorder holds one array's copy beyond the state, not a second state (which set the peak
    /// memory of a 10 000-sphere bed, measured), and leaves no freed blocks of odd sizes behind.
    pub fn reorder(&mut self, order: &[usize]) -> Vec<u32> {
        let Bodies { id, pos, vel, orient, ang_mom, omega, mass, inertia, material, force, torque, first, count, diameter, fracture_energy, damage, event_peak } =
            &mut self.bodies;
        let Spheres { body, offset, radius, pos: sphere_pos } = &mut self.spheres;
        let mut sphere_map = vec![u32::MAX; body.len()];
        let n_spheres = order.iter().map(|&i| count[i] as usize).sum();
        let (mut sphere_order, mut new_body) = (Vec::with_capacity(n_spheres), Vec::with_capacity(n_spheres));
        let mut new_first = Vec::with_capacity(order.len());
        for (new_b, &i) in order.iter().enumerate() {
            new_first.push(sphere_order.len() as u32);
            let f = first[i] as usize;
            for (m, s) in sphere_map[f..f + count[i] as usize].iter_mut().zip(f..) {
                *m = sphere_order.len() as u32;
                sphere_order.push(s);
                new_body.push(new_b as u32);
            }
        }
        (*body, *first) = (new_body, new_first);
        permute(offset, &sphere_order);
        permute(radius, &sphere_order);
        permute(sphere_pos, &sphere_order);
        permute(id, order);
        permute(pos, order);
        permute(vel, order);
        permute(orient, order);
        permute(ang_mom, order);
        permute(omega, order);
        permute(mass, order);
        permute(inertia, order);
        permute(material, order);
        permute(force, order);
        permute(torque, order);
        permute(count, order);
        permute(diameter, order);
        permute(fracture_energy, order);
        permute(damage, order);
        permute(event_peak, order);
        sphere_map
    }
}

/// `v` becomes `v[order[0]], v[order[1]], ...`, in one allocation.
fn permute<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
    *v = order.iter().map(|&i| v[i]).collect();
}
