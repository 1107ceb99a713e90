//! Fuzzy model reference learning control (FMRLC), the paper's comparison controller
//! (its ref. [17]), in the canonical form of Layne & Passino ("Fuzzy model reference learning
//! control for cargo ship steering", IEEE Control Systems 1993), one per ζ channel
//! `[X, Y, Z, ψ, θ1, θ2]`.
//!
//! Per channel, at every controller call (period T):
//! - **fuzzy controller**: inputs `e = r − y` and `ė = ṙ − ŷ̇`, normalised by `g_e`, `g_c`;
//!   `n` uniformly spaced triangular membership functions on [−1, 1] per input (the outer
//!   ones saturate), product inference, centre-average defuzzification over the `n × n` rule
//!   output centres `c_ij`, output `u = g_u · Σ μ_i(e) μ_j(ė) c_ij`;
//! - **reference model**: the critically damped second-order model
//!   `ÿ_m = r̈ + 2ω_m (ṙ − ẏ_m) + ω_m² (r − y_m)` for the desired closed-loop behaviour;
//! - **fuzzy inverse model** (fixed): inputs `y_e = y_m − y` and `ẏ_e = ẏ_m − ŷ̇`, normalised by
//!   `g_ye`, `g_yc`, the same kind of rule base with centres `clamp(Y_i + Ẏ_j, −1, 1)`, output
//!   `p = g_p · (…)`: the change of the normalised controller output that would have removed
//!   the model-following error;
//! - **knowledge-base modifier**: every rule that was on at the previous call (`μ_i μ_j > 0`)
//!   has its output centre shifted by `p`, `c_ij ← clamp(c_ij + p, −1, 1)`.
//!
//! The rule base starts as the PD surface `c_ij = clamp(a E_i + b Ė_j, −1, 1)` with
//! `a = K_P/(g_u g_e)`, `b = K_D/(g_u g_c)` (the `tuned` DOB outer gains), so the untrained
//! controller is a saturated PD; learning then reshapes it. The channel's generalised force
//! is `τ = M_n (r̈ + u) + G_n(q)`: nominal inertia and the nominal gravity load of the
//! empty-handed plant as feed-forward, and nothing else. A payload is an unmodelled change that
//! only the learning mechanism can absorb.
//!
//! Velocities come from the same low-pass differentiator as the DOB's (`g_v`), and the
//! attitude (σ) loop, eq. (17) and the mixer are the DOB controller's
//! ([`sigma_loop_and_mix`]), so a DOB-vs-FMRLC comparison differs only in the ζ controller.

use serde::{Deserialize, Serialize};

use super::dob::{
    DobChannel, DobGains, DobOutput, gravity_load_paper, gravity_load_paper_with,
    paper_order_velocities, sigma_channels, sigma_loop_and_mix, unwrapped_zeta,
};
use crate::error::{Error, Result};
use crate::kinematics::{EulerTrig, ZETA_INDEX, wrap_angle};
use crate::model::Model;

/// Largest number of membership functions per input.
pub const MAX_SETS: usize = 15;

/// FMRLC design parameters. Arrays are per ζ channel `[X, Y, Z, ψ, θ1, θ2]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmrlcGains {
    /// Membership functions per input (odd, 3..=15).
    pub sets: usize,
    /// Error range `1/g_e` (m or rad): the error at which the outer set saturates.
    pub e_range: [f64; 6],
    /// Error-rate range `1/g_c` (m/s or rad/s).
    pub edot_range: [f64; 6],
    /// Output gain `g_u` (m/s² or rad/s²).
    pub gu: [f64; 6],
    /// Reference-model bandwidth ω_m (rad/s).
    pub omega_m: [f64; 6],
    /// Inverse-model error range `1/g_ye`.
    pub ye_range: [f64; 6],
    /// Inverse-model error-rate range `1/g_yc`.
    pub yedot_range: [f64; 6],
    /// Learning gain `g_p`: the largest centre shift per call (normalised units); 0 turns
    /// learning off (a fixed fuzzy PD).
    pub gp: [f64; 6],
    /// Initial PD surface: `K_P` per channel.
    pub kp: [f64; 6],
    /// Initial PD surface: `K_D` per channel.
    pub kd: [f64; 6],
    /// Nominal inertia `M_n` per channel.
    pub mn: [f64; 6],
    /// Velocity-filter cut-offs `g_v` per channel (as the DOB's).
    pub gv: [f64; 6],
    /// The σ loop (attitude) and tilt limit, taken from these DOB gains.
    pub sigma: DobGains,
}

