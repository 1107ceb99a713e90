//! Task definitions (SPEC §5): `Reach-v1`, `PickPlace-v1`, `Track-v1` (the `-v0` versions
//! measured the observation at one physics step per control period; see CHANGELOG.md).
//!
//! A task decides the initial state, the goal the end-effector is to reach (which the
//! observation and reward refer to), success, and the reference planner that the analytic
//! reference policy follows (IK of the goal → quintic in ζ → DOB).

pub mod pick_place;
pub mod reach;
pub mod track;
pub mod trajectory;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::control::ZetaTrajectory;
use crate::dynamics::State;
use crate::env::{EnvConfig, Termination};
use crate::error::{Error, Result};
use crate::kinematics::{Pose, fk};
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::Schedule;
use crate::sim::Sim;

pub use pick_place::PickPlaceConfig;
pub use reach::ReachConfig;
pub use track::TrackConfig;
pub use trajectory::{PathShape, TrajectoryConfig};

/// What a task is told at an agent-step boundary (on the true state).
pub(crate) struct StepCtx<'a> {
    pub cfg: &'a EnvConfig,
    /// Time at the boundary (s).
    pub t: f64,
    /// The true end-effector pose.
    pub ee: &'a Pose,
    /// The gripper command of the applied action (`PickPlace-v1`).
    pub gripper_closed: bool,
    /// The task already succeeded in this episode.
    pub succeeded: bool,
    /// The reference planner, which an event may re-plan.
    pub planner: &'a mut ZetaTrajectory,
}

/// What happened at an agent-step boundary.
#[derive(Debug, Default)]
pub(crate) struct StepEvents {
    /// The task succeeded at this step.
    pub succeeded: bool,
    /// The object was grasped at this step.
    pub grasped: bool,
    /// The episode ends here (success or a task failure such as a drop).
    pub termination: Option<Termination>,
    /// The task's payload from now on (kg), if it changed.
    pub payload: Option<f64>,
}

/// A task's behaviour over an episode: its initial state and goal, the events of its
/// schedule or of the agent's gripper, success, and the reference planner the analytic
/// reference follows. One implementation per file; [`TaskState`] holds one of them.
pub(crate) trait Task: Sized {
    /// The action has a gripper component.
    const HAS_GRIPPER: bool = false;
    /// Measurement noise is on by default.
    const NOISE_BY_DEFAULT: bool = false;
    /// The default episode length (s).
    fn episode_seconds(cfg: &EnvConfig) -> f64;
    /// The tolerance band `(m, rad)` of the settling statistic.
    fn tolerance(cfg: &EnvConfig) -> (f64, f64);
    /// The reference planner's move time, the default of `setpoint`-mode quintics (s).
    fn reference_move_time(cfg: &EnvConfig) -> f64;
    /// Checks the task's own settings (called when the env is built for this task).
    fn validate(_cfg: &EnvConfig, _model: &Model) -> Result<()> {
        Ok(())
    }
    /// Draws an episode: the initial state (at rest) and the task's state.
    fn reset(cfg: &EnvConfig, model: &Arc<Model>, rng: &mut Rng) -> (State, Self);
    /// The reference planner at reset, from the initial ζ.
    fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory;
    /// For a goal that moves continuously: the reference `(ζ, ζ̇, ζ̈)` at time `t`, which
    /// the analytic reference follows instead of the planner (with its velocity and
    /// acceleration as feedforward).
    fn moving_reference(&self, _t: f64) -> Option<([f64; 6], [f64; 6], [f64; 6])> {
        None
    }
    /// The current goal pose and its ζ (its IK).
    fn goal(&self, schedule: Option<&Schedule>) -> (Pose, [f64; 6]);
    /// Before physics step `k` runs on `sim` at time `t` (bookkeeping at physics rate).
    fn before_physics_step(&mut self, _cfg: &EnvConfig, _t: f64, _sim: &Sim) {}
    /// After physics step `k` (a schedule's events): the new payload, if it changes.
    fn after_physics_step(
        &mut self,
        _k: u64,
        _schedule: Option<&Schedule>,
        _planner: &mut ZetaTrajectory,
    ) -> Option<f64> {
        None
    }
    /// The agent-step boundary: grasps, releases, success.
    fn after_step(&mut self, ctx: StepCtx<'_>) -> StepEvents;
    /// Success judged when the time limit is reached, for tasks that judge it then.
    fn success_at_time_limit(&self, _cfg: &EnvConfig) -> Option<bool> {
        None
    }
    /// The analytic reference's gripper decision from the measured end-effector pose.
    fn update_reference_gripper(&mut self, _cfg: &EnvConfig, _t: f64, _ee_measured: &Pose) {}
    /// The reference's gripper action (`> 0` closed).
    fn reference_gripper(&self) -> f64 {
        -1.0
    }
    /// The object's pose if one exists and is not held, and the place pose.
    fn object_and_place(&self) -> Option<(Option<Pose>, Pose)> {
        None
    }
    /// Per-segment mean final errors so far (m, rad), for tasks with segments.
    fn segment_final_errors(&self) -> Vec<(f64, f64)> {
        Vec::new()
    }
}

/// The task registry: one line per task — variant, implementation, versioned id, short
/// names. It declares [`TaskKind`], its ids and parsing, and [`TaskState`] with its dispatch;
/// a task's behaviour lives in its own file behind the [`Task`] trait.
macro_rules! tasks {
    ($($variant:ident => $ty:ty, $id:literal, [$($alias:literal),*];)*) => {
        /// Which task.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
        pub enum TaskKind {
            $(
                #[doc = concat!("`", $id, "`.")]
                #[serde(rename = $id)]
                $variant,
            )*
        }

        impl TaskKind {
            /// All tasks.
            pub const ALL: [TaskKind; [$(stringify!($variant)),*].len()] = [$(TaskKind::$variant),*];

            /// The versioned id, e.g. `Reach-v1`.
            pub fn id(&self) -> &'static str {
                match self {
                    $(TaskKind::$variant => $id,)*
                }
            }

            fn from_id(id: &str) -> Option<Self> {
                match id {
                    $($id $(| $alias)* => Some(TaskKind::$variant),)*
                    _ => None,
                }
            }

            /// Whether the action has a gripper component.
            pub fn has_gripper(&self) -> bool {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::HAS_GRIPPER,)*
                }
            }

