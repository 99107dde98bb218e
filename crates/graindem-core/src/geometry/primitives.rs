//! Analytic walls: infinite plane, rectangle, box (particles inside), finite cylinder.
use serde::{Deserialize, Serialize};

use super::WallHit;
use crate::error::SimError;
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

/// Flat rectangle (a floor with a slot beside it, a baffle), contactable from both sides as a
/// mesh is. One analytic closest point replaces the two triangles a mesh needs, with their sort
/// and shadow test (32 instructions a sphere against 362, callgrind, the paper's repose floor
/// and baffle), and a sphere sliding over it keeps one contact history instead of starting a
/// new one at the diagonal.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Rectangle {
    pub corner: Vec3,
    /// Unit directions of the two edges from the corner, and the edges' lengths.
    pub axes: [Vec3; 2],
    pub lengths: [f64; 2],
    /// axes[0] × axes[1]: the side a sphere exactly in the plane is pushed to.
    pub normal: Vec3,
}

impl Rectangle {
    /// The rectangle spanned by two perpendicular edge vectors from a corner.
    pub fn new(corner: Vec3, edge_a: Vec3, edge_b: Vec3) -> Result<Self, SimError> {
        for (name, v) in [("corner", corner), ("edge_a", edge_a), ("edge_b", edge_b)] {
            if !is_finite(v) {
                return Err(SimError::InvalidInput(format!("rectangle {name} = {v:?} must be finite")));
            }
        }
        let (la, lb) = (norm(edge_a), norm(edge_b));
        for (name, v, l) in [("edge_a", edge_a, la), ("edge_b", edge_b, lb)] {
            if !(l > 0.0) {
                return Err(SimError::InvalidInput(format!("rectangle {name} = {v:?} must be a non-zero vector")));
            }
        }
        let axes = [scale(edge_a, 1.0 / la), scale(edge_b, 1.0 / lb)];
        let cosine = dot(axes[0], axes[1]);
        if cosine.abs() > 1e-9 {
            return Err(SimError::InvalidInput(format!(
                "rectangle edge_b = {edge_b:?} must be perpendicular to edge_a = {edge_a:?} (the cosine between them is {cosine:.3e}, allowed |cos| <= 1e-9); other quadrilaterals are meshes"
            )));
        }
        Ok(Rectangle { corner, axes, lengths: [la, lb], normal: normalized(cross(axes[0], axes[1])) })
    }

    pub fn hits(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        let rel = sub(c, self.corner);
        let h = dot(rel, self.normal);
        if !(h.abs() < r) {
            return;
        }
        let (s, t) = (dot(rel, self.axes[0]), dot(rel, self.axes[1]));
        let (sc, tc) = (s.clamp(0.0, self.lengths[0]), t.clamp(0.0, self.lengths[1]));
        if sc == s && tc == t {
            // Over the face: the contact is along the normal, on the sphere's side of it.
            let normal = if h < 0.0 { scale(self.normal, -1.0) } else { self.normal };
            out.push(WallHit { point: sub(c, scale(self.normal, h)), normal, overlap: r - h.abs(), feature: 0 });
        } else {
            let q = add(self.corner, add(scale(self.axes[0], sc), scale(self.axes[1], tc)));
            push_sphere_point(c, r, q, 0, out);
        }
    }

    /// The two edge vectors from the corner.
    fn edges(&self) -> (Vec3, Vec3) {
        (scale(self.axes[0], self.lengths[0]), scale(self.axes[1], self.lengths[1]))
    }

    pub fn triangles(&self) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let ((a, b), c) = (self.edges(), self.corner);
        (vec![c, add(c, a), add(add(c, a), b), add(c, b)], vec![[0, 1, 2], [0, 2, 3]])
    }

    pub fn centre(&self) -> Vec3 {
        let (a, b) = self.edges();
        add(self.corner, scale(add(a, b), 0.5))
    }
}

/// Axis-aligned box (in the wall's rest frame) holding particles inside; faces can be left open.
/// Each closed face is the box's side, ending at the box's edges: boxes stacked on each other
/// (an open bottom over an open top) do not reach into each other.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BoxInside {
    pub lo: Vec3,
    pub hi: Vec3,
    /// Open faces, in the order −x, +x, −y, +y, −z, +z.
    pub open: [bool; 6],
}

