//! Tavares (UFRJ) breakage model: fracture energy per particle, damage accumulation and
//! mass-conserving progeny (Tavares & King 1998; Tavares 2009; paper section 2.1).
//!
//! Each breakable body carries a fracture energy (J/kg), sampled once from the upper-truncated
//! log-normal about E50(d). In contact it absorbs the elastic strain energy of its contacts
//! (normal, plus `shear_fraction` of the tangential), its share 1/(1 + Kp/Ks) by plane-strain
//! stiffness, summed over simultaneous contacts. That sum is watched every step: reaching the
//! current fracture energy breaks the body at once (slow crushing breaks without unloading).
//! A stressing event ends when the sum falls below half its peak; the peak then damages the
//! body (Eq 5–6) unless it is below `e_min`.
pub mod progeny;
pub mod rng;

use serde::{Deserialize, Serialize};

use crate::error::{check_range, SimError};

/// Parameters of the Tavares model (paper Table 7). Energies in J/kg, lengths in m.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TavaresParams {
    pub e_inf: f64,
    pub d0: f64,
    pub phi: f64,
    pub sigma: f64,
    pub gamma: f64,
    pub a: f64,
    pub b: f64,
    /// Emax / E50; infinite for the untruncated log-normal.
    pub e_max_ratio: f64,
    pub d_min: f64,
    pub e_min: f64,
    pub shear_fraction: f64,
    pub kp_over_ks: f64,
    /// Upper bound of t10 (fraction; the paper's "Max t10", EDEM's cap); infinite for none.
    #[serde(default = "no_cap")]
    pub t10_max: f64,
}

fn no_cap() -> f64 {
    f64::INFINITY
}

impl TavaresParams {
    pub fn validate(&self) -> Result<(), SimError> {
        check_range("Tavares.e_inf", self.e_inf, 1e-9, 1e9, "J/kg")?;
        check_range("Tavares.d0", self.d0, 0.0, 10.0, "m")?;
        check_range("Tavares.phi", self.phi, 0.0, 100.0, "")?;
        check_range("Tavares.sigma", self.sigma, 1e-6, 10.0, "")?;
        check_range("Tavares.gamma", self.gamma, 1e-6, 1e3, "")?;
        check_range("Tavares.a", self.a, 0.0, 1.0, "(fraction)")?;
        check_range("Tavares.b", self.b, 0.0, 1e3, "")?;
        if !(self.e_max_ratio > 1.0) {
            return Err(SimError::InvalidInput(format!(
                "Tavares.e_max_ratio = {} must be > 1 (Emax/E50), or inf for no truncation",
                self.e_max_ratio
            )));
        }
        check_range("Tavares.d_min", self.d_min, 0.0, 1.0, "m")?;
        check_range("Tavares.e_min", self.e_min, 0.0, 1e9, "J/kg")?;
        check_range("Tavares.shear_fraction", self.shear_fraction, 0.0, 1.0, "")?;
        check_range("Tavares.kp_over_ks", self.kp_over_ks, 0.0, 1e6, "")?;
        if !(self.t10_max > 0.0) {
            return Err(SimError::InvalidInput(format!(
                "Tavares.t10_max = {} must be > 0 (a fraction, 0.0497 for 4.97 %), or inf for no cap",
                self.t10_max
            )));
        }
        Ok(())
    }
}

impl TavaresParams {
    /// Median fracture energy of a particle of diameter d (m), Eq 3:
    /// E50(d) = E∞/(1 + Kp/Ks)·[1 + (d0/d)^φ].
    pub fn e50(&self, d: f64) -> f64 {
        self.e_inf / (1.0 + self.kp_over_ks) * (1.0 + (self.d0 / d).powf(self.phi))
    }

    /// Fracture energy for the standard-normal draw z: E* = E50·e^{σz}, E = Emax·E*/(Emax + E*).
    /// With truncation the median of E is Emax·E50/(Emax + E50), below E50.
    pub fn fracture_energy(&self, d: f64, z: f64) -> f64 {
        let e50 = self.e50(d);
        let e_star = e50 * (self.sigma * z).exp();
        if self.e_max_ratio.is_infinite() {
            e_star
        } else {
            let e_max = self.e_max_ratio * e50;
            e_max * e_star / (e_max + e_star)
        }
    }

    /// t10 (fraction) after breaking with specific energy `e` (J/kg), Eq 9: A[1 − exp(−b·e/E50)],
    /// capped at `t10_max`.
    pub fn t10(&self, d: f64, e: f64) -> f64 {
        (self.a * (1.0 - (-self.b * e / self.e50(d)).exp())).min(self.t10_max)
    }
}

/// Damage of one stressing event, the root D ∈ [0, 1) of D = [2γ/(2γ − 5D + 5)·x]^(2γ/5),
/// x = absorbed/fracture energy < 1, by bisection (the right side is increasing in D and the
/// root is unique; fixed-point iteration from 0 is slow near x → 1).
pub fn damage(x: f64, gamma: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let p = 2.0 * gamma / 5.0;
    let f = |d: f64| d - (2.0 * gamma / (2.0 * gamma - 5.0 * d + 5.0) * x).powf(p);
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// One breakage, as reported by `Simulation::breakage_events`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BreakageEvent {
    pub time: f64,
    pub parent_id: u64,
    /// Volume-equivalent diameter (m).
    pub parent_diameter: f64,
    /// Specific energy absorbed when it broke (J/kg).
    pub absorbed_energy: f64,
    /// Fraction of the parent's mass finer than a tenth of its size.
    pub t10: f64,
    pub n_fragments: u32,
    /// Mass below d_min that left the domain (kg).
    pub fines_mass: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damage_solves_its_equation() {
        for &g in &[1.0, 2.0, 5.0] {
            for k in 1..10 {
                let x = k as f64 / 10.0;
                let d = damage(x, g);
                let rhs = (2.0 * g / (2.0 * g - 5.0 * d + 5.0) * x).powf(2.0 * g / 5.0);
                assert!((d - rhs).abs() < 1e-12, "γ = {g}, x = {x}");
            }
        }
        assert!(damage(1.0 - 1e-9, 5.0) > 0.99);
    }
}
