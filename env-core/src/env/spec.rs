//! The spaces: the observation layout (names, documented bounds) and [`EnvSpec`].

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

use super::config::ActionMode;
use super::config::EnvConfig;
use crate::task::TaskKind;

/// Names of the observation entries before the previous action.
pub const OBS_BASE_NAMES: [&str; OBS_BASE] = [
    "X",
    "Y",
    "Z", // measured body position − arena centre (m)
    "phi",
    "theta",
    "sin_psi",
    "cos_psi", // measured attitude
    "theta1",
    "theta2", // measured joint angles
    "vX",
    "vY",
    "vZ", // DOB velocity estimates (m/s)
    "dphi",
    "dtheta",
    "dpsi", // Euler-rate estimates (rad/s)
    "dtheta1",
    "dtheta2", // joint-rate estimates
    "x_e",
    "y_e",
    "z_e", // FK of the measured pose − arena centre
    "Rxx_e",
    "Rxy_e",
    "Rxz_e",
    "Ryx_e",
    "Ryy_e",
    "Ryz_e", // ee x and y axes in {I}
    "dx_goal",
    "dy_goal",
    "dz_goal", // goal position − ee position
    "Rxx_goal",
    "Rxy_goal",
    "Rxz_goal",
    "Ryx_goal",
    "Ryy_goal",
    "Ryz_goal", // goal x, y axes
    "rx_err",
    "ry_err",
    "rz_err",       // rotation vector of R_goal·R_eeᵀ (rad)
    "payload_held", // 1 while an object is held
    "time_left",    // fraction of the episode left
    "dX_goal_q",
    "dY_goal_q",
    "dZ_goal_q",
    "dpsi_goal_q",
    "dtheta1_goal_q",
    "dtheta2_goal_q", // goal in ζ space (its IK, eqs. 6–13) − measured ζ (ψ wrapped)
];

/// Length of [`OBS_BASE_NAMES`].
pub const OBS_BASE: usize = 46;

/// Static description of an environment's spaces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Task id.
    pub task: TaskKind,
    /// Action mode.
    pub action_mode: ActionMode,
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Observation names.
    pub obs_names: Vec<String>,
    /// Lower bounds of the observation entries (documented physical ranges).
    pub obs_low: Vec<f32>,
    /// Upper bounds of the observation entries.
    pub obs_high: Vec<f32>,
    /// Action names.
    pub action_names: Vec<String>,
    /// Agent step (s).
    pub control_dt: f64,
    /// Steps per episode before truncation.
    pub max_steps: u64,
    /// Names of the reward terms.
    pub reward_terms: Vec<String>,
}

/// Bounds of every observation entry: the arena (episodes end at its faces; 1 m margin for
/// the measurement noise and the arm), angles, unit vectors, the simulator's divergence
/// limits for the rates, and [0, 1] or [−1, 1] for flags and actions.
pub(super) fn observation_bounds(cfg: &EnvConfig, act_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let l = &cfg.limits;
    let lim = crate::sim::DivergenceLimits::default();
    let pi = std::f64::consts::PI;
    let span = l.arena_half.iter().fold(0.0f64, |m, v| m.max(*v));
    let mut hi = vec![0.0f64; OBS_BASE];
    for k in 0..3 {
        hi[k] = l.arena_half[k] + 1.0;
        hi[17 + k] = l.arena_half[k] + 1.5;
        hi[26 + k] = 2.0 * span + 3.0;
        hi[35 + k] = pi + 0.01;
    }
    hi[3] = pi + 0.1;
    hi[4] = pi / 2.0 + 0.1;
    hi[5] = 1.0;
    hi[6] = 1.0;
    hi[7] = 2.0 * pi;
    hi[8] = 2.0 * pi;
    for k in 9..12 {
        hi[k] = 2.0 * lim.max_speed;
    }
    for k in 12..15 {
        hi[k] = 1.0e4;
    }
    hi[15] = 2.0 * lim.max_joint_rate;
    hi[16] = 2.0 * lim.max_joint_rate;
    for k in 20..26 {
        hi[k] = 1.0;
    }
    for k in 29..35 {
        hi[k] = 1.0;
    }
    hi[38] = 1.0;
    hi[39] = 1.0;
    for k in 0..3 {
        hi[40 + k] = 2.0 * span + 3.0;
    }
    hi[43] = pi + 0.01;
    hi[44] = 4.0 * pi;
    hi[45] = 4.0 * pi;
    let mut lo: Vec<f64> = hi.iter().map(|v| -v).collect();
    lo[38] = 0.0;
    lo[39] = 0.0;
    let mut low: Vec<f32> = lo.iter().map(|v| *v as f32).collect();
    let mut high: Vec<f32> = hi.iter().map(|v| *v as f32).collect();
    low.extend(std::iter::repeat_n(-1.0, act_dim));
    high.extend(std::iter::repeat_n(1.0, act_dim));
    (low, high)
}
