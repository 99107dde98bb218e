//! What a contact reads of a sphere and of its body, packed into one 128-byte record per sphere
//! and refreshed once per step. The pair loop then loads two records per pair instead of some
//! twenty values from separate arrays, each behind its own bounds check.
use crate::integrate::kick_drift_body;
use crate::math::*;
use crate::parallel::{split_mut, IntoParts, Team};
use crate::state::{Bodies, ParticleState};

#[derive(Clone, Copy, Default)]
#[repr(C)]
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

/// The first half of a velocity-Verlet step ([`integrate::kick_drift_body`]) with its half
/// kick h and step dt.
#[derive(Clone, Copy)]
pub(crate) struct Drift {
    pub half_kick: f64,
    pub dt: f64,
}

/// The first bodies of `parts` parts with about equal shares of the `n` spheres (`first`: each
/// body's first sphere), then the body count.
fn cuts_by_spheres(first: &[u32], n: usize, parts: usize) -> Vec<usize> {
    (0..=parts).map(|p| first.partition_point(|&f| (f as usize) < n * p / parts)).collect()
}

/// `parts` parts as the contact pass last cut them (`spheres`: its parts' first spheres, then
/// the sphere count), as body cuts, if they still fall between bodies: each thread then moves
/// the bodies whose forces it summed, and their numbers stay in its cache (cut apart, the
/// bodies between the two cuts went from one thread's cache to the other's twice a step).
fn cuts_of_contact_pass(spheres: &[usize], first: &[u32], body: &[u32], n: usize, parts: usize) -> Option<Vec<usize>> {
    let fits = spheres.len() == parts + 1 && spheres.first() == Some(&0) && spheres.last() == Some(&n);
    let between_bodies = || spheres[1..parts].iter().all(|&s| s < n && first[body[s] as usize] as usize == s);
    (fits && between_bodies()).then(|| spheres.iter().map(|&s| if s < n { body[s] as usize } else { first.len() }).collect())
}

/// With `drift`, first kicks and drifts each body; then moves its spheres with it (world
/// position from the body's pose), refreshes their views and says whether any sphere moved
/// more than skin/2 from `ref_pos` (or the sphere count changed): the neighbour list is then
/// stale. One pass over the bodies and their spheres, so one parallel region.
///
/// With `all = false` only what moves is refreshed (positions, velocities, spins); radius,
/// mass, inertia and material change only with the bodies themselves (added, broken, reordered),
/// which always requests a list rebuild, and the refresh after a rebuild passes `all = true`.
/// Views not yet sized to the spheres (a restored checkpoint) are refreshed in full anyway.
#[allow(clippy::too_many_arguments)]
pub(crate) fn refresh(team: &Team, state: &mut ParticleState, views: &mut Vec<SphereView>, ref_pos: &[Vec3], skin: f64, items: usize, all: bool, drift: Option<Drift>, contact_cuts: &[usize]) -> bool {
    let n = state.spheres.pos.len();
    let all = all || views.len() != n;
    views.resize(n, SphereView::default());
    let count_changed = ref_pos.len() != n;
    let lim2 = 0.25 * skin * skin;
    // Parts of whole bodies with about equal shares of the spheres (a body's spheres are
    // consecutive, in body order), one per thread when there are `items` spheres a part: a
    // clump's rotation and its spheres cost more than a single sphere does.
    let nb = state.bodies.len();
    let parts = team.size().min(n / items.max(1)).max(1);
    let Bodies { pos, vel, orient, ang_mom, omega, inertia, count, force, torque, mass, first, material, .. } = &mut state.bodies;
    let body_cuts = cuts_of_contact_pass(contact_cuts, first, &state.spheres.body, n, parts).unwrap_or_else(|| cuts_by_spheres(first, n, parts));
    let sphere_cuts: Vec<usize> = body_cuts.iter().map(|&b| if b < nb { first[b] as usize } else { n }).collect();
    let s = &mut state.spheres;
    let moving = (split_mut(pos, &body_cuts), split_mut(vel, &body_cuts), split_mut(orient, &body_cuts), split_mut(ang_mom, &body_cuts), split_mut(omega, &body_cuts));
    let spheres = (split_mut(&mut s.pos, &sphere_cuts), split_mut(views, &sphere_cuts));
    // What the parts read, as slices held by the closure itself: reached through references to
    // the vectors, each read would be reloaded after every write of the loop (the closure is
    // not inlined where it is also handed to the team: +46 instructions a sphere-step, measured).
    let (inertia, count, force, torque, mass, first, material) = (&inertia[..], &count[..], &force[..], &torque[..], &mass[..], &first[..], &material[..]);
    let (offset, radius) = (&s.offset[..], &s.radius[..]);
    team.map((moving, spheres).into_parts(), move |p, ((x, v, q, l, w), (sphere_pos, sphere_views))| {
        let (b0, s0) = (body_cuts[p], sphere_cuts[p]);
        let mut stale = count_changed;
        for k in 0..x.len() {
            let i = b0 + k;
            // The body is moved in copies and its spheres read the copies: read back from the
            // arrays just written, a value stalled on its own stores (the quaternion's load cost
            // 17 % of the refresh on a bed of spheres).
            let (mut xk, mut vk, mut qk, mut lk, mut wk) = (x[k], v[k], q[k], l[k], w[k]);
            if let Some(d) = drift {
                kick_drift_body(&mut xk, &mut vk, &mut qk, &mut lk, &mut wk, inertia[i], count[i], force[i], torque[i], mass[i], d.half_kick, d.dt);
                (x[k], v[k], q[k], l[k], w[k]) = (xk, vk, qk, lk, wk);
            }
            for sk in first[i] as usize..(first[i] + count[i]) as usize {
                let (p, view) = (&mut sphere_pos[sk - s0], &mut sphere_views[sk - s0]);
                *p = world_position(xk, qk, offset[sk]);
                if all {
                    *view = SphereView {
                        pos: *p,
                        radius: radius[sk],
                        centre: xk,
                        inv_mass: 1.0 / mass[i],
                        vel: vk,
                        inv_inertia: 1.0 / crate::forces::min3(inertia[i]),
                        omega: wk,
                        material: material[i],
                        single: count[i] == 1,
                    };
                } else {
                    (view.pos, view.centre, view.vel, view.omega) = (*p, xk, vk, wk);
                }
                stale |= !count_changed && norm2(sub(*p, ref_pos[sk])) > lim2;
            }
        }
        stale
    })
    .contains(&true)
}

