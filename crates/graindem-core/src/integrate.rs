//! Time integration: velocity Verlet for translation; for rotation a kick of the world angular
//! momentum and, for clumps, the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997)
//! for the free rigid body (rotations about the principal axes in the order 1-2-3-2-1), which
//! keeps |L| exact and the kinetic energy bounded over long runs. Spheres rotate exactly.
use rayon::prelude::*;

use crate::lanes::{lane_of, vec_lanes, Lanes, WIDTH};
use crate::math::*;
use crate::state::{Bodies, ParticleState};

/// Half kick of one body: v += F/m·h, L += τ·h, and ω from the new L. The second half kick of a
/// step is applied where each body's new force and torque are summed
/// ([`crate::forces::contact_forces`]): one pass over the bodies fewer a step.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn kick_body(v: &mut Vec3, l: &mut Vec3, w: &mut Vec3, f: Vec3, t: Vec3, m: f64, i: Vec3, q: Quat, h: f64) {
    kick_momenta(v, l, f, t, m, h);
    *w = if equal_moments(i) { scale(*l, 1.0 / i[0]) } else { Bodies::omega_from_momentum(q, i, *l) };
}

/// v += F/m·h, L += τ·h: the half kick without ω.
#[inline(always)]
fn kick_momenta<T: Real>(v: &mut [T; 3], l: &mut [T; 3], f: [T; 3], t: [T; 3], m: T, h: T) {
    axpy(v, h / m, f);
    axpy(l, h, t);
}

/// Half kick then full drift of one body (the first half of a velocity-Verlet step): x += v·dt,
/// orientation advanced. Done in the pass that moves the spheres with their bodies
/// ([`crate::sphere_view::refresh`]), so a step reads and writes the bodies once there.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn kick_drift_body(x: &mut Vec3, v: &mut Vec3, q: &mut Quat, l: &mut Vec3, w: &mut Vec3, i: Vec3, n: u32, f: Vec3, t: Vec3, m: f64, h: f64, dt: f64) {
    if is_isotropic(i, n) {
        kick_body(v, l, w, f, t, m, i, *q, h);
        *q = quat_renormalize(quat_mul(quat_from_rotvec(scale(*w, dt)), *q));
        axpy(x, dt, *v);
    } else {
        kick_drift_clump(x, v, q, l, w, i, f, t, m, h, dt, half_angle_sin_cos);
    }
}

/// Whether a body of `n` spheres and principal moments `i` turns as a sphere does: its
/// spin is then its angular momentum over one moment.
#[inline(always)]
pub(crate) fn is_isotropic(i: Vec3, n: u32) -> bool {
    n == 1 || equal_moments(i)
}

/// Whether the three principal moments `i` are equal: ω is then L over any of them.
#[inline(always)]
fn equal_moments(i: Vec3) -> bool {
    i[0] == i[1] && i[1] == i[2]
}

/// [`kick_drift_body`] of [`WIDTH`] bodies at a time, none of them isotropic, each argument
/// one per body. Their rotations by the series alone ([`half_angle_series`]): false, and
/// nothing changed, if one of them turns too far in a step for it (then each on its own).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn kick_drift_clumps(x: &mut [Vec3; WIDTH], v: &mut [Vec3; WIDTH], q: &mut [Quat; WIDTH], l: &mut [Vec3; WIDTH], w: &mut [Vec3; WIDTH], i: &[Vec3; WIDTH], f: &[Vec3; WIDTH], t: &[Vec3; WIDTH], m: &[f64; WIDTH], h: f64, dt: f64) -> bool {
    let (mut xl, mut vl, mut ql, mut ll, mut wl) = (vec_lanes(|k| x[k]), vec_lanes(|k| v[k]), vec_lanes(|k| q[k]), vec_lanes(|k| l[k]), vec_lanes(|k| w[k]));
    let too_far = std::cell::Cell::new(false);
    let series = |angle: Lanes| {
        too_far.set(too_far.get() | angle.0.iter().any(|a| a.abs() >= SERIES_ANGLE || a.is_nan()));
        half_angle_series(angle)
    };
    let (il, fl, tl, ml) = (vec_lanes(|k| i[k]), vec_lanes(|k| f[k]), vec_lanes(|k| t[k]), Lanes(*m));
    kick_drift_clump(&mut xl, &mut vl, &mut ql, &mut ll, &mut wl, il, fl, tl, ml, Lanes::splat(h), Lanes::splat(dt), series);
    if too_far.get() {
        return false;
    }
    for k in 0..WIDTH {
        (x[k], v[k], q[k], l[k], w[k]) = (lane_of(xl, k), lane_of(vl, k), lane_of(ql, k), lane_of(ll, k), lane_of(wl, k));
    }
    true
}

/// Half kick then full drift of a body that is not isotropic (principal moments `i`), its
/// rotations' half-angle sines and cosines from `sin_cos`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn kick_drift_clump<T: Real>(x: &mut [T; 3], v: &mut [T; 3], q: &mut [T; 4], l: &mut [T; 3], w: &mut [T; 3], i: [T; 3], f: [T; 3], t: [T; 3], m: T, h: T, dt: T, sin_cos: impl Fn(T) -> (T, T)) {
    // The free rotation reads L only: ω is needed after it, from its body frame.
    kick_momenta(v, l, f, t, m, h);
    let (qn, l_body) = free_rotation(*q, i, *l, dt, sin_cos);
    *q = qn;
    *w = Bodies::omega_from_body_momentum(qn, i, l_body);
    axpy(x, dt, *v);
}

