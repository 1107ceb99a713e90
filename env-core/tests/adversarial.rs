//! A million env steps of random and adversarial actions across tasks and modes: no panic,
//! no non-finite observation, reward or reference action; NaN/inf are rejected, huge values
//! clipped.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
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
fn a_million_adversarial_steps_stay_finite() {
    let mut total = 0usize;
    let mut rng = Rng::new(1, 1);
    let combos: Vec<(TaskKind, ActionMode)> = TaskKind::ALL
        .iter()
        .flat_map(|t| ActionMode::ALL.iter().map(move |m| (*t, *m)))
        .collect();
    let n = 64;
    let steps_per_combo = 1_000_000usize.div_ceil(n * combos.len());
    for (c, (task, mode)) in combos.iter().enumerate() {
        let mut b = Batch::new(
            EnvConfig::new(*task, *mode),
            n,
            c as u64,
            AutoReset::SameStep,
            None,
        )
        .unwrap();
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
            total += n;
            assert!(
                b.observations().iter().all(|v| v.is_finite()),
                "{task} {mode}: non-finite obs"
            );
            assert!(
                b.rewards().iter().all(|v| v.is_finite()),
                "{task} {mode}: non-finite reward"
            );
            assert!(
                b.reference_actions()
                    .iter()
                    .all(|v| v.is_finite() && v.abs() <= 1.0)
            );
        }
    }
    assert!(total >= 990_000, "{total}");
}
