//! Physics identities of the floating-base dynamics (STYLE.md): energy, symmetry,
//! inverse-of-forward, conservation laws and hover equilibrium, on random states.

#![allow(clippy::unwrap_used)]

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use approx::assert_relative_eq;
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use proptest::prelude::*;
use quadmanip_core::dynamics::{
    GenVec, Inputs, State, Wrench, crba, forward_dynamics, kinetic_energy_bodies,
    mass_matrix_paper, mechanical_energy, momentum_world, rnea, state_derivative,
};
use quadmanip_core::kinematics::euler_zyx;
use quadmanip_core::model::{Model, PlantConfig};
use quadmanip_core::sim::{Sim, SimConfig};

fn free_model() -> Model {
    // End stops off so that free motion conserves energy exactly.
    let mut c = PlantConfig::qms();
    c.joints.stop_stiffness = 0.0;
    c.joints.stop_damping = 0.0;
    Model::new(c).unwrap()
}

prop_compose! {
    fn any_state()(
        p in prop::array::uniform3(-3.0..3.0f64),
        axis in prop::array::uniform3(-1.0..1.0f64),
        angle in -3.1..3.1f64,
        t1 in 0.0..std::f64::consts::PI, t2 in -1.5..1.5f64,
        v in prop::array::uniform3(-2.0..2.0f64),
        w in prop::array::uniform3(-3.0..3.0f64),
        td in prop::array::uniform2(-4.0..4.0f64),
    ) -> State {
        let ax = Vector3::from(axis);
        let q = if ax.norm() > 1e-3 {
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(ax), angle)
        } else {
            UnitQuaternion::identity()
        };
        State::new(Vector3::from(p), q, Vector2::new(t1, t2), Vector3::from(v), Vector3::from(w), Vector2::from(td))
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-12)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn half_nu_m_nu_equals_kinetic_energy(x in any_state(), payload in 0.0..0.3f64) {
        let m = Model::qms();
        let nu = x.nu();
        let mm = crba(&m, payload, x.theta());
        let ke_m = 0.5 * nu.dot(&(mm * nu));
        let ke_b = kinetic_energy_bodies(&m, payload, x.theta(), &nu);
        prop_assert!(rel(ke_m, ke_b) < 1e-12, "{} vs {}", ke_m, ke_b);
    }

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(x in any_state(), payload in 0.0..0.3f64) {
        let m = Model::qms();
        let mm = crba(&m, payload, x.theta());
        prop_assert!((mm - mm.transpose()).abs().max() < 1e-15);
        let eig = mm.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.0, "eigenvalues {:?}", eig);
        // Total mass in the translational block.
        prop_assert!((mm[(0, 0)] - m.total_mass(payload)).abs() < 1e-12);
        // The paper-coordinate M is symmetric positive definite away from θ = ±π/2.
        let q = x.q_paper();
        if q[4].abs() < 1.4 {
            let mp = mass_matrix_paper(&m, payload, &q);
            prop_assert!((mp - mp.transpose()).abs().max() < 1e-12);
            prop_assert!(mp.symmetric_eigenvalues().min() > 0.0);
        }
    }

    #[test]
    fn rnea_columns_are_the_crba_matrix(x in any_state(), payload in 0.0..0.3f64) {
        let m = Model::qms();
        let r = x.rot_world_body();
        let mm = crba(&m, payload, x.theta());
        for i in 0..8 {
            let mut e = GenVec::zeros();
            e[i] = 1.0;
            let col = rnea(&m, payload, &r, x.theta(), &GenVec::zeros(), &e, false);
            prop_assert!((col - mm.column(i)).abs().max() < 1e-13);
        }
    }

    #[test]
    fn inverse_dynamics_of_forward_dynamics_returns_tau(
        x in any_state(), payload in 0.0..0.3f64, tau in prop::array::uniform8(-5.0..5.0f64),
    ) {
        let m = Model::qms();
        let r = x.rot_world_body();
        let tau = GenVec::from(tau);
        let a = forward_dynamics(&m, payload, &r, x.theta(), &x.nu(), &tau, true).unwrap();
        let back = rnea(&m, payload, &r, x.theta(), &x.nu(), &a, true);
        prop_assert!((back - tau).abs().max() < 1e-10, "{:?}", back - tau);
    }

    #[test]
    fn free_fall_has_no_internal_forces(x in any_state(), payload in 0.0..0.3f64) {
        // With zero inputs and zero velocities, every body falls at g: v̇_world = −g ẑ, no
        // angular or joint acceleration.
        let m = free_model();
        let x = State::new(x.pos_world(), UnitQuaternion::new_normalize(x.quaternion()),
            Vector2::from(x.theta()), Vector3::zeros(), Vector3::zeros(), Vector2::zeros());
        let d = state_derivative(&m, payload, &x, &Inputs::default(), &Wrench::default(), true).unwrap();
        prop_assert!((d.x_dot[9]).abs() < 1e-12 && (d.x_dot[10]).abs() < 1e-12);
        prop_assert!((d.x_dot[11] + 9.81).abs() < 1e-12);
        for k in 12..17 {
            prop_assert!(d.x_dot[k].abs() < 1e-11, "k={} {}", k, d.x_dot[k]);
        }
    }
}

