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
    /// Draws an episode: the initial state (at rest) and the task's state.
    fn reset(cfg: &EnvConfig, model: &Model, rng: &mut Rng) -> (State, Self);
    /// The reference planner at reset, from the initial ζ.
    fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory;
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

/// The task state of one env: one [`Task`] of each kind.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) enum TaskState {
    Reach(reach::Reach),
    PickPlace(pick_place::PickPlace),
    Track(track::Track),
}

/// Calls `$m` on the task inside a [`TaskState`]: the one place that lists every task.
macro_rules! each_task {
    ($state:expr, $t:ident => $e:expr) => {
        match $state {
            TaskState::Reach($t) => $e,
            TaskState::PickPlace($t) => $e,
            TaskState::Track($t) => $e,
        }
    };
}

impl TaskState {
    /// Which task this is.
    pub(crate) fn kind(&self) -> TaskKind {
        match self {
            TaskState::Reach(_) => TaskKind::Reach,
            TaskState::PickPlace(_) => TaskKind::PickPlace,
            TaskState::Track(_) => TaskKind::Track,
        }
    }

    /// Draws an episode of `cfg.task`.
    pub(crate) fn reset(cfg: &EnvConfig, model: &Model, rng: &mut Rng) -> (State, Self) {
        match cfg.task {
            TaskKind::Reach => {
                let (x, t) = reach::Reach::reset(cfg, model, rng);
                (x, TaskState::Reach(t))
            }
            TaskKind::PickPlace => {
                let (x, t) = pick_place::PickPlace::reset(cfg, model, rng);
                (x, TaskState::PickPlace(t))
            }
            TaskKind::Track => {
                let (x, t) = track::Track::reset(cfg, model, rng);
                (x, TaskState::Track(t))
            }
        }
    }
    pub(crate) fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        each_task!(self, t => t.plan(cfg, zeta0))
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

impl TaskKind {
    /// The task's tolerance band `(m, rad)` of its settling statistic.
    pub(crate) fn tolerance(&self, cfg: &EnvConfig) -> (f64, f64) {
        match self {
            TaskKind::Reach => (cfg.reach.pos_tol, cfg.reach.ori_tol),
            TaskKind::PickPlace => (cfg.pick_place.place_pos_tol, cfg.pick_place.place_ori_tol),
            TaskKind::Track => (cfg.track.pos_tol, cfg.track.ori_tol),
        }
    }

    /// The reference planner's move time, the default of `setpoint`-mode quintics (s).
    pub(crate) fn reference_move_time(&self, cfg: &EnvConfig) -> f64 {
        match self {
            TaskKind::Reach => cfg.reach.reference_move_time,
            TaskKind::PickPlace => cfg.pick_place.reference_move_time,
            TaskKind::Track => cfg
                .track
                .scenario
                .segments
                .first()
                .map_or(5.0, |g| g.move_time),
        }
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
