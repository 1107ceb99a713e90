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
    Actuation, ExtWrench, GenVec, GenVecOf, Inputs, ModelAt, NX, Plant, State, StateVec, Wrench,
    arm_transforms, arm_transforms_of, crba::crba_parts, crba::crba_parts_of, generalized_force_of,
    linalg::solve_parts, linalg::solve_parts_of, rnea::bias_of, rnea::bias_with,
};
use crate::lanes::{Mask, Real};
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
    let (x_dot, nu_dot, ok) = state_derivative_of(
        &ModelAt { model, payload_kg },
        &x.0,
        &Actuation::from(*inputs),
        &ExtWrench::from(ext),
        gravity,
    );
    ok.then_some(Derivative { x_dot, nu_dot })
}

/// The rotation body → world of the packed state's quaternion, as nalgebra's
/// `UnitQuaternion::to_rotation_matrix` forms it (same products in the same order).
#[inline(always)]
fn rotation_of_quaternion<T: Real>(w: T, i: T, j: T, k: T) -> Matrix3<T> {
    let two = T::splat(2.0);
    let (ww, ii, jj, kk) = (w * w, i * i, j * j, k * k);
    let ij = i * j * two;
    let wk = w * k * two;
    let wj = w * j * two;
    let ik = i * k * two;
    let jk = j * k * two;
    let wi = w * i * two;
    Matrix3::new(
        ww + ii - jj - kk,
        ij - wk,
        wj + ik,
        wk + ij,
        ww - ii + jj - kk,
        jk - wi,
        ik - wj,
        wi + jk,
        ww - ii - jj + kk,
    )
}

/// [`state_derivative`] over a lane type: `(ẋ, ν̇, lanes where M is positive definite)`.
#[inline(always)]
pub fn state_derivative_of<T: Real>(
    plant: &impl Plant<T>,
    x: &StateVec<T>,
    inputs: &Actuation<T>,
    ext: &ExtWrench<T>,
    gravity: bool,
) -> (StateVec<T>, GenVecOf<T>, T::Mask) {
    let (w, i, j, k) = (x[3], x[4], x[5], x[6]);
    let r = rotation_of_quaternion(w, i, j, k);
    let theta = [x[7], x[8]];
    let td = [x[15], x[16]];
    let v_world = Vector3::new(x[9], x[10], x[11]);
    let omega = Vector3::new(x[12], x[13], x[14]);
    let v_b = r.transpose() * v_world;
    let nu = GenVecOf::from([v_b.x, v_b.y, v_b.z, omega.x, omega.y, omega.z, td[0], td[1]]);
    let tau = generalized_force_of(plant, &r, theta, td, inputs, ext);
    let arm = arm_transforms_of(plant, theta);
    let m = crba_parts_of(plant, &arm);
    let h = bias_of(plant, &arm, &r, &nu, gravity);
    let (nu_dot, ok) = solve_parts_of(&m, &(tau - h));

    let half = T::splat(0.5);
    let mut xd = StateVec::<T>::zeros();
    xd.fixed_rows_mut::<3>(0).copy_from(&v_world);
    // q̇ = ½ q ⊗ (0, ω)
    let (ox, oy, oz) = (omega.x, omega.y, omega.z);
    xd[3] = half * (-i * ox - j * oy - k * oz);
    xd[4] = half * (w * ox + j * oz - k * oy);
    xd[5] = half * (w * oy + k * ox - i * oz);
    xd[6] = half * (w * oz + i * oy - j * ox);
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
    (xd, nu_dot, ok)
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
    let u = [0.0, 0.5 * dt, dt].map(|s| Actuation::from(inputs_at(s)));
    let (next, ok) = rk4_dispatch(
        &ModelAt { model, payload_kg },
        &x.0,
        &u,
        &ExtWrench::from(ext),
        dt,
        gravity,
    );
    ok.then_some(State(next))
}

/// [`rk4_step`] over a lane type, with the inputs at `0`, `dt/2` and `dt` into the step: the
/// new state and the lanes where it is valid (the dynamics stayed positive definite and every
/// component is finite; elsewhere the values are meaningless).
#[inline(always)]
pub fn rk4_step_of<T: Real>(
    plant: &impl Plant<T>,
    x: &StateVec<T>,
    inputs: &[Actuation<T>; 3],
    ext: &ExtWrench<T>,
    dt: f64,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    rk4_with(x, inputs, dt, |x, u| derivative(plant, x, u, ext, gravity))
}

