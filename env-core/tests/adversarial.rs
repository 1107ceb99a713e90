//! A million env steps of random and adversarial actions across tasks and modes: no panic,
//! every observation inside the observation space (so finite, and huge actions clipped in
//! `prev_*`), finite rewards, reference actions in [−1, 1], episodes ending for every failure
//! reason; NaN/inf are rejected and change nothing.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use std::collections::BTreeMap;

use quadmanip_core::env::{ActionMode, EnvConfig, Termination};
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;

fn adversarial(rng: &mut Rng, n: usize, kind: u64) -> Vec<f32> {
    (0..n)
        .map(|_| match kind {
            0 => rng.uniform_in(-1.0, 1.0) as f32,
            1 => {
                if rng.uniform() < 0.5 {
                    -1.0
                } else {
                    1.0
                }
            }
            2 => (rng.normal() * 1e6) as f32,
            3 => f32::MAX * if rng.uniform() < 0.5 { -1.0 } else { 1.0 },
            _ => (rng.uniform_in(-1.0, 1.0) * 1e-30) as f32,
        })
        .collect()
}

#[test]
fn a_million_adversarial_steps_stay_inside_the_spaces() {
    let mut rng = Rng::new(1, 1);
    let combos: Vec<(TaskKind, ActionMode)> = TaskKind::ALL
        .iter()
        .flat_map(|t| ActionMode::ALL.iter().map(move |m| (*t, *m)))
        .collect();
    let n = 64;
    let steps_per_combo = 1_000_000usize.div_ceil(n * combos.len());
    let mut ends: BTreeMap<&str, usize> = BTreeMap::new();
    for (c, (task, mode)) in combos.iter().enumerate() {
        let mut b = Batch::new(
            EnvConfig::new(*task, *mode),
            n,
            c as u64,
            AutoReset::SameStep,
            None,
        )
        .unwrap();
        let (low, high, names) = (
            b.spec().obs_low.clone(),
            b.spec().obs_high.clone(),
            b.spec().obs_names.clone(),
        );
        let od = low.len();
        let len = b.reference_actions().len();
        for k in 0..steps_per_combo {
            let mut a = adversarial(&mut rng, len, (k as u64) % 5);
            if k % 97 == 0 {
                // Non-finite values are rejected and leave everything as it was.
                let before = b.observations().to_vec();
                let i = (rng.next_u64() as usize) % len;
                a[i] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][k % 3];
                assert!(b.step(&a).is_err());
                assert_eq!(b.observations(), &before[..]);
                continue;
            }
            b.step(&a).unwrap();
            for (j, v) in b.observations().iter().enumerate() {
                let e = j % od;
                assert!(
                    low[e] <= *v && *v <= high[e],
                    "{task} {mode}: {} = {v} outside [{}, {}]",
                    names[e],
                    low[e],
                    high[e]
                );
            }
            assert!(
                b.rewards().iter().all(|v| v.is_finite()),
                "{task} {mode}: non-finite reward"
            );
            assert!(
                b.reference_actions()
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= 1.0)
            );
            for i in 0..n {
                if let Some(t) = b.info(i).unwrap().termination {
                    *ends.entry(t.name()).or_default() += 1;
                }
            }
        }
    }
    // Random thrusts end episodes in every way the vehicle can fail.
    for t in [
        Termination::Crash,
        Termination::Tilt,
        Termination::OutOfBounds,
    ] {
        assert!(ends.get(t.name()).copied().unwrap_or(0) > 10, "{ends:?}");
    }
}
