//! Rolling resistance: constant directional torque (type A) or elastic–plastic spring–dashpot.
use super::{ContactHistory, ContactKinematics, PairParams};
use crate::lanes::select3;
use crate::material::RollingModel;
use crate::math::*;

/// Rolling torque on the first body, per metre of lever for the constant model (see [`super::ContactForce`]).
#[inline]
pub fn rolling_torque(
    k: &ContactKinematics,
    p: &PairParams,
    h: &mut ContactHistory,
    normal_force: f64,
    normal_stiffness: f64,
    dt: f64,
) -> Vec3 {
    match p.rolling_model {
        RollingModel::Cdt => constant_torque(k, p.rolling_friction, normal_force),
        RollingModel::Epsd => {
            if p.rolling_friction == 0.0 {
                return ZERO;
            }
            // Ai et al. (2011): kr = 2.25 kn μr² R*², elastic torque capped at μr R* Fn,
            // dashpot η·2√(Ir kr) switched off while the torque is fully mobilised.
            let (n, w) = (k.normal, rolling_rate(k));
            let r_star = p.hm.r_star;
            let kr = 2.25 * normal_stiffness * p.rolling_friction.powi(2) * r_star.powi(2);
            let mut m = h.rolling;
            m = sub(m, scale(n, dot(m, n)));
            axpy(&mut m, -kr * dt, w);
            let m_max = p.rolling_friction * r_star * normal_force;
            let mmag = norm(m);
            let mut total = m;
            if mmag > m_max {
                m = if mmag > 0.0 { scale(m, m_max / mmag) } else { ZERO };
                total = m;
            } else if p.rolling_damping > 0.0 {
                let cr = p.rolling_damping * 2.0 * (p.rolling_inertia_contact * kr).sqrt();
                axpy(&mut total, -cr, w);
            }
            h.rolling = m;
            total
        }
    }
}

/// Rolling is the relative rotation about axes in the tangent plane; twist is not resisted.
#[inline(always)]
fn rolling_rate<T: Real>(k: &ContactKinematics<T>) -> [T; 3] {
    sub(k.rel_omega, scale(k.normal, dot(k.rel_omega, k.normal)))
}

/// Type A: −μr Fn ω̂ against the rolling rate ω (zero while it, μr or Fn is zero). Written over
/// [`Real`] for the pair loop's lanes.
#[inline(always)]
pub fn constant_torque<T: Real>(k: &ContactKinematics<T>, rolling_friction: T, normal_force: T) -> [T; 3] {
    let zero = T::splat(0.0);
    let w = rolling_rate(k);
    let wmag = norm(w);
    let acting = rolling_friction.ne(zero) & wmag.ne(zero) & normal_force.ne(zero);
    select3(acting, scale(w, -rolling_friction * normal_force / wmag), zero3())
}
