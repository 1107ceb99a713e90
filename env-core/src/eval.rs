//! Evaluation of the analytic reference policy (the DOB controller in the env's action mode)
//! over seeded episodes: the figures `quadmanip eval` prints.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::batch::{AutoReset, Batch};
use crate::env::{EnvConfig, EpisodeStats};
use crate::error::Result;

/// Aggregate over episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Task id.
    pub task: String,
    /// Action mode.
    pub action_mode: String,
    /// Policy name.
    pub policy: String,
    /// Episodes evaluated.
    pub episodes: usize,
    /// Seed.
    pub seed: u64,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Final position error, mean (m).
    pub pos_err_mean_m: f64,
    /// Final position error, 95th percentile (m).
    pub pos_err_p95_m: f64,
    /// Final orientation error, mean (rad).
    pub ori_err_mean_rad: f64,
    /// Final orientation error, 95th percentile (rad).
    pub ori_err_p95_rad: f64,
    /// Settling time over episodes that settled, mean (s).
    pub settling_time_mean_s: f64,
    /// RMS of the applied inputs, mean over episodes.
    pub effort_rms_mean: f64,
    /// Total variation of the inputs per second, mean over episodes.
    pub chattering_mean: f64,
    /// Episode return, mean.
    pub return_mean: f64,
    /// Episode length, mean (steps).
    pub length_mean: f64,
    /// How episodes ended (termination reason, or `truncated`).
    pub outcomes: BTreeMap<String, usize>,
}

/// The statistics of every report (`quadmanip eval` here, `baselines.metrics` in Python
/// through the bindings): one definition of the mean and of the percentiles. Non-finite
/// values are left out (an episode with no value); with none left the result is NaN.
pub mod summary {
    fn finite(v: &[f64]) -> Vec<f64> {
        v.iter().copied().filter(|x| x.is_finite()).collect()
    }

    /// The mean of the finite values.
    pub fn mean(v: &[f64]) -> f64 {
        let f = finite(v);
        if f.is_empty() {
            f64::NAN
        } else {
            f.iter().sum::<f64>() / f.len() as f64
        }
    }

    /// The `q`-th percentile (0 ≤ q ≤ 100) of the finite values, interpolating linearly
    /// between order statistics (numpy's default method); NaN for a `q` out of range.
    pub fn percentile(v: &[f64], q: f64) -> f64 {
        let mut s = finite(v);
        if s.is_empty() || !(0.0..=100.0).contains(&q) {
            return f64::NAN;
        }
        s.sort_by(f64::total_cmp);
        let pos = q / 100.0 * (s.len() as f64 - 1.0);
        let (lo, frac) = (pos.floor() as usize, pos.fract());
        let hi = (lo + 1).min(s.len() - 1);
        s[lo] + frac * (s[hi] - s[lo])
    }
}

use summary::{mean, percentile};

fn p95(v: &[f64]) -> f64 {
    percentile(v, 95.0)
}

/// Aggregates finished episodes.
pub fn aggregate(
    cfg: &EnvConfig,
    policy: &str,
    seed: u64,
    eps: &[(EpisodeStats, String)],
) -> EvalReport {
    let col = |f: fn(&EpisodeStats) -> f64| eps.iter().map(|(e, _)| f(e)).collect::<Vec<_>>();
    let pos = col(|e| e.final_pos_err);
    let ori = col(|e| e.final_ori_err);
    let settle: Vec<f64> = col(|e| e.settling_time)
        .into_iter()
        .filter(|v| v.is_finite())
        .collect();
    let mut outcomes = BTreeMap::new();
    for (_, o) in eps {
        *outcomes.entry(o.clone()).or_insert(0) += 1;
    }
    EvalReport {
        task: cfg.task.id().into(),
        action_mode: cfg.action_mode.name().into(),
        policy: policy.into(),
        episodes: eps.len(),
        seed,
        success_rate: eps.iter().filter(|(e, _)| e.success).count() as f64
            / eps.len().max(1) as f64,
        pos_err_mean_m: mean(&pos),
        pos_err_p95_m: p95(&pos),
        ori_err_mean_rad: mean(&ori),
        ori_err_p95_rad: p95(&ori),
        settling_time_mean_s: mean(&settle),
        effort_rms_mean: mean(&col(|e| e.effort_rms)),
        chattering_mean: mean(&col(|e| e.chattering)),
        return_mean: mean(&col(|e| e.ret)),
        length_mean: mean(&col(|e| e.length as f64)),
        outcomes,
    }
}

/// Runs the reference policy for `episodes` episodes on a batch of up to `max_envs` envs
/// (labelled `fmrlc` when `cfg` has FMRLC track the set points, `dob` otherwise).
pub fn evaluate_reference(
    cfg: EnvConfig,
    episodes: usize,
    seed: u64,
    max_envs: usize,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
) -> Result<EvalReport> {
    let n = episodes.clamp(1, max_envs.max(1));
    let mut b = Batch::new(cfg.clone(), n, seed, AutoReset::SameStep, pool)?;
    // Each env runs ceil(episodes / n) episodes; the first `episodes` by (env, episode) order
    // are kept, so the set does not depend on which env finishes first.
    let per_env = episodes.div_ceil(n);
    let mut done: Vec<Vec<(EpisodeStats, String)>> = vec![Vec::new(); n];
    let mut actions = vec![0.0f32; b.reference_actions().len()];
    while done.iter().any(|d| d.len() < per_env) {
        actions.copy_from_slice(b.reference_actions());
        b.step(&actions)?;
        for (i, d) in done.iter_mut().enumerate() {
            if let Some(info) = b.info(i)
                && let Some(ep) = info.episode
                && d.len() < per_env
            {
                let outcome = info
                    .termination
                    .map_or("truncated".to_string(), |t| t.name().to_string());
                d.push((ep, outcome));
            }
        }
    }
    let mut all: Vec<(EpisodeStats, String)> = Vec::with_capacity(episodes);
    for k in 0..per_env {
        for d in &done {
            if all.len() < episodes {
                all.push(d[k].clone());
            }
        }
    }
    let policy = match (cfg.action_mode, cfg.controller) {
        (crate::env::ActionMode::Setpoint, crate::control::ControllerKind::Fmrlc) => "fmrlc",
        _ => "dob",
    };
    Ok(aggregate(&cfg, policy, seed, &all))
}

#[cfg(test)]
mod tests {
    #[test]
    fn p95_interpolates_like_numpy() {
        // numpy.percentile(range(1, 11), 95) == 9.55; of [3.0] it is 3.0.
        let v: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        assert!((super::p95(&v) - 9.55).abs() < 1e-12);
        assert_eq!(super::p95(&[3.0]), 3.0);
        assert!(super::p95(&[]).is_nan());
        // Non-finite values are left out; the ends are the extremes, the middle the median.
        use super::summary::{mean, percentile};
        let w = [4.0, f64::NAN, 1.0, f64::INFINITY, 2.0];
        assert_eq!(mean(&w), 7.0 / 3.0);
        assert_eq!(percentile(&w, 0.0), 1.0);
        assert_eq!(percentile(&w, 50.0), 2.0);
        assert_eq!(percentile(&w, 100.0), 4.0);
        assert!(percentile(&w, 101.0).is_nan() && mean(&[f64::NAN]).is_nan());
    }
}
