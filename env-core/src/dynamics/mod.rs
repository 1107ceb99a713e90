//! Exact floating-base multibody dynamics of the QMS: vehicle + link 1 + link 2 (+ payload),
//! eq. (14) `M(q)·q̈ + C(q,q̇)·q̇ + G(q) = τ − d_ex`, without small-angle shortcuts.
//!
//! Generalised velocity (Pinocchio's free-flyer order, body frame):
//! `ν = [v_b (3), ω_b (3), θ̇1, θ̇2]` with `v_b = Rᵀ·v_world` the body-frame velocity of
//! the vehicle origin and `ω_b` the body angular velocity. Generalised forces pair with ν:
//! `τ = [f_b (3), n_b (3), τ_1, τ_2]` (body-frame force and moment about the body origin).
//! The derivative ν̇ is the derivative of these body-frame coordinates (Featherstone's spatial
//! acceleration of the base), so `v̇_world = R·(v̇_b + ω_b × v_b)`.
//!
//! - [`rnea`]: inverse dynamics `τ = M ν̇ + h(q, ν)` (recursive Newton–Euler, gravity as a
//!   fictitious base acceleration);
//! - [`crba`]: the joint-space inertia matrix M (composite rigid bodies);
//! - [`forward`]: forward dynamics `ν̇ = M⁻¹(τ − h)` by Cholesky, the state derivative and RK4.
//!
//! All functions work on fixed-size nalgebra types on the stack; they allocate nothing.

pub mod crba;
pub mod energy;
pub mod forward;
pub mod linalg;
pub mod rnea;

use nalgebra::{Matrix3, Quaternion, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

use crate::kinematics::{Pose, euler_zyx};
use crate::model::Model;
use crate::spatial::{Force, Transform};

pub use crba::{MassParts, bias_forces_paper, crba, crba_parts, crba_with, mass_matrix_paper};
pub use energy::{kinetic_energy_bodies, mechanical_energy, momentum_world};
pub use forward::{Derivative, forward_dynamics, rk4_step, rollout, state_derivative};
pub use rnea::{rnea, rnea_with};

/// Number of generalised velocities.
pub const NV: usize = 8;
/// Length of the packed [`State`].
pub const NX: usize = 17;

/// Generalised velocity, acceleration or force vector (see module docs for the order).
pub type GenVec = SVector<f64, NV>;
/// Joint-space inertia matrix.
pub type MassMatrix = SMatrix<f64, NV, NV>;

/// Full simulator state, packed as
/// `[X, Y, Z, qw, qx, qy, qz, θ1, θ2, vX, vY, vZ, ωx, ωy, ωz, θ̇1, θ̇2]`
/// (world position and velocity, Hamilton unit quaternion body → world, body angular
/// velocity, joint angles and rates).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct State(pub SVector<f64, NX>);

impl State {
    /// Hover-like state at `pos` with yaw `psi`, joints `theta`, everything at rest.
    pub fn at_rest(pos: Vector3<f64>, psi: f64, theta: [f64; 2]) -> Self {
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, psi);
        Self::new(
            pos,
            q,
            Vector2::new(theta[0], theta[1]),
            Vector3::zeros(),
            Vector3::zeros(),
            Vector2::zeros(),
        )
    }

    /// Builds a state from its parts.
    pub fn new(
        pos_world: Vector3<f64>,
        quat: UnitQuaternion<f64>,
        theta: Vector2<f64>,
        vel_world: Vector3<f64>,
        omega_body: Vector3<f64>,
        theta_dot: Vector2<f64>,
    ) -> Self {
        let mut x = SVector::<f64, NX>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&pos_world);
        let q = quat.quaternion();
        x[3] = q.w;
        x[4] = q.i;
        x[5] = q.j;
        x[6] = q.k;
        x.fixed_rows_mut::<2>(7).copy_from(&theta);
        x.fixed_rows_mut::<3>(9).copy_from(&vel_world);
        x.fixed_rows_mut::<3>(12).copy_from(&omega_body);
        x.fixed_rows_mut::<2>(15).copy_from(&theta_dot);
        State(x)
    }

    /// From the packed 17-vector (the quaternion is normalised; a zero quaternion is invalid).
    pub fn from_slice(s: &[f64]) -> crate::Result<Self> {
        if s.len() != NX {
            return Err(crate::Error::input(
                "state",
                format!("expected {NX} values, got {}", s.len()),
            ));
        }
        if s.iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::input("state", "contains a non-finite value"));
        }
        let mut x = SVector::<f64, NX>::from_column_slice(s);
        let n = (x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6]).sqrt();
        if n < 1e-9 {
            return Err(crate::Error::input("state", "quaternion has zero norm"));
        }
        for k in 3..7 {
            x[k] /= n;
        }
        Ok(State(x))
    }

    /// World position of the body origin.
    #[inline]
    pub fn pos_world(&self) -> Vector3<f64> {
        self.0.fixed_rows::<3>(0).into_owned()
    }
    /// Raw quaternion (w, x, y, z) as nalgebra's type.
    #[inline]
    pub fn quaternion(&self) -> Quaternion<f64> {
        Quaternion::new(self.0[3], self.0[4], self.0[5], self.0[6])
    }
    /// Rotation body → world.
    #[inline]
    pub fn rot_world_body(&self) -> Matrix3<f64> {
        UnitQuaternion::new_unchecked(self.quaternion())
            .to_rotation_matrix()
            .into_inner()
    }
    /// Joint angles.
    #[inline]
    pub fn theta(&self) -> [f64; 2] {
        [self.0[7], self.0[8]]
    }
    /// World velocity of the body origin.
    #[inline]
    pub fn vel_world(&self) -> Vector3<f64> {
        self.0.fixed_rows::<3>(9).into_owned()
    }
    /// Body angular velocity.
    #[inline]
    pub fn omega_body(&self) -> Vector3<f64> {
        self.0.fixed_rows::<3>(12).into_owned()
    }
    /// Joint rates.
    #[inline]
    pub fn theta_dot(&self) -> [f64; 2] {
        [self.0[15], self.0[16]]
    }
    /// Body pose in {I}.
    #[inline]
    pub fn body_pose(&self) -> Pose {
        Pose {
            rot: self.rot_world_body(),
            pos: self.pos_world(),
        }
    }
    /// Paper coordinates `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]`.
    pub fn q_paper(&self) -> [f64; 8] {
        let p = self.pos_world();
        let e = euler_zyx(&self.rot_world_body());
        let t = self.theta();
        [p.x, p.y, p.z, e[0], e[1], e[2], t[0], t[1]]
    }
    /// Generalised velocity ν = `[v_b, ω_b, θ̇1, θ̇2]`.
    #[inline]
    pub fn nu(&self) -> GenVec {
        let v_b = self.rot_world_body().transpose() * self.vel_world();
        let w = self.omega_body();
        let td = self.theta_dot();
        GenVec::from([v_b.x, v_b.y, v_b.z, w.x, w.y, w.z, td[0], td[1]])
    }
    /// Whether every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }
}

