//! What the benchmark relies on: held-out episodes by construction, full-horizon options,
//! the disturbances of its sweeps (unknown payload, wind, input delay), the measurement over
//! the control period, and the episode statistics that tell policies apart.

#![allow(clippy::unwrap_used)]

use std::collections::HashSet;

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig, SeedStream, Termination};
use quadmanip_core::task::TaskKind;

fn cfg(task: TaskKind, mode: ActionMode, ov: serde_json::Value) -> EnvConfig {
    EnvConfig::with_overrides(task, mode, &ov).unwrap()
}

/// The initial observation bits of every episode `episodes` resets of `n` envs draw.
fn initial_states(
    task: TaskKind,
    stream: SeedStream,
    seed: u64,
    n: usize,
    episodes: usize,
) -> Vec<Vec<u32>> {
    let mut c = EnvConfig::new(task, ActionMode::Dob);
    c.seed_stream = stream;
    let mut b = Batch::new(c, n, seed, AutoReset::Disabled, None).unwrap();
    let od = b.spec().obs_dim;
    let mut out = Vec::new();
    for _ in 0..episodes {
        out.extend(
            b.observations()
                .chunks(od)
                .map(|o| o.iter().map(|v| v.to_bits()).collect::<Vec<_>>()),
        );
        // The next reset continues each env's generator: its next episode.
        b.reset(None).unwrap();
    }
    out
}

#[test]
fn training_and_evaluation_never_share_an_episode() {
    // Training: seeds 0..4, 16 envs, 8 episodes each; evaluation: the same seeds, 100 envs —
    // with one stream the first 16 evaluation episodes of each seed would be training ones.
    for task in [TaskKind::Reach, TaskKind::PickPlace] {
        let mut train = HashSet::new();
        for seed in 0..4 {
            train.extend(initial_states(task, SeedStream::Train, seed, 16, 8));
        }
        let same = initial_states(task, SeedStream::Train, 0, 100, 1);
        assert!(
            same.iter().filter(|s| train.contains(*s)).count() >= 16,
            "the check must see the overlap of one stream"
        );
        for seed in 0..4 {
            for s in initial_states(task, SeedStream::Eval, seed, 100, 1) {
                assert!(
                    !train.contains(&s),
                    "{task}: an evaluation episode of seed {seed} is a training episode"
                );
            }
        }
    }
}

