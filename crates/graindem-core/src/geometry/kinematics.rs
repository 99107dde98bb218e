//! Prescribed rigid motion of a wall: translation (constant or piecewise-linear velocity) and
//! rotation about an axis through a pivot that moves with the wall.
use serde::{Deserialize, Serialize};

use crate::math::*;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Velocity {
    Constant(Vec3),
    /// Knots (time s, velocity m/s); linear between knots, held constant outside them.
    PiecewiseLinear(Vec<(f64, Vec3)>),
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Motion {
    pub velocity: Velocity,
    /// Angular velocity (rad/s, world frame) about the axis through `pivot` (rest frame).
    pub omega: Vec3,
    pub pivot: Vec3,
    /// Accumulated translation and rotation since the wall was created.
    pub displacement: Vec3,
    pub rotation: Quat,
}

impl Motion {
    pub fn at_rest(pivot: Vec3) -> Self {
        Motion {
            velocity: Velocity::Constant(ZERO),
            omega: ZERO,
            pivot,
            displacement: ZERO,
            rotation: QUAT_IDENTITY,
        }
    }

    pub fn velocity_at(&self, t: f64) -> Vec3 {
        match &self.velocity {
            Velocity::Constant(v) => *v,
            Velocity::PiecewiseLinear(knots) => {
                let first = knots[0];
                if t <= first.0 {
                    return first.1;
                }
                for w in knots.windows(2) {
                    let ((t0, v0), (t1, v1)) = (w[0], w[1]);
                    if t <= t1 {
                        let s = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
                        return add(v0, scale(sub(v1, v0), s));
                    }
                }
                knots[knots.len() - 1].1
            }
        }
    }

    pub fn is_moving(&self) -> bool {
        let still = match &self.velocity {
            Velocity::Constant(v) => norm2(*v) == 0.0,
            Velocity::PiecewiseLinear(k) => k.iter().all(|(_, v)| norm2(*v) == 0.0),
        };
        !still || norm2(self.omega) > 0.0
    }

    /// Advance from t to t + dt. The midpoint velocity integrates a linear segment exactly.
    pub fn advance(&mut self, t: f64, dt: f64) {
        let v = self.velocity_at(t + 0.5 * dt);
        axpy(&mut self.displacement, dt, v);
        if norm2(self.omega) > 0.0 {
            self.rotation = quat_normalize(quat_mul(quat_from_rotvec(scale(self.omega, dt)), self.rotation));
        }
    }

    /// Rest-frame point to world frame: R(p − pivot) + pivot + d.
    #[inline]
    pub fn to_world(&self, p: Vec3) -> Vec3 {
        add(add(rotate(self.rotation, sub(p, self.pivot)), self.pivot), self.displacement)
    }
    #[inline]
    pub fn to_rest(&self, p: Vec3) -> Vec3 {
        add(rotate_inv(self.rotation, sub(sub(p, self.pivot), self.displacement)), self.pivot)
    }
    #[inline]
    pub fn dir_to_world(&self, v: Vec3) -> Vec3 {
        rotate(self.rotation, v)
    }
    /// Move the pivot (rest frame) without moving the wall: d' = d + R(P' − P) − (P' − P).
    pub fn set_pivot(&mut self, pivot: Vec3) {
        let shift = sub(pivot, self.pivot);
        self.displacement = add(self.displacement, sub(rotate(self.rotation, shift), shift));
        self.pivot = pivot;
    }

    /// Current position of the pivot (the point torques are reported about).
    pub fn pivot_world(&self) -> Vec3 {
        add(self.pivot, self.displacement)
    }
    /// Velocity of the wall's material point at world position `p` at time t.
    #[inline]
    pub fn point_velocity(&self, v_trans: Vec3, p: Vec3) -> Vec3 {
        add(v_trans, cross(self.omega, sub(p, self.pivot_world())))
    }
}
