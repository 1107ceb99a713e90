//! The spaces: the observation layout, declared once as a table of name, meaning, bounds and
//! writer ([`OBS_LAYOUT`]), and [`EnvSpec`]. The names, the bounds and the observation itself
//! are all read from the table.

use crate::math;
use std::f64::consts::PI;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::config::ActionMode;
use super::config::{EnvConfig, ErrorIntegral};
use crate::control::Controller;
use crate::control::dob::gravity_load_paper;
use crate::kinematics::{Pose, ZETA_INDEX, wrap_angle, zeta_of};
use crate::model::Model;
use crate::task::TaskKind;

/// What the observation is computed from at a step boundary: the control period's
/// measurement and what the task says about the goal.
pub(super) struct Measured {
    /// Measured paper coordinates `[X, Y, Z, φ, θ, ψ, θ1, θ2]`.
    pub q: [f64; 8],
    /// Velocity estimates in the same order.
    pub v: [f64; 8],
    /// Arena centre (m).
    pub center: [f64; 3],
    /// End-effector pose from the FK of `q`.
    pub ee: Pose,
    /// The task's current goal.
    pub goal: Pose,
    /// Rotation vector of `R_goal·R_eeᵀ` (rad; on the followed branch with
    /// `observation.continuous_angles`).
    pub rot_err: Vector3<f64>,
    /// ψ's goal error in ζ space (rad; wrapped, or on the followed branch).
    pub psi_err: f64,
    /// The task's object is held.
    pub held: bool,
    /// Fraction of the episode left.
    pub time_left: f64,
    /// The goal in ζ space (its IK).
    pub goal_zeta: [f64; 6],
}

/// What an entry's bounds depend on.
pub(super) struct BoundsOf {
    arena_half: [f64; 3],
    /// The largest arena half-extent (m).
    span: f64,
    max_speed: f64,
    max_joint_rate: f64,
    /// The largest angular goal error: π, or 2π with `observation.continuous_angles`.
    turn: f64,
}

/// One observation entry.
pub struct ObsEntry {
    /// Name (`spec.obs_names`).
    pub name: &'static str,
    /// Meaning and unit.
    pub doc: &'static str,
    /// The entry lies in `[lo, hi]` with `hi` this and `lo = −hi` (or 0 when `flag`).
    half_range: fn(&BoundsOf) -> f64,
    /// A flag or fraction in `[0, 1]`.
    flag: bool,
    value: fn(&Measured) -> f64,
}

const fn e(
    name: &'static str,
    doc: &'static str,
    half_range: fn(&BoundsOf) -> f64,
    value: fn(&Measured) -> f64,
) -> ObsEntry {
    ObsEntry {
        name,
        doc,
        half_range,
        flag: false,
        value,
    }
}

// Bounds: the arena (episodes end at its faces; 1 m margin for the measurement noise and the
// arm), angles, unit vectors, the simulator's divergence limits for the rates, and [0, 1] for
// flags.
const UNIT: fn(&BoundsOf) -> f64 = |_| 1.0;
const ARENA_X: fn(&BoundsOf) -> f64 = |b| b.arena_half[0] + 1.0;
const ARENA_Y: fn(&BoundsOf) -> f64 = |b| b.arena_half[1] + 1.0;
const ARENA_Z: fn(&BoundsOf) -> f64 = |b| b.arena_half[2] + 1.0;
const SPEED: fn(&BoundsOf) -> f64 = |b| 2.0 * b.max_speed;
const EULER_RATE: fn(&BoundsOf) -> f64 = |_| 1.0e4;
const JOINT_RATE: fn(&BoundsOf) -> f64 = |b| 2.0 * b.max_joint_rate;
const REACH: fn(&BoundsOf) -> f64 = |b| 2.0 * b.span + 3.0;
const ROT_VEC: fn(&BoundsOf) -> f64 = |b| b.turn + 0.01;

