//! Forward and inverse kinematics of the QMS, paper eqs. (1)–(13).
//!
//! Conventions (SPEC §1): `R_B^I = Rz(ψ)·Ry(θ)·Rx(φ)`; paper coordinates
//! `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]`, controlled coordinates `ζ = [X, Y, Z, ψ, θ1, θ2]`.
//! FK (eqs. 2–4): `T_2^I = transl(X,Y,Z) · R_B^I · A_0^B · A_1^0 · A_2^1`, with the DH
//! transforms taken from the [`Model`] (the one place they are defined). At φ = θ = 0 this
//! is exactly eq. (5) (tested against the closed form).
//! IK (eqs. 6–13) assumes φ = θ = 0 and covers the three orientation cases:
//! 1. `(r13, r23) ≠ 0`: `θ1 = atan2(±√(1−r33²), r33)`, `ψ = atan2(±r13, ∓r23)`,
//!    `θ2 = atan2(±r32, ∓r31)`; the default branch has `sin θ1 > 0` (arm below the body);
//! 2. `r33 = 1` (θ1 = 0): `θ2 + ψ = atan2(r11, r12)` (eq. 9);
//! 3. `r33 = −1` (θ1 = π): `θ2 − ψ = atan2(r11, r12)` (eq. 10);
//!
//! in cases 2 and 3 ψ is the caller's preference (default 0). The position follows from
//! eqs. (11)–(13). Malformed or unreachable targets are errors, never NaN.

use crate::math;
use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};
use crate::model::Model;
use crate::spatial::{rot_x, rot_x_sc, rot_y, rot_y_sc, rot_z, rot_z_sc};

/// A rigid pose: rotation (columns = axes of the moving frame in {I}) and position.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// Rotation matrix.
    pub rot: Matrix3<f64>,
    /// Position (m).
    pub pos: Vector3<f64>,
}

impl Pose {
    /// Composition `self · other`.
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            rot: self.rot * other.rot,
            pos: self.pos + self.rot * other.pos,
        }
    }
    /// Pose from a position and Z-Y-X Euler angles `[φ, θ, ψ]`.
    pub fn from_euler(pos: Vector3<f64>, euler: [f64; 3]) -> Pose {
        Pose {
            rot: rot_zyx(euler[0], euler[1], euler[2]),
            pos,
        }
    }
    /// Homogeneous 4×4 matrix, row-major.
    pub fn to_homogeneous(&self) -> [[f64; 4]; 4] {
        let mut t = [[0.0; 4]; 4];
        for (r, row) in t.iter_mut().enumerate().take(3) {
            for (c, v) in row.iter_mut().enumerate().take(3) {
                *v = self.rot[(r, c)];
            }
            row[3] = self.pos[r];
        }
        t[3][3] = 1.0;
        t
    }
}

/// An end-effector pose `η_e1 = [x_e, y_e, z_e]`, `η_e2 = [φ_e, θ_e, ψ_e]` (Z-Y-X).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EePose {
    /// Position [x_e, y_e, z_e] (m).
    pub pos: [f64; 3],
    /// Orientation [φ_e, θ_e, ψ_e] (rad).
    pub euler: [f64; 3],
}

impl EePose {
    /// As a [`Pose`].
    pub fn to_pose(&self) -> Pose {
        Pose::from_euler(Vector3::from(self.pos), self.euler)
    }
    /// From a [`Pose`].
    pub fn from_pose(p: &Pose) -> Self {
        Self {
            pos: [p.pos.x, p.pos.y, p.pos.z],
            euler: euler_zyx(&p.rot),
        }
    }
}

/// `R = Rz(ψ)·Ry(θ)·Rx(φ)` (eq. 1 transposed: body → world).
#[inline]
pub fn rot_zyx(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    rot_z(psi) * rot_y(theta) * rot_x(phi)
}

