//! The paper's §5 scenario: 70 s of point-to-point end-effector control from hover through
//! several operating regions, with a 150 g object picked at exactly 15 s and released at
//! exactly 55 s, and the paper's measurement noise N(1e-3, 5e-3) on every measured position
//! and angle, sampled at every controller call.
//!
//! Each segment's end-effector target goes through the IK (eqs. 6–13) to a ζ set point, and
//! a quintic trajectory (§4) leads from the previous set point to it. The DOB controller
//! (eqs. 15–21) — or FMRLC, the paper's comparison ([`run_controller`]) — and the physics both
//! run at 1 kHz by default.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_4, PI};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::control::{Controller, ControllerKind, DobGains, DobOutput, FmrlcGains, ZetaTrajectory};
use crate::dynamics::{Inputs, State, Wrench};
use crate::error::{Error, Result};
use crate::kinematics::{EePose, IkOptions, Pose, euler_zyx, ik, rotation_angle, zeta_of};
use crate::model::Model;
use crate::rng::Rng;
use crate::sim::{Sim, SimConfig};

/// One target segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Start time (s).
    pub start: f64,
    /// End-effector target.
    pub target: EePose,
    /// Duration of the quintic move to it (s).
    pub move_time: f64,
}

/// The scenario's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Total simulated time (s).
    pub duration: f64,
    /// Physics step (s).
    pub dt: f64,
    /// Controller period as a multiple of the physics step.
    pub control_every: u32,
    /// Initial vehicle position (m); at rest, hovering.
    pub initial_position: [f64; 3],
    /// Initial yaw (rad).
    pub initial_yaw: f64,
    /// Initial joint angles (rad).
    pub initial_joints: [f64; 2],
    /// Target segments, in time order; the first starts at 0.
    pub segments: Vec<Segment>,
    /// Time the object is grasped (s).
    pub pick_time: f64,
    /// Time it is released (s).
    pub release_time: f64,
    /// Object mass (kg).
    pub payload_kg: f64,
    /// Measurement noise on (the model's `noise` settings).
    pub noise: bool,
    /// Seed of the noise.
    pub seed: u64,
}

impl ScenarioConfig {
    /// The paper's scenario (§5) on the `qms` plant.
    pub fn paper() -> Self {
        let seg = |start: f64, pos: [f64; 3], euler: [f64; 3]| Segment {
            start,
            target: EePose { pos, euler },
            move_time: 5.0,
        };
        Self {
            duration: 70.0,
            dt: 1.0e-3,
            control_every: 1,
            initial_position: [0.0, 0.0, 1.0],
            initial_yaw: 0.0,
            initial_joints: [std::f64::consts::FRAC_PI_2, 0.0],
            segments: vec![
                // A: arm hanging down, wrist pitched 30°; the object is picked here at 15 s.
                seg(0.0, [0.575, 0.3, 0.9201], [FRAC_PI_2, FRAC_PI_3, 0.0]),
                // B: yaw 45°, wrist −45°, higher and elsewhere.
                seg(
                    20.0,
                    [0.925, -0.475, 1.2439],
                    [-FRAC_PI_2, FRAC_PI_4, -3.0 * FRAC_PI_4],
                ),
                // C: arm swung out to 60°, yaw −30°; the object is released here at 55 s.
                seg(40.0, [0.2075, 0.4629, 0.7509], [0.7137, 0.8481, -1.2373]),
                // D: back near the start, arm at 120°, yaw 90°.
                seg(60.0, [-0.125, 0.0, 0.7335], [PI, FRAC_PI_3, PI]),
            ],
            pick_time: 15.0,
            release_time: 55.0,
            payload_kg: 0.150,
            noise: true,
            seed: 0,
        }
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        let pos = |f: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(f, format!("must be finite and > 0, got {v}")))
            }
        };
        pos("duration", self.duration)?;
        pos("dt", self.dt)?;
        if self.control_every == 0 {
            return Err(Error::config("control_every", "must be >= 1"));
        }
        if self.segments.is_empty() || self.segments[0].start != 0.0 {
            return Err(Error::config(
                "segments",
                "need at least one, the first at t = 0",
            ));
        }
        for (i, w) in self.segments.windows(2).enumerate() {
            if w[1].start <= w[0].start {
                return Err(Error::config(
                    format!("segments[{}].start", i + 1),
                    "segments must start in increasing time order",
                ));
            }
        }
        for (i, s) in self.segments.iter().enumerate() {
            if !(s.move_time.is_finite() && s.move_time >= 0.0) {
                return Err(Error::config(
                    format!("segments[{i}].move_time"),
                    "must be >= 0",
                ));
            }
        }
        if !(self.pick_time >= 0.0 && self.release_time > self.pick_time) {
            return Err(Error::config("release_time", "must come after pick_time"));
        }
        if !(self.payload_kg.is_finite() && self.payload_kg >= 0.0) {
            return Err(Error::config("payload_kg", "must be >= 0"));
        }
        Ok(())
    }
}

