//! The simulator: RK4 at the physics rate on the exact dynamics, with payload pick/release,
//! optional first-order motor lag and divergence detection (SPEC §3).
//!
//! Inputs are held constant over a physics step (zero-order hold) and clamped to the actuator
//! limits. With motor lag on, each rotor's thrust follows its command as
//! `F(t) = F_cmd + (F(t0) − F_cmd)·e^{−(t−t0)/T_m}`, evaluated exactly at every RK4 stage.
//! Attaching or releasing the payload changes the mass distribution of link 2 at once and
//! leaves the state (positions and velocities) unchanged. A step whose result is not finite,
//! or leaves the [`DivergenceLimits`], fails with [`Error::Diverged`] and leaves the state at
//! its last good value.

use crate::math;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::dynamics::{Actuation, ExtWrench, Inputs, ModelAt, State, Wrench, rk4_dispatch};
use crate::error::{Error, Result};
use crate::kinematics::{Pose, fk_body};
use crate::model::Model;

/// Bounds beyond which a state counts as diverged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DivergenceLimits {
    /// |v_world| (m/s).
    pub max_speed: f64,
    /// |ω_b| (rad/s).
    pub max_angular_rate: f64,
    /// |θ̇_i| (rad/s).
    pub max_joint_rate: f64,
    /// |p_world| (m).
    pub max_distance: f64,
}

impl Default for DivergenceLimits {
    fn default() -> Self {
        Self {
            max_speed: 100.0,
            max_angular_rate: 200.0,
            max_joint_rate: 500.0,
            max_distance: 1.0e4,
        }
    }
}

/// Simulator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Physics step (s); default 1 ms (1 kHz).
    pub dt: f64,
    /// Gravity on (off only for conservation tests).
    pub gravity: bool,
    /// Divergence bounds.
    pub limits: DivergenceLimits,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: 1.0e-3,
            gravity: true,
            limits: DivergenceLimits::default(),
        }
    }
}

