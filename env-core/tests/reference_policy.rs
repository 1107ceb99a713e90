//! The analytic reference policy (DOB in the env's action mode) on seeded episodes, and
//! `Track-v1` against the scenario runner; `Trajectory-v0` on its default path and a faster one.

#![allow(clippy::unwrap_used)]

use std::sync::Arc;

use quadmanip_core::Model;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::control::DobGains;
use quadmanip_core::env::{ActionMode, EnvConfig, SeedStream};
use quadmanip_core::eval::evaluate_reference;
use quadmanip_core::scenario::{ScenarioConfig, run_dob};
use quadmanip_core::task::TaskKind;

fn success_with(cfg: EnvConfig, episodes: usize) -> f64 {
    let r = evaluate_reference(cfg, episodes, 2024, 128, None).unwrap();
    assert_eq!(r.episodes, episodes);
    r.success_rate
}

fn success(task: TaskKind, mode: ActionMode, episodes: usize) -> f64 {
    success_with(EnvConfig::new(task, mode), episodes)
}

/// The paper's measurement noise on (`Track-v1` has it by default), held-out episodes.
fn noisy(task: TaskKind, mode: ActionMode) -> EnvConfig {
    let mut cfg = EnvConfig::new(task, mode);
    cfg.noise.enabled = true;
    cfg.seed_stream = SeedStream::Eval;
    cfg
}

#[test]
fn the_reference_succeeds_with_the_papers_noise_on_every_task_and_mode() {
    for (task, episodes) in [
        (TaskKind::Reach, 200),
        (TaskKind::PickPlace, 100),
        (TaskKind::Track, 40),
        (TaskKind::Trajectory, 100),
    ] {
        for mode in ActionMode::ALL {
            let s = success_with(noisy(task, mode), episodes);
            assert!(s >= 0.95, "{task} {mode} with noise: success {s}");
        }
    }
}

#[test]
fn reach_reference_succeeds_in_every_action_mode() {
    for mode in ActionMode::ALL {
        let s = success(TaskKind::Reach, mode, 400);
        assert!(s >= 0.95, "Reach-v1 {mode}: success {s}");
    }
}

#[test]
fn pick_place_reference_succeeds_in_every_action_mode() {
    for mode in ActionMode::ALL {
        let s = success(TaskKind::PickPlace, mode, 400);
        assert!(s >= 0.95, "PickPlace-v1 {mode}: success {s}");
    }
}

#[test]
fn trajectory_reference_tracks_the_default_path_and_not_a_path_twice_as_fast() {
    for mode in ActionMode::ALL {
        let s = success(TaskKind::Trajectory, mode, 200);
        assert!(s >= 0.95, "Trajectory-v0 {mode}: success {s}");
        // The RMS criterion has teeth: a lap of 6 s instead of 12 is beyond the reference.
        let mut fast = EnvConfig::new(TaskKind::Trajectory, mode);
        fast.trajectory.period = 6.0;
        fast.episode_seconds = fast.trajectory.ramp_time + 6.0;
        let s = success_with(fast, 50);
        assert!(s < 0.5, "Trajectory-v0 {mode}, 6 s lap: success {s}");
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