/// The scenario's timeline in physics steps of `dt`: when each segment starts, its ζ set
/// point (the IK, eqs. 6–13, of its target) and move time, and the pick and release. One
/// definition for [`run_controller`] and `Track-v1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Physics step (s).
    pub dt: f64,
    /// The physics step at which each segment starts.
    pub segment_steps: Vec<u64>,
    /// Each segment's ζ set point.
    pub zeta: Vec<[f64; 6]>,
    /// Each segment's end-effector target.
    pub targets: Vec<Pose>,
    /// Each segment's quintic duration (s).
    pub move_time: Vec<f64>,
    /// The physics step at which the object is grasped.
    pub pick_step: u64,
    /// The physics step at which it is released.
    pub release_step: u64,
    /// Its mass (kg).
    pub payload_kg: f64,
}

impl Schedule {
    /// The timeline of `cfg` at physics step `dt`; an unreachable target is an error naming
    /// it (`segments[i].target`) before anything runs.
    pub fn new(cfg: &ScenarioConfig, model: &Model, dt: f64) -> Result<Self> {
        let step_at = |t: f64| (t / dt).round() as u64;
        let mut zeta = Vec::with_capacity(cfg.segments.len());
        for (i, s) in cfg.segments.iter().enumerate() {
            let (z, _) = ik(model, &s.target.to_pose(), IkOptions::default())
                .map_err(|e| Error::config(format!("segments[{i}].target"), e.to_string()))?;
            zeta.push(z);
        }
        Ok(Self {
            dt,
            segment_steps: cfg.segments.iter().map(|s| step_at(s.start)).collect(),
            zeta,
            targets: cfg.segments.iter().map(|s| s.target.to_pose()).collect(),
            move_time: cfg.segments.iter().map(|s| s.move_time).collect(),
            pick_step: step_at(cfg.pick_time),
            release_step: step_at(cfg.release_time),
            payload_kg: cfg.payload_kg,
        })
    }

    /// The segment that starts at physics step `k`, if one does.
    pub fn segment_starting(&self, k: u64) -> Option<usize> {
        self.segment_steps.iter().position(|&s| s == k)
    }

    /// The payload from physics step `k` on, if it changes there: the object's mass at the
    /// pick, 0 at the release.
    pub fn payload_change(&self, k: u64) -> Option<f64> {
        if k == self.pick_step {
            Some(self.payload_kg)
        } else {
            (k == self.release_step).then_some(0.0)
        }
    }

    /// The quintic to segment `i` from `from`, starting at physics step `k`.
    pub fn segment_trajectory(&self, i: usize, from: [f64; 6], k: u64) -> ZetaTrajectory {
        ZetaTrajectory::new(from, self.zeta[i], k as f64 * self.dt, self.move_time[i])
    }
}

impl ScenarioConfig {
    /// The configurations the scenario visits: the initial hover and every segment's set point,
    /// each with and without the payload (for the eq. (33) check).
    pub fn visited_configurations(&self, model: &Model) -> Result<Vec<([f64; 8], f64)>> {
        let p = self.initial_position;
        let mut qs = vec![[
            p[0],
            p[1],
            p[2],
            0.0,
            0.0,
            self.initial_yaw,
            self.initial_joints[0],
            self.initial_joints[1],
        ]];
        for (i, s) in self.segments.iter().enumerate() {
            let (z, _) = ik(model, &s.target.to_pose(), IkOptions::default())
                .map_err(|e| Error::config(format!("segments[{i}].target"), e.to_string()))?;
            qs.push([z[0], z[1], z[2], 0.0, 0.0, z[3], z[4], z[5]]);
        }
        Ok(qs
            .into_iter()
            .flat_map(|q| [(q, 0.0), (q, self.payload_kg)])
            .collect())
    }
}

/// One logged row (see [`TRAJECTORY_COLUMNS`]).
pub type LogRow = [f64; TRAJECTORY_COLUMNS.len()];

