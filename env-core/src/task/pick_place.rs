//! `PickPlace-v1`: reach the object's grasp pose, close the gripper (grasp succeeds when the
//! true end-effector is within `grasp_pos_tol` / `grasp_ori_tol` of it), carry the object —
//! whose mass is randomised — to the place pose, and open the gripper there (success when
//! within `place_pos_tol` / `place_ori_tol`; opening anywhere else drops the object and ends
//! the episode).

use serde::{Deserialize, Serialize};

use super::GoalSampling;

/// Settings of `PickPlace-v1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PickPlaceConfig {
    /// Object grasp pose sampling around the start position.
    pub object: GoalSampling,
    /// Place pose sampling around the object's grasp pose.
    pub place: GoalSampling,
    /// Object mass range (kg).
    pub payload_kg: [f64; 2],
    /// Grasp position tolerance (m).
    pub grasp_pos_tol: f64,
    /// Grasp orientation tolerance (rad).
    pub grasp_ori_tol: f64,
    /// Place position tolerance (m).
    pub place_pos_tol: f64,
    /// Place orientation tolerance (rad).
    pub place_ori_tol: f64,
    /// Duration of each reference quintic (s).
    pub reference_move_time: f64,
    /// The reference closes/opens after its measured error has stayed within 75 % of the
    /// tolerances for this long (s).
    pub reference_settle_time: f64,
    /// End the episode (terminated) on success. Off, the episode runs to its time limit with
    /// the place pose as the goal after the release (the benchmark measures the release
    /// transient and the steady state that way).
    pub terminate_on_success: bool,
    /// Time after the grasp during which the goal stays at the grasp pose before it moves to
    /// the place pose (s); 0 by default. The benchmark sets it to measure the pick transient
    /// against a fixed target.
    pub carry_delay: f64,
}

impl Default for PickPlaceConfig {
    fn default() -> Self {
        let pi = std::f64::consts::PI;
        Self {
            object: GoalSampling {
                offset: [1.0, 1.0, 0.4],
                yaw: pi,
                theta1: [0.6, pi - 0.6],
                theta2: [-1.0, 1.0],
            },
            place: GoalSampling {
                offset: [1.0, 1.0, 0.4],
                yaw: pi,
                theta1: [0.6, pi - 0.6],
                theta2: [-1.0, 1.0],
            },
            payload_kg: [0.05, 0.2],
            grasp_pos_tol: 0.02,
            grasp_ori_tol: 10f64.to_radians(),
            place_pos_tol: 0.03,
            place_ori_tol: 10f64.to_radians(),
            reference_move_time: 3.0,
            reference_settle_time: 0.3,
            terminate_on_success: true,
            carry_delay: 0.0,
        }
    }
}