#[cfg(test)]
mod tests {
    use super::{cuts_by_spheres, cuts_of_contact_pass};

    #[test]
    fn the_contact_pass_cuts_are_reused_while_they_fall_between_bodies() {
        // Bodies of 3, 1, 2 and 4 spheres.
        let first = [0, 3, 4, 6];
        let body = [0, 0, 0, 1, 2, 2, 3, 3, 3, 3];
        assert_eq!(cuts_of_contact_pass(&[0, 4, 10], &first, &body, 10, 2), Some(vec![0, 2, 4]));
        assert_eq!(cuts_of_contact_pass(&[0, 3, 6, 10], &first, &body, 10, 3), Some(vec![0, 1, 3, 4]));
        assert_eq!(cuts_of_contact_pass(&[0, 5, 10], &first, &body, 10, 2), None, "mid-body (after a reorder)");
        assert_eq!(cuts_of_contact_pass(&[0, 4, 10], &first, &body, 10, 3), None, "another number of parts");
        assert_eq!(cuts_of_contact_pass(&[0, 4, 9], &first, &body, 10, 2), None, "another sphere count");
        assert_eq!(cuts_of_contact_pass(&[], &first, &body, 10, 1), None, "no pass yet");
        assert_eq!(cuts_of_contact_pass(&[0, 10], &first, &body, 10, 1), Some(vec![0, 4]));
    }

    #[test]
    fn parts_share_the_spheres_not_the_bodies() {
        // A 10-sphere clump, then 10 single spheres: two parts of 10 spheres each.
        let first: Vec<u32> = std::iter::once(0).chain(10..20).collect();
        assert_eq!(cuts_by_spheres(&first, 20, 2), vec![0, 1, 11]);
        assert_eq!(cuts_by_spheres(&first, 20, 1), vec![0, 11]);
        // Single spheres only: bodies and spheres alike.
        let singles: Vec<u32> = (0..9).collect();
        assert_eq!(cuts_by_spheres(&singles, 9, 3), vec![0, 3, 6, 9]);
        assert_eq!(cuts_by_spheres(&[], 0, 1), vec![0, 0]);
    }
}
