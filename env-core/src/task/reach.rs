//! `Reach-v1`: from a randomised hover, bring the end-effector to a random reachable pose;
//! success when the position error stays below `pos_tol` (2 cm) and the orientation error
//! below `ori_tol` (5°) for `hold_time` (0.5 s).

use serde::{Deserialize, Serialize};

use super::GoalSampling;

/// Settings of `Reach-v1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachConfig {
    /// Goal sampling around the start position.
    pub goal: GoalSampling,
    /// Success: position tolerance (m).
    pub pos_tol: f64,
    /// Success: orientation tolerance (rad).
    pub ori_tol: f64,
    /// Success: time the error must stay within tolerance (s).
    pub hold_time: f64,
    /// End the episode (terminated) on success.
    pub terminate_on_success: bool,
    /// Duration of the reference planner's quintic to the goal (s).
    pub reference_move_time: f64,
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            goal: GoalSampling {
                offset: [1.0, 1.0, 0.5],
                yaw: std::f64::consts::PI,
                theta1: [0.5, std::f64::consts::PI - 0.5],
                theta2: [-1.2, 1.2],
            },
            pos_tol: 0.02,
            ori_tol: 5f64.to_radians(),
            hold_time: 0.5,
            terminate_on_success: true,
            reference_move_time: 3.0,
        }
    }
}
