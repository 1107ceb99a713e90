//! One QMS environment (SPEC §5): a task, an action mode, the simulator, the DOB inner loop
//! and the analytic reference policy, stepped at the control rate (default 50 Hz) over
//! physics steps at 1 kHz.
//!
//! # Actions (Box `[−1, 1]^n`, clipped; NaN/±inf are rejected by the caller)
//! - `motor`: `[F1, F2, F3, F4, τ1, τ2]`, `F_i = F_min + (a_i + 1)/2·(F_max − F_min)`,
//!   `τ_j = a_j·τ_limit`, held over the control period;
//! - `dob`: desired ζ accelerations `q̈_des = a ⊙ acc_scale` (`[Ẍ, Ÿ, Z̈, ψ̈, θ̈1, θ̈2]`); the
//!   DOB inner loop (eqs. 18–21), eq. (17), the σ loop and the mixer run at physics rate;
//! - `setpoint`: ζ set point `[X, Y, Z, ψ, θ1, θ2] = centre + a ⊙ half_range` (position over
//!   the arena box, ψ over ±π, joints over their ranges), reached along a quintic from the
//!   current reference (`setpoint_move_time`) by the full DOB controller at physics rate.
//!
//! `PickPlace-v1` adds a last component, the gripper: `> 0` closed, `≤ 0` open.
//!
//! # Observation (flat f32, names from [`EnvSpec::obs_names`])
//! Measured (noisy) pose, DOB velocity estimates, FK of the measured pose, the goal relative
//! to it, payload flag, time left and the previous action — see [`OBS_BASE_NAMES`].
//!
//! # Reward
//! `pos + ori + effort + smooth + alive + success + crash + grasp` ([`REWARD_TERMS`]), each
//! reported in the step info; their sum in that order is the reward, exactly.
//!
//! # Termination and truncation
//! Terminated: success (if configured), crash (body below `min_height`), tilt above
//! `max_tilt`, out of the arena, a diverging simulation, or a dropped object. Truncated: the
//! time limit. The reason is reported.

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::control::{Controller, ControllerKind, DobGains, FmrlcGains, ZetaTrajectory};
use crate::dynamics::{Inputs, State, Wrench};
use crate::error::{Error, Result};
use crate::kinematics::{IkOptions, Pose, fk, ik, rotation_angle};
use crate::model::{Model, PlantConfig};
use crate::rng::Rng;
use crate::sim::{Sim, SimConfig};
use crate::task::{PickPlaceConfig, ReachConfig, TaskKind, TrackConfig};

/// Action mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum ActionMode {
    /// Rotor thrusts and joint torques.
    Motor,
    /// Desired ζ accelerations for the DOB inner loop.
    Dob,
    /// ζ set points for the full DOB controller.
    Setpoint,
}

impl ActionMode {
    /// All modes.
    pub const ALL: [ActionMode; 3] = [ActionMode::Motor, ActionMode::Dob, ActionMode::Setpoint];
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            ActionMode::Motor => "motor",
            ActionMode::Dob => "dob",
            ActionMode::Setpoint => "setpoint",
        }
    }
}

impl std::str::FromStr for ActionMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "motor" => Ok(ActionMode::Motor),
            "dob" => Ok(ActionMode::Dob),
            "setpoint" => Ok(ActionMode::Setpoint),
            other => Err(Error::input(
                "action_mode",
                format!("unknown action mode `{other}` (known: motor, dob, setpoint)"),
            )),
        }
    }
}

impl std::fmt::Display for ActionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Measurement noise of the observation and of the controller's measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSettings {
    /// On or off.
    pub enabled: bool,
    /// Mean on every measured position and angle (m, rad).
    pub mean: f64,
    /// Standard deviation (m, rad).
    pub std: f64,
}

/// Domain randomisation, sampled at every reset. Degenerate ranges (lo = hi) draw nothing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Randomization {
    /// Scale of every mass (vehicle, servo, links).
    pub mass_scale: [f64; 2],
    /// Scale of every rotational inertia.
    pub inertia_scale: [f64; 2],
    /// Probability that the motor lag is on in an episode.
    pub motor_lag_probability: f64,
    /// Motor lag time constant range (s).
    pub motor_time_constant: [f64; 2],
    /// Constant horizontal wind force magnitude range (N), random direction.
    pub wind_force: [f64; 2],
    /// Standard deviation of the horizontal gust force (N, Ornstein–Uhlenbeck).
    pub gust_std: f64,
    /// Correlation time of the gusts (s).
    pub gust_time_constant: f64,
    /// Scale of the sensor noise standard deviation.
    pub noise_scale: [f64; 2],
    /// Action latency range, in control steps (inclusive, at most 8).
    pub latency_steps: [u32; 2],
    /// An unknown payload held at the end-effector from the start (kg): not in the
    /// observation (`payload_held` reports the task's object only) and not known to the
    /// controllers, so it is a disturbance. It adds to the task's object where there is one.
    pub payload_kg: [f64; 2],
    /// Mean wind speed range (m/s), horizontal, random direction; with the gusts it acts
    /// through the drag `F = drag_area·|w − v|·(w − v)` on the air velocity relative to the
    /// vehicle. No wind (the default) means no drag, as in the paper's model (eq. 14).
    pub wind_speed: [f64; 2],
    /// Standard deviation of the horizontal gust speed (m/s, Ornstein–Uhlenbeck per axis at
    /// the control rate, correlation time `gust_time_constant`).
    pub wind_gust_std: f64,
    /// `½·ρ·C_d·A` of the vehicle with its arm (N·s²/m²), used by the wind model.
    pub drag_area: f64,
    /// Delay of every input reaching the plant (rotor thrust and joint torque commands),
    /// range in seconds, rounded to physics steps (at most [`MAX_INPUT_DELAY_S`]). Unlike
    /// `latency_steps` (the agent's action only), it delays whatever computes the inputs —
    /// the agent in `motor` mode, the DOB inner loop in `dob` and `setpoint` mode — alike.
    pub input_delay_s: [f64; 2],
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            mass_scale: [1.0, 1.0],
            inertia_scale: [1.0, 1.0],
            motor_lag_probability: 0.0,
            motor_time_constant: [0.02, 0.02],
            wind_force: [0.0, 0.0],
            gust_std: 0.0,
            gust_time_constant: 1.0,
            noise_scale: [1.0, 1.0],
            latency_steps: [0, 0],
            payload_kg: [0.0, 0.0],
            wind_speed: [0.0, 0.0],
            wind_gust_std: 0.0,
            drag_area: 0.03,
            input_delay_s: [0.0, 0.0],
        }
    }
}

/// Reward weights (every term is a field; see [`REWARD_TERMS`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardWeights {
    /// `pos = −pos·‖p_ee − p_goal‖` (per m).
    pub pos: f64,
    /// `ori = −ori·angle(R_ee, R_goal)` (per rad).
    pub ori: f64,
    /// `effort = −effort·mean(a²)`.
    pub effort: f64,
    /// `smooth = −smooth·mean((a − a_prev)²)`.
    pub smooth: f64,
    /// `alive = alive` every step.
    pub alive: f64,
    /// `success = success` on the step the task succeeds.
    pub success: f64,
    /// `crash = −crash − n_left·(pos·‖Δp‖ + ori·angle)` on a crash, tilt, out-of-bounds,
    /// divergence or drop, `n_left` the steps left in the episode: a failure costs at least
    /// what the rest of the episode would have cost at its final error, so ending an episode
    /// early never pays.
    pub crash: f64,
    /// `grasp = grasp` on the step the object is grasped (`PickPlace-v1`).
    pub grasp: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            pos: 1.0,
            ori: 0.2,
            effort: 0.001,
            smooth: 0.001,
            alive: 0.0,
            success: 10.0,
            crash: 10.0,
            grasp: 2.0,
        }
    }
}

/// Safety limits that terminate an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Centre of the arena box (m).
    pub arena_center: [f64; 3],
    /// Half-extent of the arena box (m).
    pub arena_half: [f64; 3],
    /// The body origin below this height counts as a crash (m).
    pub min_height: f64,
    /// Tilt (angle between z_B and Z) above this terminates (rad).
    pub max_tilt: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            arena_center: [0.0, 0.0, 1.5],
            arena_half: [3.0, 3.0, 1.5],
            min_height: 0.05,
            max_tilt: 1.0,
        }
    }
}

/// Action scaling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionScaling {
    /// `dob` mode: q̈_des per unit action, `[Ẍ, Ÿ, Z̈, ψ̈, θ̈1, θ̈2]` (m/s², rad/s²).
    pub acc_scale: [f64; 6],
    /// `setpoint` mode: duration of the quintic to a new set point (s); default: the task's
    /// reference move time.
    pub setpoint_move_time: Option<f64>,
}

impl Default for ActionScaling {
    fn default() -> Self {
        Self {
            acc_scale: [5.0, 5.0, 5.0, 5.0, 100.0, 100.0],
            setpoint_move_time: None,
        }
    }
}

/// The analytic reference policy's settings per action mode (SPEC §5: the DOB controller's
/// action in the current mode). Where the agent acts at the control rate the reference does
/// too, so its gains are those of a controller sampled at that rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceConfig {
    /// `motor` mode: the full DOB controller run at the control rate on the agent's
    /// observations; these gains suit 50 Hz.
    pub motor_gains: DobGains,
    /// `dob` mode: outer PD gains K_P (eq. 20) evaluated at the control rate.
    pub dob_kp: [f64; 6],
    /// `dob` mode: outer PD gains K_D.
    pub dob_kd: [f64; 6],
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            motor_gains: DobGains::tuned50(),
            dob_kp: [2.0, 2.0, 16.0, 2.0, 64.0, 64.0],
            dob_kd: [2.5, 2.5, 8.0, 3.0, 14.0, 14.0],
        }
    }
}

