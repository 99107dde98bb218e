//! Progeny of a breakage: fragment sizes from t10 and their placement inside the parent.
//!
//! Sizes follow the power-law (Gaudin–Schuhmann) progeny distribution, the one-parameter
//! t-family it implies: the cumulative mass passing size x is P(x) = (x/d)^m with
//! m = log10(1/t10), so t_n = P(d/n) = t10^(log10 n) (t10 at n = 10, all mass below the parent).
//! The distribution is binned in classes of a 2^(1/3) size ratio (each class halves the
//! fragment mass) from half the parent's mass down to d_min; each class is filled with
//! fragments at its upper size, the remainder carried to the next finer class; what is left
//! below d_min leaves the domain as fines. Fragment mass is set from its size at the material
//! density, so parent mass = fragment mass + fines mass exactly.
//!
//! Fragments are placed inside the parent's spheres by random sequential addition, largest
//! first, without overlapping each other; their contact radius is the mass-equivalent radius
//! times a common factor s ≤ 1, lowered until all fit (a dense packing of spheres cannot fill
//! the parent's volume). `clear` rejects places that overlap neighbours or walls.
use crate::math::*;

#[derive(Clone, Debug)]
pub struct Fragment {
    pub center: Vec3,
    pub contact_radius: f64,
    pub mass: f64,
    /// Mass-equivalent diameter at the material density (m).
    pub diameter: f64,
}

/// Fragment masses for a parent of mass `mass` and size `d` breaking with `t10` (fraction):
/// returns (fragment masses, largest first; fines mass).
pub fn fragment_masses(mass: f64, d: f64, t10: f64, d_min: f64) -> (Vec<f64>, f64) {
    let t10 = t10.clamp(1e-9, 1.0 - 1e-9);
    let m = (1.0 / t10).log10();
    let passing = |x: f64| (x / d).min(1.0).powf(m);
    let ratio = 2f64.powf(-1.0 / 3.0);
    let mut out = Vec::new();
    let mut upper = d * ratio; // half the parent's mass
    let mut carried = mass * (1.0 - passing(upper));
    let mut fragment_mass = mass * 0.5;
    while upper > d_min {
        let lower = (upper * ratio).max(d_min);
        let class_mass = carried + mass * (passing(upper) - passing(lower));
        let n = (class_mass / fragment_mass).floor();
        for _ in 0..n as usize {
            out.push(fragment_mass);
        }
        carried = class_mass - n * fragment_mass;
        upper = lower;
        fragment_mass *= 0.5;
        if lower <= d_min {
            break;
        }
    }
    // The last remainder is one fragment if it is at least a d_min sphere, else fines.
    let d_min_mass = mass * (d_min / d).powi(3);
    if carried >= d_min_mass && carried > 0.0 {
        out.push(carried);
    }
    let fines = mass - out.iter().sum::<f64>();
    (out, fines.max(0.0))
}

/// Place `masses` (largest first) inside the union of `parent` spheres (world centre, radius).
/// `rand()` gives uniform numbers in (0, 1); `clear(p, r)` says whether a sphere there is free
/// of neighbours and walls. Returns the fragments, or None if nothing fits (the parent then
/// stays whole).
pub fn place(
    masses: &[f64],
    density: f64,
    parent: &[(Vec3, f64)],
    mut rand: impl FnMut() -> f64,
    clear: impl Fn(Vec3, f64) -> bool,
) -> Option<Vec<Fragment>> {
    let diam: Vec<f64> = masses.iter().map(|m| (6.0 * m / (std::f64::consts::PI * density)).cbrt()).collect();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut parent_vol = 0.0;
    for (c, r) in parent {
        for k in 0..3 {
            lo[k] = lo[k].min(c[k] - r);
            hi[k] = hi[k].max(c[k] + r);
        }
        parent_vol += r * r * r;
    }
    let frag_vol: f64 = diam.iter().map(|x| (0.5 * x).powi(3)).sum();
    // Start above the density random sequential addition of unequal spheres reaches (~0.5 by
    // volume) and shrink in small steps: the larger s, the less the fragments' mass is
    // concentrated in their contact spheres (effective density 1/s³ of the material's).
    let mut s = (0.5 * parent_vol / frag_vol.max(1e-300)).cbrt().min(1.0);
    for _attempt in 0..80 {
        let mut placed: Vec<Fragment> = Vec::with_capacity(masses.len());
        let mut ok = true;
        for (k, &m) in masses.iter().enumerate() {
            let rc = 0.5 * s * diam[k];
            let mut found = None;
            for _try in 0..500 {
                let p = [0, 1, 2].map(|a| lo[a] + rand() * (hi[a] - lo[a]));
                let inside = parent.iter().any(|(c, r)| norm(sub(p, *c)) <= r - rc);
                if !inside {
                    continue;
                }
                let free = placed.iter().all(|f| norm(sub(p, f.center)) >= rc + f.contact_radius);
                if free && clear(p, rc) {
                    found = Some(p);
                    break;
                }
            }
            match found {
                Some(p) => placed.push(Fragment { center: p, contact_radius: rc, mass: m, diameter: diam[k] }),
                None => {
                    ok = false;
                    break;
                }
            }
        }
        if ok {
            return Some(placed);
        }
        s *= 0.95;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masses_are_conserved_and_follow_the_power_law() {
        let (mass, d, d_min) = (3.5e-5, 4e-3, 0.3e-3);
        for &t10 in &[0.0155, 0.05, 0.2, 0.5] {
            let (frags, fines) = fragment_masses(mass, d, t10, d_min);
            let total: f64 = frags.iter().sum::<f64>() + fines;
            assert!(((total - mass) / mass).abs() < 1e-12, "t10 = {t10}");
            assert!(frags.len() >= 2 || fines > 0.0);
            // Mass finer than d/10 (fragments by their size, plus fines) is t10 to within one
            // class of the binning (a fragment's size is its class's upper bound).
            let rho_equiv = mass / (d * d * d);
            let finer: f64 = frags.iter().filter(|&&m| (m / rho_equiv).cbrt() < d / 10.0).sum::<f64>() + fines;
            let m = (1.0f64 / t10).log10();
            let lo = (0.1f64 * 2f64.powf(-1.0 / 3.0)).powf(m);
            let hi = (0.1f64 * 2f64.powf(1.0 / 3.0)).powf(m);
            assert!(finer / mass >= lo * 0.999 && finer / mass <= hi * 1.001, "t10 = {t10}: {} not in [{lo}, {hi}]", finer / mass);
        }
    }
}
