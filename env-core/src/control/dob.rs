//! The disturbance-observer (DOB) controller of the paper's Fig. 3, eqs. (15)–(21).
//!
//! Per channel i of `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]` (diagonal nominal inertia `M_n,i`):
//! - velocity estimate by the low-pass differentiator `ŷ̇ = g_v s/(s + g_v) · y`
//!   (the paper's `Q_v(s)`), discretised exactly for a zero-order-hold input and read as the
//!   rate of the filtered signal, so it is unbiased on ramps;
//! - outer PD (eq. 20): `q̈_des = q̈_ref + K_P e + K_D ė`, `e = q_ref − q`;
//! - desired input (eq. 19): `τ_des = M_n q̈_des`;
//! - disturbance estimate (eq. 21): `τ̂_dis = g M_n (q̇_des − q̇)`, `q̇_des = ∫ q̈_des dt`,
//!   which is eq. (16) `τ̂_dis = (g/s)(τ_des − M_n q̈)` in closed form; the integral starts so
//!   that `τ̂_dis` equals the gravity load (the hover value) at reset;
//! - applied input (eq. 18): `τ = τ_des + τ̂_dis`.
//!
//! The ζ loop (`[X, Y, Z, ψ, θ1, θ2]`) gives `τ_ζ = [F_X, F_Y, F_Z, τ_ψ, τ_1, τ_2]`; eq. (17)
//! turns `F_X, F_Y, F_Z` into the σ references `[θ_ref, φ_ref]`; the σ loop of the same form
//! gives `[τ_θ, τ_φ]`. Total thrust is `T = F_Z / (cos φ cos θ)`, body torques are
//! `n_b = E(φ,θ)⁻ᵀ [τ_φ, τ_θ, τ_ψ]` (the generalised Euler torques mapped through the
//! Euler-rate matrix `ω_b = E η̇`), and the [mixer](super::mixer) distributes them.

use crate::math;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::mixer::mix;
use crate::dynamics::{
    Inputs, arm_transforms, crba::paper_velocity_jacobian_with, rnea::gravity_with,
};
use crate::error::{Error, Result};
use crate::kinematics::{EulerTrig, SIGMA_INDEX, ZETA_INDEX, wrap_angle};
use crate::model::Model;

/// Gains of the DOB controller. ζ arrays are `[X, Y, Z, ψ, θ1, θ2]`, σ arrays `[θ, φ]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DobGains {
    /// Nominal inertia `M_n,ζ` (kg or kg·m²).
    pub mn_zeta: [f64; 6],
    /// Proportional gains `K_P,ζ` (1/s²).
    pub kp_zeta: [f64; 6],
    /// Derivative gains `K_D,ζ` (1/s).
    pub kd_zeta: [f64; 6],
    /// DOB bandwidths `g_ζ` (rad/s).
    pub g_zeta: [f64; 6],
    /// Velocity-filter cut-offs `g_v,ζ` (rad/s).
    pub gv_zeta: [f64; 6],
    /// Nominal inertia `M_n,σ`.
    pub mn_sigma: [f64; 2],
    /// Proportional gains `K_P,σ`.
    pub kp_sigma: [f64; 2],
    /// Derivative gains `K_D,σ`.
    pub kd_sigma: [f64; 2],
    /// DOB bandwidths `g_σ`.
    pub g_sigma: [f64; 2],
    /// Velocity-filter cut-offs `g_v,σ`.
    pub gv_sigma: [f64; 2],
    /// Limit on the tilt reference |σ_ref| (rad); a safety limit, not in the paper.
    pub max_tilt: f64,
}

/// Named gain presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GainPreset {
    /// Table 1 of the paper.
    Paper,
    /// Gains that stabilise the `qms` plant under the paper's noise (see README).
    #[default]
    Tuned,
    /// Gains for the whole controller sampled at 50 Hz (the `motor`-mode reference policy).
    Tuned50,
}

impl std::str::FromStr for GainPreset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Self::Paper),
            "tuned" => Ok(Self::Tuned),
            "tuned50" => Ok(Self::Tuned50),
            other => Err(Error::input(
                "gains",
                format!("unknown gain preset `{other}` (known: paper, tuned, tuned50)"),
            )),
        }
    }
}

impl DobGains {
    /// Table 1 of the paper.
    pub fn paper() -> Self {
        Self {
            mn_zeta: [2.0, 2.0, 2.0, 0.5, 0.5, 0.5],
            kp_zeta: [10.0, 10.0, 20.0, 10.0, 10.0, 10.0],
            kd_zeta: [7.0, 7.0, 15.0, 10.0, 10.0, 10.0],
            g_zeta: [1.0; 6],
            gv_zeta: [100.0; 6],
            mn_sigma: [0.5, 0.5],
            kp_sigma: [7.0, 7.0],
            kd_sigma: [3.0, 3.0],
            g_sigma: [1.0; 2],
            gv_sigma: [100.0; 2],
            max_tilt: 0.6,
        }
    }

    /// The `tuned` preset (see the README for the eq. (33) reasoning).
    pub fn tuned() -> Self {
        Self {
            mn_zeta: [1.3, 1.3, 1.3, 0.03, 0.005, 0.002],
            kp_zeta: [2.0, 2.0, 16.0, 2.0, 200.0, 250.0],
            kd_zeta: [2.5, 2.5, 8.0, 3.0, 28.0, 32.0],
            g_zeta: [3.0, 3.0, 5.0, 2.0, 12.0, 10.0],
            gv_zeta: [20.0, 20.0, 12.0, 6.0, 50.0, 50.0],
            mn_sigma: [0.02, 0.02],
            kp_sigma: [90.0, 90.0],
            kd_sigma: [18.0, 18.0],
            g_sigma: [10.0, 10.0],
            gv_sigma: [40.0, 40.0],
            max_tilt: 0.6,
        }
    }