/// The observation before the previous action, in order.
pub const OBS_LAYOUT: [ObsEntry; OBS_BASE] = [
    e(
        "X",
        "measured body position − arena centre (m)",
        ARENA_X,
        |m| m.q[0] - m.center[0],
    ),
    e(
        "Y",
        "measured body position − arena centre (m)",
        ARENA_Y,
        |m| m.q[1] - m.center[1],
    ),
    e(
        "Z",
        "measured body position − arena centre (m)",
        ARENA_Z,
        |m| m.q[2] - m.center[2],
    ),
    e("phi", "measured roll (rad)", |_| PI + 0.1, |m| m.q[3]),
    e(
        "theta",
        "measured pitch (rad)",
        |_| PI / 2.0 + 0.1,
        |m| m.q[4],
    ),
    e("sin_psi", "sine of the measured yaw", UNIT, |m| {
        math::sin(m.q[5])
    }),
    e("cos_psi", "cosine of the measured yaw", UNIT, |m| {
        math::cos(m.q[5])
    }),
    e(
        "theta1",
        "measured joint angles (rad)",
        |_| 2.0 * PI,
        |m| m.q[6],
    ),
    e(
        "theta2",
        "measured joint angles (rad)",
        |_| 2.0 * PI,
        |m| m.q[7],
    ),
    e("vX", "velocity estimates, world frame (m/s)", SPEED, |m| {
        m.v[0]
    }),
    e("vY", "velocity estimates, world frame (m/s)", SPEED, |m| {
        m.v[1]
    }),
    e("vZ", "velocity estimates, world frame (m/s)", SPEED, |m| {
        m.v[2]
    }),
    e("dphi", "Euler-rate estimates (rad/s)", EULER_RATE, |m| {
        m.v[3]
    }),
    e("dtheta", "Euler-rate estimates (rad/s)", EULER_RATE, |m| {
        m.v[4]
    }),
    e("dpsi", "Euler-rate estimates (rad/s)", EULER_RATE, |m| {
        m.v[5]
    }),
    e("dtheta1", "joint-rate estimates (rad/s)", JOINT_RATE, |m| {
        m.v[6]
    }),
    e("dtheta2", "joint-rate estimates (rad/s)", JOINT_RATE, |m| {
        m.v[7]
    }),
    e(
        "x_e",
        "FK of the measured pose − arena centre (m)",
        |b| b.arena_half[0] + 1.5,
        |m| m.ee.pos[0] - m.center[0],
    ),
    e(
        "y_e",
        "FK of the measured pose − arena centre (m)",
        |b| b.arena_half[1] + 1.5,
        |m| m.ee.pos[1] - m.center[1],
    ),
    e(
        "z_e",
        "FK of the measured pose − arena centre (m)",
        |b| b.arena_half[2] + 1.5,
        |m| m.ee.pos[2] - m.center[2],
    ),
    e("Rxx_e", "end-effector x axis in {I}", UNIT, |m| {
        m.ee.rot[(0, 0)]
    }),
    e("Rxy_e", "end-effector x axis in {I}", UNIT, |m| {
        m.ee.rot[(1, 0)]
    }),
    e("Rxz_e", "end-effector x axis in {I}", UNIT, |m| {
        m.ee.rot[(2, 0)]
    }),
    e("Ryx_e", "end-effector y axis in {I}", UNIT, |m| {
        m.ee.rot[(0, 1)]
    }),
    e("Ryy_e", "end-effector y axis in {I}", UNIT, |m| {
        m.ee.rot[(1, 1)]
    }),
    e("Ryz_e", "end-effector y axis in {I}", UNIT, |m| {
        m.ee.rot[(2, 1)]
    }),
    e(
        "dx_goal",
        "goal position − end-effector position (m)",
        REACH,
        |m| m.goal.pos[0] - m.ee.pos[0],
    ),
    e(
        "dy_goal",
        "goal position − end-effector position (m)",
        REACH,
        |m| m.goal.pos[1] - m.ee.pos[1],
    ),
    e(
        "dz_goal",
        "goal position − end-effector position (m)",
        REACH,
        |m| m.goal.pos[2] - m.ee.pos[2],
    ),
    e("Rxx_goal", "goal x axis in {I}", UNIT, |m| {
        m.goal.rot[(0, 0)]
    }),
    e("Rxy_goal", "goal x axis in {I}", UNIT, |m| {
        m.goal.rot[(1, 0)]
    }),
    e("Rxz_goal", "goal x axis in {I}", UNIT, |m| {
        m.goal.rot[(2, 0)]
    }),
    e("Ryx_goal", "goal y axis in {I}", UNIT, |m| {
        m.goal.rot[(0, 1)]
    }),
    e("Ryy_goal", "goal y axis in {I}", UNIT, |m| {
        m.goal.rot[(1, 1)]
    }),
    e("Ryz_goal", "goal y axis in {I}", UNIT, |m| {
        m.goal.rot[(2, 1)]
    }),
    e(
        "rx_err",
        "rotation vector of R_goal·R_eeᵀ (rad)",
        ROT_VEC,
        |m| m.rot_err[0],
    ),
    e(
        "ry_err",
        "rotation vector of R_goal·R_eeᵀ (rad)",
        ROT_VEC,
        |m| m.rot_err[1],
    ),
    e(
        "rz_err",
        "rotation vector of R_goal·R_eeᵀ (rad)",
        ROT_VEC,
        |m| m.rot_err[2],
    ),
    ObsEntry {
        name: "payload_held",
        doc: "1 while the task's object is held",
        half_range: UNIT,
        flag: true,
        value: |m| f64::from(u8::from(m.held)),
    },
    ObsEntry {
        name: "time_left",
        doc: "fraction of the episode left",
        half_range: UNIT,
        flag: true,
        value: |m| m.time_left,
    },
    e(
        "dX_goal_q",
        "goal in ζ space (its IK, eqs. 6–13) − measured ζ (m, rad; ψ wrapped)",
        REACH,
        |m| m.goal_zeta[0] - zeta_of(&m.q)[0],
    ),
    e(
        "dY_goal_q",
        "goal in ζ space − measured ζ (m)",
        REACH,
        |m| m.goal_zeta[1] - zeta_of(&m.q)[1],
    ),
    e(
        "dZ_goal_q",
        "goal in ζ space − measured ζ (m)",
        REACH,
        |m| m.goal_zeta[2] - zeta_of(&m.q)[2],
    ),
    e(
        "dpsi_goal_q",
        "goal in ζ space − measured ζ (rad, wrapped; followed past ±π with `continuous_angles`)",
        ROT_VEC,
        |m| m.psi_err,
    ),
    e(
        "dtheta1_goal_q",
        "goal in ζ space − measured ζ (rad)",
        |_| 4.0 * PI,
        |m| m.goal_zeta[4] - zeta_of(&m.q)[4],
    ),
    e(
        "dtheta2_goal_q",
        "goal in ζ space − measured ζ (rad)",
        |_| 4.0 * PI,
        |m| m.goal_zeta[5] - zeta_of(&m.q)[5],
    ),
];