/// Sphere world positions from their bodies (after a body is moved by hand; a step does this in
/// [`crate::sphere_view::refresh`]).
pub fn update_sphere_positions(state: &mut ParticleState) {
    let (bp, bq) = (&state.bodies.pos, &state.bodies.orient);
    let s = &mut state.spheres;
    (&mut s.pos[..], &s.body[..], &s.offset[..]).into_par_iter().for_each(|(p, b, o)| {
        let b = *b as usize;
        *p = crate::sphere_view::world_position(bp[b], bq[b], *o);
    });
}

/// Free rotation of a body with principal moments `i` and world angular momentum `l` over dt:
/// the new orientation and L in the new body frame.
#[inline(always)]
fn free_rotation<T: Real>(q: [T; 4], i: [T; 3], l: [T; 3], dt: T, sin_cos: impl Fn(T) -> (T, T)) -> ([T; 4], [T; 3]) {
    let mut q = q;
    let mut pi = rotate_inv(q, l);
    let half = T::splat(0.5);
    // Written out so each axis is a constant and the component indices fold away.
    axis_step::<0, T>(&mut q, &mut pi, half * dt / i[0], &sin_cos);
    axis_step::<1, T>(&mut q, &mut pi, half * dt / i[1], &sin_cos);
    axis_step::<2, T>(&mut q, &mut pi, dt / i[2], &sin_cos);
    axis_step::<1, T>(&mut q, &mut pi, half * dt / i[1], &sin_cos);
    axis_step::<0, T>(&mut q, &mut pi, half * dt / i[0], &sin_cos);
    (quat_normalize(q), pi)
}

/// One rotation of the splitting: about body axis K by `time_over_inertia` · πK.
#[inline(always)]
fn axis_step<const K: usize, T: Real>(q: &mut [T; 4], pi: &mut [T; 3], time_over_inertia: T, sin_cos: &impl Fn(T) -> (T, T)) {
    let (s, c) = sin_cos(time_over_inertia * pi[K]);
    *q = mul_axis_rotation(*q, K, s, c);
    *pi = unrotate_about_axis(*pi, K, s, c);
}

/// q r for r the rotation about body axis `k` with half-angle sine `s` and cosine `c`: the
/// quaternion product with the zero components of r left out.
#[inline(always)]
fn mul_axis_rotation<T: Real>(q: [T; 4], k: usize, s: T, c: T) -> [T; 4] {
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    let mut out = [T::splat(0.0); 4];
    out[0] = q[0] * c - q[k + 1] * s;
    out[k + 1] = q[k + 1] * c + q[0] * s;
    out[i + 1] = q[i + 1] * c + q[j + 1] * s;
    out[j + 1] = q[j + 1] * c - q[i + 1] * s;
    out
}

/// r* v r for the same r: v turned by minus the rotation's angle about axis `k`.
#[inline(always)]
fn unrotate_about_axis<T: Real>(v: [T; 3], k: usize, s: T, c: T) -> [T; 3] {
    let (i, j) = ((k + 1) % 3, (k + 2) % 3);
    // cos and sin of the full angle from the half angle's
    let (cf, sf) = (c * c - s * s, T::splat(2.0) * s * c);
    let mut out = v;
    out[i] = v[i] * cf + v[j] * sf;
    out[j] = v[j] * cf - v[i] * sf;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clumps_side_by_side_get_the_bits_of_one_at_a_time() {
        let n = |k: usize, c: usize| ((k * 7 + c * 3) % 11) as f64 / 11.0 - 0.5;
        let vec = |k: usize, c: usize, s: f64| [n(k, c) * s, n(k, c + 1) * s, n(k, c + 2) * s];
        // Four clumps with unequal principal moments, spinning and pushed.
        let mut x: [Vec3; WIDTH] = std::array::from_fn(|k| vec(k, 0, 0.1));
        let mut v: [Vec3; WIDTH] = std::array::from_fn(|k| vec(k, 1, 0.5));
        let mut q: [Quat; WIDTH] = std::array::from_fn(|k| quat_normalize([1.0, n(k, 2), n(k, 3), n(k, 4)]));
        let inertia: [Vec3; WIDTH] = std::array::from_fn(|k| [1e-10 * (1.0 + k as f64), 2e-10, 3e-10 + 1e-11 * k as f64]);
        let mut l: [Vec3; WIDTH] = std::array::from_fn(|k| vec(k, 5, 4e-8));
        let mut w: [Vec3; WIDTH] = std::array::from_fn(|k| Bodies::omega_from_momentum(q[k], inertia[k], l[k]));
        let f: [Vec3; WIDTH] = std::array::from_fn(|k| vec(k, 6, 1e-3));
        let t: [Vec3; WIDTH] = std::array::from_fn(|k| vec(k, 7, 1e-6));
        let m: [f64; WIDTH] = std::array::from_fn(|k| 4e-5 * (1.0 + 0.1 * k as f64));
        let (h, dt) = (5e-7, 1e-6);
        let mut one = (x, v, q, l, w);
        for k in 0..WIDTH {
            let (x, v, q, l, w) = (&mut one.0[k], &mut one.1[k], &mut one.2[k], &mut one.3[k], &mut one.4[k]);
            kick_drift_body(x, v, q, l, w, inertia[k], 5, f[k], t[k], m[k], h, dt);
        }
        assert!(kick_drift_clumps(&mut x, &mut v, &mut q, &mut l, &mut w, &inertia, &f, &t, &m, h, dt));
        assert!(x == one.0 && v == one.1 && q == one.2 && l == one.3 && w == one.4);

        // One clump turning too far in a step for the series: nothing changes.
        let before = (x, v, q, l, w);
        l[2] = [1e-3, 0.0, 0.0];
        let l_before = l;
        assert!(!kick_drift_clumps(&mut x, &mut v, &mut q, &mut l, &mut w, &inertia, &f, &t, &m, h, 1e-3));
        assert!(x == before.0 && v == before.1 && q == before.2 && l == l_before && w == before.4);
    }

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
