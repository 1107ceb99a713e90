//! Minimal spatial (6D) algebra in Featherstone's convention, on nalgebra 3-vectors.
//!
//! A motion vector is `[ω; v]` (angular velocity, velocity of the frame origin), a force
//! vector `[n; f]` (moment about the frame origin, force), both in the coordinates of one
//! frame. A [`Transform`] from a parent frame P to a child frame C stores `rot` = E, the
//! rotation taking P-coordinates to C-coordinates, and `pos` = r, the position of C's origin
//! in P-coordinates; motion vectors map as `ω_C = E ω_P`, `v_C = E (v_P − r × ω_P)`.
//! A rigid body's [`Inertia`] is kept as mass, first moment `h = m c` and the rotational
//! inertia about the frame origin, so composite bodies are plain sums.
//!
//! The types are generic over the [`Real`] lane type (default `f64`): the dynamics run one
//! env on `f64` and a group of envs on [`crate::lanes::Lanes`] through the same code.

use crate::math;
use nalgebra::{Matrix3, Vector3};

use crate::lanes::Real;

/// Spatial motion vector `[ω; v]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion<T: Real = f64> {
    /// Angular part ω.
    pub ang: Vector3<T>,
    /// Linear part: velocity of the frame's origin.
    pub lin: Vector3<T>,
}

/// Spatial force vector `[n; f]` (moment about the frame origin; force).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force<T: Real = f64> {
    /// Moment about the frame origin.
    pub ang: Vector3<T>,
    /// Force.
    pub lin: Vector3<T>,
}

/// Spatial rigid-body inertia about a frame's origin, in that frame's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia<T: Real = f64> {
    /// Mass m (kg).
    pub mass: T,
    /// First moment of mass h = m·c, c the centre of mass (kg·m).
    pub h: Vector3<T>,
    /// Rotational inertia about the frame origin (kg·m²).
    pub rot: Matrix3<T>,
}

/// Spatial inertia of a body whose centre of mass lies on its frame's x axis and whose
/// rotational inertia about the frame origin is diagonal: the DH links of the arm (and the
/// payload point mass at the end-effector). `I·m` costs a third of the general product.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxialInertia<T: Real = f64> {
    /// Mass m (kg).
    pub mass: T,
    /// First moment along x, `m·c_x` (kg·m).
    pub hx: T,
    /// Diagonal of the rotational inertia about the frame origin (kg·m²).
    pub diag: Vector3<T>,
}

impl AxialInertia {
    /// `None` unless `i` has this shape exactly (zero off-diagonals, `h` on x).
    pub fn from_inertia(i: &Inertia) -> Option<Self> {
        let r = &i.rot;
        let off = [
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
        ];
        (i.h.y == 0.0 && i.h.z == 0.0 && off.iter().all(|v| *v == 0.0)).then(|| Self {
            mass: i.mass,
            hx: i.h.x,
            diag: r.diagonal(),
        })
    }
    /// The general form.
    pub fn to_inertia(&self) -> Inertia {
        Inertia {
            mass: self.mass,
            h: Vector3::new(self.hx, 0.0, 0.0),
            rot: Matrix3::from_diagonal(&self.diag),
        }
    }
    /// `self + k·other`.
    #[inline]
    pub fn add_scaled(&self, k: f64, other: &AxialInertia) -> Self {
        Self {
            mass: self.mass + k * other.mass,
            hx: self.hx + k * other.hx,
            diag: self.diag + k * other.diag,
        }
    }
}

impl<T: Real> AxialInertia<T> {
    /// `I · m` (as [`Inertia::mul_motion`]).
    #[inline(always)]
    pub fn mul_motion(&self, m: &Motion<T>) -> Force<T> {
        let hx = self.hx;
        Force {
            ang: Vector3::new(
                self.diag.x * m.ang.x,
                self.diag.y * m.ang.y - hx * m.lin.z,
                self.diag.z * m.ang.z + hx * m.lin.y,
            ),
            lin: Vector3::new(
                self.mass * m.lin.x,
                self.mass * m.lin.y + hx * m.ang.z,
                self.mass * m.lin.z - hx * m.ang.y,
            ),
        }
    }
}