impl FmrlcGains {
    /// Design for the `qms` plant at a 1 kHz controller rate: the initial rule base is the
    /// `tuned` DOB's outer PD, the reference model is about as fast as that closed loop.
    pub fn qms() -> Self {
        let dob = DobGains::tuned();
        Self {
            sets: 11,
            e_range: [2.0, 2.0, 0.3, 0.6, 0.6, 0.6],
            edot_range: [1.0, 1.0, 1.0, 1.5, 4.0, 4.0],
            gu: [5.0, 5.0, 8.0, 3.0, 150.0, 180.0],
            omega_m: [1.5, 1.5, 4.0, 1.5, 14.0, 16.0],
            ye_range: [0.05, 0.05, 0.05, 0.1, 0.1, 0.1],
            yedot_range: [0.2, 0.2, 0.2, 0.4, 1.0, 1.0],
            gp: [2e-4, 2e-4, 2e-3, 2e-4, 5e-3, 5e-3],
            kp: dob.kp_zeta,
            kd: dob.kd_zeta,
            mn: dob.mn_zeta,
            gv: dob.gv_zeta,
            sigma: dob,
        }
    }

    /// Loads parameters from a TOML file and validates them.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let s =
            std::fs::read_to_string(path).map_err(|e| Error::io(path.display().to_string(), e))?;
        let g: Self = toml::from_str(&s).map_err(|e| Error::Parse(e.to_string()))?;
        g.validate()?;
        Ok(g)
    }

    /// Checks every parameter (the dotted name of the first bad one is in the error).
    pub fn validate(&self) -> Result<()> {
        if !(3..=MAX_SETS).contains(&self.sets) || self.sets % 2 == 0 {
            return Err(Error::config(
                "fmrlc.sets",
                format!("must be odd and in 3..={MAX_SETS}, got {}", self.sets),
            ));
        }
        let groups: [(&str, &[f64; 6]); 10] = [
            ("e_range", &self.e_range),
            ("edot_range", &self.edot_range),
            ("gu", &self.gu),
            ("omega_m", &self.omega_m),
            ("ye_range", &self.ye_range),
            ("yedot_range", &self.yedot_range),
            ("kp", &self.kp),
            ("kd", &self.kd),
            ("mn", &self.mn),
            ("gv", &self.gv),
        ];
        for (name, vals) in groups {
            for (k, v) in vals.iter().enumerate() {
                if !(v.is_finite() && *v > 0.0) {
                    return Err(Error::config(
                        format!("fmrlc.{name}[{k}]"),
                        format!("must be finite and > 0, got {v}"),
                    ));
                }
            }
        }
        for (k, v) in self.gp.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(Error::config(
                    format!("fmrlc.gp[{k}]"),
                    format!("must be finite and >= 0 (0: no learning), got {v}"),
                ));
            }
        }
        self.sigma.validate()
    }
}

impl Default for FmrlcGains {
    fn default() -> Self {
        Self::qms()
    }
}

/// Centre of set `i` of `n`.
#[inline]
fn centre(i: usize, n: usize) -> f64 {
    -1.0 + 2.0 * i as f64 / (n - 1) as f64
}

/// The `n` uniform triangular sets on [−1, 1] (saturated ends): their width and centres,
/// computed once per controller call for all six channels (the divisions out of every rule
/// evaluation).
#[derive(Debug, Clone, Copy)]
struct Sets {
    n: usize,
    /// `(n − 1)` as f64 and the set width `2/(n − 1)`.
    last: f64,
    w: f64,
    centre: [f64; MAX_SETS],
}

