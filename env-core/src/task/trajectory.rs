//! `Trajectory-v0`: the end-effector follows a continuous, time-parameterised path — a circle
//! or a figure-eight (Gerono's lemniscate) in a tilted plane — while its orientation changes
//! along it. Success: the RMS position error over the episode below `pos_tol` (2 cm) and the
//! RMS orientation error below `ori_tol` (5°), judged at the time limit.
//!
//! The path is a function of a phase φ(t): the speed ramps up from rest over `ramp_time`
//! (a quintic smooth-step of the phase rate, so position, velocity and acceleration start at
//! zero), then one lap takes `period`. Along it `ψ = ψ0 + A_ψ·sin φ`, `θ1 = θ1₀ + A_1·sin φ`,
//! `θ2 = θ2₀ + A_2·sin 2φ`, and the vehicle's position follows from the end-effector's through
//! the arm's forward kinematics at those angles — the exact inverse of FK (eqs. 11–13), with
//! φ = θ = 0. The analytic reference tracks `ζ(t)` with `ζ̇ = Z′(φ)·φ̇` and
//! `ζ̈ = Z″(φ)·φ̇² + Z′(φ)·φ̈` as feedforward (`Z′`, `Z″` by central differences in φ).
//! Each episode draws the centre (around `center`, within `center_range`), the plane's
//! heading, ψ0, the direction of travel and, with `shape = "random"`, the shape.

use crate::math;
use std::sync::Arc;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{StepCtx, StepEvents, Task};
use crate::control::ZetaTrajectory;
use crate::dynamics::State;
use crate::env::EnvConfig;
use crate::error::{Error, Result};
use crate::kinematics::{Pose, arm_frames, rot_zyx, rotation_angle};
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::Schedule;

/// The path's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathShape {
    /// A circle of radius `size`.
    Circle,
    /// Gerono's lemniscate `(size·sin φ, size·sin φ·cos φ)`.
    FigureEight,
    /// Either, drawn per episode.
    Random,
}

/// Settings of `Trajectory-v0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// `circle`, `figure_eight` or `random` (drawn per episode).
    pub shape: PathShape,
    /// The path's centre, before the episode's offset (m, world frame).
    pub center: [f64; 3],
    /// Half-extent of the centre's uniform offset per axis (m).
    pub center_range: [f64; 3],
    /// Radius of the circle, half-width of the figure-eight (m).
    pub size: f64,
    /// Tilt of the path's plane from horizontal (rad).
    pub tilt: f64,
    /// One lap after the ramp (s); the speed is `2π·size/period` on the circle.
    pub period: f64,
    /// Ramp of the speed from rest (s).
    pub ramp_time: f64,
    /// Swing of the yaw ψ along the path (rad).
    pub yaw_amplitude: f64,
    /// Centre of θ1 (rad) and its swing.
    pub theta1: f64,
    /// Swing of θ1 (rad).
    pub theta1_amplitude: f64,
    /// Centre of θ2 (rad).
    pub theta2: f64,
    /// Swing of θ2 (rad, at twice the lap rate).
    pub theta2_amplitude: f64,
    /// Success: RMS position error bound (m).
    pub pos_tol: f64,
    /// Success: RMS orientation error bound (rad).
    pub ori_tol: f64,
    /// Duration of `setpoint`-mode quintics (s); the reference leads its set points by their
    /// re-planning lag ([`crate::control::replanning_lag`]).
    pub reference_move_time: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            shape: PathShape::Random,
            center: [0.0, 0.0, 1.2],
            center_range: [0.5, 0.5, 0.2],
            size: 0.3,
            tilt: 20f64.to_radians(),
            period: 12.0,
            ramp_time: 3.0,
            yaw_amplitude: 0.5,
            theta1: std::f64::consts::FRAC_PI_2,
            theta1_amplitude: 0.3,
            theta2: 0.0,
            theta2_amplitude: 0.3,
            pos_tol: 0.02,
            ori_tol: 5f64.to_radians(),
            reference_move_time: 0.2,
        }
    }
}

/// An episode of `Trajectory-v0`: the drawn path, the time of the current goal and the
/// squared errors so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Trajectory {
    #[serde(with = "crate::model::arc_by_config")]
    model: Arc<Model>,
    figure_eight: bool,
    center: Vector3<f64>,
    /// The plane's axes (unit, orthogonal).
    u: Vector3<f64>,
    v: Vector3<f64>,
    size: f64,
    /// Lap rate (rad/s, signed by the direction of travel) and the ramp (s).
    omega: f64,
    ramp: f64,
    /// Centres and swings of ψ, θ1, θ2.
    angles: [f64; 3],
    swings: [f64; 3],
    /// Time of the current goal (the last step boundary).
    t: f64,
    sum_pos_sq: f64,
    sum_ori_sq: f64,
    samples: u32,
}

