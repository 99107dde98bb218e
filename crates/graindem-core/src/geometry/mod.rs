//! Walls: analytic shapes and triangle meshes, each with a material, prescribed rigid motion and
//! the force and torque the particles exert on it.
//!
//! Contacts are found in the wall's rest frame (the sphere centre is carried into it), so every
//! shape moves and rotates the same way and meshes never need re-binning.
pub mod kinematics;
pub mod mesh;
pub mod primitives;

use serde::{Deserialize, Serialize};

pub use kinematics::{Motion, Velocity};
pub use mesh::{MeshScratch, TriMesh};
pub use primitives::{BoxInside, Cylinder, Plane, Rectangle};

use crate::math::*;

/// One contact of a sphere with a wall, in the world frame after [`Wall::hits`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallHit {
    pub point: Vec3,
    /// Unit normal from the wall to the sphere centre.
    pub normal: Vec3,
    pub overlap: f64,
    /// Which face / triangle produced it (keys the contact history).
    pub feature: u32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum WallShape {
    Plane(Plane),
    Box(BoxInside),
    Rectangle(Rectangle),
    Cylinder(Cylinder),
    Mesh(TriMesh),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Wall {
    pub shape: WallShape,
    pub material: u32,
    pub motion: Motion,
    pub enabled: bool,
    /// Force and torque (about the pivot) exerted by the particles on the wall at the last step.
    pub force: Vec3,
    pub torque: Vec3,
}

impl Wall {
    pub fn new(shape: WallShape, material: u32) -> Self {
        let pivot = match &shape {
            WallShape::Plane(p) => p.point,
            WallShape::Box(b) => scale(add(b.lo, b.hi), 0.5),
            WallShape::Rectangle(q) => q.centre(),
            WallShape::Cylinder(c) => add(c.base, scale(c.axis, 0.5 * c.length)),
            WallShape::Mesh(m) => m.centroid(),
        };
        Wall { shape, material, motion: Motion::at_rest(pivot), enabled: true, force: ZERO, torque: ZERO }
    }

    /// Contacts of a sphere with world centre `c` and radius `r`, appended to `out` in world frame.
    pub fn hits(&self, c: Vec3, r: f64, scratch: &mut MeshScratch, out: &mut Vec<WallHit>) {
        self.hits_placed(c, r, self.is_displaced(), scratch, out);
    }

    /// Whether the wall is displaced from its rest placement (its contacts then need the
    /// frame change).
    pub fn is_displaced(&self) -> bool {
        self.motion.rotation != QUAT_IDENTITY || self.motion.displacement != ZERO
    }

    /// [`Wall::hits`] with [`Wall::is_displaced`] given (the contact pass asks it once a step).
    pub(crate) fn hits_placed(&self, c: Vec3, r: f64, displaced: bool, scratch: &mut MeshScratch, out: &mut Vec<WallHit>) {
        let first = out.len();
        let cr = if displaced { self.motion.to_rest(c) } else { c };
        match &self.shape {
            WallShape::Plane(p) => p.hits(cr, r, 0, out),
            WallShape::Box(b) => b.hits(cr, r, out),
            WallShape::Rectangle(q) => q.hits(cr, r, out),
            WallShape::Cylinder(cy) => cy.hits(cr, r, out),
            WallShape::Mesh(m) => m.hits(cr, r, scratch, out),
        }
        if displaced {
            for h in &mut out[first..] {
                h.point = self.motion.to_world(h.point);
                h.normal = self.motion.dir_to_world(h.normal);
            }
        }
    }

    /// Surface triangles in the world frame, for output. Planes are drawn as a square of side `size`.
    pub fn surface(&self, size: f64) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let (v, t) = match &self.shape {
            WallShape::Plane(p) => {
                let helper = if p.normal[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
                let e1 = scale(normalized(cross(p.normal, helper)), 0.5 * size);
                let e2 = cross(normalized(p.normal), e1);
                let v = vec![
                    sub(sub(p.point, e1), e2),
                    sub(add(p.point, e1), e2),
                    add(add(p.point, e1), e2),
                    add(sub(p.point, e1), e2),
                ];
                (v, vec![[0, 1, 2], [0, 2, 3]])
            }
            WallShape::Box(b) => b.triangles(),
            WallShape::Rectangle(q) => q.triangles(),
            WallShape::Cylinder(c) => c.triangles(48),
            WallShape::Mesh(m) => (m.vertices.clone(), m.triangles.clone()),
        };
        (v.into_iter().map(|p| self.motion.to_world(p)).collect(), t)
    }
}
