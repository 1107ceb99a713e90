//! Batch step throughput (SPEC §8): N = 256 and 1024 Reach-v1 envs in `dob` mode (DOB inner
//! loop at 1 kHz, 20 physics steps per env step) and in `motor` mode (the reference's motor
//! commands held over the 20 steps) on 1 and 2 rayon threads.

#![allow(clippy::unwrap_used)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::task::TaskKind;

fn bench(c: &mut Criterion) {
    for (name, mode) in [("dob", ActionMode::Dob), ("motor", ActionMode::Motor)] {
        modes(c, name, mode);
    }
}

fn modes(c: &mut Criterion, name: &str, mode: ActionMode) {
    let mut g = c.benchmark_group(format!("batch_step_reach_{name}"));
    g.sample_size(20);
    for n in [256usize, 1024] {
        for threads in [1usize, 2] {
            let pool = Batch::thread_pool(threads).unwrap();
            let mut b = Batch::new(
                EnvConfig::new(TaskKind::Reach, mode),
                n,
                0,
                AutoReset::NextStep,
                Some(pool),
            )
            .unwrap();
            let mut a = vec![0.0f32; b.reference_actions().len()];
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(format!("n{n}_threads{threads}"), |bch| {
                bch.iter(|| {
                    a.copy_from_slice(b.reference_actions());
                    b.step(&a).unwrap();
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
