//! The analytic reference policy: the DOB controller's action in the env's action mode,
//! from the same measurement the agent observes, and what its work costs.

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

use crate::math;
use serde::{Deserialize, Serialize};

use super::Env;
use super::config::{ActionMode, MAX_ACT};
use crate::control::Controller;
use crate::control::dob::gravity_load_paper;
use crate::kinematics::{fk, zeta_of};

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

impl Env {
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
            black_box(&env.data.ref_action);
        }));
        let sh = &self.shared;
        let model = sh.model.clone();
        let dt = sh.dt;
        let q = self.data.q_meas;
        let t = self.time();
        let mut ctrl = self.data.ctrl.clone();
        let qdd: [f64; 6] = std::array::from_fn(|k| {
            f64::from(self.data.ref_action[k]) * sh.config.actions.acc_scale[k]
        });
        let (inner_call_ns, inner_calls) = match sh.config.action_mode {
            ActionMode::Motor => (0.0, 0),
            ActionMode::Dob => (
                median_ns(Box::new(|| {
                    black_box(ctrl.step_acceleration(&model, black_box(&q), &qdd, dt));
                })),
                sh.substeps,
            ),
            ActionMode::Setpoint | ActionMode::Residual => {
                let inner = self.data.inner;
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
    /// same measured state the agent sees, at the current step boundary (in `residual` mode
    /// zero, the DOB alone, or with `actions.residual_reference_load` that load's
    /// feed-forward).
    pub fn reference_action(&self, out: &mut [f32]) {
        let residual = self.shared.config.action_mode == ActionMode::Residual;
        for (dst, src) in out
            .iter_mut()
            .zip(self.data.ref_action.iter().take(self.shared.spec.act_dim))
        {
            *dst = if residual { 0.0 } else { src.clamp(-1.0, 1.0) };
        }
        if let (true, Some(kg)) = (residual, self.shared.config.actions.residual_reference_load) {
            self.load_feedforward(kg, out);
        }
    }

    /// `actions.residual_reference_load = kg`: what the DOB's estimates lack of `kg`'s load
    /// after the latest payload event, per unit of the residual scales (see the option).
    fn load_feedforward(&self, kg: f64, out: &mut [f32]) {
        let sh = &self.shared;
        let cfg = &sh.config;
        let real_event = self.data.event_step > u32::from(cfg.actions.residual_gate_at_reset);
        let (Some(since), Controller::Dob(ctrl), true) =
            (self.since_event(), &self.data.ctrl, real_event)
        else {
            return;
        };
        let t = since + sh.spec.control_dt / 2.0;
        let q = &self.data.q_obs;
        let full = gravity_load_paper(&sh.model, kg, q);
        let empty = gravity_load_paper(&sh.model, 0.0, q);
        let sign = if self.payload_held() { 1.0 } else { -1.0 };
        let gains = &ctrl.gains;
        let scaled = |k: usize, mn: f64, g: f64, scale: f64| {
            (sign * (full[k] - empty[k]) / mn * math::exp(-g * t) / scale).clamp(-1.0, 1.0) as f32
        };
        for (c, k) in [0, 1, 2, 5, 6, 7].into_iter().enumerate() {
            out[c] = scaled(
                k,
                gains.mn_zeta[c],
                gains.g_zeta[c],
                cfg.actions.residual_scale[c],
            );
        }
        if let Some(s) = cfg.actions.residual_sigma_scale {
            // The corrections are [φ̈, θ̈]; the σ channels' gains [θ, φ]; φ, θ are entries 3, 4.
            out[6] = scaled(3, gains.mn_sigma[1], gains.g_sigma[1], s[0]);
            out[7] = scaled(4, gains.mn_sigma[0], gains.g_sigma[0], s[1]);
        }
    }

    /// Computes the reference action at the step boundary (once per step, whether or not
    /// anyone reads it, so it never changes the episode).
    pub(super) fn update_reference(&mut self) {
        let sh = self.shared.clone();
        let cfg = &sh.config;
        let t = self.time();
        // A moving goal gives its own reference (with feedforward); else the planner's.
        let reference = self
            .data
            .task
            .moving_reference(t)
            .unwrap_or_else(|| self.data.planner.eval(t));
        let mut a = [0.0f64; MAX_ACT];
        match cfg.action_mode {
            ActionMode::Motor => {
                // The DOB controller sampled at the control rate on the agent's observation.
                let o = self.data.ctrl.step(
                    &sh.model,
                    &self.data.q_obs,
                    &reference,
                    sh.spec.control_dt,
                );
                self.data.v_obs = self.data.ctrl.velocity_estimates();
                a[..6].copy_from_slice(&self.encode_motor(&o.inputs));
            }
            ActionMode::Dob => {
                // Outer PD of eq. (20) at the control rate on the measurement and velocity
                // estimates over the control period (what the agent observes).
                let q = &self.data.q_obs;
                let v = &self.data.v_obs;
                let zeta = zeta_of(q);
                let v = zeta_of(v);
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
                a[..6].copy_from_slice(&self.reference_setpoint_action());
            }
            // The DOB alone: no correction.
            ActionMode::Residual => {}
        }
        if cfg.task.has_gripper() {
            a[6] = self.data.task.reference_gripper();
        }
        self.data.ref_action = a.map(|v| v as f32);
    }

    /// The `setpoint`-mode reference action at the current step boundary: the IK of the
    /// goal (a moving goal's reference led by the re-planning lag of the set-point quintics)
    /// in the set-point box, unclipped.
    pub(super) fn reference_setpoint_action(&self) -> [f64; 6] {
        let sh = &self.shared;
        let t = self.time();
        let (c, h) = self.setpoint_box();
        let mut goal = match self.data.task.moving_reference(t + sh.setpoint_lead) {
            Some(r) => r.0,
            None => self.data.planner.end(),
        };
        goal[3] = crate::kinematics::wrap_angle(goal[3]);
        std::array::from_fn(|k| (goal[k] - c[k]) / h[k])
    }

    /// The task's reference gripper decision from the measured end-effector pose, updated
    /// at every step boundary (so it does not depend on whether anyone asks).
    pub(super) fn update_reference_gripper(&mut self) {
        if !self.shared.config.task.has_gripper() {
            return;
        }
        let sh = self.shared.clone();
        let ee = fk(&sh.model, &self.data.q_obs);
        let t = self.time();
        self.data.task.update_reference_gripper(&sh.config, t, &ee);
    }
}
