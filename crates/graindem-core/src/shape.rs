//! Rigid multi-sphere clumps: mass properties of the union of overlapping spheres.
//!
//! Volume, centre of mass and inertia are integrated over the *union* of the spheres, not summed
//! per sphere (which counts overlaps twice). Along x the union of the spheres' chords is integrated
//! exactly (interval union with closed-form moments); over (y, z) a midpoint rule on an n × n grid
//! is used. The error of that 2-D rule falls like n^-1.5 (the chord length has a square-root edge);
//! at the default n = 400 volume and inertia are within ~1e-5 relative of exact (tested).
use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::math::{matrix_to_quat, symmetric_eigen, Quat, Vec3};

/// Mass properties per unit density (volume in m³, inertia in m⁵) of a shape in its own frame.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MassProperties {
    pub volume: f64,
    pub center_of_mass: Vec3,
    /// Inertia tensor about the centre of mass, in the shape's frame, divided by density.
    pub inertia: [[f64; 3]; 3],
    /// Principal moments (ascending) per unit density.
    pub principal_moments: Vec3,
    /// Rotation from the principal frame into the shape's frame.
    pub principal_orientation: Quat,
}

pub const DEFAULT_RESOLUTION: usize = 400;

/// Mass properties of the union of `spheres` = (x, y, z, r) on an n × n quadrature grid.
pub fn union_mass_properties(spheres: &[[f64; 4]], n: usize) -> Result<MassProperties, SimError> {
    if spheres.is_empty() {
        return Err(SimError::InvalidInput("Clump.spheres is empty: a clump needs at least one sphere".into()));
    }
    for (k, s) in spheres.iter().enumerate() {
        if !(s[3] > 0.0) || !s.iter().all(|v| v.is_finite()) {
            return Err(SimError::InvalidInput(format!(
                "Clump.spheres[{k}] = {s:?}: radius must be > 0 and all values finite"
            )));
        }
    }
    if n < 8 {
        return Err(SimError::InvalidInput(format!("resolution = {n} must be at least 8")));
    }
    let (vol, m1, m2) = if spheres.len() == 1 {
        single_sphere_moments(spheres[0])
    } else {
        union_moments(spheres, n)
    };
    let com = [m1[0] / vol, m1[1] / vol, m1[2] / vol];
    // Second moments about the centre of mass.
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = m2[i][j] - vol * com[i] * com[j];
        }
    }
    let tr = c[0][0] + c[1][1] + c[2][2];
    let mut inertia = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inertia[i][j] = if i == j { tr } else { 0.0 } - c[i][j];
        }
    }
    let (mut moments, mut axes) = symmetric_eigen(inertia);
    // Sort ascending so the principal frame is reproducible.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| moments[a].partial_cmp(&moments[b]).unwrap());
    let m_sorted = [moments[order[0]], moments[order[1]], moments[order[2]]];
    let mut a_sorted = [[0.0; 3]; 3];
    for (col, &o) in order.iter().enumerate() {
        for row in 0..3 {
            a_sorted[row][col] = axes[row][o];
        }
    }
    let det = a_sorted[0][0] * (a_sorted[1][1] * a_sorted[2][2] - a_sorted[1][2] * a_sorted[2][1])
        - a_sorted[0][1] * (a_sorted[1][0] * a_sorted[2][2] - a_sorted[1][2] * a_sorted[2][0])
        + a_sorted[0][2] * (a_sorted[1][0] * a_sorted[2][1] - a_sorted[1][1] * a_sorted[2][0]);
    if det < 0.0 {
        for row in a_sorted.iter_mut() {
            row[2] = -row[2];
        }
    }
    moments = m_sorted;
    axes = a_sorted;
    Ok(MassProperties {
        volume: vol,
        center_of_mass: com,
        inertia,
        principal_moments: moments,
        principal_orientation: matrix_to_quat(axes),
    })
}

type Moments = (f64, Vec3, [[f64; 3]; 3]);

fn single_sphere_moments(s: [f64; 4]) -> Moments {
    let r = s[3];
    let vol = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let c = [s[0], s[1], s[2]];
    let mut m2 = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m2[i][j] = vol * c[i] * c[j] + if i == j { vol * r * r / 5.0 } else { 0.0 };
        }
    }
    (vol, [vol * c[0], vol * c[1], vol * c[2]], m2)
}

