//! Time integration: velocity Verlet for translation; for rotation a kick of the world angular
//! momentum and, for clumps, the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997)
//! for the free rigid body (rotations about the principal axes in the order 1-2-3-2-1), which
//! keeps |L| exact and the kinetic energy bounded over long runs. Spheres rotate exactly.
use rayon::prelude::*;

use crate::math::*;
use crate::state::{Bodies, ParticleState};

/// Half kick of one body: v += F/m·h, L += τ·h, and ω from the new L. The second half kick of a
/// step is applied where each body's new force and torque are summed
/// ([`crate::forces::contact_forces`]): one pass over the bodies fewer a step.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn kick_body(v: &mut Vec3, l: &mut Vec3, w: &mut Vec3, f: Vec3, t: Vec3, m: f64, i: Vec3, q: Quat, h: f64) {
    kick_momenta(v, l, f, t, m, h);
    *w = if i[0] == i[1] && i[1] == i[2] { scale(*l, 1.0 / i[0]) } else { Bodies::omega_from_momentum(q, i, *l) };
}

/// v += F/m·h, L += τ·h: the half kick without ω.
#[inline]
fn kick_momenta(v: &mut Vec3, l: &mut Vec3, f: Vec3, t: Vec3, m: f64, h: f64) {
    axpy(v, h / m, f);
    axpy(l, h, t);
}

/// Half kick then full drift of one body (the first half of a velocity-Verlet step): x += v·dt,
/// orientation advanced. Done in the pass that moves the spheres with their bodies
/// ([`crate::sphere_view::refresh`]), so a step reads and writes the bodies once there.
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn kick_drift_body(x: &mut Vec3, v: &mut Vec3, q: &mut Quat, l: &mut Vec3, w: &mut Vec3, i: Vec3, n: u32, f: Vec3, t: Vec3, m: f64, h: f64, dt: f64) {
    let isotropic = n == 1 || (i[0] == i[1] && i[1] == i[2]);
    if isotropic {
        kick_body(v, l, w, f, t, m, i, *q, h);
        *q = quat_normalize(quat_mul(quat_from_rotvec(scale(*w, dt)), *q));
    } else {
        // The free rotation reads L only: ω is needed after it, from its body frame.
        kick_momenta(v, l, f, t, m, h);
        let (qn, l_body) = free_rotation(*q, i, *l, dt);
        *q = qn;
        *w = Bodies::omega_from_body_momentum(qn, i, l_body);
    }
    axpy(x, dt, *v);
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

/// Free rotation of a body with principal moments `i` and world angular momentum `l` over dt:
/// the new orientation and L in the new body frame.
fn free_rotation(q: Quat, i: Vec3, l: Vec3, dt: f64) -> (Quat, Vec3) {
    let mut q = q;
    let mut pi = rotate_inv(q, l);
    // Written out so each axis is a constant and the component indices fold away.
    axis_step::<0>(&mut q, &mut pi, 0.5 * dt / i[0]);
    axis_step::<1>(&mut q, &mut pi, 0.5 * dt / i[1]);
    axis_step::<2>(&mut q, &mut pi, dt / i[2]);
    axis_step::<1>(&mut q, &mut pi, 0.5 * dt / i[1]);
    axis_step::<0>(&mut q, &mut pi, 0.5 * dt / i[0]);
    (quat_normalize(q), pi)
}

/// One rotation of the splitting: about body axis K by `time_over_inertia` · πK.
#[inline(always)]
fn axis_step<const K: usize>(q: &mut Quat, pi: &mut Vec3, time_over_inertia: f64) {
    let (s, c) = half_angle_sin_cos(time_over_inertia * pi[K]);
    *q = mul_axis_rotation(*q, K, s, c);
    *pi = unrotate_about_axis(*pi, K, s, c);
}

/// q r for r the rotation about body axis `k` with half-angle sine `s` and cosine `c`: the
/// quaternion product with the zero components of r left out.
#[inline(always)]
fn mul_axis_rotation(q: Quat, k: usize, s: f64, c: f64) -> Quat {
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let mut out = [0.0; 4];
    out[0] = q[0] * c - q[k + 1] * s;
    out[k + 1] = q[k + 1] * c + q[0] * s;
    out[i + 1] = q[i + 1] * c + q[j + 1] * s;
    out[j + 1] = q[j + 1] * c - q[i + 1] * s;
    out
}

/// r* v r for the same r: v turned by minus the rotation's angle about axis `k`.
#[inline(always)]
fn unrotate_about_axis(v: Vec3, k: usize, s: f64, c: f64) -> Vec3 {
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    // cos and sin of the full angle from the half angle's
    let (cf, sf) = (c * c - s * s, 2.0 * s * c);
    let mut out = v;
    out[i] = v[i] * cf + v[j] * sf;
    out[j] = v[j] * cf - v[i] * sf;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_rotation_shortcuts_match_the_quaternion_products() {
        let q = quat_normalize([0.3, -0.5, 0.7, 0.2]);
        let v = [0.1, 2.0, -0.7];
        for k in 0..3 {
            let mut e = ZERO;
            e[k] = 1.0;
            let r = quat_axis_angle(e, 0.37);
            let (s, c) = half_angle_sin_cos(0.37);
            let (fast_q, full_q) = (mul_axis_rotation(q, k, s, c), quat_mul(q, r));
            let (fast_v, full_v) = (unrotate_about_axis(v, k, s, c), rotate_inv(r, v));
            for m in 0..4 {
                assert!((fast_q[m] - full_q[m]).abs() < 1e-15, "axis {k}: {fast_q:?} vs {full_q:?}");
            }
            for m in 0..3 {
                assert!((fast_v[m] - full_v[m]).abs() < 1e-15, "axis {k}: {fast_v:?} vs {full_v:?}");
            }
        }
    }
}
