//! What a contact reads of a sphere and of its body, packed into one 128-byte record per sphere
//! and refreshed once per step. The pair loop then loads two records per pair instead of some
//! twenty values from separate arrays, each behind its own bounds check.
use rayon::prelude::*;

use crate::math::*;
use crate::state::ParticleState;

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
    // A single sphere sits at its centre of mass: no rotation to apply.
    if offset == ZERO {
        centre
    } else {
        add(centre, rotate(orient, offset))
    }
}

/// Moves the spheres with their bodies (world position from the body's pose), refreshes their
/// views and says whether any sphere moved more than skin/2 from `ref_pos` (or the sphere count
/// changed): the neighbour list is then stale. One pass, so one parallel region per step.
///
/// With `all = false` only what moves is refreshed (positions, velocities, spins); radius,
/// mass, inertia and material change only with the bodies themselves (added, broken, reordered),
/// which always requests a list rebuild, and the refresh after a rebuild passes `all = true`.
/// Views not yet sized to the spheres (a restored checkpoint) are refreshed in full anyway.
pub(crate) fn refresh(state: &mut ParticleState, views: &mut Vec<SphereView>, ref_pos: &[Vec3], skin: f64, items: usize, all: bool) -> bool {
    let b = &state.bodies;
    let s = &mut state.spheres;
    let n = s.pos.len();
    let all = all || views.len() != n;
    views.resize(n, SphereView::default());
    let count_changed = ref_pos.len() != n;
    let lim2 = 0.25 * skin * skin;
    (&mut s.pos, &mut *views, &s.body, &s.offset, &s.radius).into_par_iter().with_min_len(items).enumerate().map(|(k, (p, v, body, offset, r))| {
        let i = *body as usize;
        let centre = b.pos[i];
        *p = world_position(centre, b.orient[i], *offset);
        if all {
            *v = SphereView {
                pos: *p,
                radius: *r,
                centre,
                inv_mass: 1.0 / b.mass[i],
                vel: b.vel[i],
                inv_inertia: 1.0 / crate::forces::min3(b.inertia[i]),
                omega: b.omega[i],
                material: b.material[i],
                single: b.count[i] == 1,
            };
        } else {
            (v.pos, v.centre, v.vel, v.omega) = (*p, centre, b.vel[i], b.omega[i]);
        }
        !count_changed && norm2(sub(*p, ref_pos[k])) > lim2
    })
    .reduce(|| count_changed, |a, c| a || c)
}
