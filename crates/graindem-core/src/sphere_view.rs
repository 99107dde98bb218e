//! What a contact reads of a sphere and of its body, packed into one 128-byte record per sphere
//! and refreshed once per step. The pair loop then loads two records per pair instead of some
//! twenty values from separate arrays, each behind its own bounds check. A record is aligned
//! to its two cache lines: at the allocator's 16 bytes most records spanned three, and the
//! pair loop's loads of them missed more (aligned, both beds' steps 1.02x faster, measured).
use std::time::{Duration, Instant};

use crate::integrate::{is_isotropic, kick_drift_body, kick_drift_clumps};
use crate::lanes::{on_avx2, WIDTH};
use crate::math::*;
use crate::parallel::{split_mut, IntoParts, PerPart, Team};
use crate::part_balance::PartBalance;
use crate::state::{Bodies, ParticleState};

#[derive(Clone, Copy, Default)]
#[repr(C, align(64))]
pub(crate) struct SphereView {
    /// Centre in the world frame.
    pub pos: Vec3,
    pub radius: f64,
    /// The body's centre of mass (the sphere's centre for a single sphere).
    pub centre: Vec3,
    pub inv_mass: f64,
    pub vel: Vec3,
    /// 1 / the body's smallest principal moment of inertia.
    pub inv_inertia: f64,
    pub omega: Vec3,
    pub material: u32,
    /// The body is this one sphere: every contact force points through its centre of mass.
    pub single: bool,
}
const _: () = assert!(std::mem::size_of::<SphereView>() == 128, "a view is two whole cache lines");

/// A sphere's centre in the world frame from its body's pose and its offset in the body frame.
#[inline]
pub(crate) fn world_position(centre: Vec3, orient: Quat, offset: Vec3) -> Vec3 {
    // A single sphere sits at its centre of mass: no rotation to apply. Compared component by
    // component: the array comparison had the offset stored to the stack and read back across
    // two stores, a stall on every clump sphere (14 % of the refresh on a bed of grains).
    if offset[0] == 0.0 && offset[1] == 0.0 && offset[2] == 0.0 {
        centre
    } else {
        add(centre, rotate(orient, offset))
    }
}

/// A part's spheres as [`refresh`] moves them with their bodies.
struct PartSpheres<'a> {
    /// The part's first sphere; its spheres' positions and views.
    s0: usize,
    pos: &'a mut [Vec3],
    views: &'a mut [SphereView],
    /// Every sphere's offset in its body, radius and position at the list build.
    offset: &'a [Vec3],
    radius: &'a [f64],
    ref_pos: &'a [Vec3],
    /// Every body's first sphere, sphere count, mass, principal moments and material.
    first: &'a [u32],
    count: &'a [u32],
    mass: &'a [f64],
    inertia: &'a [Vec3],
    material: &'a [u32],
    /// Whether views are refreshed in full, whether the sphere count changed, and (skin/2)².
    all: bool,
    count_changed: bool,
    lim2: f64,
    /// Whether a sphere moved more than skin/2 since the list build (or the count changed).
    stale: bool,
}

impl PartSpheres<'_> {
    /// Said once, so that a sphere or a body is checked against one length each.
    #[inline(always)]
    fn check_lengths(&self) {
        assert!(self.views.len() == self.pos.len() && self.radius.len() == self.offset.len(), "a view and a radius for every sphere");
        let n = self.first.len();
        assert!(self.count.len() == n && self.mass.len() == n && self.inertia.len() == n && self.material.len() == n, "one of each a body");
    }

    /// Body i's spheres moved with it (position `xk`, orientation `qk`, velocity `vk`, spin
    /// `wk`): the copies the body was moved in, not its arrays just written (read back, a value
    /// stalled on its own stores: the quaternion's load cost 17 % of the refresh on a bed of
    /// spheres). Inlined: left as a call for each body, it cost some 90 instructions a
    /// sphere-step more on a bed of spheres.
    #[inline(always)]
    fn move_with(&mut self, i: usize, xk: Vec3, qk: Quat, vk: Vec3, wk: Vec3) {
        for sk in self.first[i] as usize..(self.first[i] + self.count[i]) as usize {
            self.move_sphere(sk, i, world_position(xk, qk, self.offset[sk]), xk, vk, wk);
        }
    }

    /// Sphere sk of body i, moved with it to `at` ([`PartSpheres::move_with`]).
    #[inline(always)]
    fn move_sphere(&mut self, sk: usize, i: usize, at: Vec3, xk: Vec3, vk: Vec3, wk: Vec3) {
        let (p, view) = (&mut self.pos[sk - self.s0], &mut self.views[sk - self.s0]);
        *p = at;
        if self.all {
            *view = SphereView {
                pos: *p,
                radius: self.radius[sk],
                centre: xk,
                inv_mass: 1.0 / self.mass[i],
                vel: vk,
                inv_inertia: 1.0 / crate::forces::min3(self.inertia[i]),
                omega: wk,
                material: self.material[i],
                single: self.count[i] == 1,
            };
        } else {
            (view.pos, view.centre, view.vel, view.omega) = (*p, xk, vk, wk);
        }
        // Not within skin/2, so a position no longer finite is stale too (NaN compares false):
        // the step then stops as non-finite before its contacts, and their pass need not test
        // the positions again. One compare: written `> lim2 || is_nan()`, it took 7
        // instructions a sphere-step more.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let stale = !self.count_changed && !(norm2(sub(*p, self.ref_pos[sk])) <= self.lim2);
        self.stale |= stale;
    }
}

