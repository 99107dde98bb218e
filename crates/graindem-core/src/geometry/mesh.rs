//! Triangle-mesh walls: face, edge and vertex contacts without double counting, and STL input.
//!
//! A sphere near a shared edge or vertex sees the same surface point through several triangles.
//! Hits are taken faces first, then edges, then vertices, each deepest first; a hit is dropped
//! when its point lies on or behind the tangent plane of a hit already taken. On a flat or convex
//! patch this leaves exactly one contact; in a concave corner each face keeps its own.
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

use super::WallHit;
use crate::error::SimError;
use crate::math::*;

/// What [`TriMesh::hits`] reuses from one sphere to the next: the candidate triangles and the
/// hits before they are sorted (an allocation and a free a sphere at a wall cost the paper's
/// flowing repose pile 1.4 % of its step).
#[derive(Clone, Debug, Default)]
pub struct MeshScratch {
    candidates: Vec<u32>,
    raw: Vec<(Feature, WallHit)>,
}

/// Meshes of at most this many triangles (a plate, a baffle) are tested whole: finding a
/// sphere's cells and sorting out their triangles cost more than the tests (~130 instructions a
/// sphere, against ~40 a triangle). Hits are sorted before they are taken, so the order of the
/// candidates cannot change them.
const WHOLE: usize = 4;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TriMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    grid: TriangleGrid,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Feature {
    Face,
    Edge,
    Vertex,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct TriangleGrid {
    lo: Vec3,
    cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl TriMesh {
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self, SimError> {
        if triangles.is_empty() {
            return Err(SimError::InvalidInput("mesh has no triangles".into()));
        }
        for (k, t) in triangles.iter().enumerate() {
            for &v in t {
                if v as usize >= vertices.len() {
                    return Err(SimError::InvalidInput(format!(
                        "triangles[{k}] = {t:?} refers to vertex {v}, but the mesh has {} vertices",
                        vertices.len()
                    )));
                }
            }
            let (a, b, c) = (vertices[t[0] as usize], vertices[t[1] as usize], vertices[t[2] as usize]);
            if norm(cross(sub(b, a), sub(c, a))) <= 0.0 {
                return Err(SimError::InvalidInput(format!("triangles[{k}] = {t:?} is degenerate (zero area)")));
            }
        }
        for (k, v) in vertices.iter().enumerate() {
            if !is_finite(*v) {
                return Err(SimError::InvalidInput(format!("vertices[{k}] = {v:?} must be finite")));
            }
        }
        let grid = TriangleGrid::build(&vertices, &triangles);
        Ok(TriMesh { vertices, triangles, grid })
    }

    /// Edges used by other than exactly two triangles (0 for a closed, watertight mesh), and the
    /// number of edges traversed in the same direction by two triangles (0 for consistent winding).
    pub fn topology_defects(&self) -> (usize, usize) {
        let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                let e = edges.entry(key).or_insert((0, 0));
                if a < b {
                    e.0 += 1
                } else {
                    e.1 += 1
                }
            }
        }
        let open = edges.values().filter(|(f, b)| f + b != 2).count();
        let inconsistent = edges.values().filter(|(f, b)| *f == 2 || *b == 2).count();
        (open, inconsistent)
    }

    /// Signed volume (positive when a closed mesh's normals point outwards).
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (self.vertices[t[0] as usize], self.vertices[t[1] as usize], self.vertices[t[2] as usize]);
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }

    pub fn centroid(&self) -> Vec3 {
        let mut c = ZERO;
        for v in &self.vertices {
            c = add(c, *v);
        }
        scale(c, 1.0 / self.vertices.len() as f64)
    }

    /// Contacts of a sphere (rest-frame centre c, radius r).
    pub fn hits(&self, c: Vec3, r: f64, scratch: &mut MeshScratch, out: &mut Vec<WallHit>) {
        let MeshScratch { candidates, raw } = scratch;
        if self.triangles.len() <= WHOLE {
            candidates.clear();
            candidates.extend(0..self.triangles.len() as u32);
        } else {
            self.grid.candidates(c, r, candidates);
        }
        raw.clear();
        for &ti in candidates.iter() {
            let t = self.triangles[ti as usize];
            let (a, b, cc) = (self.vertices[t[0] as usize], self.vertices[t[1] as usize], self.vertices[t[2] as usize]);
            let (q, feat) = closest_point_on_triangle(c, a, b, cc);
            let d = sub(c, q);
            let dist2 = norm2(d);
            if dist2 >= r * r {
                continue;
            }
            let dist = dist2.sqrt();
            let normal = if dist > 0.0 {
                scale(d, 1.0 / dist)
            } else {
                normalized(cross(sub(b, a), sub(cc, a)))
            };
            raw.push((feat, WallHit { point: q, normal, overlap: r - dist, feature: ti }));
        }
        raw.sort_by(|x, y| {
            (x.0 as u8).cmp(&(y.0 as u8)).then(y.1.overlap.partial_cmp(&x.1.overlap).unwrap()).then(x.1.feature.cmp(&y.1.feature))
        });
        let first = out.len();
        let tol = 1e-8 * r;
        for &(_, h) in raw.iter() {
            let shadowed = out[first..].iter().any(|k| dot(sub(h.point, k.point), k.normal) <= tol);
            if !shadowed {
                out.push(h);
            }
        }
    }

    pub fn read_stl(bytes: &[u8], scale_: f64, source: &str) -> Result<(Vec<Vec3>, Vec<[u32; 3]>, usize), SimError> {
        if !(scale_ > 0.0) || !scale_.is_finite() {
            return Err(SimError::InvalidInput(format!(
                "STL scale = {scale_} must be a positive factor from file units to metres (e.g. 0.001 for mm)"
            )));
        }
        let facets = parse_stl(bytes).map_err(|m| SimError::InvalidInput(format!("{source}: {m}")))?;
        // Weld vertices that are bit-identical after scaling, so edges are shared.
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        let mut flipped = 0usize;
        for (normal, tri) in &facets {
            let mut ids = [0u32; 3];
            for (k, p) in tri.iter().enumerate() {
                let p = scale(*p, scale_);
                let key = [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()];
                let next = vertices.len() as u32;
                ids[k] = *index.entry(key).or_insert_with(|| {
                    vertices.push(p);
                    next
                });
            }
            let wind = cross(sub(tri[1], tri[0]), sub(tri[2], tri[0]));
            if norm2(*normal) > 0.0 && dot(wind, *normal) < 0.0 {
                flipped += 1;
            }
            triangles.push(ids);
        }
        Ok((vertices, triangles, flipped))
    }
}

