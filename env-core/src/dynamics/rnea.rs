//! Recursive Newton–Euler inverse dynamics (Featherstone, *Rigid Body Dynamics
//! Algorithms*, Table 5.1) for the floating base with two revolute joints.
//!
//! `rnea(model, payload, R, θ, ν, ν̇) = M(q)·ν̇ + h(q, ν)`, with `h = C(q,ν)ν + G(q)` the bias
//! of eq. (14). Gravity enters as the base acceleration `−a_g` (uniform field), so the
//! returned base wrench includes the weight of every body.

use nalgebra::{Matrix3, Vector3};

use super::{ArmTransforms, GenVec, GenVecOf, ModelAt, Plant, arm_transforms};
use crate::lanes::Real;
use crate::model::Model;
use crate::spatial::{Force, Motion};

/// Spatial velocities (each in its own body frame) of the vehicle, link 1 and link 2.
#[inline]
pub fn body_velocities(model: &Model, theta: [f64; 2], nu: &GenVec) -> [Motion; 3] {
    let ArmTransforms { x1, x2 } = arm_transforms(model, theta);
    let v0 = Motion::new(
        Vector3::new(nu[3], nu[4], nu[5]),
        Vector3::new(nu[0], nu[1], nu[2]),
    );
    let v1 = x1.apply_motion(&v0) + joint_motion(nu[6]);
    let v2 = x2.apply_motion(&v1) + joint_motion(nu[7]);
    [v0, v1, v2]
}

#[inline(always)]
fn joint_motion<T: Real>(rate: T) -> Motion<T> {
    Motion::new(Vector3::new(T::zero(), T::zero(), rate), Vector3::zeros())
}

/// Inverse dynamics `τ = M ν̇ + h` (generalised forces in the ν order).
///
/// `gravity` switches the gravity field on or off (off is used by conservation tests).
#[allow(clippy::too_many_arguments)]
pub fn rnea(
    model: &Model,
    payload_kg: f64,
    rot_world_body: &Matrix3<f64>,
    theta: [f64; 2],
    nu: &GenVec,
    nu_dot: &GenVec,
    gravity: bool,
) -> GenVec {
    rnea_with(
        model,
        payload_kg,
        &arm_transforms(model, theta),
        rot_world_body,
        nu,
        nu_dot,
        gravity,
    )
}

/// [`rnea`] with the arm transforms already computed.
#[inline]
pub fn rnea_with(
    model: &Model,
    payload_kg: f64,
    arm: &ArmTransforms,
    rot_world_body: &Matrix3<f64>,
    nu: &GenVec,
    nu_dot: &GenVec,
    gravity: bool,
) -> GenVec {
    let ArmTransforms { x1, x2 } = arm;
    let g = if gravity { model.config.gravity } else { 0.0 };
    // −a_g in body coordinates: gravity is (0, 0, −g) in {I}.
    let a_g_body = rot_world_body.transpose() * Vector3::new(0.0, 0.0, g);

    let v0 = Motion::new(
        Vector3::new(nu[3], nu[4], nu[5]),
        Vector3::new(nu[0], nu[1], nu[2]),
    );
    let a0 = Motion::new(
        Vector3::new(nu_dot[3], nu_dot[4], nu_dot[5]),
        Vector3::new(nu_dot[0], nu_dot[1], nu_dot[2]) + a_g_body,
    );
    let s1 = joint_motion(nu[6]);
    let v1 = x1.apply_motion(&v0) + s1;
    let a1 = x1.apply_motion(&a0) + joint_motion(nu_dot[6]) + v1.cross_motion(&s1);
    let s2 = joint_motion(nu[7]);
    let v2 = x2.apply_motion(&v1) + s2;
    let a2 = x2.apply_motion(&a1) + joint_motion(nu_dot[7]) + v2.cross_motion(&s2);

    let i0 = &model.inertia_base;
    let i1 = model.link1_axial();
    let i2 = model.link2_with_payload_axial(payload_kg);
    let f2 = i2.mul_motion(&a2) + v2.cross_force(&i2.mul_motion(&v2));
    let f1 = i1.mul_motion(&a1) + v1.cross_force(&i1.mul_motion(&v1)) + x2.inv_apply_force(&f2);
    let f0 = i0.mul_motion(&a0) + v0.cross_force(&i0.mul_motion(&v0)) + x1.inv_apply_force(&f1);
    GenVec::from([
        f0.lin.x, f0.lin.y, f0.lin.z, f0.ang.x, f0.ang.y, f0.ang.z, f1.ang.z, f2.ang.z,
    ])
}

/// The gravity load `G(q)` (ν order): [`rnea_with`] at `ν = ν̇ = 0` with the velocity
/// products, which vanish there, left out — a controller's feed-forward, per call.
#[inline]
pub fn gravity_with(
    model: &Model,
    payload_kg: f64,
    arm: &ArmTransforms,
    rot_world_body: &Matrix3<f64>,
) -> GenVec {
    let ArmTransforms { x1, x2 } = arm;
    let a_g_body = rot_world_body.transpose() * Vector3::new(0.0, 0.0, model.config.gravity);
    // `0 + a_g` as `rnea_with` forms it from `ν̇ = 0` (so that even the signs of zeros agree).
    let a0 = Motion::new(Vector3::zeros(), Vector3::zeros() + a_g_body);
    let a1 = x1.apply_motion(&a0);
    let a2 = x2.apply_motion(&a1);
    let i0 = &model.inertia_base;
    let i1 = model.link1_axial();
    let i2 = model.link2_with_payload_axial(payload_kg);
    let f2 = i2.mul_motion(&a2);
    let f1 = i1.mul_motion(&a1) + x2.inv_apply_force(&f2);
    let f0 = i0.mul_motion(&a0) + x1.inv_apply_force(&f1);
    GenVec::from([
        f0.lin.x, f0.lin.y, f0.lin.z, f0.ang.x, f0.ang.y, f0.ang.z, f1.ang.z, f2.ang.z,
    ])
}

