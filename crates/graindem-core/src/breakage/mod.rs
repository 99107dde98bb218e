//! Tavares (UFRJ) breakage model: parameters attached to a breakable material.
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
        Ok(())
    }
}