/// Coordinate transform from a parent frame to a child frame (see module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform<T: Real = f64> {
    /// E: parent coordinates → child coordinates.
    pub rot: Matrix3<T>,
    /// r: position of the child origin in parent coordinates.
    pub pos: Vector3<T>,
}

impl<T: Real> Motion<T> {
    /// From angular and linear parts.
    #[inline(always)]
    pub fn new(ang: Vector3<T>, lin: Vector3<T>) -> Self {
        Self { ang, lin }
    }
    /// Motion cross product `self × m` (derivative of a motion vector in a moving frame).
    #[inline(always)]
    pub fn cross_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }
    /// Force cross product `self ×* f`.
    #[inline(always)]
    pub fn cross_force(&self, f: &Force<T>) -> Force<T> {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }
    /// Scalar product with a force (power).
    #[inline(always)]
    pub fn dot(&self, f: &Force<T>) -> T {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
}

impl<T: Real> std::ops::Add for Motion<T> {
    type Output = Motion<T>;
    #[inline(always)]
    fn add(self, o: Motion<T>) -> Motion<T> {
        Motion::new(self.ang + o.ang, self.lin + o.lin)
    }
}

impl<T: Real> std::ops::Add for Force<T> {
    type Output = Force<T>;
    #[inline(always)]
    fn add(self, o: Force<T>) -> Force<T> {
        Force {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }
}

impl<T: Real> std::ops::Sub for Force<T> {
    type Output = Force<T>;
    #[inline(always)]
    fn sub(self, o: Force<T>) -> Force<T> {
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

impl<T: Real> Inertia<T> {
    /// `I · m`: momentum of a body moving with `m`.
    #[inline(always)]
    pub fn mul_motion(&self, m: &Motion<T>) -> Force<T> {
        Force {
            ang: self.rot * m.ang + self.h.cross(&m.lin),
            lin: m.lin * self.mass - self.h.cross(&m.ang),
        }
    }
}

impl<T: Real> std::ops::Add for Inertia<T> {
    type Output = Inertia<T>;
    #[inline(always)]
    fn add(self, o: Inertia<T>) -> Inertia<T> {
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
}

impl<T: Real> Transform<T> {
    /// Motion vector from parent to child coordinates.
    #[inline(always)]
    pub fn apply_motion(&self, m: &Motion<T>) -> Motion<T> {
        Motion {
            ang: self.rot * m.ang,
            lin: self.rot * (m.lin - self.pos.cross(&m.ang)),
        }
    }
    /// Force vector from child to parent coordinates (`Xᵀ f`).
    #[inline(always)]
    pub fn inv_apply_force(&self, f: &Force<T>) -> Force<T> {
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
    #[inline(always)]
    pub fn inv_apply_inertia(&self, i: &Inertia<T>) -> Inertia<T> {
        self.inv_apply_inertia_parts(i.mass, &i.h, &mat3_mul(&i.rot, &self.rot))
    }

    /// [`Self::inv_apply_inertia`] for an [`AxialInertia`] (`I E` is a row scaling).
    #[inline(always)]
    pub fn inv_apply_axial(&self, i: &AxialInertia<T>) -> Inertia<T> {
        let mut t = self.rot;
        for k in 0..3 {
            for j in 0..3 {
                t[(k, j)] *= i.diag[k];
            }
        }
        self.inv_apply_inertia_parts(i.mass, &Vector3::new(i.hx, T::zero(), T::zero()), &t)
    }

    /// The congruence given `t = I·E` (symmetric `I`): only the upper triangle of `Eᵀ t`.
    #[inline(always)]
    fn inv_apply_inertia_parts(&self, m: T, h_child: &Vector3<T>, t: &Matrix3<T>) -> Inertia<T> {
        let e = &self.rot;
        let h = e.tr_mul(h_child);
        let r = &self.pos;
        let col = |x: &Matrix3<T>, k: usize| Vector3::new(x[(0, k)], x[(1, k)], x[(2, k)]);
        let (e0, e1, e2) = (col(e, 0), col(e, 1), col(e, 2));
        let (t0, t1, t2) = (col(t, 0), col(t, 1), col(t, 2));
        // |r|² as nalgebra's `norm_squared` sums it (x² + y² + z²).
        let diag = m * r.dot(r) + T::splat(2.0) * r.dot(&h);
        // Off-diagonal correction −m r_a r_b − r_a h_b − h_a r_b, and the diagonal one.
        let corr = |a: usize, b: usize| -(m * r[a] + h[a]) * r[b] - r[a] * h[b];
        let s00 = e0.dot(&t0) + corr(0, 0) + diag;
        let s11 = e1.dot(&t1) + corr(1, 1) + diag;
        let s22 = e2.dot(&t2) + corr(2, 2) + diag;
        let s01 = e0.dot(&t1) + corr(0, 1);
        let s02 = e0.dot(&t2) + corr(0, 2);
        let s12 = e1.dot(&t2) + corr(1, 2);
        Inertia {
            mass: m,
            h: h + r * m,
            rot: Matrix3::new(s00, s01, s02, s01, s11, s12, s02, s12, s22),
        }
    }
}

/// `a · b` for 3×3 matrices, bit for bit nalgebra's `a * b` (each entry
/// `(a_i0 b_0j + a_i1 b_1j) + a_i2 b_2j`, as its generic `gemm` accumulates the columns), written
/// out so that it is inlined: nalgebra's product over lanes stayed a call of 190 instructions
/// in each evaluation. Row by row, as here, the group RK4 took 13 % fewer instructions and
/// ran 1.3× faster; column by column (`Matrix3::from_fn`) it compiled to 29 % more (spills).
#[inline(always)]
pub fn mat3_mul<T: Real>(a: &Matrix3<T>, b: &Matrix3<T>) -> Matrix3<T> {
    let e =
        |i: usize, j: usize| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)];
    Matrix3::new(
        e(0, 0),
        e(0, 1),
        e(0, 2),
        e(1, 0),
        e(1, 1),
        e(1, 2),
        e(2, 0),
        e(2, 1),
        e(2, 2),
    )
}

/// Skew-symmetric matrix `[a]×` with `[a]× b = a × b`.
#[inline(always)]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation about x by `a`.
#[inline]
pub fn rot_x(a: f64) -> Matrix3<f64> {
    rot_x_sc(math::sin_cos(a))
}

/// [`rot_x`] from the angle's `(sin, cos)`.
#[inline]
pub fn rot_x_sc((s, c): (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `a`.
#[inline]
pub fn rot_y(a: f64) -> Matrix3<f64> {
    rot_y_sc(math::sin_cos(a))
}

/// [`rot_y`] from the angle's `(sin, cos)`.
#[inline]
pub fn rot_y_sc((s, c): (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `a`.
#[inline]
pub fn rot_z(a: f64) -> Matrix3<f64> {
    rot_z_sc(math::sin_cos(a))
}

/// [`rot_z`] from the angle's `(sin, cos)`.
#[inline]
pub fn rot_z_sc((s, c): (f64, f64)) -> Matrix3<f64> {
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

    /// [`mat3_mul`] is nalgebra's product bit for bit (signed zeros and overflow included).
    #[test]
    fn the_written_out_product_is_nalgebras() {
        let mut rng = crate::rng::Rng::new(11, 0);
        for k in 0..2000 {
            let mut draw = || match rng.uniform_in(0.0, 1.0) {
                u if u < 0.1 => -0.0,
                u if u < 0.15 => 1e300,
                _ => rng.uniform_in(-3.0, 3.0),
            };
            let a = Matrix3::from_fn(|_, _| draw());
            let b = Matrix3::from_fn(|_, _| draw());
            let (ours, theirs) = (mat3_mul(&a, &b), a * b);
            for (x, y) in ours.iter().zip(theirs.iter()) {
                assert_eq!(x.to_bits(), y.to_bits(), "{k}: {a} {b}");
            }
        }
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
