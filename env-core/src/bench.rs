//! Throughput measurement behind `quadmanip bench` (SPEC §8): env steps/s and physics
//! steps/s of [`Batch::step`] for several batch sizes, every action mode, and 1 and 2
//! threads, each figure the median of five timed blocks; plus bytes per env.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::batch::{AutoReset, Batch};
use crate::env::{ActionMode, EnvConfig};
use crate::error::Result;
use crate::task::TaskKind;

/// One measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchRow {
    /// Action mode.
    pub action_mode: String,
    /// Batch size.
    pub num_envs: usize,
    /// Threads.
    pub threads: usize,
    /// Env (agent) steps per second, median.
    pub env_steps_per_s: f64,
    /// Physics steps per second (env steps × physics steps per env step).
    pub physics_steps_per_s: f64,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// Task used.
    pub task: String,
    /// Physics steps per env step.
    pub substeps: u32,
    /// Measurements.
    pub rows: Vec<BenchRow>,
    /// Inline + buffer bytes per env (size of the env, its slot and batch buffers).
    pub bytes_per_env: usize,
    /// Resident-memory growth per env when building a 4096-env batch (bytes), if measurable.
    pub rss_bytes_per_env: Option<f64>,
    /// Cores available.
    pub cores: usize,
}

fn rss_bytes() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Measures every size × mode × {1, 2} threads for about `seconds` per timed block.
pub fn run(sizes: &[usize], seconds: f64) -> Result<BenchReport> {
    let mut rows = Vec::new();
    let task = TaskKind::Reach;
    // Memory first, while the heap is fresh.
    let before = rss_bytes();
    let big = Batch::new(
        EnvConfig::new(task, ActionMode::Dob),
        4096,
        0,
        AutoReset::NextStep,
        None,
    )?;
    let after = rss_bytes();
    let rss = before.zip(after).map(|(a, b)| (b - a) / 4096.0);
    let bytes_per_env = big.bytes_per_env();
    drop(big);
    let substeps = EnvConfig::new(task, ActionMode::Dob).substeps();
    for mode in ActionMode::ALL {
        for &n in sizes {
            for threads in [1usize, 2] {
                let pool = Batch::thread_pool(threads)?;
                let mut b = Batch::new(
                    EnvConfig::new(task, mode),
                    n,
                    0,
                    AutoReset::NextStep,
                    Some(pool),
                )?;
                let mut a = vec![0.0f32; b.reference_actions().len()];
                // Warm up and estimate the cost of a step.
                let t0 = Instant::now();
                a.copy_from_slice(b.reference_actions());
                b.step(&a)?;
                let per = t0.elapsed().as_secs_f64().max(1e-7);
                let k = ((seconds / per).ceil() as usize).clamp(2, 100_000);
                let mut rates = Vec::with_capacity(5);
                for _ in 0..5 {
                    let t = Instant::now();
                    for _ in 0..k {
                        a.copy_from_slice(b.reference_actions());
                        b.step(&a)?;
                    }
                    rates.push((k * n) as f64 / t.elapsed().as_secs_f64());
                }
                let r = median(rates);
                rows.push(BenchRow {
                    action_mode: mode.name().into(),
                    num_envs: n,
                    threads,
                    env_steps_per_s: r,
                    physics_steps_per_s: r * f64::from(substeps),
                });
            }
        }
    }
    Ok(BenchReport {
        task: task.id().into(),
        substeps,
        bytes_per_env,
        rss_bytes_per_env: rss,
        rows,
        cores: std::thread::available_parallelism().map_or(1, |c| c.get()),
    })
}