/// Length of [`OBS_LAYOUT`].
pub const OBS_BASE: usize = 46;

/// The goal errors of `observation.fine_error_scale`, in their order: name, and whether it
/// is a length (else an angle).
pub const FINE_ERROR_ENTRIES: [(&str, bool); 12] = [
    ("dx_goal", true),
    ("dy_goal", true),
    ("dz_goal", true),
    ("rx_err", false),
    ("ry_err", false),
    ("rz_err", false),
    ("dX_goal_q", true),
    ("dY_goal_q", true),
    ("dZ_goal_q", true),
    ("dpsi_goal_q", false),
    ("dtheta1_goal_q", false),
    ("dtheta2_goal_q", false),
];

/// Index in [`OBS_LAYOUT`] of every [`FINE_ERROR_ENTRIES`] entry.
const FINE_ERROR_INDEX: [usize; 12] = {
    let mut idx = [0; 12];
    let mut k = 0;
    while k < 12 {
        let name = FINE_ERROR_ENTRIES[k].0.as_bytes();
        let mut j = 0;
        loop {
            let other = OBS_LAYOUT[j].name.as_bytes();
            if other.len() == name.len() {
                let mut same = true;
                let mut c = 0;
                while c < name.len() {
                    same &= other[c] == name[c];
                    c += 1;
                }
                if same {
                    break;
                }
            }
            j += 1;
        }
        idx[k] = j;
        k += 1;
    }
    idx
};