/// `(sin, cos)` of the Z-Y-X Euler angles of paper coordinates `q`, computed once for the
/// several terms of a controller call that need them (the same values, so the same bits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig {
    /// `(sin φ, cos φ)`.
    pub phi: (f64, f64),
    /// `(sin θ, cos θ)`.
    pub theta: (f64, f64),
    /// `(sin ψ, cos ψ)`.
    pub psi: (f64, f64),
}

impl EulerTrig {
    /// Of `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]`.
    #[inline]
    pub fn of(q: &[f64; 8]) -> Self {
        // One pass over four lanes (the fourth unused): each lane is `math::sin_cos` of it.
        Self::of_lanes(math::sin_cos_lanes([q[3], q[4], q[5], 0.0]))
    }

    /// [`EulerTrig::of`] for code compiled for AVX2: the three angles in one AVX2 pass
    /// ([`math::sin_cos_lanes_avx2`]), the same bits.
    #[inline(always)]
    pub fn of_avx2(q: &[f64; 8]) -> Self {
        Self::of_lanes(math::sin_cos_lanes_avx2([q[3], q[4], q[5], 0.0]))
    }

    /// From the lanes `(sin, cos)` of `[φ, θ, ψ, ·]`.
    #[inline(always)]
    fn of_lanes((s, c): ([f64; 4], [f64; 4])) -> Self {
        Self {
            phi: (s[0], c[0]),
            theta: (s[1], c[1]),
            psi: (s[2], c[2]),
        }
    }

    /// [`rot_zyx`] of these angles, bit for bit.
    #[inline]
    pub fn rot_zyx(&self) -> Matrix3<f64> {
        rot_z_sc(self.psi) * rot_y_sc(self.theta) * rot_x_sc(self.phi)
    }
}

/// Z-Y-X Euler angles `[φ, θ, ψ]` of a rotation; θ ∈ [−π/2, π/2].
#[inline]
pub fn euler_zyx(r: &Matrix3<f64>) -> [f64; 3] {
    let theta = math::asin((-r[(2, 0)]).clamp(-1.0, 1.0));
    let phi = math::atan2(r[(2, 1)], r[(2, 2)]);
    let psi = math::atan2(r[(1, 0)], r[(0, 0)]);
    [phi, theta, psi]
}

/// Angle (rad) of the rotation taking `a` to `b`, in [0, π].
#[inline]
pub fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let c = ((a.transpose() * b).trace() - 1.0) / 2.0;
    math::acos(c.clamp(-1.0, 1.0))
}

/// The rotation vector (axis × angle, rad) of a rotation matrix. Where rounding puts the
/// trace of a near-identity rotation above 3 (nalgebra's angle is then NaN), the small-angle
/// form `vee(R − Rᵀ)/2` is exact to O(θ³).
#[inline]
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    // nalgebra's `Rotation3::scaled_axis`, operation for operation, with the crate's `acos`.
    let axis = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let sq = axis.norm_squared();
    let v = if sq > f64::EPSILON * f64::EPSILON {
        axis / sq.sqrt() * math::acos((r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0) / 2.0)
    } else {
        Vector3::zeros()
    };
    if v.iter().all(|x| x.is_finite()) {
        v
    } else {
        0.5 * Vector3::new(
            r[(2, 1)] - r[(1, 2)],
            r[(0, 2)] - r[(2, 0)],
            r[(1, 0)] - r[(0, 1)],
        )
    }
}

/// Where each controlled coordinate `ζ = [X, Y, Z, ψ, θ1, θ2]` sits in the paper
/// coordinates `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]` (the one list of it).
pub const ZETA_INDEX: [usize; 6] = [0, 1, 2, 5, 6, 7];

/// Where the attitude channels `σ = [θ, φ]` of the DOB (eqs. 24–33) sit in `q`.
pub const SIGMA_INDEX: [usize; 2] = [4, 3];

/// `ζ` of paper coordinates (or of their velocities).
#[inline]
pub fn zeta_of(q: &[f64; 8]) -> [f64; 6] {
    ZETA_INDEX.map(|i| q[i])
}