/// Actuator inputs: rotor thrusts `F1..F4` (N) and joint motor torques `τ_m1, τ_m2` (N·m).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Inputs {
    /// Rotor thrusts along +z_B.
    pub rotor: [f64; 4],
    /// Joint motor torques.
    pub joint: [f64; 2],
}

impl Inputs {
    /// Every rotor at `f` and no joint torque.
    pub fn uniform_thrust(f: f64) -> Self {
        Self {
            rotor: [f; 4],
            joint: [0.0; 2],
        }
    }
    /// The inputs clamped to the actuator limits of `model` (what the plant applies).
    pub fn saturated(&self, model: &Model) -> Self {
        let r = &model.config.rotors;
        let jl = model.config.joints.torque_limit;
        Self {
            rotor: self.rotor.map(|f| f.clamp(r.thrust_min, r.thrust_max)),
            joint: self.joint.map(|t| t.clamp(-jl, jl)),
        }
    }
    /// As `[F1, F2, F3, F4, τ1, τ2]`.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.rotor[0],
            self.rotor[1],
            self.rotor[2],
            self.rotor[3],
            self.joint[0],
            self.joint[1],
        ]
    }
}

/// An external wrench `d_ex` at the body origin, in world coordinates (wind, pushes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wrench {
    /// Force (N).
    pub force_world: Vector3<f64>,
    /// Moment about the body origin (N·m).
    pub torque_world: Vector3<f64>,
}

/// Body-frame wrench `[n_b; f_b]` of the rotors (SPEC §2 plus layout and yaw reaction).
#[inline]
pub fn rotor_wrench(model: &Model, thrust: &[f64; 4]) -> Force {
    let d = model.config.rotors.arm_length;
    let g = model.config.rotors.yaw_moment_coeff;
    let [f1, f2, f3, f4] = *thrust;
    Force {
        ang: Vector3::new(d * (f2 - f4), d * (f3 - f1), g * (-f1 + f2 - f3 + f4)),
        lin: Vector3::new(0.0, 0.0, f1 + f2 + f3 + f4),
    }
}

