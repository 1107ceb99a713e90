//! Task definitions (SPEC §5): `Reach-v1`, `PickPlace-v1`, `Track-v1` (the `-v0` versions
//! measured the observation at one physics step per control period; see CHANGELOG.md).
//!
//! A task decides the initial state, the goal the end-effector is to reach (which the
//! observation and reward refer to), success, and the reference planner that the analytic
//! reference policy follows (IK of the goal → quintic in ζ → DOB).

pub mod pick_place;
pub mod reach;
pub mod track;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::kinematics::{Pose, fk};
use crate::model::Model;
use crate::rng::Rng;

pub use pick_place::PickPlaceConfig;
pub use reach::ReachConfig;
pub use track::TrackConfig;

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
pub enum TaskKind {
    /// `Reach-v1`.
    #[serde(rename = "Reach-v1")]
    Reach,
    /// `PickPlace-v1`.
    #[serde(rename = "PickPlace-v1")]
    PickPlace,
    /// `Track-v1`.
    #[serde(rename = "Track-v1")]
    Track,
}

impl TaskKind {
    /// All tasks.
    pub const ALL: [TaskKind; 3] = [TaskKind::Reach, TaskKind::PickPlace, TaskKind::Track];

    /// The versioned id, e.g. `Reach-v1`.
    pub fn id(&self) -> &'static str {
        match self {
            TaskKind::Reach => "Reach-v1",
            TaskKind::PickPlace => "PickPlace-v1",
            TaskKind::Track => "Track-v1",
        }
    }

    /// Whether the action has a gripper component.
    pub fn has_gripper(&self) -> bool {
        matches!(self, TaskKind::PickPlace)
    }
}

impl std::str::FromStr for TaskKind {
    type Err = Error;
    /// Accepts `Reach-v1`, `quadmanip/Reach-v1` and the short `reach` (likewise the others).
    fn from_str(s: &str) -> Result<Self> {
        let id = s.strip_prefix("quadmanip/").unwrap_or(s);
        match id {
            "Reach-v1" | "reach" => Ok(TaskKind::Reach),
            "PickPlace-v1" | "pick_place" | "pickplace" => Ok(TaskKind::PickPlace),
            "Track-v1" | "track" => Ok(TaskKind::Track),
            "Reach-v0" | "PickPlace-v0" | "Track-v0" => Err(Error::input(
                "task",
                format!(
                    "`{id}` was replaced by `{}-v1`: the observation is now measured over the \
                     control period (see CHANGELOG.md)",
                    id.trim_end_matches("-v0")
                ),
            )),
            other => Err(Error::input(
                "task",
                format!("unknown task `{other}` (known: Reach-v1, PickPlace-v1, Track-v1)"),
            )),
        }
    }
}

impl std::fmt::Display for TaskKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

/// How goals (end-effector poses) are sampled: a ζ configuration with φ = θ = 0 around the
/// vehicle's start, mapped through FK, so every goal is reachable by construction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSampling {
    /// Half-extent of the vehicle position offset from the start, per axis (m).
    pub offset: [f64; 3],
    /// Range of the vehicle yaw at the goal (rad), sampled uniformly in ±this.
    pub yaw: f64,
    /// Range of θ1 (rad).
    pub theta1: [f64; 2],
    /// Range of θ2 (rad).
    pub theta2: [f64; 2],
}

impl GoalSampling {
    /// Checks the ranges against the model's joint ranges.
    pub fn validate(&self, prefix: &str, model: &Model) -> Result<()> {
        let j = &model.config.joints;
        let ok = |r: [f64; 2], lim: [f64; 2]| r[0] <= r[1] && r[0] >= lim[0] && r[1] <= lim[1];
        if !ok(self.theta1, j.theta1_range)
            || self.theta1[0] <= 0.0
            || self.theta1[1] >= std::f64::consts::PI
        {
            return Err(Error::config(
                format!("{prefix}.theta1"),
                "must be an ordered range strictly inside (0, π) and the joint range",
            ));
        }
        if !ok(self.theta2, j.theta2_range) {
            return Err(Error::config(
                format!("{prefix}.theta2"),
                "must be an ordered range inside the joint range",
            ));
        }
        if self.offset.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::config(
                format!("{prefix}.offset"),
                "must be finite and >= 0",
            ));
        }
        if !(self.yaw.is_finite() && (0.0..=std::f64::consts::PI).contains(&self.yaw)) {
            return Err(Error::config(format!("{prefix}.yaw"), "must be in [0, π]"));
        }
        Ok(())
    }

    /// Samples a goal pose around `origin`; returns the pose and its ζ.
    pub fn sample(&self, model: &Model, origin: [f64; 3], rng: &mut Rng) -> (Pose, [f64; 6]) {
        let x = origin[0] + rng.uniform_in(-self.offset[0], self.offset[0]);
        let y = origin[1] + rng.uniform_in(-self.offset[1], self.offset[1]);
        let z = origin[2] + rng.uniform_in(-self.offset[2], self.offset[2]);
        let psi = rng.uniform_in(-self.yaw, self.yaw);
        let t1 = rng.uniform_in(self.theta1[0], self.theta1[1]);
        let t2 = rng.uniform_in(self.theta2[0], self.theta2[1]);
        let pose = fk(model, &[x, y, z, 0.0, 0.0, psi, t1, t2]);
        (pose, [x, y, z, psi, t1, t2])
    }
}