    /// The `tuned50` preset: the gains of the whole controller run at 50 Hz with
    /// zero-order-hold outputs on the measurement of each control period (the `motor`-mode
    /// reference policy): σ loop ω_n ≈ 10 rad/s, X/Y ≈ 2.3 rad/s, joints ≈ 6 rad/s, slow DOB
    /// bandwidths. Found by a (1+4) evolution strategy from the earlier, slower preset on the
    /// success of the three tasks with the paper's noise (training seeds), then checked on
    /// held-out episodes (README, "Reference policy").
    pub fn tuned50() -> Self {
        Self {
            mn_zeta: [1.3, 1.3, 1.3, 0.03, 0.005, 0.002],
            kp_zeta: [5.1, 5.1, 11.3, 23.3, 40.6, 33.3],
            kd_zeta: [2.7, 2.7, 4.6, 25.7, 7.6, 4.4],
            g_zeta: [1.0, 1.0, 1.2, 0.67, 5.3, 8.4],
            gv_zeta: [8.5, 8.5, 6.7, 4.6, 135.0, 16.3],
            mn_sigma: [0.031, 0.031],
            kp_sigma: [102.0, 102.0],
            kd_sigma: [11.0, 11.0],
            g_sigma: [1.4, 1.4],
            gv_sigma: [39.0, 39.0],
            max_tilt: 0.6,
        }
    }

    /// A preset by name.
    pub fn preset(p: GainPreset) -> Self {
        match p {
            GainPreset::Paper => Self::paper(),
            GainPreset::Tuned => Self::tuned(),
            GainPreset::Tuned50 => Self::tuned50(),
        }
    }

    /// Loads gains from a TOML file and validates them.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let s =
            std::fs::read_to_string(path).map_err(|e| Error::io(path.display().to_string(), e))?;
        let g: Self = toml::from_str(&s).map_err(|e| Error::Parse(e.to_string()))?;
        g.validate()?;
        Ok(g)
    }

    /// Checks that every gain is finite and positive.
    pub fn validate(&self) -> Result<()> {
        let groups: [(&str, &[f64]); 10] = [
            ("mn_zeta", &self.mn_zeta),
            ("kp_zeta", &self.kp_zeta),
            ("kd_zeta", &self.kd_zeta),
            ("g_zeta", &self.g_zeta),
            ("gv_zeta", &self.gv_zeta),
            ("mn_sigma", &self.mn_sigma),
            ("kp_sigma", &self.kp_sigma),
            ("kd_sigma", &self.kd_sigma),
            ("g_sigma", &self.g_sigma),
            ("gv_sigma", &self.gv_sigma),
        ];
        for (name, vals) in groups {
            for (k, v) in vals.iter().enumerate() {
                if !(v.is_finite() && *v > 0.0) {
                    return Err(Error::config(
                        format!("gains.{name}[{k}]"),
                        format!("must be finite and > 0, got {v}"),
                    ));
                }
            }
        }
        if !(self.max_tilt.is_finite() && self.max_tilt > 0.0 && self.max_tilt < 1.5) {
            return Err(Error::config("gains.max_tilt", "must be in (0, 1.5) rad"));
        }
        Ok(())
    }
}

/// One DOB channel: velocity filter, inner DOB loop (eqs. 18–21) and its state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DobChannel {
    /// Nominal inertia.
    pub mn: f64,
    /// DOB bandwidth g.
    pub g: f64,
    /// Velocity-filter cut-off g_v.
    pub gv: f64,
    filtered: f64,
    qdot_des: f64,
    qdot_hat: f64,
    /// The filter coefficient `1 − exp(−g_v·dt)` and the `[g_v, dt]` it belongs to: computed
    /// again only when either changes, so every call gets the same bits without its `exp`.
    alpha: f64,
    alpha_for: [f64; 2],
}

impl DobChannel {
    /// A channel at rest at `q` whose disturbance estimate starts at `tau_dis0`.
    pub fn new(mn: f64, g: f64, gv: f64, q: f64, tau_dis0: f64) -> Self {
        Self {
            mn,
            g,
            gv,
            filtered: q,
            qdot_des: tau_dis0 / (g * mn),
            qdot_hat: 0.0,
            // The coefficient of `[g_v, dt] = [0, 0]`, so that a fresh channel's cache is
            // already consistent (and compares equal to another fresh one).
            alpha: 0.0,
            alpha_for: [0.0; 2],
        }
    }

    /// Updates the velocity filter with the measurement `q` and returns `q̇̂`.
    #[inline]
    pub fn estimate_velocity(&mut self, q: f64, dt: f64) -> f64 {
        if self.alpha_for != [self.gv, dt] {
            self.alpha = 1.0 - math::exp(-self.gv * dt);
            self.alpha_for = [self.gv, dt];
        }
        let step = self.alpha * (q - self.filtered);
        self.filtered += step;
        self.qdot_hat = step / dt;
        self.qdot_hat
    }

    /// The last velocity estimate.
    #[inline]
    pub fn velocity(&self) -> f64 {
        self.qdot_hat
    }

    /// Inner loop for a desired acceleration: returns `(τ, τ_des, τ̂_dis)` and integrates
    /// `q̇_des`.
    #[inline]
    pub fn inner(&mut self, qdd_des: f64, dt: f64) -> (f64, f64, f64) {
        let tau_des = self.mn * qdd_des; // eq. (19)
        let tau_dis = self.g * self.mn * (self.qdot_des - self.qdot_hat); // eq. (21)
        self.qdot_des += qdd_des * dt;
        (tau_des + tau_dis, tau_des, tau_dis)
    }

