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
//!
//! The hot path (arm transforms, [`crba_parts_of`], [`rnea::bias_of`],
//! [`linalg::solve_parts_of`], [`forward::state_derivative_of`], [`forward::rk4_step_of`]) is
//! generic over the lane type [`Real`]: `f64` for one env (the functions without `_of` are
//! that instantiation) and [`crate::lanes::Lanes`] for a group of envs ([`group`]), the same
//! operations in the same order, so that a lane of a group is bit for bit the single env. The
//! plant's parameters reach it through [`Plant`]: [`ModelAt`] for one env, or
//! [`group::PlantLanes`] gathered from a group's models.

pub mod crba;
pub mod energy;
pub mod forward;
pub mod group;
pub mod linalg;
pub mod rnea;

use crate::math;
use nalgebra::{Matrix3, Quaternion, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

use crate::kinematics::{Pose, euler_zyx};
use crate::lanes::{Mask, Real};
use crate::model::Model;
use crate::spatial::{AxialInertia, Force, Inertia, Transform};

pub use crba::{
    MassParts, bias_forces_paper, crba, crba_parts, crba_parts_of, crba_with, mass_matrix_paper,
};
pub use energy::{kinetic_energy_bodies, mechanical_energy, momentum_world};
pub use forward::{
    Derivative, forward_dynamics, rk4_dispatch, rk4_step, rk4_step_of, rollout, state_derivative,
    state_derivative_of,
};
pub use rnea::{rnea, rnea_with};

/// Number of generalised velocities.
pub const NV: usize = 8;
/// Length of the packed [`State`].
pub const NX: usize = 17;

/// Generalised velocity, acceleration or force vector (see module docs for the order).
pub type GenVec = SVector<f64, NV>;
/// Joint-space inertia matrix.
pub type MassMatrix = SMatrix<f64, NV, NV>;
/// [`GenVec`] over a lane type.
pub type GenVecOf<T> = SVector<T, NV>;
/// A packed [`State`] over a lane type.
pub type StateVec<T> = SVector<T, NX>;

/// The plant's parameters as the dynamics read them, for one env ([`ModelAt`]) or a group
/// ([`group::PlantLanes`]).
pub trait Plant<T: Real> {
    /// Gravity g (m/s²).
    fn gravity(&self) -> T;
    /// Vehicle (body + servo) inertia in {B}.
    fn inertia_base(&self) -> &Inertia<T>;
    /// Link 1 inertia in {J1}.
    fn inertia_link1(&self) -> &Inertia<T>;
    /// Link 1 inertia in {J1}, axial form.
    fn link1_axial(&self) -> &AxialInertia<T>;
    /// Link 2 inertia in {J2} with the payload, axial form.
    fn link2_axial(&self) -> AxialInertia<T>;
    /// Joint `j`'s fixed rotation and origin (`j = 0`: {J1} in {B}; `1`: {J2} in {J1}).
    fn joint_frame(&self, j: usize) -> (&Matrix3<T>, &Vector3<T>);
    /// Rotor arm length d and yaw moment coefficient γ.
    fn rotor_coeffs(&self) -> (T, T);
    /// The joints' end stops.
    fn stops(&self) -> JointStops<T>;
}

/// Joint end stops: a spring-damper outside each joint's range.
#[derive(Debug, Clone, Copy)]
pub struct JointStops<T> {
    /// Stiffness (N·m/rad).
    pub stiffness: T,
    /// Damping (N·m·s/rad), acting only while moving further out.
    pub damping: T,
    /// `[min, max]` of θ1 and θ2.
    pub ranges: [[T; 2]; 2],
}

/// One env's plant: a [`Model`] with the payload it holds.
#[derive(Debug, Clone, Copy)]
pub struct ModelAt<'a> {
    /// The plant.
    pub model: &'a Model,
    /// Payload mass at the end-effector (kg).
    pub payload_kg: f64,
}

impl Plant<f64> for ModelAt<'_> {
    #[inline(always)]
    fn gravity(&self) -> f64 {
        self.model.config.gravity
    }
    #[inline(always)]
    fn inertia_base(&self) -> &Inertia {
        &self.model.inertia_base
    }
    #[inline(always)]
    fn inertia_link1(&self) -> &Inertia {
        &self.model.inertia_link1
    }
    #[inline(always)]
    fn link1_axial(&self) -> &AxialInertia {
        self.model.link1_axial()
    }
    #[inline(always)]
    fn link2_axial(&self) -> AxialInertia {
        self.model.link2_with_payload_axial(self.payload_kg)
    }
    #[inline(always)]
    fn joint_frame(&self, j: usize) -> (&Matrix3<f64>, &Vector3<f64>) {
        let m = self.model;
        if j == 0 {
            (&m.r_b_j1, &m.p_b_j1)
        } else {
            (&m.r_j1_j2, &m.p_j1_j2)
        }
    }
    #[inline(always)]
    fn rotor_coeffs(&self) -> (f64, f64) {
        let r = &self.model.config.rotors;
        (r.arm_length, r.yaw_moment_coeff)
    }
    #[inline(always)]
    fn stops(&self) -> JointStops<f64> {
        let j = &self.model.config.joints;
        JointStops {
            stiffness: j.stop_stiffness,
            damping: j.stop_damping,
            ranges: [j.theta1_range, j.theta2_range],
        }
    }
}

