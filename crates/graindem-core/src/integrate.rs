//! Time integration: velocity Verlet for translation; for rotation a kick of the world angular
//! momentum and, for clumps, the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997)
//! for the free rigid body (rotations about the principal axes in the order 1-2-3-2-1), which
//! keeps |L| exact and the kinetic energy bounded over long runs. Spheres rotate exactly.
use rayon::prelude::*;

use crate::math::*;
use crate::state::{Bodies, ParticleState};

/// Half kick of one body: v += F/m·h, L += τ·h, and ω from the new L. The second half kick of a
/// step is applied in the force gather ([`crate::forces::gather`]), which holds each body's new
/// force and torque: one pass over the bodies fewer a step.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn kick_body(v: &mut Vec3, l: &mut Vec3, w: &mut Vec3, f: Vec3, t: Vec3, m: f64, i: Vec3, q: Quat, h: f64) {
    axpy(v, h / m, f);
    axpy(l, h, t);
    *w = if i[0] == i[1] && i[1] == i[2] { scale(*l, 1.0 / i[0]) } else { Bodies::omega_from_momentum(q, i, *l) };
}

/// Half kick then full drift (the first half of a velocity-Verlet step) in one pass over the
/// bodies: x += v·dt, orientation advanced. The spheres follow in the force computation's
/// first pass ([`crate::sphere_view::refresh`]), which reads the bodies anyway.
pub fn kick_drift(state: &mut ParticleState, h: f64, dt: f64, items: usize) {
    let Bodies { pos, vel, orient, ang_mom, omega, inertia, count, force, torque, mass, .. } = &mut state.bodies;
    (pos, vel, orient, ang_mom, omega, &*inertia, &*count, &*force, &*torque, &*mass).into_par_iter().with_min_len(items).for_each(
        |(x, v, q, l, w, i, n, f, t, m)| {
            kick_body(v, l, w, *f, *t, *m, *i, *q, h);
            axpy(x, dt, *v);
            let isotropic = *n == 1 || (i[0] == i[1] && i[1] == i[2]);
            if isotropic {
                *q = quat_normalize(quat_mul(quat_from_rotvec(scale(*w, dt)), *q));
            } else {
                *q = free_rotation(*q, *i, *l, dt);
                *w = Bodies::omega_from_momentum(*q, *i, *l);
            }
        },
    );
}

/// Sphere world positions from their bodies (after a body is moved by hand; a step does this in
/// [`crate::sphere_view::refresh`]).
pub fn update_sphere_positions(state: &mut ParticleState) {
    let (bp, bq) = (&state.bodies.pos, &state.bodies.orient);
    let s = &mut state.spheres;
    (&mut s.pos, &s.body, &s.offset).into_par_iter().for_each(|(p, b, o)| {
        let b = *b as usize;
        *p = crate::sphere_view::world_position(bp[b], bq[b], *o);
    });
}

/// Free rotation of a body with principal moments `i` and world angular momentum `l` over dt.
fn free_rotation(q: Quat, i: Vec3, l: Vec3, dt: f64) -> Quat {
    let mut q = q;
    let mut pi = rotate_inv(q, l);
    for (axis, frac) in [(0usize, 0.5), (1, 0.5), (2, 1.0), (1, 0.5), (0, 0.5)] {
        let angle = frac * dt * pi[axis] / i[axis];
        let mut e = ZERO;
        e[axis] = 1.0;
        let r = quat_axis_angle(e, angle);
        q = quat_mul(q, r);
        pi = rotate_inv(r, pi);
    }
    quat_normalize(q)
}