/// Writes the `fine_*` entries from the observation's own goal errors (`obs[..OBS_BASE]`)
/// into `out`.
pub(super) fn write_fine_errors(scale: [f64; 2], obs: &[f32], out: &mut [f32]) {
    for ((dst, &j), (_, length)) in out
        .iter_mut()
        .zip(&FINE_ERROR_INDEX)
        .zip(&FINE_ERROR_ENTRIES)
    {
        let s = if *length { scale[0] } else { scale[1] };
        *dst = math::tanh(f64::from(obs[j]) / s) as f32;
    }
}

/// The entries of `observation.heading_frame`, in their order: the horizontal ζ-space goal
/// error `(dX_goal_q, dY_goal_q)` and velocity `(vX, vY)` rotated by −ψ (the measured yaw)
/// into the heading frame, in which ZYX roll and pitch act. With `fine_error_scale` the two
/// `fine_h_*` entries follow.
pub const HEADING_ENTRIES: [&str; 4] = ["h_dX_goal_q", "h_dY_goal_q", "h_vX", "h_vY"];

/// `tanh(e/s_p)` of the heading-frame goal error (after [`HEADING_ENTRIES`]).
pub const FINE_HEADING_ENTRIES: [&str; 2] = ["fine_h_dX_goal_q", "fine_h_dY_goal_q"];

/// Writes the heading-frame entries from the measurement: [`HEADING_ENTRIES`], then with a
/// fine scale [`FINE_HEADING_ENTRIES`].
pub(super) fn write_heading(m: &Measured, fine: Option<[f64; 2]>, out: &mut [f32]) {
    let heading = Heading::of(m.q[5]);
    let [ex, ey] = heading.to_heading([m.goal_zeta[0] - m.q[0], m.goal_zeta[1] - m.q[1]]);
    let [vx, vy] = heading.to_heading([m.v[0], m.v[1]]);
    let h = [ex, ey, vx, vy];
    for (dst, v) in out.iter_mut().zip(h) {
        *dst = v as f32;
    }
    if let Some([sp, _]) = fine {
        out[4] = math::tanh(h[0] / sp) as f32;
        out[5] = math::tanh(h[1] / sp) as f32;
    }
}

/// Names of the observation entries before the previous action (from [`OBS_LAYOUT`]).
pub const OBS_BASE_NAMES: [&str; OBS_BASE] = {
    let mut names = [""; OBS_BASE];
    let mut k = 0;
    while k < OBS_BASE {
        names[k] = OBS_LAYOUT[k].name;
        k += 1;
    }
    names
};