impl BoxInside {
    /// A centre within the box's span on a closed face's other two axes touches the face
    /// along its axis, as a plane facing inwards does (see [`Plane::hits`]: one behind it by up
    /// to r is caught too). A centre out through an open face on one of those axes can touch
    /// only the face's rim, its closest point; one also behind the face is outside the box and
    /// touches nothing of it. A centre out through a closed face has tunnelled: every face
    /// still pushes it as its plane would, back into the box.
    pub fn hits(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        // A centre inside the box is within every face's span: the faces then need no span
        // test (asked of each face in reach, it cost the bed of grains 2.3 % a step).
        if (0..3).all(|b| c[b] >= self.lo[b] && c[b] <= self.hi[b]) {
            self.face_hits::<false>(c, r, out);
        } else {
            self.face_hits_outside(c, r, out);
        }
    }

    /// [`BoxInside::hits`] of a centre outside the box, through an open face or a closed one.
    #[inline(never)]
    fn face_hits_outside(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        self.face_hits::<true>(c, r, out);
    }

    /// [`BoxInside::hits`], the span of each face in reach tested with `SPAN` (else the
    /// centre is inside the box).
    #[inline(always)]
    fn face_hits<const SPAN: bool>(&self, c: Vec3, r: f64, out: &mut Vec<WallHit>) {
        // not out through an open face across axis b
        let within = |b: usize| !SPAN || !((self.open[2 * b] && c[b] < self.lo[b]) || (self.open[2 * b + 1] && c[b] > self.hi[b]));
        for axis in 0..3 {
            for (side, sign) in [(0usize, 1.0f64), (1, -1.0)] {
                let face = 2 * axis + side;
                // distance of the centre inside the face
                let d = if side == 0 { c[axis] - self.lo[axis] } else { self.hi[axis] - c[axis] };
                if self.open[face] || !(d < r && d > -r) {
                    continue;
                }
                let plane = if side == 0 { self.lo[axis] } else { self.hi[axis] };
                if within((axis + 1) % 3) && within((axis + 2) % 3) {
                    let (mut normal, mut point) = (ZERO, c);
                    normal[axis] = sign;
                    point[axis] = plane;
                    out.push(WallHit { point, normal, overlap: r - d, feature: face as u32 });
                } else if d >= 0.0 {
                    // beyond the span: the face's rim, its closest point
                    let mut rim: Vec3 = std::array::from_fn(|b| c[b].clamp(self.lo[b], self.hi[b]));
                    rim[axis] = plane;
                    push_sphere_point(c, r, rim, face as u32, out);
                }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{MeshScratch, TriMesh};

    /// A tilted rectangle, off the axes, and the two triangles of the same rectangle.
    fn tilted() -> (Rectangle, TriMesh) {
        let corner = [0.003, -0.002, 0.01];
        let (a, b) = ([0.02, 0.01, 0.0], [-0.0012, 0.0024, 0.006]);
        assert!(dot(a, b).abs() < 1e-18);
        let q = Rectangle::new(corner, a, b).unwrap();
        let v = vec![corner, add(corner, a), add(add(corner, a), b), add(corner, b)];
        (q, TriMesh::new(v, vec![[0, 1, 2], [0, 2, 3]]).unwrap())
    }

    /// Both find the closest point of the same flat patch, so they agree up to rounding: 1e-15 m
    /// on points ~0.02 m from the origin is a few ulps, 1e-12 on unit normals likewise (a
    /// near-edge normal divides by a distance down to ~1e-4 m). Only the feature differs: the
    /// mesh names a triangle, the rectangle has one face. Centres exactly in the plane are left
    /// out: there the mesh's normal is the direction of a rounding residue (the closed-form test
    /// below has the rectangle's).
    #[test]
    fn a_rectangle_touches_spheres_as_its_two_triangles_do() {
        let (q, mesh) = tilted();
        let (u, w, n) = (q.axes[0], q.axes[1], q.normal);
        let r = 1e-3;
        let (mut scratch, mut reached, mut off_face) = (MeshScratch::default(), 0, 0);
        for i in -3..=27 {
            for j in -3..=19 {
                for h in [-1.3e-3, -7e-4, -1e-4, 2e-4, 9e-4, 1.1e-3] {
                    let (s, t) = (-2e-3 + 9.3e-4 * i as f64, -2e-3 + 4.7e-4 * j as f64);
                    let c = add(q.corner, add(add(scale(u, s), scale(w, t)), scale(n, h)));
                    let (mut a, mut b) = (Vec::new(), Vec::new());
                    q.hits(c, r, &mut a);
                    mesh.hits(c, r, &mut scratch, &mut b);
                    assert_eq!(a.len(), b.len(), "sphere at s = {s}, t = {t}, h = {h}: {a:?} vs {b:?}");
                    for (x, y) in a.iter().zip(&b) {
                        assert!(norm(sub(x.point, y.point)) < 1e-15, "{x:?} vs {y:?}");
                        assert!(norm(sub(x.normal, y.normal)) < 1e-12, "{x:?} vs {y:?}");
                        assert!((x.overlap - y.overlap).abs() < 1e-15, "{x:?} vs {y:?}");
                        assert_eq!(x.feature, 0);
                    }
                    reached += usize::from(!a.is_empty());
                    let inside = (0.0..=q.lengths[0]).contains(&s) && (0.0..=q.lengths[1]).contains(&t);
                    off_face += usize::from(!a.is_empty() && !inside);
                }
            }
        }
        assert!(reached > 1500 && off_face > 300, "faces, edges and corners are reached ({reached} spheres, {off_face} off the face)");
    }

    /// Closed forms: over the face the overlap is r − |h| along ±n; past an edge it is
    /// r − √(e² + h²) towards the edge; past a corner, towards the corner.
    #[test]
    fn a_rectangle_touches_face_edge_and_corner_by_the_closed_forms() {
        let q = Rectangle::new([0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.004, 0.0]).unwrap();
        let r = 1e-3;
        let one = |c: Vec3| {
            let mut out = Vec::new();
            q.hits(c, r, &mut out);
            assert!(out.len() <= 1, "{out:?}");
            out.first().copied()
        };
        let h = one([0.005, 0.002, 4e-4]).unwrap();
        assert_eq!((h.normal, h.point), ([0.0, 0.0, 1.0], [0.005, 0.002, 0.0]));
        assert!((h.overlap - 6e-4).abs() < 1e-18);
        let h = one([0.005, 0.002, -3e-4]).unwrap();
        assert_eq!(h.normal, [0.0, 0.0, -1.0]);
        assert!((h.overlap - 7e-4).abs() < 1e-18);
        let h = one([0.005, 0.002, 0.0]).unwrap();
        assert_eq!((h.normal, h.overlap), ([0.0, 0.0, 1.0], r));
        let (e, z) = (3e-4, 4e-4);
        let h = one([0.01 + e, 0.001, z]).unwrap();
        assert!((h.overlap - (r - 5e-4)).abs() < 1e-15 && norm(sub(h.normal, [0.6, 0.0, 0.8])) < 1e-12, "{h:?}");
        let h = one([-2e-4, 0.004 + 2e-4, 1e-4]).unwrap();
        assert!((h.overlap - (r - 3e-4)).abs() < 1e-15 && norm(sub(h.point, [0.0, 0.004, 0.0])) < 1e-18, "{h:?}");
        assert_eq!(one([0.005, 0.002, 1e-3]), None);
        assert_eq!(one([0.01 + 7e-4, 0.002, 8e-4]), None);
    }

    /// Hits of sphere radius `r` at `c` with box `b`, as (feature, point, normal, overlap).
    fn box_hits(b: &BoxInside, c: Vec3, r: f64) -> Vec<(u32, Vec3, Vec3, f64)> {
        let mut out = Vec::new();
        b.hits(c, r, &mut out);
        out.iter().map(|h| (h.feature, h.point, h.normal, h.overlap)).collect()
    }

    #[test]
    fn a_box_side_ends_at_the_box_edges() {
        let r = 1e-3;
        let open_top = BoxInside { lo: ZERO, hi: [0.02, 0.01, 0.03], open: [false, false, false, false, false, true] };
        // Within the span: the face along its axis, as a plane (a centre behind it caught too).
        assert_eq!(box_hits(&open_top, [4e-4, 0.005, 0.015], r), vec![(0, [0.0, 0.005, 0.015], [1.0, 0.0, 0.0], r - 4e-4)]);
        assert_eq!(box_hits(&open_top, [-4e-4, 0.005, 0.015], r), vec![(0, [0.0, 0.005, 0.015], [1.0, 0.0, 0.0], r + 4e-4)]);
        let corner = box_hits(&open_top, [4e-4, 3e-4, 0.015], r);
        assert_eq!(corner.iter().map(|h| (h.0, h.3)).collect::<Vec<_>>(), vec![(0, r - 4e-4), (2, r - 3e-4)]);
        // 0.6 mm over the open top, 0.4 mm from the -x side: its rim, 0.721 mm away.
        let dist = (4e-4f64 * 4e-4 + 6e-4 * 6e-4).sqrt();
        let rim = box_hits(&open_top, [4e-4, 0.005, 0.0306], r);
        assert_eq!(rim.len(), 1);
        let (feature, point, normal, overlap) = rim[0];
        assert_eq!((feature, point), (0, [0.0, 0.005, 0.03]));
        assert!((normal[0] - 4e-4 / dist).abs() < 1e-12 && normal[1] == 0.0 && (normal[2] - 6e-4 / dist).abs() < 1e-12, "{normal:?}");
        assert!((overlap - (r - dist)).abs() < 1e-15, "{overlap}");
        // Farther over the top than r, or outside the box behind the side: nothing.
        assert!(box_hits(&open_top, [4e-4, 0.005, 0.0312], r).is_empty());
        assert!(box_hits(&open_top, [-4e-4, 0.005, 0.0306], r).is_empty());
        // Out through the closed corner of the floor and a side (tunnelled): both push back
        // as their planes do.
        assert_eq!(box_hits(&open_top, [-4e-4, 0.005, -3e-4], r), vec![(0, [0.0, 0.005, -3e-4], [1.0, 0.0, 0.0], r + 4e-4), (4, [-4e-4, 0.005, 0.0], [0.0, 0.0, 1.0], r + 3e-4)]);
        // Boxes stacked as the repose test's: an upper one open at both ends over a longer
        // lower one. A sphere in the lower box under the upper box's -x side touches neither
        // (the side reaching down would hold it 1.4 mm deep); one at the shared y = 0 side,
        // the lower box's side only.
        let upper = BoxInside { lo: [0.0, 0.0, 0.03], hi: [0.02, 0.01, 0.06], open: [false, false, false, false, true, true] };
        let lower = BoxInside { lo: [-0.01, 0.0, 0.0], hi: [0.02, 0.01, 0.03], ..open_top };
        assert!(box_hits(&upper, [-4e-4, 0.005, 0.015], r).is_empty() && box_hits(&lower, [-4e-4, 0.005, 0.015], r).is_empty());
        assert!(box_hits(&upper, [0.01, 4e-4, 0.015], r).is_empty());
        assert_eq!(box_hits(&lower, [0.01, 4e-4, 0.015], r), vec![(2, [0.01, 0.0, 0.015], [0.0, 1.0, 0.0], r - 4e-4)]);
    }

    #[test]
    fn a_rectangle_refuses_edges_it_cannot_span() {
        let err = |a: Vec3, b: Vec3| Rectangle::new(ZERO, a, b).unwrap_err().to_string();
        let e = err([0.01, 0.0, 0.0], [0.001, 0.01, 0.0]);
        assert!(e.contains("edge_b") && e.contains("perpendicular") && e.contains("1e-9"), "{e}");
        let e = err([0.0; 3], [0.0, 0.01, 0.0]);
        assert!(e.contains("edge_a = [0.0, 0.0, 0.0]") && e.contains("non-zero"), "{e}");
        let e = err([0.01, 0.0, 0.0], [0.0, f64::NAN, 0.0]);
        assert!(e.contains("edge_b") && e.contains("finite"), "{e}");
    }
}
