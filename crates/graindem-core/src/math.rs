//! Small fixed-size vector and quaternion helpers on plain arrays.
//!
//! Plain `[f64; 3]` keeps the state arrays `Copy`, serialisable and free of a linear-algebra dependency.
//! The vector helpers take any [`Real`], so the contact laws also run on [`crate::lanes::Lanes`].
pub use crate::lanes::Real;

pub type Vec3 = [f64; 3];
/// Unit quaternion (w, x, y, z) rotating body-frame vectors into the world frame.
pub type Quat = [f64; 4];

pub const ZERO: Vec3 = [0.0; 3];
pub const QUAT_IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

#[inline(always)]
pub fn add<T: Real>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline(always)]
pub fn sub<T: Real>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline(always)]
pub fn scale<T: Real>(a: [T; 3], s: T) -> [T; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline(always)]
pub fn dot<T: Real>(a: [T; 3], b: [T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline(always)]
pub fn cross<T: Real>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
#[inline(always)]
pub fn norm2<T: Real>(a: [T; 3]) -> T {
    dot(a, a)
}
#[inline(always)]
pub fn norm<T: Real>(a: [T; 3]) -> T {
    dot(a, a).sqrt()
}
#[inline(always)]
pub fn axpy<T: Real>(y: &mut [T; 3], a: T, x: [T; 3]) {
    y[0] += a * x[0];
    y[1] += a * x[1];
    y[2] += a * x[2];
}
/// The zero vector of any [`Real`].
#[inline(always)]
pub fn zero3<T: Real>() -> [T; 3] {
    [T::splat(0.0); 3]
}
/// `a` scaled to unit length, or zero when `a` is (numerically) zero.
#[inline]
pub fn normalized(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        ZERO
    }
}
#[inline]
pub fn is_finite(a: Vec3) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

