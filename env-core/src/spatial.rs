//! Minimal spatial (6D) algebra in Featherstone's convention, on nalgebra 3-vectors.
//!
//! A motion vector is `[ω; v]` (angular velocity, velocity of the frame origin), a force
//! vector `[n; f]` (moment about the frame origin, force), both in the coordinates of one
//! frame. A [`Transform`] from a parent frame P to a child frame C stores `rot` = E, the
//! rotation taking P-coordinates to C-coordinates, and `pos` = r, the position of C's origin
//! in P-coordinates; motion vectors map as `ω_C = E ω_P`, `v_C = E (v_P − r × ω_P)`.
//! A rigid body's [`Inertia`] is kept as mass, first moment `h = m c` and the rotational
//! inertia about the frame origin, so composite bodies are plain sums.

use nalgebra::{Matrix3, Vector3};

/// Spatial motion vector `[ω; v]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Angular part ω.
    pub ang: Vector3<f64>,
    /// Linear part: velocity of the frame's origin.
    pub lin: Vector3<f64>,
}

/// Spatial force vector `[n; f]` (moment about the frame origin; force).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Moment about the frame origin.
    pub ang: Vector3<f64>,
    /// Force.
    pub lin: Vector3<f64>,
}

/// Spatial rigid-body inertia about a frame's origin, in that frame's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass m (kg).
    pub mass: f64,
    /// First moment of mass h = m·c, c the centre of mass (kg·m).
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin (kg·m²).
    pub rot: Matrix3<f64>,
}

/// Coordinate transform from a parent frame to a child frame (see module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// E: parent coordinates → child coordinates.
    pub rot: Matrix3<f64>,
    /// r: position of the child origin in parent coordinates.
    pub pos: Vector3<f64>,
}

impl Motion {
    /// From angular and linear parts.
    #[inline]
    pub fn new(ang: Vector3<f64>, lin: Vector3<f64>) -> Self {
        Self { ang, lin }
    }
    /// Motion cross product `self × m` (derivative of a motion vector in a moving frame).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }
    /// Force cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }
    /// Scalar product with a force (power).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion::new(self.ang + o.ang, self.lin + o.lin)
    }
}

impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl std::ops::Sub for Force {
    type Output = Force;
    #[inline]
    fn sub(self, o: Force) -> Force {
        Force {
            ang: self.ang - o.ang,
            lin: self.lin - o.lin,
        }
    }
}

impl Inertia {
    /// Zero inertia.
    pub fn zero() -> Self {
        Self {
            mass: 0.0,
            h: Vector3::zeros(),
            rot: Matrix3::zeros(),
        }
    }
    /// A point mass at `c`.
    pub fn point(mass: f64, c: Vector3<f64>) -> Self {
        let cx = skew(&c);
        Self {
            mass,
            h: mass * c,
            rot: -mass * cx * cx,
        }
    }
    /// A body of mass `mass`, centre of mass `c` and rotational inertia `i_com` about its
    /// centre of mass (parallel-axis theorem).
    pub fn from_com(mass: f64, c: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let mut s = Self::point(mass, c);
        s.rot += i_com;
        s
    }
    /// `I · m`: momentum of a body moving with `m`.
    #[inline]
    pub fn mul_motion(&self, m: &Motion) -> Force {
        Force {
            ang: self.rot * m.ang + self.h.cross(&m.lin),
            lin: self.mass * m.lin - self.h.cross(&m.ang),
        }
    }
    /// Kinetic energy ½ mᵀ I m.
    #[inline]
    pub fn kinetic_energy(&self, m: &Motion) -> f64 {
        0.5 * m.dot(&self.mul_motion(m))
    }
    /// Centre of mass (undefined, returns zero, for zero mass).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }
}

impl std::ops::Add for Inertia {
    type Output = Inertia;
    #[inline]
    fn add(self, o: Inertia) -> Inertia {
        Inertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            rot: self.rot + o.rot,
        }
    }
}

impl Transform {
    /// Identity.
    pub fn identity() -> Self {
        Self {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }
    /// From a pose of the child in the parent: child axes `r_parent_child` (columns = child
    /// axes in parent coordinates) and child origin `p`.
    #[inline]
    pub fn from_pose(r_parent_child: Matrix3<f64>, p: Vector3<f64>) -> Self {
        Self {
            rot: r_parent_child.transpose(),
            pos: p,
        }
    }
    /// Motion vector from parent to child coordinates.
    #[inline]
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.rot * m.ang,
            lin: self.rot * (m.lin - self.pos.cross(&m.ang)),
        }
    }
    /// Force vector from child to parent coordinates (`Xᵀ f`).
    #[inline]
    pub fn inv_apply_force(&self, f: &Force) -> Force {
        let lin = self.rot.transpose() * f.lin;
        Force {
            ang: self.rot.transpose() * f.ang + self.pos.cross(&lin),
            lin,
        }
    }
    /// Inertia from child to parent coordinates (`Xᵀ I X`).
    ///
    /// With `h' = Eᵀh` and the identity `[a]×[b]× = b aᵀ − (a·b)·1`:
    /// `I_P = Eᵀ I E + m(|r|²·1 − r rᵀ) + 2(r·h')·1 − r h'ᵀ − h' rᵀ`.
    #[inline]
    pub fn inv_apply_inertia(&self, i: &Inertia) -> Inertia {
        let et = self.rot.transpose();
        let h = et * i.h;
        let r = &self.pos;
        let m = i.mass;
        let diag = m * r.norm_squared() + 2.0 * r.dot(&h);
        let mut rot =
            et * i.rot * self.rot - m * r * r.transpose() - r * h.transpose() - h * r.transpose();
        rot[(0, 0)] += diag;
        rot[(1, 1)] += diag;
        rot[(2, 2)] += diag;
        Inertia {
            mass: m,
            h: h + m * r,
            rot,
        }
    }
}

/// Skew-symmetric matrix `[a]×` with `[a]× b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation about x by `a`.
#[inline]
pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a`.
#[inline]
pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a`.
#[inline]
pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn inertia_transform_matches_point_masses() {
        // A point mass moved by a transform equals the point mass placed at its new position.
        let t = Transform::from_pose(rot_z(0.3) * rot_x(-1.1), Vector3::new(0.1, -0.2, 0.3));
        let c_child = Vector3::new(0.05, 0.02, -0.07);
        let moved = t.inv_apply_inertia(&Inertia::point(0.7, c_child));
        let c_parent = t.rot.transpose() * c_child + t.pos;
        let direct = Inertia::point(0.7, c_parent);
        assert_relative_eq!(moved.rot, direct.rot, epsilon = 1e-14);
        assert_relative_eq!(moved.h, direct.h, epsilon = 1e-14);
    }

    #[test]
    fn power_is_frame_invariant() {
        let t = Transform::from_pose(rot_y(0.4) * rot_z(2.0), Vector3::new(-0.3, 0.2, 0.5));
        let m = Motion::new(Vector3::new(0.1, 0.2, -0.3), Vector3::new(1.0, -2.0, 0.5));
        let f_child = Force {
            ang: Vector3::new(0.3, 0.1, 0.2),
            lin: Vector3::new(-1.0, 0.4, 0.9),
        };
        let p_child = t.apply_motion(&m).dot(&f_child);
        let p_parent = m.dot(&t.inv_apply_force(&f_child));
        assert_relative_eq!(p_child, p_parent, epsilon = 1e-13);
    }
}
