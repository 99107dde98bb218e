//! Errors of the engine: every message names the field or body concerned and what is allowed.
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// A parameter outside its allowed range.
    InvalidInput(String),
    /// The run cannot go on (NaN, excessive overlap); names step, time and body.
    Unstable(String),
    /// Reading or writing a file failed.
    Io(String),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::InvalidInput(m) | SimError::Unstable(m) | SimError::Io(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for SimError {}

impl From<std::io::Error> for SimError {
    fn from(e: std::io::Error) -> Self {
        SimError::Io(e.to_string())
    }
}

/// Refuse a value outside [lo, hi] (or NaN) with a message naming the field, value, range and unit.
pub fn check_range(field: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), SimError> {
    if value.is_nan() || value < lo || value > hi {
        let u = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        return Err(SimError::InvalidInput(format!(
            "{field} = {value}{u} is outside the allowed range [{lo}, {hi}]{u}"
        )));
    }
    Ok(())
}

pub fn check_finite_vec(field: &str, v: [f64; 3]) -> Result<(), SimError> {
    if !crate::math::is_finite(v) {
        return Err(SimError::InvalidInput(format!("{field} = {v:?} must be finite")));
    }
    Ok(())
}
