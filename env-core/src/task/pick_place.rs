//! `PickPlace-v1`: reach the object's grasp pose, close the gripper (grasp succeeds when the
//! true end-effector is within `grasp_pos_tol` / `grasp_ori_tol` of it), carry the object —
//! whose mass is randomised — to the place pose, and open the gripper there (success when
//! within `place_pos_tol` / `place_ori_tol`; opening anywhere else drops the object and ends
//! the episode).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{GoalSampling, StepCtx, StepEvents, Task, draw, hover_start};
use crate::control::ZetaTrajectory;
use crate::dynamics::State;
use crate::env::{EnvConfig, Termination};
use crate::kinematics::{Pose, rotation_angle};
use crate::model::Model;
use crate::rng::Rng;
use crate::scenario::Schedule;

/// Settings of `PickPlace-v1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PickPlaceConfig {
    /// Object grasp pose sampling around the start position.
    pub object: GoalSampling,
    /// Place pose sampling around the object's grasp pose.
    pub place: GoalSampling,
    /// Object mass range (kg).
    pub payload_kg: [f64; 2],
    /// Grasp position tolerance (m).
    pub grasp_pos_tol: f64,
    /// Grasp orientation tolerance (rad).
    pub grasp_ori_tol: f64,
    /// Place position tolerance (m).
    pub place_pos_tol: f64,
    /// Place orientation tolerance (rad).
    pub place_ori_tol: f64,
    /// Duration of each reference quintic (s).
    pub reference_move_time: f64,
    /// The reference closes/opens after its measured error has stayed within 75 % of the
    /// tolerances for this long (s).
    pub reference_settle_time: f64,
    /// End the episode (terminated) on success. Off, the episode runs to its time limit with
    /// the place pose as the goal after the release (the benchmark measures the release
    /// transient and the steady state that way).
    pub terminate_on_success: bool,
    /// Time after the grasp during which the goal stays at the grasp pose before it moves to
    /// the place pose (s); 0 by default. The benchmark sets it to measure the pick transient
    /// against a fixed target.
    pub carry_delay: f64,
}

impl Default for PickPlaceConfig {
    fn default() -> Self {
        let pi = std::f64::consts::PI;
        Self {
            object: GoalSampling {
                offset: [1.0, 1.0, 0.4],
                yaw: pi,
                theta1: [0.6, pi - 0.6],
                theta2: [-1.0, 1.0],
            },
            place: GoalSampling {
                offset: [1.0, 1.0, 0.4],
                yaw: pi,
                theta1: [0.6, pi - 0.6],
                theta2: [-1.0, 1.0],
            },
            payload_kg: [0.05, 0.2],
            grasp_pos_tol: 0.02,
            grasp_ori_tol: 10f64.to_radians(),
            place_pos_tol: 0.03,
            place_ori_tol: 10f64.to_radians(),
            reference_move_time: 3.0,
            reference_settle_time: 0.3,
            terminate_on_success: true,
            carry_delay: 0.0,
        }
    }
}

/// An episode of `PickPlace-v1`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct PickPlace {
    object: Pose,
    object_zeta: [f64; 6],
    place: Pose,
    place_zeta: [f64; 6],
    /// The object's mass (kg).
    mass: f64,
    held: bool,
    /// The goal has moved on to the place pose (`carry_delay` after the grasp).
    carrying: bool,
    grasped_at: f64,
    placed: bool,
    /// The reference's gripper decision, and since when its error has been small enough.
    ref_closed: bool,
    ref_in_tol_since: Option<f64>,
}