    /// Current disturbance estimate `τ̂_dis` (before the next update).
    pub fn disturbance(&self) -> f64 {
        self.g * self.mn * (self.qdot_des - self.qdot_hat)
    }
}

/// Outer PD law, eq. (20).
#[inline]
pub fn outer_pd(kp: f64, kd: f64, e: f64, e_dot: f64, qdd_ref: f64) -> f64 {
    qdd_ref + kp * e + kd * e_dot
}

/// Everything one controller call produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DobOutput {
    /// Actuator inputs, within the actuator limits.
    pub inputs: Inputs,
    /// `τ_ζ = [F_X, F_Y, F_Z, τ_ψ, τ_1, τ_2]` before saturation.
    pub tau_zeta: [f64; 6],
    /// `[τ_θ, τ_φ]`.
    pub tau_sigma: [f64; 2],
    /// σ references `[θ_ref, φ_ref]` (eq. 17, after the tilt limit).
    pub sigma_ref: [f64; 2],
    /// The ζ desired accelerations used.
    pub qdd_des_zeta: [f64; 6],
    /// Whether the mixer had to modify the demand.
    pub rotor_saturated: bool,
    /// Whether each joint torque was clipped.
    pub joint_saturated: [bool; 2],
    /// Whether the tilt reference was limited.
    pub tilt_limited: bool,
}

/// The full DOB controller: ζ and σ loops, eq. (17) and the mixer.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DobController {
    /// Gains in use.
    pub gains: DobGains,
    zeta: [DobChannel; 6],
    sigma: [DobChannel; 2],
    psi_unwrapped: f64,
}

/// What one [`DobController`] call is asked for: its entry points' arguments.
#[derive(Clone, Copy)]
enum Demand<'a> {
    /// [`DobController::step`]: the ζ reference `(ζ_ref, ζ̇_ref, ζ̈_ref)`.
    Track(&'a ([f64; 6], [f64; 6], [f64; 6])),
    /// [`DobController::step_residual`]: the reference, the ζ residual and the σ one.
    Residual(
        &'a ([f64; 6], [f64; 6], [f64; 6]),
        &'a [f64; 6],
        Option<&'a [f64; 2]>,
    ),
    /// [`DobController::step_acceleration`]: the ζ desired accelerations.
    Acceleration(&'a [f64; 6]),
}

/// Gravity load `G(q)` in the paper's coordinates for the nominal model (used as the DOB's
/// hover value at reset).
pub fn gravity_load_paper(model: &Model, payload_kg: f64, q: &[f64; 8]) -> [f64; 8] {
    gravity_load_paper_with(model, payload_kg, q, &EulerTrig::of(q))
}

/// [`gravity_load_paper`] with the angles' trigonometry computed by the caller (bit for bit
/// the same load: one rotation serves the RNEA and the Jacobian).
#[inline]
pub fn gravity_load_paper_with(
    model: &Model,
    payload_kg: f64,
    q: &[f64; 8],
    trig: &EulerTrig,
) -> [f64; 8] {
    let r = trig.rot_zyx();
    let h = gravity_with(model, payload_kg, &arm_transforms(model, [q[6], q[7]]), &r);
    let g = paper_velocity_jacobian_with(&r, trig).transpose() * h;
    [g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7]]
}

impl DobController {
    /// A controller reset at the measured paper coordinates `q_meas`, its disturbance
    /// estimates starting at the gravity load of the model holding `payload_kg`.
    pub fn new(gains: DobGains, model: &Model, q_meas: &[f64; 8], payload_kg: f64) -> Result<Self> {
        gains.validate()?;
        if q_meas.iter().any(|v| !v.is_finite()) {
            return Err(Error::input("q_meas", "contains a non-finite value"));
        }
        let gl = gravity_load_paper(model, payload_kg, q_meas);
        let zeta = channels_at_rest(
            [&gains.mn_zeta, &gains.g_zeta, &gains.gv_zeta],
            ZETA_INDEX,
            q_meas,
            &gl,
        );
        let sigma = sigma_channels(&gains, q_meas, &gl);
        Ok(Self {
            gains,
            zeta,
            sigma,
            psi_unwrapped: q_meas[5],
        })
    }

    /// ζ of a measurement, with ψ unwrapped continuously from the previous call.
    fn measured_zeta(&mut self, q: &[f64; 8]) -> [f64; 6] {
        unwrapped_zeta(&mut self.psi_unwrapped, q)
    }

    /// Velocity estimates in the paper's order `[Ẋ, Ẏ, Ż, φ̇, θ̇, ψ̇, θ̇1, θ̇2]`.
    pub fn velocity_estimates(&self) -> [f64; 8] {
        paper_order_velocities(&self.zeta_velocity(), &self.sigma)
    }

    /// The ζ channels' disturbance estimates `τ̂_dis` (eq. 21; `[F_X, F_Y, F_Z, τ_ψ, τ_1, τ_2]`),
    /// those the next call starts from.
    pub fn zeta_disturbance(&self) -> [f64; 6] {
        self.zeta.map(|c| c.disturbance())
    }

    /// The current velocity estimates of ζ.
    pub fn zeta_velocity(&self) -> [f64; 6] {
        self.zeta.map(|c| c.velocity())
    }

    /// One call tracking the ζ reference `(ζ_ref, ζ̇_ref, ζ̈_ref)` from the measured paper
    /// coordinates, with the outer PD of eq. (20).
    pub fn step(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        dt: f64,
    ) -> DobOutput {
        self.call(model, q_meas, Demand::Track(zeta_ref), dt)
    }