/// Step of the central differences in φ (rad).
const H: f64 = 1e-4;

impl Trajectory {
    /// The phase and its first two time derivatives at `t`.
    fn phase(&self, t: f64) -> (f64, f64, f64) {
        let (w, r) = (self.omega, self.ramp);
        if r > 0.0 && t < r {
            let s = (t / r).max(0.0);
            let (s2, s3) = (s * s, s * s * s);
            // Rate w·S(s), S = 10s³ − 15s⁴ + 6s⁵; the phase is its integral.
            let phase = w * r * s2 * s2 * (2.5 - 3.0 * s + s2);
            let rate = w * s3 * (10.0 - 15.0 * s + 6.0 * s2);
            let acc = w * 30.0 * s2 * (1.0 - 2.0 * s + s2) / r;
            (phase, rate, acc)
        } else {
            (w * (t - 0.5 * r), w, 0.0)
        }
    }

    /// The end-effector goal and ζ at phase `phi`.
    fn at_phase(&self, phi: f64) -> (Pose, [f64; 6]) {
        let (a, b) = if self.figure_eight {
            (
                self.size * math::sin(phi),
                self.size * math::sin(phi) * math::cos(phi),
            )
        } else {
            (self.size * math::cos(phi), self.size * math::sin(phi))
        };
        let p = self.center + a * self.u + b * self.v;
        let psi = self.angles[0] + self.swings[0] * math::sin(phi);
        let t1 = self.angles[1] + self.swings[1] * math::sin(phi);
        let t2 = self.angles[2] + self.swings[2] * math::sin(2.0 * phi);
        let body_rot = rot_zyx(0.0, 0.0, psi);
        let ee = arm_frames(&self.model, t1, t2).ee;
        let body = p - body_rot * ee.pos;
        (
            Pose {
                rot: body_rot * ee.rot,
                pos: p,
            },
            [body.x, body.y, body.z, psi, t1, t2],
        )
    }
}

impl Task for Trajectory {
    fn episode_seconds(cfg: &EnvConfig) -> f64 {
        cfg.trajectory.ramp_time + cfg.trajectory.period
    }
    fn tolerance(cfg: &EnvConfig) -> (f64, f64) {
        (cfg.trajectory.pos_tol, cfg.trajectory.ori_tol)
    }
    fn reference_move_time(cfg: &EnvConfig) -> f64 {
        cfg.trajectory.reference_move_time
    }

