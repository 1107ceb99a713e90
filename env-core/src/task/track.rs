//! `Track-v1`: the paper's §5 scenario as an environment — the same targets, timing,
//! 150 g pick at 15 s and release at 55 s, and measurement noise as `quadmanip paper`.
//! The payload is handled by the schedule, not by the agent. Success: every segment's mean
//! end-effector error over its last second below 1 cm and 3°.

use serde::{Deserialize, Serialize};

use crate::scenario::ScenarioConfig;

/// Settings of `Track-v1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackConfig {
    /// The schedule (its `dt`, `noise` and `seed` are taken from the environment instead).
    pub scenario: ScenarioConfig,
    /// Success: final position error bound per segment (m).
    pub pos_tol: f64,
    /// Success: final orientation error bound per segment (rad).
    pub ori_tol: f64,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            scenario: ScenarioConfig::paper(),
            pos_tol: 0.01,
            ori_tol: 3f64.to_radians(),
        }
    }
}