    /// [`DobController::step`] with `residual` added to the outer PD's q̈_des before the
    /// inner loops (the `residual` action mode), and `sigma_residual` (`[φ̈, θ̈]`, rad/s²),
    /// if any, to the σ loop's after its PD.
    pub fn step_residual(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        residual: &[f64; 6],
        sigma_residual: Option<&[f64; 2]>,
        dt: f64,
    ) -> DobOutput {
        let demand = Demand::Residual(zeta_ref, residual, sigma_residual);
        self.call(model, q_meas, demand, dt)
    }

    /// One call from externally given ζ desired accelerations (the `dob` action mode).
    pub fn step_acceleration(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        qdd_des_zeta: &[f64; 6],
        dt: f64,
    ) -> DobOutput {
        self.call(model, q_meas, Demand::Acceleration(qdd_des_zeta), dt)
    }

    /// One call, in code compiled for AVX2 where the CPU has it ([`Self::call_avx2`]),
    /// otherwise for the baseline: the same IEEE operations either way (Rust never fuses a
    /// multiply-add), so the same bits.
    #[allow(unsafe_code)]
    #[inline]
    fn call(&mut self, model: &Model, q_meas: &[f64; 8], demand: Demand<'_>, dt: f64) -> DobOutput {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.call_avx2(model, q_meas, demand, dt) };
            }
        }
        self.call_with(model, q_meas, demand, &EulerTrig::of(q_meas), dt)
    }

    /// [`Self::call_with`] compiled for AVX2, the angles' three sines and cosines in one
    /// AVX2 pass ([`EulerTrig::of_avx2`]; in the baseline build they are scalar, 322 of the
    /// call's 1 208 instructions), with three-operand forms in place of the SSE2 register
    /// copies: 1.07–1.13× faster in criterion (docs/performance.md).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    fn call_avx2(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        demand: Demand<'_>,
        dt: f64,
    ) -> DobOutput {
        self.call_with(model, q_meas, demand, &EulerTrig::of_avx2(q_meas), dt)
    }

    /// The call of `demand`, `trig` being [`EulerTrig::of`]`(q_meas)`.
    #[inline(always)]
    fn call_with(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        demand: Demand<'_>,
        trig: &EulerTrig,
        dt: f64,
    ) -> DobOutput {
        match demand {
            Demand::Track(zeta_ref) => {
                let qdd = self.outer(q_meas, zeta_ref, dt);
                self.inner_loops(model, q_meas, trig, &qdd, None, dt)
            }
            Demand::Residual(zeta_ref, residual, sigma_residual) => {
                let mut qdd = self.outer(q_meas, zeta_ref, dt);
                for (q, r) in qdd.iter_mut().zip(residual) {
                    *q += r;
                }
                self.inner_loops(model, q_meas, trig, &qdd, sigma_residual, dt)
            }
            Demand::Acceleration(qdd_des_zeta) => {
                let zeta = self.measured_zeta(q_meas);
                for (ch, z) in self.zeta.iter_mut().zip(zeta) {
                    ch.estimate_velocity(z, dt);
                }
                self.inner_loops(model, q_meas, trig, qdd_des_zeta, None, dt)
            }
        }
    }

    /// The velocity estimates' update and the outer PD of eq. (20).
    #[inline]
    fn outer(
        &mut self,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        dt: f64,
    ) -> [f64; 6] {
        let zeta = self.measured_zeta(q_meas);
        let mut qdd = [0.0; 6];
        for k in 0..6 {
            let v = self.zeta[k].estimate_velocity(zeta[k], dt);
            qdd[k] = outer_pd(
                self.gains.kp_zeta[k],
                self.gains.kd_zeta[k],
                zeta_ref.0[k] - zeta[k],
                zeta_ref.1[k] - v,
                zeta_ref.2[k],
            );
        }
        qdd
    }

    /// The ζ loops' DOBs from `qdd_des`, then the σ loop (with `sigma_residual` added after
    /// its PD, if any) and the mixer.
    #[inline]
    fn inner_loops(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        trig: &EulerTrig,
        qdd_des: &[f64; 6],
        sigma_residual: Option<&[f64; 2]>,
        dt: f64,
    ) -> DobOutput {
        let mut tau_zeta = [0.0; 6];
        for ((tau, ch), qdd) in tau_zeta.iter_mut().zip(self.zeta.iter_mut()).zip(qdd_des) {
            *tau = ch.inner(*qdd, dt).0;
        }
        let mut out = sigma_loop_with(
            &self.gains,
            &mut self.sigma,
            model,
            q_meas,
            trig,
            &tau_zeta,
            sigma_residual,
            dt,
        );
        out.qdd_des_zeta = *qdd_des;
        out
    }
}

/// The σ channels `[θ, φ]` of `gains` at rest at `q_meas`, their disturbance estimates at the
/// gravity load `gl` (paper coordinates). Shared by the ζ controllers.
pub(crate) fn sigma_channels(
    gains: &DobGains,
    q_meas: &[f64; 8],
    gl: &[f64; 8],
) -> [DobChannel; 2] {
    channels_at_rest(
        [&gains.mn_sigma, &gains.g_sigma, &gains.gv_sigma],
        SIGMA_INDEX,
        q_meas,
        gl,
    )
}

/// `N` DOB channels with gains `[M_n, g, g_v]`, channel `k` on paper coordinate `idx[k]`, at
/// rest at `q_meas` with the disturbance estimate at the gravity load `gl`.
fn channels_at_rest<const N: usize>(
    [mn, g, gv]: [&[f64; N]; 3],
    idx: [usize; N],
    q_meas: &[f64; 8],
    gl: &[f64; 8],
) -> [DobChannel; N] {
    std::array::from_fn(|k| DobChannel::new(mn[k], g[k], gv[k], q_meas[idx[k]], gl[idx[k]]))
}