/// Which episodes an env draws: training and evaluation use disjoint streams, so that no
/// evaluation episode (initial state, goal, object, noise, disturbances) can be one that a
/// policy was trained on, whatever seeds are passed ([`Rng::derive`] domains).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "lowercase")]
pub enum SeedStream {
    /// The training stream (the default).
    #[default]
    Train,
    /// The held-out stream of `baselines.evaluate`, `baselines.benchmark` and `quadmanip eval`.
    Eval,
}

impl SeedStream {
    /// [`Rng::derive`] domain of the episode generators (initial state, goal, noise).
    fn episode_domain(self) -> u64 {
        match self {
            SeedStream::Train => 0,
            SeedStream::Eval => 2,
        }
    }
    /// Domain of the disturbance generator (payload, wind, delay), kept apart from the
    /// episode generators so that a disturbance setting never changes which episodes run.
    fn disturbance_domain(self) -> u64 {
        self.episode_domain() + 1
    }
}

/// Everything that defines an environment. Every field has a documented default
/// ([`EnvConfig::new`]); overrides are merged by field name ([`EnvConfig::with_overrides`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// Task.
    pub task: TaskKind,
    /// Action mode.
    pub action_mode: ActionMode,
    /// Agent (control) rate (Hz), default 50.
    pub control_hz: f64,
    /// Physics and DOB rate (Hz), default 1000; a multiple of `control_hz`.
    pub physics_hz: f64,
    /// Episode length (s); default 10 (Reach), 30 (PickPlace), the schedule's 70 (Track).
    pub episode_seconds: f64,
    /// Plant.
    pub plant: PlantConfig,
    /// DOB gains of the inner loop (`dob`, `setpoint`).
    pub gains: DobGains,
    /// The controller that tracks the agent's set points in `setpoint` mode: `dob` (default)
    /// or `fmrlc`. The `dob` and `motor` modes always use the DOB.
    pub controller: ControllerKind,
    /// FMRLC parameters (used when `controller` is `fmrlc`).
    pub fmrlc: FmrlcGains,
    /// The reference policy.
    pub reference: ReferenceConfig,
    /// Measurement noise; default off except for `Track-v1` (the paper's N(1e-3, 5e-3)).
    pub noise: NoiseSettings,
    /// Domain randomisation (default none).
    pub randomization: Randomization,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Termination limits.
    pub limits: Limits,
    /// Action scaling.
    pub actions: ActionScaling,
    /// `Reach-v1` settings.
    pub reach: ReachConfig,
    /// `PickPlace-v1` settings.
    pub pick_place: PickPlaceConfig,
    /// `Track-v1` settings.
    pub track: TrackConfig,
    /// Training (`train`, default) or held-out evaluation (`eval`) episodes.
    pub seed_stream: SeedStream,
}

impl EnvConfig {
    /// Defaults for a task and action mode.
    pub fn new(task: TaskKind, action_mode: ActionMode) -> Self {
        let plant = PlantConfig::qms();
        let noise = NoiseSettings {
            enabled: task == TaskKind::Track,
            mean: plant.noise.mean,
            std: plant.noise.std,
        };
        let track = TrackConfig::default();
        let episode_seconds = match task {
            TaskKind::Reach => 10.0,
            TaskKind::PickPlace => 30.0,
            TaskKind::Track => track.scenario.duration,
        };
        Self {
            task,
            action_mode,
            control_hz: 50.0,
            physics_hz: 1000.0,
            episode_seconds,
            plant,
            gains: DobGains::tuned(),
            controller: ControllerKind::Dob,
            fmrlc: FmrlcGains::qms(),
            reference: ReferenceConfig::default(),
            noise,
            randomization: Randomization::default(),
            reward: RewardWeights::default(),
            limits: Limits::default(),
            actions: ActionScaling::default(),
            reach: ReachConfig::default(),
            pick_place: PickPlaceConfig::default(),
            track,
            seed_stream: SeedStream::Train,
        }
    }

    /// Defaults, then `overrides` (a JSON object whose keys are field names, nested objects
    /// merged recursively). Unknown or ill-typed fields are errors naming the field.
    pub fn with_overrides(
        task: TaskKind,
        action_mode: ActionMode,
        overrides: &serde_json::Value,
    ) -> Result<Self> {
        let base = Self::new(task, action_mode);
        let mut v = serde_json::to_value(&base).map_err(|e| Error::Parse(e.to_string()))?;
        merge(&mut v, overrides, "")?;
        let cfg: Self = serde_json::from_value(v).map_err(|e| Error::Parse(e.to_string()))?;
        if cfg.task != task || cfg.action_mode != action_mode {
            return Err(Error::config(
                "task",
                "task and action_mode are chosen by the environment id and mode, not overrides",
            ));
        }
        cfg.validate()?;
        Ok(cfg)
    }

    /// Seconds per agent step.
    pub fn control_dt(&self) -> f64 {
        1.0 / self.control_hz
    }

    /// Physics steps per agent step.
    pub fn substeps(&self) -> u32 {
        (self.physics_hz / self.control_hz).round() as u32
    }

    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<()> {
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(f, format!("must be finite and > 0, got {v}")))
            }
        };
        pos("control_hz", self.control_hz)?;
        pos("physics_hz", self.physics_hz)?;
        let ratio = self.physics_hz / self.control_hz;
        if (ratio - ratio.round()).abs() > 1e-9 || ratio < 1.0 {
            return Err(Error::config(
                "physics_hz",
                format!(
                    "must be a whole multiple of control_hz ({})",
                    self.control_hz
                ),
            ));
        }
        if self.physics_hz < 20.0 {
            return Err(Error::config("physics_hz", "must be at least 20 Hz"));
        }
        pos("episode_seconds", self.episode_seconds)?;
        self.plant.validate()?;
        self.gains.validate()?;
        if self.controller == ControllerKind::Fmrlc {
            if self.action_mode != ActionMode::Setpoint {
                return Err(Error::config(
                    "controller",
                    format!(
                        "`fmrlc` tracks set points, so it needs action_mode `setpoint` (got `{}`)",
                        self.action_mode.name()
                    ),
                ));
            }
            self.fmrlc.validate()?;
        }
        self.reference.motor_gains.validate().map_err(|e| match e {
            Error::InvalidConfig { field, reason } => {
                Error::config(format!("reference.motor_{field}"), reason)
            }
            other => other,
        })?;
        for (k, (p, d)) in self
            .reference
            .dob_kp
            .iter()
            .zip(&self.reference.dob_kd)
            .enumerate()
        {
            pos(&format!("reference.dob_kp[{k}]"), *p)?;
            pos(&format!("reference.dob_kd[{k}]"), *d)?;
        }
        if !(self.noise.mean.is_finite() && self.noise.std.is_finite() && self.noise.std >= 0.0) {
            return Err(Error::config(
                "noise.std",
                "mean and std must be finite, std >= 0",
            ));
        }
        let r = &self.randomization;
        let range = |f: &str, v: [f64; 2], lo: f64| {
            if v[0].is_finite() && v[1].is_finite() && v[0] <= v[1] && v[0] >= lo {
                Ok(())
            } else {
                Err(Error::config(
                    f,
                    format!("must be an ordered range with lower bound >= {lo}"),
                ))
            }
        };
        range("randomization.mass_scale", r.mass_scale, 0.1)?;
        range("randomization.inertia_scale", r.inertia_scale, 0.1)?;
        range(
            "randomization.motor_time_constant",
            r.motor_time_constant,
            1e-4,
        )?;
        range("randomization.wind_force", r.wind_force, 0.0)?;
        range("randomization.noise_scale", r.noise_scale, 0.0)?;
        if !(0.0..=1.0).contains(&r.motor_lag_probability) {
            return Err(Error::config(
                "randomization.motor_lag_probability",
                "must be in [0, 1]",
            ));
        }
        if !(r.gust_std.is_finite() && r.gust_std >= 0.0) {
            return Err(Error::config(
                "randomization.gust_std",
                "must be finite and >= 0",
            ));
        }
        pos("randomization.gust_time_constant", r.gust_time_constant)?;
        range("randomization.payload_kg", r.payload_kg, 0.0)?;
        range("randomization.wind_speed", r.wind_speed, 0.0)?;
        if r.wind_speed[1] > 50.0 {
            return Err(Error::config(
                "randomization.wind_speed",
                "must be at most 50 m/s",
            ));
        }
        if !(r.wind_gust_std.is_finite() && r.wind_gust_std >= 0.0) {
            return Err(Error::config(
                "randomization.wind_gust_std",
                "must be finite and >= 0",
            ));
        }
        if !(r.drag_area.is_finite() && r.drag_area >= 0.0) {
            return Err(Error::config(
                "randomization.drag_area",
                "must be finite and >= 0",
            ));
        }
        range("randomization.input_delay_s", r.input_delay_s, 0.0)?;
        if r.input_delay_s[1] > MAX_INPUT_DELAY_S {
            return Err(Error::config(
                "randomization.input_delay_s",
                format!("must be at most {MAX_INPUT_DELAY_S} s"),
            ));
        }
        if r.latency_steps[0] > r.latency_steps[1] || r.latency_steps[1] as usize > MAX_LATENCY {
            return Err(Error::config(
                "randomization.latency_steps",
                format!("must be an ordered range within 0..={MAX_LATENCY}"),
            ));
        }
        // The heaviest randomised plant must still be able to hover with the payload.
        let mut heavy = self.plant.clone();
        scale_plant(&mut heavy, r.mass_scale[1], r.inertia_scale[1]);
        heavy.payload_mass = heavy
            .payload_mass
            .max(self.pick_place.payload_kg[1])
            .max(self.track.scenario.payload_kg)
            + r.payload_kg[1];
        heavy.validate().map_err(|e| {
            Error::config(
                "randomization.mass_scale",
                format!("heaviest plant invalid: {e}"),
            )
        })?;
        let w = &self.reward;
        for (name, v) in [
            ("reward.pos", w.pos),
            ("reward.ori", w.ori),
            ("reward.effort", w.effort),
            ("reward.smooth", w.smooth),
            ("reward.alive", w.alive),
            ("reward.success", w.success),
            ("reward.crash", w.crash),
            ("reward.grasp", w.grasp),
        ] {
            if !v.is_finite() {
                return Err(Error::config(name, "must be finite"));
            }
        }
        let l = &self.limits;
        if l.arena_half.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || l.arena_center.iter().any(|v| !v.is_finite())
        {
            return Err(Error::config("limits.arena_half", "must be finite and > 0"));
        }
        if !(l.min_height.is_finite()) {
            return Err(Error::config("limits.min_height", "must be finite"));
        }
        if !(l.max_tilt > 0.0 && l.max_tilt <= std::f64::consts::PI) {
            return Err(Error::config("limits.max_tilt", "must be in (0, π]"));
        }
        for (k, v) in self.actions.acc_scale.iter().enumerate() {
            pos(&format!("actions.acc_scale[{k}]"), *v)?;
        }
        if let Some(t) = self.actions.setpoint_move_time {
            if !(t.is_finite() && t >= 0.0) {
                return Err(Error::config("actions.setpoint_move_time", "must be >= 0"));
            }
        }
        let model = Model::new(self.plant.clone())?;
        let rc = &self.reach;
        rc.goal.validate("reach.goal", &model)?;
        pos("reach.pos_tol", rc.pos_tol)?;
        pos("reach.ori_tol", rc.ori_tol)?;
        if !(rc.hold_time.is_finite() && rc.hold_time >= 0.0) {
            return Err(Error::config("reach.hold_time", "must be >= 0"));
        }
        pos("reach.reference_move_time", rc.reference_move_time)?;
        let pc = &self.pick_place;
        pc.object.validate("pick_place.object", &model)?;
        pc.place.validate("pick_place.place", &model)?;
        range("pick_place.payload_kg", pc.payload_kg, 0.0)?;
        pos("pick_place.grasp_pos_tol", pc.grasp_pos_tol)?;
        pos("pick_place.grasp_ori_tol", pc.grasp_ori_tol)?;
        pos("pick_place.place_pos_tol", pc.place_pos_tol)?;
        pos("pick_place.place_ori_tol", pc.place_ori_tol)?;
        pos("pick_place.reference_move_time", pc.reference_move_time)?;
        if !(pc.carry_delay.is_finite() && pc.carry_delay >= 0.0) {
            return Err(Error::config("pick_place.carry_delay", "must be >= 0"));
        }
        if !(pc.reference_settle_time.is_finite() && pc.reference_settle_time >= 0.0) {
            return Err(Error::config(
                "pick_place.reference_settle_time",
                "must be >= 0",
            ));
        }
        self.track.scenario.validate().map_err(|e| match e {
            Error::InvalidConfig { field, reason } => {
                Error::config(format!("track.scenario.{field}"), reason)
            }
            other => other,
        })?;
        pos("track.pos_tol", self.track.pos_tol)?;
        pos("track.ori_tol", self.track.ori_tol)?;
        let dt = 1.0 / self.physics_hz;
        let s = &self.track.scenario;
        if self.task == TaskKind::Track {
            for (name, t) in [("pick_time", s.pick_time), ("release_time", s.release_time)] {
                if ((t / dt) - (t / dt).round()).abs() > 1e-6 {
                    return Err(Error::config(
                        format!("track.scenario.{name}"),
                        "must fall on a physics step",
                    ));
                }
            }
        }
        Ok(())
    }
}