/// Columns of `trajectory.csv`.
pub const TRAJECTORY_COLUMNS: [&str; 46] = [
    "t",
    "X",
    "Y",
    "Z",
    "qw",
    "qx",
    "qy",
    "qz",
    "phi",
    "theta",
    "psi",
    "theta1",
    "theta2",
    "vX",
    "vY",
    "vZ",
    "wx",
    "wy",
    "wz",
    "dtheta1",
    "dtheta2",
    "x_e",
    "y_e",
    "z_e",
    "phi_e",
    "theta_e",
    "psi_e",
    "xd_e",
    "yd_e",
    "zd_e",
    "phid_e",
    "thetad_e",
    "psid_e",
    "F1",
    "F2",
    "F3",
    "F4",
    "tau1",
    "tau2",
    "payload_kg",
    "X_ref",
    "Y_ref",
    "Z_ref",
    "psi_ref",
    "theta1_ref",
    "theta2_ref",
];

/// Saturation counts (controller calls).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SaturationCounts {
    /// Calls in which the mixer modified the rotor demand.
    pub rotor: u64,
    /// Calls in which joint 1's torque was clipped.
    pub joint1: u64,
    /// Calls in which joint 2's torque was clipped.
    pub joint2: u64,
    /// Calls in which the tilt reference was limited.
    pub tilt: u64,
}

/// Per-segment results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentSummary {
    /// Segment index.
    pub index: usize,
    /// Start and end (s).
    pub span: [f64; 2],
    /// End-effector target.
    pub target: EePose,
    /// ζ set point from the IK.
    pub zeta_target: [f64; 6],
    /// Mean position error over the last second (m); None if the run stopped before.
    pub final_pos_err_m: Option<f64>,
    /// Mean orientation error over the last second (rad); None if the run stopped before.
    pub final_ori_err_rad: Option<f64>,
    /// Time from the segment start after which the error stays below 1 cm and 3° until the
    /// segment ends or a pick/release happens in it (None: never).
    pub settling_time_s: Option<f64>,
    /// RMS of `[F1, F2, F3, F4, τ1, τ2]` over the segment.
    pub rms_effort: [f64; 6],
    /// Saturation counts within the segment.
    pub saturation: SaturationCounts,
}

/// Response to the pick or the release.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventSummary {
    /// `pick` or `release`.
    pub kind: String,
    /// Time (s).
    pub time: f64,
    /// Error just before the event (m).
    pub pos_err_before_m: f64,
    /// Largest end-effector position error from the event to the end of its segment (m).
    pub peak_deviation_m: f64,
    /// Time after the event until the error stays below 1 cm (None: never in the segment).
    pub recovery_time_s: Option<f64>,
}

/// The whole run's summary (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Controller name.
    pub controller: String,
    /// Gain preset name.
    pub gains: String,
    /// Noise on.
    pub noise: bool,
    /// Seed.
    pub seed: u64,
    /// Per segment.
    pub segments: Vec<SegmentSummary>,
    /// Pick and release.
    pub events: Vec<EventSummary>,
    /// Mean wall time of one controller call (ns).
    pub mean_controller_ns: f64,
    /// Controller calls.
    pub controller_calls: u64,
    /// Physics steps.
    pub physics_steps: u64,
    /// Smallest and largest commanded rotor thrust (N).
    pub thrust_range_n: [f64; 2],
    /// Largest |joint torque| (N·m).
    pub max_joint_torque_nm: f64,
    /// Why the run stopped early, if it did.
    pub diverged: Option<String>,
}

/// Result of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: Summary,
    /// Logged rows at the requested rate.
    pub log: Vec<LogRow>,
}

/// Runs the scenario with the DOB controller and `gains` (named `gains_name` in the summary),
/// logging every `log_every`-th physics step (0: no log).
pub fn run_dob(
    model: Arc<Model>,
    cfg: &ScenarioConfig,
    gains: DobGains,
    gains_name: &str,
    log_every: u64,
) -> Result<RunResult> {
    gains.validate()?;
    run_controller(
        model,
        cfg,
        ControllerKind::Dob,
        &gains,
        &FmrlcGains::qms(),
        gains_name,
        log_every,
    )
}

