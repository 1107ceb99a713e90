//! The analytic reference policy (DOB in the env's action mode) on seeded episodes, and
//! `Track-v0` against the scenario runner.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use quadmanip_core::Model;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::control::DobGains;
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::eval::evaluate_reference;
use quadmanip_core::scenario::{ScenarioConfig, run_dob};
use quadmanip_core::task::TaskKind;

fn success(task: TaskKind, mode: ActionMode, episodes: usize) -> f64 {
    let r = evaluate_reference(EnvConfig::new(task, mode), episodes, 2024, 128, None).unwrap();
    assert_eq!(r.episodes, episodes);
    r.success_rate
}

#[test]
fn reach_reference_succeeds_in_every_action_mode() {
    for mode in ActionMode::ALL {
        let s = success(TaskKind::Reach, mode, 1000);
        assert!(s >= 0.95, "Reach-v0 {mode}: success {s}");
    }
}

#[test]
fn pick_place_reference_succeeds_in_every_action_mode() {
    for mode in ActionMode::ALL {
        let s = success(TaskKind::PickPlace, mode, 1000);
        assert!(s >= 0.90, "PickPlace-v0 {mode}: success {s}");
    }
}

#[test]
fn track_setpoint_reference_matches_the_runner() {
    let cfg = EnvConfig::new(TaskKind::Track, ActionMode::Setpoint);
    let mut b = Batch::new(cfg, 1, 7, AutoReset::Disabled, None).unwrap();
    loop {
        let a = b.reference_actions().to_vec();
        b.step(&a).unwrap();
        if b.info(0).unwrap().done() {
            break;
        }
    }
    let info = *b.info(0).unwrap();
    assert!(info.truncated && info.success);
    let env_errs = b.env(0).unwrap().track_final_errors();
    let mut sc = ScenarioConfig::paper();
    sc.seed = 7;
    let run = run_dob(Arc::new(Model::qms()), &sc, DobGains::tuned(), "tuned", 0).unwrap();
    for (seg, (p, o)) in run.summary.segments.iter().zip(env_errs) {
        // Same noise stream and controller; the set point travels through an f32 action.
        assert!(
            (seg.final_pos_err_m.unwrap() - p).abs() < 2e-5,
            "{seg:?} vs {p}"
        );
        assert!((seg.final_ori_err_rad.unwrap() - o).abs() < 2e-5);
    }
}