/// Writes the observation entries of [`OBS_LAYOUT`] (f32), then the previous action.
pub(super) fn write_observation(m: &Measured, prev_action: &[f32], obs: &mut [f32]) {
    for (dst, entry) in obs.iter_mut().zip(OBS_LAYOUT.iter()) {
        *dst = (entry.value)(m) as f32;
    }
    obs[OBS_BASE..OBS_BASE + prev_action.len()].copy_from_slice(prev_action);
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

/// Bounds of every observation entry (from [`OBS_LAYOUT`]), then `[−1, 1]` for the previous
/// action.
pub(super) fn observation_bounds(cfg: &EnvConfig, act_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let l = &cfg.limits;
    let lim = crate::sim::DivergenceLimits::default();
    let b = BoundsOf {
        arena_half: l.arena_half,
        span: l.arena_half.iter().fold(0.0f64, |m, v| m.max(*v)),
        max_speed: lim.max_speed,
        max_joint_rate: lim.max_joint_rate,
        turn: if cfg.observation.continuous_angles {
            std::f64::consts::TAU
        } else {
            PI
        },
    };
    let (mut low, mut high): (Vec<f32>, Vec<f32>) = OBS_LAYOUT
        .iter()
        .map(|entry| {
            let hi = (entry.half_range)(&b);
            let lo = if entry.flag { 0.0 } else { -hi };
            (lo as f32, hi as f32)
        })
        .unzip();
    low.extend(std::iter::repeat_n(-1.0, act_dim));
    high.extend(std::iter::repeat_n(1.0, act_dim));
    for section in Section::of(cfg) {
        let n = section.len();
        if let Section::Heading(_) = section {
            // As `dX_goal_q` and `vX`; the fine pair in [−1, 1].
            let reach = REACH(&b) as f32;
            let speed = SPEED(&b) as f32;
            low.extend([-reach, -reach, -speed, -speed]);
            high.extend([reach, reach, speed, speed]);
            low.extend(std::iter::repeat_n(-1.0, n - 4));
            high.extend(std::iter::repeat_n(1.0, n - 4));
        } else if let Section::Gate | Section::EventClock(_) = section {
            low.push(0.0);
            high.push(1.0);
        } else {
            // Every other section is squashed or scaled into [−1, 1].
            low.extend(std::iter::repeat_n(-1.0, n));
            high.extend(std::iter::repeat_n(1.0, n));
        }
    }
    (low, high)
}

/// The optional sections of the observation, after the previous action, each with the
/// configuration it is written from. [`Section::of`] is the one place that says which a
/// configuration has and in what order; the entries' names ([`Section::names`]), bounds
/// ([`observation_bounds`]) and values (`Env::observe`) follow it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Section {
    /// `observation.fine_error_scale`: [`FINE_ERROR_ENTRIES`] squashed by `tanh(e/s)`.
    Fine([f64; 2]),
    /// `observation.heading_frame`: [`HEADING_ENTRIES`], then with a fine scale
    /// [`FINE_HEADING_ENTRIES`].
    Heading(Option<[f64; 2]>),
    /// `observation.error_integral`: [`INTEGRAL_ENTRIES`] (the first two
    /// [`INTEGRAL_HEADING_NAMES`] with `heading`).
    Integral {
        /// The integral's bound and unit.
        int: ErrorIntegral,
        /// Whether the horizontal pair is in the heading frame.
        heading: bool,
    },
    /// `observation.dob_disturbance`: [`DISTURBANCE_ENTRIES`].
    Disturbance([f64; 2]),
    /// `actions.residual_washout`: the washout's low-pass state of the six ζ corrections,
    /// `lp_<action>` per unit of `residual_scale`, then with `residual_sigma_scale` that of the
    /// two σ corrections per unit of it.
    Washout([f64; 6], Option<[f64; 2]>),
    /// `actions.residual_gate`: the gate of the coming step, `res_gate` ∈ [0, 1].
    Gate,
    /// `observation.event_clock = τ`: `event_clock = exp(−t/τ)` ∈ [0, 1] of the time since
    /// the latest payload event.
    EventClock(f64),
    /// `observation.privileged`: [`PRIVILEGED_ENTRIES`].
    Privileged,
}