/// [`state_derivative_of`]'s `(ẋ, lanes where it is valid)`.
#[inline(always)]
fn derivative<T: Real, P: Plant<T>>(
    plant: &P,
    x: &StateVec<T>,
    u: &Actuation<T>,
    ext: &ExtWrench<T>,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    let (xd, _, ok) = state_derivative_of(plant, x, u, ext, gravity);
    (xd, ok)
}

/// The RK4 stages around a state derivative `f(x, u)` (`(ẋ, lanes where it is valid)`).
#[inline(always)]
fn rk4_with<T: Real>(
    x: &StateVec<T>,
    inputs: &[Actuation<T>; 3],
    dt: f64,
    f: impl Fn(&StateVec<T>, &Actuation<T>) -> (StateVec<T>, T::Mask),
) -> (StateVec<T>, T::Mask) {
    let h2 = 0.5 * dt;
    let (h2t, dtt, two) = (T::splat(h2), T::splat(dt), T::splat(2.0));
    let [u0, um, u1] = inputs;
    let (k1, ok1) = f(x, u0);
    let x2 = x + k1 * h2t;
    let (k2, ok2) = f(&x2, um);
    let x3 = x + k2 * h2t;
    let (k3, ok3) = f(&x3, um);
    let x4 = x + k3 * dtt;
    let (k4, ok4) = f(&x4, u1);
    let mut next = x + (k1 + k2 * two + k3 * two + k4) * T::splat(dt / 6.0);
    // |q| as nalgebra's `norm` sums a 4-vector: (q0² + q2²) + (q1² + q3²).
    let sq = |v: T| v * v;
    let n = ((sq(next[3]) + sq(next[5])) + (sq(next[4]) + sq(next[6]))).sqrt();
    let mut ok = ok1.and(ok2).and(ok3).and(ok4);
    ok = ok.and(n.finite()).and(n.gt(T::zero()));
    for k in 3..7 {
        next[k] /= n;
    }
    for v in next.iter() {
        ok = ok.and(v.finite());
    }
    (next, ok)
}

/// [`rk4_step_of`] compiled for AVX2 where the running CPU has it, else for the build's
/// baseline (SSE2 on x86-64): the one entry point of the RK4 step, for one env (`f64`) and
/// for a group ([`super::group`]).
///
/// The same source either way and the same IEEE operations (Rust never contracts `a·b + c`
/// into an FMA, and the sines and cosines are the same functions), so the choice changes
/// speed only, never a bit: AVX2's three-operand VEX forms and wider registers spare the
/// register copies and spills the SSE2 build is full of.
///
/// Either way the four stages call one out-of-line state derivative ([`derivative_avx2`],
/// [`derivative_base`]) instead of four inlined copies: a group's step inlined was 127 KB of
/// straight-line code (one env's, 52 KB), which no instruction cache holds, so every step
/// fetched its code again.
///
/// The crate's `unsafe` is of this one kind (here, in [`crate::math::sin_cos_lanes_avx2`] and
/// in the DOB controller's call, [`crate::control::DobController::step`]):
/// calling a `#[target_feature]` function, which is sound once the feature is detected on the
/// running CPU.
#[allow(unsafe_code)]
#[inline]
pub fn rk4_dispatch<T: Real, P: Plant<T>>(
    plant: &P,
    x: &StateVec<T>,
    inputs: &[Actuation<T>; 3],
    ext: &ExtWrench<T>,
    dt: f64,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { rk4_avx2(plant, x, inputs, ext, dt, gravity) };
        }
    }
    rk4_with(x, inputs, dt, |x, u| {
        derivative_base(plant, x, u, ext, gravity)
    })
}

/// The RK4 stages compiled for AVX2, around [`derivative_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rk4_avx2<T: Real, P: Plant<T>>(
    plant: &P,
    x: &StateVec<T>,
    inputs: &[Actuation<T>; 3],
    ext: &ExtWrench<T>,
    dt: f64,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    rk4_with(x, inputs, dt, |x, u| {
        derivative_avx2(plant, x, u, ext, gravity)
    })
}

/// [`state_derivative_of`] compiled for AVX2, out of line (see [`rk4_dispatch`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
fn derivative_avx2<T: Real, P: Plant<T>>(
    plant: &P,
    x: &StateVec<T>,
    u: &Actuation<T>,
    ext: &ExtWrench<T>,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    derivative(plant, x, u, ext, gravity)
}

/// [`state_derivative_of`] for the build's baseline, out of line (see [`rk4_dispatch`]).
#[inline(never)]
fn derivative_base<T: Real, P: Plant<T>>(
    plant: &P,
    x: &StateVec<T>,
    u: &Actuation<T>,
    ext: &ExtWrench<T>,
    gravity: bool,
) -> (StateVec<T>, T::Mask) {
    derivative(plant, x, u, ext, gravity)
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
