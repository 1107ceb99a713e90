//! Environments and the batch: spaces, rewards, termination vs truncation, auto-reset modes,
//! seeding and thread-count determinism, bad actions.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig, REWARD_TERMS, Termination};
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;

fn batch(
    task: TaskKind,
    mode: ActionMode,
    n: usize,
    seed: u64,
    ar: AutoReset,
    threads: Option<usize>,
) -> Batch {
    let pool = threads.map(|t| Batch::thread_pool(t).unwrap());
    Batch::new(EnvConfig::new(task, mode), n, seed, ar, pool).unwrap()
}

fn random_actions(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect()
}

#[test]
fn spaces_and_names_are_consistent() {
    for task in TaskKind::ALL {
        for mode in ActionMode::ALL {
            let b = batch(task, mode, 2, 0, AutoReset::NextStep, None);
            let s = b.spec();
            assert_eq!(s.obs_names.len(), s.obs_dim);
            assert_eq!(s.action_names.len(), s.act_dim);
            // The gripper is an action but in `residual` mode (where the reference closes it).
            let gripper = task == TaskKind::PickPlace && mode != ActionMode::Residual;
            assert_eq!(s.act_dim, if gripper { 7 } else { 6 });
            assert_eq!(b.observations().len(), 2 * s.obs_dim);
            assert!(b.observations().iter().all(|v| v.is_finite()));
            for (k, v) in b.observations().iter().enumerate() {
                let j = k % s.obs_dim;
                assert!(
                    s.obs_low[j] <= *v && *v <= s.obs_high[j],
                    "{} = {v}",
                    s.obs_names[j]
                );
            }
            assert!(
                b.reference_actions()
                    .iter()
                    .all(|v| (-1.0..=1.0).contains(v))
            );
            let mut names = s.obs_names.clone();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), s.obs_dim, "duplicate observation names");
        }
    }
}

#[test]
fn reward_terms_sum_exactly_to_the_reward() {
    let mut b = batch(
        TaskKind::PickPlace,
        ActionMode::Setpoint,
        4,
        3,
        AutoReset::SameStep,
        None,
    );
    let mut rng = Rng::new(9, 9);
    for k in 0..300 {
        let a = if k % 2 == 0 {
            b.reference_actions().to_vec()
        } else {
            random_actions(&mut rng, b.reference_actions().len())
        };
        b.step(&a).unwrap();
        for i in 0..4 {
            let info = b.info(i).unwrap();
            let t = info.reward_terms;
            // Summed left to right in the documented order, as a user would add the info's
            // terms, not with the env's own code.
            let sum = t.pos
                + t.ori
                + t.effort
                + t.smooth
                + t.alive
                + t.success
                + t.crash
                + t.grasp
                + t.precision
                + t.body_rate
                + t.joint_rate;
            assert_eq!(sum.to_bits(), info.reward.to_bits());
            assert_eq!(b.rewards()[i].to_bits(), info.reward.to_bits());
            // The terms are what the docs say they are (default weights 1 and 0.2).
            assert_eq!(t.pos.to_bits(), (-info.pos_err).to_bits());
            assert_eq!(t.ori.to_bits(), (-0.2 * info.ori_err).to_bits());
            assert_eq!(t.to_array().len(), REWARD_TERMS.len());
        }
    }
}

#[test]
fn termination_and_truncation_are_separate_with_reasons() {
    // Full thrust flies out of the arena: terminated (out of bounds), not truncated.
    let mut b = batch(
        TaskKind::Reach,
        ActionMode::Motor,
        1,
        0,
        AutoReset::Disabled,
        None,
    );
    let up = [1.0f32, 1.0, 1.0, 1.0, 0.0, 0.0];
    let mut end = None;
    for _ in 0..500 {
        b.step(&up).unwrap();
        if b.info(0).unwrap().done() {
            end = Some(*b.info(0).unwrap());
            break;
        }
    }
    let end = end.unwrap();
    assert_eq!(end.termination, Some(Termination::OutOfBounds));
    assert!(!end.truncated && b.terminated()[0] && !b.truncated()[0]);
    assert!(end.reward_terms.crash < 0.0);
    // Stepping a finished env without reset is an error in disabled mode; a masked reset fixes it.
    assert!(b.step(&up).is_err());
    b.reset_masked(&[true], None).unwrap();
    b.step(&up).unwrap();

    // Hovering with the reference in setpoint mode until the time limit: truncated only.
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
    cfg.episode_seconds = 1.0;
    cfg.reach.terminate_on_success = false;
    let mut b = Batch::new(cfg, 1, 0, AutoReset::Disabled, None).unwrap();
    for k in 0..50 {
        let a = b.reference_actions().to_vec();
        b.step(&a).unwrap();
        assert_eq!(b.info(0).unwrap().truncated, k == 49);
        assert_eq!(b.info(0).unwrap().termination, None);
    }
}

