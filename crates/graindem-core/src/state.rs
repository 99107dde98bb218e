//! Particle state as structures of arrays: rigid bodies and the spheres they are made of.
//!
//! A body is a single sphere or a multi-sphere clump. Its frame is the principal frame (the
//! inertia tensor is diagonal there), so rotation needs only the three principal moments.
use serde::{Deserialize, Serialize};

use crate::column::{Column, EachColumn, Measure, Packer, SharedRegion};
use crate::math::*;

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct Bodies {
    /// Stable handle: never reused, survives reordering.
    pub id: Column<u64>,
    pub pos: Column<Vec3>,
    pub vel: Column<Vec3>,
    pub orient: Column<Quat>,
    /// Angular momentum in the world frame; ω is derived from it.
    pub ang_mom: Column<Vec3>,
    pub omega: Column<Vec3>,
    pub mass: Column<f64>,
    /// Principal moments of inertia (kg m²).
    pub inertia: Column<Vec3>,
    pub material: Column<u32>,
    pub force: Column<Vec3>,
    pub torque: Column<Vec3>,
    /// First sphere and number of spheres of the body in [`Spheres`].
    pub first: Column<u32>,
    pub count: Column<u32>,
    /// Volume-equivalent diameter (m).
    pub diameter: Column<f64>,
    /// Tavares state: current fracture energy (J/kg, infinite when unbreakable) and damage.
    pub fracture_energy: Column<f64>,
    pub damage: Column<f64>,
    /// Peak specific energy (J/kg) of the stressing event in progress.
    pub event_peak: Column<f64>,
}

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct Spheres {
    pub body: Column<u32>,
    /// Centre in the body's principal frame, relative to its centre of mass: zero for a body of
    /// one sphere (the refresh moves such a sphere to its body's centre without reading it).
    pub offset: Column<Vec3>,
    pub radius: Column<f64>,
    /// Centre in the world frame (updated after every drift).
    pub pos: Column<Vec3>,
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
        macro_rules! for_each {
            ($moves:ident; $($c:ident),*) => { $($moves.apply($c);)* };
        }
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
        // Written over in place: the arrays keep their slots (see [`ParticleState::pack`]).
        body.clear();
        body.extend_from_slice(&new_body);
        first.clear();
        first.extend_from_slice(&new_first);
        let mut moves = Moves::new(&sphere_map);
        for_each!(moves; offset, radius, sphere_pos);
        let mut moves = Moves::new(&body_map);
        for_each!(moves; id, pos, vel, orient, ang_mom, omega, mass, inertia, material, force, torque, count, diameter, fracture_energy, damage, event_peak);
        sphere_map
    }

    /// Lays the state's arrays out one after another in one region of memory, unless they are
    /// already (see [`crate::column`]), with room for an eighth more bodies and spheres. Each
    /// array's old block is freed as soon as it is copied, so the peak is one array's size more.
    pub fn pack(&mut self) {
        if self.bodies.is_empty() || self.is_packed() {
            return;
        }
        let mut measure = Measure::default();
        self.each_column(&mut measure);
        self.each_column(&mut Packer::new(measure.bytes()));
    }

    /// Whether every array lies in one region (what [`ParticleState::pack`] leaves).
    pub(crate) fn is_packed(&mut self) -> bool {
        let mut shared = SharedRegion::default();
        self.each_column(&mut shared);
        shared.all()
    }

    /// `f` on each array, in one order, with its slot's room: an eighth more than its length.
    fn each_column(&mut self, f: &mut impl EachColumn) {
        let Bodies { id, pos, vel, orient, ang_mom, omega, mass, inertia, material, force, torque, first, count, diameter, fracture_energy, damage, event_peak } =
            &mut self.bodies;
        let Spheres { body, offset, radius, pos: sphere_pos } = &mut self.spheres;
        let room = |n: usize| n + n / 8;
        let (nb, ns) = (room(id.len()), room(body.len()));
        macro_rules! each {
            ($cap:expr; $($c:ident),*) => { $(f.column($c, $cap);)* };
        }
        each!(nb; id, pos, vel, orient, ang_mom, omega, mass, inertia, material, force, torque, first, count, diameter, fracture_energy, damage, event_peak);
        each!(ns; body, offset, radius, sphere_pos);
    }
}