impl Section {
    /// The sections of `cfg`'s observation, in their order.
    pub(super) fn of(cfg: &EnvConfig) -> impl Iterator<Item = Section> + use<> {
        let o = &cfg.observation;
        let fine = o.fine_error_scale;
        [
            fine.map(Section::Fine),
            o.heading_frame.then_some(Section::Heading(fine)),
            o.error_integral.map(|int| Section::Integral {
                int,
                heading: o.heading_frame,
            }),
            o.dob_disturbance.map(Section::Disturbance),
            cfg.actions.residual_washout.map(|_| {
                Section::Washout(cfg.actions.residual_scale, cfg.actions.residual_sigma_scale)
            }),
            cfg.actions.residual_gate.map(|_| Section::Gate),
            o.event_clock.map(Section::EventClock),
            o.privileged.then_some(Section::Privileged),
        ]
        .into_iter()
        .flatten()
    }

    /// The number of the section's entries.
    pub(super) fn len(self) -> usize {
        match self {
            Section::Fine(_) => FINE_ERROR_ENTRIES.len(),
            Section::Heading(fine) => {
                HEADING_ENTRIES.len() + fine.map_or(0, |_| FINE_HEADING_ENTRIES.len())
            }
            Section::Integral { .. } => INTEGRAL_ENTRIES.len(),
            Section::Disturbance(_) => DISTURBANCE_ENTRIES.len(),
            Section::Washout(_, sigma) => 6 + 2 * usize::from(sigma.is_some()),
            Section::Gate | Section::EventClock(_) => 1,
            Section::Privileged => PRIVILEGED_ENTRIES.len(),
        }
    }

    /// The names of the section's entries (`action_names`: the env's actions, whose
    /// corrections the washout names).
    pub(super) fn names(self, action_names: &[String]) -> Vec<String> {
        let names: Vec<String> = match self {
            Section::Fine(_) => FINE_ERROR_ENTRIES
                .iter()
                .map(|(n, _)| format!("fine_{n}"))
                .collect(),
            Section::Heading(_) => HEADING_ENTRIES
                .iter()
                .chain(&FINE_HEADING_ENTRIES)
                .map(|n| n.to_string())
                .collect(),
            Section::Integral { heading, .. } => INTEGRAL_ENTRIES
                .iter()
                .enumerate()
                .map(|(k, (n, _))| match k {
                    0 | 1 if heading => INTEGRAL_HEADING_NAMES[k].to_string(),
                    _ => n.to_string(),
                })
                .collect(),
            Section::Disturbance(_) => DISTURBANCE_ENTRIES.iter().map(|n| n.to_string()).collect(),
            Section::Washout(..) => action_names.iter().map(|a| format!("lp_{a}")).collect(),
            Section::Gate => vec!["res_gate".to_string()],
            Section::EventClock(_) => vec!["event_clock".to_string()],
            Section::Privileged => PRIVILEGED_ENTRIES.iter().map(|n| n.to_string()).collect(),
        };
        names.into_iter().take(self.len()).collect()
    }
}

/// The entries of `observation.error_integral`, in their order (after every other entry),
/// and whether each is a length (else an angle); with `heading_frame` the first two are
/// [`INTEGRAL_HEADING_NAMES`] instead.
pub const INTEGRAL_ENTRIES: [(&str, bool); 6] = [
    ("int_dX_goal_q", true),
    ("int_dY_goal_q", true),
    ("int_dZ_goal_q", true),
    ("int_dpsi_goal_q", false),
    ("int_dtheta1_goal_q", false),
    ("int_dtheta2_goal_q", false),
];

/// The entries of `observation.dob_disturbance`, in their order (after the error integral).
pub const DISTURBANCE_ENTRIES: [&str; 6] = [
    "dis_X",
    "dis_Y",
    "dis_Z",
    "dis_psi",
    "dis_theta1",
    "dis_theta2",
];