#[test]
fn power_balance_matches_energy_rate() {
    // dE/dt = ν·τ_inputs for the mechanical energy (gravity on, stops off).
    let m = free_model();
    let x = State::new(
        Vector3::new(0.1, 0.2, 1.0),
        UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7),
        Vector2::new(1.0, 0.3),
        Vector3::new(0.3, -0.2, 0.1),
        Vector3::new(0.5, -0.4, 0.2),
        Vector2::new(1.0, -2.0),
    );
    let u = Inputs {
        rotor: [3.0, 4.0, 2.5, 3.5],
        joint: [0.2, -0.1],
    };
    let ext = Wrench::default();
    let d = state_derivative(&m, 0.1, &x, &u, &ext, true).unwrap();
    let h = 1e-6;
    let e = |s: &State| mechanical_energy(&m, 0.1, s, true);
    let xp = State(x.0 + h * d.x_dot);
    let xm = State(x.0 - h * d.x_dot);
    let de = (e(&xp) - e(&xm)) / (2.0 * h);
    let tau = quadmanip_core::dynamics::generalized_force(
        &m,
        &x.rot_world_body(),
        x.theta(),
        x.theta_dot(),
        &u,
        &ext,
    );
    assert_relative_eq!(de, x.nu().dot(&tau), max_relative = 1e-6);
}

fn free_sim(x: State, gravity: bool) -> Sim {
    let cfg = SimConfig {
        gravity,
        ..SimConfig::default()
    };
    Sim::new(Arc::new(free_model()), cfg, x).unwrap()
}

fn tumbling_state() -> State {
    State::new(
        Vector3::new(0.0, 0.0, 1.0),
        UnitQuaternion::from_euler_angles(0.3, 0.2, -0.5),
        Vector2::new(1.2, 0.4),
        Vector3::new(0.5, -0.3, 0.2),
        Vector3::new(2.0, -1.5, 1.0),
        Vector2::new(3.0, -4.0),
    )
}

#[test]
fn energy_drift_bounded_without_inputs_or_gravity() {
    let mut sim = free_sim(tumbling_state(), false);
    let e0 = mechanical_energy(sim.model(), 0.0, sim.state(), false);
    let mut worst: f64 = 0.0;
    for _ in 0..5000 {
        sim.step(&Inputs::default(), &Wrench::default()).unwrap();
        let e = mechanical_energy(sim.model(), 0.0, sim.state(), false);
        worst = worst.max((e - e0).abs() / e0);
    }
    assert!(worst < 1e-9, "relative energy drift {worst:e} over 5 s");
}

#[test]
fn energy_conserved_with_gravity_and_no_inputs() {
    let mut sim = free_sim(tumbling_state(), true);
    sim.set_payload(0.15).unwrap();
    let e0p = mechanical_energy(sim.model(), 0.15, sim.state(), true);
    for _ in 0..2000 {
        sim.step(&Inputs::default(), &Wrench::default()).unwrap();
    }
    let e = mechanical_energy(sim.model(), 0.15, sim.state(), true);
    assert!((e - e0p).abs() < 1e-9 * e0p.abs().max(1.0), "{e} vs {e0p}");
}

