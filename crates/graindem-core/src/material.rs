//! Materials and the table of pair interactions between them.
use serde::{Deserialize, Serialize};

use crate::breakage::TavaresParams;
use crate::error::{check_range, SimError};

/// Elastic solid. SI units: density kg/m³, shear modulus Pa.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Material {
    pub name: String,
    pub density: f64,
    pub shear_modulus: f64,
    pub poisson: f64,
    pub breakage: Option<TavaresParams>,
}

impl Material {
    pub fn new(name: &str, density: f64, shear_modulus: f64, poisson: f64) -> Result<Self, SimError> {
        check_range("Material.density", density, 1e-6, 1e8, "kg/m³")?;
        check_range("Material.shear_modulus", shear_modulus, 1e2, 1e15, "Pa")?;
        check_range("Material.poisson", poisson, -0.999, 0.4999, "")?;
        Ok(Material { name: name.to_string(), density, shear_modulus, poisson, breakage: None })
    }
    /// Young's modulus Y = 2G(1 + ν).
    pub fn young(&self) -> f64 {
        2.0 * self.shear_modulus * (1.0 + self.poisson)
    }
    /// Plane-strain modulus K = Y/(1 − ν²), the stiffness the Tavares energy split uses.
    pub fn plane_strain_modulus(&self) -> f64 {
        self.young() / (1.0 - self.poisson * self.poisson)
    }
    /// Rayleigh time of a sphere of radius `r`: T_R = πR√(ρ/G)/(0.1631ν + 0.8766).
    pub fn rayleigh_time(&self, r: f64) -> f64 {
        std::f64::consts::PI * r * (self.density / self.shear_modulus).sqrt() / (0.1631 * self.poisson + 0.8766)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RollingModel {
    /// Constant directional torque −μr Fn R ω̂ (EDEM "standard", LIGGGHTS cdt, Ai et al. type A).
    Cdt,
    /// Elastic–plastic spring–dashpot (Ai et al. 2011, type C).
    Epsd,
}

/// Contact parameters of one pair of materials.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Interaction {
    pub restitution: f64,
    pub friction: f64,
    pub rolling_friction: f64,
    pub rolling_model: RollingModel,
    /// Viscous damping ratio of the EPSD rolling dashpot (fraction of critical).
    pub rolling_damping: f64,
    /// Damping coefficient of the Hertz–Mindlin dashpot, chosen so that an isolated normal impact
    /// rebounds with exactly `restitution` (see [`damping_for_restitution`]).
    pub beta: f64,
}

impl Interaction {
    pub fn new(
        restitution: f64,
        friction: f64,
        rolling_friction: f64,
        rolling_model: RollingModel,
        rolling_damping: f64,
    ) -> Result<Self, SimError> {
        check_range("restitution", restitution, 0.01, 1.0, "")?;
        check_range("friction", friction, 0.0, 10.0, "")?;
        check_range("rolling_friction", rolling_friction, 0.0, 10.0, "")?;
        check_range("rolling_damping", rolling_damping, 0.0, 10.0, "")?;
        Ok(Interaction {
            restitution,
            friction,
            rolling_friction,
            rolling_model,
            rolling_damping,
            beta: damping_for_restitution(restitution),
        })
    }
}

/// Restitution of an isolated Hertzian impact with the EDEM dashpot and no tensile force.
///
/// With overlap scaled by (m*v²/k)^(2/5) and time by that length over v, the impact obeys
/// X'' = −max(0, X^1.5 + √5·g·X^0.25·X'), X(0)=0, X'(0)=1, whatever the materials and speed; the
/// restitution is −X' at separation (g = −β of EDEM's notation, ≥ 0).
pub fn restitution_for_damping(g: f64) -> f64 {
    let c = 5f64.sqrt() * g;
    let accel = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        let f = x.powf(1.5) + c * x.powf(0.25) * v;
        -f.max(0.0)
    };
    // Undamped contact lasts ≈ 3.22 scaled units; RK4 with h = 1e-3 resolves it to ~1e-10.
    let h = 1e-3;
    let (mut x, mut v) = (0.0f64, 1.0f64);
    for _ in 0..200_000 {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if xn <= 0.0 && vn < 0.0 {
            return -vn;
        }
        if vn >= 0.0 && xn <= 0.0 {
            return 0.0;
        }
        // Force cut off while still overlapping: the body leaves at constant speed.
        if vn < 0.0 && accel(xn, vn) == 0.0 {
            return -vn;
        }
        x = xn;
        v = vn;
    }
    0.0
}

/// Damping coefficient g ≥ 0 that gives restitution `e` (bisection on the monotone map above).
pub fn damping_for_restitution(e: f64) -> f64 {
    if e >= 1.0 {
        return 0.0;
    }
    // EDEM's own formula as the starting bracket: its g under-damps once the tension is cut off.
    let ln_e = e.ln();
    let g_edem = -ln_e / (ln_e * ln_e + std::f64::consts::PI.powi(2)).sqrt();
    let (mut lo, mut hi) = (0.0, g_edem.max(0.01));
    while restitution_for_damping(hi) > e {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if restitution_for_damping(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corrected_damping_inverts_restitution() {
        for &e in &[0.1, 0.3, 0.5, 0.7, 0.9, 0.99] {
            let g = damping_for_restitution(e);
            assert!((restitution_for_damping(g) - e).abs() < 1e-9, "e = {e}");
        }
        assert!((restitution_for_damping(0.0) - 1.0).abs() < 1e-9);
    }
}