impl Task for PickPlace {
    const HAS_GRIPPER: bool = true;
    fn episode_seconds(_cfg: &EnvConfig) -> f64 {
        30.0
    }
    fn tolerance(cfg: &EnvConfig) -> (f64, f64) {
        (cfg.pick_place.place_pos_tol, cfg.pick_place.place_ori_tol)
    }
    fn reference_move_time(cfg: &EnvConfig) -> f64 {
        cfg.pick_place.reference_move_time
    }
    fn reset(cfg: &EnvConfig, model: &Arc<Model>, rng: &mut Rng) -> (State, Self) {
        let (p, x0) = hover_start(cfg, rng);
        let pc = &cfg.pick_place;
        let (object, object_zeta) = pc.object.sample(model, p, rng);
        let (place, place_zeta) =
            pc.place
                .sample(model, [object_zeta[0], object_zeta[1], object_zeta[2]], rng);
        let mass = draw(rng, pc.payload_kg);
        (
            x0,
            Self {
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
            },
        )
    }

    fn plan(&self, cfg: &EnvConfig, zeta0: [f64; 6]) -> ZetaTrajectory {
        ZetaTrajectory::new(
            zeta0,
            self.object_zeta,
            0.0,
            cfg.pick_place.reference_move_time,
        )
    }

    fn goal(&self, _schedule: Option<&Schedule>) -> (Pose, [f64; 6]) {
        if self.carrying || self.placed {
            (self.place, self.place_zeta)
        } else {
            (self.object, self.object_zeta)
        }
    }

    fn after_step(&mut self, ctx: StepCtx<'_>) -> StepEvents {
        let pc = &ctx.cfg.pick_place;
        let (ee, t) = (ctx.ee, ctx.t);
        let mut ev = StepEvents::default();
        if !self.held && !self.placed && ctx.gripper_closed {
            let pe = (ee.pos - self.object.pos).norm();
            let oe = rotation_angle(&ee.rot, &self.object.rot);
            if pe < pc.grasp_pos_tol && oe < pc.grasp_ori_tol {
                self.held = true;
                self.grasped_at = t;
                ev.payload = Some(self.mass);
                ev.grasped = true;
            }
        } else if self.held && !ctx.gripper_closed {
            let pe = (ee.pos - self.place.pos).norm();
            let oe = rotation_angle(&ee.rot, &self.place.rot);
            self.held = false;
            ev.payload = Some(0.0);
            if pe < pc.place_pos_tol && oe < pc.place_ori_tol {
                self.placed = true;
                ev.succeeded = true;
                if pc.terminate_on_success {
                    ev.termination = Some(Termination::Success);
                }
            } else {
                self.carrying = false;
                ev.termination = Some(Termination::Dropped);
            }
        }
        // The goal moves on to the place pose `carry_delay` after the grasp.
        if self.held && !self.carrying && t - self.grasped_at >= pc.carry_delay - 1e-9 {
            self.carrying = true;
            *ctx.planner = ZetaTrajectory::from_state(
                &ctx.planner.eval(t),
                self.place_zeta,
                t,
                pc.reference_move_time,
            );
        }
        ev
    }

    /// Closes (or opens) after the measured error has stayed within 75 % of the grasp (place)
    /// tolerances for `reference_settle_time`; updated at every step boundary, so it does
    /// not depend on whether anyone asks.
    fn update_reference_gripper(&mut self, cfg: &EnvConfig, t: f64, ee: &Pose) {
        let pc = &cfg.pick_place;
        if self.placed {
            self.ref_closed = false;
            return;
        }
        let (target, pos_tol, ori_tol) = if self.held {
            (&self.place, pc.place_pos_tol, pc.place_ori_tol)
        } else {
            (&self.object, pc.grasp_pos_tol, pc.grasp_ori_tol)
        };
        let within = (ee.pos - target.pos).norm() < 0.75 * pos_tol
            && rotation_angle(&ee.rot, &target.rot) < 0.75 * ori_tol;
        if within {
            let since = *self.ref_in_tol_since.get_or_insert(t);
            if t - since >= pc.reference_settle_time - 1e-9 {
                self.ref_closed = !self.held;
            }
        } else {
            self.ref_in_tol_since = None;
        }
    }

    fn reference_gripper(&self) -> f64 {
        if self.ref_closed { 1.0 } else { -1.0 }
    }

    fn object_and_place(&self) -> Option<(Option<Pose>, Pose)> {
        Some(((!self.held).then_some(self.object), self.place))
    }
}