/// Runs the scenario with the controller `kind` (DOB with `dob_gains`, FMRLC with
/// `fmrlc_gains`); `gains_name` labels the gains in the summary.
pub fn run_controller(
    model: Arc<Model>,
    cfg: &ScenarioConfig,
    kind: ControllerKind,
    dob_gains: &DobGains,
    fmrlc_gains: &FmrlcGains,
    gains_name: &str,
    log_every: u64,
) -> Result<RunResult> {
    cfg.validate()?;
    let n_steps = (cfg.duration / cfg.dt).round() as u64;
    let step_at = |t: f64| (t / cfg.dt).round() as u64;
    let schedule = Schedule::new(cfg, &model, cfg.dt)?;
    let (pick_step, release_step) = (schedule.pick_step, schedule.release_step);
    let seg_steps = &schedule.segment_steps;

    let x0 = State::at_rest(
        Vector3::from(cfg.initial_position),
        cfg.initial_yaw,
        cfg.initial_joints,
    );
    let sim_cfg = SimConfig {
        dt: cfg.dt,
        ..SimConfig::default()
    };
    let mut sim = Sim::new(model.clone(), sim_cfg, x0)?;
    let mut rng = Rng::new(cfg.seed, 0);
    let noise = model.config.noise.clone();
    let measure = |x: &State, rng: &mut Rng| {
        let mut q = x.q_paper();
        if cfg.noise {
            for v in q.iter_mut() {
                *v += noise.mean + noise.std * rng.normal();
            }
        }
        q
    };
    // One measurement per physics step: the one taken at time t feeds the controller call
    // at t (the first one also resets the controller).
    let mut q_meas = measure(sim.state(), &mut rng);
    let mut ctrl = Controller::new(kind, dob_gains, fmrlc_gains, &model, &q_meas, 0.0)?;
    let z0 = x0.q_paper();
    let mut traj = ZetaTrajectory::hold(zeta_of(&z0));
    let ctrl_dt = cfg.dt * f64::from(cfg.control_every);

    let mut log = Vec::new();
    let mut pos_err = Vec::with_capacity(n_steps as usize);
    let mut ori_err = Vec::with_capacity(n_steps as usize);
    let mut applied: Vec<[f64; 6]> = Vec::with_capacity(n_steps as usize);
    let mut sat_per_step: Vec<DobOutput> = Vec::new();
    let mut seg = 0usize;
    let mut out = DobOutput::default();
    let mut ctrl_ns: u128 = 0;
    let mut ctrl_calls: u64 = 0;
    let mut diverged = None;
    let mut thrust_range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut max_tau: f64 = 0.0;

    for k in 0..n_steps {
        let t = k as f64 * cfg.dt;
        if let Some(i) = schedule.segment_starting(k) {
            seg = i;
            traj = schedule.segment_trajectory(i, traj.end(), k);
        }
        if let Some(kg) = schedule.payload_change(k) {
            sim.set_payload(kg)?;
        }
        let reference = traj.eval(t);
        if k % u64::from(cfg.control_every) == 0 {
            let t0 = Instant::now();
            out = ctrl.step(&model, &q_meas, &reference, ctrl_dt);
            ctrl_ns += t0.elapsed().as_nanos();
            ctrl_calls += 1;
            sat_per_step.push(out);
        }
        let u = sim.applied_inputs(&out.inputs);
        for f in u.rotor {
            thrust_range[0] = thrust_range[0].min(f);
            thrust_range[1] = thrust_range[1].max(f);
        }
        max_tau = max_tau.max(u.joint[0].abs()).max(u.joint[1].abs());
        let ee = sim.ee_pose();
        let target = cfg.segments[seg].target;
        let target_pose = target.to_pose();
        pos_err.push((ee.pos - target_pose.pos).norm());
        ori_err.push(rotation_angle(&ee.rot, &target_pose.rot));
        applied.push(u.to_array());
        if log_every > 0 && k % log_every == 0 {
            log.push(log_row(&sim, t, &target, &u, &reference.0));
        }
        if let Err(e) = sim.step(&out.inputs, &Wrench::default()) {
            diverged = Some(e.to_string());
            break;
        }
        q_meas = measure(sim.state(), &mut rng);
    }

    let steps_done = pos_err.len() as u64;
    let mut segments = Vec::new();
    for (i, s) in cfg.segments.iter().enumerate() {
        let a = seg_steps[i].min(steps_done) as usize;
        let b = seg_steps
            .get(i + 1)
            .copied()
            .unwrap_or(n_steps)
            .min(steps_done) as usize;
        let last = (b.saturating_sub(step_at(1.0) as usize)).max(a);
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        // Settling is judged up to the first pick/release inside the segment.
        let settle_end = [pick_step, release_step]
            .into_iter()
            .filter(|&e| e as usize > a && (e as usize) < b)
            .min()
            .map_or(b, |e| e as usize);
        let settled_from = (a..settle_end)
            .rev()
            .find(|&j| pos_err[j] >= 0.01 || ori_err[j] >= 3f64.to_radians())
            .map_or(Some(a), |j| (j + 1 < settle_end).then_some(j + 1));
        let mut rms = [0.0; 6];
        for u in &applied[a..b] {
            for c in 0..6 {
                rms[c] += u[c] * u[c];
            }
        }
        let n = (b - a).max(1) as f64;
        let every = cfg.control_every as usize;
        let mut sat = SaturationCounts::default();
        for o in sat_per_step
            .iter()
            .skip(a.div_ceil(every))
            .take((b - a).div_ceil(every))
        {
            sat.rotor += u64::from(o.rotor_saturated);
            sat.joint1 += u64::from(o.joint_saturated[0]);
            sat.joint2 += u64::from(o.joint_saturated[1]);
            sat.tilt += u64::from(o.tilt_limited);
        }
        segments.push(SegmentSummary {
            index: i,
            span: [s.start, b as f64 * cfg.dt],
            target: s.target,
            zeta_target: schedule.zeta[i],
            final_pos_err_m: mean(&pos_err[last..b]),
            final_ori_err_rad: mean(&ori_err[last..b]),
            settling_time_s: settled_from.map(|j| (j - a) as f64 * cfg.dt),
            rms_effort: rms.map(|r| (r / n).sqrt()),
            saturation: sat,
        });
    }
    let mut events = Vec::new();
    for (kind, step) in [("pick", pick_step), ("release", release_step)] {
        if step >= steps_done {
            continue;
        }
        let e = step as usize;
        let end = seg_steps
            .iter()
            .copied()
            .find(|&s| s > step)
            .unwrap_or(n_steps)
            .min(steps_done) as usize;
        let peak = pos_err[e..end].iter().copied().fold(0.0, f64::max);
        let recovered = (e..end)
            .rev()
            .find(|&j| pos_err[j] >= 0.01)
            .map_or(Some(e), |j| (j + 1 < end).then_some(j + 1));
        events.push(EventSummary {
            kind: kind.into(),
            time: step as f64 * cfg.dt,
            pos_err_before_m: pos_err[e.saturating_sub(1)],
            peak_deviation_m: peak,
            recovery_time_s: recovered.map(|j| (j - e) as f64 * cfg.dt),
        });
    }
    Ok(RunResult {
        summary: Summary {
            controller: kind.name().into(),
            gains: gains_name.into(),
            noise: cfg.noise,
            seed: cfg.seed,
            segments,
            events,
            mean_controller_ns: ctrl_ns as f64 / ctrl_calls.max(1) as f64,
            controller_calls: ctrl_calls,
            physics_steps: steps_done,
            thrust_range_n: thrust_range,
            max_joint_torque_nm: max_tau,
            diverged,
        },
        log,
    })
}