impl Sets {
    #[inline]
    fn new(n: usize) -> Self {
        let mut centre = [0.0; MAX_SETS];
        for (i, c) in centre.iter_mut().enumerate().take(n) {
            *c = self::centre(i, n);
        }
        Self {
            n,
            last: (n - 1) as f64,
            w: 2.0 / (n - 1) as f64,
            centre,
        }
    }

    /// Memberships of `x ∈ ℝ`: the index of the left active set and its membership (the
    /// right one has `1 − μ`).
    #[inline]
    fn fuzzify(&self, x: f64) -> (usize, f64) {
        let pos = ((x.clamp(-1.0, 1.0) + 1.0) / self.w).min(self.last);
        // `pos ≥ 0`, where truncation is `floor` (which baseline x86-64 calls out of line).
        let i = (pos as usize).min(self.n - 2);
        (i, 1.0 - (pos - i as f64))
    }
}

/// The four rules `(i, j, weight)` on for the memberships `(i, μ_i)`, `(j, μ_j)` of two inputs
/// (error set i, error-rate set j).
#[inline]
fn rule_weights((i, mi): (usize, f64), (j, mj): (usize, f64)) -> [(usize, usize, f64); 4] {
    [
        (i, j, mi * mj),
        (i, j + 1, mi * (1.0 - mj)),
        (i + 1, j, (1.0 - mi) * mj),
        (i + 1, j + 1, (1.0 - mi) * (1.0 - mj)),
    ]
}

/// [`rule_weights`] as `(index into the n × n rule base, weight)`.
#[inline]
fn rules_of(x: (usize, f64), y: (usize, f64), n: usize) -> [(usize, f64); 4] {
    rule_weights(x, y).map(|(i, j, mu)| (i * n + j, mu))
}

/// One FMRLC channel (see the module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FmrlcChannel {
    n: usize,
    #[serde(with = "serde_big_array::BigArray")]
    centres: [f64; MAX_SETS * MAX_SETS],
    ge: f64,
    gc: f64,
    gu: f64,
    gye: f64,
    gyc: f64,
    gp: f64,
    omega_m: f64,
    mn: f64,
    y_m: f64,
    ydot_m: f64,
    prev_rules: Option<[(usize, f64); 4]>,
    filter: DobChannel,
}

impl FmrlcChannel {
    /// Channel `k` of `gains`, at rest at `y` (reference model started there).
    pub fn new(gains: &FmrlcGains, k: usize, y: f64) -> Self {
        let n = gains.sets;
        let (ge, gc, gu) = (
            1.0 / gains.e_range[k],
            1.0 / gains.edot_range[k],
            gains.gu[k],
        );
        let a = gains.kp[k] / (gu * ge);
        let b = gains.kd[k] / (gu * gc);
        let mut centres = [0.0; MAX_SETS * MAX_SETS];
        for i in 0..n {
            for j in 0..n {
                centres[i * n + j] = (a * centre(i, n) + b * centre(j, n)).clamp(-1.0, 1.0);
            }
        }
        Self {
            n,
            centres,
            ge,
            gc,
            gu,
            gye: 1.0 / gains.ye_range[k],
            gyc: 1.0 / gains.yedot_range[k],
            gp: gains.gp[k],
            omega_m: gains.omega_m[k],
            mn: gains.mn[k],
            y_m: y,
            ydot_m: 0.0,
            prev_rules: None,
            // Only the velocity filter of a DOB channel is used.
            filter: DobChannel::new(gains.mn[k], 1.0, gains.gv[k], y, 0.0),
        }
    }

    /// The rule output centres (row i: error set, column j: error-rate set).
    pub fn centres(&self) -> &[f64] {
        &self.centres[..self.n * self.n]
    }

    /// The velocity estimate.
    pub fn velocity(&self) -> f64 {
        self.filter.velocity()
    }

    /// One call: reference `(r, ṙ, r̈)`, measurement `y` (the error `e` is passed separately
    /// so the yaw channel can wrap it). Returns the acceleration command `r̈ + u`.
    pub fn step(&mut self, r: [f64; 3], y: f64, e: f64, dt: f64) -> f64 {
        self.step_with(&Sets::new(self.n), r, y, e, dt)
    }

