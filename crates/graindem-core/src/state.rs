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
    /// Centre in the body's principal frame, relative to its centre of mass: zero for a body of
    /// one sphere (the refresh moves such a sphere to its body's centre without reading it).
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
    #[inline(always)]
    pub fn omega_from_body_momentum<T: Real>(orient: [T; 4], inertia: [T; 3], lb: [T; 3]) -> [T; 3] {
        rotate(orient, [lb[0] / inertia[0], lb[1] / inertia[1], lb[2] / inertia[2]])
    }
    /// L = Q I Qᵀ ω.
    #[inline]
    pub fn momentum_from_omega(orient: Quat, inertia: Vec3, w: Vec3) -> Vec3 {
        let wb = rotate_inv(orient, w);
        rotate(orient, [wb[0] * inertia[0], wb[1] * inertia[1], wb[2] * inertia[2]])
    }
}

/// Whether every body of `count` (their sphere counts) is a lone sphere. Folded rather than
/// short-circuited: one vector compare per several bodies.
#[inline]
pub(crate) fn all_lone(count: &[u32]) -> bool {
    count.iter().fold(true, |all, &c| all & (c == 1))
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
        let single = s.spheres.len() == 1;
        for (off, r) in s.spheres {
            // A lone sphere's centre is its body's centre of mass (worked out as a clump's, it
            // can come out a rounding away): its offset is zero, which the refresh relies on.
            let off = if single { ZERO } else { off };
            self.spheres.body.push(bi);
            self.spheres.offset.push(off);
            self.spheres.radius.push(r);
            self.spheres.pos.push(add(s.pos, rotate(s.orient, off)));
        }
        id
    }

    /// Zero offsets for the bodies of one sphere (see [`Spheres::offset`]), for a state written
    /// before that was kept.
    pub(crate) fn centre_lone_spheres(&mut self) {
        let Bodies { first, count, .. } = &self.bodies;
        for (&f, _) in first.iter().zip(count).filter(|(_, &c)| c == 1) {
            self.spheres.offset[f as usize] = ZERO;
        }
    }

    /// Keep the bodies listed in `order` (indices into the current arrays), in that order.
    /// Returns the map old sphere index → new sphere index (u32::MAX for a dropped body's).
    /// The arrays are permuted in place ([`move_in_place`]): a reorder holds no second copy of
    /// any array (a copy of each in turn, then of the whole state before that, set the peak
    /// memory of a bed, measured), and leaves no freed blocks behind.
    pub fn reorder(&mut self, order: &[usize]) -> Vec<u32> {
        let Bodies { id, pos, vel, orient, ang_mom, omega, mass, inertia, material, force, torque, first, count, diameter, fracture_energy, damage, event_peak } =
            &mut self.bodies;
        let Spheres { body, offset, radius, pos: sphere_pos } = &mut self.spheres;
        let mut body_map = vec![u32::MAX; id.len()];
        let mut sphere_map = vec![u32::MAX; body.len()];
        let n_spheres = order.iter().map(|&i| count[i] as usize).sum();
        let (mut new_body, mut new_first) = (Vec::with_capacity(n_spheres), Vec::with_capacity(order.len()));
        for (new_b, &i) in order.iter().enumerate() {
            body_map[i] = new_b as u32;
            new_first.push(new_body.len() as u32);
            let f = first[i] as usize;
            for m in &mut sphere_map[f..f + count[i] as usize] {
                *m = new_body.len() as u32;
                new_body.push(new_b as u32);
            }
        }
        (*body, *first) = (new_body, new_first);
        let mut moves = Moves::new(&sphere_map);
        moves.apply(offset);
        moves.apply(radius);
        moves.apply(sphere_pos);
        let mut moves = Moves::new(&body_map);
        moves.apply(id);
        moves.apply(pos);
        moves.apply(vel);
        moves.apply(orient);
        moves.apply(ang_mom);
        moves.apply(omega);
        moves.apply(mass);
        moves.apply(inertia);
        moves.apply(material);
        moves.apply(force);
        moves.apply(torque);
        moves.apply(count);
        moves.apply(diameter);
        moves.apply(fracture_energy);
        moves.apply(damage);
        moves.apply(event_peak);
        sphere_map
    }
}

/// Moves the elements of `v` to their new places in place: element k to `map[k]`, or, where
/// `map[k]` is u32::MAX, dropped (the kept elements' new places are 0, 1, … in some order).
pub(crate) fn move_in_place<T>(v: &mut Vec<T>, map: &[u32]) {
    Moves::new(map).apply(v);
}

/// The moves of [`move_in_place`], made once for several arrays of the same length.
struct Moves {
    /// A permutation: each element's new place, the dropped ones' past the kept ones.
    to: Vec<u32>,
    kept: usize,
    done: Vec<bool>,
}

impl Moves {
    fn new(map: &[u32]) -> Self {
        let kept = map.iter().filter(|&&m| m != u32::MAX).count();
        let mut tail = kept as u32;
        let to = map
            .iter()
            .map(|&m| {
                if m != u32::MAX {
                    return m;
                }
                tail += 1;
                tail - 1
            })
            .collect();
        Moves { to, kept, done: vec![false; map.len()] }
    }

    /// Follows each cycle of the permutation from its first element: swapping it with the
    /// place it goes to brings the element that belongs at the first element's place next.
    fn apply<T>(&mut self, v: &mut Vec<T>) {
        assert_eq!(v.len(), self.to.len(), "an array of the state has the wrong length");
        self.done.fill(false);
        for start in 0..v.len() {
            if self.done[start] {
                continue; // placed with an earlier cycle
            }
            let mut j = self.to[start] as usize;
            while j != start {
                v.swap(start, j);
                self.done[j] = true;
                j = self.to[j] as usize;
            }
            self.done[start] = true;
        }
        v.truncate(self.kept);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_in_place_follow_the_map_and_drop_the_unmapped() {
        let mut v: Vec<String> = ["a", "b", "c", "d", "e", "f"].map(String::from).to_vec();
        // a → 2, b dropped, c → 0, d → 3, e dropped, f → 1: two cycles once the dropped go last
        move_in_place(&mut v, &[2, u32::MAX, 0, 3, u32::MAX, 1]);
        assert_eq!(v, ["c", "f", "a", "d"]);
        let mut w = vec![10, 11, 12];
        move_in_place(&mut w, &[0, 1, 2]);
        assert_eq!(w, [10, 11, 12]);
        move_in_place(&mut w, &[1, 2, 0]);
        assert_eq!(w, [12, 10, 11]);
    }
}
