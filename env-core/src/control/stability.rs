//! The DOB design constraints of eq. (33) (after the paper's ref. [27]), evaluated on the
//! real plant: with `ρ_i = M_n,i / M_ii(q)` the ratio of nominal to actual inertia of
//! channel i (M in the paper's coordinates, eq. 14),
//! 1. `ρ_i g_i ≤ g_v,i / 2` — the DOB loop must be slower than the velocity filter;
//! 2. `1/ρ_i < 1 + g_i K_D,i/K_P,i + K_D,i/g_i + K_D,i²/K_P,i` — robustness when `M_n < M`.
//!
//! `M_ii` varies with the arm configuration and the payload, so each condition is checked at
//! its worst case over the given configurations.

use serde::{Deserialize, Serialize};

use super::DobGains;
use crate::dynamics::mass_matrix_paper;
use crate::kinematics::ZETA_INDEX;
use crate::model::Model;

/// Eq. (33) for one channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelCheck {
    /// Channel name (`X`, …, `theta2`, `theta`, `phi`).
    pub channel: String,
    /// Nominal inertia `M_n,i`.
    pub mn: f64,
    /// Smallest and largest actual `M_ii` over the configurations.
    pub m_range: [f64; 2],
    /// Smallest and largest ρ.
    pub rho_range: [f64; 2],
    /// `max ρ·g`.
    pub rho_g_max: f64,
    /// `g_v / 2`.
    pub gv_half: f64,
    /// Condition 1 holds everywhere.
    pub bandwidth_ok: bool,
    /// `max 1/ρ`.
    pub inv_rho_max: f64,
    /// Right-hand side of condition 2.
    pub robustness_bound: f64,
    /// Condition 2 holds everywhere.
    pub robustness_ok: bool,
}

/// Checks eq. (33) for every channel over `configs` = (paper coordinates q, payload kg).
pub fn eq33_check(
    model: &Model,
    gains: &DobGains,
    configs: &[([f64; 8], f64)],
) -> Vec<ChannelCheck> {
    // (name, index in q, mn, kp, kd, g, gv)
    let mut channels = Vec::new();
    let zeta_names = ["X", "Y", "Z", "psi", "theta1", "theta2"];
    for k in 0..6 {
        channels.push((
            zeta_names[k],
            ZETA_INDEX[k],
            gains.mn_zeta[k],
            gains.kp_zeta[k],
            gains.kd_zeta[k],
            gains.g_zeta[k],
            gains.gv_zeta[k],
        ));
    }
    for (k, (name, idx)) in [("theta", 4usize), ("phi", 3)].into_iter().enumerate() {
        channels.push((
            name,
            idx,
            gains.mn_sigma[k],
            gains.kp_sigma[k],
            gains.kd_sigma[k],
            gains.g_sigma[k],
            gains.gv_sigma[k],
        ));
    }
    let diags: Vec<[f64; 8]> = configs
        .iter()
        .map(|(q, p)| {
            let m = mass_matrix_paper(model, *p, q);
            std::array::from_fn(|i| m[(i, i)])
        })
        .collect();
    channels
        .into_iter()
        .map(|(name, idx, mn, kp, kd, g, gv)| {
            let lo = diags.iter().map(|d| d[idx]).fold(f64::INFINITY, f64::min);
            let hi = diags.iter().map(|d| d[idx]).fold(0.0, f64::max);
            let rho = [mn / hi, mn / lo];
            let bound = 1.0 + g * kd / kp + kd / g + kd * kd / kp;
            ChannelCheck {
                channel: name.into(),
                mn,
                m_range: [lo, hi],
                rho_range: rho,
                rho_g_max: rho[1] * g,
                gv_half: gv / 2.0,
                bandwidth_ok: rho[1] * g <= gv / 2.0,
                inv_rho_max: 1.0 / rho[0],
                robustness_bound: bound,
                robustness_ok: 1.0 / rho[0] < bound,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_gains_violate_the_bandwidth_condition_on_the_joints() {
        let m = Model::qms();
        let q = [
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            0.0,
        ];
        let checks = eq33_check(&m, &DobGains::paper(), &[(q, 0.0), (q, 0.15)]);
        let j1 = checks.iter().find(|c| c.channel == "theta1").unwrap();
        // M_n = 0.5 kg·m² against an actual ~4e-3: ρ ≈ 100, ρ·g ≫ g_v/2 = 50.
        assert!(!j1.bandwidth_ok, "{j1:?}");
        let x = checks.iter().find(|c| c.channel == "X").unwrap();
        assert!(x.bandwidth_ok && x.robustness_ok);
    }
}
