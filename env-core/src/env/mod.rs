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
//! `pos + ori + effort + smooth + alive + success + crash + grasp + precision`
//! ([`REWARD_TERMS`]), each reported in the step info; their sum in that order is the reward,
//! exactly.
//!
//! # Termination and truncation
//! Terminated: success (if configured), crash (body below `min_height`), tilt above
//! `max_tilt`, out of the arena, a diverging simulation, or a dropped object. Truncated: the
//! time limit. The reason is reported.
//!
//! # Layout
//! `config` (what defines an env), `spec` (the spaces), `action` (decoding, the input delay
//! line), `measurement` (the control period's measurement), `randomization` (an episode's plant
//! and disturbance draws), `reward` (the terms), `termination`, `stats` (episode statistics),
//! `reference` (the analytic reference policy); this file holds the env itself, its step and
//! its saved state ([`Env`] = shared part + `EnvData`).
//!
//! # Step phases
//! An agent step is `begin_step` (the action decoded, the set point moved), then per 1 kHz
//! substep `substep_inputs` (controller, actuator delay and saturation, the task's events,
//! wind), the RK4 step and `after_physics` (divergence checks, schedule, measurement), then
//! `end_step` (task logic, terminations, reward, observation). [`Env::step`] runs them for one
//! env; [`Env::step_group`] for up to four with the RK4 steps in one group of SIMD lanes
//! ([`crate::dynamics::group`]), bit for bit the same.

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

mod action;
mod config;
mod measurement;
mod randomization;
mod reference;
mod reward;
mod spec;
mod stats;
mod termination;

pub use config::{
    ActionMode, ActionScaling, EnvConfig, ErrorIntegral, Limits, MAX_ACT, MAX_INPUT_DELAY_S,
    MAX_LATENCY, MotorCenter, NoiseSettings, ObservationConfig, Randomization, ReferenceConfig,
    RewardWeights, SeedStream,
};
pub use reference::ReferenceCost;
pub use reward::{N_REWARD_TERMS, REWARD_TERMS, RewardTerms};
pub use spec::{
    DISTURBANCE_ENTRIES, EnvSpec, FINE_ERROR_ENTRIES, FINE_HEADING_ENTRIES, HEADING_ENTRIES,
    INTEGRAL_ENTRIES, INTEGRAL_HEADING_NAMES, OBS_BASE, OBS_BASE_NAMES, OBS_LAYOUT, ObsEntry,
    PRIVILEGED_ENTRIES,
};
pub use stats::EpisodeStats;
pub use termination::Termination;

use crate::math;
use measurement::{PeriodFit, unit_or_zero};
use randomization::{draw_disturbances, draw_plant};
use spec::observation_bounds;
use stats::Accum;

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use nalgebra::Vector3;

use crate::control::{Controller, ControllerKind, ZetaTrajectory, replanning_lag};
use crate::dynamics::group::{self, GROUP, PlantLanes};
use crate::dynamics::{Actuation, Inputs, ModelAt, State, Wrench};
use crate::error::{Error, Result};
use crate::kinematics::{
    Pose, fk, nearest_rotation_vector, nearest_turn, rotation_angle, rotation_vector, wrap_angle,
    zeta_of,
};
use crate::lanes::Lanes;
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::Schedule;
use crate::sim::PreparedStep;
use crate::sim::{Sim, SimConfig};
use crate::task::{StepCtx, TaskKind, TaskState};

/// What one agent step produced besides observation and reward.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StepInfo {
    /// Reward terms in [`REWARD_TERMS`] order.
    pub reward_terms: RewardTerms,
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
    /// `Track-v1`'s timeline.
    schedule: Option<Schedule>,
    setpoint_move_time: f64,
    /// How far ahead of a moving goal the `setpoint`-mode reference sets its set points: the
    /// re-planning lag of its quintics ([`crate::control::replanning_lag`]).
    setpoint_lead: f64,
}

impl EnvShared {
    /// Validates `config` and prepares what every env needs.
    pub fn new(config: EnvConfig) -> Result<Arc<Self>> {
        config.validate()?;
        let model = Arc::new(Model::new(config.plant.clone())?);
        // In `residual` mode the gripper follows the reference, as the DOB's does.
        let gripper = config.task.has_gripper() && config.action_mode != ActionMode::Residual;
        let sigma = config.actions.residual_sigma_scale.is_some();
        let act_dim = 6 + usize::from(gripper) + 2 * usize::from(sigma);
        let action_names: Vec<String> = match config.action_mode {
            ActionMode::Motor => ["F1", "F2", "F3", "F4", "tau1", "tau2"],
            ActionMode::Dob => ["ddX", "ddY", "ddZ", "ddpsi", "ddtheta1", "ddtheta2"],
            ActionMode::Setpoint => ["X", "Y", "Z", "psi", "theta1", "theta2"],
            ActionMode::Residual => [
                "res_ddX",
                "res_ddY",
                "res_ddZ",
                "res_ddpsi",
                "res_ddtheta1",
                "res_ddtheta2",
            ],
        }
        .iter()
        .map(|s| s.to_string())
        .chain(gripper.then(|| "gripper".to_string()))
        .chain(
            sigma
                .then_some(["res_ddphi", "res_ddtheta"])
                .into_iter()
                .flatten()
                .map(str::to_string),
        )
        .collect();
        let mut obs_names: Vec<String> = OBS_BASE_NAMES.iter().map(|s| s.to_string()).collect();
        obs_names.extend(action_names.iter().map(|a| format!("prev_{a}")));
        for section in spec::Section::of(&config) {
            obs_names.extend(section.names(&action_names));
        }
        let (obs_low, obs_high) = observation_bounds(&config, act_dim);
        let dt = 1.0 / config.physics_hz;
        let substeps = config.substeps();
        let max_steps = (config.episode_seconds * config.control_hz)
            .round()
            .max(1.0) as u64;
        let schedule = if config.task == TaskKind::Track {
            Some(
                Schedule::new(&config.track.scenario, &model, dt).map_err(|e| match e {
                    Error::InvalidConfig { field, reason } => {
                        Error::config(format!("track.scenario.{field}"), reason)
                    }
                    other => other,
                })?,
            )
        } else {
            None
        };
        let setpoint_move_time = config
            .actions
            .setpoint_move_time
            .unwrap_or_else(|| config.task.reference_move_time(&config));
        let setpoint_lead = replanning_lag(setpoint_move_time, config.control_dt());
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
            schedule,
            model,
            substeps,
            dt,
            setpoint_move_time,
            setpoint_lead,
            config,
        }))
    }
}