#[test]
fn next_step_autoreset_returns_reset_observation_with_zero_reward() {
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    cfg.episode_seconds = 0.2; // 10 steps
    let mut b = Batch::new(cfg, 2, 5, AutoReset::NextStep, None).unwrap();
    let a = vec![0.0f32; 2 * b.spec().act_dim];
    for _ in 0..10 {
        b.step(&a).unwrap();
    }
    assert!(b.truncated().iter().all(|t| *t));
    b.step(&a).unwrap();
    assert!(b.was_reset(0) && b.was_reset(1));
    assert_eq!(b.rewards(), &[0.0, 0.0]);
    assert!(!b.truncated()[0] && !b.terminated()[0]);
    // The returned observation is the first of the new episode: full time left.
    let od = b.spec().obs_dim;
    let tl = b
        .spec()
        .obs_names
        .iter()
        .position(|n| n == "time_left")
        .unwrap();
    assert_eq!(b.observations()[tl], 1.0);
    assert_eq!(b.observations()[od + tl], 1.0);
}

#[test]
fn same_step_autoreset_keeps_the_final_observation() {
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    cfg.episode_seconds = 0.2;
    let mut b = Batch::new(cfg, 1, 5, AutoReset::SameStep, None).unwrap();
    let a = vec![0.0f32; b.spec().act_dim];
    let tl = b
        .spec()
        .obs_names
        .iter()
        .position(|n| n == "time_left")
        .unwrap();
    for k in 0..10 {
        b.step(&a).unwrap();
        assert_eq!(b.has_final(0), k == 9);
    }
    assert!(b.truncated()[0]);
    assert_eq!(b.final_observations()[tl], 0.0);
    assert_eq!(b.observations()[tl], 1.0);
    assert!(b.info(0).unwrap().episode.is_some());
}

fn rollout(threads: usize, seed: u64, steps: usize) -> (Vec<u32>, Vec<u64>) {
    let mut b = batch(
        TaskKind::PickPlace,
        ActionMode::Motor,
        16,
        seed,
        AutoReset::SameStep,
        Some(threads),
    );
    let mut rng = Rng::new(seed, 77);
    let mut obs = Vec::new();
    let mut rew = Vec::new();
    for k in 0..steps {
        let a = if k % 3 == 0 {
            random_actions(&mut rng, b.reference_actions().len())
        } else {
            b.reference_actions().to_vec()
        };
        b.step(&a).unwrap();
        obs.extend(b.observations().iter().map(|v| v.to_bits()));
        rew.extend(b.rewards().iter().map(|v| v.to_bits()));
    }
    (obs, rew)
}

#[test]
fn results_are_bitwise_identical_for_any_thread_count() {
    let base = rollout(1, 42, 150);
    for threads in [2, 8] {
        assert!(
            rollout(threads, 42, 150) == base,
            "differs with {threads} threads"
        );
    }
    assert!(rollout(2, 42, 150) == base, "differs between repeated runs");
    assert!(rollout(2, 43, 150) != base, "seed has no effect");
}

#[test]
fn reset_with_seed_reproduces_episodes() {
    let mut b = batch(
        TaskKind::Reach,
        ActionMode::Setpoint,
        3,
        1,
        AutoReset::NextStep,
        None,
    );
    b.reset(Some(100)).unwrap();
    let first = b.observations().to_vec();
    for _ in 0..20 {
        let a = b.reference_actions().to_vec();
        b.step(&a).unwrap();
    }
    b.reset(Some(100)).unwrap();
    assert_eq!(b.observations(), &first[..]);
    b.reset(Some(101)).unwrap();
    assert_ne!(b.observations(), &first[..]);
    // Envs of a batch differ from each other.
    let od = b.spec().obs_dim;
    assert_ne!(&first[..od], &first[od..2 * od]);
}