/// Actuator inputs over a lane type (the generic path's [`Inputs`]).
#[derive(Debug, Clone, Copy)]
pub struct Actuation<T> {
    /// Rotor thrusts.
    pub rotor: [T; 4],
    /// Joint motor torques.
    pub joint: [T; 2],
}

impl From<Inputs> for Actuation<f64> {
    #[inline(always)]
    fn from(u: Inputs) -> Self {
        Actuation {
            rotor: u.rotor,
            joint: u.joint,
        }
    }
}

/// An external wrench over a lane type, with the lanes where it is applied at all (a lane
/// without one skips the addition, as [`generalized_force`] does).
#[derive(Debug, Clone, Copy)]
pub struct ExtWrench<T: Real> {
    /// Force in {I}.
    pub force_world: Vector3<T>,
    /// Moment about the body origin in {I}.
    pub torque_world: Vector3<T>,
    /// Lanes with a non-zero wrench.
    pub on: T::Mask,
}

impl From<&Wrench> for ExtWrench<f64> {
    #[inline(always)]
    fn from(w: &Wrench) -> Self {
        ExtWrench {
            force_world: w.force_world,
            torque_world: w.torque_world,
            on: *w != Wrench::default(),
        }
    }
}

/// Full simulator state, packed as
/// `[X, Y, Z, qw, qx, qy, qz, θ1, θ2, vX, vY, vZ, ωx, ωy, ωz, θ̇1, θ̇2]`
/// (world position and velocity, Hamilton unit quaternion body → world, body angular
/// velocity, joint angles and rates).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct State(pub SVector<f64, NX>);