fn union_moments(spheres: &[[f64; 4]], n: usize) -> Moments {
    let lo_y = spheres.iter().map(|s| s[1] - s[3]).fold(f64::INFINITY, f64::min);
    let hi_y = spheres.iter().map(|s| s[1] + s[3]).fold(f64::NEG_INFINITY, f64::max);
    let lo_z = spheres.iter().map(|s| s[2] - s[3]).fold(f64::INFINITY, f64::min);
    let hi_z = spheres.iter().map(|s| s[2] + s[3]).fold(f64::NEG_INFINITY, f64::max);
    let (hy, hz) = ((hi_y - lo_y) / n as f64, (hi_z - lo_z) / n as f64);
    let da = hy * hz;
    let (mut v, mut m1, mut m2) = (0.0, [0.0; 3], [[0.0; 3]; 3]);
    let mut chords: Vec<(f64, f64)> = Vec::with_capacity(spheres.len());
    for iy in 0..n {
        let y = lo_y + (iy as f64 + 0.5) * hy;
        for iz in 0..n {
            let z = lo_z + (iz as f64 + 0.5) * hz;
            chords.clear();
            for s in spheres {
                let h2 = s[3] * s[3] - (y - s[1]).powi(2) - (z - s[2]).powi(2);
                if h2 > 0.0 {
                    let w = h2.sqrt();
                    chords.push((s[0] - w, s[0] + w));
                }
            }
            if chords.is_empty() {
                continue;
            }
            chords.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
            let (mut len, mut sx, mut sxx) = (0.0, 0.0, 0.0);
            let (mut a, mut b) = chords[0];
            let mut flush = |a: f64, b: f64| {
                len += b - a;
                sx += 0.5 * (b * b - a * a);
                sxx += (b * b * b - a * a * a) / 3.0;
            };
            for &(ca, cb) in &chords[1..] {
                if ca > b {
                    flush(a, b);
                    a = ca;
                    b = cb;
                } else if cb > b {
                    b = cb;
                }
            }
            flush(a, b);
            v += len * da;
            m1[0] += sx * da;
            m1[1] += y * len * da;
            m1[2] += z * len * da;
            m2[0][0] += sxx * da;
            m2[1][1] += y * y * len * da;
            m2[2][2] += z * z * len * da;
            m2[0][1] += y * sx * da;
            m2[0][2] += z * sx * da;
            m2[1][2] += y * z * len * da;
        }
    }
    m2[1][0] = m2[0][1];
    m2[2][0] = m2[0][2];
    m2[2][1] = m2[1][2];
    (v, m1, m2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// Two equal spheres of radius r, centres 2a apart: union volume = 2·(4/3)πr³ − lens,
    /// lens = π(4r + d)(2r − d)²/12 with d = 2a.
    #[test]
    fn two_sphere_union_volume_and_inertia_match_closed_form() {
        let (r, a) = (1.0, 0.5);
        let p = union_mass_properties(&[[-a, 0.0, 0.0, r], [a, 0.0, 0.0, r]], DEFAULT_RESOLUTION).unwrap();
        let d = 2.0 * a;
        let exact = 2.0 * 4.0 / 3.0 * PI * r.powi(3) - PI * (4.0 * r + d) * (2.0 * r - d).powi(2) / 12.0;
        assert!(((p.volume - exact) / exact).abs() < 2e-5, "{} vs {}", p.volume, exact);
        // Axial inertia of the solid of revolution: ∫ π ρ(x)⁴ / 2 dx.
        let steps = 200_000;
        let (x0, x1) = (-(a + r), a + r);
        let h = (x1 - x0) / steps as f64;
        let mut ix = 0.0;
        for k in 0..steps {
            let x = x0 + (k as f64 + 0.5) * h;
            // The union's cross-section radius: the nearer sphere's, ρ² = r² − (|x| − a)².
            let rho2 = r * r - (x.abs() - a).powi(2);
            ix += PI * rho2.max(0.0).powi(2) / 2.0 * h;
        }
        let i_axial = p.principal_moments[0];
        assert!(((i_axial - ix) / ix).abs() < 5e-5, "{i_axial} vs {ix}");
        assert!(p.center_of_mass.iter().all(|c| c.abs() < 1e-12));
    }
}
