//! Saved states (`Batch::state`): a restored batch continues bit for bit — the same actions
//! give the same rollout — for every task × action mode, with randomisation, disturbances,
//! input delay and auto-resets in play; damaged or foreign states are errors, never panics.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;

/// Everything a batch outputs after one step, as bits.
fn outputs(b: &Batch) -> Vec<u64> {
    let mut v: Vec<u64> = b
        .observations()
        .iter()
        .map(|x| u64::from(x.to_bits()))
        .collect();
    v.extend(b.rewards().iter().map(|x| x.to_bits()));
    v.extend(b.terminated().iter().map(|&x| u64::from(x)));
    v.extend(b.truncated().iter().map(|&x| u64::from(x)));
    v.extend(b.reference_actions().iter().map(|x| u64::from(x.to_bits())));
    v.extend(
        b.final_observations()
            .iter()
            .map(|x| u64::from(x.to_bits())),
    );
    v.extend(b.reward_term_rows().iter().map(|x| x.to_bits()));
    v.extend(b.episode_stat_rows().iter().map(|x| x.to_bits()));
    v
}

/// `steps` steps of mixed reference and random actions; the outputs after each.
fn roll(b: &mut Batch, rng: &mut Rng, steps: usize) -> Vec<Vec<u64>> {
    let ad = b.spec().act_dim;
    (0..steps)
        .map(|k| {
            let mut a = b.reference_actions().to_vec();
            if k % 5 == 0 {
                for x in a.iter_mut().take(ad) {
                    *x = rng.uniform_in(-1.0, 1.0) as f32;
                }
            }
            b.step(&a).unwrap();
            outputs(b)
        })
        .collect()
}

fn config(task: TaskKind, mode: ActionMode) -> EnvConfig {
    let ov = serde_json::json!({
        "noise": {"enabled": true},
        "randomization": {
            "mass_scale": [0.9, 1.1], "wind_force": [0.0, 0.3], "gust_std": 0.05,
            "payload_kg": [0.0, 0.1], "wind_speed": [0.0, 3.0], "wind_gust_std": 0.2, "input_delay_s": [0.0, 0.005],
            "motor_lag_probability": 0.5,
        },
        "episode_seconds": 2.0,
    });
    EnvConfig::with_overrides(task, mode, &ov).unwrap()
}

#[test]
fn a_restored_batch_continues_bit_for_bit_on_every_task_and_mode() {
    for task in [TaskKind::Reach, TaskKind::PickPlace, TaskKind::Track] {
        for mode in [ActionMode::Motor, ActionMode::Dob, ActionMode::Setpoint] {
            for autoreset in [AutoReset::SameStep, AutoReset::NextStep] {
                let cfg = config(task, mode);
                let mut a = Batch::new(cfg.clone(), 3, 5, autoreset, None).unwrap();
                let mut rng = Rng::new(3, 0);
                // Into the episode, past at least one auto-reset (2 s = 100 steps).
                roll(&mut a, &mut rng, 130);
                let saved = a.state();
                let before = outputs(&a);

                let mut b = Batch::from_state(&saved, None).unwrap();
                assert_eq!(outputs(&b), before, "{task:?}/{mode:?}: outputs at restore");
                let mut c = Batch::new(cfg, 3, 99, autoreset, None).unwrap();
                c.set_state(&saved).unwrap();

                let (mut ra, mut rb, mut rc) = (rng.clone(), rng.clone(), rng);
                let want = roll(&mut a, &mut ra, 150);
                assert_eq!(
                    roll(&mut b, &mut rb, 150),
                    want,
                    "{task:?}/{mode:?}/{autoreset:?}"
                );
                assert_eq!(
                    roll(&mut c, &mut rc, 150),
                    want,
                    "{task:?}/{mode:?}/{autoreset:?}"
                );
                // Seeded resets after a restore follow too.
                a.reset(Some(17)).unwrap();
                b.reset(Some(17)).unwrap();
                assert_eq!(outputs(&a), outputs(&b));
            }
        }
    }
}

#[test]
fn a_state_is_a_snapshot_not_a_view() {
    let cfg = config(TaskKind::Reach, ActionMode::Dob);
    let mut a = Batch::new(cfg, 2, 1, AutoReset::NextStep, None).unwrap();
    let mut rng = Rng::new(1, 0);
    roll(&mut a, &mut rng, 10);
    let saved = a.state();
    let at_save = outputs(&a);
    let mut r1 = rng.clone();
    let first = roll(&mut a, &mut r1, 40);
    // Going back twice to the same point gives the same future twice.
    for _ in 0..2 {
        a.set_state(&saved).unwrap();
        assert_eq!(outputs(&a), at_save);
        let mut r = rng.clone();
        assert_eq!(roll(&mut a, &mut r, 40), first);
    }
}

#[test]
fn damaged_or_foreign_states_are_named_errors() {
    let cfg = config(TaskKind::PickPlace, ActionMode::Setpoint);
    let mut a = Batch::new(cfg, 2, 1, AutoReset::NextStep, None).unwrap();
    let saved = a.state();
    let before = outputs(&a);
    let err = |s: &[u8]| Batch::from_state(s, None).unwrap_err().to_string();

    assert!(err(&[]).contains("too short"), "{}", err(&[]));
    assert!(err(&saved[..saved.len() - 1]).contains("checksum"));
    let mut flipped = saved.clone();
    let last = flipped.len() - 3;
    flipped[last] ^= 0x40;
    assert!(err(&flipped).contains("checksum"), "{}", err(&flipped));
    let mut magic = saved.clone();
    magic[0] = b'X';
    assert!(err(&magic).contains("not a quadmanip state"));
    let mut format = saved.clone();
    format[8] = 9;
    assert!(err(&format).contains("format 9"), "{}", err(&format));

    // Another configuration or size cannot be loaded into this batch, which stays as it was.
    let other = Batch::new(
        config(TaskKind::Reach, ActionMode::Setpoint),
        2,
        1,
        AutoReset::NextStep,
        None,
    )
    .unwrap();
    let e = a.set_state(&other.state()).unwrap_err().to_string();
    assert!(e.contains("another configuration"), "{e}");
    let bigger = Batch::new(
        config(TaskKind::PickPlace, ActionMode::Setpoint),
        3,
        1,
        AutoReset::NextStep,
        None,
    )
    .unwrap();
    let e = a.set_state(&bigger.state()).unwrap_err().to_string();
    assert!(e.contains("holds 3 envs"), "{e}");
    assert_eq!(outputs(&a), before);

    // Random payloads behind a valid header decode to errors, not panics.
    let mut rng = Rng::new(9, 0);
    for len in [0usize, 1, 7, 64, 500, 5000] {
        let payload: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        let mut s = saved[..12].to_vec();
        let h = payload.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        s.extend_from_slice(&h.to_le_bytes());
        s.extend_from_slice(&payload);
        assert!(err(&s).contains("state"), "{}", err(&s));
    }
}
