//! What defines an environment: [`EnvConfig`] with every weight, threshold, range and rate as
//! a documented field, merged from JSON overrides by field name and validated with the
//! offending field named.

use serde::{Deserialize, Serialize};

use crate::control::{ControllerKind, DobGains, FmrlcGains};
use crate::error::{Error, Result};
use crate::model::{Model, PlantConfig};
use crate::task::{PickPlaceConfig, ReachConfig, TaskKind, TrackConfig, TrajectoryConfig};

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
    /// A bounded correction to the DOB's ζ desired accelerations (eq. 20's output) while the
    /// full DOB tracks the task's reference set points at the physics rate, as in `setpoint`
    /// mode driven by the reference action: a zero action is the paper's controller.
    Residual,
}

impl ActionMode {
    /// All modes.
    pub const ALL: [ActionMode; 4] = [
        ActionMode::Motor,
        ActionMode::Dob,
        ActionMode::Setpoint,
        ActionMode::Residual,
    ];
    /// Lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            ActionMode::Motor => "motor",
            ActionMode::Dob => "dob",
            ActionMode::Setpoint => "setpoint",
            ActionMode::Residual => "residual",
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
            "residual" => Ok(ActionMode::Residual),
            other => Err(Error::input(
                "action_mode",
                format!("unknown action mode `{other}` (known: motor, dob, setpoint, residual)"),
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
    /// Scale of the sensor noise: of its mean (the bias) and its standard deviation alike, as
    /// the benchmark's `noise_scale` sweep scales it (0: a noise-free sensor).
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
    /// `precision = precision·mean_k (exp(−‖Δp‖/s_p,k) + exp(−angle/s_o,k))/2` every step,
    /// with `[s_p,k, s_o,k]` the pairs of `precision_scale`: a bounded reward in
    /// `[0, precision]` that grows fastest near the goal, where the linear `pos` and `ori`
    /// terms hardly change; a coarse and a fine pair reach far and still pay for the last
    /// millimetres. With `pos = ori = 0` every step's reward is about non-negative, so a
    /// failure loses the reward it would have kept collecting and the failure cost needs no
    /// `n_left` term. Default 0 (off).
    pub precision: f64,
    /// The `[s_p (m), s_o (rad)]` pairs of the `precision` term (1 to 4).
    pub precision_scale: Vec<[f64; 2]>,
    /// `body_rate = −body_rate·‖ω_B‖²` every step (per rad²/s²), `ω_B` the body's angular
    /// velocity at the step boundary: the angular-velocity penalty of the motor-level peers
    /// ("Learning to Fly in Seconds"), which the `precision` term alone does not pay for on the
    /// way to the goal. Default 0 (off).
    pub body_rate: f64,
    /// `joint_rate = −joint_rate·‖θ̇‖²` every step (per rad²/s²), `θ̇` the arm's two joint
    /// rates: joint 1 turns about body x, so a fast swing of the arm reacts on the body's roll
    /// (a motor-level policy that slams the arm at 9 rad/s towards its goal tilts the body
    /// beyond recovery on some starts; experiments of 2026-12-22). Default 0 (off).
    pub joint_rate: f64,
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
            precision: 0.0,
            precision_scale: vec![[0.05, 0.15]],
            body_rate: 0.0,
            joint_rate: 0.0,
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
    /// `motor` mode: what a zero rotor action means, see [`MotorCenter`].
    pub motor_center: MotorCenter,
    /// `motor` mode: when set, the four rotor actions are a collective thrust and the three
    /// body torques about hover instead of `F1..F4` — `T = T_hover + a0·s0` (N), `n_b = (a1·s1,
    /// a2·s2, a3·s3)` (N·m) — distributed over the rotors by the plus-layout inverse of the
    /// [mixer](crate::control::mixer) (its saturation priorities: roll/pitch, collective, yaw)
    /// on the nominal geometry. A fixed linear map with no feedback: the learner still commands
    /// the rotors, in the coordinates whose exploration noise does not tumble the body. Replaces
    /// `motor_center`.
    pub motor_wrench_scale: Option<[f64; 4]>,
    /// `motor` mode: the joint torques per unit action, `τ_j = a·s_j` (N·m), when set; default
    /// the plant's torque limit (`plant.joints.torque_limit`, 1.5 N·m), beyond which the plant
    /// saturates. The arm's links need ~0.2 and ~0.07 N·m against gravity, so at the default a
    /// policy's action noise and resolution are 10–20× coarser on the joints than the holding
    /// torques they must set: the learner's joint chatter, not its body's, made most of a
    /// motor-level policy's steady end-effector error (experiments of 2026-12-16). Joint 1
    /// turns about body x, so its torque reacts on the body's roll: with `motor_wrench_scale`,
    /// an `s_1` above the roll entry lets a policy swing the arm harder than the rotors can
    /// hold the roll (one cause of the early tilts of the experiments of 2026-12-17: with
    /// `s_1` = 0.2 under a roll range of 0.3 N·m one of two seeds no longer tilts).
    pub motor_joint_scale: Option<[f64; 2]>,
    /// `motor` mode with `motor_wrench_scale`: a zero action is the nominal plant's static
    /// hold at the measured pose instead of the level hover of its weight — the collective
    /// thrust, body torques and joint torques of its gravity load G(q) (eq. 14; thrust
    /// `G_Z/(cos φ cos θ)`, body torques `E⁻ᵀ [G_φ, G_θ, G_ψ]`, joints `G_θ1, G_θ2`), the feed-forward
    /// the DOB also starts from. A model-based operating point, no feedback on any error: the
    /// arm's weight shifts the centre of mass by a pose-dependent amount, which a policy
    /// centred on the level hover must cancel itself, to the millimetre. Default off.
    pub motor_gravity_feedforward: bool,
    /// `residual` mode: the correction added to the DOB's q̈_des per unit action,
    /// `[Ẍ, Ÿ, Z̈, ψ̈, θ̈1, θ̈2]` (m/s², rad/s²).
    pub residual_scale: [f64; 6],
    /// `residual` mode: when set, the time constant τ (s) of a first-order washout (high-pass)
    /// filter between the agent and the DOB. What reaches q̈_des is the correction minus its
    /// low-pass at τ (updated at the agent rate, zero at every reset): a step — a pick's
    /// feed-forward — passes at once, while a constant correction fades as e^(−t/τ), so that
    /// the DOB alone sets the steady state (a residual that never settles at exactly zero
    /// leaves an offset `r/K_P` otherwise). The filter's state, the low-pass over
    /// `residual_scale` in [−1, 1], is observed last as `lp_res_*`. Default none.
    #[serde(default)]
    pub residual_washout: Option<f64>,
    /// `residual` mode: the agent's `Ẍ, Ÿ` components are in the heading frame — along and
    /// across the body's heading, the frame of `observation.heading_frame` — and are turned by
    /// the observed yaw ψ into the world's before they reach q̈_des (after the washout, whose
    /// state stays in the agent's frame). A held object pulls the body in a direction fixed to
    /// the body and the arm's pose; in world coordinates that is a yaw-dependent mix of X and
    /// Y. Default off.
    #[serde(default)]
    pub residual_heading_frame: bool,
    /// `residual` mode: when set, two more action channels, `res_ddphi` and `res_ddtheta`:
    /// corrections (rad/s² per unit action, `[φ̈, θ̈]`) added to the σ (attitude) loop's
    /// desired roll and pitch accelerations, after its outer PD and before its DOB, as the six
    /// ζ corrections are added to the ζ loops'. The ζ corrections reach the attitude only
    /// through eq. (17)'s tilt reference and the σ loop's PD; these act on the body torque at
    /// once — where a held or released object's reaction through the arm first shows (the
    /// body's roll and sway after either event). They pass through `residual_washout` like the
    /// others (observed as `lp_res_ddphi`, `lp_res_ddtheta` after the six). Default none.
    #[serde(default)]
    pub residual_sigma_scale: Option<[f64; 2]>,
    /// `residual` mode: when set, `[open, fade]` (s): the correction acts only around the
    /// task's payload events — the object grasped or released (`PickPlace-v1`), the schedule's
    /// pick and release (`Track-v1`), events the system commands itself. From each event it
    /// passes whole for `open` seconds, then falls to zero over `fade` along a half cosine,
    /// and it is zero before the first event: between the events the DOB alone holds the
    /// set points, so that no learned correction can leave an offset where the task's
    /// steady state is measured. Applied after `residual_washout` and the heading frame,
    /// to the σ corrections as to the ζ ones; the gate of the coming step is observed last
    /// but `observation.privileged` as `res_gate` ∈ [0, 1]. Default none.
    #[serde(default)]
    pub residual_gate: Option<[f64; 2]>,
    /// `residual` mode with `residual_gate`: the reset counts as a payload event too, so the
    /// gate is open from the episode's start (for `open` s, then faded) instead of closed
    /// until the first event. For a task whose first event comes after an approach the
    /// system makes itself (`PickPlace-v1`'s grasp is decided when the end effector has
    /// settled at the object), the correction can then act on that approach; it still closes
    /// `open + fade` s after the last event, before the steady window. Default off.
    #[serde(default)]
    pub residual_gate_at_reset: bool,
    /// `residual` mode: when set (kg), the env's reference action — what
    /// `reference_actions()` returns, and `baselines.train`'s kickstarting pulls towards — is
    /// no longer zero but the feed-forward of an object of this mass: after each payload
    /// event, what the DOB's estimates still lack of the object's gravity load at the
    /// observed pose, `±ΔG_k(q)/M_n,k·e^(−g_k·t)` per ζ channel (eq. 21 with the plant
    /// following q̈_des: the estimate takes a load step up as `1 − e^(−g·t)`; `+` while the
    /// object is held, `−` after the release, `t` at the middle of the coming agent step), and
    /// with `residual_sigma_scale` the same of the load's roll and pitch torques on the σ
    /// channels, per unit of the scales and clipped to [−1, 1]; zero before the first event
    /// (the reset does not count, whatever `residual_gate_at_reset`). A teacher that knows
    /// the arm and the DOB but not the object's mass. Default none (zero).
    #[serde(default)]
    pub residual_reference_load: Option<f64>,
}

/// `motor` mode: the rotor thrust of a rotor action `a ∈ [−1, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MotorCenter {
    /// `thrust_min + (a + 1)/2·(thrust_max − thrust_min)`: `a = 0` is mid-range (the default).
    #[default]
    Range,
    /// `hover + a·(thrust_max − thrust_min)/2`, saturated to the rotor's range: `a = 0` is a
    /// quarter of the nominal plant's weight on each rotor (arm included, no payload), so an
    /// untrained policy's mean action hovers instead of climbing at 3.5 m/s² (learners'
    /// habit: "Learning to Fly in Seconds" centres the actions on hover).
    Hover,
}

impl Default for ActionScaling {
    fn default() -> Self {
        Self {
            acc_scale: [5.0, 5.0, 5.0, 5.0, 100.0, 100.0],
            setpoint_move_time: None,
            motor_center: MotorCenter::Range,
            motor_wrench_scale: None,
            motor_joint_scale: None,
            motor_gravity_feedforward: false,
            residual_scale: [1.0, 1.0, 1.0, 1.0, 10.0, 10.0],
            residual_washout: None,
            residual_gate: None,
            residual_gate_at_reset: false,
            residual_reference_load: None,
            residual_heading_frame: false,
            residual_sigma_scale: None,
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
    pub(super) fn episode_domain(self) -> u64 {
        match self {
            SeedStream::Train => 0,
            SeedStream::Eval => 2,
        }
    }
    /// Domain of the disturbance generator (payload, wind, delay), kept apart from the
    /// episode generators so that a disturbance setting never changes which episodes run.
    pub(super) fn disturbance_domain(self) -> u64 {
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
    /// or `fmrlc`. The other modes always use the DOB.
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
    /// `Trajectory-v0` settings.
    pub trajectory: TrajectoryConfig,
    /// Training (`train`, default) or held-out evaluation (`eval`) episodes.
    pub seed_stream: SeedStream,
    /// Optional observation entries for learners.
    pub observation: ObservationConfig,
}

/// Optional observation entries (none by default, so the default spaces do not change).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ObservationConfig {
    /// `[s_p (m), s_a (rad)]`: appends, after the previous action, `tanh(e/s)` of the 12
    /// goal errors ([`FINE_ERROR_ENTRIES`](super::FINE_ERROR_ENTRIES): `dx_goal … dz_goal`,
    /// `rx_err … rz_err`, `dX_goal_q … dtheta2_goal_q`; `s_p` on lengths, `s_a` on angles) as
    /// `fine_<name>`: the last centimetres at full resolution, where the raw errors (and a
    /// running normalisation of them) are nearly zero.
    pub fine_error_scale: Option<[f64; 2]>,
    /// Appends, after the `fine_*` entries, the horizontal ζ-space goal error and velocity
    /// rotated into the heading frame (by −ψ, [`HEADING_ENTRIES`](super::HEADING_ENTRIES)),
    /// and with `fine_error_scale` also `tanh` of that error: in this frame a horizontal
    /// error maps onto pitch and roll without the product with `sin ψ, cos ψ` that a learner
    /// commanding body torques would otherwise have to learn (default off).
    #[serde(default)]
    pub heading_frame: bool,
    /// Appends, last, the integral of the ζ-space goal error ([`ErrorIntegral`]): what a
    /// memoryless policy needs to cancel a steady offset (integral action; default off).
    #[serde(default)]
    pub error_integral: Option<ErrorIntegral>,
    /// `[s_p (m/s²), s_a (rad/s²)]`: appends, after the error integral, the DOB's ζ
    /// disturbance estimates beyond the nominal plant's gravity load at the measured pose, as
    /// accelerations through the channels' nominal inertias, squashed:
    /// `tanh((τ̂_dis,k − G_k(q_meas)) / (M_n,k · s))` (`s_p` on X, Y, Z, `s_a` on ψ, θ1, θ2),
    /// named `dis_X … dis_theta2`. What a policy on top of the DOB cannot otherwise know of a
    /// load it does not see — an unobserved object's weight, a steady wind — e.g. to take a
    /// held object's load off at its release. The DOB controller in `dob`, `setpoint` or
    /// `residual` mode only. Default none.
    #[serde(default)]
    pub dob_disturbance: Option<[f64; 2]>,
    /// The angular goal errors `rx_err, ry_err, rz_err` (the rotation vector of
    /// `R_goal·R_eeᵀ`) and `dpsi_goal_q` (ψ) — and their `fine_` entries — followed from agent
    /// step to agent step instead of jumping at ±π. Of the two values that name the same error
    /// as a turn of under 2π (for ψ: `e` and `e ∓ 2π`; for the rotation vector `v` of angle θ:
    /// `v` and `v·(θ − 2π)/θ`, the turn the other way round), each step observes the one
    /// nearer the previous step's; the principal one (|·| ≤ π) at every reset. Near a half
    /// turn the principal values flip sign with every small motion, and a policy's yaw command
    /// flips with them. The entries' bounds become ±2π. Default off.
    #[serde(default)]
    pub continuous_angles: bool,
    /// Appends, last, what the agent cannot observe and a critic may be given (asymmetric
    /// actor-critic; [`PRIVILEGED_ENTRIES`](super::PRIVILEGED_ENTRIES), named `priv_*`): the
    /// true state's offset from the observed one, the rotors' actual thrusts, the payload
    /// held, the episode's plant (mass and inertia scale, rotor lag), the action and input
    /// delays, the external force and the air's velocity, each squashed into `[−1, 1]`. An
    /// actor must not read them (`critic_only` in `baselines.train`). Default off.
    #[serde(default)]
    pub privileged: bool,
    /// `τ` (s): appends, after `actions.residual_gate`'s `res_gate`, `event_clock =
    /// exp(−t/τ)` of the time `t` since the task's latest payload event (the object grasped or
    /// released; `Track-v1`'s scheduled pick and release), 0 before the first (with
    /// `actions.residual_gate_at_reset` the reset is the first). The system commands the
    /// gripper, so it knows when it closed or opened; a memoryless policy does not. After a
    /// grasp or a release the DOB takes the object's load up, or lets it go, as `e^(−g·t)`
    /// (eq. 21, `g` per channel): the clock is what a correction shaped like that needs.
    /// `PickPlace-v1` and `Track-v1` only. Default none.
    #[serde(default)]
    pub event_clock: Option<f64>,
}

/// `observation.error_integral`: the time integral of the six measured ζ-space goal errors
/// (`dX_goal_q … dtheta2_goal_q`, the horizontal pair in the heading frame with
/// `heading_frame`), accumulated at the agent rate only while the ζ position error is inside
/// `band` (conditional integration: the approach winds nothing up), each held within
/// `±scale` (anti-windup) and observed as `integral/scale` in `[−1, 1]`. Zero at every reset;
/// it persists across a task's goal changes (what it integrates is the plant's offset, not
/// the goal's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorIntegral {
    /// `[s_p (m·s), s_a (rad·s)]`: the integral's bound and unit on lengths and angles.
    pub scale: [f64; 2],
    /// The ζ position error (m) below which the integral accumulates; default 0.05.
    #[serde(default = "ErrorIntegral::default_band")]
    pub band: f64,
}

impl ErrorIntegral {
    fn default_band() -> f64 {
        0.05
    }
}

impl EnvConfig {
    /// Defaults for a task and action mode.
    pub fn new(task: TaskKind, action_mode: ActionMode) -> Self {
        let plant = PlantConfig::qms();
        let noise = NoiseSettings {
            enabled: task.noise_by_default(),
            mean: plant.noise.mean,
            std: plant.noise.std,
        };
        let mut cfg = Self {
            task,
            action_mode,
            control_hz: 50.0,
            physics_hz: 1000.0,
            episode_seconds: 0.0,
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
            track: TrackConfig::default(),
            trajectory: TrajectoryConfig::default(),
            seed_stream: SeedStream::Train,
            observation: ObservationConfig::default(),
        };
        cfg.episode_seconds = task.episode_seconds(&cfg);
        cfg
    }