#[test]
fn bad_actions_are_rejected_and_nothing_changes() {
    let mut b = batch(
        TaskKind::Reach,
        ActionMode::Motor,
        2,
        0,
        AutoReset::NextStep,
        None,
    );
    let before = b.observations().to_vec();
    let ad = b.spec().act_dim;
    assert!(b.step(&vec![0.0; ad]).is_err()); // wrong length
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut a = vec![0.0f32; 2 * ad];
        a[ad + 3] = bad;
        let e = b.step(&a).unwrap_err().to_string();
        assert!(e.contains("env 1") && e.contains("component 3"), "{e}");
    }
    assert_eq!(b.observations(), &before[..]);
    // Huge values are clipped to the Box, not rejected.
    b.step(&vec![1e30; 2 * ad]).unwrap();
    b.step(&vec![-1e30; 2 * ad]).unwrap();
    assert!(b.observations().iter().all(|v| v.is_finite()));
}

#[test]
fn unknown_options_are_named() {
    let ov = serde_json::json!({"reach": {"pos_tolx": 0.1}});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov)
        .unwrap_err()
        .to_string();
    assert!(e.contains("reach.pos_tolx"), "{e}");
    let ov = serde_json::json!({"control_hz": 33.0});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov)
        .unwrap_err()
        .to_string();
    assert!(e.contains("physics_hz"), "{e}");
    let ov = serde_json::json!({"plant": {"body": {"mass": -1.0}}});
    let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov)
        .unwrap_err()
        .to_string();
    assert!(e.contains("body.mass"), "{e}");
    // Ill-typed values and removed required fields are named by their path too.
    for (ov, field) in [
        (
            serde_json::json!({"reward": {"pos": "high"}}),
            "`reward.pos`",
        ),
        (
            serde_json::json!({"actions": {"acc_scale": [1.0, 2.0]}}),
            "`actions.acc_scale`",
        ),
        (serde_json::json!({"noise": null}), "`noise`: is required"),
        (
            serde_json::json!({"reach": {"goal": {"offset": null}}}),
            "`reach.goal.offset`",
        ),
    ] {
        let e = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov)
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{e} should name {field}");
    }
    // A null for an optional field restores its default.
    let ov = serde_json::json!({"actions": {"setpoint_move_time": null}});
    let c = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Dob, &ov).unwrap();
    assert_eq!(c.actions.setpoint_move_time, None);
    assert!("Fly-v0".parse::<TaskKind>().is_err());
    assert!("torque".parse::<ActionMode>().is_err());
    assert_eq!(
        "quadmanip/Reach-v1".parse::<TaskKind>().unwrap(),
        TaskKind::Reach
    );
}

#[test]
fn domain_randomisation_changes_episodes_deterministically() {
    let ov = serde_json::json!({"randomization": {
        "mass_scale": [0.8, 1.2], "inertia_scale": [0.8, 1.2], "motor_lag_probability": 0.5,
        "motor_time_constant": [0.01, 0.02], "wind_force": [0.0, 0.5], "gust_std": 0.1,
        "noise_scale": [0.5, 1.5], "latency_steps": [0, 2]},
        "noise": {"enabled": true, "mean": 0.0, "std": 0.002}});
    let run = |ov: &serde_json::Value| {
        let cfg = EnvConfig::with_overrides(TaskKind::Reach, ActionMode::Setpoint, ov).unwrap();
        let mut b = Batch::new(cfg, 8, 4, AutoReset::SameStep, None).unwrap();
        let masses: Vec<f64> = (0..8)
            .map(|i| b.env(i).unwrap().sim().model().config.body.mass)
            .collect();
        let mut succ = 0;
        for _ in 0..600 {
            let a = b.reference_actions().to_vec();
            b.step(&a).unwrap();
            for i in 0..8 {
                succ += usize::from(b.info(i).unwrap().episode.is_some_and(|e| e.success));
            }
        }
        (succ, b.observations().to_vec(), masses)
    };
    let (s1, o1, m1) = run(&ov);
    let (s2, o2, m2) = run(&ov);
    assert_eq!(o1, o2);
    assert_eq!((s1, &m1), (s2, &m2));
    // It does change the episodes: every env's vehicle mass is drawn within ±20 %, and the
    // rollout differs from the same seed without randomisation.
    assert!(m1.iter().all(|m| (0.8..=1.2).contains(m)), "{m1:?}");
    assert!(m1.windows(2).all(|w| w[0] != w[1]), "{m1:?}");
    let plain = serde_json::json!({"noise": {"enabled": true, "mean": 0.0, "std": 0.002}});
    let (_, o3, m3) = run(&plain);
    assert!(m3.iter().all(|m| *m == 1.0));
    assert_ne!(o1, o3);
    assert!(
        s1 >= 6,
        "reference should still mostly succeed under randomisation: {s1}"
    );
}