/// The entries of `observation.privileged`, in their order (last of all). Each is squashed
/// into `[−1, 1]` by `tanh(x/s)` with the unit `s` of [`Privileged::write`], except the
/// rotors' (`2·F/F_max − 1`).
pub const PRIVILEGED_ENTRIES: [&str; 31] = [
    "priv_dX",
    "priv_dY",
    "priv_dZ",
    "priv_dphi",
    "priv_dtheta",
    "priv_dpsi",
    "priv_dtheta1",
    "priv_dtheta2",
    "priv_dvX",
    "priv_dvY",
    "priv_dvZ",
    "priv_dvphi",
    "priv_dvtheta",
    "priv_dvpsi",
    "priv_dvtheta1",
    "priv_dvtheta2",
    "priv_rotor1",
    "priv_rotor2",
    "priv_rotor3",
    "priv_rotor4",
    "priv_payload",
    "priv_mass",
    "priv_inertia",
    "priv_motor_lag",
    "priv_delay",
    "priv_force_X",
    "priv_force_Y",
    "priv_force_Z",
    "priv_air_X",
    "priv_air_Y",
    "priv_air_Z",
];

/// What `observation.privileged` is written from: the simulator's truth beside what the
/// agent observed.
pub(super) struct Privileged {
    /// True paper coordinates and their rates.
    pub q: [f64; 8],
    pub qdot: [f64; 8],
    /// The observed ones (`q_obs`, `v_obs`).
    pub q_obs: [f64; 8],
    pub v_obs: [f64; 8],
    /// Actual rotor thrusts (N) and their upper limit.
    pub thrust: [f64; 4],
    pub thrust_max: f64,
    /// Mass held at the end-effector (kg: the task's object and any unknown payload).
    pub payload: f64,
    /// The episode's plant against the nominal one: total mass and body inertia ratios.
    pub mass_ratio: f64,
    pub inertia_ratio: f64,
    /// The rotors' lag time constant (s; 0 without lag).
    pub motor_lag: f64,
    /// Action latency plus input delay (s).
    pub delay: f64,
    /// External force on the body without the drag (N, world) and the air's velocity (m/s,
    /// world).
    pub force: [f64; 3],
    pub air: [f64; 3],
}

impl Privileged {
    /// Units: 2 cm / 0.02 rad on the state's offsets, 0.2 m/s / 0.2 rad/s on the rates',
    /// 0.2 kg on the payload, ±20 % on the plant's ratios, 20 ms on the lag, 50 ms on the
    /// delays, 1 N on the force, 5 m/s on the air.
    pub(super) fn write(&self, out: &mut [f32]) {
        let sq = |x: f64, s: f64| math::tanh(x / s) as f32;
        for k in 0..8 {
            let d = if k == 5 {
                wrap_angle(self.q[k] - self.q_obs[k])
            } else {
                self.q[k] - self.q_obs[k]
            };
            out[k] = sq(d, 0.02);
            out[8 + k] = sq(self.qdot[k] - self.v_obs[k], 0.2);
        }
        for (dst, f) in out[16..20].iter_mut().zip(self.thrust) {
            *dst = (2.0 * f / self.thrust_max - 1.0) as f32;
        }
        out[20] = sq(self.payload, 0.2);
        out[21] = sq(self.mass_ratio - 1.0, 0.2);
        out[22] = sq(self.inertia_ratio - 1.0, 0.2);
        out[23] = sq(self.motor_lag, 0.02);
        out[24] = sq(self.delay, 0.05);
        for k in 0..3 {
            out[25 + k] = sq(self.force[k], 1.0);
            out[28 + k] = sq(self.air[k], 5.0);
        }
    }
}

/// Writes `observation.dob_disturbance`'s entries: per ζ channel `k`,
/// `tanh((τ̂_dis,k − G_k(q_meas)) / (M_n,k · s))` with the DOB's estimate `τ̂_dis`, the nominal
/// empty-handed plant's gravity load `G(q_meas)` (the DOB's own hover value) and `s` =
/// `scale[0]` on lengths, `scale[1]` on angles; zeros for a controller without the estimate.
pub(super) fn write_dob_disturbance(
    ctrl: &Controller,
    model: &Model,
    q_meas: &[f64; 8],
    scale: [f64; 2],
    out: &mut [f32],
) {
    let Controller::Dob(dob) = ctrl else {
        out[..6].fill(0.0);
        return;
    };
    let tau = dob.zeta_disturbance();
    let g = gravity_load_paper(model, 0.0, q_meas);
    for (k, dst) in out[..6].iter_mut().enumerate() {
        let s = if k < 3 { scale[0] } else { scale[1] };
        let a = (tau[k] - g[ZETA_INDEX[k]]) / (dob.gains.mn_zeta[k] * s);
        *dst = math::tanh(a) as f32;
    }
}