/// The first WIDTH values of a slice, as an array.
#[inline(always)]
fn copy<T: Copy>(v: &[T]) -> [T; WIDTH] {
    v[..WIDTH].try_into().expect("WIDTH values")
}

/// The first half of a velocity-Verlet step ([`integrate::kick_drift_body`]) with its half
/// kick h and step dt.
#[derive(Clone, Copy)]
pub(crate) struct Drift {
    pub half_kick: f64,
    pub dt: f64,
}

/// With `drift`, first kicks and drifts each body; then moves its spheres with it (world
/// position from the body's pose), refreshes their views and says whether any sphere moved
/// more than skin/2 from `ref_pos` (or the sphere count changed): the neighbour list is then
/// stale. One pass over the bodies and their spheres, so one parallel region.
///
/// Each body's force and torque, once read for the kick, are started for the contact pass
/// that follows: its weight (`gravity` times its mass) and zero. Their lines are in the cache
/// here; in a pass of their own they were written cold (cachegrind, 10 000 spheres: misses of
/// a 1 MiB cache 18.2 → 17.3 lines a sphere-step).
///
/// With `all = false` only what moves is refreshed (positions, velocities, spins); radius,
/// mass, inertia and material change only with the bodies themselves (added, broken, reordered),
/// which always requests a list rebuild, and the refresh after a rebuild passes `all = true`.
/// Views not yet sized to the spheres (a restored checkpoint) are refreshed in full anyway.
/// The parts are cut and timed by `balance` (for list build `build`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn refresh(team: &Team, state: &mut ParticleState, views: &mut Vec<SphereView>, ref_pos: &[Vec3], skin: f64, items: usize, all: bool, drift: Option<Drift>, gravity: Vec3, balance: &mut PartBalance, build: u64) -> bool {
    let n = state.spheres.pos.len();
    let all = all || views.len() != n;
    views.resize(n, SphereView::default());
    let count_changed = ref_pos.len() != n;
    let lim2 = 0.25 * skin * skin;
    // Parts of whole bodies (a body's spheres are consecutive, in body order), one per thread
    // when there are `items` spheres a part, each with about an equal share of the spheres to
    // start with: a clump's rotation and its spheres cost more than a single sphere does.
    let nb = state.bodies.len();
    let parts = team.size().min(n / items.max(1)).max(1);
    let Bodies { pos, vel, orient, ang_mom, omega, inertia, count, force, torque, mass, first, material, .. } = &mut state.bodies;
    let sphere_cuts = PerPart::from_slice(balance.cuts(build, team.size(), parts, n, |s| s, &state.spheres.body, first));
    let body_cuts: PerPart<usize> = sphere_cuts.iter().map(|&s| if s < n { state.spheres.body[s] as usize } else { nb }).collect();
    let timed = sphere_cuts.len() > 2; // one part has nothing to balance
    let s = &mut state.spheres;
    let moving = (split_mut(pos, &body_cuts), split_mut(vel, &body_cuts), split_mut(orient, &body_cuts), split_mut(ang_mom, &body_cuts), split_mut(omega, &body_cuts));
    let sums = (split_mut(force, &body_cuts), split_mut(torque, &body_cuts));
    let spheres = (split_mut(&mut s.pos, &sphere_cuts), split_mut(views, &sphere_cuts));
    // What the parts read, as slices held by the closure itself: reached through references to
    // the vectors, each read would be reloaded after every write of the loop (the closure is
    // not inlined where it is also handed to the team: +46 instructions a sphere-step, measured).
    let (inertia, count, mass, first, material) = (&inertia[..], &count[..], &mass[..], &first[..], &material[..]);
    let (offset, radius) = (&s.offset[..], &s.radius[..]);
    let done = team.map((moving, sums, spheres).into_parts(), move |p, ((x, v, q, l, w), (force, torque), (sphere_pos, sphere_views))| on_avx2(#[inline(always)] || {
        let started = timed.then(Instant::now);
        let (b0, s0) = (body_cuts[p], sphere_cuts[p]);
        let mut spheres = PartSpheres { s0, pos: sphere_pos, views: sphere_views, offset, radius, ref_pos, first, count, mass, inertia, material, all, count_changed, lim2, stale: count_changed };
        spheres.check_lengths();
        // Said once, so that a body is checked against one length, not seven.
        let nb = x.len();
        assert!(v.len() == nb && q.len() == nb && l.len() == nb && w.len() == nb && force.len() == nb && torque.len() == nb, "one of each a body");
        let (inertia, count, mass) = (&inertia[b0..b0 + nb], &count[b0..b0 + nb], &mass[b0..b0 + nb]);
        if crate::state::all_lone(count) {
            // Single spheres only: the loop below without its clump paths, which kept more
            // values live than registers hold. A lone sphere sits at its body's centre (its
            // offset is zero, [`crate::state::Spheres::offset`]): the offsets are not read,
            // a stream of loads that missed the cache (5 % of a bed of spheres' step).
            for k in 0..nb {
                let (mut xk, mut vk, mut qk, mut lk, mut wk) = (x[k], v[k], q[k], l[k], w[k]);
                if let Some(d) = drift {
                    kick_drift_body(&mut xk, &mut vk, &mut qk, &mut lk, &mut wk, inertia[k], 1, force[k], torque[k], mass[k], d.half_kick, d.dt);
                    (x[k], v[k], q[k], l[k], w[k]) = (xk, vk, qk, lk, wk);
                }
                (force[k], torque[k]) = (scale(gravity, mass[k]), ZERO);
                spheres.move_sphere(first[b0 + k] as usize, b0 + k, xk, xk, vk, wk);
            }
            return (spheres.stale, started.map_or(Duration::ZERO, |t| t.elapsed()));
        }
        let mut k = 0;
        while k < nb {
            let i = b0 + k;
            // Clumps in runs of WIDTH are turned side by side (a clump's free rotation is a chain
            // of some sixty dependent operations): the same operations, so the same bits.
            let clumps = || count[k] > 1 && k + WIDTH <= nb && (k..k + WIDTH).all(|b| !is_isotropic(inertia[b], count[b]));
            if let Some(d) = drift.filter(|_| clumps()) {
                let run = k..k + WIDTH;
                let (mut xs, mut vs, mut qs, mut ls, mut ws) = (copy(&x[run.clone()]), copy(&v[run.clone()]), copy(&q[run.clone()]), copy(&l[run.clone()]), copy(&w[run.clone()]));
                let (ib, fb, tb, mb) = (copy(&inertia[run.clone()]), copy(&force[run.clone()]), copy(&torque[run.clone()]), copy(&mass[run.clone()]));
                if kick_drift_clumps(&mut xs, &mut vs, &mut qs, &mut ls, &mut ws, &ib, &fb, &tb, &mb, d.half_kick, d.dt) {
                    for g in 0..WIDTH {
                        (x[k + g], v[k + g], q[k + g], l[k + g], w[k + g]) = (xs[g], vs[g], qs[g], ls[g], ws[g]);
                        (force[k + g], torque[k + g]) = (scale(gravity, mb[g]), ZERO);
                        spheres.move_with(i + g, xs[g], qs[g], vs[g], ws[g]);
                    }
                    k += WIDTH;
                    continue;
                }
            }
            let (mut xk, mut vk, mut qk, mut lk, mut wk) = (x[k], v[k], q[k], l[k], w[k]);
            if let Some(d) = drift {
                kick_drift_body(&mut xk, &mut vk, &mut qk, &mut lk, &mut wk, inertia[k], count[k], force[k], torque[k], mass[k], d.half_kick, d.dt);
                (x[k], v[k], q[k], l[k], w[k]) = (xk, vk, qk, lk, wk);
            }
            (force[k], torque[k]) = (scale(gravity, mass[k]), ZERO);
            spheres.move_with(i, xk, qk, vk, wk);
            k += 1;
        }
        (spheres.stale, started.map_or(Duration::ZERO, |t| t.elapsed()))
    }));
    balance.add(done.iter().map(|d| d.1));
    done.iter().any(|d| d.0)
}