/// Ericson's closest point on triangle (a, b, c) to p, with the feature it lies on.
fn closest_point_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> (Vec3, Feature) {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex);
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (add(a, scale(ab, v)), Feature::Edge);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (add(a, scale(ac, w)), Feature::Edge);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (add(b, scale(sub(c, b), w)), Feature::Edge);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (add(a, add(scale(ab, v), scale(ac, w))), Feature::Face)
}

impl TriangleGrid {
    fn build(v: &[Vec3], t: &[[u32; 3]]) -> Self {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in v {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max).max(1e-9);
        // Cells about the size of a typical triangle, at most 64 along an axis.
        let mut sizes: Vec<f64> = t
            .iter()
            .map(|tr| {
                let (a, b, c) = (v[tr[0] as usize], v[tr[1] as usize], v[tr[2] as usize]);
                norm(sub(b, a)).max(norm(sub(c, a))).max(norm(sub(c, b)))
            })
            .collect();
        sizes.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let cell = sizes[sizes.len() / 2].max(ext / 64.0);
        let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).floor() as usize + 1).min(65));
        let ncell = dims[0] * dims[1] * dims[2];
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); ncell];
        for (ti, tr) in t.iter().enumerate() {
            let mut tlo = [f64::INFINITY; 3];
            let mut thi = [f64::NEG_INFINITY; 3];
            for &vi in tr {
                for k in 0..3 {
                    tlo[k] = tlo[k].min(v[vi as usize][k]);
                    thi[k] = thi[k].max(v[vi as usize][k]);
                }
            }
            let a = [0, 1, 2].map(|k| (((tlo[k] - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1));
            let b = [0, 1, 2].map(|k| (((thi[k] - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1));
            for x in a[0]..=b[0] {
                for y in a[1]..=b[1] {
                    for z in a[2]..=b[2] {
                        lists[(x * dims[1] + y) * dims[2] + z].push(ti as u32);
                    }
                }
            }
        }
        let mut start = Vec::with_capacity(ncell + 1);
        let mut items = Vec::new();
        start.push(0);
        for l in lists {
            items.extend(l);
            start.push(items.len() as u32);
        }
        TriangleGrid { lo, cell, dims, start, items }
    }

    fn candidates(&self, c: Vec3, r: f64, out: &mut Vec<u32>) {
        out.clear();
        let mut a = [0usize; 3];
        let mut b = [0usize; 3];
        for k in 0..3 {
            let lo = (c[k] - r - self.lo[k]) / self.cell;
            let hi = (c[k] + r - self.lo[k]) / self.cell;
            if hi < 0.0 || lo >= self.dims[k] as f64 {
                return;
            }
            // Truncation is floor here (both are clamped at 0 first), without the software
            // floor that baseline x86-64 links.
            a[k] = lo.max(0.0) as usize;
            b[k] = (hi as usize).min(self.dims[k] - 1);
        }
        for x in a[0]..=b[0] {
            for y in a[1]..=b[1] {
                for z in a[2]..=b[2] {
                    let cell = (x * self.dims[1] + y) * self.dims[2] + z;
                    out.extend_from_slice(&self.items[self.start[cell] as usize..self.start[cell + 1] as usize]);
                }
            }
        }
        // A triangle is listed once per cell: only several cells can repeat it.
        if a != b {
            out.sort_unstable();
            out.dedup();
        }
    }
}

type Facet = (Vec3, [Vec3; 3]);

fn parse_stl(bytes: &[u8]) -> Result<Vec<Facet>, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if bytes.len() == 84 + 50 * n {
            let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64;
            return Ok((0..n)
                .map(|k| {
                    let o = 84 + 50 * k;
                    let v = |j: usize| [f(o + 12 * j), f(o + 12 * j + 4), f(o + 12 * j + 8)];
                    (v(0), [v(1), v(2), v(3)])
                })
                .collect());
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| "neither a binary STL (size does not match its facet count) nor ASCII STL".to_string())?;
    if !text.trim_start().starts_with("solid") {
        return Err("not an STL file: ASCII STL must start with 'solid'".into());
    }
    let mut facets = Vec::new();
    let mut normal = ZERO;
    let mut verts: Vec<Vec3> = Vec::new();
    for (lineno, line) in text.lines().enumerate() {
        let w: Vec<&str> = line.split_whitespace().collect();
        let nums = |from: usize| -> Result<Vec3, String> {
            let mut v = [0.0; 3];
            for k in 0..3 {
                v[k] = w
                    .get(from + k)
                    .and_then(|s| s.parse::<f64>().ok())
                    .ok_or_else(|| format!("line {}: expected three numbers in '{}'", lineno + 1, line.trim()))?;
            }
            Ok(v)
        };
        match w.first().copied() {
            Some("facet") => {
                normal = nums(2)?;
                verts.clear();
            }
            Some("vertex") => verts.push(nums(1)?),
            Some("endfacet") => {
                if verts.len() != 3 {
                    return Err(format!("line {}: facet has {} vertices, expected 3", lineno + 1, verts.len()));
                }
                facets.push((normal, [verts[0], verts[1], verts[2]]));
            }
            _ => {}
        }
    }
    if facets.is_empty() {
        return Err("no facets found".into());
    }
    Ok(facets)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bent plate of two triangles (so that some spheres touch both), tested whole, gives the
    /// hits the cell grid gives for the same two triangles in a mesh too large to be tested
    /// whole: the same faces, edges and vertices, in the same order.
    #[test]
    fn a_mesh_tested_whole_gives_the_hits_of_its_grid() {
        let v = vec![[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.002], [0.0, 0.01, -0.001]];
        let plate = vec![[0, 1, 2], [0, 2, 3]];
        let whole = TriMesh::new(v.clone(), plate.clone()).unwrap();
        // The same plate and, far from it, more triangles than are tested whole.
        let (mut v_far, mut t_far) = (v, plate);
        for k in 0..WHOLE as u32 {
            let x = 0.05 + 0.01 * k as f64;
            v_far.extend([[x, 0.05, 0.0], [x + 0.005, 0.05, 0.0], [x, 0.055, 0.0]]);
            t_far.push([4 + 3 * k, 5 + 3 * k, 6 + 3 * k]);
        }
        let gridded = TriMesh::new(v_far, t_far).unwrap();
        assert!(whole.triangles.len() <= WHOLE && gridded.triangles.len() > WHOLE);
        let (mut scratch, mut hit_count, mut double) = (MeshScratch::default(), 0, 0);
        for i in 0..=24 {
            for j in 0..=24 {
                for z in [-1.5e-3, -4e-4, 5e-4, 1.2e-3] {
                    let c = [-1.5e-3 + 5.4e-4 * i as f64, -1.5e-3 + 5.4e-4 * j as f64, z];
                    let (mut a, mut b) = (Vec::new(), Vec::new());
                    whole.hits(c, 1e-3, &mut scratch, &mut a);
                    gridded.hits(c, 1e-3, &mut scratch, &mut b);
                    assert_eq!(a, b, "sphere at {c:?}");
                    hit_count += usize::from(!a.is_empty());
                    double += usize::from(a.len() > 1);
                }
            }
        }
        assert!(hit_count > 500 && double > 0, "faces, edges and vertices are reached ({hit_count} spheres, {double} with two hits)");
    }
}