#[test]
fn fmrlc_tracks_set_points_only_and_observes_the_zeta_goal() {
    use quadmanip_core::control::ControllerKind;
    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Dob);
    cfg.controller = ControllerKind::Fmrlc;
    let e = Batch::new(cfg, 1, 0, AutoReset::SameStep, None).unwrap_err();
    assert!(e.to_string().contains("`controller`"), "{e}");

    let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Setpoint);
    cfg.controller = ControllerKind::Fmrlc;
    let mut b = Batch::new(cfg, 2, 3, AutoReset::SameStep, None).unwrap();
    let names = b.spec().obs_names.clone();
    let gq = names.iter().position(|n| n == "dX_goal_q").unwrap();
    let first: Vec<f32> = b.observations()[gq..gq + 6].to_vec();
    assert!(first.iter().any(|v| v.abs() > 1e-3), "{first:?}");
    let mut a = vec![0.0f32; b.reference_actions().len()];
    let mut succeeded = [false; 2];
    for _ in 0..400 {
        a.copy_from_slice(b.reference_actions());
        b.step(&a).unwrap();
        assert!(b.observations().iter().all(|v| v.is_finite()));
        for (i, s) in succeeded.iter_mut().enumerate() {
            if let Some(info) = b.info(i) {
                *s |= info.termination == Some(Termination::Success);
            }
        }
    }
    // FMRLC tracking the reference set points reaches both goals.
    assert_eq!(succeeded, [true, true]);
}

/// The batch steps its envs in groups of four with the physics in SIMD lanes; a batch of
/// one env steps alone. Seven envs (a group and a partial one) with randomised plants
/// (different models per lane), motor lag, wind and latency, through auto-resets and
/// PickPlace's payload events: every observation and reward bit equals the singles'.
#[test]
fn grouped_physics_is_each_env_alone_bit_for_bit() {
    let ov = serde_json::json!({"randomization": {
        "mass_scale": [0.8, 1.2], "inertia_scale": [0.8, 1.2], "motor_lag_probability": 0.5,
        "motor_time_constant": [0.01, 0.02], "wind_force": [0.0, 0.5], "gust_std": 0.1,
        "wind_speed": [0.0, 2.0], "latency_steps": [0, 2]}, "episode_seconds": 3.0});
    for (task, mode) in [
        (TaskKind::PickPlace, ActionMode::Motor),
        (TaskKind::Reach, ActionMode::Dob),
        (TaskKind::Track, ActionMode::Setpoint),
    ] {
        let cfg = EnvConfig::with_overrides(task, mode, &ov).unwrap();
        let mut grouped = Batch::new(cfg.clone(), 7, 5, AutoReset::SameStep, None).unwrap();
        let mut singles = Batch::new(cfg, 7, 5, AutoReset::SameStep, None)
            .unwrap()
            .into_singles();
        let masses: Vec<f64> = (0..7)
            .map(|i| grouped.env(i).unwrap().sim().model().config.body.mass)
            .collect();
        assert!(masses.windows(2).all(|w| w[0] != w[1]), "{masses:?}");
        let ad = grouped.reference_actions().len() / 7;
        let mut rng = Rng::new(9, 1);
        let mut dones = 0;
        for k in 0..400 {
            let a = if k % 4 == 0 {
                random_actions(&mut rng, 7 * ad)
            } else {
                grouped.reference_actions().to_vec()
            };
            grouped.step(&a).unwrap();
            for (i, s) in singles.iter_mut().enumerate() {
                s.step(&a[i * ad..][..ad]).unwrap();
                let od = s.observations().len();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&grouped.observations()[i * od..][..od]),
                    bits(s.observations()),
                    "{task:?} {mode:?} env {i} step {k}"
                );
                assert_eq!(
                    grouped.rewards()[i].to_bits(),
                    s.rewards()[0].to_bits(),
                    "{task:?} {mode:?} env {i} step {k}"
                );
                dones += usize::from(grouped.info(i).unwrap().done());
            }
        }
        assert!(
            dones > 0,
            "{task:?}: no episode ended, no auto-reset exercised"
        );
    }
}
