//! Rolling resistance: constant directional torque (type A) or elastic–plastic spring–dashpot.
use super::{ContactHistory, ContactKinematics, PairParams};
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
    if p.rolling_friction == 0.0 {
        return ZERO;
    }
    let n = k.normal;
    // Rolling is the relative rotation about axes in the tangent plane; twist is not resisted.
    let w = sub(k.rel_omega, scale(n, dot(k.rel_omega, n)));
    match p.rolling_model {
        RollingModel::Cdt => {
            let wmag = norm(w);
            if wmag == 0.0 || normal_force == 0.0 {
                return ZERO;
            }
            scale(w, -p.rolling_friction * normal_force / wmag)
        }
        RollingModel::Epsd => {
            // Ai et al. (2011): kr = 2.25 kn μr² R*², elastic torque capped at μr R* Fn,
            // dashpot η·2√(Ir kr) switched off while the torque is fully mobilised.
            let kr = 2.25 * normal_stiffness * p.rolling_friction.powi(2) * p.r_star.powi(2);
            let mut m = h.rolling;
            m = sub(m, scale(n, dot(m, n)));
            axpy(&mut m, -kr * dt, w);
            let m_max = p.rolling_friction * p.r_star * normal_force;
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