fn merge(base: &mut serde_json::Value, over: &serde_json::Value, path: &str) -> Result<()> {
    use serde_json::Value;
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            for (k, v) in o {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match b.get_mut(k) {
                    Some(slot) if slot.is_object() && v.is_object() => merge(slot, v, &p)?,
                    Some(slot) => *slot = v.clone(),
                    None => {
                        let known: Vec<&String> = b.keys().collect();
                        return Err(Error::config(
                            p,
                            format!("unknown option (known here: {known:?})"),
                        ));
                    }
                }
            }
            Ok(())
        }
        (_, _) if path.is_empty() => Err(Error::config("config", "overrides must be an object")),
        (b, o) => {
            *b = o.clone();
            Ok(())
        }
    }
}

fn scale_plant(p: &mut PlantConfig, mass: f64, inertia: f64) {
    p.body.mass *= mass;
    p.servo.mass *= mass;
    p.link1.mass *= mass;
    p.link2.mass *= mass;
    for row in p.body.inertia.iter_mut() {
        for v in row.iter_mut() {
            *v *= inertia;
        }
    }
    p.link1.inertia_transverse *= inertia;
    p.link1.inertia_axial *= inertia;
    p.link2.inertia_transverse *= inertia;
    p.link2.inertia_axial *= inertia;
}

/// Largest action latency (control steps).
pub const MAX_LATENCY: usize = 8;
/// Largest input delay (s).
pub const MAX_INPUT_DELAY_S: f64 = 0.1;
/// Largest action dimension (6 + gripper).
pub const MAX_ACT: usize = 7;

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

/// Names of the reward terms, in summation order.
pub const REWARD_TERMS: [&str; N_REWARD_TERMS] = [
    "pos", "ori", "effort", "smooth", "alive", "success", "crash", "grasp",
];

/// Number of reward terms.
pub const N_REWARD_TERMS: usize = 8;

/// Why an episode terminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The task succeeded.
    Success,
    /// The body went below `min_height`.
    Crash,
    /// Tilt above `max_tilt`.
    Tilt,
    /// Left the arena.
    OutOfBounds,
    /// The simulation diverged (non-finite or beyond the simulator's limits).
    Diverged,
    /// The object was released away from the place pose.
    Dropped,
}

impl Termination {
    /// Wire code of an optional reason (bindings and the gRPC protocol): −1 none, 0 success,
    /// 1 crash, 2 tilt, 3 out_of_bounds, 4 diverged, 5 dropped.
    pub fn code_of(t: Option<Termination>) -> i8 {
        match t {
            None => -1,
            Some(Termination::Success) => 0,
            Some(Termination::Crash) => 1,
            Some(Termination::Tilt) => 2,
            Some(Termination::OutOfBounds) => 3,
            Some(Termination::Diverged) => 4,
            Some(Termination::Dropped) => 5,
        }
    }

    /// Snake-case name.
    pub fn name(&self) -> &'static str {
        match self {
            Termination::Success => "success",
            Termination::Crash => "crash",
            Termination::Tilt => "tilt",
            Termination::OutOfBounds => "out_of_bounds",
            Termination::Diverged => "diverged",
            Termination::Dropped => "dropped",
        }
    }
}

/// Statistics of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Sum of rewards.
    pub ret: f64,
    /// Agent steps.
    pub length: u64,
    /// Whether the task succeeded.
    pub success: bool,
    /// Final position error (m).
    pub final_pos_err: f64,
    /// Final orientation error (rad).
    pub final_ori_err: f64,
    /// Time after which the error stayed within the task tolerance (s); NaN if it did not.
    pub settling_time: f64,
    /// RMS of the applied `[F1..F4, τ1, τ2]` over physics steps.
    pub effort_rms: f64,
    /// Total variation of the applied inputs per second (chattering).
    pub chattering: f64,
    /// RMS over physics steps of the applied inputs minus the hover inputs of the plant with
    /// what it holds (a quarter of the weight per rotor, no joint torque), over the six
    /// inputs.
    pub effort_above_hover_rms: f64,
    /// Largest excursion of the end-effector beyond its goal along the direction it came from
    /// (m, from where each goal appeared; 0 if it never passed one).
    pub overshoot: f64,
}

impl EpisodeStats {
    /// Names of [`EpisodeStats::to_array`]'s entries.
    pub const FIELDS: [&'static str; 10] = [
        "return",
        "length",
        "success",
        "final_pos_err",
        "final_ori_err",
        "settling_time",
        "effort_rms",
        "chattering",
        "effort_above_hover_rms",
        "overshoot",
    ];

    /// Width of [`EpisodeStats::to_array`].
    pub const WIDTH: usize = Self::FIELDS.len();

    /// The row of an episode that ended, or NaN everywhere (the bindings' and the
    /// protocol's encoding of "no episode ended here").
    pub fn row_or_nan(e: Option<&EpisodeStats>) -> [f64; Self::WIDTH] {
        e.map_or([f64::NAN; Self::WIDTH], EpisodeStats::to_array)
    }

    /// The statistics as a flat row (see [`EpisodeStats::FIELDS`]).
    pub fn to_array(&self) -> [f64; Self::WIDTH] {
        [
            self.ret,
            self.length as f64,
            f64::from(u8::from(self.success)),
            self.final_pos_err,
            self.final_ori_err,
            self.settling_time,
            self.effort_rms,
            self.chattering,
            self.effort_above_hover_rms,
            self.overshoot,
        ]
    }
}