/// ζ of a measurement `q`, with ψ unwrapped continuously from `psi_unwrapped` (updated).
pub(crate) fn unwrapped_zeta(psi_unwrapped: &mut f64, q: &[f64; 8]) -> [f64; 6] {
    *psi_unwrapped += wrap_angle(q[5] - *psi_unwrapped);
    [q[0], q[1], q[2], *psi_unwrapped, q[6], q[7]]
}

/// ζ and σ velocity estimates in the paper's order `[Ẋ, Ẏ, Ż, φ̇, θ̇, ψ̇, θ̇1, θ̇2]`.
pub(crate) fn paper_order_velocities(zeta: &[f64; 6], sigma: &[DobChannel; 2]) -> [f64; 8] {
    [
        zeta[0],
        zeta[1],
        zeta[2],
        sigma[1].velocity(),
        sigma[0].velocity(),
        zeta[3],
        zeta[4],
        zeta[5],
    ]
}

/// Body torques `n_b = E(φ, θ)⁻ᵀ τ_η` of the generalised Euler torques `τ_η = [τ_φ, τ_θ, τ_ψ]`,
/// where `ω_b = E η̇` maps the Z-Y-X Euler rates to the body rates: the same power,
/// `n_b · ω_b = τ_η · η̇`.
pub fn body_torque(phi: f64, theta: f64, tau_euler: &Vector3<f64>) -> Vector3<f64> {
    body_torque_sc(math::sin_cos(phi), math::sin_cos(theta), tau_euler)
}

/// [`body_torque`] from `(sin φ, cos φ)` and `(sin θ, cos θ)` (so that a caller that has
/// them computes no trigonometry twice).
#[inline]
pub fn body_torque_sc(
    (sp, cp): (f64, f64),
    (st, ct): (f64, f64),
    tau_euler: &Vector3<f64>,
) -> Vector3<f64> {
    solve_et_unrolled([sp, cp, st, ct], tau_euler)
        .unwrap_or_else(|| solve_et_lu([sp, cp, st, ct], tau_euler))
}

/// `Eᵀ n = τ` by nalgebra's partially pivoted LU (the reference of [`solve_et_unrolled`]);
/// `τ` itself where `E` is singular.
fn solve_et_lu([sp, cp, st, ct]: [f64; 4], tau: &Vector3<f64>) -> Vector3<f64> {
    let e = Matrix3::new(1.0, 0.0, -st, 0.0, cp, sp * ct, 0.0, -sp, cp * ct);
    e.transpose().lu().solve(tau).unwrap_or(*tau)
}

/// [`solve_et_lu`] written out for this matrix: the same floating-point operations in the same
/// order — LU with partial pivoting (the first column's pivot is always its leading 1, the
/// second's `cφ` or `sφ cθ`, whichever is larger), then the unit-lower and upper triangular
/// solves, multiplications by the structural zeros included, so that even the signs of zeros
/// agree — without the generic code's loops and permutation bookkeeping. `None` for what it
/// does not cover (non-finite input, a zero pivot), where the caller takes the LU itself.
/// Bit for bit the LU's result (tested on random and edge-case inputs).
#[inline]
fn solve_et_unrolled([sp, cp, st, ct]: [f64; 4], tau: &Vector3<f64>) -> Option<Vector3<f64>> {
    let finite = [sp, cp, st, ct, tau.x, tau.y, tau.z]
        .iter()
        .all(|v| v.is_finite());
    // Column 0 of Eᵀ is (1, 0, −sθ): pivot 1 unless |sθ| > 1, which a sine never is.
    if !finite || st.abs() > 1.0 {
        return None;
    }
    // Eᵀ = [[1, 0, 0], [0, cφ, −sφ], [−sθ, sφ cθ, cφ cθ]].
    let (a01, a02) = (0.0f64, 0.0f64);
    let (a11, a12) = (cp, -sp);
    let (a21, a22) = (sp * ct, cp * ct);
    // Step 0 (pivot 1.0, its reciprocal 1.0): the multipliers and the trailing update.
    let inv0 = 1.0f64; // 1/1, exact
    let (l10, l20) = (0.0 * inv0, -st * inv0);
    let (a11, a12) = (-a01 * l10 + a11, -a02 * l10 + a12);
    let (a21, a22) = (-a01 * l20 + a21, -a02 * l20 + a22);
    let mut b = [tau.x, tau.y, tau.z];
    // Step 1: the pivot of (a11, a21), the first of equal magnitudes.
    let swap = a21.abs() > a11.abs();
    let (l1, l2, l21, u11, u12, u22);
    if swap {
        if a21 == 0.0 {
            return None;
        }
        l21 = a11 * (1.0 / a21);
        u22 = -a22 * l21 + a12;
        (u11, u12) = (a21, a22);
        // Rows 1 and 2 of the multipliers and of b trade places.
        (l1, l2) = (l20, l10);
        b.swap(1, 2);
    } else {
        if a11 == 0.0 {
            return None;
        }
        l21 = a21 * (1.0 / a11);
        u22 = -a12 * l21 + a22;
        (u11, u12) = (a11, a12);
        (l1, l2) = (l10, l20);
    }
    // Forward solve with the unit lower factor (`x += y` is `y + x` exactly: IEEE addition
    // commutes).
    let b0 = b[0] / 1.0;
    b[1] += -b0 * l1;
    b[2] += -b0 * l2;
    let b1 = b[1] / 1.0;
    b[2] += -b1 * l21;
    if u22 == 0.0 {
        return None;
    }
    // Back substitution with U = [[1, 0, 0], [0, u11, u12], [0, 0, u22]].
    let x2 = b[2] / u22;
    b[0] += -x2 * 0.0;
    b[1] += -x2 * u12;
    let x1 = b[1] / u11;
    b[0] += -x1 * 0.0;
    let x0 = b[0] / 1.0;
    Some(Vector3::new(x0, x1, x2))
}

