//! Bit-level guard of the env layer: a digest of everything a batch outputs (observations,
//! rewards, flags, reward terms, episode statistics, reference actions) over fixed rollouts of
//! every task × action mode. A refactor must leave these bits alone; a change that alters
//! them on purpose (a task version bump; once, the crate's own elementary functions, which
//! moved last bits without changing what any task computes) records the new digests here and
//! says why in its commit and in CHANGELOG.md.

#![allow(clippy::unwrap_used)]

use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;

/// FNV-1a, 64 bit.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for x in b {
            self.0 ^= u64::from(*x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn f32s(&mut self, v: &[f32]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.bytes(&x.to_bits().to_le_bytes());
        }
    }
    fn bools(&mut self, v: &[bool]) {
        for x in v {
            self.bytes(&[u8::from(*x)]);
        }
    }
}

/// 4 envs: the reference action, and for two of them every eighth step a random one (so that episodes fail
/// and reset too), with the paper's noise and a little randomisation on; horizons long enough
/// for PickPlace's grasp and place and Track's pick (15 s) and release (55 s).
fn digest(task: TaskKind, mode: ActionMode, controller: &str) -> (u64, [usize; 3]) {
    let (seconds, steps) = match task {
        TaskKind::Reach => (3.0, 400),
        TaskKind::PickPlace => (12.0, 1300),
        TaskKind::Track => (60.0, 3000),
        TaskKind::Trajectory => (6.0, 800),
    };
    let ov = serde_json::json!({
        "controller": controller,
        "noise": {"enabled": true},
        "randomization": {"mass_scale": [0.9, 1.1], "wind_force": [0.0, 0.3], "gust_std": 0.05},
        "episode_seconds": seconds,
    });
    let cfg = EnvConfig::with_overrides(task, mode, &ov).unwrap();
    let mut b = Batch::new(cfg, 4, 7, AutoReset::SameStep, None).unwrap();
    let mut rng = Rng::new(11, 0);
    let mut h = Fnv::new();
    // What the rollout went through: grasps, terminations, truncations.
    let mut seen = [0usize; 3];
    h.f32s(b.observations());
    h.f32s(b.reference_actions());
    for k in 0..steps {
        // Envs 0 and 1 get a random action every eighth step, 2 and 3 follow the reference.
        let mut a = b.reference_actions().to_vec();
        if k % 8 == 1 {
            let ad = a.len() / 4;
            for v in &mut a[..2 * ad] {
                *v = rng.uniform_in(-1.0, 1.0) as f32;
            }
        }
        b.step(&a).unwrap();
        h.f32s(b.observations());
        h.f64s(b.rewards());
        h.bools(b.terminated());
        h.bools(b.truncated());
        // The terms recorded before `precision`, `body_rate` and `joint_rate` (the ninth to
        // eleventh, 0 at the default weights) were added.
        let terms = b.reward_term_rows();
        let n = quadmanip_core::env::N_REWARD_TERMS;
        for row in terms.chunks(n) {
            for v in &row[8..] {
                assert_eq!(v.to_bits(), 0.0f64.to_bits());
            }
            h.f64s(&row[..8]);
        }
        h.f64s(&b.episode_stat_rows());
        h.f32s(b.reference_actions());
        h.f32s(b.final_observations());
        for i in 0..4 {
            let info = b.info(i).unwrap();
            seen[0] += usize::from(info.reward_terms.grasp > 0.0);
            seen[1] += usize::from(info.termination.is_some());
            seen[2] += usize::from(info.truncated);
        }
    }
    (h.0, seen)
}

/// Recorded on the `-v1` tasks at commit 2ea1db7 (the benchmark issue's final state) and
/// `Trajectory-v0` when it was added; recorded again when the elementary functions became the
/// crate's own (`quadmanip_core::math`, issue #15), the only change between.
const DIGESTS: [(TaskKind, ActionMode, u64); 12] = [
    (TaskKind::Reach, ActionMode::Motor, 0xa59d2c3bb43ffc7a),
    (TaskKind::Reach, ActionMode::Dob, 0x0293f6add86a28e8),
    (TaskKind::Reach, ActionMode::Setpoint, 0x0738869361b65f10),
    (TaskKind::PickPlace, ActionMode::Motor, 0x45055860391ebb04),
    (TaskKind::PickPlace, ActionMode::Dob, 0x4ef6c6785eabac3b),
    (
        TaskKind::PickPlace,
        ActionMode::Setpoint,
        0x74c92c73d4b3b49b,
    ),
    (TaskKind::Track, ActionMode::Motor, 0x2cb4c16160c44ad9),
    (TaskKind::Track, ActionMode::Dob, 0x51b1f666989e9237),
    (TaskKind::Track, ActionMode::Setpoint, 0x867534bf294dc62c),
    (TaskKind::Trajectory, ActionMode::Motor, 0xd78f1b8c5888a2f1),
    (TaskKind::Trajectory, ActionMode::Dob, 0xffdc5f0e6b8097a3),
    (
        TaskKind::Trajectory,
        ActionMode::Setpoint,
        0x561886c4d5ecc02b,
    ),
];

#[test]
fn every_output_bit_of_every_task_and_mode_is_unchanged() {
    let mut wrong = Vec::new();
    for (task, mode, want) in DIGESTS {
        let (got, [grasps, terminated, truncated]) = digest(task, mode, "dob");
        // The rollouts reach what they are meant to cover.
        assert!(
            truncated > 0,
            "{task} {mode}: no episode reached its time limit"
        );
        if task == TaskKind::PickPlace {
            assert!(
                grasps > 0 && terminated > 0,
                "{task} {mode}: {grasps} grasps, {terminated} ends"
            );
        }
        if got != want {
            wrong.push(format!(
                "({task:?}, {mode:?}): 0x{got:016x}, recorded 0x{want:016x}"
            ));
        }
    }
    assert!(wrong.is_empty(), "outputs changed:\n{}", wrong.join("\n"));
}

/// `setpoint` mode with the FMRLC tracking the set points (the only mode that uses it),
/// recorded at commit 589561b (session 10) before the FMRLC's rule evaluation was reworked,
/// and again with the crate's own elementary functions.
const FMRLC_DIGESTS: [(TaskKind, u64); 4] = [
    (TaskKind::Reach, 0x355ef1754efde3ca),
    (TaskKind::PickPlace, 0xa8cdede5f68e48aa),
    (TaskKind::Track, 0x3ce6763984d1c55e),
    (TaskKind::Trajectory, 0xc67d5b5574418714),
];

#[test]
fn every_output_bit_with_the_fmrlc_is_unchanged() {
    let mut wrong = Vec::new();
    for (task, want) in FMRLC_DIGESTS {
        let (got, [_, _, truncated]) = digest(task, ActionMode::Setpoint, "fmrlc");
        assert!(truncated > 0, "{task}: no episode reached its time limit");
        if got != want {
            wrong.push(format!("({task:?}): 0x{got:016x}, recorded 0x{want:016x}"));
        }
    }
    assert!(wrong.is_empty(), "outputs changed:\n{}", wrong.join("\n"));
}
