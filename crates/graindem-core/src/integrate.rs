//! Time integration: velocity Verlet for translation; for rotation a kick of the world angular
//! momentum and, for clumps, the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997)
//! for the free rigid body (rotations about the principal axes in the order 1-2-3-2-1), which
//! keeps |L| exact and the kinetic energy bounded over long runs. Spheres rotate exactly.
use rayon::prelude::*;

use crate::math::*;
use crate::state::{Bodies, ParticleState};

/// Half kick: v += F/m·h, L += τ·h, and ω from the new L.
pub fn kick(b: &mut Bodies, h: f64) {
    let Bodies { vel, ang_mom, omega, force, torque, mass, inertia, orient, .. } = b;
    (vel, ang_mom, omega, force, torque, mass, inertia, orient)
        .into_par_iter()
        .for_each(|(v, l, w, f, t, m, i, q)| {
            axpy(v, h / *m, *f);
            axpy(l, h, *t);
            *w = if i[0] == i[1] && i[1] == i[2] { scale(*l, 1.0 / i[0]) } else { Bodies::omega_from_momentum(*q, *i, *l) };
        });
}

/// Full drift: x += v·dt, orientation advanced, sphere world positions updated.
pub fn drift(state: &mut ParticleState, dt: f64) {
    let b = &mut state.bodies;
    let Bodies { pos, vel, orient, ang_mom, omega, inertia, count, .. } = b;
    (pos, vel, orient, ang_mom, omega, inertia, count).into_par_iter().for_each(|(x, v, q, l, w, i, n)| {
        axpy(x, dt, *v);
        let isotropic = *n == 1 || (i[0] == i[1] && i[1] == i[2]);
        if isotropic {
            *q = quat_normalize(quat_mul(quat_from_rotvec(scale(*w, dt)), *q));
        } else {
            *q = free_rotation(*q, *i, *l, dt);
            *w = Bodies::omega_from_momentum(*q, *i, *l);
        }
    });
    update_sphere_positions(state);
}

pub fn update_sphere_positions(state: &mut ParticleState) {
    let (bp, bq) = (&state.bodies.pos, &state.bodies.orient);
    let s = &mut state.spheres;
    (&mut s.pos, &s.body, &s.offset).into_par_iter().for_each(|(p, b, o)| {
        let b = *b as usize;
        *p = add(bp[b], rotate(bq[b], *o));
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
