//! Hertz–Mindlin (no slip) normal and tangential forces, as EDEM defines them.
//!
//! Fn = 4/3 E*√R* δ^1.5 with a dashpot −2√(5/6) β √(Sn m*) vn, Sn = 2E*√(R*δ); the total normal
//! force is never attractive (no pull at separation), and β is the corrected coefficient of
//! [`crate::material::damping_for_restitution`] so the rebound gives back the input restitution.
//! Tangential: St = 8G*√(R*δ) on the accumulated tangential displacement, dashpot with St,
//! Coulomb limit μFn.
use super::{ContactHistory, ContactKinematics, PairParams};
use crate::math::*;

const DASHPOT: f64 = 1.825_741_858_350_553_8; // 2√(5/6)

pub struct NormalTangential {
    pub force: Vec3,
    pub normal_force: f64,
    /// Sn = dFn/dδ of the elastic part, used by the EPSD rolling spring.
    pub normal_stiffness: f64,
}

#[inline]
pub fn normal_tangential(k: &ContactKinematics, p: &PairParams, h: &mut ContactHistory, dt: f64) -> NormalTangential {
    let n = k.normal;
    let delta = k.overlap;
    let sqrt_rd = (p.r_star * delta).sqrt();
    let sn = 2.0 * p.e_star * sqrt_rd;
    let vn = dot(k.rel_vel, n);
    let fn_elastic = 2.0 / 3.0 * sn * delta; // = 4/3 E* √R* δ^1.5
    let fn_damp = -DASHPOT * p.damping * (sn * p.m_star).sqrt() * vn;
    let fn_total = (fn_elastic + fn_damp).max(0.0);

    // Tangential displacement: project the stored one into the current tangent plane, keeping its length.
    let vt = sub(k.rel_vel, scale(n, vn));
    let mut xi = h.tangential;
    let old_len2 = norm2(xi);
    if old_len2 > 0.0 {
        xi = sub(xi, scale(n, dot(xi, n)));
        let new_len2 = norm2(xi);
        if new_len2 > 0.0 {
            xi = scale(xi, (old_len2 / new_len2).sqrt());
        }
    }
    axpy(&mut xi, dt, vt);
    let st = 8.0 * p.g_star * sqrt_rd;
    let ct = DASHPOT * p.damping * (st * p.m_star_t).sqrt();
    let mut ft = add(scale(xi, -st), scale(vt, -ct));
    let ft_max = p.friction * fn_total;
    let ft_mag2 = norm2(ft);
    if ft_mag2 > ft_max * ft_max {
        // Gross sliding: force at the Coulomb limit, spring reset so it alone carries that force.
        let ft_mag = ft_mag2.sqrt();
        ft = if ft_mag > 0.0 { scale(ft, ft_max / ft_mag) } else { ZERO };
        xi = if st > 0.0 { scale(ft, -1.0 / st) } else { ZERO };
    }
    h.tangential = xi;
    NormalTangential { force: add(scale(n, fn_total), ft), normal_force: fn_total, normal_stiffness: sn }
}