/// What the reference policy's work costs per agent step ([`Env::reference_cost`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReferenceCost {
    /// The control-rate decision (ns).
    pub decision_ns: f64,
    /// One physics-rate controller call (ns).
    pub inner_call_ns: f64,
    /// Physics-rate controller calls per agent step.
    pub inner_calls: u32,
}

impl ReferenceCost {
    /// Everything per agent step (µs).
    pub fn total_us(&self) -> f64 {
        (self.decision_ns + f64::from(self.inner_calls) * self.inner_call_ns) / 1e3
    }
}

/// What one agent step produced besides observation and reward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInfo {
    /// Reward terms in [`REWARD_TERMS`] order.
    pub reward_terms: [f64; N_REWARD_TERMS],
    /// The reward (sum of the terms in order).
    pub reward: f64,
    /// Terminated, and why.
    pub termination: Option<Termination>,
    /// Truncated (time limit).
    pub truncated: bool,
    /// Whether the task has succeeded in this episode.
    pub success: bool,
    /// True end-effector position error to the current goal (m).
    pub pos_err: f64,
    /// True orientation error (rad).
    pub ori_err: f64,
    /// Set when the episode ended at this step.
    pub episode: Option<EpisodeStats>,
}

impl StepInfo {
    /// Terminated or truncated.
    pub fn done(&self) -> bool {
        self.termination.is_some() || self.truncated
    }
}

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

/// Configuration shared (read-only) by every env of a batch.
#[derive(Debug)]
pub struct EnvShared {
    /// The configuration.
    pub config: EnvConfig,
    /// The nominal plant.
    pub model: Arc<Model>,
    /// Spaces.
    pub spec: EnvSpec,
    substeps: u32,
    dt: f64,
    track_zeta: Vec<[f64; 6]>,
    track_seg_steps: Vec<u64>,
    track_pick_step: u64,
    track_release_step: u64,
    setpoint_move_time: f64,
}

impl EnvShared {
    /// Validates `config` and prepares what every env needs.
    pub fn new(config: EnvConfig) -> Result<Arc<Self>> {
        config.validate()?;
        let model = Arc::new(Model::new(config.plant.clone())?);
        let act_dim = 6 + usize::from(config.task.has_gripper());
        let action_names: Vec<String> = match config.action_mode {
            ActionMode::Motor => ["F1", "F2", "F3", "F4", "tau1", "tau2"],
            ActionMode::Dob => ["ddX", "ddY", "ddZ", "ddpsi", "ddtheta1", "ddtheta2"],
            ActionMode::Setpoint => ["X", "Y", "Z", "psi", "theta1", "theta2"],
        }
        .iter()
        .map(|s| s.to_string())
        .chain(config.task.has_gripper().then(|| "gripper".to_string()))
        .collect();
        let mut obs_names: Vec<String> = OBS_BASE_NAMES.iter().map(|s| s.to_string()).collect();
        obs_names.extend(action_names.iter().map(|a| format!("prev_{a}")));
        let (obs_low, obs_high) = observation_bounds(&config, act_dim);
        let dt = 1.0 / config.physics_hz;
        let substeps = config.substeps();
        let max_steps = (config.episode_seconds * config.control_hz)
            .round()
            .max(1.0) as u64;
        let s = &config.track.scenario;
        let step_at = |t: f64| (t / dt).round() as u64;
        let mut track_zeta = Vec::new();
        if config.task == TaskKind::Track {
            for (i, seg) in s.segments.iter().enumerate() {
                let (z, _) =
                    ik(&model, &seg.target.to_pose(), IkOptions::default()).map_err(|e| {
                        Error::config(
                            format!("track.scenario.segments[{i}].target"),
                            e.to_string(),
                        )
                    })?;
                track_zeta.push(z);
            }
        }
        let setpoint_move_time = config
            .actions
            .setpoint_move_time
            .unwrap_or(match config.task {
                TaskKind::Reach => config.reach.reference_move_time,
                TaskKind::PickPlace => config.pick_place.reference_move_time,
                TaskKind::Track => s.segments.first().map_or(5.0, |g| g.move_time),
            });
        Ok(Arc::new(Self {
            spec: EnvSpec {
                task: config.task,
                action_mode: config.action_mode,
                obs_dim: obs_names.len(),
                act_dim,
                obs_names,
                obs_low,
                obs_high,
                action_names,
                control_dt: config.control_dt(),
                max_steps,
                reward_terms: REWARD_TERMS.iter().map(|s| s.to_string()).collect(),
            },
            track_seg_steps: s.segments.iter().map(|g| step_at(g.start)).collect(),
            track_pick_step: step_at(s.pick_time),
            track_release_step: step_at(s.release_time),
            track_zeta,
            model,
            substeps,
            dt,
            setpoint_move_time,
            config,
        }))
    }
}