#[test]
fn reach_and_pick_place_run_the_full_horizon_when_asked() {
    let ov = serde_json::json!({"reach": {"terminate_on_success": false}});
    let mut b = Batch::new(
        cfg(TaskKind::Reach, ActionMode::Setpoint, ov),
        4,
        1,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let max = b.spec().max_steps;
    for k in 0..max {
        let a = b.reference_actions().to_vec();
        b.step(&a).unwrap();
        let info = *b.info(0).unwrap();
        assert!(info.termination.is_none(), "terminated at step {k}");
        assert_eq!(info.truncated, k + 1 == max);
    }
    assert!((0..4).all(|i| b.info(i).unwrap().success));

    // PickPlace: after the release at the place pose the episode goes on, the goal stays
    // the place pose and the gripper never grasps again.
    let ov = serde_json::json!({"pick_place": {"terminate_on_success": false}});
    let mut b = Batch::new(
        cfg(TaskKind::PickPlace, ActionMode::Setpoint, ov),
        4,
        1,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let held = b
        .spec()
        .obs_names
        .iter()
        .position(|n| n == "payload_held")
        .unwrap();
    let od = b.spec().obs_dim;
    let mut placed_at = [None; 4];
    for k in 0..b.spec().max_steps {
        let mut a = b.reference_actions().to_vec();
        if placed_at[0].is_some() {
            a[6] = 1.0; // closing again after the place must not pick the object up
        }
        b.step(&a).unwrap();
        for (i, p) in placed_at.iter_mut().enumerate() {
            let info = b.info(i).unwrap();
            assert_ne!(info.termination, Some(Termination::Success));
            if info.success && p.is_none() {
                *p = Some(k);
            }
        }
        if placed_at[0].is_some() {
            assert_eq!(b.observations()[held], 0.0, "re-grasped at step {k}");
        }
    }
    assert!(placed_at.iter().all(Option::is_some), "{placed_at:?}");
    // Held at the place pose until the end: the final error is within the place tolerance.
    for i in 0..4 {
        let info = b.info(i).unwrap();
        assert!(info.truncated && info.success);
        assert!(info.pos_err < 0.03, "env {i}: {}", info.pos_err);
        assert_eq!(b.observations()[i * od + held], 0.0);
    }
}

#[test]
fn the_carry_delay_keeps_the_goal_at_the_grasp_pose() {
    let run = |delay: f64| {
        let ov = serde_json::json!({"pick_place": {"carry_delay": delay, "terminate_on_success": false}});
        let mut b = Batch::new(
            cfg(TaskKind::PickPlace, ActionMode::Setpoint, ov),
            1,
            3,
            AutoReset::Disabled,
            None,
        )
        .unwrap();
        let dx = b
            .spec()
            .obs_names
            .iter()
            .position(|n| n == "dx_goal")
            .unwrap();
        let mut trace = Vec::new();
        let mut grasped = None;
        for k in 0..600 {
            let a = b.reference_actions().to_vec();
            b.step(&a).unwrap();
            if grasped.is_none() && b.info(0).unwrap().reward_terms.grasp > 0.0 {
                grasped = Some(k);
            }
            trace.push(b.observations()[dx..dx + 3].to_vec());
        }
        (grasped.unwrap(), trace)
    };
    let (g0, t0) = run(0.0);
    let (g1, t1) = run(1.0);
    assert_eq!(g0, g1, "the delay changes nothing before the grasp");
    let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
    // Without the delay the goal jumps to the place pose at once; with it, it stays at the
    // grasp pose (within the grasp tolerance) for 1 s, then jumps.
    assert!(norm(&t0[g0]) > 0.1);
    for (k, d) in t1.iter().enumerate().skip(g1).take(49) {
        assert!(norm(d) < 0.03, "step {k}: {}", norm(d));
    }
    assert!(norm(&t1[g1 + 51]) > 0.1);
}

#[test]
fn an_unknown_payload_is_neither_observed_nor_told_to_the_controller() {
    let ov = |kg: f64| serde_json::json!({"randomization": {"payload_kg": [kg, kg]}});
    let make = |kg| {
        Batch::new(
            cfg(TaskKind::Reach, ActionMode::Motor, ov(kg)),
            2,
            5,
            AutoReset::Disabled,
            None,
        )
        .unwrap()
    };
    let (mut light, mut heavy) = (make(0.0), make(0.3));
    let names = light.spec().obs_names.clone();
    let held = names.iter().position(|n| n == "payload_held").unwrap();
    let z = names.iter().position(|n| n == "Z").unwrap();
    // Same episode, same first observation and reference action: nothing reveals the mass.
    assert_eq!(light.observations(), heavy.observations());
    assert_eq!(light.reference_actions(), heavy.reference_actions());
    assert_eq!(heavy.observations()[held], 0.0);
    assert_eq!(heavy.env(0).unwrap().sim().payload(), 0.3);
    // The same inputs hold the light vehicle and let the heavy one sink.
    let a = light.reference_actions().to_vec();
    for _ in 0..10 {
        light.step(&a).unwrap();
        heavy.step(&a).unwrap();
    }
    assert!(heavy.observations()[z] < light.observations()[z] - 0.01);
}

#[test]
fn wind_pushes_the_vehicle_downwind_through_drag() {
    let ov = serde_json::json!({"randomization": {"wind_speed": [8.0, 8.0], "drag_area": 0.03}});
    let mut windy = Batch::new(
        cfg(TaskKind::Reach, ActionMode::Motor, ov),
        1,
        2,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let mut calm = Batch::new(
        EnvConfig::new(TaskKind::Reach, ActionMode::Motor),
        1,
        2,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let a = calm.reference_actions().to_vec();
    for _ in 0..10 {
        windy.step(&a).unwrap();
        calm.step(&a).unwrap();
    }
    let dp = windy.env(0).unwrap().sim().state().pos_world()
        - calm.env(0).unwrap().sim().state().pos_world();
    // 0.2 s of F = k·v² = 1.92 N on ~1.2 kg: ≈ ½·1.6·0.04 = 3.2 cm, horizontal.
    let horiz = (dp.x * dp.x + dp.y * dp.y).sqrt();
    assert!((0.02..0.045).contains(&horiz), "{dp:?}");
    assert!(dp.z.abs() < 0.5 * horiz, "{dp:?}");
}

#[test]
fn an_input_delay_shifts_the_inputs_by_whole_physics_steps() {
    // A delay of one control period (20 physics steps) in motor mode: the delayed env under
    // actions a0, a1, … moves like the undelayed one under hover, a0, a1, …, one period on.
    let ov = serde_json::json!({"randomization": {"input_delay_s": [0.02, 0.02]}});
    let mut delayed = Batch::new(
        cfg(TaskKind::Reach, ActionMode::Motor, ov),
        1,
        9,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let mut plain = Batch::new(
        EnvConfig::new(TaskKind::Reach, ActionMode::Motor),
        1,
        9,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let hover = (2.0 * (1.2 * 9.81 / 4.0) / 8.0 - 1.0) as f32;
    plain.step(&[hover, hover, hover, hover, 0.0, 0.0]).unwrap();
    let actions: Vec<[f32; 6]> = (0..15)
        .map(|k| {
            let s = 0.05 * (k as f32 * 0.7).sin();
            [
                hover + s,
                hover - s,
                hover + 0.5 * s,
                hover,
                0.2 * s,
                -0.1 * s,
            ]
        })
        .collect();
    for a in &actions {
        delayed.step(a).unwrap();
        plain.step(a).unwrap();
    }
    // One more period lets the delayed env apply the last action too (this one never lands).
    delayed.step(&[1.0; 6]).unwrap();
    let (x, y) = (
        delayed.env(0).unwrap().sim().state(),
        plain.env(0).unwrap().sim().state(),
    );
    for k in 0..17 {
        // The hover action passes through f32, the delay line holds the exact hover thrust.
        assert!(
            (x.0[k] - y.0[k]).abs() < 1e-6,
            "state {k}: {} vs {}",
            x.0[k],
            y.0[k]
        );
    }
}

#[test]
fn the_observation_is_the_fitted_measurement_of_the_period() {
    // Noise off and at rest: the fit of 20 identical samples is that sample.
    let b = Batch::new(
        EnvConfig::new(TaskKind::Reach, ActionMode::Dob),
        1,
        0,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let names = &b.spec().obs_names;
    let z = names.iter().position(|n| n == "Z").unwrap();
    let x0 = b.env(0).unwrap().sim().state().pos_world();
    assert!((f64::from(b.observations()[z]) - (x0.z - 1.5)).abs() < 1e-6);

    // With the paper's noise the measurement over the period scatters ~0.43× one sample's.
    let ov = serde_json::json!({"noise": {"enabled": true, "mean": 0.0, "std": 0.005}});
    let mut b = Batch::new(
        cfg(TaskKind::Reach, ActionMode::Motor, ov),
        64,
        0,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let od = b.spec().obs_dim;
    let hover = (2.0 * (1.2 * 9.81 / 4.0) / 8.0 - 1.0) as f32;
    let a: Vec<f32> = (0..64)
        .flat_map(|_| [hover, hover, hover, hover, 0.0, 0.0])
        .collect();
    let mut err = Vec::new();
    for _ in 0..5 {
        b.step(&a).unwrap();
        for i in 0..64 {
            let truth = b.env(i).unwrap().sim().state().pos_world();
            err.push(f64::from(b.observations()[i * od + z]) - (truth.z - 1.5));
        }
    }
    let rms = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
    assert!((0.0015..0.0028).contains(&rms), "rms {rms}");
}

#[test]
fn episode_statistics_measure_effort_above_hover_and_overshoot() {
    // Motor mode holding the hover thrust: the inputs are the hover inputs, so the effort
    // above hover is ~0 while the plain effort RMS is the hover thrust's.
    let mut b = Batch::new(
        cfg(
            TaskKind::Reach,
            ActionMode::Motor,
            serde_json::json!({"episode_seconds": 0.2}),
        ),
        1,
        0,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let hover = (2.0 * (1.2 * 9.81 / 4.0) / 8.0 - 1.0) as f32;
    let mut stats = None;
    while stats.is_none() {
        b.step(&[hover, hover, hover, hover, 0.0, 0.0]).unwrap();
        stats = b.info(0).unwrap().episode;
    }
    let st = stats.unwrap();
    assert!(st.effort_above_hover_rms < 1e-5, "{st:?}");
    assert!(
        (st.effort_rms - 2.943 * (4.0f64 / 6.0).sqrt()).abs() < 1e-3,
        "{st:?}"
    );
    assert_eq!(
        st.overshoot, 0.0,
        "hovering away from the goal never passes it"
    );

    // The 1 kHz DOB reaching its goals: some overshoot, never more than a few centimetres.
    let ov = serde_json::json!({"reach": {"terminate_on_success": false}});
    let mut b = Batch::new(
        cfg(TaskKind::Reach, ActionMode::Setpoint, ov),
        16,
        0,
        AutoReset::Disabled,
        None,
    )
    .unwrap();
    let mut done = vec![None; 16];
    while done.iter().any(Option::is_none) {
        let a = b.reference_actions().to_vec();
        b.step(&a).unwrap();
        for (i, d) in done.iter_mut().enumerate() {
            if let Some(e) = b.info(i).unwrap().episode {
                *d = Some(e);
            }
        }
    }
    let over: Vec<f64> = done.iter().map(|e| e.unwrap().overshoot).collect();
    assert!(over.iter().any(|o| *o > 1e-4), "{over:?}");
    assert!(over.iter().all(|o| (0.0..0.08).contains(o)), "{over:?}");
}