impl SimConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.05) {
            return Err(Error::config(
                "sim.dt",
                format!("must be in (0, 0.05] s, got {}", self.dt),
            ));
        }
        let l = &self.limits;
        for (name, v) in [
            ("sim.limits.max_speed", l.max_speed),
            ("sim.limits.max_angular_rate", l.max_angular_rate),
            ("sim.limits.max_joint_rate", l.max_joint_rate),
            ("sim.limits.max_distance", l.max_distance),
        ] {
            if v.is_nan() || v <= 0.0 {
                return Err(Error::config(name, format!("must be > 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// One step's inputs at `0`, `dt/2` and `dt` into it ([`Sim::prepare_step`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreparedStep {
    /// The (saturated) inputs at the step's start, middle and end.
    pub inputs: [Inputs; 3],
}

/// One simulated QMS.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Sim {
    #[serde(with = "crate::model::arc_by_config")]
    model: Arc<Model>,
    config: SimConfig,
    state: State,
    payload_kg: f64,
    thrust: [f64; 4],
    time: f64,
}

impl Sim {
    /// A simulator at `state` (no payload; rotor thrust starts at the hover share).
    pub fn new(model: Arc<Model>, config: SimConfig, state: State) -> Result<Self> {
        config.validate()?;
        if !state.is_finite() {
            return Err(Error::input("state", "contains a non-finite value"));
        }
        let hover = model.total_mass(0.0) * model.config.gravity / 4.0;
        Ok(Self {
            model,
            config,
            state,
            payload_kg: 0.0,
            thrust: [hover; 4],
            time: 0.0,
        })
    }

    /// The plant.
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// Settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    /// Current state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Held payload (kg); 0 when nothing is held.
    pub fn payload(&self) -> f64 {
        self.payload_kg
    }
    /// Actual rotor thrusts (differ from the commands while the motor lag settles).
    pub fn rotor_thrust(&self) -> [f64; 4] {
        self.thrust
    }

    /// Replaces the state (and optionally the time); velocities and pose unchanged otherwise.
    pub fn reset(&mut self, state: State, time: f64) -> Result<()> {
        if !state.is_finite() || !time.is_finite() {
            return Err(Error::input("state", "contains a non-finite value"));
        }
        self.state = state;
        self.time = time;
        self.thrust = [self.model.total_mass(self.payload_kg) * self.model.config.gravity / 4.0; 4];
        Ok(())
    }

    /// Grasps (`kg > 0`) or releases (`kg = 0`) the payload; the state is unchanged.
    pub fn set_payload(&mut self, kg: f64) -> Result<()> {
        if !(kg.is_finite() && kg >= 0.0) {
            return Err(Error::input(
                "payload_kg",
                format!("must be finite and >= 0, got {kg}"),
            ));
        }
        self.payload_kg = kg;
        Ok(())
    }

    /// End-effector pose in {I}.
    pub fn ee_pose(&self) -> Pose {
        let t = self.state.theta();
        fk_body(&self.model, &self.state.body_pose(), t[0], t[1])
    }

    /// The inputs the plant applies at the start of the next step for command `cmd`.
    pub fn applied_inputs(&self, cmd: &Inputs) -> Inputs {
        self.applied_saturated(&cmd.saturated(&self.model))
    }

    /// [`Sim::applied_inputs`] of a command already within the actuator limits.
    pub fn applied_saturated(&self, sat: &Inputs) -> Inputs {
        let sat = *sat;
        if self.model.config.rotors.motor_lag {
            Inputs {
                rotor: self.thrust,
                joint: sat.joint,
            }
        } else {
            sat
        }
    }

    /// Advances one physics step under command `cmd` and external wrench `ext`.
    pub fn step(&mut self, cmd: &Inputs, ext: &Wrench) -> Result<()> {
        self.step_saturated(&cmd.saturated(&self.model), ext)
    }

    /// [`Sim::step`] with a command already within the actuator limits (saturated once by
    /// the caller, who also reads [`Sim::applied_saturated`]).
    pub fn step_saturated(&mut self, sat: &Inputs, ext: &Wrench) -> Result<()> {
        let p = self.prepare_step(sat)?;
        let next = self.integrate(&p, ext);
        self.finish_step(next, &p)
    }

    /// The first part of [`Sim::step_saturated`]: the inputs the plant sees at `0`, `dt/2`
    /// and `dt` into the step (with the motor lag, its exact exponential from the present
    /// thrusts). A non-finite command is an error.
    pub fn prepare_step(&self, sat: &Inputs) -> Result<PreparedStep> {
        if sat
            .rotor
            .iter()
            .chain(sat.joint.iter())
            .any(|v| !v.is_finite())
        {
            return Err(Error::input("inputs", "contains a non-finite value"));
        }
        let sat = *sat;
        let dt = self.config.dt;
        let lag = self.model.config.rotors.motor_lag;
        let tm = self.model.config.rotors.motor_time_constant;
        let f0 = self.thrust;
        let inputs_at = |s: f64| {
            if lag {
                let k = math::exp(-s / tm);
                let mut u = sat;
                for (f, start) in u.rotor.iter_mut().zip(f0) {
                    *f += (start - *f) * k;
                }
                u
            } else {
                sat
            }
        };
        Ok(PreparedStep {
            inputs: [0.0, 0.5 * dt, dt].map(inputs_at),
        })
    }

    /// The RK4 step of a prepared step (`None` where it diverges); a group of sims can take
    /// it together instead ([`crate::dynamics::group`]) and hand each its lane.
    pub fn integrate(&self, p: &PreparedStep, ext: &Wrench) -> Option<State> {
        let (next, ok) = rk4_dispatch(
            &ModelAt {
                model: &self.model,
                payload_kg: self.payload_kg,
            },
            &self.state.0,
            &p.inputs.map(Actuation::from),
            &ExtWrench::from(ext),
            self.config.dt,
            self.config.gravity,
        );
        ok.then_some(State(next))
    }

    /// The last part of [`Sim::step_saturated`]: takes the integrated state `next` after the
    /// divergence checks, or names why not.
    pub fn finish_step(&mut self, next: Option<State>, p: &PreparedStep) -> Result<()> {
        let next = next.ok_or_else(|| {
            Error::Diverged(format!("non-finite state at t = {:.3} s", self.time))
        })?;
        self.check_limits(&next)?;
        self.thrust = p.inputs[2].rotor;
        self.state = next;
        self.time += self.config.dt;
        Ok(())
    }

    fn check_limits(&self, x: &State) -> Result<()> {
        let l = &self.config.limits;
        let t = self.time;
        if x.vel_world().norm() > l.max_speed {
            return Err(Error::Diverged(format!(
                "speed above {} m/s at t = {t:.3} s",
                l.max_speed
            )));
        }
        if x.omega_body().norm() > l.max_angular_rate {
            return Err(Error::Diverged(format!(
                "angular rate above {} rad/s at t = {t:.3} s",
                l.max_angular_rate
            )));
        }
        if x.theta_dot().iter().any(|r| r.abs() > l.max_joint_rate) {
            return Err(Error::Diverged(format!(
                "joint rate above {} rad/s at t = {t:.3} s",
                l.max_joint_rate
            )));
        }
        if x.pos_world().norm() > l.max_distance {
            return Err(Error::Diverged(format!(
                "position beyond {} m at t = {t:.3} s",
                l.max_distance
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn sim(motor_lag: bool) -> Sim {
        let mut p = crate::model::PlantConfig::qms();
        p.rotors.motor_lag = motor_lag;
        let model = Arc::new(Model::new(p).unwrap());
        let x0 = State::at_rest(
            nalgebra::Vector3::new(0.0, 0.0, 1.0),
            0.3,
            [std::f64::consts::FRAC_PI_2, 0.0],
        );
        Sim::new(model, SimConfig::default(), x0).unwrap()
    }

    fn hover(s: &Sim) -> Inputs {
        Inputs {
            rotor: [s.model().total_mass(s.payload()) * s.model().config.gravity / 4.0; 4],
            joint: [0.0; 2],
        }
    }

    #[test]
    fn the_hover_thrust_of_the_held_payload_holds_the_vehicle_at_rest() {
        for kg in [0.0, 0.15] {
            let mut s = sim(false);
            s.set_payload(kg).unwrap();
            let u = hover(&s);
            let z0 = s.state().pos_world().z;
            for _ in 0..100 {
                s.step(&u, &Wrench::default()).unwrap();
            }
            // The arm hangs under the centre: no torque, so only rounding moves it.
            assert!((s.state().pos_world().z - z0).abs() < 1e-9, "{kg} kg");
            assert!(s.state().vel_world().norm() < 1e-9);
            // Too little thrust for the payload: it sinks.
            let mut light = sim(false);
            light.set_payload(kg + 0.1).unwrap();
            for _ in 0..100 {
                light.step(&u, &Wrench::default()).unwrap();
            }
            assert!(light.state().pos_world().z < z0 - 1e-3);
        }
    }

    #[test]
    fn commands_beyond_the_actuators_act_as_their_saturation() {
        let (mut a, mut b) = (sim(false), sim(false));
        let r = &a.model().config.rotors;
        let tl = a.model().config.joints.torque_limit;
        let wild = Inputs {
            rotor: [
                1e3,
                -5.0,
                r.thrust_max + 1.0,
                0.5 * (r.thrust_min + r.thrust_max),
            ],
            joint: [10.0 * tl, -10.0 * tl],
        };
        let sat = wild.saturated(a.model());
        assert_eq!(a.applied_inputs(&wild), sat);
        assert!(
            sat.rotor
                .iter()
                .all(|f| (r.thrust_min..=r.thrust_max).contains(f))
        );
        assert_eq!(sat.joint, [tl, -tl]);
        for _ in 0..20 {
            a.step(&wild, &Wrench::default()).unwrap();
            b.step_saturated(&sat, &Wrench::default()).unwrap();
        }
        assert_eq!(a.state(), b.state(), "bit for bit");
    }

    #[test]
    fn the_motor_lag_is_first_order_with_its_time_constant() {
        let mut s = sim(true);
        let tm = s.model().config.rotors.motor_time_constant;
        let f0 = s.rotor_thrust()[0];
        let mut u = hover(&s);
        u.rotor = [f0 + 1.0; 4];
        let steps = (tm / s.config().dt).round() as usize;
        for _ in 0..steps {
            s.step(&u, &Wrench::default()).unwrap();
        }
        // After one time constant 1 − 1/e of the step is reached.
        let reached = s.rotor_thrust()[0] - f0;
        assert!(
            (reached - (1.0 - math::exp(-1.0f64))).abs() < 1e-9,
            "{reached}"
        );
        // What the plant applies is the lagged thrust, not the command.
        assert_eq!(s.applied_inputs(&u).rotor, s.rotor_thrust());
    }

    #[test]
    fn a_diverging_step_is_an_error_that_keeps_the_last_good_state() {
        let mut s = sim(false);
        let before = *s.state();
        let t = s.time();
        let push = Wrench {
            force_world: nalgebra::Vector3::new(1e9, 0.0, 0.0),
            torque_world: nalgebra::Vector3::zeros(),
        };
        let e = s.step(&hover(&s), &push).unwrap_err();
        assert!(matches!(e, Error::Diverged(_)), "{e}");
        assert_eq!(*s.state(), before);
        assert_eq!(s.time(), t);
        // Non-finite inputs and payloads are refused the same way.
        let mut nan = hover(&s);
        nan.joint[1] = f64::NAN;
        assert!(matches!(
            s.step(&nan, &Wrench::default()),
            Err(Error::InvalidInput { .. })
        ));
        assert!(s.set_payload(-1.0).is_err() && s.set_payload(f64::INFINITY).is_err());
        assert_eq!(*s.state(), before);
    }
}