/// Moves the elements of `v` to their new places in place: element k to `map[k]`, or, where
/// `map[k]` is u32::MAX, dropped (the kept elements' new places are 0, 1, … in some order).
pub(crate) fn move_in_place<T, A: Truncate<T>>(v: &mut A, map: &[u32]) {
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
    fn apply<T, A: Truncate<T>>(&mut self, v: &mut A) {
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
        v.cut(self.kept);
    }
}

/// An array whose elements [`Moves`] permutes and whose tail it cuts: a `Vec`, or a column of
/// the state.
pub(crate) trait Truncate<T>: std::ops::DerefMut<Target = [T]> {
    fn cut(&mut self, len: usize);
}

impl<T> Truncate<T> for Vec<T> {
    fn cut(&mut self, len: usize) {
        self.truncate(len)
    }
}

impl<T: Copy> Truncate<T> for Column<T> {
    fn cut(&mut self, len: usize) {
        self.truncate(len)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clump(x: f64, spheres: usize) -> BodySpec {
        let spheres = (0..spheres).map(|k| ([0.001 * k as f64, 0.0, 0.0], 0.001)).collect();
        BodySpec { pos: [x, 0.0, 0.0], vel: ZERO, omega: [0.0, 0.0, x], orient: [1.0, 0.0, 0.0, 0.0], mass: 1.0, inertia: [1.0, 2.0, 3.0], material: 0, diameter: 0.002, fracture_energy: f64::INFINITY, spheres }
    }

    #[test]
    fn a_packed_state_keeps_its_values_and_its_region_through_growth_and_reorders() {
        let mut s = ParticleState::default();
        for k in 0..40 {
            s.push(clump(k as f64, 1 + k % 3));
        }
        let before = (s.bodies.pos.to_vec(), s.bodies.ang_mom.to_vec(), s.spheres.pos.to_vec(), s.spheres.body.to_vec());
        assert!(!s.is_packed());
        s.pack();
        assert!(s.is_packed());
        assert_eq!((s.bodies.pos.to_vec(), s.bodies.ang_mom.to_vec(), s.spheres.pos.to_vec(), s.spheres.body.to_vec()), before);
        // the room of an eighth: five more bodies of one sphere fit in their slots
        for k in 40..45 {
            s.push(clump(k as f64, 1));
        }
        assert!(s.is_packed());
        // a reorder rewrites the sphere → body map and the first spheres in place
        let order: Vec<usize> = (0..45).rev().collect();
        s.reorder(&order);
        assert!(s.is_packed());
        assert_eq!(s.bodies.pos[0], [44.0, 0.0, 0.0]);
        for i in 0..45 {
            let f = s.bodies.first[i] as usize;
            assert!(s.spheres.body[f..f + s.bodies.count[i] as usize].iter().all(|&b| b == i as u32));
        }
        assert_eq!(s.spheres.pos[s.bodies.first[0] as usize], [44.0, 0.0, 0.0]);
        // past the room the arrays leave, and the next pack brings them together again
        for k in 45..60 {
            s.push(clump(k as f64, 2));
        }
        assert!(!s.is_packed());
        s.pack();
        assert!(s.is_packed());
        assert_eq!(s.bodies.len(), 60);
        assert_eq!(s.spheres.pos[s.bodies.first[0] as usize], [44.0, 0.0, 0.0]);
        assert_eq!(s.spheres.pos[s.bodies.first[59] as usize], [59.0, 0.0, 0.0]);
    }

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