/// Generalised force τ of (already saturated) inputs, joint end stops and an external
/// wrench, in the ν order.
#[inline]
pub fn generalized_force(
    model: &Model,
    rot_world_body: &Matrix3<f64>,
    theta: [f64; 2],
    theta_dot: [f64; 2],
    inputs: &Inputs,
    ext: &Wrench,
) -> GenVec {
    let mut w = rotor_wrench(model, &inputs.rotor);
    if *ext != Wrench::default() {
        w.lin += rot_world_body.tr_mul(&ext.force_world);
        w.ang += rot_world_body.tr_mul(&ext.torque_world);
    }
    let (f, n) = (w.lin, w.ang);
    let j = &model.config.joints;
    let stop = |q: f64, qd: f64, r: [f64; 2]| -> f64 {
        if q < r[0] {
            j.stop_stiffness * (r[0] - q) - j.stop_damping * qd.min(0.0)
        } else if q > r[1] {
            -j.stop_stiffness * (q - r[1]) - j.stop_damping * qd.max(0.0)
        } else {
            0.0
        }
    };
    let t1 = inputs.joint[0] + stop(theta[0], theta_dot[0], j.theta1_range);
    let t2 = inputs.joint[1] + stop(theta[1], theta_dot[1], j.theta2_range);
    GenVec::from([f.x, f.y, f.z, n.x, n.y, n.z, t1, t2])
}

/// Transforms {B}→{J1} and {J1}→{J2} at given joint angles; computed once per dynamics
/// evaluation and shared by the algorithms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTransforms {
    /// {B} → {J1}.
    pub x1: Transform,
    /// {J1} → {J2}.
    pub x2: Transform,
}

/// Transforms {B}→{J1} and {J1}→{J2} at joint angles θ.
#[inline]
pub fn arm_transforms(model: &Model, theta: [f64; 2]) -> ArmTransforms {
    ArmTransforms {
        x1: joint_transform(&model.r_b_j1, &model.p_b_j1, theta[0]),
        x2: joint_transform(&model.r_j1_j2, &model.p_j1_j2, theta[1]),
    }
}

/// Transform to a child frame whose axes are `fixed · R_z(angle)` at origin `pos`:
/// `E = R_z(angle)ᵀ · fixedᵀ`, written out (the rotation only mixes two rows).
#[inline]
fn joint_transform(fixed: &Matrix3<f64>, pos: &Vector3<f64>, angle: f64) -> Transform {
    let (s, c) = angle.sin_cos();
    // Rows of fixedᵀ are the columns of `fixed`.
    let g = |k: usize| Vector3::new(fixed[(0, k)], fixed[(1, k)], fixed[(2, k)]);
    let (g0, g1, g2) = (g(0), g(1), g(2));
    let r0 = c * g0 + s * g1;
    let r1 = c * g1 - s * g0;
    Transform {
        rot: Matrix3::new(r0.x, r0.y, r0.z, r1.x, r1.y, r1.z, g2.x, g2.y, g2.z),
        pos: *pos,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::{Inertia, rot_x, rot_z};

    #[test]
    fn joint_transform_equals_the_composed_pose() {
        let fixed = rot_z(0.4) * rot_x(-1.3);
        let p = Vector3::new(0.1, -0.2, 0.05);
        for a in [-2.5, -0.3, 0.0, 1.1, 3.0] {
            let fast = joint_transform(&fixed, &p, a);
            let slow = Transform::from_pose(fixed * rot_z(a), p);
            assert!((fast.rot - slow.rot).abs().max() < 1e-15, "{a}");
            assert_eq!(fast.pos, slow.pos);
        }
    }

    #[test]
    fn symmetric_inertia_transform_equals_the_full_congruence() {
        let t = joint_transform(
            &(rot_x(0.7) * rot_z(-0.2)),
            &Vector3::new(0.3, 0.1, -0.4),
            0.9,
        );
        let i = Inertia::from_com(
            0.8,
            Vector3::new(0.05, -0.02, 0.01),
            Matrix3::new(
                0.02, 0.001, -0.002, 0.001, 0.03, 0.0005, -0.002, 0.0005, 0.025,
            ),
        );
        let fast = t.inv_apply_inertia(&i);
        // Full Xᵀ I X via the point-mass-free formula with dense products.
        let et = t.rot.transpose();
        let h = et * i.h;
        let r = t.pos;
        let m = i.mass;
        let mut rot =
            et * i.rot * t.rot - m * r * r.transpose() - r * h.transpose() - h * r.transpose();
        let d = m * r.norm_squared() + 2.0 * r.dot(&h);
        rot += Matrix3::identity() * d;
        assert!((fast.rot - rot).abs().max() < 1e-15);
        assert!((fast.h - (h + m * r)).abs().max() < 1e-16);
        assert_eq!(fast.rot, fast.rot.transpose());
    }
}