            /// Whether measurement noise is on by default.
            pub(crate) fn noise_by_default(&self) -> bool {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::NOISE_BY_DEFAULT,)*
                }
            }

            /// The default episode length (s).
            pub(crate) fn episode_seconds(&self, cfg: &EnvConfig) -> f64 {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::episode_seconds(cfg),)*
                }
            }

            /// The task's tolerance band `(m, rad)` of its settling statistic.
            pub(crate) fn tolerance(&self, cfg: &EnvConfig) -> (f64, f64) {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::tolerance(cfg),)*
                }
            }

            /// The reference planner's move time, the default of `setpoint`-mode quintics (s).
            pub(crate) fn reference_move_time(&self, cfg: &EnvConfig) -> f64 {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::reference_move_time(cfg),)*
                }
            }

            /// Checks the task's own settings.
            pub(crate) fn validate(&self, cfg: &EnvConfig, model: &Model) -> Result<()> {
                match self {
                    $(TaskKind::$variant => <$ty as Task>::validate(cfg, model),)*
                }
            }
        }

        /// The task state of one env: one [`Task`] of each kind.
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
        pub(crate) enum TaskState {
            $($variant($ty),)*
        }

        /// Calls `$e` on the task inside a [`TaskState`].
        macro_rules! each_task {
            ($state:expr, $t:ident => $e:expr) => {
                match $state {
                    $(TaskState::$variant($t) => $e,)*
                }
            };
        }

        impl TaskState {
            /// Which task this is.
            pub(crate) fn kind(&self) -> TaskKind {
                match self {
                    $(TaskState::$variant(_) => TaskKind::$variant,)*
                }
            }

            /// Draws an episode of `cfg.task`.
            pub(crate) fn reset(cfg: &EnvConfig, model: &Arc<Model>, rng: &mut Rng) -> (State, Self) {
                match cfg.task {
                    $(TaskKind::$variant => {
                        let (x, t) = <$ty as Task>::reset(cfg, model, rng);
                        (x, TaskState::$variant(t))
                    })*
                }
            }
        }
    };
}

tasks! {
    Reach => reach::Reach, "Reach-v1", ["reach"];
    PickPlace => pick_place::PickPlace, "PickPlace-v1", ["pick_place", "pickplace"];
    Track => track::Track, "Track-v1", ["track"];
    Trajectory => trajectory::Trajectory, "Trajectory-v0", ["trajectory"];
}

