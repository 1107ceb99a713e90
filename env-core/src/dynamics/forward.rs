//! Forward dynamics, the state derivative and the RK4 integrator (SPEC §3).
//!
//! `ν̇ = M(q)⁻¹·(τ − h(q, ν))` with M's blocks from [`crba_parts`] and h
//! from [`bias_with`] (the RNEA at ν̇ = 0), solved through the
//! analytic base-block inverse and a 2×2 Schur complement ([`solve_parts`]).
//! The packed state's derivative is `ṗ = v_world`, `q̇ = ½ q ⊗ (0, ω_b)`, `θ̇`,
//! `v̇_world = R (v̇_b + ω_b × v_b)`, `ω̇_b`, `θ̈`. RK4 uses zero-order-hold inputs over the
//! step (or their exact value at each stage time when the caller models a motor lag) and
//! renormalises the quaternion after every step.

use nalgebra::{Matrix3, SVector, Vector3};

use super::{
    GenVec, Inputs, NX, State, Wrench, arm_transforms, crba::crba_parts, generalized_force,
    linalg::solve_parts, rnea::bias_with,
};
use crate::model::Model;

/// The state derivative together with the generalised acceleration it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivative {
    /// Derivative of the packed state.
    pub x_dot: SVector<f64, NX>,
    /// ν̇ = `[v̇_b, ω̇_b, θ̈1, θ̈2]`.
    pub nu_dot: GenVec,
}

/// `ν̇ = M⁻¹(τ − h)`; `None` when M is not positive definite (a non-finite state).
#[inline]
pub fn forward_dynamics(
    model: &Model,
    payload_kg: f64,
    rot_world_body: &Matrix3<f64>,
    theta: [f64; 2],
    nu: &GenVec,
    tau: &GenVec,
    gravity: bool,
) -> Option<GenVec> {
    let arm = arm_transforms(model, theta);
    let m = crba_parts(model, payload_kg, &arm);
    let h = bias_with(model, payload_kg, &arm, rot_world_body, nu, gravity);
    solve_parts(&m, &(tau - h))
}

/// Derivative of the packed state under (already saturated) `inputs` and `ext`.
#[inline]
pub fn state_derivative(
    model: &Model,
    payload_kg: f64,
    x: &State,
    inputs: &Inputs,
    ext: &Wrench,
    gravity: bool,
) -> Option<Derivative> {
    let q = x.quaternion();
    let r = nalgebra::UnitQuaternion::new_unchecked(q)
        .to_rotation_matrix()
        .into_inner();
    let theta = x.theta();
    let td = x.theta_dot();
    let v_world = x.vel_world();
    let omega = x.omega_body();
    let v_b = r.transpose() * v_world;
    let nu = GenVec::from([v_b.x, v_b.y, v_b.z, omega.x, omega.y, omega.z, td[0], td[1]]);
    let tau = generalized_force(model, &r, theta, td, inputs, ext);
    let nu_dot = forward_dynamics(model, payload_kg, &r, theta, &nu, &tau, gravity)?;

    let mut xd = SVector::<f64, NX>::zeros();
    xd.fixed_rows_mut::<3>(0).copy_from(&v_world);
    // q̇ = ½ q ⊗ (0, ω)
    let (w, i, j, k) = (q.w, q.i, q.j, q.k);
    let (ox, oy, oz) = (omega.x, omega.y, omega.z);
    xd[3] = 0.5 * (-i * ox - j * oy - k * oz);
    xd[4] = 0.5 * (w * ox + j * oz - k * oy);
    xd[5] = 0.5 * (w * oy + k * ox - i * oz);
    xd[6] = 0.5 * (w * oz + i * oy - j * ox);
    xd[7] = td[0];
    xd[8] = td[1];
    let vdot_b = Vector3::new(nu_dot[0], nu_dot[1], nu_dot[2]);
    let a_world = r * (vdot_b + omega.cross(&v_b));
    xd.fixed_rows_mut::<3>(9).copy_from(&a_world);
    xd[12] = nu_dot[3];
    xd[13] = nu_dot[4];
    xd[14] = nu_dot[5];
    xd[15] = nu_dot[6];
    xd[16] = nu_dot[7];
    Some(Derivative { x_dot: xd, nu_dot })
}

/// One classical RK4 step of length `dt`. `inputs_at(s)` gives the (saturated) inputs at
/// time `s ∈ {0, dt/2, dt}` into the step. Returns `None` if the dynamics become singular or
/// the new state is not finite.
#[inline]
pub fn rk4_step(
    model: &Model,
    payload_kg: f64,
    x: &State,
    inputs_at: impl Fn(f64) -> Inputs,
    ext: &Wrench,
    dt: f64,
    gravity: bool,
) -> Option<State> {
    let h2 = 0.5 * dt;
    let u0 = inputs_at(0.0);
    let um = inputs_at(h2);
    let u1 = inputs_at(dt);
    let k1 = state_derivative(model, payload_kg, x, &u0, ext, gravity)?.x_dot;
    let x2 = State(x.0 + h2 * k1);
    let k2 = state_derivative(model, payload_kg, &x2, &um, ext, gravity)?.x_dot;
    let x3 = State(x.0 + h2 * k2);
    let k3 = state_derivative(model, payload_kg, &x3, &um, ext, gravity)?.x_dot;
    let x4 = State(x.0 + dt * k3);
    let k4 = state_derivative(model, payload_kg, &x4, &u1, ext, gravity)?.x_dot;
    let mut next = State(x.0 + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
    let n = next.0.fixed_rows::<4>(3).norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    for k in 3..7 {
        next.0[k] /= n;
    }
    next.is_finite().then_some(next)
}

/// An RK4 rollout at step `dt` from `x0` under `inputs` (rows of `[F1, F2, F3, F4, τ1, τ2]`,
/// saturated to the actuator limits, each held for one step): writes the `T + 1` states,
/// `x0` first, into `out` (`(T + 1) × 17` values). A non-finite input or state is an error
/// naming the step; `out` then holds the states up to it.
pub fn rollout(
    model: &Model,
    payload_kg: f64,
    x0: &State,
    inputs: &[f64],
    dt: f64,
    out: &mut [f64],
) -> crate::error::Result<()> {
    use crate::error::Error;
    let t = inputs.len() / 6;
    if inputs.len() != 6 * t || out.len() != 17 * (t + 1) {
        return Err(Error::InvalidInput {
            name: "inputs".into(),
            reason: format!(
                "{} inputs and {} output values do not make T x 6 and (T + 1) x 17",
                inputs.len(),
                out.len()
            ),
        });
    }
    if let Some(k) = inputs.iter().position(|v| !v.is_finite()) {
        return Err(Error::InvalidInput {
            name: "inputs".into(),
            reason: format!("non-finite value at step {}, input {}", k / 6, k % 6),
        });
    }
    out[..17].copy_from_slice(x0.0.as_slice());
    let mut x = *x0;
    for (k, (row, dst)) in inputs
        .chunks_exact(6)
        .zip(out[17..].chunks_exact_mut(17))
        .enumerate()
    {
        let u = Inputs {
            rotor: [row[0], row[1], row[2], row[3]],
            joint: [row[4], row[5]],
        }
        .saturated(model);
        x = rk4_step(model, payload_kg, &x, |_| u, &Wrench::default(), dt, true)
            .ok_or_else(|| Error::Diverged(format!("non-finite state at step {k}")))?;
        dst.copy_from_slice(x.0.as_slice());
    }
    Ok(())
}