/// Of the two values of a turn `e` (rad, wrapped to (−π, π]) that a turn of under 2π can
/// name — `e` and `e ∓ 2π` — the one nearer `prev`: an angle error followed from step to step
/// without the jump at ±π (`observation.continuous_angles`). Within (−2π, 2π).
#[inline]
pub fn nearest_turn(prev: f64, e: f64) -> f64 {
    let other = if e > 0.0 {
        e - std::f64::consts::TAU
    } else {
        e + std::f64::consts::TAU
    };
    if (other - prev).abs() < (e - prev).abs() {
        other
    } else {
        e
    }
}

/// Of the two rotation vectors of one rotation that name a turn of under 2π — `v` (angle
/// θ = |v| ∈ [0, π]) and `v·(θ − 2π)/θ` (the turn the other way round, angle 2π − θ) — the one
/// nearer `prev`: a rotation error followed from step to step without the flip of its axis at
/// θ = π (`observation.continuous_angles`). `v` itself at the identity.
#[inline]
pub fn nearest_rotation_vector(prev: &Vector3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let theta = v.norm();
    if theta == 0.0 {
        return *v;
    }
    let other = v * ((theta - std::f64::consts::TAU) / theta);
    if (other - prev).norm_squared() < (v - prev).norm_squared() {
        other
    } else {
        *v
    }
}

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let y = a + PI;
    // `rem_euclid` (an out-of-line `fmod`) returns `y` itself on [0, τ): skip it there.
    let r = if (0.0..TAU).contains(&y) {
        y
    } else {
        y.rem_euclid(TAU)
    };
    let w = r - PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

/// Poses of the arm frames {J1}, {J2} and the end-effector in the body frame {B}.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFrames {
    /// {J1} in {B} (joint 1 rotated by θ1).
    pub j1: Pose,
    /// {J2} in {B}.
    pub j2: Pose,
    /// End-effector (DH frame {2}) in {B}.
    pub ee: Pose,
}

/// The arm's frames in {B} for joint angles θ1, θ2 (`A_0^B·A_1^0·A_2^1`).
#[inline]
pub fn arm_frames(model: &Model, theta1: f64, theta2: f64) -> ArmFrames {
    let j1 = Pose {
        rot: model.r_b_j1 * rot_z(theta1),
        pos: model.p_b_j1,
    };
    let j2 = j1.compose(&Pose {
        rot: model.r_j1_j2 * rot_z(theta2),
        pos: model.p_j1_j2,
    });
    let ee = j2.compose(&Pose {
        rot: Matrix3::identity(),
        pos: Vector3::new(model.config.arm.l2, 0.0, 0.0),
    });
    ArmFrames { j1, j2, ee }
}

/// End-effector pose in {I} for a body pose (position, rotation) and joint angles.
#[inline]
pub fn fk_body(model: &Model, body: &Pose, theta1: f64, theta2: f64) -> Pose {
    body.compose(&arm_frames(model, theta1, theta2).ee)
}

/// FK in the paper's coordinates `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]` (eq. 3).
pub fn fk(model: &Model, q: &[f64; 8]) -> Pose {
    let body = Pose {
        rot: rot_zyx(q[3], q[4], q[5]),
        pos: Vector3::new(q[0], q[1], q[2]),
    };
    fk_body(model, &body, q[6], q[7])
}

/// Options of the inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IkOptions {
    /// Preferred yaw ψ in the degenerate cases 2 and 3 (default 0).
    pub psi: Option<f64>,
    /// Take the `sin θ1 < 0` branch of case 1 (arm above the body; outside the default range).
    pub upper_branch: bool,
}

/// Which orientation case of the IK applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IkCase {
    /// `(r13, r23) ≠ 0`.
    General,
    /// `r33 = 1`, θ1 = 0.
    ThetaOneZero,
    /// `r33 = −1`, θ1 = π.
    ThetaOnePi,
}

