//! The paper's §5 scenario under DOB control: the acceptance figures of the simulator issue.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use quadmanip_core::Model;
use quadmanip_core::control::DobGains;
use quadmanip_core::scenario::{RunResult, ScenarioConfig, TRAJECTORY_COLUMNS, run_dob};

fn run(gains: DobGains, noise: bool, seed: u64, log_every: u64) -> RunResult {
    let mut cfg = ScenarioConfig::paper();
    cfg.noise = noise;
    cfg.seed = seed;
    run_dob(Arc::new(Model::qms()), &cfg, gains, "test", log_every).unwrap()
}

fn check_targets(r: &RunResult, max_event_dev: f64) {
    let s = &r.summary;
    assert!(s.diverged.is_none(), "{:?}", s.diverged);
    assert_eq!(s.physics_steps, 70_000);
    for g in &s.segments {
        let pos = g.final_pos_err_m.unwrap();
        let ori = g.final_ori_err_rad.unwrap();
        assert!(
            pos < 0.01,
            "segment {}: final position error {pos} m",
            g.index
        );
        assert!(
            ori < 3f64.to_radians(),
            "segment {}: final orientation error {ori} rad",
            g.index
        );
    }
    assert_eq!(s.events.len(), 2);
    for e in &s.events {
        assert!(
            e.peak_deviation_m < max_event_dev,
            "{}: peak deviation {} m",
            e.kind,
            e.peak_deviation_m
        );
        let rec = e.recovery_time_s.expect("must recover");
        assert!(rec <= 5.0, "{}: recovery {rec} s", e.kind);
    }
    assert!(s.thrust_range_n[0] >= 0.0 && s.thrust_range_n[1] <= 8.0);
    assert!(s.max_joint_torque_nm <= 1.5);
}

#[test]
fn tuned_gains_meet_the_targets_without_noise() {
    check_targets(&run(DobGains::tuned(), false, 0, 0), 0.05);
}

#[test]
fn tuned_gains_meet_the_targets_with_the_papers_noise() {
    for seed in [0, 1] {
        check_targets(&run(DobGains::tuned(), true, seed, 0), 0.08);
    }
}

#[test]
fn paper_gains_do_not_stabilise_the_qms_plant() {
    // README: Table 1 violates eq. (33) on the joints (ρ·g up to 560 against g_v/2 = 50);
    // the run loses the end-effector by metres. If this starts to pass, the README is wrong.
    let r = run(DobGains::paper(), false, 0, 0);
    let worst = r
        .summary
        .segments
        .iter()
        .map(|g| g.final_pos_err_m.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max);
    assert!(worst > 0.1 || r.summary.diverged.is_some(), "worst {worst}");
}

#[test]
fn pick_and_release_happen_exactly_on_time_and_log_is_complete() {
    let r = run(DobGains::tuned(), true, 3, 1);
    assert_eq!(r.log.len(), 70_000);
    let payload = TRAJECTORY_COLUMNS
        .iter()
        .position(|c| *c == "payload_kg")
        .unwrap();
    let picked: Vec<f64> = r
        .log
        .iter()
        .filter(|row| row[payload] > 0.0)
        .map(|row| row[0])
        .collect();
    assert_eq!(picked.first().copied(), Some(15.0));
    assert!((picked.last().unwrap() - 54.999).abs() < 1e-9);
    assert_eq!(r.log[15_000][payload], 0.150);
    // Quaternion columns are unit.
    for row in r.log.iter().step_by(997) {
        let n = (row[4] * row[4] + row[5] * row[5] + row[6] * row[6] + row[7] * row[7]).sqrt();
        assert!((n - 1.0).abs() < 1e-12);
    }
}

#[test]
fn runs_are_bitwise_reproducible() {
    let a = run(DobGains::tuned(), true, 11, 10);
    let b = run(DobGains::tuned(), true, 11, 10);
    assert_eq!(a.log.len(), b.log.len());
    for (x, y) in a.log.iter().zip(b.log.iter()) {
        for (u, v) in x.iter().zip(y.iter()) {
            assert_eq!(u.to_bits(), v.to_bits());
        }
    }
    let c = run(DobGains::tuned(), true, 12, 10);
    assert_ne!(a.log.last(), c.log.last());
}

#[test]
fn required_columns_are_present() {
    for c in [
        "t",
        "X",
        "Y",
        "Z",
        "qw",
        "qx",
        "qy",
        "qz",
        "phi",
        "theta",
        "psi",
        "theta1",
        "theta2",
        "vX",
        "vY",
        "vZ",
        "wx",
        "wy",
        "wz",
        "dtheta1",
        "dtheta2",
        "x_e",
        "y_e",
        "z_e",
        "phi_e",
        "theta_e",
        "psi_e",
        "xd_e",
        "yd_e",
        "zd_e",
        "phid_e",
        "thetad_e",
        "psid_e",
        "F1",
        "F2",
        "F3",
        "F4",
        "tau1",
        "tau2",
        "payload_kg",
    ] {
        assert!(TRAJECTORY_COLUMNS.contains(&c), "missing {c}");
    }
}