    /// [`FmrlcChannel::step`] with the sets computed by the caller.
    #[inline]
    fn step_with(&mut self, sets: &Sets, r: [f64; 3], y: f64, e: f64, dt: f64) -> f64 {
        debug_assert_eq!(sets.n, self.n);
        let v = self.filter.estimate_velocity(y, dt);
        // Reference model (semi-implicit Euler).
        let w = self.omega_m;
        let em = r[0] - self.y_m;
        let ydd_m = r[2] + 2.0 * w * (r[1] - self.ydot_m) + w * w * em;
        self.ydot_m += ydd_m * dt;
        self.y_m += self.ydot_m * dt;
        // Learning from the model-following error of the previous action.
        if let Some(rules) = self.prev_rules {
            let ye = (self.y_m - y) * self.gye;
            let yce = (self.ydot_m - v) * self.gyc;
            let c = &sets.centre;
            let mut p = 0.0;
            for (a, b, mu) in rule_weights(sets.fuzzify(ye), sets.fuzzify(yce)) {
                p += mu * (c[a] + c[b]).clamp(-1.0, 1.0);
            }
            let p = self.gp * p;
            for (idx, mu) in rules {
                if mu > 0.0 {
                    self.centres[idx] = (self.centres[idx] + p).clamp(-1.0, 1.0);
                }
            }
        }
        // Fuzzy controller.
        let rules = rules_of(
            sets.fuzzify(e * self.ge),
            sets.fuzzify((r[1] - v) * self.gc),
            self.n,
        );
        let u: f64 = rules.iter().map(|&(idx, mu)| mu * self.centres[idx]).sum();
        self.prev_rules = Some(rules);
        r[2] + self.gu * u
    }
}

/// The FMRLC controller: six ζ channels, then the DOB's σ loop and mixer.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FmrlcController {
    /// Gains in use.
    pub gains: FmrlcGains,
    zeta: [FmrlcChannel; 6],
    sigma: [DobChannel; 2],
    psi_unwrapped: f64,
}

impl FmrlcController {
    /// A controller reset at the measured paper coordinates `q_meas`; the σ disturbance
    /// estimates start at the gravity load of the empty-handed model.
    pub fn new(gains: FmrlcGains, model: &Model, q_meas: &[f64; 8]) -> Result<Self> {
        gains.validate()?;
        if q_meas.iter().any(|v| !v.is_finite()) {
            return Err(Error::input("q_meas", "contains a non-finite value"));
        }
        let zeta = std::array::from_fn(|k| FmrlcChannel::new(&gains, k, q_meas[ZETA_INDEX[k]]));
        let gl = gravity_load_paper(model, 0.0, q_meas);
        let sigma = sigma_channels(&gains.sigma, q_meas, &gl);
        Ok(Self {
            gains,
            zeta,
            sigma,
            psi_unwrapped: q_meas[5],
        })
    }

    /// The channels (for inspecting the learned rule bases).
    pub fn channels(&self) -> &[FmrlcChannel; 6] {
        &self.zeta
    }

    /// Velocity estimates in the paper's order `[Ẋ, Ẏ, Ż, φ̇, θ̇, ψ̇, θ̇1, θ̇2]`.
    pub fn velocity_estimates(&self) -> [f64; 8] {
        paper_order_velocities(&self.zeta_velocity(), &self.sigma)
    }

    /// The current velocity estimates of ζ.
    pub fn zeta_velocity(&self) -> [f64; 6] {
        std::array::from_fn(|k| self.zeta[k].velocity())
    }