/// Bounds of every observation entry: the arena (episodes end at its faces; 1 m margin for
/// the measurement noise and the arm), angles, unit vectors, the simulator's divergence
/// limits for the rates, and [0, 1] or [−1, 1] for flags and actions.
fn observation_bounds(cfg: &EnvConfig, act_dim: usize) -> (Vec<f32>, Vec<f32>) {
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

#[derive(Debug, Clone, PartialEq)]
enum TaskState {
    Reach {
        goal: Pose,
        goal_zeta: [f64; 6],
        in_tol_since: Option<f64>,
    },
    PickPlace {
        object: Pose,
        object_zeta: [f64; 6],
        place: Pose,
        place_zeta: [f64; 6],
        mass: f64,
        held: bool,
        /// The goal has moved on to the place pose (`carry_delay` after the grasp).
        carrying: bool,
        grasped_at: f64,
        placed: bool,
        ref_closed: bool,
        ref_in_tol_since: Option<f64>,
    },
    Track {
        segment: usize,
    },
}

#[derive(Debug, Clone, PartialEq, Default)]
struct Accum {
    ret: f64,
    effort_sq: f64,
    /// Σ mean((u − u_hover)²) over physics steps.
    effort_hover_sq: f64,
    tv: f64,
    /// The goal position the approach direction belongs to, and that direction (unit, from
    /// the end-effector where the goal appeared).
    goal_pos: [f64; 3],
    approach: [f64; 3],
    /// Largest excursion beyond the goal along the approach direction (m).
    overshoot: f64,
    n_phys: u64,
    last_u: Option<[f64; 6]>,
    last_violation: Option<f64>,
    /// Track: per segment (sum pos err, sum ori err, count) over its last second.
    seg_final: Vec<(f64, f64, u32)>,
}

/// One environment.
#[derive(Debug, Clone)]
pub struct Env {
    shared: Arc<EnvShared>,
    index: u64,
    model: Arc<Model>,
    sim: Sim,
    ctrl: Controller,
    planner: ZetaTrajectory,
    inner: ZetaTrajectory,
    setpoint: [f64; 6],
    noise_rng: Rng,
    task_rng: Rng,
    /// Payload, wind and delay draws (a domain of their own: they never shift the episodes).
    dist_rng: Rng,
    noise_std: f64,
    /// The latest physics-rate measurement (what the 1 kHz loops see).
    q_meas: [f64; 8],
    /// The measurement over the last control period (the least-squares line through its
    /// physics-rate samples, read at the last one: [`PeriodFit`]), what the observation and
    /// the control-rate reference policies see.
    q_obs: [f64; 8],
    /// Velocity estimates over the last control period (mean of the 1 kHz filter's; in
    /// `motor` mode the control-rate reference controller's).
    v_obs: [f64; 8],
    /// The task's object held (kg) and the unknown extra payload (kg).
    task_payload: f64,
    extra_payload: f64,
    /// Mean wind and gust (m/s, world frame).
    wind_mean: Vector3<f64>,
    wind_gust: Vector3<f64>,
    /// Input delay line (oldest at `delay_head`); empty without a delay.
    delay: Vec<Inputs>,
    delay_head: usize,
    phys_step: u64,
    steps: u64,
    prev_action: [f64; MAX_ACT],
    latency: usize,
    queue: [[f64; MAX_ACT]; MAX_LATENCY + 1],
    wind: Vector3<f64>,
    gust: Vector3<f64>,
    task: TaskState,
    success: bool,
    acc: Accum,
    ref_action: [f64; MAX_ACT],
}

impl Env {
    /// A new env `index` of a batch, reset with `seed`.
    pub fn new(shared: Arc<EnvShared>, index: u64, seed: u64) -> Result<Self> {
        let model = shared.model.clone();
        let x0 = State::at_rest(
            Vector3::new(0.0, 0.0, 1.0),
            0.0,
            [std::f64::consts::FRAC_PI_2, 0.0],
        );
        let sim = Sim::new(
            model.clone(),
            SimConfig {
                dt: shared.dt,
                ..SimConfig::default()
            },
            x0,
        )?;
        let q0 = x0.q_paper();
        let ctrl = Controller::new(
            ControllerKind::Dob,
            &shared.config.gains,
            &shared.config.fmrlc,
            &model,
            &q0,
            0.0,
        )?;
        let hold = ZetaTrajectory::hold([q0[0], q0[1], q0[2], q0[5], q0[6], q0[7]]);
        let stream = shared.config.seed_stream;
        let mut env = Self {
            model,
            sim,
            ctrl,
            planner: hold,
            inner: hold,
            setpoint: hold.end(),
            noise_rng: Rng::derive(seed, 2 * index, stream.episode_domain()),
            task_rng: Rng::derive(seed, 2 * index + 1, stream.episode_domain()),
            dist_rng: Rng::derive(seed, 2 * index, stream.disturbance_domain()),
            noise_std: 0.0,
            q_meas: q0,
            q_obs: q0,
            v_obs: [0.0; 8],
            task_payload: 0.0,
            extra_payload: 0.0,
            wind_mean: Vector3::zeros(),
            wind_gust: Vector3::zeros(),
            delay: Vec::new(),
            delay_head: 0,
            phys_step: 0,
            steps: 0,
            prev_action: [0.0; MAX_ACT],
            latency: 0,
            queue: [[0.0; MAX_ACT]; MAX_LATENCY + 1],
            wind: Vector3::zeros(),
            gust: Vector3::zeros(),
            task: TaskState::Track { segment: 0 },
            success: false,
            acc: Accum::default(),
            ref_action: [0.0; MAX_ACT],
            shared,
            index,
        };
        env.reset(None)?;
        Ok(env)
    }

    /// The shared configuration.
    pub fn shared(&self) -> &Arc<EnvShared> {
        &self.shared
    }
    /// The spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.shared.spec
    }
    /// The simulator.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }
    /// Simulated time since reset (s).
    pub fn time(&self) -> f64 {
        self.phys_step as f64 * self.shared.dt
    }
    /// Agent steps since reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// The current goal pose of the end-effector.
    pub fn goal(&self) -> Pose {
        match &self.task {
            TaskState::Reach { goal, .. } => *goal,
            TaskState::PickPlace {
                object,
                place,
                carrying,
                placed,
                ..
            } => {
                if *carrying || *placed {
                    *place
                } else {
                    *object
                }
            }
            TaskState::Track { segment } => self.shared.config.track.scenario.segments[*segment]
                .target
                .to_pose(),
        }
    }
    /// The current goal in ζ space `[X, Y, Z, ψ, θ1, θ2]` (the IK of [`Env::goal`]).
    pub fn goal_zeta(&self) -> [f64; 6] {
        match &self.task {
            TaskState::Reach { goal_zeta, .. } => *goal_zeta,
            TaskState::PickPlace {
                object_zeta,
                place_zeta,
                carrying,
                placed,
                ..
            } => {
                if *carrying || *placed {
                    *place_zeta
                } else {
                    *object_zeta
                }
            }
            TaskState::Track { segment } => self.shared.track_zeta[*segment],
        }
    }
    /// The object's pose if one exists and is not held (`PickPlace-v1`), and the place pose.
    pub fn object_and_place(&self) -> Option<(Option<Pose>, Pose)> {
        match &self.task {
            TaskState::PickPlace {
                object,
                place,
                held,
                ..
            } => Some(((!held).then_some(*object), *place)),
            _ => None,
        }
    }
    /// Whether the task's object is held (an unknown extra payload does not count).
    pub fn payload_held(&self) -> bool {
        self.task_payload > 0.0
    }

    /// Holds `kg` of the task's object (0 releases it); the extra payload stays.
    fn set_task_payload(&mut self, kg: f64) {
        self.task_payload = kg;
        // Both are validated non-negative and finite, so this cannot fail.
        let _ = self.sim.set_payload(kg + self.extra_payload);
    }

    /// Resets the episode; with `seed`, first re-derives this env's generators from
    /// `(seed, index)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        if let Some(s) = seed {
            let stream = self.shared.config.seed_stream;
            self.noise_rng = Rng::derive(s, 2 * self.index, stream.episode_domain());
            self.task_rng = Rng::derive(s, 2 * self.index + 1, stream.episode_domain());
            self.dist_rng = Rng::derive(s, 2 * self.index, stream.disturbance_domain());
        }
        let sh = self.shared.clone();
        let cfg = &sh.config;
        let r = &cfg.randomization;
        let rng = &mut self.task_rng;
        let draw = |rng: &mut Rng, v: [f64; 2]| {
            if v[0] < v[1] {
                rng.uniform_in(v[0], v[1])
            } else {
                v[0]
            }
        };
        // Domain randomisation.
        let ms = draw(rng, r.mass_scale);
        let is = draw(rng, r.inertia_scale);
        // A certain lag draws nothing, so that switching it on keeps the episodes.
        let lag = r.motor_lag_probability >= 1.0
            || (r.motor_lag_probability > 0.0 && rng.uniform() < r.motor_lag_probability);
        let tm = draw(rng, r.motor_time_constant);
        self.model = if ms != 1.0 || is != 1.0 || lag {
            let mut p = cfg.plant.clone();
            scale_plant(&mut p, ms, is);
            p.rotors.motor_lag = lag;
            p.rotors.motor_time_constant = tm;
            Arc::new(Model::new(p)?)
        } else {
            sh.model.clone()
        };
        let wind = draw(rng, r.wind_force);
        self.wind = if wind > 0.0 {
            let a = rng.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
            Vector3::new(wind * a.cos(), wind * a.sin(), 0.0)
        } else {
            Vector3::zeros()
        };
        self.gust = Vector3::zeros();
        self.noise_std = if cfg.noise.enabled {
            cfg.noise.std * draw(rng, r.noise_scale)
        } else {
            0.0
        };
        self.latency = if r.latency_steps[0] < r.latency_steps[1] {
            let span = u64::from(r.latency_steps[1] - r.latency_steps[0] + 1);
            r.latency_steps[0] as usize + (rng.next_u64() % span) as usize
        } else {
            r.latency_steps[0] as usize
        };

        // Task: initial state and goals.
        let center = cfg.limits.arena_center;
        let (x0, task) = match cfg.task {
            TaskKind::Reach | TaskKind::PickPlace => {
                let p = [
                    center[0] + rng.uniform_in(-0.5, 0.5),
                    center[1] + rng.uniform_in(-0.5, 0.5),
                    center[2] + rng.uniform_in(-0.3, 0.3),
                ];
                let psi = rng.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
                let t1 = std::f64::consts::FRAC_PI_2 + rng.uniform_in(-0.5, 0.5);
                let t2 = rng.uniform_in(-0.5, 0.5);
                let x0 = State::at_rest(Vector3::from(p), psi, [t1, t2]);
                let task = if cfg.task == TaskKind::Reach {
                    let (goal, goal_zeta) = cfg.reach.goal.sample(&self.model, p, rng);
                    TaskState::Reach {
                        goal,
                        goal_zeta,
                        in_tol_since: None,
                    }
                } else {
                    let pc = &cfg.pick_place;
                    let (object, object_zeta) = pc.object.sample(&self.model, p, rng);
                    let (place, place_zeta) = pc.place.sample(
                        &self.model,
                        [object_zeta[0], object_zeta[1], object_zeta[2]],
                        rng,
                    );
                    let mass = draw(rng, pc.payload_kg);
                    TaskState::PickPlace {
                        object,
                        object_zeta,
                        place,
                        place_zeta,
                        mass,
                        held: false,
                        carrying: false,
                        grasped_at: 0.0,
                        placed: false,
                        ref_closed: false,
                        ref_in_tol_since: None,
                    }
                };
                (x0, task)
            }
            TaskKind::Track => {
                let s = &cfg.track.scenario;
                (
                    State::at_rest(
                        Vector3::from(s.initial_position),
                        s.initial_yaw,
                        s.initial_joints,
                    ),
                    TaskState::Track { segment: 0 },
                )
            }
        };
        self.sim = Sim::new(
            self.model.clone(),
            SimConfig {
                dt: sh.dt,
                ..SimConfig::default()
            },
            x0,
        )?;
        // Disturbances, from their own generator (always the same draws).
        let d = &mut self.dist_rng;
        let lerp = |v: [f64; 2], u: f64| v[0] + (v[1] - v[0]) * u;
        self.extra_payload = lerp(r.payload_kg, d.uniform());
        let speed = lerp(r.wind_speed, d.uniform());
        let heading = d.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
        self.wind_mean = Vector3::new(speed * heading.cos(), speed * heading.sin(), 0.0);
        self.wind_gust = Vector3::zeros();
        let delay = (lerp(r.input_delay_s, d.uniform()) * cfg.physics_hz).round() as usize;
        let hover = Inputs {
            rotor: [sh.model.total_mass(0.0) * sh.model.config.gravity / 4.0; 4],
            joint: [0.0; 2],
        };
        self.delay.clear();
        self.delay.resize(delay, hover);
        self.delay_head = 0;
        self.set_task_payload(0.0);
        self.phys_step = 0;
        self.steps = 0;
        self.success = false;
        self.prev_action = [0.0; MAX_ACT];
        self.queue = [[0.0; MAX_ACT]; MAX_LATENCY + 1];
        self.task = task;
        let z0 = x0.q_paper();
        let zeta0 = [z0[0], z0[1], z0[2], z0[5], z0[6], z0[7]];
        self.planner = match &self.task {
            TaskState::Reach { goal_zeta, .. } => {
                ZetaTrajectory::new(zeta0, *goal_zeta, 0.0, cfg.reach.reference_move_time)
            }
            TaskState::PickPlace { object_zeta, .. } => {
                ZetaTrajectory::new(zeta0, *object_zeta, 0.0, cfg.pick_place.reference_move_time)
            }
            TaskState::Track { .. } => ZetaTrajectory::hold(zeta0),
        };
        self.inner = ZetaTrajectory::hold(zeta0);
        self.setpoint = [f64::NAN; 6];
        let mut seg_final = std::mem::take(&mut self.acc.seg_final);
        seg_final.clear();
        seg_final.resize(
            if cfg.task == TaskKind::Track {
                sh.track_zeta.len()
            } else {
                0
            },
            (0.0, 0.0, 0),
        );
        let goal = self.goal();
        let ee = self.ee_true();
        self.acc = Accum {
            seg_final,
            goal_pos: goal.pos.into(),
            approach: unit_or_zero(goal.pos - ee.pos).into(),
            ..Accum::default()
        };
        self.apply_schedule();
        self.q_meas = self.measure();
        self.q_obs = self.q_meas;
        let gains = if cfg.action_mode == ActionMode::Motor {
            cfg.reference.motor_gains.clone()
        } else {
            cfg.gains.clone()
        };
        let kind = if cfg.action_mode == ActionMode::Setpoint {
            cfg.controller
        } else {
            ControllerKind::Dob
        };
        // The controllers are designed on the nominal plant and know only the task's payload
        // (none at reset), never the randomised plant or an unknown payload.
        self.ctrl = Controller::new(
            kind,
            &gains,
            &cfg.fmrlc,
            &sh.model,
            &self.q_meas,
            self.task_payload,
        )?;
        self.v_obs = self.ctrl.velocity_estimates();
        self.update_reference();
        Ok(())
    }

    fn measure(&mut self) -> [f64; 8] {
        let mut q = self.sim.state().q_paper();
        if self.noise_std > 0.0 || self.shared.config.noise.enabled {
            let mean = self.shared.config.noise.mean;
            for v in q.iter_mut() {
                *v += mean + self.noise_std * self.noise_rng.normal();
            }
        }
        q
    }

    /// Track schedule at the current physics step: segment changes and payload events.
    fn apply_schedule(&mut self) {
        let sh = &self.shared;
        if sh.config.task != TaskKind::Track {
            return;
        }
        let k = self.phys_step;
        if let Some(i) = sh.track_seg_steps.iter().position(|&s| s == k) {
            self.task = TaskState::Track { segment: i };
            let t = k as f64 * sh.dt;
            self.planner = ZetaTrajectory::new(
                self.planner.end(),
                sh.track_zeta[i],
                t,
                sh.config.track.scenario.segments[i].move_time,
            );
        }
        let payload = if k == sh.track_pick_step {
            Some(sh.config.track.scenario.payload_kg)
        } else {
            (k == sh.track_release_step).then_some(0.0)
        };
        if let Some(kg) = payload {
            self.set_task_payload(kg);
        }
    }

    fn ee_true(&self) -> Pose {
        self.sim.ee_pose()
    }

    /// Decodes a setpoint action into ζ.
    fn decode_setpoint(&self, a: &[f64]) -> [f64; 6] {
        let (c, h) = self.setpoint_box();
        std::array::from_fn(|k| c[k] + a[k] * h[k])
    }

    fn setpoint_box(&self) -> ([f64; 6], [f64; 6]) {
        let l = &self.shared.config.limits;
        let j = &self.model.config.joints;
        let mid = |r: [f64; 2]| 0.5 * (r[0] + r[1]);
        let half = |r: [f64; 2]| 0.5 * (r[1] - r[0]);
        (
            [
                l.arena_center[0],
                l.arena_center[1],
                l.arena_center[2],
                0.0,
                mid(j.theta1_range),
                mid(j.theta2_range),
            ],
            [
                l.arena_half[0],
                l.arena_half[1],
                l.arena_half[2],
                std::f64::consts::PI,
                half(j.theta1_range),
                half(j.theta2_range),
            ],
        )
    }

    fn decode_motor(&self, a: &[f64]) -> Inputs {
        let r = &self.model.config.rotors;
        let tl = self.model.config.joints.torque_limit;
        Inputs {
            rotor: std::array::from_fn(|i| {
                r.thrust_min + 0.5 * (a[i] + 1.0) * (r.thrust_max - r.thrust_min)
            }),
            joint: [a[4] * tl, a[5] * tl],
        }
    }

    /// Advances one agent step with `action` (length `act_dim`, finite; clipped to [−1, 1])
    /// and writes the observation. Must not be called on a finished episode.
    pub fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepInfo {
        let sh = self.shared.clone();
        let cfg = &sh.config;
        let na = sh.spec.act_dim;
        let mut a = [0.0f64; MAX_ACT];
        for (dst, src) in a.iter_mut().zip(action.iter().take(na)) {
            *dst = if src.is_finite() {
                f64::from(*src).clamp(-1.0, 1.0)
            } else {
                0.0
            };
        }
        // Action latency: the action applied now is the one given `latency` steps ago.
        let applied = if self.latency > 0 {
            self.queue.copy_within(1..=self.latency, 0);
            self.queue[self.latency] = a;
            self.queue[0]
        } else {
            a
        };
        let dt = sh.dt;
        // The controllers run on the nominal plant (see `reset`).
        let model = sh.model.clone();
        let motor = self.decode_motor(&applied);
        let qdd: [f64; 6] = std::array::from_fn(|k| applied[k] * cfg.actions.acc_scale[k]);
        if cfg.action_mode == ActionMode::Setpoint {
            let sp = self.decode_setpoint(&applied);
            if sp != self.setpoint {
                let t = self.time();
                self.inner =
                    ZetaTrajectory::from_state(&self.inner.eval(t), sp, t, sh.setpoint_move_time);
                self.setpoint = sp;
            }
        }
        let gripper_closed = cfg.task.has_gripper() && applied[6] > 0.0;

        let r = &cfg.randomization;
        let wind_on = r.wind_speed[1] > 0.0 || r.wind_gust_std > 0.0;
        let mut diverged = false;
        // The period's measurements (ψ unwrapped from the first) and velocity estimates.
        let mut samples = PeriodFit::new(self.q_meas[5]);
        let mut v_sum = [0.0f64; 8];
        let mut v_count = 0u32;
        for _ in 0..sh.substeps {
            let t = self.time();
            let u = match cfg.action_mode {
                ActionMode::Motor => motor,
                ActionMode::Dob => {
                    self.ctrl
                        .step_acceleration(&model, &self.q_meas, &qdd, dt)
                        .inputs
                }
                ActionMode::Setpoint => {
                    self.ctrl
                        .step(&model, &self.q_meas, &self.inner.eval(t), dt)
                        .inputs
                }
            };
            if cfg.action_mode != ActionMode::Motor {
                for (s, v) in v_sum.iter_mut().zip(self.ctrl.velocity_estimates()) {
                    *s += v;
                }
                v_count += 1;
            }
            let u = self.delayed(u);
            let applied_u = self.sim.applied_inputs(&u).to_array();
            self.accumulate_inputs(&applied_u);
            if cfg.task == TaskKind::Track {
                self.accumulate_track(t);
            }
            let mut force = self.wind + self.gust;
            if wind_on {
                let air = self.wind_mean + self.wind_gust - self.sim.state().vel_world();
                force += r.drag_area * air.norm() * air;
            }
            let ext = Wrench {
                force_world: force,
                torque_world: Vector3::zeros(),
            };
            if self.sim.step(&u, &ext).is_err() {
                diverged = true;
                break;
            }
            self.phys_step += 1;
            self.apply_schedule();
            self.q_meas = self.measure();
            samples.add(&self.q_meas);
        }
        if let Some(q) = samples.last() {
            self.q_obs = q;
        }
        if v_count > 0 {
            self.v_obs = v_sum.map(|v| v / f64::from(v_count));
        }
        self.steps += 1;
        // Gusts (Ornstein–Uhlenbeck at the control rate): force (N) and wind speed (m/s).
        let dtc = sh.spec.control_dt;
        let decay = (-dtc / r.gust_time_constant).exp();
        if r.gust_std > 0.0 {
            let k = r.gust_std * (1.0 - decay * decay).sqrt();
            self.gust.x = self.gust.x * decay + k * self.task_rng.normal();
            self.gust.y = self.gust.y * decay + k * self.task_rng.normal();
        }
        if r.wind_gust_std > 0.0 {
            let k = r.wind_gust_std * (1.0 - decay * decay).sqrt();
            self.wind_gust.x = self.wind_gust.x * decay + k * self.dist_rng.normal();
            self.wind_gust.y = self.wind_gust.y * decay + k * self.dist_rng.normal();
        }

        // Task logic at the step boundary, on the true state.
        let mut terms = [0.0f64; N_REWARD_TERMS];
        let mut termination = None;
        let ee = self.ee_true();
        let t = self.time();
        match &mut self.task {
            TaskState::Reach {
                goal, in_tol_since, ..
            } => {
                let rc = &cfg.reach;
                let (pe, oe) = (
                    (ee.pos - goal.pos).norm(),
                    rotation_angle(&ee.rot, &goal.rot),
                );
                if pe < rc.pos_tol && oe < rc.ori_tol {
                    let since = *in_tol_since.get_or_insert(t - sh.spec.control_dt);
                    if !self.success && t - since >= rc.hold_time - 1e-9 {
                        self.success = true;
                        terms[5] = cfg.reward.success;
                        if rc.terminate_on_success {
                            termination = Some(Termination::Success);
                        }
                    }
                } else {
                    *in_tol_since = None;
                }
            }
            TaskState::PickPlace {
                object,
                place,
                place_zeta,
                mass,
                held,
                carrying,
                grasped_at,
                placed,
                ..
            } => {
                let pc = &cfg.pick_place;
                let mut payload = None;
                if !*held && !*placed && gripper_closed {
                    let (pe, oe) = (
                        (ee.pos - object.pos).norm(),
                        rotation_angle(&ee.rot, &object.rot),
                    );
                    if pe < pc.grasp_pos_tol && oe < pc.grasp_ori_tol {
                        *held = true;
                        *grasped_at = t;
                        payload = Some(*mass);
                        terms[7] = cfg.reward.grasp;
                    }
                } else if *held && !gripper_closed {
                    let (pe, oe) = (
                        (ee.pos - place.pos).norm(),
                        rotation_angle(&ee.rot, &place.rot),
                    );
                    *held = false;
                    payload = Some(0.0);
                    if pe < pc.place_pos_tol && oe < pc.place_ori_tol {
                        *placed = true;
                        self.success = true;
                        terms[5] = cfg.reward.success;
                        if pc.terminate_on_success {
                            termination = Some(Termination::Success);
                        }
                    } else {
                        *carrying = false;
                        termination = Some(Termination::Dropped);
                    }
                }
                // The goal moves on to the place pose `carry_delay` after the grasp.
                if *held && !*carrying && t - *grasped_at >= pc.carry_delay - 1e-9 {
                    *carrying = true;
                    self.planner = ZetaTrajectory::from_state(
                        &self.planner.eval(t),
                        *place_zeta,
                        t,
                        pc.reference_move_time,
                    );
                }
                if let Some(kg) = payload {
                    self.set_task_payload(kg);
                }
            }
            TaskState::Track { .. } => {}
        }
        let goal = self.goal();
        let pos_err = (ee.pos - goal.pos).norm();
        let ori_err = rotation_angle(&ee.rot, &goal.rot);
        let tol = match cfg.task {
            TaskKind::Reach => (cfg.reach.pos_tol, cfg.reach.ori_tol),
            TaskKind::PickPlace => (cfg.pick_place.place_pos_tol, cfg.pick_place.place_ori_tol),
            TaskKind::Track => (cfg.track.pos_tol, cfg.track.ori_tol),
        };
        if pos_err >= tol.0 || ori_err >= tol.1 {
            self.acc.last_violation = Some(t);
        }
        let goal_pos: [f64; 3] = goal.pos.into();
        if goal_pos != self.acc.goal_pos {
            self.acc.goal_pos = goal_pos;
            self.acc.approach = unit_or_zero(goal.pos - ee.pos).into();
        }
        let beyond = (ee.pos - goal.pos).dot(&Vector3::from(self.acc.approach));
        self.acc.overshoot = self.acc.overshoot.max(beyond);

        // Safety terminations (they override success only if it did not already happen).
        if termination.is_none() {
            let x = self.sim.state();
            let l = &cfg.limits;
            let p = x.pos_world();
            let tilt = x.rot_world_body()[(2, 2)].clamp(-1.0, 1.0).acos();
            termination = if diverged || !x.is_finite() {
                Some(Termination::Diverged)
            } else if p.z < l.min_height {
                Some(Termination::Crash)
            } else if tilt > l.max_tilt {
                Some(Termination::Tilt)
            } else if (0..3).any(|k| (p[k] - l.arena_center[k]).abs() > l.arena_half[k]) {
                Some(Termination::OutOfBounds)
            } else {
                None
            };
            if termination.is_some() {
                terms[6] = -cfg.reward.crash;
            }
        }
        if termination == Some(Termination::Dropped) {
            terms[6] = -cfg.reward.crash;
        }
        let truncated = termination.is_none() && self.steps >= sh.spec.max_steps;
        if cfg.task == TaskKind::Track && truncated {
            self.success = self.track_success();
        }

        // Reward.
        let w = &cfg.reward;
        if terms[6] != 0.0 {
            // A failure costs at least what the rest of the episode would have cost at the
            // error it ended with, so that ending an episode early never pays.
            let remaining = sh.spec.max_steps.saturating_sub(self.steps) as f64;
            terms[6] -= remaining * (w.pos * pos_err + w.ori * ori_err);
        }
        let inv = 1.0 / na as f64;
        let (mut eff, mut smooth) = (0.0, 0.0);
        for k in 0..na {
            eff += a[k] * a[k];
            smooth += (a[k] - self.prev_action[k]) * (a[k] - self.prev_action[k]);
        }
        terms[0] = -w.pos * pos_err;
        terms[1] = -w.ori * ori_err;
        terms[2] = -w.effort * eff * inv;
        terms[3] = -w.smooth * smooth * inv;
        terms[4] = w.alive;
        let reward = terms.iter().fold(0.0, |s, v| s + v);
        self.acc.ret += reward;
        self.prev_action = a;

        self.update_reference_gripper();
        self.update_reference();
        let done = termination.is_some() || truncated;
        let episode = done.then(|| self.episode_stats(pos_err, ori_err));
        self.observe(obs);
        StepInfo {
            reward_terms: terms,
            reward,
            termination,
            truncated,
            success: self.success,
            pos_err,
            ori_err,
            episode,
        }
    }

    /// The command that reaches the plant now: `cmd` itself, or with an input delay the one
    /// given that many physics steps ago.
    fn delayed(&mut self, cmd: Inputs) -> Inputs {
        if self.delay.is_empty() {
            return cmd;
        }
        let out = std::mem::replace(&mut self.delay[self.delay_head], cmd);
        self.delay_head = (self.delay_head + 1) % self.delay.len();
        out
    }

    fn accumulate_inputs(&mut self, u: &[f64; 6]) {
        // Hover inputs of the true plant with what it holds: a quarter of the weight per
        // rotor, no joint torque (the arm hanging is the rest configuration).
        let hover = self.model.total_mass(self.sim.payload()) * self.model.config.gravity / 4.0;
        let a = &mut self.acc;
        a.effort_sq += u.iter().map(|v| v * v).sum::<f64>() / 6.0;
        a.effort_hover_sq += u
            .iter()
            .enumerate()
            .map(|(k, v)| if k < 4 { (v - hover).powi(2) } else { v * v })
            .sum::<f64>()
            / 6.0;
        if let Some(l) = a.last_u {
            a.tv += u
                .iter()
                .zip(l.iter())
                .map(|(x, y)| (x - y).abs())
                .sum::<f64>();
        }
        a.last_u = Some(*u);
        a.n_phys += 1;
    }

    fn accumulate_track(&mut self, t: f64) {
        let sh = &self.shared;
        let TaskState::Track { segment } = self.task else {
            return;
        };
        let segs = &sh.config.track.scenario.segments;
        let end = segs
            .get(segment + 1)
            .map_or(sh.config.episode_seconds, |s| s.start);
        if t >= end - 1.0 - 1e-9 {
            let ee = self.ee_true();
            let goal = segs[segment].target.to_pose();
            let e = &mut self.acc.seg_final[segment];
            e.0 += (ee.pos - goal.pos).norm();
            e.1 += rotation_angle(&ee.rot, &goal.rot);
            e.2 += 1;
        }
    }

    /// Track: mean error over every segment's last second within the tolerances.
    fn track_success(&self) -> bool {
        let c = &self.shared.config.track;
        self.acc.seg_final.iter().all(|(p, o, n)| {
            *n > 0 && p / f64::from(*n) < c.pos_tol && o / f64::from(*n) < c.ori_tol
        })
    }

    /// Per-segment mean final errors of `Track-v1` so far (m, rad).
    pub fn track_final_errors(&self) -> Vec<(f64, f64)> {
        self.acc
            .seg_final
            .iter()
            .map(|(p, o, n)| {
                if *n > 0 {
                    (p / f64::from(*n), o / f64::from(*n))
                } else {
                    (f64::NAN, f64::NAN)
                }
            })
            .collect()
    }

    fn episode_stats(&self, pos_err: f64, ori_err: f64) -> EpisodeStats {
        let a = &self.acc;
        let dur = self.time().max(1e-9);
        let settling = match a.last_violation {
            None => 0.0,
            Some(t) if t + 1e-9 < self.time() => t + self.shared.spec.control_dt,
            Some(_) => f64::NAN,
        };
        EpisodeStats {
            ret: a.ret,
            length: self.steps,
            success: self.success,
            final_pos_err: pos_err,
            final_ori_err: ori_err,
            settling_time: settling,
            effort_rms: (a.effort_sq / a.n_phys.max(1) as f64).sqrt(),
            chattering: a.tv / dur,
            effort_above_hover_rms: (a.effort_hover_sq / a.n_phys.max(1) as f64).sqrt(),
            overshoot: a.overshoot,
        }
    }

    /// Writes the observation of the current measured state.
    pub fn observe(&self, obs: &mut [f32]) {
        let sh = &self.shared;
        let q = &self.q_obs;
        let c = sh.config.limits.arena_center;
        let v = self.v_obs;
        let ee = fk(&sh.model, q);
        let goal = self.goal();
        let rerr = Rotation3::from_matrix_unchecked(goal.rot * ee.rot.transpose()).scaled_axis();
        let mut o = [0.0f64; OBS_BASE];
        o[0] = q[0] - c[0];
        o[1] = q[1] - c[1];
        o[2] = q[2] - c[2];
        o[3] = q[3];
        o[4] = q[4];
        o[5] = q[5].sin();
        o[6] = q[5].cos();
        o[7] = q[6];
        o[8] = q[7];
        o[9..17].copy_from_slice(&v);
        for k in 0..3 {
            o[17 + k] = ee.pos[k] - c[k];
            o[20 + k] = ee.rot[(k, 0)];
            o[23 + k] = ee.rot[(k, 1)];
            o[26 + k] = goal.pos[k] - ee.pos[k];
            o[29 + k] = goal.rot[(k, 0)];
            o[32 + k] = goal.rot[(k, 1)];
            o[35 + k] = rerr[k];
        }
        o[38] = f64::from(u8::from(self.payload_held()));
        o[39] = 1.0 - self.steps as f64 / sh.spec.max_steps as f64;
        let gz = self.goal_zeta();
        let zeta = [q[0], q[1], q[2], q[5], q[6], q[7]];
        for k in 0..6 {
            o[40 + k] = gz[k] - zeta[k];
        }
        o[43] = crate::kinematics::wrap_angle(o[43]);
        for (dst, src) in obs.iter_mut().zip(o.iter()) {
            *dst = *src as f32;
        }
        for (dst, src) in obs[OBS_BASE..].iter_mut().zip(self.prev_action.iter()) {
            *dst = *src as f32;
        }
    }

    /// Wall time of the analytic reference policy's work for one agent step in this env's
    /// action mode, measured on copies of this env (nothing here changes), on the calling
    /// thread: the median over 5 blocks of `calls` calls of the control-rate decision, and of
    /// one physics-rate controller call (the DOB inner loop in `dob` mode, the trajectory and
    /// the whole tracking controller in `setpoint` mode, none in `motor` mode, where the
    /// decision is the whole DOB at the control rate). A learned policy in the same mode
    /// pays the same physics-rate calls besides its own decision.
    pub fn reference_cost(&self, calls: usize) -> ReferenceCost {
        use std::hint::black_box;
        use std::time::Instant;
        let calls = calls.max(1);
        let median_ns = |mut f: Box<dyn FnMut() + '_>| {
            let mut blocks: Vec<f64> = (0..5)
                .map(|_| {
                    let t0 = Instant::now();
                    for _ in 0..calls {
                        f();
                    }
                    t0.elapsed().as_nanos() as f64 / calls as f64
                })
                .collect();
            blocks.sort_by(f64::total_cmp);
            blocks[2]
        };
        let mut env = self.clone();
        let decision_ns = median_ns(Box::new(|| {
            env.update_reference_gripper();
            env.update_reference();
            black_box(&env.ref_action);
        }));
        let sh = &self.shared;
        let model = sh.model.clone();
        let dt = sh.dt;
        let q = self.q_meas;
        let t = self.time();
        let mut ctrl = self.ctrl.clone();
        let qdd: [f64; 6] =
            std::array::from_fn(|k| self.ref_action[k] * sh.config.actions.acc_scale[k]);
        let (inner_call_ns, inner_calls) = match sh.config.action_mode {
            ActionMode::Motor => (0.0, 0),
            ActionMode::Dob => (
                median_ns(Box::new(|| {
                    black_box(ctrl.step_acceleration(&model, black_box(&q), &qdd, dt));
                })),
                sh.substeps,
            ),
            ActionMode::Setpoint => {
                let inner = self.inner;
                (
                    median_ns(Box::new(|| {
                        let r = inner.eval(black_box(t));
                        black_box(ctrl.step(&model, black_box(&q), &r, dt));
                    })),
                    sh.substeps,
                )
            }
        };
        ReferenceCost {
            decision_ns,
            inner_call_ns,
            inner_calls,
        }
    }

    /// The analytic reference policy's action in this env's action mode, computed from the
    /// same measured state the agent sees, at the current step boundary.
    pub fn reference_action(&self, out: &mut [f32]) {
        for (dst, src) in out
            .iter_mut()
            .zip(self.ref_action.iter().take(self.shared.spec.act_dim))
        {
            *dst = src.clamp(-1.0, 1.0) as f32;
        }
    }

    /// Computes the reference action at the step boundary (once per step, whether or not
    /// anyone reads it, so it never changes the episode).
    fn update_reference(&mut self) {
        let sh = self.shared.clone();
        let cfg = &sh.config;
        let t = self.time();
        let reference = self.planner.eval(t);
        let mut a = [0.0f64; MAX_ACT];
        match cfg.action_mode {
            ActionMode::Motor => {
                // The DOB controller sampled at the control rate on the agent's observation.
                let o = self
                    .ctrl
                    .step(&sh.model, &self.q_obs, &reference, sh.spec.control_dt);
                self.v_obs = self.ctrl.velocity_estimates();
                let r = &self.model.config.rotors;
                for i in 0..4 {
                    a[i] = 2.0 * (o.inputs.rotor[i] - r.thrust_min) / (r.thrust_max - r.thrust_min)
                        - 1.0;
                }
                let tl = self.model.config.joints.torque_limit;
                a[4] = o.inputs.joint[0] / tl;
                a[5] = o.inputs.joint[1] / tl;
            }
            ActionMode::Dob => {
                // Outer PD of eq. (20) at the control rate on the measurement and velocity
                // estimates over the control period (what the agent observes).
                let q = &self.q_obs;
                let v = &self.v_obs;
                let zeta = [q[0], q[1], q[2], q[5], q[6], q[7]];
                let v = [v[0], v[1], v[2], v[5], v[6], v[7]];
                for k in 0..6 {
                    let mut e = reference.0[k] - zeta[k];
                    if k == 3 {
                        e = crate::kinematics::wrap_angle(e);
                    }
                    let qdd = reference.2[k]
                        + cfg.reference.dob_kp[k] * e
                        + cfg.reference.dob_kd[k] * (reference.1[k] - v[k]);
                    a[k] = qdd / cfg.actions.acc_scale[k];
                }
            }
            ActionMode::Setpoint => {
                let (c, h) = self.setpoint_box();
                let mut goal = self.planner.end();
                goal[3] = crate::kinematics::wrap_angle(goal[3]);
                for k in 0..6 {
                    a[k] = (goal[k] - c[k]) / h[k];
                }
            }
        }
        if cfg.task.has_gripper() {
            a[6] = self.reference_gripper();
        }
        self.ref_action = a;
    }

    /// PickPlace reference grasp/release decision from the measured end-effector pose,
    /// updated at every step boundary (so it does not depend on whether anyone asks).
    fn update_reference_gripper(&mut self) {
        let sh = self.shared.clone();
        let pc = &sh.config.pick_place;
        let t = self.time();
        let ee = fk(&sh.model, &self.q_obs);
        let TaskState::PickPlace {
            object,
            place,
            held,
            placed,
            ref_closed,
            ref_in_tol_since,
            ..
        } = &mut self.task
        else {
            return;
        };
        if *placed {
            *ref_closed = false;
            return;
        }
        let (target, pos_tol, ori_tol) = if *held {
            (place, pc.place_pos_tol, pc.place_ori_tol)
        } else {
            (object, pc.grasp_pos_tol, pc.grasp_ori_tol)
        };
        let within = (ee.pos - target.pos).norm() < 0.75 * pos_tol
            && rotation_angle(&ee.rot, &target.rot) < 0.75 * ori_tol;
        if within {
            let since = *ref_in_tol_since.get_or_insert(t);
            if t - since >= pc.reference_settle_time - 1e-9 {
                *ref_closed = !*held;
            }
        } else {
            *ref_in_tol_since = None;
        }
    }

    fn reference_gripper(&self) -> f64 {
        match &self.task {
            TaskState::PickPlace {
                ref_closed: true, ..
            } => 1.0,
            _ => -1.0,
        }
    }
}

