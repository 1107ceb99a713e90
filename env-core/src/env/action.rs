//! Decoding the agent's action per mode, and the input delay line.

// Index loops mirror the per-component formulas of the action and observation layouts.
#![allow(clippy::needless_range_loop)]

use nalgebra::Vector3;

use super::{Env, MotorCenter};
use crate::control::dob::{body_torque_sc, gravity_load_paper_with};
use crate::control::mix;
use crate::dynamics::Inputs;
use crate::kinematics::EulerTrig;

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
        let mut joint = [a[4] * s[0], a[5] * s[1]];
        if let Some(s) = self.shared.config.actions.motor_wrench_scale {
            let (thrust, n0, j0) = self.wrench_centre();
            let mut torque = Vector3::new(a[1] * s[1], a[2] * s[2], a[3] * s[3]);
            if self.shared.config.actions.motor_gravity_feedforward {
                // (Added only here, so that without it not even a zero's sign changes.)
                torque += n0;
                joint = [j0[0] + joint[0], j0[1] + joint[1]];
            }
            let rotor = mix(&self.shared.model, thrust + a[0] * s[0], &torque).rotor;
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

    /// The actions of motor inputs `u` (the inverse of [`Env::decode_motor`] where the
    /// thrusts and torques are inside the actuators' range); the operating point of wrench
    /// coordinates is computed once for rotors and joints.
    pub(super) fn encode_motor(&self, u: &Inputs) -> [f64; 6] {
        let (t, s) = (&u.rotor, self.joint_scale());
        if let Some(w) = self.shared.config.actions.motor_wrench_scale {
            // The plus-layout rotor map (SPEC §2), of which the mixer is the inverse.
            let g = &self.shared.model.config.rotors;
            let (thrust, n0, j0) = self.wrench_centre();
            let (d, c) = (g.arm_length, g.yaw_moment_coeff);
            return [
                (t.iter().sum::<f64>() - thrust) / w[0],
                (d * (t[1] - t[3]) - n0.x) / w[1],
                (d * (t[2] - t[0]) - n0.y) / w[2],
                (c * (-t[0] + t[1] - t[2] + t[3]) - n0.z) / w[3],
                (u.joint[0] - j0[0]) / s[0],
                (u.joint[1] - j0[1]) / s[1],
            ];
        }
        let r = &self.data.model.config.rotors;
        let rotor: [f64; 4] = match self.shared.config.actions.motor_center {
            MotorCenter::Range => std::array::from_fn(|i| {
                2.0 * (t[i] - r.thrust_min) / (r.thrust_max - r.thrust_min) - 1.0
            }),
            MotorCenter::Hover => {
                let (hover, half) = self.hover_and_half();
                std::array::from_fn(|i| (t[i] - hover) / half)
            }
        };
        [
            rotor[0],
            rotor[1],
            rotor[2],
            rotor[3],
            u.joint[0] / s[0],
            u.joint[1] / s[1],
        ]
    }

    /// Wrench-coordinate `motor` actions: the collective thrust, body torques and joint
    /// torques of a zero action — the level hover of the nominal weight, or with
    /// `motor_gravity_feedforward` the nominal plant's static hold at the measured pose.
    fn wrench_centre(&self) -> (f64, Vector3<f64>, [f64; 2]) {
        if self.shared.config.actions.motor_gravity_feedforward {
            let q = &self.data.q_obs;
            let trig = EulerTrig::of(q);
            let g = gravity_load_paper_with(&self.shared.model, 0.0, q, &trig);
            let thrust = g[2] / (trig.phi.1 * trig.theta.1).max(0.2);
            let n = body_torque_sc(trig.phi, trig.theta, &Vector3::new(g[3], g[4], g[5]));
            return (thrust, n, [g[6], g[7]]);
        }
        let (hover, _) = self.hover_and_half();
        (4.0 * hover, Vector3::zeros(), [0.0; 2])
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
        let head = self.data.delay_head as usize;
        let out = std::mem::replace(&mut self.data.delay[head], cmd);
        // The line is shorter than the largest delay's steps, far below u32::MAX.
        self.data.delay_head = ((head + 1) % self.data.delay.len()) as u32;
        out
    }
}

#[cfg(test)]
mod tests {
    use crate::batch::{AutoReset, Batch};
    use crate::dynamics::{Wrench, generalized_force, rnea::gravity_with};
    use crate::env::{ActionMode, EnvConfig};
    use crate::kinematics::rot_zyx;
    use crate::task::TaskKind;

    /// With `motor_gravity_feedforward` a zero action is the static hold of the nominal plant
    /// at the measured pose: its generalised force equals the gravity load G(q) at level
    /// attitudes (any heading, any arm pose); the actions of the hold's rotor thrusts and
    /// joint torques are zero; and the option needs wrench coordinates.
    #[test]
    fn a_zero_action_with_the_feedforward_is_the_static_hold() {
        let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
        cfg.actions.motor_wrench_scale = Some([6.0, 0.3, 0.3, 0.1]);
        cfg.actions.motor_joint_scale = Some([0.4, 0.2]);
        cfg.actions.motor_gravity_feedforward = true;
        let b = Batch::new(cfg, 1, 3, AutoReset::NextStep, None).unwrap();
        let mut env = b.env(0).unwrap().clone();
        let model = env.shared.model.clone();
        for (psi, t1, t2) in [(0.0, 1.2, 0.3), (2.5, 0.4, -0.9), (-1.3, 2.0, 0.8)] {
            env.data.q_obs = [0.1, -0.2, 1.5, 0.0, 0.0, psi, t1, t2];
            let u = env.decode_motor(&[0.0; 6]);
            let r = rot_zyx(0.0, 0.0, psi);
            let tau = generalized_force(&model, &r, [t1, t2], [0.0; 2], &u, &Wrench::default());
            let arm = crate::dynamics::arm_transforms(&model, [t1, t2]);
            let g = gravity_with(&model, 0.0, &arm, &r);
            for k in 0..8 {
                assert!(
                    (tau[k] - g[k]).abs() < 1e-12 * g.abs().max().max(1.0),
                    "psi {psi}, arm [{t1}, {t2}], component {k}: {} vs {}",
                    tau[k],
                    g[k]
                );
            }
            let a = env.encode_motor(&u);
            assert!(a.iter().all(|v| v.abs() < 1e-12), "{a:?}");
        }
        let mut bad = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
        bad.actions.motor_gravity_feedforward = true;
        let err = Batch::new(bad, 1, 0, AutoReset::NextStep, None).unwrap_err();
        assert!(
            err.to_string()
                .contains("actions.motor_gravity_feedforward"),
            "{err}"
        );
    }
}