    /// One call tracking the ζ reference `(ζ_ref, ζ̇_ref, ζ̈_ref)` from the measured paper
    /// coordinates.
    pub fn step(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        dt: f64,
    ) -> DobOutput {
        let zeta = unwrapped_zeta(&mut self.psi_unwrapped, q_meas);
        // One set of sines and cosines for the gravity load, eq. (17) and the body torques.
        let trig = EulerTrig::of(q_meas);
        let gl = gravity_load_paper_with(model, 0.0, q_meas, &trig);
        let mut qdd = [0.0; 6];
        let mut tau_zeta = [0.0; 6];
        let sets = Sets::new(self.gains.sets);
        for k in 0..6 {
            let r = [zeta_ref.0[k], zeta_ref.1[k], zeta_ref.2[k]];
            let mut e = r[0] - zeta[k];
            if k == 3 {
                e = wrap_angle(e);
            }
            qdd[k] = self.zeta[k].step_with(&sets, r, zeta[k], e, dt);
            tau_zeta[k] = self.zeta[k].mn * qdd[k] + gl[ZETA_INDEX[k]];
        }
        let mut out = sigma_loop_and_mix(
            &self.gains.sigma,
            &mut self.sigma,
            model,
            q_meas,
            &trig,
            &tau_zeta,
            dt,
        );
        out.qdd_des_zeta = qdd;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four rules `(index, weight)` on for normalised inputs `(x, y)`.
    fn active_rules(x: f64, y: f64, n: usize) -> [(usize, f64); 4] {
        let sets = Sets::new(n);
        rules_of(sets.fuzzify(x), sets.fuzzify(y), n)
    }

    #[test]
    fn memberships_partition_unity_and_saturate() {
        for n in [3usize, 7, 11] {
            for k in 0..=400 {
                let x = -2.0 + 4.0 * k as f64 / 400.0;
                let rules = active_rules(x, -0.3 * x, n);
                let total: f64 = rules.iter().map(|r| r.1).sum();
                assert!((total - 1.0).abs() < 1e-12, "n={n} x={x}");
                assert!(rules.iter().all(|r| r.0 < n * n && r.1 >= -1e-15));
            }
            // At a set centre only that set is on.
            let (i, mu) = Sets::new(n).fuzzify(centre(1, n));
            assert!((i == 1 && (mu - 1.0).abs() < 1e-12) || (i == 0 && mu.abs() < 1e-12));
        }
    }

    #[test]
    fn untrained_rule_base_is_the_pd_law_inside_its_range() {
        let g = FmrlcGains::qms();
        for k in 0..6 {
            let mut ch = FmrlcChannel::new(&g, k, 0.0);
            ch.gp = 0.0; // no learning
            // Settle the velocity filter at zero, then a small static error.
            let e = 0.05 * g.e_range[k];
            let a = ch.step([e, 0.0, 0.0], 0.0, e, 1e-3);
            let pd = g.kp[k] * e;
            assert!(
                (a - pd).abs() < 1e-9 * pd.abs().max(1.0),
                "channel {k}: {a} vs {pd}"
            );
        }
    }

    #[test]
    fn learning_removes_a_constant_disturbance_on_a_double_integrator() {
        // y'' = a − d: the fixed PD rule base leaves the steady error d/K_P; FMRLC learns it
        // away.
        let g = FmrlcGains::qms();
        let k = 2; // Z channel gains
        let d = 1.0;
        let dt = 1e-3;
        let final_error = |learn: bool| {
            let mut ch = FmrlcChannel::new(&g, k, 0.0);
            if !learn {
                ch.gp = 0.0;
            }
            let (mut y, mut v) = (0.0f64, 0.0f64);
            for _ in 0..10_000 {
                let a = ch.step([0.0, 0.0, 0.0], y, -y, dt);
                v += (a - d) * dt;
                y += v * dt;
            }
            y.abs()
        };
        let fixed = final_error(false);
        let learned = final_error(true);
        let pd = d / g.kp[k];
        assert!(
            (fixed - pd).abs() < 0.05 * pd,
            "PD steady error {fixed} vs {pd}"
        );
        assert!(
            learned < 0.05 * fixed,
            "learning should remove it: {fixed} -> {learned}"
        );
    }

    #[test]
    fn bad_gains_are_named() {
        let mut g = FmrlcGains::qms();
        g.sets = 4;
        assert!(g.validate().unwrap_err().to_string().contains("fmrlc.sets"));
        let mut g = FmrlcGains::qms();
        g.gp[3] = f64::NAN;
        assert!(
            g.validate()
                .unwrap_err()
                .to_string()
                .contains("fmrlc.gp[3]")
        );
    }
}