/// `v / |v|`, or zero for a (near-)zero vector.
fn unit_or_zero(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 1e-12 { v / n } else { Vector3::zeros() }
}

/// The measurement of one control period from its physics-rate samples: the least-squares
/// line through them, read at the last sample. Unbiased while the state moves at constant
/// rate (a plain mean lags by half a period, which destabilises the 50 Hz loops), with
/// `√((4n − 2)/(n(n + 1)))` of one sample's noise (0.43 for n = 20). ψ is unwrapped from
/// the period's first sample so that angles near ±π fit as one line.
struct PeriodFit {
    psi_ref: f64,
    sum: [f64; 8],
    sum_j: [f64; 8],
    n: u32,
}

impl PeriodFit {
    fn new(psi_ref: f64) -> Self {
        Self {
            psi_ref,
            sum: [0.0; 8],
            sum_j: [0.0; 8],
            n: 0,
        }
    }

    fn add(&mut self, q: &[f64; 8]) {
        self.n += 1;
        let j = f64::from(self.n);
        for k in 0..8 {
            let v = if k == 5 {
                self.psi_ref + crate::kinematics::wrap_angle(q[5] - self.psi_ref)
            } else {
                q[k]
            };
            self.sum[k] += v;
            self.sum_j[k] += j * v;
        }
    }