#[test]
fn momentum_conserved_torque_free() {
    let mut sim = free_sim(tumbling_state(), false);
    let (p0, l0) = momentum_world(sim.model(), 0.0, sim.state());
    for _ in 0..5000 {
        sim.step(&Inputs::default(), &Wrench::default()).unwrap();
    }
    let (p, l) = momentum_world(sim.model(), 0.0, sim.state());
    assert!((p - p0).norm() < 1e-10 * p0.norm().max(1.0), "{p} vs {p0}");
    assert!((l - l0).norm() < 1e-9 * l0.norm().max(1.0), "{l} vs {l0}");
}

#[test]
fn hover_with_arm_hanging_down_is_an_equilibrium() {
    let m = Model::qms();
    let x = State::at_rest(Vector3::new(0.0, 0.0, 1.0), 0.3, [FRAC_PI_2, 0.0]);
    let f = m.total_mass(0.0) * m.config.gravity / 4.0;
    let d = state_derivative(
        &m,
        0.0,
        &x,
        &Inputs::uniform_thrust(f),
        &Wrench::default(),
        true,
    )
    .unwrap();
    assert!(d.x_dot.abs().max() < 1e-12, "{:?}", d.x_dot);
    // Same with the payload held, which also hangs below the body centre.
    let f = m.total_mass(0.15) * m.config.gravity / 4.0;
    let d = state_derivative(
        &m,
        0.15,
        &x,
        &Inputs::uniform_thrust(f),
        &Wrench::default(),
        true,
    )
    .unwrap();
    assert!(d.x_dot.abs().max() < 1e-12);
}

#[test]
fn payload_release_keeps_state_continuous() {
    let mut sim = free_sim(tumbling_state(), true);
    sim.set_payload(0.15).unwrap();
    sim.step(&Inputs::uniform_thrust(3.0), &Wrench::default())
        .unwrap();
    let before = *sim.state();
    sim.set_payload(0.0).unwrap();
    assert_eq!(*sim.state(), before);
    // The next step starts from exactly that state; only the dynamics change.
    let mut with = sim.clone();
    with.set_payload(0.15).unwrap();
    sim.step(&Inputs::uniform_thrust(3.0), &Wrench::default())
        .unwrap();
    with.step(&Inputs::uniform_thrust(3.0), &Wrench::default())
        .unwrap();
    // Positions are C¹ across the release: after one step they differ by O(dt²) only.
    let dp = (sim.state().pos_world() - with.state().pos_world()).norm();
    assert!(dp < 1e-5, "{dp}");
    assert_ne!(sim.state(), with.state());
}

#[test]
fn euler_angles_of_state_match_quaternion() {
    let x = State::at_rest(Vector3::zeros(), 1.0, [0.5, 0.1]);
    let e = euler_zyx(&x.rot_world_body());
    assert_relative_eq!(e[2], 1.0, epsilon = 1e-14);
}

#[test]
fn non_finite_inputs_are_rejected_and_state_kept() {
    let mut sim = free_sim(tumbling_state(), true);
    let before = *sim.state();
    let bad = Inputs {
        rotor: [f64::NAN, 1.0, 1.0, 1.0],
        joint: [0.0; 2],
    };
    assert!(sim.step(&bad, &Wrench::default()).is_err());
    assert_eq!(*sim.state(), before);
}

#[test]
fn diverging_simulation_reports_a_reason() {
    let mut sim = free_sim(tumbling_state(), true);
    // A huge external push leaves the speed bounds within a few steps.
    let push = Wrench {
        force_world: Vector3::new(1e7, 0.0, 0.0),
        torque_world: Vector3::zeros(),
    };
    let mut err = None;
    for _ in 0..100 {
        if let Err(e) = sim.step(&Inputs::default(), &push) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("must diverge");
    assert!(e.to_string().contains("speed"), "{e}");
    assert!(sim.state().is_finite());
}