/// Tolerance below which `(r13, r23)` counts as zero.
const DEGENERATE_TOL: f64 = 1e-9;

/// IK (eqs. 6–13) with φ = θ = 0: the ζ = `[X, Y, Z, ψ, θ1, θ2]` that puts the end-effector
/// at `target`, and the case used. Joint ranges of the model are enforced.
pub fn ik(model: &Model, target: &Pose, opts: IkOptions) -> Result<([f64; 6], IkCase)> {
    let r = &target.rot;
    if r.iter().chain(target.pos.iter()).any(|v| !v.is_finite()) {
        return Err(Error::input("target", "contains a non-finite value"));
    }
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    if ortho > 1e-6 || r.determinant() < 0.0 {
        return Err(Error::input(
            "target",
            format!("rotation is not orthonormal with det +1 (|RᵀR − I|max = {ortho:.3e})"),
        ));
    }
    if let Some(p) = opts.psi
        && !p.is_finite()
    {
        return Err(Error::input("psi", "must be finite"));
    }
    let (r11, r12, r13) = (r[(0, 0)], r[(0, 1)], r[(0, 2)]);
    let (r23, r31, r32, r33) = (r[(1, 2)], r[(2, 0)], r[(2, 1)], r[(2, 2)]);
    let (psi, theta1, theta2, case) = if math::hypot(r13, r23) > DEGENERATE_TOL {
        let sgn = if opts.upper_branch { -1.0 } else { 1.0 };
        let s1 = sgn * (1.0 - r33 * r33).max(0.0).sqrt();
        let theta1 = math::atan2(s1, r33); // eq. (6)
        let psi = math::atan2(sgn * r13, -sgn * r23); // eq. (7)
        let theta2 = math::atan2(sgn * r32, -sgn * r31); // eq. (8)
        (psi, theta1, theta2, IkCase::General)
    } else if r33 > 0.0 {
        let psi = opts.psi.unwrap_or(0.0);
        let sum = math::atan2(r11, r12); // eq. (9)
        (psi, 0.0, wrap_angle(sum - psi), IkCase::ThetaOneZero)
    } else {
        let psi = opts.psi.unwrap_or(0.0);
        let diff = math::atan2(r11, r12); // eq. (10)
        (
            psi,
            std::f64::consts::PI,
            wrap_angle(diff + psi),
            IkCase::ThetaOnePi,
        )
    };
    let j = &model.config.joints;
    let tol = 1e-9;
    if theta1 < j.theta1_range[0] - tol || theta1 > j.theta1_range[1] + tol {
        return Err(Error::Unreachable(format!(
            "θ1 = {theta1:.4} rad is outside the joint range {:?}",
            j.theta1_range
        )));
    }
    if theta2 < j.theta2_range[0] - tol || theta2 > j.theta2_range[1] + tol {
        return Err(Error::Unreachable(format!(
            "θ2 = {theta2:.4} rad is outside the joint range {:?}",
            j.theta2_range
        )));
    }
    // Eqs. (11)–(13): subtract the arm's offset at φ = θ = 0.
    let offset = fk_body(
        model,
        &Pose {
            rot: rot_z(psi),
            pos: Vector3::zeros(),
        },
        theta1,
        theta2,
    )
    .pos;
    let p = target.pos - offset;
    Ok(([p.x, p.y, p.z, psi, theta1, theta2], case))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The skipped `rem_euclid` changes no bit: the wrap equals its plain form on a sweep
    /// through several turns, the edges of the fast range and non-finite angles.
    #[test]
    fn wrap_angle_is_its_rem_euclid_form_bit_for_bit() {
        use std::f64::consts::{PI, TAU};
        let plain = |a: f64| {
            let w = (a + PI).rem_euclid(TAU) - PI;
            if w <= -PI { w + TAU } else { w }
        };
        let mut angles: Vec<f64> = (-40_000..=40_000).map(|k| k as f64 * 1.37e-3).collect();
        for e in [-PI, PI, TAU - PI, -TAU, TAU, 0.0, -0.0, 1e-300, -1e-300] {
            for d in [-1i64, 0, 1] {
                angles.push(f64::from_bits(e.to_bits().wrapping_add_signed(d)));
            }
        }
        angles.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e18, -1e18]);
        for a in angles {
            let (w, p) = (wrap_angle(a), plain(a));
            assert!(
                w.to_bits() == p.to_bits() || (w.is_nan() && p.is_nan()),
                "{a}: {w} vs {p}"
            );
            assert!(
                a.is_nan() || !a.is_finite() || (-PI < w && w <= PI),
                "{a}: {w}"
            );
        }
    }
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// Eq. (5) of the paper, written out term by term.
    fn eq5(model: &Model, x: f64, y: f64, z: f64, psi: f64, t1: f64, t2: f64) -> Pose {
        let a = &model.config.arm;
        let (l0, l1, l2) = (a.l0, a.l1, a.l2);
        let (s, c) = (math::sin, math::cos);
        let rot = Matrix3::new(
            c(psi) * s(t2) + c(t1) * c(t2) * s(psi),
            c(psi) * c(t2) - c(t1) * s(psi) * s(t2),
            s(psi) * s(t1),
            s(psi) * s(t2) - c(psi) * c(t1) * c(t2),
            c(t2) * s(psi) + c(psi) * c(t1) * s(t2),
            -c(psi) * s(t1),
            -c(t2) * s(t1),
            s(t1) * s(t2),
            c(t1),
        );
        let pos = Vector3::new(
            x + l1 * c(t1) * s(psi) + l2 * c(psi) * s(t2) + l2 * c(t1) * c(t2) * s(psi),
            y - l1 * c(psi) * c(t1) + l2 * s(psi) * s(t2) - l2 * c(psi) * c(t1) * c(t2),
            z - l0 - l1 * s(t1) - l2 * c(t2) * s(t1),
        );
        Pose { rot, pos }
    }

    #[test]
    fn arm_geometry_matches_spec() {
        let m = Model::qms();
        // θ1 = θ2 = 0: arm along −y_B; joint 1 axis = body x.
        let f = arm_frames(&m, 0.0, 0.0);
        assert_relative_eq!(f.ee.pos, Vector3::new(0.0, -0.25, -0.05), epsilon = 1e-15);
        assert_relative_eq!(
            f.j1.rot.column(2).into_owned(),
            Vector3::x(),
            epsilon = 1e-15
        );
        // θ1 = π/2: hangs straight down, joint 2 axis parallel to y_B.
        let f = arm_frames(&m, std::f64::consts::FRAC_PI_2, 0.0);
        assert_relative_eq!(f.ee.pos, Vector3::new(0.0, 0.0, -0.30), epsilon = 1e-15);
        assert_relative_eq!(
            f.j2.rot.column(2).into_owned().abs(),
            Vector3::y(),
            epsilon = 1e-15
        );
    }

    /// The other branch is the same rotation (and the same turn modulo 2π), and the branch
    /// chosen is continuous along a path that crosses π, where the principal value jumps.
    #[test]
    fn nearest_branches_name_the_same_rotation_and_stay_continuous_through_pi() {
        let mut rng = crate::rng::Rng::new(9, 0);
        for _ in 0..500 {
            let axis = Vector3::new(
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
            )
            .normalize();
            // A turn about `axis` from 2.5 to 3.8 rad: the principal vector flips at π.
            let (mut prev_v, mut prev_e) = (axis * 2.5, 2.5);
            let (mut jump_v, mut jump_e) = (0.0f64, 0.0f64);
            for k in 1..=130 {
                let t = 2.5 + 0.01 * f64::from(k);
                let r = nalgebra::Rotation3::new(axis * t);
                let v = rotation_vector(r.matrix());
                let e = wrap_angle(t);
                jump_v = jump_v.max((v - axis * (t - 0.01)).norm());
                jump_e = jump_e.max((e - (t - 0.01)).abs());
                let cv = nearest_rotation_vector(&prev_v, &v);
                let ce = nearest_turn(prev_e, e);
                assert!((nalgebra::Rotation3::new(cv).matrix() - r.matrix()).norm() < 1e-9);
                assert!((wrap_angle(ce) - e).abs() < 1e-12);
                assert!((cv - prev_v).norm() < 0.011, "{k}: {cv:?} after {prev_v:?}");
                assert!((ce - prev_e).abs() < 0.011, "{k}: {ce} after {prev_e}");
                assert!((cv - axis * t).norm() < 1e-9 && (ce - t).abs() < 1e-12);
                (prev_v, prev_e) = (cv, ce);
            }
            // What the principal values do on the same path.
            assert!(jump_v > 6.0 && jump_e > 6.0, "{jump_v} {jump_e}");
        }
        assert_eq!(
            nearest_rotation_vector(&Vector3::x(), &Vector3::zeros()),
            Vector3::zeros()
        );
        assert_eq!(nearest_turn(-1.0, 0.5), 0.5);
        assert_eq!(nearest_turn(-3.0, 0.5), 0.5 - std::f64::consts::TAU);
    }

    #[test]
    fn the_rotation_vector_is_finite_at_identity_and_inverts_the_exponential() {
        let mut rng = crate::rng::Rng::new(5, 0);
        for _ in 0..2000 {
            let (a, b, c) = (
                rng.uniform_in(-3.0, 3.0),
                rng.uniform_in(-1.5, 1.5),
                rng.uniform_in(-3.0, 3.0),
            );
            let arm = rot_z(rng.uniform_in(-3.0, 3.0));
            let r = rot_zyx(a, b, c) * arm;
            // The same rotation computed from angles that differ by rounding: the product is
            // the identity up to rounding, its trace may exceed 3 with a skew part left.
            let mut e = || rng.uniform_in(-1.0, 1.0) * 1e-16;
            let r2 = rot_zyx(a + e(), b + e(), c + e()) * arm;
            let v = rotation_vector(&(r * r2.transpose()));
            assert!(v.iter().all(|x| x.is_finite()) && v.norm() < 1e-7, "{v:?}");
            // Away from the identity (and from π), exp(v) gives the rotation back.
            let w = rotation_vector(&r);
            if w.norm() < 3.0 {
                let back = nalgebra::Rotation3::new(w);
                assert!((back.matrix() - r).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn euler_round_trip() {
        let r = rot_zyx(0.3, -0.7, 2.5);
        let e = euler_zyx(&r);
        assert_relative_eq!(e[0], 0.3, epsilon = 1e-14);
        assert_relative_eq!(e[1], -0.7, epsilon = 1e-14);
        assert_relative_eq!(e[2], 2.5, epsilon = 1e-14);
    }

    proptest! {
        #[test]
        fn fk_equals_closed_form_eq5(
            x in -5.0..5.0f64, y in -5.0..5.0f64, z in -5.0..5.0f64,
            psi in -3.2..3.2f64, t1 in -3.2..3.2f64, t2 in -3.2..3.2f64,
        ) {
            let m = Model::qms();
            let p = fk(&m, &[x, y, z, 0.0, 0.0, psi, t1, t2]);
            let e = eq5(&m, x, y, z, psi, t1, t2);
            prop_assert!((p.rot - e.rot).abs().max() < 1e-14);
            prop_assert!((p.pos - e.pos).abs().max() < 1e-13);
        }

        #[test]
        fn ik_inverts_fk(
            x in -5.0..5.0f64, y in -5.0..5.0f64, z in -5.0..5.0f64,
            psi in -3.1..3.1f64, t1 in 0.01..3.13f64, t2 in -1.57..1.57f64,
        ) {
            let m = Model::qms();
            let target = fk(&m, &[x, y, z, 0.0, 0.0, psi, t1, t2]);
            let (zeta, case) = ik(&m, &target, IkOptions::default()).unwrap();
            prop_assert_eq!(case, IkCase::General);
            let expect = [x, y, z, psi, t1, t2];
            for k in 0..6 {
                prop_assert!((zeta[k] - expect[k]).abs() < 1e-9, "k={} {:?} vs {:?}", k, zeta, expect);
            }
            // And FK of the solution reproduces the target.
            let back = fk(&m, &[zeta[0], zeta[1], zeta[2], 0.0, 0.0, zeta[3], zeta[4], zeta[5]]);
            prop_assert!((back.rot - target.rot).abs().max() < 1e-12);
            prop_assert!((back.pos - target.pos).abs().max() < 1e-12);
        }

        #[test]
        fn ik_cases_2_and_3_reproduce_the_pose(
            psi in -3.1..3.1f64, t2 in -1.5..1.5f64, pref in -1.0..1.0f64, pi_case in any::<bool>(),
        ) {
            let m = Model::qms();
            let t1 = if pi_case { std::f64::consts::PI } else { 0.0 };
            let target = fk(&m, &[0.4, -0.2, 1.5, 0.0, 0.0, psi, t1, t2]);
            // The caller's ψ; θ2 follows from eq. (9) or (10) (may leave the joint range).
            match ik(&m, &target, IkOptions { psi: Some(pref), upper_branch: false }) {
                Ok((zeta, case)) => {
                    prop_assert_eq!(case, if pi_case { IkCase::ThetaOnePi } else { IkCase::ThetaOneZero });
                    prop_assert!((zeta[3] - pref).abs() < 1e-15);
                    let back = fk(&m, &[zeta[0], zeta[1], zeta[2], 0.0, 0.0, zeta[3], zeta[4], zeta[5]]);
                    prop_assert!((back.rot - target.rot).abs().max() < 1e-12);
                    prop_assert!((back.pos - target.pos).abs().max() < 1e-12);
                }
                Err(Error::Unreachable(_)) => {}
                Err(e) => prop_assert!(false, "unexpected {e}"),
            }
        }
    }

    #[test]
    fn ik_case_2_default_psi_is_zero() {
        let m = Model::qms();
        let target = fk(&m, &[1.0, 2.0, 3.0, 0.0, 0.0, 0.4, 0.0, 0.3]);
        let (zeta, case) = ik(&m, &target, IkOptions::default()).unwrap();
        assert_eq!(case, IkCase::ThetaOneZero);
        assert_eq!(zeta[3], 0.0);
        assert_relative_eq!(zeta[5], 0.7, epsilon = 1e-12);
        let target = fk(
            &m,
            &[1.0, 2.0, 3.0, 0.0, 0.0, 0.4, std::f64::consts::PI, 0.3],
        );
        let (zeta, case) = ik(&m, &target, IkOptions::default()).unwrap();
        assert_eq!(case, IkCase::ThetaOnePi);
        assert_relative_eq!(zeta[5], -0.1, epsilon = 1e-12);
    }

    #[test]
    fn ik_rejects_bad_targets() {
        let m = Model::qms();
        let mut t = fk(&m, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.2]);
        t.rot[(0, 0)] += 0.1;
        assert!(matches!(
            ik(&m, &t, IkOptions::default()),
            Err(Error::InvalidInput { .. })
        ));
        t.rot[(0, 0)] = f64::NAN;
        assert!(matches!(
            ik(&m, &t, IkOptions::default()),
            Err(Error::InvalidInput { .. })
        ));
        // A mirror image (det −1) is not a rotation.
        let mut t = fk(&m, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.2]);
        t.rot = -t.rot;
        assert!(ik(&m, &t, IkOptions::default()).is_err());
        // θ2 beyond its range is unreachable.
        let t = fk(&m, &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 2.5]);
        assert!(matches!(
            ik(&m, &t, IkOptions::default()),
            Err(Error::Unreachable(_))
        ));
    }
}