fn log_row(sim: &Sim, t: f64, target: &EePose, u: &Inputs, zeta_ref: &[f64; 6]) -> LogRow {
    let x = sim.state();
    let q = x.q_paper();
    let ee = sim.ee_pose();
    let ee_e = euler_zyx(&ee.rot);
    let mut r = [0.0; TRAJECTORY_COLUMNS.len()];
    r[0] = t;
    r[1..8].copy_from_slice(&x.0.as_slice()[0..7]);
    r[8..11].copy_from_slice(&q[3..6]);
    r[11..13].copy_from_slice(&q[6..8]);
    r[13..21].copy_from_slice(&x.0.as_slice()[9..17]);
    r[21..24].copy_from_slice(ee.pos.as_slice());
    r[24..27].copy_from_slice(&ee_e);
    r[27..30].copy_from_slice(&target.pos);
    r[30..33].copy_from_slice(&target.euler);
    r[33..39].copy_from_slice(&u.to_array());
    r[39] = sim.payload();
    r[40..46].copy_from_slice(zeta_ref);
    r
}

/// Writes `trajectory.csv` with [`TRAJECTORY_COLUMNS`].
pub fn write_trajectory_csv(path: &Path, rows: &[LogRow]) -> Result<()> {
    let io = |e: csv::Error| Error::io(path.display().to_string(), e);
    let mut w = csv::Writer::from_path(path).map_err(io)?;
    w.write_record(TRAJECTORY_COLUMNS).map_err(io)?;
    for r in rows {
        w.serialize(&r[..]).map_err(io)?;
    }
    w.flush()
        .map_err(|e| Error::io(path.display().to_string(), e))
}
