//! Contact laws, composed of a normal, a tangential and a rolling sub-model (LIGGGHTS style).
//!
//! `hertz_mindlin` holds the normal and tangential parts, `rolling` the rolling-resistance
//! models; both act on the per-contact [`ContactHistory`].
pub mod hertz_mindlin;
pub mod rolling;

use serde::{Deserialize, Serialize};

pub use hertz_mindlin::HertzMindlin;

use crate::material::{Interaction, Material, RollingModel};
use crate::math::{norm2, Vec3, ZERO};

/// State a contact carries from step to step (and across neighbour-list rebuilds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ContactHistory {
    /// Accumulated tangential displacement, kept in the current tangent plane (m).
    pub tangential: Vec3,
    /// Elastic part of the EPSD rolling torque (N m), acting on the first body.
    pub rolling: Vec3,
    /// Overlap at the last step (m); kept for wall contacts only (see [`PairHistory`]).
    pub overlap: f64,
}

/// What the neighbour list keeps of a sphere pair's [`ContactHistory`] in its main array: the
/// tangential displacement. The EPSD rolling torque is kept apart, and only while a law uses
/// it; the overlap is the kinematics' own each step (no law reads it back), so it is not kept
/// (24 of the 56 bytes an entry for every other law). A pair apart has a zero history; so may
/// a touching one that has not yet moved sideways, which is the same thing to every law.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PairHistory {
    pub tangential: Vec3,
}

/// Whether a list entry has a history to keep (at a rebuild) or to reset (once its spheres
/// part): its tangential displacement, or its EPSD rolling torque (`rolling`, where the list
/// keeps one).
#[inline(always)]
pub(crate) fn has_history(pair: &PairHistory, rolling: Option<&Vec3>) -> bool {
    pair.tangential != ZERO || rolling.is_some_and(|r| *r != ZERO)
}

impl ContactHistory {
    #[inline]
    pub fn of_pair(h: PairHistory, rolling: Vec3) -> Self {
        ContactHistory { tangential: h.tangential, rolling, overlap: 0.0 }
    }

    #[inline]
    pub fn pair_part(&self) -> PairHistory {
        PairHistory { tangential: self.tangential }
    }
}

/// Effective properties of one contact, from the two materials and bodies.
#[derive(Clone, Copy, Debug)]
pub struct PairParams {
    /// E*, G*, R*, the effective masses, damping and friction (see [`HertzMindlin`]).
    pub hm: HertzMindlin,
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    pub rolling_damping: f64,
    /// Rolling inertia about the contact point (EPSD dashpot, Ai et al. 2011).
    pub rolling_inertia_contact: f64,
}

/// 1/E* = Σ(1−ν²)/Y and 1/G* = Σ(2−ν)/G over the two materials.
pub fn effective_moduli(a: &Material, b: &Material) -> (f64, f64) {
    let inv_e = (1.0 - a.poisson * a.poisson) / a.young() + (1.0 - b.poisson * b.poisson) / b.young();
    let inv_g = (2.0 - a.poisson) / a.shear_modulus + (2.0 - b.poisson) / b.shear_modulus;
    (1.0 / inv_e, 1.0 / inv_g)
}

/// Pair parameters that do not depend on geometry, cached per material pair.
#[derive(Clone, Copy, Debug)]
pub struct MaterialPair {
    pub e_star: f64,
    pub g_star: f64,
    pub damping: f64,
    pub friction: f64,
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    pub rolling_damping: f64,
    /// Share of the contact's strain energy the first body absorbs, 1/(1 + K1/K2), K = Y/(1 − ν²).
    pub share: f64,
    /// Fraction of the tangential strain energy counted for each body (Tavares `shear_fraction`).
    pub shear_fraction: (f64, f64),
    /// Whether either material breaks (strain energy is only tracked then).
    pub breakable: bool,
}

impl MaterialPair {
    pub fn new(a: &Material, b: &Material, it: &Interaction) -> Self {
        let (e_star, g_star) = effective_moduli(a, b);
        MaterialPair {
            e_star,
            g_star,
            damping: it.beta,
            friction: it.friction,
            rolling_friction: it.rolling_friction,
            rolling_model: it.rolling_model,
            rolling_damping: it.rolling_damping,
            share: 1.0 / (1.0 + a.plane_strain_modulus() / b.plane_strain_modulus()),
            shear_fraction: (
                a.breakage.as_ref().map_or(0.0, |t| t.shear_fraction),
                b.breakage.as_ref().map_or(0.0, |t| t.shear_fraction),
            ),
            breakable: a.breakage.is_some() || b.breakage.is_some(),
        }
    }

    /// Whether the pair loop's lanes can compute this pair's contacts: Hertz–Mindlin with
    /// constant (or no) rolling torque and no strain energy to track.
    pub fn fits_lanes(&self) -> bool {
        !self.breakable && !self.has_rolling_spring()
    }

    /// Whether the law keeps an elastic rolling torque from step to step (EPSD with friction).
    pub fn has_rolling_spring(&self) -> bool {
        self.rolling_model == RollingModel::Epsd && self.rolling_friction != 0.0
    }
}

/// Output of a contact law: force on the first body and its rolling torque. Elastic (EPSD)
/// rolling: `rolling` is the torque on the first body, the second gets −`rolling`. Constant
/// (type A) rolling: `rolling` is −μr Fn ω̂, the torque per metre of lever arm (EDEM: the
/// distance from a sphere's centre to the contact); each body gets it times its own lever, the
/// second with the opposite sign. Constant torques are kept apart from the others: they are
/// limited per body, over all its contacts, so together they only brake the rotation (see
/// `forces::gather`).
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactForce {
    pub force: Vec3,
    pub rolling: Vec3,
    pub constant_torque: bool,
}

/// Kinematics of a contact: unit normal from the second body to the first, overlap, relative
/// velocity of the first body's contact point and relative angular velocity.
#[derive(Clone, Copy, Debug)]
pub struct ContactKinematics<T = f64> {
    pub normal: [T; 3],
    pub overlap: T,
    pub rel_vel: [T; 3],
    pub rel_omega: [T; 3],
}

/// Elastic strain energy stored in a contact (J): normal (8/15)E*√R*δ^2.5 and tangential ½St|ξ|².
#[inline]
pub fn strain_energy(p: &PairParams, overlap: f64, h: &ContactHistory) -> (f64, f64) {
    let hm = &p.hm;
    let sqrt_rd = (hm.r_star * overlap).sqrt();
    let normal = 8.0 / 15.0 * hm.e_star * sqrt_rd * overlap * overlap;
    let tangential = 4.0 * hm.g_star * sqrt_rd * norm2(h.tangential);
    (normal, tangential)
}

/// Full contact force: Hertz–Mindlin normal and tangential parts plus rolling resistance.
#[inline]
pub fn contact_force(k: &ContactKinematics, p: &PairParams, h: &mut ContactHistory, dt: f64) -> ContactForce {
    let hm = hertz_mindlin::normal_tangential(k, &p.hm, &mut h.tangential, dt);
    ContactForce {
        force: hm.force,
        rolling: rolling::rolling_torque(k, p, h, hm.normal_force, hm.normal_stiffness, dt),
        constant_torque: p.rolling_model == RollingModel::Cdt,
    }
}