#[inline]
pub fn quat_mul(a: Quat, b: Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}
#[inline(always)]
pub fn quat_conj<T: Real>(q: [T; 4]) -> [T; 4] {
    [q[0], -q[1], -q[2], -q[3]]
}
#[inline(always)]
pub fn quat_normalize<T: Real>(q: [T; 4]) -> [T; 4] {
    let inv = T::splat(1.0) / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] * inv, q[1] * inv, q[2] * inv, q[3] * inv]
}
/// A unit quaternion that a step's rotation has moved off unit length by a few roundings, back
/// to it: one Newton step of 1/√|q|², q (3 − |q|²)/2, whose error for |q|² = 1 + ε is 3ε²/8, far
/// below a rounding here. No square root or division, whose chain of latency each sphere's
/// turn waited on (without it a bed of 10 000 spheres steps 1.027x faster, measured). A
/// quaternion further off (set by hand) is normalised.
#[inline(always)]
pub fn quat_renormalize(q: Quat) -> Quat {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if (n2 - 1.0).abs() < 1e-8 {
        let f = 0.5 * (3.0 - n2);
        [q[0] * f, q[1] * f, q[2] * f, q[3] * f]
    } else {
        quat_normalize(q)
    }
}
/// (sin, cos) of half of `angle` (rad). Rotations within a step are tiny: below
/// [`SERIES_ANGLE`] the series ([`half_angle_series`]) spares libm's sincos (a clump's free
/// rotation takes five a step).
#[inline]
pub fn half_angle_sin_cos(angle: f64) -> (f64, f64) {
    if angle.abs() < SERIES_ANGLE {
        half_angle_series(angle)
    } else {
        (0.5 * angle).sin_cos()
    }
}
/// Angles (rad) below which [`half_angle_series`] is exact to ~2e-17.
pub const SERIES_ANGLE: f64 = 1e-2;
/// (sin, cos) of half of `angle` by their series to the fifth power, for |angle| below
/// [`SERIES_ANGLE`].
#[inline(always)]
pub fn half_angle_series<T: Real>(angle: T) -> (T, T) {
    let x = T::splat(0.5) * angle;
    // Products with the reciprocals, not divisions: the splitting chains five of these.
    let x2 = x * x;
    let one = T::splat(1.0);
    (x * (one - x2 * T::splat(1.0 / 6.0) + x2 * x2 * T::splat(1.0 / 120.0)), one - x2 * T::splat(0.5) + x2 * x2 * T::splat(1.0 / 24.0))
}
/// Rotation by `angle` (rad) about the unit vector `axis`.
#[inline]
pub fn quat_axis_angle(axis: Vec3, angle: f64) -> Quat {
    let (s, c) = half_angle_sin_cos(angle);
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}
/// Rotation by the rotation vector `w` (axis times angle).
#[inline]
pub fn quat_from_rotvec(w: Vec3) -> Quat {
    let a2 = norm2(w);
    if a2 < 1e-4 {
        // Per-step rotations are tiny: the series of cos(a/2) and sin(a/2)/a, exact to ~1e-17
        // here, spare a square root and a sincos per body and step.
        let c = 1.0 - a2 * 0.125 + a2 * a2 * (1.0 / 384.0);
        let s = 0.5 - a2 * (1.0 / 48.0) + a2 * a2 * (1.0 / 3840.0);
        [c, w[0] * s, w[1] * s, w[2] * s]
    } else {
        let a = a2.sqrt();
        quat_axis_angle(scale(w, 1.0 / a), a)
    }
}
/// v' = q v q*.
#[inline(always)]
pub fn rotate<T: Real>(q: [T; 4], v: [T; 3]) -> [T; 3] {
    let u = [q[1], q[2], q[3]];
    let t = scale(cross(u, v), T::splat(2.0));
    add(add(v, scale(t, q[0])), cross(u, t))
}
/// v' = q* v q (world to body).
#[inline(always)]
pub fn rotate_inv<T: Real>(q: [T; 4], v: [T; 3]) -> [T; 3] {
    rotate(quat_conj(q), v)
}
/// Rotation matrix (row-major) of a unit quaternion.
pub fn quat_to_matrix(q: Quat) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}
/// Unit quaternion of a proper rotation matrix (Shepperd's method, stable for every angle).
pub fn matrix_to_quat(m: [[f64; 3]; 3]) -> Quat {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    };
    quat_normalize(q)
}

/// Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.
/// Returns eigenvalues and the matrix whose columns are the eigenvectors (a proper rotation).
pub fn symmetric_eigen(a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut a = a;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale_ = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale_ || off == 0.0 {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A <- J^T A J with J the Givens rotation in the (p, q) plane.
            for k in 0..3 {
                let akp = a[k][p];
                let akq = a[k][q];
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let apk = a[p][k];
                let aqk = a[q][k];
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for k in 0..3 {
                let vkp = v[k][p];
                let vkq = v[k][q];
                v[k][p] = c * vkp - s * vkq;
                v[k][q] = s * vkp + c * vkq;
            }
        }
    }
    let evals = [a[0][0], a[1][1], a[2][2]];
    // Make the eigenvector basis right-handed so it is a rotation.
    let c0 = [v[0][0], v[1][0], v[2][0]];
    let c1 = [v[0][1], v[1][1], v[2][1]];
    let c2 = [v[0][2], v[1][2], v[2][2]];
    if dot(cross(c0, c1), c2) < 0.0 {
        for row in v.iter_mut() {
            row[2] = -row[2];
        }
    }
    (evals, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renormalised_steps_stay_on_the_analytic_rotation() {
        // 200 000 steps of 1e-6 s at 300 rad/s about a fixed axis (60 rad, ten turns), as a
        // spinning sphere is turned each step. Each step's product is rounded by about an ulp,
        // and unbiased roundings add as a random walk: after N steps the components are some
        // √N ulp off (1e-13; measured 1.6e-13 from the analytic rotation, 5.5e-14 from the
        // exactly normalised steps), allowed 20 √N ulp. The Newton step's own error, 3ε²/8 a
        // step, is ~1e-32. Left unnormalised, |q|² drifted 2.6e-11 from 1 here (checked).
        let axis = normalized([0.3, -0.5, 0.8]);
        let (n, dt, rate) = (200_000, 1e-6, 300.0);
        let dq = quat_from_rotvec(scale(axis, rate * dt));
        let (mut q, mut exact_norm, mut worst) = (QUAT_IDENTITY, QUAT_IDENTITY, 0.0f64);
        for _ in 0..n {
            q = quat_renormalize(quat_mul(dq, q));
            exact_norm = quat_normalize(quat_mul(dq, exact_norm));
            worst = worst.max((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs());
        }
        assert!(worst < 4.0 * f64::EPSILON, "|q|² - 1 reached {worst:e}");
        let analytic = quat_axis_angle(axis, rate * dt * n as f64);
        let off = |a: Quat, b: Quat| (0..4).map(|c| (a[c] - b[c]).abs()).fold(0.0, f64::max);
        let allowed = 20.0 * (n as f64).sqrt() * f64::EPSILON;
        assert!(off(q, analytic) < allowed, "{:e} from the analytic rotation", off(q, analytic));
        assert!(off(q, exact_norm) < allowed, "{:e} from the exactly normalised steps", off(q, exact_norm));
        // A quaternion far from unit length (set by hand) is normalised exactly.
        assert_eq!(quat_renormalize([2.0, 0.0, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0]);
        assert_eq!(quat_renormalize([0.3, -0.5, 0.7, 0.2]), quat_normalize([0.3, -0.5, 0.7, 0.2]));
    }

    #[test]
    fn rotation_round_trip_through_matrix() {
        let q = quat_normalize([0.3, -0.5, 0.7, 0.2]);
        let q2 = matrix_to_quat(quat_to_matrix(q));
        let v = [0.1, 2.0, -0.7];
        let a = rotate(q, v);
        let b = rotate(q2, v);
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-14);
        }
        let back = rotate_inv(q, a);
        for k in 0..3 {
            assert!((back[k] - v[k]).abs() < 1e-14);
        }
    }

    #[test]
    fn small_rotation_series_matches_sincos() {
        // Both series stop at the fifth power of the half angle: the next term is below
        // (0.005)^6/720 = 2e-17 at the switch, so 1e-16 (half an ulp of 1) bounds the error.
        for &a in &[1e-9f64, 1e-5, 3e-3, 9.9e-3, -9.9e-3, 2e-2, 1.0] {
            let axis = normalized([0.3, -0.4, 0.87]);
            let (s, c) = (0.5 * a).sin_cos();
            let exact = [c, axis[0] * s, axis[1] * s, axis[2] * s];
            let (hs, hc) = half_angle_sin_cos(a);
            assert!((hs - s).abs() < 1e-16 && (hc - c).abs() < 1e-16, "a = {a}");
            for q in [quat_from_rotvec(scale(axis, a)), quat_axis_angle(axis, a)] {
                for k in 0..4 {
                    assert!((q[k] - exact[k]).abs() < 1e-16, "a = {a}");
                }
            }
        }
    }

    #[test]
    fn jacobi_diagonalises_symmetric_matrix() {
        let a = [[4.0, 1.0, -2.0], [1.0, 2.0, 0.5], [-2.0, 0.5, 3.0]];
        let (l, v) = symmetric_eigen(a);
        for k in 0..3 {
            let x = [v[0][k], v[1][k], v[2][k]];
            let ax = [dot(a[0], x), dot(a[1], x), dot(a[2], x)];
            for i in 0..3 {
                assert!((ax[i] - l[k] * x[i]).abs() < 1e-12);
            }
        }
        assert!((l.iter().sum::<f64>() - 9.0).abs() < 1e-12);
    }
}