/// Ids that were replaced, and by what.
const RETIRED: [(&str, &str); 3] = [
    ("Reach-v0", "Reach-v1"),
    ("PickPlace-v0", "PickPlace-v1"),
    ("Track-v0", "Track-v1"),
];

impl TaskState {
    pub(crate) fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        each_task!(self, t => t.plan(cfg, zeta0))
    }
    pub(crate) fn moving_reference(&self, t: f64) -> Option<([f64; 6], [f64; 6], [f64; 6])> {
        each_task!(self, task => task.moving_reference(t))
    }
    pub(crate) fn goal(&self, schedule: Option<&Schedule>) -> (Pose, [f64; 6]) {
        each_task!(self, t => t.goal(schedule))
    }
    pub(crate) fn before_physics_step(&mut self, cfg: &EnvConfig, t: f64, sim: &Sim) {
        each_task!(self, task => task.before_physics_step(cfg, t, sim))
    }
    pub(crate) fn after_physics_step(
        &mut self,
        k: u64,
        schedule: Option<&Schedule>,
        planner: &mut ZetaTrajectory,
    ) -> Option<f64> {
        each_task!(self, t => t.after_physics_step(k, schedule, planner))
    }
    pub(crate) fn after_step(&mut self, ctx: StepCtx<'_>) -> StepEvents {
        each_task!(self, t => t.after_step(ctx))
    }
    pub(crate) fn success_at_time_limit(&self, cfg: &EnvConfig) -> Option<bool> {
        each_task!(self, t => t.success_at_time_limit(cfg))
    }
    pub(crate) fn update_reference_gripper(&mut self, cfg: &EnvConfig, t: f64, ee: &Pose) {
        each_task!(self, task => task.update_reference_gripper(cfg, t, ee))
    }
    pub(crate) fn reference_gripper(&self) -> f64 {
        each_task!(self, t => t.reference_gripper())
    }
    pub(crate) fn object_and_place(&self) -> Option<(Option<Pose>, Pose)> {
        each_task!(self, t => t.object_and_place())
    }
    pub(crate) fn segment_final_errors(&self) -> Vec<(f64, f64)> {
        each_task!(self, t => t.segment_final_errors())
    }
}

/// The randomised hover start of `Reach-v1` and `PickPlace-v1`: ±0.5 m, ±0.5 m, ±0.3 m around
/// the arena centre, any yaw, joints ±0.5 rad around the arm hanging.
pub(crate) fn hover_start(cfg: &EnvConfig, rng: &mut Rng) -> ([f64; 3], State) {
    use nalgebra::Vector3;
    let center = cfg.limits.arena_center;
    let p = [
        center[0] + rng.uniform_in(-0.5, 0.5),
        center[1] + rng.uniform_in(-0.5, 0.5),
        center[2] + rng.uniform_in(-0.3, 0.3),
    ];
    let psi = rng.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
    let t1 = std::f64::consts::FRAC_PI_2 + rng.uniform_in(-0.5, 0.5);
    let t2 = rng.uniform_in(-0.5, 0.5);
    (p, State::at_rest(Vector3::from(p), psi, [t1, t2]))
}

/// A value in `v` (a degenerate range draws nothing).
pub(crate) fn draw(rng: &mut Rng, v: [f64; 2]) -> f64 {
    if v[0] < v[1] {
        rng.uniform_in(v[0], v[1])
    } else {
        v[0]
    }
}

impl std::str::FromStr for TaskKind {
    type Err = Error;
    /// Accepts `Reach-v1`, `quadmanip/Reach-v1` and the short `reach` (likewise the others).
    fn from_str(s: &str) -> Result<Self> {
        let id = s.strip_prefix("quadmanip/").unwrap_or(s);
        if let Some(t) = TaskKind::from_id(id) {
            return Ok(t);
        }
        if let Some((_, new)) = RETIRED.iter().find(|(old, _)| *old == id) {
            return Err(Error::input(
                "task",
                format!(
                    "`{id}` was replaced by `{new}`: the observation is now measured over the \
                     control period (see CHANGELOG.md)"
                ),
            ));
        }
        let known: Vec<&str> = TaskKind::ALL.iter().map(|t| t.id()).collect();
        Err(Error::input(
            "task",
            format!("unknown task `{id}` (known: {})", known.join(", ")),
        ))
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
