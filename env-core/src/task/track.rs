//! `Track-v1`: the paper's §5 scenario as an environment — the same targets, timing,
//! 150 g pick at 15 s and release at 55 s, and measurement noise as `quadmanip paper`.
//! The payload is handled by the schedule, not by the agent. Success: every segment's mean
//! end-effector error over its last second below 1 cm and 3°.

use std::sync::Arc;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{StepCtx, StepEvents, Task};
use crate::control::ZetaTrajectory;
use crate::dynamics::State;
use crate::env::EnvConfig;
use crate::kinematics::{Pose, rotation_angle};
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::{ScenarioConfig, Schedule};
use crate::sim::Sim;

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

/// An episode of `Track-v1`: the schedule's current segment and, per segment, the sums of
/// the errors over its last second.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Track {
    segment: usize,
    /// Per segment: (Σ position error, Σ orientation error, samples) over its last second.
    seg_final: Vec<(f64, f64, u32)>,
}

impl Task for Track {
    const NOISE_BY_DEFAULT: bool = true;
    fn episode_seconds(cfg: &EnvConfig) -> f64 {
        cfg.track.scenario.duration
    }
    fn tolerance(cfg: &EnvConfig) -> (f64, f64) {
        (cfg.track.pos_tol, cfg.track.ori_tol)
    }
    fn reference_move_time(cfg: &EnvConfig) -> f64 {
        cfg.track
            .scenario
            .segments
            .first()
            .map_or(5.0, |g| g.move_time)
    }
    fn reset(cfg: &EnvConfig, _model: &Arc<Model>, _rng: &mut Rng) -> (State, Self) {
        let s = &cfg.track.scenario;
        (
            State::at_rest(
                Vector3::from(s.initial_position),
                s.initial_yaw,
                s.initial_joints,
            ),
            Self {
                segment: 0,
                seg_final: vec![(0.0, 0.0, 0); s.segments.len()],
            },
        )
    }

    fn plan(&self, _cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        // The schedule's first segment starts at step 0 and re-plans from here.
        ZetaTrajectory::hold(zeta0)
    }

    fn goal(&self, schedule: Option<&Schedule>) -> (Pose, [f64; 6]) {
        let s = schedule.expect("Track-v1 has a schedule");
        (s.targets[self.segment], s.zeta[self.segment])
    }

    fn before_physics_step(&mut self, cfg: &EnvConfig, t: f64, sim: &Sim) {
        let segs = &cfg.track.scenario.segments;
        let end = segs
            .get(self.segment + 1)
            .map_or(cfg.episode_seconds, |s| s.start);
        if t >= end - 1.0 - 1e-9 {
            let ee = sim.ee_pose();
            let goal = segs[self.segment].target.to_pose();
            let e = &mut self.seg_final[self.segment];
            e.0 += (ee.pos - goal.pos).norm();
            e.1 += rotation_angle(&ee.rot, &goal.rot);
            e.2 += 1;
        }
    }

    fn after_physics_step(
        &mut self,
        k: u64,
        schedule: Option<&Schedule>,
        planner: &mut ZetaTrajectory,
    ) -> Option<f64> {
        let s = schedule?;
        if let Some(i) = s.segment_starting(k) {
            self.segment = i;
            *planner = s.segment_trajectory(i, planner.end(), k);
        }
        s.payload_change(k)
    }

    fn after_step(&mut self, _ctx: StepCtx<'_>) -> StepEvents {
        StepEvents::default()
    }

    /// Every segment's mean error over its last second within the tolerances.
    fn success_at_time_limit(&self, cfg: &EnvConfig) -> Option<bool> {
        let c = &cfg.track;
        Some(self.seg_final.iter().all(|(p, o, n)| {
            *n > 0 && p / f64::from(*n) < c.pos_tol && o / f64::from(*n) < c.ori_tol
        }))
    }

    fn segment_final_errors(&self) -> Vec<(f64, f64)> {
        self.seg_final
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
}
