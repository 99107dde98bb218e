//! Hertz–Mindlin (no slip) normal and tangential forces, as EDEM defines them.
//!
//! Fn = 4/3 E*√R* δ^1.5 with a dashpot −2√(5/6) β √(Sn m*) vn, Sn = 2E*√(R*δ); the total normal
//! force is never attractive (no pull at separation), and β is the corrected coefficient of
//! [`crate::material::damping_for_restitution`] so the rebound gives back the input restitution.
//! Tangential: St = 8G*√(R*δ) on the accumulated tangential displacement, dashpot with St,
//! Coulomb limit μFn. Written over [`Real`], so it also runs on lanes of contacts.
use super::ContactKinematics;
use crate::lanes::select3;
use crate::math::*;

const DASHPOT: f64 = 1.825_741_858_350_553_8; // 2√(5/6)

/// What the law reads of a contact besides its kinematics (see [`super::PairParams`]).
#[derive(Clone, Copy, Debug)]
pub struct HertzMindlin<T = f64> {
    pub e_star: T,
    pub g_star: T,
    pub r_star: T,
    pub m_star: T,
    pub m_star_t: T,
    pub damping: T,
    pub friction: T,
}

pub struct NormalTangential<T = f64> {
    pub force: [T; 3],
    pub normal_force: T,
    /// Sn = dFn/dδ of the elastic part, used by the EPSD rolling spring.
    pub normal_stiffness: T,
}

/// The force on the first body; `tangential` is the contact's accumulated tangential
/// displacement, updated in place.
#[inline(always)]
pub fn normal_tangential<T: Real>(k: &ContactKinematics<T>, p: &HertzMindlin<T>, tangential: &mut [T; 3], dt: f64) -> NormalTangential<T> {
    let zero = T::splat(0.0);
    let n = k.normal;
    let delta = k.overlap;
    let sqrt_rd = (p.r_star * delta).sqrt();
    let sn = T::splat(2.0) * p.e_star * sqrt_rd;
    let vn = dot(k.rel_vel, n);
    let fn_elastic = T::splat(2.0 / 3.0) * sn * delta; // = 4/3 E* √R* δ^1.5
    let fn_damp = T::splat(-DASHPOT) * p.damping * (sn * p.m_star).sqrt() * vn;
    let fn_total = (fn_elastic + fn_damp).max(zero);

    // Tangential displacement: project the stored one into the current tangent plane, keeping
    // its length (unless it is zero, or lies along the normal).
    let vt = sub(k.rel_vel, scale(n, vn));
    let old = *tangential;
    let old_len2 = norm2(old);
    let projected = sub(old, scale(n, dot(old, n)));
    let new_len2 = norm2(projected);
    let stretch = T::select(new_len2.gt(zero), (old_len2 / new_len2).sqrt(), T::splat(1.0));
    let mut xi = select3(old_len2.gt(zero), scale(projected, stretch), old);
    axpy(&mut xi, T::splat(dt), vt);
    let st = T::splat(8.0) * p.g_star * sqrt_rd;
    let ct = T::splat(DASHPOT) * p.damping * (st * p.m_star_t).sqrt();
    let ft = add(scale(xi, -st), scale(vt, -ct));
    let ft_max = p.friction * fn_total;
    let ft_mag2 = norm2(ft);
    // Gross sliding: force at the Coulomb limit, spring reset so it alone carries that force.
    let sliding = ft_mag2.gt(ft_max * ft_max);
    let ft_mag = ft_mag2.sqrt();
    let ft_slide = select3(ft_mag.gt(zero), scale(ft, ft_max / ft_mag), zero3());
    let xi_slide = select3(st.gt(zero), scale(ft_slide, T::splat(-1.0) / st), zero3());
    let ft = select3(sliding, ft_slide, ft);
    *tangential = select3(sliding, xi_slide, xi);
    NormalTangential { force: add(scale(n, fn_total), ft), normal_force: fn_total, normal_stiffness: sn }
}