    fn validate(cfg: &EnvConfig, model: &Model) -> Result<()> {
        let c = &cfg.trajectory;
        let bad = |f: &str, why: &str| Err(Error::config(format!("trajectory.{f}"), why));
        for (f, v) in [
            ("size", c.size),
            ("period", c.period),
            ("pos_tol", c.pos_tol),
            ("ori_tol", c.ori_tol),
            ("reference_move_time", c.reference_move_time),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, "must be > 0");
            }
        }
        for (f, v) in [
            ("ramp_time", c.ramp_time),
            ("yaw_amplitude", c.yaw_amplitude),
            ("theta1_amplitude", c.theta1_amplitude),
            ("theta2_amplitude", c.theta2_amplitude),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be >= 0");
            }
        }
        if !(c.tilt.is_finite() && c.tilt.abs() <= std::f64::consts::FRAC_PI_2) {
            return bad("tilt", "must be in [-π/2, π/2]");
        }
        let j = &model.config.joints;
        let (lo1, hi1) = (c.theta1 - c.theta1_amplitude, c.theta1 + c.theta1_amplitude);
        if !(lo1 > 0.0 && hi1 < std::f64::consts::PI)
            || lo1 < j.theta1_range[0]
            || hi1 > j.theta1_range[1]
        {
            return bad(
                "theta1",
                "± theta1_amplitude must stay strictly inside (0, π) and the joint range",
            );
        }
        let (lo2, hi2) = (c.theta2 - c.theta2_amplitude, c.theta2 + c.theta2_amplitude);
        if !(lo2.is_finite() && hi2.is_finite())
            || lo2 < j.theta2_range[0]
            || hi2 > j.theta2_range[1]
        {
            return bad(
                "theta2",
                "± theta2_amplitude must stay inside the joint range",
            );
        }
        // The end-effector's path (and so the vehicle, an arm's length away) inside the arena.
        let l = &cfg.limits;
        for k in 0..3 {
            let reach = c.center_range[k] + c.size;
            if !(c.center[k].is_finite()
                && c.center_range[k].is_finite()
                && c.center_range[k] >= 0.0)
                || (c.center[k] - l.arena_center[k]).abs() + reach > l.arena_half[k]
            {
                return bad(
                    "center",
                    "± center_range ± size must stay inside the arena (limits)",
                );
            }
        }
        Ok(())
    }

    fn reset(cfg: &EnvConfig, model: &Arc<Model>, rng: &mut Rng) -> (State, Self) {
        let c = &cfg.trajectory;
        let pi = std::f64::consts::PI;
        let offset: [f64; 3] =
            std::array::from_fn(|k| rng.uniform_in(-c.center_range[k], c.center_range[k]));
        let heading = rng.uniform_in(-pi, pi);
        let psi0 = rng.uniform_in(-pi, pi);
        let direction = if rng.uniform() < 0.5 { 1.0 } else { -1.0 };
        let figure_eight = match c.shape {
            PathShape::Circle => false,
            PathShape::FigureEight => true,
            PathShape::Random => rng.uniform() < 0.5,
        };
        // The plane: u horizontal at `heading`, v tilted up from the horizontal normal to u.
        let (sh, ch) = math::sin_cos(heading);
        let (st, ct) = math::sin_cos(c.tilt);
        let u = Vector3::new(ch, sh, 0.0);
        let v = Vector3::new(-sh * ct, ch * ct, st);
        let task = Self {
            model: model.clone(),
            figure_eight,
            center: Vector3::from(c.center) + Vector3::from(offset),
            u,
            v,
            size: c.size,
            omega: direction * std::f64::consts::TAU / c.period,
            ramp: c.ramp_time,
            angles: [psi0, c.theta1, c.theta2],
            swings: [c.yaw_amplitude, c.theta1_amplitude, c.theta2_amplitude],
            t: 0.0,
            sum_pos_sq: 0.0,
            sum_ori_sq: 0.0,
            samples: 0,
        };
        let (_, z) = task.at_phase(0.0);
        (
            State::at_rest(Vector3::new(z[0], z[1], z[2]), z[3], [z[4], z[5]]),
            task,
        )
    }

    fn plan(&self, _cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        // The reference follows `moving_reference`; the planner only holds the start.
        ZetaTrajectory::hold(zeta0)
    }

    fn moving_reference(&self, t: f64) -> Option<([f64; 6], [f64; 6], [f64; 6])> {
        let (phi, rate, acc) = self.phase(t);
        let (_, z) = self.at_phase(phi);
        let (_, zp) = self.at_phase(phi + H);
        let (_, zm) = self.at_phase(phi - H);
        let d1: [f64; 6] = std::array::from_fn(|k| (zp[k] - zm[k]) / (2.0 * H));
        let d2: [f64; 6] = std::array::from_fn(|k| (zp[k] - 2.0 * z[k] + zm[k]) / (H * H));
        Some((
            z,
            std::array::from_fn(|k| d1[k] * rate),
            std::array::from_fn(|k| d2[k] * rate * rate + d1[k] * acc),
        ))
    }

    fn goal(&self, _schedule: Option<&Schedule>) -> (Pose, [f64; 6]) {
        self.at_phase(self.phase(self.t).0)
    }

    fn after_step(&mut self, ctx: StepCtx<'_>) -> StepEvents {
        self.t = ctx.t;
        let (goal, _) = self.goal(None);
        let e = (ctx.ee.pos - goal.pos).norm();
        let o = rotation_angle(&ctx.ee.rot, &goal.rot);
        self.sum_pos_sq += e * e;
        self.sum_ori_sq += o * o;
        self.samples += 1;
        StepEvents::default()
    }

    /// The RMS errors over the episode within the tolerances.
    fn success_at_time_limit(&self, cfg: &EnvConfig) -> Option<bool> {
        let c = &cfg.trajectory;
        let (p, o) = self.rms();
        Some(self.samples > 0 && p < c.pos_tol && o < c.ori_tol)
    }

    fn segment_final_errors(&self) -> Vec<(f64, f64)> {
        vec![self.rms()]
    }
}

