//! What an episode draws of its plant and disturbances ([`Randomization`], SPEC §5).
//!
//! Two generators, two kinds of draw. The *plant* draws (mass and inertia scales, motor lag,
//! the constant wind force, the noise scale, the action latency) come from the episode's task
//! generator, before the task draws its start and goal. The *disturbances* of the benchmark's
//! sweeps (an unknown payload, wind through drag, an input delay) come from a generator of
//! their own and always draw the same number of values, so that sweeping one of them never
//! shifts the episodes. A range `[a, a]` draws nothing.

use crate::math;
use std::sync::Arc;

use nalgebra::Vector3;

use super::config::{EnvConfig, Randomization};
use crate::error::Result;
use crate::model::{Model, PlantConfig};
use crate::rng::Rng;
use crate::task::draw;

/// One episode's plant.
pub(super) struct PlantDraw {
    /// The plant (the nominal `Arc` when nothing is randomised).
    pub model: Arc<Model>,
    /// Constant wind force (N, world frame, horizontal).
    pub wind_force: Vector3<f64>,
    /// Sensor-noise scale, of its mean and standard deviation alike (0 without noise).
    pub noise_scale: f64,
    /// Action latency (control steps).
    pub latency: usize,
}

/// Draws one episode's plant from `rng` (the task generator).
pub(super) fn draw_plant(
    cfg: &EnvConfig,
    nominal: &Arc<Model>,
    rng: &mut Rng,
) -> Result<PlantDraw> {
    let r = &cfg.randomization;
    let ms = draw(rng, r.mass_scale);
    let is = draw(rng, r.inertia_scale);
    // A certain lag draws nothing, so that switching it on keeps the episodes.
    let lag = r.motor_lag_probability >= 1.0
        || (r.motor_lag_probability > 0.0 && rng.uniform() < r.motor_lag_probability);
    let tm = draw(rng, r.motor_time_constant);
    let model = if ms != 1.0 || is != 1.0 || lag {
        let mut p = cfg.plant.clone();
        scale_plant(&mut p, ms, is);
        p.rotors.motor_lag = lag;
        p.rotors.motor_time_constant = tm;
        Arc::new(Model::new(p)?)
    } else {
        nominal.clone()
    };
    let wind = draw(rng, r.wind_force);
    let wind_force = if wind > 0.0 {
        let a = rng.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
        Vector3::new(wind * math::cos(a), wind * math::sin(a), 0.0)
    } else {
        Vector3::zeros()
    };
    let noise_scale = if cfg.noise.enabled {
        draw(rng, r.noise_scale)
    } else {
        0.0
    };
    let latency = if r.latency_steps[0] < r.latency_steps[1] {
        let span = u64::from(r.latency_steps[1] - r.latency_steps[0] + 1);
        r.latency_steps[0] as usize + (rng.next_u64() % span) as usize
    } else {
        r.latency_steps[0] as usize
    };
    Ok(PlantDraw {
        model,
        wind_force,
        noise_scale,
        latency,
    })
}

/// One episode's disturbances.
pub(super) struct Disturbances {
    /// Payload at the end-effector unknown to every controller (kg).
    pub extra_payload: f64,
    /// Mean wind (m/s, world frame, horizontal).
    pub wind_mean: Vector3<f64>,
    /// Input delay (physics steps).
    pub delay_steps: usize,
}

/// Draws one episode's disturbances from `rng` (their own generator: always three draws).
pub(super) fn draw_disturbances(r: &Randomization, physics_hz: f64, rng: &mut Rng) -> Disturbances {
    let lerp = |v: [f64; 2], u: f64| v[0] + (v[1] - v[0]) * u;
    let extra_payload = lerp(r.payload_kg, rng.uniform());
    let speed = lerp(r.wind_speed, rng.uniform());
    let heading = rng.uniform_in(-std::f64::consts::PI, std::f64::consts::PI);
    let delay_steps = (lerp(r.input_delay_s, rng.uniform()) * physics_hz).round() as usize;
    Disturbances {
        extra_payload,
        wind_mean: Vector3::new(speed * math::cos(heading), speed * math::sin(heading), 0.0),
        delay_steps,
    }
}

/// Scales every mass by `mass` and every inertia by `inertia`.
pub(super) fn scale_plant(p: &mut PlantConfig, mass: f64, inertia: f64) {
    p.body.mass *= mass;
    p.servo.mass *= mass;
    p.link1.mass *= mass;
    p.link2.mass *= mass;
    for row in p.body.inertia.iter_mut() {
        for v in row.iter_mut() {
            *v *= inertia;
        }
    }
    p.link1.inertia_transverse *= inertia;
    p.link1.inertia_axial *= inertia;
    p.link2.inertia_transverse *= inertia;
    p.link2.inertia_axial *= inertia;
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::env::ActionMode;
    use crate::task::TaskKind;

    fn cfg() -> EnvConfig {
        EnvConfig::new(TaskKind::Reach, ActionMode::Dob)
    }

    #[test]
    fn nothing_randomised_draws_nothing_and_keeps_the_nominal_plant() {
        let c = cfg();
        let nominal = Arc::new(Model::new(c.plant.clone()).unwrap());
        let mut rng = Rng::new(4, 0);
        let p = draw_plant(&c, &nominal, &mut rng).unwrap();
        assert!(Arc::ptr_eq(&p.model, &nominal));
        assert_eq!(p.wind_force, Vector3::zeros());
        assert_eq!(p.latency, 0);
        assert_eq!(rng, Rng::new(4, 0), "a degenerate range must not draw");
    }

    #[test]
    fn a_certain_motor_lag_draws_nothing_and_scales_are_applied() {
        let mut c = cfg();
        c.randomization.motor_lag_probability = 1.0;
        c.randomization.mass_scale = [1.2, 1.2];
        let nominal = Arc::new(Model::new(c.plant.clone()).unwrap());
        let mut rng = Rng::new(4, 0);
        let p = draw_plant(&c, &nominal, &mut rng).unwrap();
        assert_eq!(rng, Rng::new(4, 0));
        assert!(p.model.config.rotors.motor_lag);
        let want = 1.2 * nominal.total_mass(0.0);
        assert!((p.model.total_mass(0.0) - want).abs() < 1e-12 * want);
    }

    #[test]
    fn disturbances_always_draw_the_same_count_so_sweeps_do_not_shift_episodes() {
        let mut r = Randomization::default();
        let mut quiet = Rng::new(8, 1);
        let q = draw_disturbances(&r, 1000.0, &mut quiet);
        assert_eq!((q.extra_payload, q.delay_steps), (0.0, 0));
        assert_eq!(q.wind_mean, Vector3::zeros());
        r.payload_kg = [0.0, 0.3];
        r.wind_speed = [2.0, 2.0];
        r.input_delay_s = [0.0, 0.04];
        let mut loud = Rng::new(8, 1);
        let l = draw_disturbances(&r, 1000.0, &mut loud);
        assert_eq!(loud, quiet, "the generators must stay in step");
        assert!((0.0..=0.3).contains(&l.extra_payload) && l.delay_steps <= 40);
        assert!((l.wind_mean.norm() - 2.0).abs() < 1e-12);
    }
}