/// One environment: the batch's shared, read-only part ([`EnvShared`], Pinocchio's model)
/// and everything a step changes ([`EnvData`], its data).
#[derive(Debug, Clone)]
pub struct Env {
    shared: Arc<EnvShared>,
    index: u64,
    data: EnvData,
}

/// Everything of an [`Env`] that a step or a reset changes: what
/// [`Batch::state`](crate::batch::Batch::state) saves and restores, bit for bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EnvData {
    /// This episode's plant (randomised, or the nominal one).
    #[serde(with = "crate::model::arc_by_config")]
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
    /// This episode's sensor-noise scale (0 without noise): of the noise's mean and its
    /// standard deviation alike.
    noise_scale: f64,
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
    delay_head: u32,
    phys_step: u64,
    steps: u64,
    /// The previous action (f32: every action is clipped and rounded to f32 on the way in).
    prev_action: [f32; MAX_ACT],
    /// `observation.error_integral`'s integral (m·s, rad·s; zero without it).
    err_int: [f64; 6],
    /// `actions.residual_washout`'s low-pass of the correction (m/s², rad/s²; zero without it).
    #[serde(default)]
    res_lp: [f64; 6],
    /// The same for `actions.residual_sigma_scale`'s two corrections (rad/s²).
    #[serde(default)]
    res_lp_sigma: [f64; 2],
    /// `observation.continuous_angles`' last observed `rx_err … rz_err` and `dpsi_goal_q`
    /// (rad; zero without it).
    #[serde(default)]
    angle_err: ([f64; 3], f64),
    /// Action latency (control steps, ≤ [`MAX_LATENCY`]).
    latency: u32,
    /// One past the physics step of the task's latest payload event (grasp, release, the
    /// schedule's pick or release); 0 before the first (1, the reset's step, with
    /// `actions.residual_gate_at_reset`). What `actions.residual_gate` opens at.
    #[serde(default)]
    event_step: u32,
    /// The latency's action queue (f32, like `prev_action`).
    queue: [[f32; MAX_ACT]; MAX_LATENCY + 1],
    wind: Vector3<f64>,
    gust: Vector3<f64>,
    task: TaskState,
    success: bool,
    acc: Accum,
    /// The reference action (unclipped; f32 like every action, whose clip to [−1, 1] it
    /// commutes with). In `residual` mode its gripper entry is what the gripper follows.
    ref_action: [f32; MAX_ACT],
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
        let hold = ZetaTrajectory::hold(zeta_of(&q0));
        let stream = shared.config.seed_stream;
        // A placeholder until the reset below draws the first episode.
        let (_, task) = TaskState::reset(&shared.config, &model, &mut Rng::new(0, 0));
        let mut env = Self {
            data: EnvData {
                model,
                sim,
                ctrl,
                planner: hold,
                inner: hold,
                setpoint: hold.end(),
                noise_rng: Rng::derive(seed, 2 * index, stream.episode_domain()),
                task_rng: Rng::derive(seed, 2 * index + 1, stream.episode_domain()),
                dist_rng: Rng::derive(seed, 2 * index, stream.disturbance_domain()),
                noise_scale: 0.0,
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
                prev_action: [0.0f32; MAX_ACT],
                err_int: [0.0; 6],
                res_lp: [0.0; 6],
                res_lp_sigma: [0.0; 2],
                angle_err: ([0.0; 3], 0.0),
                latency: 0,
                event_step: 0,
                queue: [[0.0f32; MAX_ACT]; MAX_LATENCY + 1],
                wind: Vector3::zeros(),
                gust: Vector3::zeros(),
                task,
                success: false,
                acc: Accum::default(),
                ref_action: [0.0; MAX_ACT],
            },
            shared,
            index,
        };
        env.reset(None)?;
        Ok(env)
    }

    /// What a step changes (saved by [`crate::batch::Batch::state`]).
    pub(crate) fn data(&self) -> &EnvData {
        &self.data
    }

    /// Env `index` of a batch of `shared`, continuing from saved `data`. The data is checked
    /// against the configuration so that a state from another configuration cannot index
    /// out of range later.
    pub(crate) fn from_data(shared: Arc<EnvShared>, index: u64, data: EnvData) -> Result<Self> {
        let cfg = &shared.config;
        let bad = |why: &str| Err(Error::input("state", why.to_string()));
        if data.task.kind() != cfg.task {
            return bad("holds another task than the configuration's");
        }
        let kind = if cfg.action_mode == ActionMode::Setpoint {
            cfg.controller
        } else {
            ControllerKind::Dob
        };
        if data.ctrl.kind() != kind {
            return bad("holds another controller than the configuration's");
        }
        if data.latency as usize > MAX_LATENCY
            || (data.delay_head as usize >= data.delay.len() && data.delay_head != 0)
        {
            return bad("holds an input delay line out of range");
        }
        Ok(Self {
            shared,
            index,
            data,
        })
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
        &self.data.sim
    }
    /// The controller running under the agent (the DOB or FMRLC; in `motor` mode the
    /// reference's).
    pub fn controller(&self) -> &Controller {
        &self.data.ctrl
    }
    /// The last 1 kHz measurement of the paper's coordinates `q` (what the controller saw).
    pub fn measured_q(&self) -> [f64; 8] {
        self.data.q_meas
    }
    /// Simulated time since reset (s).
    pub fn time(&self) -> f64 {
        self.data.phys_step as f64 * self.shared.dt
    }
    /// Agent steps since reset.
    pub fn steps(&self) -> u64 {
        self.data.steps
    }
    /// The current goal pose of the end-effector.
    pub fn goal(&self) -> Pose {
        self.data.task.goal(self.shared.schedule.as_ref()).0
    }
    /// The current goal in ζ space `[X, Y, Z, ψ, θ1, θ2]` (the IK of [`Env::goal`]).
    pub fn goal_zeta(&self) -> [f64; 6] {
        self.data.task.goal(self.shared.schedule.as_ref()).1
    }
    /// The object's pose if one exists and is not held (`PickPlace-v1`), and the place pose.
    pub fn object_and_place(&self) -> Option<(Option<Pose>, Pose)> {
        self.data.task.object_and_place()
    }
    /// Whether the task's object is held (an unknown extra payload does not count).
    pub fn payload_held(&self) -> bool {
        self.data.task_payload > 0.0
    }

    /// A payload event of the task (a grasp, a release, a schedule's pick or drop): holds
    /// `kg` of the object from now on and records the current physics step, from which
    /// `actions.residual_gate` opens.
    fn payload_event(&mut self, kg: f64) {
        self.set_task_payload(kg);
        self.data.event_step = u32::try_from(self.data.phys_step + 1).unwrap_or(u32::MAX);
    }

    /// `actions.residual_gate = [open, fade]`: the factor on the `residual` correction at
    /// the current time — 1 up to `open` s after the latest payload event, then a half cosine
    /// down to 0 over `fade` s; 0 before the first event (1 without the option; with
    /// `residual_gate_at_reset` the reset is the first event).
    fn residual_gate(&self) -> f64 {
        let Some([open, fade]) = self.shared.config.actions.residual_gate else {
            return 1.0;
        };
        let Some(since) = self.since_event() else {
            return 0.0;
        };
        if since <= open {
            1.0
        } else if since >= open + fade {
            0.0
        } else {
            0.5 * (1.0 + math::cos(std::f64::consts::PI * (since - open) / fade))
        }
    }

    /// The time (s) from the latest payload event to the coming physics step, none before
    /// the first.
    pub(super) fn since_event(&self) -> Option<f64> {
        (self.data.event_step != 0).then(|| {
            (self.data.phys_step + 1 - u64::from(self.data.event_step)) as f64 * self.shared.dt
        })
    }

    /// Holds `kg` of the task's object (0 releases it); the extra payload stays.
    fn set_task_payload(&mut self, kg: f64) {
        self.data.task_payload = kg;
        // Both are validated non-negative and finite, so this cannot fail.
        let _ = self.data.sim.set_payload(kg + self.data.extra_payload);
    }

    /// Resets the episode; with `seed`, first re-derives this env's generators from
    /// `(seed, index)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        if let Some(s) = seed {
            let stream = self.shared.config.seed_stream;
            self.data.noise_rng = Rng::derive(s, 2 * self.index, stream.episode_domain());
            self.data.task_rng = Rng::derive(s, 2 * self.index + 1, stream.episode_domain());
            self.data.dist_rng = Rng::derive(s, 2 * self.index, stream.disturbance_domain());
        }
        let sh = self.shared.clone();
        let cfg = &sh.config;
        let r = &cfg.randomization;
        let rng = &mut self.data.task_rng;
        let plant = draw_plant(cfg, &sh.model, rng)?;
        self.data.model = plant.model;
        self.data.wind = plant.wind_force;
        self.data.gust = Vector3::zeros();
        self.data.noise_scale = plant.noise_scale;
        // At most MAX_LATENCY (validated).
        self.data.latency = plant.latency as u32;

        // Task: initial state and goals.
        let (x0, task) = TaskState::reset(cfg, &self.data.model, rng);
        self.data.sim = Sim::new(
            self.data.model.clone(),
            SimConfig {
                dt: sh.dt,
                ..SimConfig::default()
            },
            x0,
        )?;
        // Disturbances, from their own generator (always the same draws).
        let d = draw_disturbances(r, cfg.physics_hz, &mut self.data.dist_rng);
        self.data.extra_payload = d.extra_payload;
        self.data.wind_mean = d.wind_mean;
        self.data.wind_gust = Vector3::zeros();
        let delay = d.delay_steps;
        let hover = Inputs {
            rotor: [sh.model.total_mass(0.0) * sh.model.config.gravity / 4.0; 4],
            joint: [0.0; 2],
        };
        self.data.delay.clear();
        self.data.delay.resize(delay, hover);
        self.data.delay_head = 0;
        self.set_task_payload(0.0);
        self.data.phys_step = 0;
        self.data.steps = 0;
        self.data.success = false;
        self.data.prev_action = [0.0f32; MAX_ACT];
        self.data.err_int = [0.0; 6];
        self.data.res_lp = [0.0; 6];
        // `residual_gate_at_reset`: the reset is an event at physics step 0.
        self.data.event_step = u32::from(cfg.actions.residual_gate_at_reset);
        self.data.res_lp_sigma = [0.0; 2];
        self.data.queue = [[0.0f32; MAX_ACT]; MAX_LATENCY + 1];
        self.data.task = task;
        let z0 = x0.q_paper();
        let zeta0 = zeta_of(&z0);
        self.data.planner = self.data.task.plan(cfg, zeta0);
        self.data.inner = ZetaTrajectory::hold(zeta0);
        self.data.setpoint = [f64::NAN; 6];
        let goal = self.goal();
        let ee = self.ee_true();
        self.data.acc = Accum {
            goal_pos: goal.pos.into(),
            approach: unit_or_zero(goal.pos - ee.pos).into(),
            ..Accum::default()
        };
        self.apply_schedule();
        self.data.q_meas = self.measure();
        self.data.q_obs = self.data.q_meas;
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
        self.data.ctrl = Controller::new(
            kind,
            &gains,
            &cfg.fmrlc,
            &sh.model,
            &self.data.q_meas,
            self.data.task_payload,
        )?;
        self.data.v_obs = self.data.ctrl.velocity_estimates();
        self.update_reference();
        self.follow_angle_errors(true);
        Ok(())
    }

    fn measure(&mut self) -> [f64; 8] {
        let mut q = self.data.sim.state().q_paper();
        let noise = &self.shared.config.noise;
        if noise.enabled {
            // The scale multiplies the bias and the spread alike (a scale of exactly 1, the
            // default, leaves both as configured, bit for bit).
            let s = self.data.noise_scale;
            let (mean, std) = (noise.mean * s, noise.std * s);
            for v in q.iter_mut() {
                *v += mean + std * self.data.noise_rng.normal();
            }
        }
        q
    }

    /// The task's schedule at the current physics step (`Track-v1`'s segments and payload).
    fn apply_schedule(&mut self) {
        let k = self.data.phys_step;
        let schedule = self.shared.schedule.as_ref();
        if let Some(kg) = self
            .data
            .task
            .after_physics_step(k, schedule, &mut self.data.planner)
        {
            self.payload_event(kg);
        }
    }

    fn ee_true(&self) -> Pose {
        self.data.sim.ee_pose()
    }

    /// Advances one agent step with `action` (length `act_dim`, finite; clipped to [−1, 1])
    /// and writes the observation. Must not be called on a finished episode.
    pub fn step(&mut self, action: &[f32], obs: &mut [f32]) -> StepInfo {
        let mut plan = self.begin_step(action);
        let sh = plan.sh.clone();
        for _ in 0..sh.substeps {
            let (u, ext) = self.substep_inputs(&sh, &mut plan);
            let stepped = match self.data.sim.prepare_step(&u) {
                Ok(p) => {
                    let next = self.data.sim.integrate(&p, &ext);
                    self.after_physics(&mut plan, next, &p)
                }
                Err(_) => false,
            };
            if !stepped {
                plan.diverged = true;
                break;
            }
        }
        self.end_step(plan, obs)
    }

    /// Steps the envs of `envs` whose `active` flag is set, as [`Env::step`] would one by
    /// one — bit for bit — but with their 1 kHz physics in one group of SIMD lanes
    /// ([`crate::dynamics::group`]): `actions` and `obs` hold a row per env of `envs`,
    /// `infos` receives the active envs' step infos. At most [`GROUP`] envs, of one
    /// configuration (a batch's; envs of different ones step one by one, with the first
    /// active env's row sizes).
    pub fn step_group(
        envs: &mut [Env],
        active: &[bool],
        actions: &[f32],
        obs: &mut [f32],
        infos: &mut [StepInfo],
    ) {
        assert!(envs.len() <= GROUP && active.len() == envs.len());
        let Some(first) = active.iter().position(|a| *a) else {
            return;
        };
        let (ad, od) = (
            envs[first].shared.spec.act_dim,
            envs[first].shared.spec.obs_dim,
        );
        // One configuration (a batch's envs share it) and one physics step for the group.
        let same_physics = envs.iter().zip(active).all(|(e, a)| {
            !*a || Arc::ptr_eq(&e.shared, &envs[first].shared)
                && e.data.sim.config().dt == envs[first].data.sim.config().dt
                && e.data.sim.config().gravity == envs[first].data.sim.config().gravity
        });
        if active.iter().filter(|a| **a).count() < 2 || !same_physics {
            for (i, e) in envs.iter_mut().enumerate() {
                if active[i] {
                    infos[i] = e.step(&actions[i * ad..][..ad], &mut obs[i * od..][..od]);
                }
            }
            return;
        }
        let mut plans: [Option<StepPlan>; GROUP] = std::array::from_fn(|_| None);
        for (i, e) in envs.iter_mut().enumerate() {
            if active[i] {
                plans[i] = Some(e.begin_step(&actions[i * ad..][..ad]));
            }
        }
        let (dt, gravity) = {
            let c = envs[first].data.sim.config();
            (c.dt, c.gravity)
        };
        let sh = envs[first].shared.clone();
        let mut lanes: Option<([(usize, u64); GROUP], PlantLanes<GROUP>)> = None;
        for _ in 0..sh.substeps {
            let mut prepared: [Option<(PreparedStep, Wrench)>; GROUP] = [None; GROUP];
            for (i, e) in envs.iter_mut().enumerate() {
                let Some(plan) = plans[i].as_mut().filter(|p| !p.diverged) else {
                    continue;
                };
                let (u, ext) = e.substep_inputs(&sh, plan);
                match e.data.sim.prepare_step(&u) {
                    Ok(p) => prepared[i] = Some((p, ext)),
                    Err(_) => plan.diverged = true,
                }
            }
            let Some(lead) = prepared.iter().position(Option::is_some) else {
                break;
            };
            // Spare lanes (envs not stepping) repeat the lead env; their results are dropped.
            let src: [usize; GROUP] = std::array::from_fn(|l| {
                if prepared.get(l).is_some_and(Option::is_some) {
                    l
                } else {
                    lead
                }
            });
            let key = src.map(|i| {
                let sim = &envs[i].data.sim;
                (Arc::as_ptr(sim.model()) as usize, sim.payload().to_bits())
            });
            if lanes.as_ref().is_none_or(|(k, _)| *k != key) {
                let plants = src.map(|i| {
                    let sim = &envs[i].data.sim;
                    ModelAt {
                        model: sim.model(),
                        payload_kg: sim.payload(),
                    }
                });
                lanes = Some((key, PlantLanes::new(&plants)));
            }
            let Some((_, plant)) = lanes.as_ref() else {
                break;
            };
            let x = group::to_lanes(&src.map(|i| *envs[i].data.sim.state()));
            let step = |i: usize| prepared[i].as_ref().map(|(p, _)| p);
            let u: [Actuation<Lanes<GROUP>>; 3] = std::array::from_fn(|k| {
                group::actuation(&src.map(|i| step(i).map_or(Inputs::default(), |p| p.inputs[k])))
            });
            let ext = group::ext_wrench(
                &src.map(|i| prepared[i].as_ref().map_or(Wrench::default(), |(_, w)| *w)),
            );
            let (next, ok) = group::rk4_lanes(plant, &x, &u, &ext, dt, gravity);
            for (i, e) in envs.iter_mut().enumerate() {
                let (Some((p, _)), Some(plan)) = (prepared[i].as_ref(), plans[i].as_mut()) else {
                    continue;
                };
                let lane = ok.0[i].then(|| group::lane_state(&next, i));
                if !e.after_physics(plan, lane, p) {
                    plan.diverged = true;
                }
            }
        }
        for (i, e) in envs.iter_mut().enumerate() {
            if let Some(plan) = plans[i].take() {
                infos[i] = e.end_step(plan, &mut obs[i * od..][..od]);
            }
        }
    }

    /// The start of an agent step: the action decoded, the reference set point moved, the
    /// period's accumulators opened.
    fn begin_step(&mut self, action: &[f32]) -> StepPlan {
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
        let applied = if self.data.latency > 0 {
            let latency = self.data.latency as usize;
            self.data.queue.copy_within(1..=latency, 0);
            // Exact: `a` holds f32 values clipped to [−1, 1].
            self.data.queue[latency] = a.map(|v| v as f32);
            self.data.queue[0].map(f64::from)
        } else {
            a
        };
        let motor = self.decode_motor(&applied);
        let qdd: [f64; 6] = std::array::from_fn(|k| applied[k] * cfg.actions.acc_scale[k]);
        let mut residual: [f64; 6] =
            std::array::from_fn(|k| applied[k] * cfg.actions.residual_scale[k]);
        // The σ corrections follow the six ζ ones in the action.
        let mut sigma_residual = cfg
            .actions
            .residual_sigma_scale
            .filter(|_| cfg.action_mode == ActionMode::Residual)
            .map(|s| [applied[6] * s[0], applied[7] * s[1]]);
        if let (ActionMode::Residual, Some(tau)) = (cfg.action_mode, cfg.actions.residual_washout) {
            // Washout: y = x − lp, then lp ← lp + α (x − lp), α = 1 − e^(−Δt/τ).
            let alpha = -math::exp_m1(-sh.spec.control_dt / tau);
            let washout = |r: &mut [f64], lp: &mut [f64]| {
                for (r, lp) in r.iter_mut().zip(lp.iter_mut()) {
                    let x = *r;
                    *r = x - *lp;
                    *lp += alpha * (x - *lp);
                }
            };
            washout(&mut residual, &mut self.data.res_lp);
            if let Some(r) = sigma_residual.as_mut() {
                washout(r, &mut self.data.res_lp_sigma);
            }
        }
        if cfg.action_mode == ActionMode::Residual && cfg.actions.residual_heading_frame {
            // Heading frame to world: turned by +ψ, the yaw of the agent's observation (that
            // of `observation.heading_frame`).
            [residual[0], residual[1]] =
                spec::Heading::of(self.data.q_obs[5]).to_world([residual[0], residual[1]]);
        }
        if cfg.action_mode == ActionMode::Residual && cfg.actions.residual_gate.is_some() {
            let g = self.residual_gate();
            for r in residual
                .iter_mut()
                .chain(sigma_residual.iter_mut().flatten())
            {
                *r *= g;
            }
        }
        // `residual` mode sets the reference's set point exactly as a `setpoint`-mode agent
        // acting with the reference action (clipped, in f32) would.
        let set_by = match cfg.action_mode {
            ActionMode::Setpoint => Some(applied),
            ActionMode::Residual => {
                let sp = self.reference_setpoint_action();
                Some(std::array::from_fn(|k| {
                    sp.get(k).map_or(0.0, |v| as_action(*v))
                }))
            }
            _ => None,
        };
        if let Some(set_by) = set_by {
            let sp = self.decode_setpoint(&set_by);
            if sp != self.data.setpoint {
                let t = self.time();
                self.data.inner = ZetaTrajectory::from_state(
                    &self.data.inner.eval(t),
                    sp,
                    t,
                    sh.setpoint_move_time,
                );
                self.data.setpoint = sp;
            }
        }
        let gripper_closed = cfg.task.has_gripper()
            && if cfg.action_mode == ActionMode::Residual {
                self.data.ref_action[6].clamp(-1.0, 1.0) > 0.0
            } else {
                applied[6] > 0.0
            };

        let r = &cfg.randomization;
        let wind_on = r.wind_speed[1] > 0.0 || r.wind_gust_std > 0.0;
        // The period's measurements (ψ unwrapped from the first) and velocity estimates.
        let samples = PeriodFit::new(self.data.q_meas[5]);
        StepPlan {
            sh: sh.clone(),
            a,
            motor,
            qdd,
            residual,
            sigma_residual,
            gripper_closed,
            wind_on,
            diverged: false,
            samples,
            v_sum: [0.0; 8],
            v_count: 0,
        }
    }

    /// One 1 kHz substep up to the physics: the controller's command (in every mode but
    /// `motor`), the actuator delay and saturation, the task's events, the wind.
    fn substep_inputs(&mut self, sh: &EnvShared, plan: &mut StepPlan) -> (Inputs, Wrench) {
        let cfg = &sh.config;
        let dt = sh.dt;
        // The controllers run on the nominal plant (see `reset`).
        let model = &sh.model;
        let r = &cfg.randomization;
        let t = self.time();
        let u = match cfg.action_mode {
            ActionMode::Motor => plan.motor,
            ActionMode::Dob => {
                self.data
                    .ctrl
                    .step_acceleration(model, &self.data.q_meas, &plan.qdd, dt)
                    .inputs
            }
            ActionMode::Setpoint => {
                self.data
                    .ctrl
                    .step(model, &self.data.q_meas, &self.data.inner.eval(t), dt)
                    .inputs
            }
            ActionMode::Residual => {
                let r = self.data.inner.eval(t);
                self.data
                    .ctrl
                    .step_residual(
                        model,
                        &self.data.q_meas,
                        &r,
                        &plan.residual,
                        plan.sigma_residual.as_ref(),
                        dt,
                    )
                    .inputs
            }
        };
        if cfg.action_mode != ActionMode::Motor {
            for (s, v) in plan
                .v_sum
                .iter_mut()
                .zip(self.data.ctrl.velocity_estimates())
            {
                *s += v;
            }
            plan.v_count += 1;
        }
        // Saturated once: what the plant applies, for the statistics and the step.
        let u = self.delayed(u).saturated(&self.data.model);
        let applied_u = self.data.sim.applied_saturated(&u).to_array();
        self.accumulate_inputs(&applied_u);
        self.data.task.before_physics_step(cfg, t, &self.data.sim);
        let mut force = self.data.wind + self.data.gust;
        if plan.wind_on {
            let air = self.data.wind_mean + self.data.wind_gust - self.data.sim.state().vel_world();
            force += r.drag_area * air.norm() * air;
        }
        let ext = Wrench {
            force_world: force,
            torque_world: Vector3::zeros(),
        };
        (u, ext)
    }

    /// One substep after the physics: the sim takes the integrated state (false: it
    /// diverged), the schedule and the measurements move on.
    fn after_physics(
        &mut self,
        plan: &mut StepPlan,
        next: Option<State>,
        p: &PreparedStep,
    ) -> bool {
        if self.data.sim.finish_step(next, p).is_err() {
            return false;
        }
        self.data.phys_step += 1;
        self.apply_schedule();
        self.data.q_meas = self.measure();
        plan.samples.add(&self.data.q_meas);
        true
    }

    /// The end of an agent step: observation, task logic, terminations and reward.
    fn end_step(&mut self, plan: StepPlan, obs: &mut [f32]) -> StepInfo {
        let StepPlan {
            sh,
            a,
            gripper_closed,
            diverged,
            samples,
            v_sum,
            v_count,
            ..
        } = plan;
        let cfg = &sh.config;
        let na = sh.spec.act_dim;
        let r = &cfg.randomization;
        if let Some(q) = samples.last() {
            self.data.q_obs = q;
        }
        if v_count > 0 {
            self.data.v_obs = v_sum.map(|v| v / f64::from(v_count));
        }
        self.data.steps += 1;
        // Gusts (Ornstein–Uhlenbeck at the control rate): force (N) and wind speed (m/s).
        let dtc = sh.spec.control_dt;
        let decay = math::exp(-dtc / r.gust_time_constant);
        if r.gust_std > 0.0 {
            let k = r.gust_std * (1.0 - decay * decay).sqrt();
            self.data.gust.x = self.data.gust.x * decay + k * self.data.task_rng.normal();
            self.data.gust.y = self.data.gust.y * decay + k * self.data.task_rng.normal();
        }
        if r.wind_gust_std > 0.0 {
            let k = r.wind_gust_std * (1.0 - decay * decay).sqrt();
            self.data.wind_gust.x = self.data.wind_gust.x * decay + k * self.data.dist_rng.normal();
            self.data.wind_gust.y = self.data.wind_gust.y * decay + k * self.data.dist_rng.normal();
        }

        // Task logic at the step boundary, on the true state.
        let mut terms = RewardTerms::default();
        let mut termination = None;
        let ee = self.ee_true();
        let t = self.time();
        let ev = self.data.task.after_step(StepCtx {
            cfg,
            t,
            ee: &ee,
            gripper_closed,
            succeeded: self.data.success,
            planner: &mut self.data.planner,
        });
        if ev.succeeded {
            self.data.success = true;
            terms.success = cfg.reward.success;
        }
        if ev.grasped {
            terms.grasp = cfg.reward.grasp;
        }
        termination = termination.or(ev.termination);
        if let Some(kg) = ev.payload {
            self.payload_event(kg);
        }
        let goal = self.goal();
        let pos_err = (ee.pos - goal.pos).norm();
        let ori_err = rotation_angle(&ee.rot, &goal.rot);
        let tol = cfg.task.tolerance(cfg);
        if pos_err >= tol.0 || ori_err >= tol.1 {
            self.data.acc.last_violation = Some(t);
        }
        let goal_pos: [f64; 3] = goal.pos.into();
        if goal_pos != self.data.acc.goal_pos {
            self.data.acc.goal_pos = goal_pos;
            self.data.acc.approach = unit_or_zero(goal.pos - ee.pos).into();
        }
        let beyond = (ee.pos - goal.pos).dot(&Vector3::from(self.data.acc.approach));
        self.data.acc.overshoot = self.data.acc.overshoot.max(beyond);

        // Safety terminations (they override success only if it did not already happen).
        if termination.is_none() {
            let x = self.data.sim.state();
            let l = &cfg.limits;
            let p = x.pos_world();
            let tilt = math::acos(x.rot_world_body()[(2, 2)].clamp(-1.0, 1.0));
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
                terms.crash = -cfg.reward.crash;
            }
        }
        if termination == Some(Termination::Dropped) {
            terms.crash = -cfg.reward.crash;
        }
        let truncated = termination.is_none() && self.data.steps >= sh.spec.max_steps;
        if truncated && let Some(s) = self.data.task.success_at_time_limit(cfg) {
            self.data.success = s;
        }

        // Reward.
        let w = &cfg.reward;
        if terms.crash != 0.0 {
            // A failure costs at least what the rest of the episode would have cost at the
            // error it ended with, so that ending an episode early never pays.
            let remaining = sh.spec.max_steps.saturating_sub(self.data.steps) as f64;
            terms.crash -= remaining * (w.pos * pos_err + w.ori * ori_err);
        }
        let inv = 1.0 / na as f64;
        let (mut eff, mut smooth) = (0.0, 0.0);
        for k in 0..na {
            eff += a[k] * a[k];
            let prev = f64::from(self.data.prev_action[k]);
            smooth += (a[k] - prev) * (a[k] - prev);
        }
        terms.pos = -w.pos * pos_err;
        terms.ori = -w.ori * ori_err;
        terms.effort = -w.effort * eff * inv;
        terms.smooth = -w.smooth * smooth * inv;
        terms.alive = w.alive;
        if w.precision != 0.0 {
            let k = w
                .precision_scale
                .iter()
                .map(|[sp, so]| 0.5 * (math::exp(-pos_err / sp) + math::exp(-ori_err / so)))
                .sum::<f64>();
            terms.precision = w.precision * k / w.precision_scale.len() as f64;
        }
        if w.body_rate != 0.0 || w.joint_rate != 0.0 {
            let x = self.data.sim.state();
            let [d1, d2] = x.theta_dot();
            terms.body_rate = -w.body_rate * x.omega_body().norm_squared();
            terms.joint_rate = -w.joint_rate * (d1 * d1 + d2 * d2);
        }
        let reward = terms.sum();
        self.data.acc.ret += reward;
        self.data.prev_action = a.map(|v| v as f32);

        self.update_reference_gripper();
        self.update_reference();
        self.integrate_error();
        let done = termination.is_some() || truncated;
        let episode = done.then(|| self.episode_stats(pos_err, ori_err));
        self.follow_angle_errors(false);
        self.observe(obs);
        StepInfo {
            reward_terms: terms,
            reward,
            termination,
            truncated,
            success: self.data.success,
            pos_err,
            ori_err,
            episode,
        }
    }

    fn accumulate_inputs(&mut self, u: &[f64; 6]) {
        // Hover inputs of the true plant with what it holds: a quarter of the weight per
        // rotor, no joint torque (the arm hanging is the rest configuration).
        let hover = self.data.model.total_mass(self.data.sim.payload())
            * self.data.model.config.gravity
            / 4.0;
        let a = &mut self.data.acc;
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

    /// Per-segment mean final errors of `Track-v1` so far (m, rad).
    pub fn track_final_errors(&self) -> Vec<(f64, f64)> {
        self.data.task.segment_final_errors()
    }

    fn episode_stats(&self, pos_err: f64, ori_err: f64) -> EpisodeStats {
        let a = &self.data.acc;
        let dur = self.time().max(1e-9);
        let settling = match a.last_violation {
            None => 0.0,
            Some(t) if t + 1e-9 < self.time() => t + self.shared.spec.control_dt,
            Some(_) => f64::NAN,
        };
        EpisodeStats {
            ret: a.ret,
            length: self.data.steps,
            success: self.data.success,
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
        let ee = fk(&sh.model, &self.data.q_obs);
        let goal = self.goal();
        let goal_zeta = self.goal_zeta();
        let (rot_err, psi_err) = if sh.config.observation.continuous_angles {
            let (v, e) = self.data.angle_err;
            (Vector3::from(v), e)
        } else {
            principal_angle_errors(&goal, &ee, &goal_zeta, &self.data.q_obs)
        };
        let m = spec::Measured {
            q: self.data.q_obs,
            v: self.data.v_obs,
            center: sh.config.limits.arena_center,
            ee,
            rot_err,
            psi_err,
            goal,
            held: self.payload_held(),
            time_left: 1.0 - self.data.steps as f64 / sh.spec.max_steps as f64,
            goal_zeta,
        };
        spec::write_observation(&m, &self.data.prev_action[..sh.spec.act_dim], obs);
        let mut end = OBS_BASE + sh.spec.act_dim;
        for section in spec::Section::of(&sh.config) {
            let n = section.len();
            let (head, tail) = obs.split_at_mut(end);
            let out = &mut tail[..n];
            match section {
                spec::Section::Fine(scale) => spec::write_fine_errors(scale, head, out),
                spec::Section::Heading(fine) => spec::write_heading(&m, fine, out),
                spec::Section::Integral { int, .. } => {
                    for ((dst, v), (_, length)) in
                        out.iter_mut().zip(self.data.err_int).zip(INTEGRAL_ENTRIES)
                    {
                        let s = if length { int.scale[0] } else { int.scale[1] };
                        *dst = (v / s) as f32;
                    }
                }
                spec::Section::Disturbance(scale) => spec::write_dob_disturbance(
                    &self.data.ctrl,
                    &sh.model,
                    &self.data.q_meas,
                    scale,
                    out,
                ),
                spec::Section::Washout(scale, sigma) => {
                    let lp = self.data.res_lp.iter().chain(&self.data.res_lp_sigma);
                    let scale = scale.iter().chain(sigma.iter().flatten());
                    for ((dst, lp), s) in out.iter_mut().zip(lp).zip(scale) {
                        *dst = (lp / s) as f32;
                    }
                }
                spec::Section::Gate => out[0] = self.residual_gate() as f32,
                spec::Section::EventClock(tau) => {
                    out[0] = self
                        .since_event()
                        .map_or(0.0, |t| math::exp(-t / tau) as f32);
                }
                spec::Section::Privileged => self.privileged().write(out),
            }
            end += n;
        }
    }

    /// What `observation.privileged` shows: the simulator's truth beside the observation.
    fn privileged(&self) -> spec::Privileged {
        let (d, sh) = (&self.data, &self.shared);
        let (plant, nominal) = (&d.model.config, &sh.model.config);
        let x = d.sim.state();
        let force = d.wind + d.gust;
        let air = d.wind_mean + d.wind_gust;
        spec::Privileged {
            q: x.q_paper(),
            qdot: x.qdot_paper(),
            q_obs: d.q_obs,
            v_obs: d.v_obs,
            thrust: d.sim.rotor_thrust(),
            thrust_max: plant.rotors.thrust_max,
            payload: d.sim.payload(),
            mass_ratio: plant.total_mass() / nominal.total_mass(),
            inertia_ratio: plant.body.inertia[0][0] / nominal.body.inertia[0][0],
            motor_lag: if plant.rotors.motor_lag {
                plant.rotors.motor_time_constant
            } else {
                0.0
            },
            delay: f64::from(d.latency) * sh.spec.control_dt + d.delay.len() as f64 * sh.dt,
            force: force.into(),
            air: air.into(),
        }
    }

    /// `observation.continuous_angles` (a no-op without it): the measured state's angular goal
    /// errors on the branch nearest the last observed ones, or the principal ones at a
    /// `reset`.
    fn follow_angle_errors(&mut self, reset: bool) {
        if !self.shared.config.observation.continuous_angles {
            return;
        }
        let ee = fk(&self.shared.model, &self.data.q_obs);
        let (v, e) = principal_angle_errors(&self.goal(), &ee, &self.goal_zeta(), &self.data.q_obs);
        self.data.angle_err = if reset {
            (v.into(), e)
        } else {
            let (pv, pe) = self.data.angle_err;
            (
                nearest_rotation_vector(&Vector3::from(pv), &v).into(),
                nearest_turn(pe, e),
            )
        };
    }

    /// One agent step of `observation.error_integral` (a no-op without it): the measured
    /// ζ goal error times the agent step, added while the ζ position error is inside the
    /// band, each component held within its `±scale`.
    fn integrate_error(&mut self) {
        let sh = &self.shared;
        let Some(int) = sh.config.observation.error_integral else {
            return;
        };
        let e = spec::zeta_goal_error(
            &self.data.q_obs,
            &self.goal_zeta(),
            sh.config.observation.heading_frame,
        );
        if (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt() >= int.band {
            return;
        }
        let dt = sh.spec.control_dt;
        for ((i, v), (_, length)) in self.data.err_int.iter_mut().zip(e).zip(INTEGRAL_ENTRIES) {
            let s = if length { int.scale[0] } else { int.scale[1] };
            *i = (*i + v * dt).clamp(-s, s);
        }
    }
}

/// The angular goal errors of the observation, principal values: the rotation vector of
/// `R_goal·R_eeᵀ` (angle in [0, π]) and ψ's ζ-space error wrapped to (−π, π].
fn principal_angle_errors(
    goal: &Pose,
    ee: &Pose,
    goal_zeta: &[f64; 6],
    q: &[f64; 8],
) -> (Vector3<f64>, f64) {
    (
        rotation_vector(&(goal.rot * ee.rot.transpose())),
        wrap_angle(goal_zeta[3] - zeta_of(q)[3]),
    )
}

/// What an agent step carries from its start through its 1 kHz substeps to its end
/// ([`Env::step`], [`Env::step_group`]).
struct StepPlan {
    sh: Arc<EnvShared>,
    /// The action as given (clipped), for the reward.
    a: [f64; MAX_ACT],
    /// The motor command of `motor` mode.
    motor: Inputs,
    /// `dob` mode's ζ accelerations.
    qdd: [f64; 6],
    /// `residual` mode's correction.
    residual: [f64; 6],
    /// `residual` mode's σ correction (`[φ̈, θ̈]`), with `actions.residual_sigma_scale`.
    sigma_residual: Option<[f64; 2]>,
    gripper_closed: bool,
    wind_on: bool,
    diverged: bool,
    samples: PeriodFit,
    v_sum: [f64; 8],
    v_count: u32,
}

/// An action component as an agent hands it over: clipped to `[−1, 1]`, rounded to f32.
fn as_action(v: f64) -> f64 {
    f64::from(v.clamp(-1.0, 1.0) as f32)
}