impl Trajectory {
    /// RMS position (m) and orientation (rad) errors over the episode so far.
    fn rms(&self) -> (f64, f64) {
        if self.samples == 0 {
            return (f64::NAN, f64::NAN);
        }
        let n = f64::from(self.samples);
        ((self.sum_pos_sq / n).sqrt(), (self.sum_ori_sq / n).sqrt())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::env::ActionMode;
    use crate::kinematics::{IkOptions, fk, ik};
    use crate::task::TaskKind;

    fn episode(seed: u64) -> (EnvConfig, Arc<Model>, State, Trajectory) {
        let cfg = EnvConfig::new(TaskKind::Trajectory, ActionMode::Dob);
        let model = Arc::new(Model::new(cfg.plant.clone()).unwrap());
        let (x0, t) = Trajectory::reset(&cfg, &model, &mut Rng::new(seed, 0));
        // The task shares the env's plant instead of copying it.
        assert!(Arc::ptr_eq(&t.model, &model));
        (cfg, model, x0, t)
    }

    #[test]
    fn the_goal_is_the_fk_of_its_zeta_and_the_ik_inverts_it() {
        for seed in 0..8 {
            let (_, model, x0, task) = episode(seed);
            // The episode starts with the end-effector on the path, at rest.
            let q0 = x0.q_paper();
            let start = fk(&model, &q0);
            assert!((start.pos - task.at_phase(0.0).0.pos).norm() < 1e-12);
            for k in 0..40 {
                let phi = 0.3 * f64::from(k);
                let (pose, z) = task.at_phase(phi);
                let q = [z[0], z[1], z[2], 0.0, 0.0, z[3], z[4], z[5]];
                let f = fk(&model, &q);
                assert!((f.pos - pose.pos).norm() < 1e-12);
                assert!((f.rot - pose.rot).norm() < 1e-12);
                let (zi, _) = ik(&model, &pose, IkOptions::default()).unwrap();
                for j in 0..6 {
                    let d = if j == 3 {
                        crate::kinematics::wrap_angle(zi[j] - z[j])
                    } else {
                        zi[j] - z[j]
                    };
                    assert!(
                        d.abs() < 1e-9,
                        "seed {seed}, φ {phi}, ζ[{j}]: {} vs {}",
                        zi[j],
                        z[j]
                    );
                }
            }
        }
    }

    #[test]
    fn the_feedforward_is_the_derivative_of_the_reference() {
        let (_, _, _, task) = episode(3);
        let h = 1e-5;
        for &t in &[0.0, 0.5, 1.3, 2.0, 2.7, 6.0, 9.9] {
            let (_, v, a) = task.moving_reference(t).unwrap();
            let (zp, vp, _) = task.moving_reference(t + h).unwrap();
            let (zm, vm, _) = task.moving_reference((t - h).max(0.0)).unwrap();
            let span = t + h - (t - h).max(0.0);
            for k in 0..6 {
                let dv = (zp[k] - zm[k]) / span;
                let da = (vp[k] - vm[k]) / span;
                assert!((v[k] - dv).abs() < 1e-6, "t {t}, ζ̇[{k}]: {} vs {dv}", v[k]);
                assert!((a[k] - da).abs() < 1e-5, "t {t}, ζ̈[{k}]: {} vs {da}", a[k]);
            }
        }
        // At rest at the start.
        let (_, v0, a0) = task.moving_reference(0.0).unwrap();
        assert!(v0.iter().chain(a0.iter()).all(|x| x.abs() < 1e-12));
    }

    #[test]
    fn the_path_closes_after_one_lap_and_the_orientation_changes_along_it() {
        let (cfg, _, _, task) = episode(5);
        let c = &cfg.trajectory;
        let (start, _) = task.goal(None);
        let lap_start = task.phase(c.ramp_time).0;
        let a = task.at_phase(lap_start).0;
        let b = task.at_phase(lap_start + std::f64::consts::TAU).0;
        assert!((a.pos - b.pos).norm() < 1e-12);
        let mut max_turn: f64 = 0.0;
        let mut max_dist: f64 = 0.0;
        for k in 0..100 {
            let (p, _) = task.at_phase(0.0628 * f64::from(k));
            max_turn = max_turn.max(rotation_angle(&p.rot, &start.rot));
            max_dist = max_dist.max((p.pos - start.pos).norm());
        }
        assert!(max_turn > 0.3, "orientation should change: {max_turn}");
        assert!(
            max_dist > 0.99 * c.size,
            "the path should span its size: {max_dist}"
        );
        // The plane is tilted: the path leaves the horizontal by sin(tilt)·size at most.
        let dz = (0..100)
            .map(|k| (task.at_phase(0.0628 * f64::from(k)).0.pos.z - task.center.z).abs())
            .fold(0.0, f64::max);
        assert!(dz > 0.4 * c.size * math::sin(c.tilt) && dz <= c.size * math::sin(c.tilt) + 1e-12);
    }
}
