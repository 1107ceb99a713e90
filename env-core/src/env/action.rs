//! Decoding the agent's action per mode, and the input delay line.

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

use nalgebra::Vector3;

use super::{Env, MotorCenter};
use crate::control::mix;
use crate::dynamics::Inputs;

impl Env {
    /// Decodes a setpoint action into ζ.
    pub(super) fn decode_setpoint(&self, a: &[f64]) -> [f64; 6] {
        let (c, h) = self.setpoint_box();
        std::array::from_fn(|k| c[k] + a[k] * h[k])
    }

    pub(super) fn setpoint_box(&self) -> ([f64; 6], [f64; 6]) {
        let l = &self.shared.config.limits;
        let j = &self.data.model.config.joints;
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

    pub(super) fn decode_motor(&self, a: &[f64]) -> Inputs {
        let r = &self.data.model.config.rotors;
        let s = self.joint_scale();
        let joint = [a[4] * s[0], a[5] * s[1]];
        if let Some(s) = self.shared.config.actions.motor_wrench_scale {
            let (hover, _) = self.hover_and_half();
            let torque = Vector3::new(a[1] * s[1], a[2] * s[2], a[3] * s[3]);
            let rotor = mix(&self.shared.model, 4.0 * hover + a[0] * s[0], &torque).rotor;
            return Inputs { rotor, joint };
        }
        let rotor = match self.shared.config.actions.motor_center {
            MotorCenter::Range => std::array::from_fn(|i| {
                r.thrust_min + 0.5 * (a[i] + 1.0) * (r.thrust_max - r.thrust_min)
            }),
            MotorCenter::Hover => {
                // The plant saturates each rotor to its range.
                let (hover, half) = self.hover_and_half();
                std::array::from_fn(|i| hover + a[i] * half)
            }
        };
        Inputs { rotor, joint }
    }

    /// The rotor actions of thrusts `t` (the inverse of [`Env::decode_motor`] where the
    /// thrusts are inside the rotors' range).
    pub(super) fn encode_rotors(&self, t: &[f64; 4]) -> [f64; 4] {
        if let Some(s) = self.shared.config.actions.motor_wrench_scale {
            // The plus-layout rotor map (SPEC §2), of which the mixer is the inverse.
            let g = &self.shared.model.config.rotors;
            let (hover, _) = self.hover_and_half();
            let (d, c) = (g.arm_length, g.yaw_moment_coeff);
            return [
                (t.iter().sum::<f64>() - 4.0 * hover) / s[0],
                d * (t[1] - t[3]) / s[1],
                d * (t[2] - t[0]) / s[2],
                c * (-t[0] + t[1] - t[2] + t[3]) / s[3],
            ];
        }
        let r = &self.data.model.config.rotors;
        match self.shared.config.actions.motor_center {
            MotorCenter::Range => std::array::from_fn(|i| {
                2.0 * (t[i] - r.thrust_min) / (r.thrust_max - r.thrust_min) - 1.0
            }),
            MotorCenter::Hover => {
                let (hover, half) = self.hover_and_half();
                std::array::from_fn(|i| (t[i] - hover) / half)
            }
        }
    }

    /// `motor` mode: the joint torque per unit joint action (N·m).
    pub(super) fn joint_scale(&self) -> [f64; 2] {
        self.shared
            .config
            .actions
            .motor_joint_scale
            .unwrap_or_else(|| {
                let tl = self.data.model.config.joints.torque_limit;
                [tl, tl]
            })
    }

    /// `MotorCenter::Hover`: the nominal hover thrust per rotor and the thrust per unit action.
    fn hover_and_half(&self) -> (f64, f64) {
        let r = &self.data.model.config.rotors;
        let m = &self.shared.model;
        (
            m.total_mass(0.0) * m.config.gravity / 4.0,
            0.5 * (r.thrust_max - r.thrust_min),
        )
    }

    /// The command that reaches the plant now: `cmd` itself, or with an input delay the one
    /// given that many physics steps ago.
    pub(super) fn delayed(&mut self, cmd: Inputs) -> Inputs {
        if self.data.delay.is_empty() {
            return cmd;
        }
        let out = std::mem::replace(&mut self.data.delay[self.data.delay_head], cmd);
        self.data.delay_head = (self.data.delay_head + 1) % self.data.delay.len();
        out
    }
}