    /// The fitted value at the last sample; `None` without samples.
    fn last(&self) -> Option<[f64; 8]> {
        if self.n == 0 {
            return None;
        }
        let n = f64::from(self.n);
        let jm = 0.5 * (n + 1.0);
        let sjj = n * (n * n - 1.0) / 12.0;
        let mut q = [0.0; 8];
        for k in 0..8 {
            let mean = self.sum[k] / n;
            let slope = if sjj > 0.0 {
                (self.sum_j[k] - jm * self.sum[k]) / sjj
            } else {
                0.0
            };
            q[k] = mean + slope * (n - jm);
        }
        q[5] = crate::kinematics::wrap_angle(q[5]);
        Some(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_fit_is_exact_on_ramps_and_across_the_yaw_wrap() {
        let mut f = PeriodFit::new(3.1);
        let mut last = [0.0; 8];
        for j in 1..=20 {
            let t = f64::from(j) * 1e-3;
            // ψ runs from 3.1 past π, so the wrapped samples jump to −π.
            let psi = crate::kinematics::wrap_angle(3.1 + 2.0 * t);
            last = [
                1.0 + 0.5 * t,
                -2.0 * t,
                3.0,
                0.1 * t,
                0.0,
                psi,
                1.5 - t,
                0.2,
            ];
            f.add(&last);
        }
        let q = f.last().unwrap();
        for k in 0..8 {
            assert!(
                (q[k] - last[k]).abs() < 1e-12,
                "{k}: {} vs {}",
                q[k],
                last[k]
            );
        }
        assert!(PeriodFit::new(0.0).last().is_none());
    }
}
