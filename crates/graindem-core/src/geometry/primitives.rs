//! Analytic walls: infinite plane, box (particles inside), finite cylinder.
use serde::{Deserialize, Serialize};

use super::WallHit;
use crate::math::*;

/// One-sided plane; particles live on the side the normal points to.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plane {
    pub point: Vec3,
    pub normal: Vec3,
}

impl Plane {
    #[inline]
    pub fn hits(&self, c: Vec3, r: f64, feature: u32, out: &mut Vec<WallHit>) {
        let d = dot(sub(c, self.point), self.normal);
        // A centre behind the plane by up to r still counts, so a tunnelling sphere is caught by
        // the overlap check instead of escaping silently.
        if d < r && d > -r {
            out.push(WallHit { point: sub(c, scale(self.normal, d)), normal: self.normal, overlap: r - d, feature });
        }
    }
}

/// Axis-aligned box (in the wall's rest frame) holding particles inside; faces can be left open.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BoxInside {
    pub lo: Vec3,
    pub hi: Vec3,
    /// Open faces, in the order −x, +x, −y, +y, −z, +z.
    pub open: [bool; 6],
}

impl BoxInside {
    /// Each closed face is a plane facing inwards (see [`Plane::hits`]).
    pub fn hits(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        for axis in 0..3 {
            for (side, sign) in [(0usize, 1.0f64), (1, -1.0)] {
                let face = 2 * axis + side;
                // distance of the centre inside the face
                let d = if side == 0 { c[axis] - self.lo[axis] } else { self.hi[axis] - c[axis] };
                if self.open[face] || !(d < r && d > -r) {
                    continue;
                }
                let (mut normal, mut point) = (ZERO, c);
                normal[axis] = sign;
                point[axis] = if side == 0 { self.lo[axis] } else { self.hi[axis] };
                out.push(WallHit { point, normal, overlap: r - d, feature: face as u32 });
            }
        }
    }
    pub fn triangles(&self) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let (l, h) = (self.lo, self.hi);
        let v: Vec<Vec3> = (0..8)
            .map(|k| [if k & 1 == 0 { l[0] } else { h[0] }, if k & 2 == 0 { l[1] } else { h[1] }, if k & 4 == 0 { l[2] } else { h[2] }])
            .collect();
        let quads: [([u32; 4], usize); 6] = [
            ([0, 2, 6, 4], 0),
            ([1, 5, 7, 3], 1),
            ([0, 4, 5, 1], 2),
            ([2, 3, 7, 6], 3),
            ([0, 1, 3, 2], 4),
            ([4, 6, 7, 5], 5),
        ];
        let mut t = Vec::new();
        for (q, face) in quads {
            if !self.open[face] {
                t.push([q[0], q[1], q[2]]);
                t.push([q[0], q[2], q[3]]);
            }
        }
        (v, t)
    }
}

/// Finite cylinder: the lateral surface, contactable from inside and outside, with optional end discs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Cylinder {
    pub base: Vec3,
    pub axis: Vec3,
    pub radius: f64,
    pub length: f64,
    pub capped: bool,
}

impl Cylinder {
    pub fn hits(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        let rel = sub(c, self.base);
        let s = dot(rel, self.axis);
        let radial = sub(rel, scale(self.axis, s));
        let rho = norm(radial);
        let u = if rho > 0.0 { scale(radial, 1.0 / rho) } else { ZERO };
        // Lateral surface: closest point on the finite tube (rim included).
        let sc = s.clamp(0.0, self.length);
        if rho > 0.0 {
            let q = add(add(self.base, scale(self.axis, sc)), scale(u, self.radius));
            push_sphere_point(c, r, q, 0, out);
        }
        if self.capped {
            for (k, at) in [(1u32, 0.0), (2u32, self.length)] {
                let rr = rho.min(self.radius);
                let q = add(add(self.base, scale(self.axis, at)), scale(u, rr));
                // The rim is already a lateral contact; the disc only counts over its interior.
                if rho < self.radius {
                    push_sphere_point(c, r, q, k, out);
                }
            }
        }
    }
    pub fn triangles(&self, segments: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let a = self.axis;
        let helper = if a[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
        let e1 = normalized(cross(a, helper));
        let e2 = cross(a, e1);
        let mut v = Vec::new();
        for k in 0..segments {
            let th = 2.0 * std::f64::consts::PI * k as f64 / segments as f64;
            let dir = add(scale(e1, th.cos() * self.radius), scale(e2, th.sin() * self.radius));
            v.push(add(self.base, dir));
            v.push(add(add(self.base, scale(a, self.length)), dir));
        }
        let mut t = Vec::new();
        let n = segments as u32;
        for k in 0..n {
            let (a0, a1, b0, b1) = (2 * k, 2 * k + 1, 2 * ((k + 1) % n), 2 * ((k + 1) % n) + 1);
            t.push([a0, b0, b1]);
            t.push([a0, b1, a1]);
        }
        (v, t)
    }
}

/// Contact of a sphere (centre c, radius r) with the wall point q, normal from q to c.
#[inline]
pub fn push_sphere_point(c: Vec3, r: f64, q: Vec3, feature: u32, out: &mut Vec<WallHit>) {
    let d = sub(c, q);
    let dist2 = norm2(d);
    if dist2 < r * r && dist2 > 0.0 {
        let dist = dist2.sqrt();
        out.push(WallHit { point: q, normal: scale(d, 1.0 / dist), overlap: r - dist, feature });
    }
}