    /// Defaults, then `overrides` (a JSON object whose keys are field names, nested objects
    /// merged recursively). Unknown or ill-typed fields are errors naming the field.
    pub fn with_overrides(
        task: TaskKind,
        action_mode: ActionMode,
        overrides: &serde_json::Value,
    ) -> Result<Self> {
        if !overrides.is_object() {
            return Err(Error::config("config", "overrides must be an object"));
        }
        let base = Self::new(task, action_mode);
        let mut v = serde_json::to_value(&base).map_err(|e| Error::Parse(e.to_string()))?;
        // RFC 7396 merge patch: objects merge recursively, other values replace.
        json_patch::merge(&mut v, overrides);
        // Unknown and ill-typed fields are refused with their path (`reach.pos_tolx`).
        let cfg: Self = serde_path_to_error::deserialize(v).map_err(|e| {
            let path = e.path().to_string();
            let reason = e.into_inner().to_string();
            if let Some(rest) = reason.strip_prefix("unknown field ") {
                return Error::config(path, format!("unknown option {rest}"));
            }
            // A null removes a field in a merge patch; only optional fields may go.
            if let Some(name) = reason
                .strip_prefix("missing field `")
                .and_then(|r| r.strip_suffix('`'))
            {
                let field = if path == "." {
                    name.to_string()
                } else {
                    format!("{path}.{name}")
                };
                return Error::config(field, "is required (null removes a field)");
            }
            Error::config(path, reason)
        })?;
        // The episode length follows the task's own settings (a Track schedule's duration,
        // a Trajectory's ramp and lap) unless it is given.
        let mut cfg = cfg;
        if overrides.get("episode_seconds").is_none() {
            cfg.episode_seconds = task.episode_seconds(&cfg);
        }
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

    /// `field`'s option acts at the task's payload events (grasp, release, a schedule's pick
    /// and release): refused for a task without any; `verb` says how, in the message.
    fn needs_payload_events(&self, field: &str, verb: &str) -> Result<()> {
        if matches!(self.task, TaskKind::PickPlace | TaskKind::Track) {
            return Ok(());
        }
        Err(Error::config(
            field,
            format!(
                "{verb} the task's payload events, and {} has none",
                self.task.id()
            ),
        ))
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
        super::randomization::scale_plant(&mut heavy, r.mass_scale[1], r.inertia_scale[1]);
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
            ("reward.precision", w.precision),
            ("reward.body_rate", w.body_rate),
            ("reward.joint_rate", w.joint_rate),
        ] {
            if !v.is_finite() {
                return Err(Error::config(name, "must be finite"));
            }
        }
        if !(1..=4).contains(&w.precision_scale.len()) {
            return Err(Error::config(
                "reward.precision_scale",
                "needs 1 to 4 [position m, orientation rad] pairs",
            ));
        }
        for (k, pair) in w.precision_scale.iter().enumerate() {
            for (j, v) in pair.iter().enumerate() {
                pos(&format!("reward.precision_scale[{k}][{j}]"), *v)?;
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
        for (k, v) in self.actions.residual_scale.iter().enumerate() {
            pos(&format!("actions.residual_scale[{k}]"), *v)?;
        }
        if let Some(s) = self.actions.motor_wrench_scale {
            for (k, v) in s.iter().enumerate() {
                pos(&format!("actions.motor_wrench_scale[{k}]"), *v)?;
            }
            if self.actions.motor_center != MotorCenter::Range {
                return Err(Error::config(
                    "actions.motor_center",
                    "has no meaning with `actions.motor_wrench_scale` (wrench actions are centred on hover)",
                ));
            }
        }
        if self.actions.motor_gravity_feedforward && self.actions.motor_wrench_scale.is_none() {
            return Err(Error::config(
                "actions.motor_gravity_feedforward",
                "needs `actions.motor_wrench_scale` (the feed-forward is a wrench about which the actions act)",
            ));
        }
        if let Some(s) = self.actions.motor_joint_scale {
            for (k, v) in s.iter().enumerate() {
                pos(&format!("actions.motor_joint_scale[{k}]"), *v)?;
            }
        }
        if let Some(tau) = self.actions.residual_washout {
            pos("actions.residual_washout", tau)?;
            if self.action_mode != ActionMode::Residual {
                return Err(Error::config(
                    "actions.residual_washout",
                    format!(
                        "filters the `residual` mode's correction; this env's action mode is `{}`",
                        self.action_mode
                    ),
                ));
            }
        }
        if let Some([open, fade]) = self.actions.residual_gate {
            let field = "actions.residual_gate";
            if !(open.is_finite() && open >= 0.0 && fade.is_finite() && fade >= 0.0)
                || open + fade <= 0.0
            {
                return Err(Error::config(
                    field,
                    format!(
                        "needs [open, fade] in s, finite, >= 0, not both 0; got [{open}, {fade}]"
                    ),
                ));
            }
            if self.action_mode != ActionMode::Residual {
                return Err(Error::config(
                    field,
                    format!(
                        "gates the `residual` mode's correction; this env's action mode is `{}`",
                        self.action_mode
                    ),
                ));
            }
            self.needs_payload_events(field, "opens at")?;
        }
        if let Some(kg) = self.actions.residual_reference_load {
            let field = "actions.residual_reference_load";
            if !(kg.is_finite() && kg >= 0.0) {
                return Err(Error::config(
                    field,
                    format!("needs a mass in kg, finite and >= 0; got {kg}"),
                ));
            }
            if self.action_mode != ActionMode::Residual || self.controller != ControllerKind::Dob {
                return Err(Error::config(
                    field,
                    format!(
                        "is the `residual` mode's reference on top of the DOB; this env has `{}` mode with `{}`",
                        self.action_mode, self.controller
                    ),
                ));
            }
            self.needs_payload_events(field, "feeds forward at")?;
        }
        if self.actions.residual_gate_at_reset && self.actions.residual_gate.is_none() {
            return Err(Error::config(
                "actions.residual_gate_at_reset",
                "opens `actions.residual_gate` at the reset, and that option is not set",
            ));
        }
        if let Some(s) = self.actions.residual_sigma_scale {
            for (k, v) in s.iter().enumerate() {
                pos(&format!("actions.residual_sigma_scale[{k}]"), *v)?;
            }
            if self.action_mode != ActionMode::Residual {
                return Err(Error::config(
                    "actions.residual_sigma_scale",
                    format!(
                        "adds the `residual` mode's attitude channels; this env's action mode is `{}`",
                        self.action_mode
                    ),
                ));
            }
        }
        if self.actions.residual_heading_frame && self.action_mode != ActionMode::Residual {
            return Err(Error::config(
                "actions.residual_heading_frame",
                format!(
                    "turns the `residual` mode's correction; this env's action mode is `{}`",
                    self.action_mode
                ),
            ));
        }
        if let Some(t) = self.actions.setpoint_move_time {
            if !(t.is_finite() && t >= 0.0) {
                return Err(Error::config("actions.setpoint_move_time", "must be >= 0"));
            }
        }
        let model = Model::new(self.plant.clone())?;
        self.task.validate(self, &model)?;
        let rc = &self.reach;
        rc.goal.validate("reach.goal", &model)?;
        pos("reach.pos_tol", rc.pos_tol)?;
        pos("reach.ori_tol", rc.ori_tol)?;
        if !(rc.hold_time.is_finite() && rc.hold_time >= 0.0) {
            return Err(Error::config("reach.hold_time", "must be >= 0"));
        }
        pos("reach.reference_move_time", rc.reference_move_time)?;
        if let Some(s) = self.observation.fine_error_scale {
            pos("observation.fine_error_scale[0]", s[0])?;
            pos("observation.fine_error_scale[1]", s[1])?;
        }
        if let Some(i) = self.observation.error_integral {
            pos("observation.error_integral.scale[0]", i.scale[0])?;
            pos("observation.error_integral.scale[1]", i.scale[1])?;
            pos("observation.error_integral.band", i.band)?;
        }
        if let Some(s) = self.observation.dob_disturbance {
            pos("observation.dob_disturbance[0]", s[0])?;
            pos("observation.dob_disturbance[1]", s[1])?;
            if self.action_mode == ActionMode::Motor || self.controller != ControllerKind::Dob {
                return Err(Error::config(
                    "observation.dob_disturbance",
                    format!(
                        "observes the DOB controller's estimates, which run in `dob`, `setpoint` and `residual` mode with `controller = \"dob\"`; this env has `{}` mode with `{}`",
                        self.action_mode, self.controller
                    ),
                ));
            }
        }
        if let Some(tau) = self.observation.event_clock {
            pos("observation.event_clock", tau)?;
            self.needs_payload_events("observation.event_clock", "counts from")?;
        }
        if !(0.0..=1.0).contains(&rc.start_at_goal) {
            return Err(Error::config(
                "reach.start_at_goal",
                "must be a probability in [0, 1]",
            ));
        }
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

/// Largest action latency (control steps).
pub const MAX_LATENCY: usize = 8;
/// Largest input delay (s).
pub const MAX_INPUT_DELAY_S: f64 = 0.1;
/// Largest action dimension (6 + gripper).
pub const MAX_ACT: usize = 8;
