//! `Reach-v1`: from a randomised hover, bring the end-effector to a random reachable pose;
//! success when the position error stays below `pos_tol` (2 cm) and the orientation error
//! below `ori_tol` (5°) for `hold_time` (0.5 s).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{GoalSampling, StepCtx, StepEvents, Task, hover_start};
use crate::control::ZetaTrajectory;
use crate::dynamics::State;
use crate::env::{EnvConfig, Termination};
use crate::kinematics::{Pose, rotation_angle};
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::Schedule;

/// Settings of `Reach-v1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReachConfig {
    /// Goal sampling around the start position.
    pub goal: GoalSampling,
    /// Success: position tolerance (m).
    pub pos_tol: f64,
    /// Success: orientation tolerance (rad).
    pub ori_tol: f64,
    /// Success: time the error must stay within tolerance (s).
    pub hold_time: f64,
    /// End the episode (terminated) on success.
    pub terminate_on_success: bool,
    /// Duration of the reference planner's quintic to the goal (s).
    pub reference_move_time: f64,
    /// Probability that an episode starts at rest at the goal (its IK: body position, yaw
    /// and joint angles, level) instead of the random hover — a training distribution for
    /// learners, who then see holding the goal from the start ("Learning to Fly in Seconds"
    /// starts 10 % of episodes there). Default 0.
    pub start_at_goal: f64,
}

impl Default for ReachConfig {
    fn default() -> Self {
        Self {
            goal: GoalSampling {
                offset: [1.0, 1.0, 0.5],
                yaw: std::f64::consts::PI,
                theta1: [0.5, std::f64::consts::PI - 0.5],
                theta2: [-1.2, 1.2],
            },
            pos_tol: 0.02,
            ori_tol: 5f64.to_radians(),
            hold_time: 0.5,
            terminate_on_success: true,
            reference_move_time: 3.0,
            start_at_goal: 0.0,
        }
    }
}

/// An episode of `Reach-v1`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct Reach {
    goal: Pose,
    goal_zeta: [f64; 6],
    /// Since when the error has been within the tolerances (s).
    in_tol_since: Option<f64>,
}

impl Task for Reach {
    fn episode_seconds(_cfg: &EnvConfig) -> f64 {
        10.0
    }
    fn tolerance(cfg: &EnvConfig) -> (f64, f64) {
        (cfg.reach.pos_tol, cfg.reach.ori_tol)
    }
    fn reference_move_time(cfg: &EnvConfig) -> f64 {
        cfg.reach.reference_move_time
    }
    fn reset(cfg: &EnvConfig, model: &Arc<Model>, rng: &mut Rng) -> (State, Self) {
        let (p, mut x0) = hover_start(cfg, rng);
        let (goal, goal_zeta) = cfg.reach.goal.sample(model, p, rng);
        // No draw at the default, so that the default's episodes keep their bits.
        if cfg.reach.start_at_goal > 0.0 && rng.uniform() < cfg.reach.start_at_goal {
            let z = goal_zeta;
            x0 = State::at_rest(nalgebra::Vector3::new(z[0], z[1], z[2]), z[3], [z[4], z[5]]);
        }
        (
            x0,
            Self {
                goal,
                goal_zeta,
                in_tol_since: None,
            },
        )
    }

    fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        ZetaTrajectory::new(zeta0, self.goal_zeta, 0.0, cfg.reach.reference_move_time)
    }

    fn goal(&self, _schedule: Option<&Schedule>) -> (Pose, [f64; 6]) {
        (self.goal, self.goal_zeta)
    }

    fn after_step(&mut self, ctx: StepCtx<'_>) -> StepEvents {
        let rc = &ctx.cfg.reach;
        let mut ev = StepEvents::default();
        let pe = (ctx.ee.pos - self.goal.pos).norm();
        let oe = rotation_angle(&ctx.ee.rot, &self.goal.rot);
        if pe < rc.pos_tol && oe < rc.ori_tol {
            let since = *self
                .in_tol_since
                .get_or_insert(ctx.t - ctx.cfg.control_dt());
            if !ctx.succeeded && ctx.t - since >= rc.hold_time - 1e-9 {
                ev.succeeded = true;
                if rc.terminate_on_success {
                    ev.termination = Some(Termination::Success);
                }
            }
        } else {
            self.in_tol_since = None;
        }
        ev
    }
}