/// The σ stages shared by the ζ controllers (DOB and FMRLC): eq. (17) σ references from
/// `τ_ζ`, the σ DOB loop (gains `kp_sigma`, `kd_sigma` and the σ channels), thrust and body
/// torques, the mixer and the joint-torque limits. `qdd_des_zeta` is left zero. `trig` is
/// [`EulerTrig::of`]`(q_meas)`.
#[inline]
pub fn sigma_loop_and_mix(
    gains: &DobGains,
    sigma: &mut [DobChannel; 2],
    model: &Model,
    q_meas: &[f64; 8],
    trig: &EulerTrig,
    tau_zeta: &[f64; 6],
    dt: f64,
) -> DobOutput {
    sigma_loop_with(gains, sigma, model, q_meas, trig, tau_zeta, None, dt)
}

/// [`sigma_loop_and_mix`] with `sigma_residual` (`[φ̈, θ̈]`, rad/s²), if any, added to the σ
/// loop's desired accelerations after its PD (the `residual` mode's attitude channels).
#[allow(clippy::too_many_arguments)]
#[inline]
fn sigma_loop_with(
    gains: &DobGains,
    sigma: &mut [DobChannel; 2],
    model: &Model,
    q_meas: &[f64; 8],
    trig: &EulerTrig,
    tau_zeta: &[f64; 6],
    sigma_residual: Option<&[f64; 2]>,
    dt: f64,
) -> DobOutput {
    let tau_zeta = *tau_zeta;
    // Eq. (17): σ_ref = (1/F_Z) [[cψ, sψ], [sψ, −cψ]] [F_X, F_Y].
    let (sps, cps) = trig.psi;
    let fz = tau_zeta[2].max(1e-3);
    let mut sigma_ref = [
        (cps * tau_zeta[0] + sps * tau_zeta[1]) / fz,
        (sps * tau_zeta[0] - cps * tau_zeta[1]) / fz,
    ];
    // The tilt limit. `hypot` is within an ulp of the true length and the sum of squares
    // within a few, so a sum of squares below 0.99·max² proves the limit inactive without the
    // (slow) `hypot` call; otherwise the test is the exact one it always was.
    let r2 = sigma_ref[0] * sigma_ref[0] + sigma_ref[1] * sigma_ref[1];
    let mut tilt_limited = false;
    if r2.is_nan() || r2 >= 0.99 * gains.max_tilt * gains.max_tilt {
        let tilt = math::hypot(sigma_ref[0], sigma_ref[1]);
        tilt_limited = tilt > gains.max_tilt;
        if tilt_limited {
            let s = gains.max_tilt / tilt;
            sigma_ref = sigma_ref.map(|v| v * s);
        }
    }
    // σ loop, σ = [θ, φ].
    let sigma_meas = [q_meas[4], q_meas[3]];
    let mut tau_sigma = [0.0; 2];
    for k in 0..2 {
        let v = sigma[k].estimate_velocity(sigma_meas[k], dt);
        let mut qdd = outer_pd(
            gains.kp_sigma[k],
            gains.kd_sigma[k],
            sigma_ref[k] - sigma_meas[k],
            -v,
            0.0,
        );
        if let Some(r) = sigma_residual {
            // σ = [θ, φ], the correction [φ̈, θ̈].
            qdd += r[1 - k];
        }
        tau_sigma[k] = sigma[k].inner(qdd, dt).0;
    }
    // Thrust and body torques.
    let (sc_phi, sc_theta) = (trig.phi, trig.theta);
    let thrust = tau_zeta[2] / (sc_phi.1 * sc_theta.1).max(0.2);
    let n_b = body_torque_sc(
        sc_phi,
        sc_theta,
        &Vector3::new(tau_sigma[1], tau_sigma[0], tau_zeta[3]),
    );
    let mixed = mix(model, thrust, &n_b);
    let lim = model.config.joints.torque_limit;
    let joint = [tau_zeta[4], tau_zeta[5]].map(|t| {
        if t.is_finite() {
            t.clamp(-lim, lim)
        } else {
            0.0
        }
    });
    DobOutput {
        inputs: Inputs {
            rotor: mixed.rotor,
            joint,
        },
        tau_zeta,
        tau_sigma,
        sigma_ref,
        qdd_des_zeta: [0.0; 6],
        rotor_saturated: mixed.saturated,
        joint_saturated: [
            tau_zeta[4].abs() > lim || !tau_zeta[4].is_finite(),
            tau_zeta[5].abs() > lim || !tau_zeta[5].is_finite(),
        ],
        tilt_limited,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::rot_zyx;
    use crate::rng::Rng;

    #[test]
    fn the_velocity_filter_is_exact_on_steps_and_unbiased_on_ramps() {
        let (gv, dt) = (20.0, 1e-3);
        // A unit step: the filtered signal follows 1 − e^(−g_v t) exactly (ZOH input).
        let mut ch = DobChannel::new(1.0, 1.0, gv, 0.0, 0.0);
        let mut filtered = 0.0;
        for k in 1..=200 {
            filtered += ch.estimate_velocity(1.0, dt) * dt;
            let want = 1.0 - math::exp(-gv * f64::from(k) * dt);
            assert!(
                (filtered - want).abs() < 1e-12,
                "step {k}: {filtered} vs {want}"
            );
        }
        // A ramp of slope 0.7: the estimate converges to 0.7 with no lag bias.
        let mut ch = DobChannel::new(1.0, 1.0, gv, 0.3, 0.0);
        let mut v = 0.0;
        for k in 1..=2000 {
            v = ch.estimate_velocity(0.3 + 0.7 * f64::from(k) * dt, dt);
        }
        assert!((v - 0.7).abs() < 1e-9, "{v}");
    }

    /// Eq. (21) in closed form, `τ̂ = g·M_n·(q̇_des − q̇̂)`, is eq. (16), `τ̂ = (g/s)(τ_des − M_n q̈)`:
    /// the estimate moves by the integral of `g·(τ_des − M_n·q̈̂)`.
    #[test]
    fn the_disturbance_estimate_integrates_eq_16() {
        let (mn, g, gv, dt) = (1.3, 3.0, 20.0, 1e-3);
        let tau0 = 12.7;
        let mut ch = DobChannel::new(mn, g, gv, 0.0, tau0);
        assert!((ch.disturbance() - tau0).abs() < 1e-12);
        let mut rng = Rng::new(3, 1);
        let (mut integral, mut v_prev, mut q) = (0.0, 0.0, 0.0);
        for _ in 0..3000 {
            q += rng.uniform_in(-1e-3, 2e-3);
            let v = ch.estimate_velocity(q, dt);
            // τ̂ at this call, then the integrator advances with the demanded acceleration.
            let before = ch.disturbance();
            let qdd_des = rng.uniform_in(-2.0, 2.0);
            let (tau, tau_des, tau_dis) = ch.inner(qdd_des, dt);
            assert_eq!(tau_dis.to_bits(), before.to_bits());
            assert!((tau - tau_des - tau_dis).abs() < 1e-12);
            integral -= g * mn * (v - v_prev); // −g M_n ∫ q̈̂ dt
            v_prev = v;
            let expect = tau0 + integral;
            assert!((tau_dis - expect).abs() < 1e-9, "{tau_dis} vs {expect}");
            integral += g * tau_des * dt; // + g ∫ τ_des dt (after this call)
        }
    }

    /// Every float of an output, as bits (so that −0 and NaN payloads count).
    fn output_bits(o: &DobOutput) -> Vec<u64> {
        let floats = o
            .inputs
            .rotor
            .iter()
            .chain(&o.inputs.joint)
            .chain(&o.tau_zeta);
        let floats = floats
            .chain(&o.tau_sigma)
            .chain(&o.sigma_ref)
            .chain(&o.qdd_des_zeta);
        let flags = [
            o.rotor_saturated,
            o.tilt_limited,
            o.joint_saturated[0],
            o.joint_saturated[1],
        ];
        floats
            .map(|v| v.to_bits())
            .chain(flags.map(u64::from))
            .collect()
    }

    /// The build a CPU without AVX2 runs (`call_with` and the baseline `EulerTrig::of`) gives
    /// the dispatched call's bits (AVX2 on this CPU, if it has it) through every entry point:
    /// the controller flying the plant along quintics (mostly unsaturated), its measurement
    /// knocked by up to a metre or radian every 1000 calls (the mixer and the tilt limit
    /// saturate until it recovers) and, when the plant diverges, the sim and the
    /// controller's twin started again.
    #[test]
    fn the_baseline_build_is_the_dispatched_one_bit_for_bit() {
        use crate::control::ZetaTrajectory;
        use crate::dynamics::{State, Wrench};
        use crate::sim::{Sim, SimConfig};
        use nalgebra::Vector3;

        let model = Model::qms();
        let rest = State::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.0, [1.3, 0.2]);
        let config = SimConfig::default();
        let mut sim = Sim::new(std::sync::Arc::new(Model::qms()), config, rest).unwrap();
        let start = |q: &[f64; 8]| DobController::new(DobGains::tuned(), &model, q, 0.0).unwrap();
        let mut dispatched = start(&sim.state().q_paper());
        let mut baseline = dispatched.clone();
        let mut rng = Rng::new(31, 2);
        let (mut saturated, mut tilted, mut restarts) = (0, 0, 0);
        let mut traj = ZetaTrajectory::new([0.0, 0.0, 1.0, 0.0, 1.3, 0.2], [0.0; 6], 0.0, 1.0);
        for k in 0..30_000 {
            let t = f64::from(k) * 1e-3;
            if k % 2000 == 0 {
                let to = std::array::from_fn(|i| {
                    [0.0, 0.0, 1.0, 0.0, 1.3, 0.2][i] + rng.uniform_in(-0.5, 0.5)
                });
                traj = ZetaTrajectory::new(traj.eval(t).0, to, t, 1.5);
            }
            let mut q = sim.state().q_paper();
            if k % 1000 == 500 {
                for v in &mut q {
                    *v += rng.uniform_in(-1.0, 1.0);
                }
            }
            let reference = traj.eval(t);
            let residual: [f64; 6] = std::array::from_fn(|_| rng.uniform_in(-0.5, 0.5));
            let sigma_residual = [rng.uniform_in(-0.5, 0.5), rng.uniform_in(-0.5, 0.5)];
            let demand = match k % 4 {
                0 => Demand::Track(&reference),
                1 => Demand::Residual(&reference, &residual, None),
                2 => Demand::Residual(&reference, &residual, Some(&sigma_residual)),
                _ => Demand::Acceleration(&reference.2),
            };
            let want = baseline.call_with(&model, &q, demand, &EulerTrig::of(&q), 1e-3);
            let got = dispatched.call(&model, &q, demand, 1e-3);
            assert_eq!(output_bits(&got), output_bits(&want), "call {k} at {q:?}");
            saturated += usize::from(got.rotor_saturated);
            tilted += usize::from(got.tilt_limited);
            if sim.step(&got.inputs, &Wrench::default()).is_err() {
                sim.reset(rest, t).unwrap();
                dispatched = start(&sim.state().q_paper());
                baseline = dispatched.clone();
                restarts += 1;
            }
        }
        assert_eq!(dispatched, baseline);
        // The mixer's and the tilt limit's branches were taken, and not on every call.
        assert!(
            saturated > 20 && saturated < 20_000,
            "{saturated} saturated"
        );
        assert!(tilted > 20 && tilted < 20_000, "{tilted} tilt-limited");
        assert!(restarts < 10, "{restarts} restarts");
    }

    /// Eq. (17) is the small-angle inverse of the thrust direction: tilting to σ_ref makes
    /// the thrust `F_Z / (cos φ cos θ)` push with (F_X, F_Y) horizontally, for any yaw.
    #[test]
    fn eq_17_tilts_the_thrust_towards_the_demanded_force() {
        let gains = DobGains::tuned();
        let model = Model::qms();
        let mut rng = Rng::new(5, 5);
        for _ in 0..100 {
            let psi = rng.uniform_in(-3.1, 3.1);
            let (fx, fy, fz) = (rng.uniform_in(-0.3, 0.3), rng.uniform_in(-0.3, 0.3), 11.8);
            let mut q = [0.0; 8];
            q[5] = psi;
            let mut sigma = sigma_channels(&gains, &q, &[0.0; 8]);
            let out = sigma_loop_and_mix(
                &gains,
                &mut sigma,
                &model,
                &q,
                &EulerTrig::of(&q),
                &[fx, fy, fz, 0.0, 0.0, 0.0],
                1e-3,
            );
            let [theta, phi] = out.sigma_ref;
            let thrust_dir = rot_zyx(phi, theta, psi) * Vector3::z();
            let f = thrust_dir * fz / (math::cos(phi) * math::cos(theta));
            // Second order in the tilt (≤ 0.026 rad here): within 0.1 % of |F_Z|.
            assert!(
                (f.x - fx).abs() < 1e-3 * fz && (f.y - fy).abs() < 1e-3 * fz,
                "{f:?} vs ({fx}, {fy}) at ψ = {psi}"
            );
        }
    }

    /// The written-out solve of `Eᵀ n = τ` is the LU's, bit for bit: random attitudes over
    /// the whole sphere (both pivot choices), random and special torques (zeros of both signs,
    /// tiny and huge values), and the edges where it hands over to the LU.
    #[test]
    fn the_unrolled_euler_solve_is_the_lu_bit_for_bit() {
        let mut rng = Rng::new(21, 4);
        let special = [0.0, -0.0, 1e-300, -1e-300, 1e300, 3.5, -2.25];
        let mut swapped = 0;
        for k in 0..400_000 {
            let (phi, theta) = (rng.uniform_in(-3.2, 3.2), rng.uniform_in(-1.6, 1.6));
            let pick = |rng: &mut Rng, j: usize| {
                if (k + j) % 5 == 0 {
                    special[(k / 5 + j) % special.len()]
                } else {
                    rng.uniform_in(-2.0, 2.0)
                }
            };
            let tau = Vector3::new(pick(&mut rng, 0), pick(&mut rng, 1), pick(&mut rng, 2));
            let (sp, cp) = math::sin_cos(phi);
            let (st, ct) = math::sin_cos(theta);
            swapped += usize::from((sp * ct).abs() > cp.abs());
            let want = solve_et_lu([sp, cp, st, ct], &tau);
            let got = body_torque_sc((sp, cp), (st, ct), &tau);
            for i in 0..3 {
                assert_eq!(
                    got[i].to_bits(),
                    want[i].to_bits(),
                    "φ {phi}, θ {theta}, τ {tau:?}: {got:?} vs {want:?}"
                );
            }
        }
        assert!(swapped > 50_000, "{swapped} with the second pivot");
        // Singular and non-finite inputs: the LU's own answer.
        for [sp, cp, st, ct] in [
            [1.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 1.0, 0.0],
            [f64::NAN, 1.0, 0.0, 1.0],
            [0.0, 1.0, f64::INFINITY, 1.0],
        ] {
            let tau = Vector3::new(0.3, -0.2, 0.1);
            let (got, want) = (
                body_torque_sc((sp, cp), (st, ct), &tau),
                solve_et_lu([sp, cp, st, ct], &tau),
            );
            for i in 0..3 {
                assert_eq!(got[i].to_bits(), want[i].to_bits(), "{got:?} vs {want:?}");
            }
        }
    }

    /// The body torques carry the power of the generalised Euler torques.
    #[test]
    fn body_torques_conserve_the_euler_torques_power() {
        let mut rng = Rng::new(8, 2);
        for _ in 0..200 {
            let (phi, theta) = (rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.2, 1.2));
            let tau = Vector3::new(
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
            );
            let eta_dot = Vector3::new(
                rng.uniform_in(-2.0, 2.0),
                rng.uniform_in(-2.0, 2.0),
                rng.uniform_in(-2.0, 2.0),
            );
            // ω_b of Z-Y-X Euler rates, written out.
            let (sp, cp) = math::sin_cos(phi);
            let (st, ct) = math::sin_cos(theta);
            let omega = Vector3::new(
                eta_dot.x - eta_dot.z * st,
                eta_dot.y * cp + eta_dot.z * sp * ct,
                -eta_dot.y * sp + eta_dot.z * cp * ct,
            );
            let n_b = body_torque(phi, theta, &tau);
            assert!((n_b.dot(&omega) - tau.dot(&eta_dot)).abs() < 1e-12);
        }
    }
}