impl State {
    /// Hover-like state at `pos` with yaw `psi`, joints `theta`, everything at rest.
    pub fn at_rest(pos: Vector3<f64>, psi: f64, theta: [f64; 2]) -> Self {
        // `UnitQuaternion::from_euler_angles(0, 0, ψ)`'s value, with the crate's `sin_cos`.
        let (s, c) = math::sin_cos(0.5 * psi);
        let q = UnitQuaternion::new_unchecked(Quaternion::new(c, 0.0, 0.0, s));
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
    /// Rates of the paper coordinates `q̇ = [Ẋ, Ẏ, Ż, φ̇, θ̇, ψ̇, θ̇1, θ̇2]`: the world velocity,
    /// the Z-Y-X Euler rates from the body rates by the inverse of `ω_b = E(φ, θ)·η̇`
    /// (`ψ̇ = (sin φ·ω_y + cos φ·ω_z)/cos θ`, `θ̇ = cos φ·ω_y − sin φ·ω_z`, `φ̇ = ω_x + sin θ·ψ̇`;
    /// singular at θ = ±π/2, beyond every tilt limit), the joint rates.
    pub fn qdot_paper(&self) -> [f64; 8] {
        let v = self.vel_world();
        let w = self.omega_body();
        let e = euler_zyx(&self.rot_world_body());
        let (sp, cp) = math::sin_cos(e[0]);
        let (st, ct) = math::sin_cos(e[1]);
        let dpsi = (sp * w.y + cp * w.z) / ct;
        let td = self.theta_dot();
        [
            v.x,
            v.y,
            v.z,
            w.x + st * dpsi,
            cp * w.y - sp * w.z,
            dpsi,
            td[0],
            td[1],
        ]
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
    rotor_wrench_of(
        &ModelAt {
            model,
            payload_kg: 0.0,
        },
        thrust,
    )
}

/// [`rotor_wrench`] over a lane type.
#[inline(always)]
pub fn rotor_wrench_of<T: Real>(plant: &impl Plant<T>, thrust: &[T; 4]) -> Force<T> {
    let (d, g) = plant.rotor_coeffs();
    let [f1, f2, f3, f4] = *thrust;
    Force {
        ang: Vector3::new(d * (f2 - f4), d * (f3 - f1), g * (-f1 + f2 - f3 + f4)),
        lin: Vector3::new(T::zero(), T::zero(), f1 + f2 + f3 + f4),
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
    generalized_force_of(
        &ModelAt {
            model,
            payload_kg: 0.0,
        },
        rot_world_body,
        theta,
        theta_dot,
        &Actuation::from(*inputs),
        &ExtWrench::from(ext),
    )
}

/// [`generalized_force`] over a lane type.
#[inline(always)]
pub fn generalized_force_of<T: Real>(
    plant: &impl Plant<T>,
    rot_world_body: &Matrix3<T>,
    theta: [T; 2],
    theta_dot: [T; 2],
    inputs: &Actuation<T>,
    ext: &ExtWrench<T>,
) -> GenVecOf<T> {
    let mut w = rotor_wrench_of(plant, &inputs.rotor);
    if ext.on.any() {
        let lin = w.lin + rot_world_body.tr_mul(&ext.force_world);
        let ang = w.ang + rot_world_body.tr_mul(&ext.torque_world);
        w.lin = lin.zip_map(&w.lin, |a, b| T::select(ext.on, a, b));
        w.ang = ang.zip_map(&w.ang, |a, b| T::select(ext.on, a, b));
    }
    let (f, n) = (w.lin, w.ang);
    let j = plant.stops();
    let (k, c, zero) = (j.stiffness, j.damping, T::zero());
    let stop = |q: T, qd: T, r: [T; 2]| -> T {
        let below = k * (r[0] - q) - c * qd.min(zero);
        let above = -k * (q - r[1]) - c * qd.max(zero);
        T::select(q.lt(r[0]), below, T::select(q.gt(r[1]), above, zero))
    };
    let t1 = inputs.joint[0] + stop(theta[0], theta_dot[0], j.ranges[0]);
    let t2 = inputs.joint[1] + stop(theta[1], theta_dot[1], j.ranges[1]);
    GenVecOf::from([f.x, f.y, f.z, n.x, n.y, n.z, t1, t2])
}

/// Transforms {B}→{J1} and {J1}→{J2} at given joint angles; computed once per dynamics
/// evaluation and shared by the algorithms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTransforms<T: Real = f64> {
    /// {B} → {J1}.
    pub x1: Transform<T>,
    /// {J1} → {J2}.
    pub x2: Transform<T>,
}

/// Transforms {B}→{J1} and {J1}→{J2} at joint angles θ.
#[inline]
pub fn arm_transforms(model: &Model, theta: [f64; 2]) -> ArmTransforms {
    arm_transforms_of(
        &ModelAt {
            model,
            payload_kg: 0.0,
        },
        theta,
    )
}

/// [`arm_transforms`] over a lane type.
#[inline(always)]
pub fn arm_transforms_of<T: Real>(plant: &impl Plant<T>, theta: [T; 2]) -> ArmTransforms<T> {
    let ((r1, p1), (r2, p2)) = (plant.joint_frame(0), plant.joint_frame(1));
    ArmTransforms {
        x1: joint_transform(r1, p1, theta[0]),
        x2: joint_transform(r2, p2, theta[1]),
    }
}

/// Transform to a child frame whose axes are `fixed · R_z(angle)` at origin `pos`:
/// `E = R_z(angle)ᵀ · fixedᵀ`, written out (the rotation only mixes two rows).
#[inline(always)]
fn joint_transform<T: Real>(fixed: &Matrix3<T>, pos: &Vector3<T>, angle: T) -> Transform<T> {
    let (s, c) = angle.sin_cos();
    // Rows of fixedᵀ are the columns of `fixed`.
    let g = |k: usize| Vector3::new(fixed[(0, k)], fixed[(1, k)], fixed[(2, k)]);
    let (g0, g1, g2) = (g(0), g(1), g(2));
    let r0 = g0 * c + g1 * s;
    let r1 = g1 * c - g0 * s;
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

    /// `qdot_paper` inverts `ν = J(q)·q̇` (the paper velocity Jacobian of eq. 14's
    /// coordinates), over tilted, turning states.
    #[test]
    fn paper_rates_are_the_inverse_of_the_velocity_jacobian() {
        for k in 0..20 {
            let f = |i: usize| math::sin((i + 7 * k) as f64 * 0.61);
            let quat = UnitQuaternion::from_euler_angles(0.9 * f(0), 0.9 * f(1), 3.0 * f(2));
            let x = State::new(
                Vector3::new(f(3), f(4), 1.0 + f(5)),
                quat,
                Vector2::new(1.5 + f(6), f(7)),
                Vector3::new(2.0 * f(8), -f(9), f(10)),
                Vector3::new(3.0 * f(11), 2.0 * f(12), -f(13)),
                Vector2::new(f(14), -2.0 * f(15)),
            );
            let qd = x.qdot_paper();
            let nu = crate::dynamics::crba::paper_velocity_jacobian(&x.q_paper())
                * super::GenVec::from(qd);
            assert!((nu - x.nu()).abs().max() < 1e-12, "{k}: {nu} vs {}", x.nu());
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