/// The bias `h(q, ν) = C(q,ν)ν + G(q)`: [`rnea_with`] at `ν̇ = 0`, with the terms that vanish
/// there left out (the base has no angular acceleration, the joints none at all).
#[inline]
pub fn bias_with(
    model: &Model,
    payload_kg: f64,
    arm: &ArmTransforms,
    rot_world_body: &Matrix3<f64>,
    nu: &GenVec,
    gravity: bool,
) -> GenVec {
    bias_of(
        &ModelAt { model, payload_kg },
        arm,
        rot_world_body,
        nu,
        gravity,
    )
}

/// [`bias_with`] over a lane type.
#[inline(always)]
pub fn bias_of<T: Real>(
    plant: &impl Plant<T>,
    arm: &ArmTransforms<T>,
    rot_world_body: &Matrix3<T>,
    nu: &GenVecOf<T>,
    gravity: bool,
) -> GenVecOf<T> {
    let ArmTransforms { x1, x2 } = arm;
    let g = if gravity { plant.gravity() } else { T::zero() };
    // Rᵀ·(0, 0, g) is g times the third row of R.
    let a_g_body = Vector3::new(
        rot_world_body[(2, 0)],
        rot_world_body[(2, 1)],
        rot_world_body[(2, 2)],
    ) * g;

    let v0 = Motion::new(
        Vector3::new(nu[3], nu[4], nu[5]),
        Vector3::new(nu[0], nu[1], nu[2]),
    );
    let s1 = joint_motion(nu[6]);
    let v1 = x1.apply_motion(&v0) + s1;
    // x1·(0, a_g) = (0, E1 a_g).
    let a1 = Motion::new(Vector3::zeros(), x1.rot * a_g_body) + v1.cross_motion(&s1);
    let s2 = joint_motion(nu[7]);
    let v2 = x2.apply_motion(&v1) + s2;
    let a2 = x2.apply_motion(&a1) + v2.cross_motion(&s2);

    let i0 = plant.inertia_base();
    let i1 = plant.link1_axial();
    let i2 = plant.link2_axial();
    let f2 = i2.mul_motion(&a2) + v2.cross_force(&i2.mul_motion(&v2));
    let f1 = i1.mul_motion(&a1) + v1.cross_force(&i1.mul_motion(&v1)) + x2.inv_apply_force(&f2);
    // I0·(0, a_g) = (h × a_g, m a_g).
    let i0_a0 = Force {
        ang: i0.h.cross(&a_g_body),
        lin: a_g_body * i0.mass,
    };
    let f0 = i0_a0 + v0.cross_force(&i0.mul_motion(&v0)) + x1.inv_apply_force(&f1);
    GenVecOf::from([
        f0.lin.x, f0.lin.y, f0.lin.z, f0.ang.x, f0.ang.y, f0.ang.z, f1.ang.z, f2.ang.z,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::rot_x;

    /// Dropping the velocity products changes no value: every dropped term is an exact zero,
    /// so the load equals the full RNEA's bit for bit (up to the sign of a zero).
    #[test]
    fn gravity_is_inverse_dynamics_at_rest() {
        let model = Model::qms();
        for (k, theta) in [[0.3, -1.2], [1.57, 0.0], [2.9, 1.4], [0.0, 0.0]]
            .into_iter()
            .enumerate()
        {
            let r = crate::spatial::rot_z(0.7 * k as f64) * rot_x(-0.4 + 0.3 * k as f64);
            let arm = arm_transforms(&model, theta);
            for payload in [0.0, 0.15] {
                let z = GenVec::zeros();
                let full = rnea_with(&model, payload, &arm, &r, &z, &z, true);
                let g = gravity_with(&model, payload, &arm, &r);
                for i in 0..8 {
                    assert!(full[i] == g[i], "{i}: {} vs {}", full[i], g[i]);
                }
            }
        }
    }

    #[test]
    fn bias_equals_inverse_dynamics_at_zero_acceleration() {
        let model = Model::qms();
        let r = crate::spatial::rot_z(0.7) * rot_x(-0.4);
        for (k, theta) in [[0.3, -1.2], [1.57, 0.0], [2.9, 1.4]]
            .into_iter()
            .enumerate()
        {
            let nu = GenVec::from_fn(|i, _| crate::math::sin((i + 3 * k) as f64 * 0.7));
            let arm = arm_transforms(&model, theta);
            for (payload, gravity) in [(0.0, true), (0.15, true), (0.15, false)] {
                let full = rnea_with(&model, payload, &arm, &r, &nu, &GenVec::zeros(), gravity);
                let bias = bias_with(&model, payload, &arm, &r, &nu, gravity);
                assert!(
                    (full - bias).abs().max() <= 1e-15 * full.abs().max(),
                    "{full} {bias}"
                );
            }
        }
    }
}