/// The names of the first two [`INTEGRAL_ENTRIES`] with `heading_frame`.
pub const INTEGRAL_HEADING_NAMES: [&str; 2] = ["int_h_dX_goal_q", "int_h_dY_goal_q"];

/// The measured ζ-space goal error `goal − ζ(q)` (m, rad; ψ wrapped) that
/// `observation.error_integral` integrates: the `d*_goal_q` entries, with `heading` the
/// horizontal pair turned by −ψ as in [`write_heading`].
pub(super) fn zeta_goal_error(q: &[f64; 8], goal_zeta: &[f64; 6], heading: bool) -> [f64; 6] {
    let z = zeta_of(q);
    let mut e = [0.0; 6];
    for k in 0..6 {
        e[k] = goal_zeta[k] - z[k];
    }
    e[3] = wrap_angle(e[3]);
    if heading {
        [e[0], e[1]] = Heading::of(q[5]).to_heading([e[0], e[1]]);
    }
    e
}

/// The body's heading, the yaw ψ of ζ: a horizontal vector's turn from the world into the
/// heading frame (by −ψ) and back (by +ψ), from one `sin_cos` of ψ — so that the
/// observation's heading-frame entries, the error integral and `residual_heading_frame`'s
/// corrections use one rotation and its exact inverse.
#[derive(Debug, Clone, Copy)]
pub(super) struct Heading {
    sin: f64,
    cos: f64,
}

impl Heading {
    /// The heading of yaw `psi` (rad).
    #[inline]
    pub(super) fn of(psi: f64) -> Self {
        let (sin, cos) = math::sin_cos(psi);
        Self { sin, cos }
    }

    /// A world `[x, y]` in the heading frame: turned by −ψ.
    #[inline]
    pub(super) fn to_heading(self, [x, y]: [f64; 2]) -> [f64; 2] {
        let Self { sin: s, cos: c } = self;
        [c * x + s * y, -s * x + c * y]
    }

    /// A heading-frame `[x, y]` in the world: turned by +ψ.
    #[inline]
    pub(super) fn to_world(self, [x, y]: [f64; 2]) -> [f64; 2] {
        let Self { sin: s, cos: c } = self;
        [c * x - s * y, s * x + c * y]
    }
}

#[cfg(test)]
mod tests {
    use super::Heading;
    use crate::math;

    #[test]
    fn the_heading_turns_are_inverse_and_point_along_the_heading() {
        for k in -12..=12 {
            let psi = 0.27 * f64::from(k);
            let h = Heading::of(psi);
            // The body's forward axis (cos ψ, sin ψ) is the heading frame's x.
            let [fx, fy] = h.to_heading([math::cos(psi), math::sin(psi)]);
            assert!(
                (fx - 1.0).abs() < 1e-15 && fy.abs() < 1e-15,
                "ψ {psi}: {fx} {fy}"
            );
            let [wx, wy] = h.to_world([0.0, 1.0]);
            assert!((wx + math::sin(psi)).abs() < 1e-15 && (wy - math::cos(psi)).abs() < 1e-15);
            for v in [[0.3, -1.7], [-2.0, 0.5], [1e-3, 4e2]] {
                let [x, y] = h.to_world(h.to_heading(v));
                let n = math::hypot(v[0], v[1]);
                assert!(
                    (x - v[0]).abs() <= 4e-16 * n && (y - v[1]).abs() <= 4e-16 * n,
                    "ψ {psi}: {v:?} -> {x} {y}"
                );
            }
        }
    }
}
