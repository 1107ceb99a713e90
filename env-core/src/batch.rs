//! N environments in contiguous buffers, stepped in parallel with rayon (SPEC §5–6).
//!
//! Buffers are row-major `[N × obs_dim]` observations (f32), `[N]` rewards (f64),
//! terminated / truncated flags, `[N × act_dim]` reference actions (f32) and, for same-step
//! auto-reset, `[N × obs_dim]` final observations. Each env draws only from its own
//! generators, derived from `(seed, index)`, so results are bitwise identical for any thread
//! count.
//!
//! Auto-reset modes (Gymnasium 1.x semantics):
//! - `next_step` (default): the step after an episode ends resets that env, ignores its
//!   action, and returns the first observation with reward 0 and both flags false;
//! - `same_step`: an env that ends is reset at once; its last observation goes to the
//!   final-observation buffer (SB3's `terminal_observation`), the returned one is the first
//!   observation of the new episode;
//! - `disabled`: ended envs must be reset with [`Batch::reset_masked`]; stepping one is an
//!   error.

use std::sync::Arc;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dynamics::group::GROUP;
use crate::env::{Env, EnvConfig, EnvData, EnvShared, EnvSpec, EpisodeStats, StepInfo};
use crate::error::{Error, Result};

/// Auto-reset mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AutoReset {
    /// Reset on the step after the episode ended.
    #[default]
    NextStep,
    /// Reset in the same step; keep the final observation.
    SameStep,
    /// Never reset automatically.
    Disabled,
}

impl AutoReset {
    /// Every mode.
    pub const ALL: [AutoReset; 3] = [
        AutoReset::NextStep,
        AutoReset::SameStep,
        AutoReset::Disabled,
    ];

    /// The mode's name (`next_step`, `same_step`, `disabled`): the one spelling of every
    /// interface.
    pub fn name(&self) -> &'static str {
        match self {
            AutoReset::NextStep => "next_step",
            AutoReset::SameStep => "same_step",
            AutoReset::Disabled => "disabled",
        }
    }
}

impl std::str::FromStr for AutoReset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let want = s.to_ascii_lowercase().replace('-', "_");
        AutoReset::ALL
            .into_iter()
            .find(|m| m.name() == want)
            .ok_or_else(|| {
                let known: Vec<&str> = AutoReset::ALL.iter().map(|m| m.name()).collect();
                Error::input(
                    "autoreset_mode",
                    format!(
                        "unknown auto-reset mode `{want}` (known: {})",
                        known.join(", ")
                    ),
                )
            })
    }
}

/// Per-env slots of one batch step (kept apart so rayon can fill them in parallel).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
struct Slot {
    info: StepInfo,
    needs_reset: bool,
    has_final: bool,
    reset_now: bool,
}

/// A batch of environments.
#[derive(Debug)]
pub struct Batch {
    shared: Arc<EnvShared>,
    envs: Vec<Env>,
    slots: Vec<Slot>,
    buf: Buffers,
    autoreset: AutoReset,
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// Largest batch.
pub const MAX_ENVS: usize = 1 << 20;

/// The first bytes of [`Batch::state`].
const STATE_MAGIC: &[u8; 8] = b"QMSTATE\0";
/// The layout of [`Batch::state`]'s payload: bumped whenever what it holds changes.
const STATE_FORMAT: u32 = 5;

/// What [`Batch::state`] holds (postcard-encoded after the magic, format and checksum).
#[derive(Serialize, Deserialize)]
struct SavedBatch {
    config: EnvConfig,
    autoreset: AutoReset,
    envs: Vec<EnvData>,
    slots: Vec<Slot>,
    buf: Buffers,
}

/// The batch's output buffers (row-major, env-major; see the module docs).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Buffers {
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    reference: Vec<f32>,
}

impl Buffers {
    fn new(n: usize, od: usize, ad: usize) -> Self {
        Self {
            obs: vec![0.0; n * od],
            final_obs: vec![0.0; n * od],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            reference: vec![0.0; n * ad],
        }
    }

    /// Env `i`'s rows, as the buffers of a batch of one.
    fn row(&self, i: usize, od: usize, ad: usize) -> Self {
        Self {
            obs: self.obs[i * od..(i + 1) * od].to_vec(),
            final_obs: self.final_obs[i * od..(i + 1) * od].to_vec(),
            rewards: vec![self.rewards[i]],
            terminated: vec![self.terminated[i]],
            truncated: vec![self.truncated[i]],
            reference: self.reference[i * ad..(i + 1) * ad].to_vec(),
        }
    }

    /// Whether the buffers are sized for `n` envs of these dimensions.
    fn fits(&self, n: usize, od: usize, ad: usize) -> bool {
        self.obs.len() == n * od
            && self.final_obs.len() == n * od
            && self.rewards.len() == n
            && self.terminated.len() == n
            && self.truncated.len() == n
            && self.reference.len() == n * ad
    }
}

/// 64-bit FNV-1a, to tell a damaged state from a valid one.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn decode_state(state: &[u8]) -> Result<SavedBatch> {
    let bad = |why: String| Error::input("state", why);
    let Some((head, payload)) = state.split_at_checked(20) else {
        return Err(bad(format!(
            "is {} bytes, too short to be a state",
            state.len()
        )));
    };
    if &head[..8] != STATE_MAGIC {
        return Err(bad("is not a quadmanip state (no QMSTATE header)".into()));
    }
    let format = u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
    if format != STATE_FORMAT {
        return Err(bad(format!(
            "has format {format}; this build reads format {STATE_FORMAT}"
        )));
    }
    let mut sum = [0u8; 8];
    sum.copy_from_slice(&head[12..20]);
    if u64::from_le_bytes(sum) != fnv1a(payload) {
        return Err(bad("is damaged (checksum mismatch)".into()));
    }
    let saved: SavedBatch =
        postcard::from_bytes(payload).map_err(|e| bad(format!("cannot be decoded: {e}")))?;
    saved.config.validate()?;
    Ok(saved)
}

impl Batch {
    /// `num_envs` envs of `config`, seeded with `seed`, stepped on `pool` (or rayon's global
    /// pool).
    pub fn new(
        config: EnvConfig,
        num_envs: usize,
        seed: u64,
        autoreset: AutoReset,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Result<Self> {
        Self::with_indices(config, 0..num_envs, seed, autoreset, pool)
    }

    /// The envs of indices `indices` (each draws from `(seed, index)`), as a batch: a part
    /// of a larger set of envs, e.g. one configuration of a mixed asynchronous pool.
    pub(crate) fn with_indices(
        config: EnvConfig,
        indices: std::ops::Range<usize>,
        seed: u64,
        autoreset: AutoReset,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Result<Self> {
        let num_envs = indices.len();
        if num_envs == 0 || indices.end > MAX_ENVS {
            return Err(Error::input(
                "num_envs",
                format!("must be in 1..={MAX_ENVS}, got {num_envs}"),
            ));
        }
        let shared = EnvShared::new(config)?;
        let envs = indices
            .map(|i| Env::new(shared.clone(), i as u64, seed))
            .collect::<Result<Vec<_>>>()?;
        let od = shared.spec.obs_dim;
        let ad = shared.spec.act_dim;
        let mut b = Self {
            slots: vec![Slot::default(); num_envs],
            buf: Buffers::new(num_envs, od, ad),
            envs,
            shared,
            autoreset,
            pool,
        };
        b.refresh_outputs();
        Ok(b)
    }

    /// The batch as batches of one env each, in order. Every env keeps its index, so its seeds,
    /// streams and outputs are what they would have been in this batch: stepping singles
    /// `i` with the actions of row `i` gives row `i` of this batch's outputs, bit for bit. What
    /// [`crate::asynchronous::AsyncBatch`] steps independently.
    pub fn into_singles(self) -> Vec<Batch> {
        let (od, ad) = (self.shared.spec.obs_dim, self.shared.spec.act_dim);
        let Batch {
            shared,
            envs,
            slots,
            buf,
            autoreset,
            ..
        } = self;
        envs.into_iter()
            .zip(slots)
            .enumerate()
            .map(|(i, (env, slot))| Batch {
                shared: shared.clone(),
                envs: vec![env],
                slots: vec![slot],
                buf: buf.row(i, od, ad),
                autoreset,
                pool: None,
            })
            .collect()
    }

    /// The whole batch as bytes: configuration, every env's state (plant, simulator,
    /// controllers, generators, task, statistics), the auto-reset bookkeeping and the last
    /// outputs. [`Batch::from_state`] or [`Batch::set_state`] continue from it bit for bit:
    /// the same actions give the same rollout. A state is trusted input, like a pickle; it is
    /// checked (format, checksum, configuration) but not sandboxed.
    pub fn state(&self) -> Vec<u8> {
        let saved = SavedBatch {
            config: self.shared.config.clone(),
            autoreset: self.autoreset,
            envs: self.envs.iter().map(|e| e.data().clone()).collect(),
            slots: self.slots.clone(),
            buf: self.buf.clone(),
        };
        // Serialising plain data into a Vec cannot fail.
        let payload = postcard::to_stdvec(&saved).unwrap_or_default();
        let mut out = Vec::with_capacity(payload.len() + 20);
        out.extend_from_slice(STATE_MAGIC);
        out.extend_from_slice(&STATE_FORMAT.to_le_bytes());
        out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// A batch continuing from [`Batch::state`], stepped on `pool`.
    pub fn from_state(state: &[u8], pool: Option<Arc<rayon::ThreadPool>>) -> Result<Self> {
        let saved = decode_state(state)?;
        let shared = EnvShared::new(saved.config.clone())?;
        Self::restore(shared, saved, pool)
    }

    /// Continues from [`Batch::state`] of a batch with the same configuration and size;
    /// on an error this batch is unchanged.
    pub fn set_state(&mut self, state: &[u8]) -> Result<()> {
        let saved = decode_state(state)?;
        if saved.config != self.shared.config {
            return Err(Error::input(
                "state",
                "was saved from another configuration (use from_state to rebuild it)",
            ));
        }
        if saved.envs.len() != self.envs.len() {
            return Err(Error::input(
                "state",
                format!(
                    "holds {} envs, this batch has {}",
                    saved.envs.len(),
                    self.envs.len()
                ),
            ));
        }
        *self = Self::restore(self.shared.clone(), saved, self.pool.clone())?;
        Ok(())
    }

    fn restore(
        shared: Arc<EnvShared>,
        saved: SavedBatch,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Result<Self> {
        let n = saved.envs.len();
        let (od, ad) = (shared.spec.obs_dim, shared.spec.act_dim);
        let sizes_ok =
            n > 0 && n <= MAX_ENVS && saved.slots.len() == n && saved.buf.fits(n, od, ad);
        if !sizes_ok {
            return Err(Error::input(
                "state",
                "buffers do not match its configuration",
            ));
        }
        let envs = saved
            .envs
            .into_iter()
            .enumerate()
            .map(|(i, d)| Env::from_data(shared.clone(), i as u64, d))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            shared,
            envs,
            slots: saved.slots,
            buf: saved.buf,
            autoreset: saved.autoreset,
            pool,
        })
    }

    /// Threads of this batch's own pool (`None`: rayon's global pool).
    pub fn threads(&self) -> Option<usize> {
        self.pool.as_ref().map(|p| p.current_num_threads())
    }

    /// A rayon pool of `threads` threads (deterministic results do not depend on it).
    pub fn thread_pool(threads: usize) -> Result<Arc<rayon::ThreadPool>> {
        if threads == 0 || threads > 1024 {
            return Err(Error::input("threads", "must be in 1..=1024"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("quadmanip-{i}"))
            .build()
            .map(Arc::new)
            .map_err(|e| Error::input("threads", e.to_string()))
    }

    /// Spaces.
    pub fn spec(&self) -> &EnvSpec {
        &self.shared.spec
    }
    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.shared.config
    }
    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Never true (a batch has at least one env).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    /// Auto-reset mode.
    pub fn autoreset(&self) -> AutoReset {
        self.autoreset
    }
    /// Observations `[N × obs_dim]`.
    pub fn observations(&self) -> &[f32] {
        &self.buf.obs
    }
    /// Final observations of envs that ended in the last step (same-step mode).
    pub fn final_observations(&self) -> &[f32] {
        &self.buf.final_obs
    }
    /// Which envs have a final observation from the last step.
    pub fn has_final(&self, i: usize) -> bool {
        self.slots.get(i).is_some_and(|s| s.has_final)
    }
    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.buf.rewards
    }
    /// Terminated flags of the last step.
    pub fn terminated(&self) -> &[bool] {
        &self.buf.terminated
    }
    /// Truncated flags of the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.buf.truncated
    }
    /// Reference actions for the current observations `[N × act_dim]`.
    pub fn reference_actions(&self) -> &[f32] {
        &self.buf.reference
    }
    /// Info of env `i` from the last step.
    pub fn info(&self, i: usize) -> Option<&StepInfo> {
        self.slots.get(i).map(|s| &s.info)
    }
    /// Reward terms of the last step, `[N × N_REWARD_TERMS]` row-major.
    pub fn reward_term_rows(&self) -> Vec<f64> {
        self.slots
            .iter()
            .flat_map(|s| s.info.reward_terms.to_array())
            .collect()
    }
    /// Statistics of the episodes that ended in the last step, `[N × EpisodeStats::WIDTH]`
    /// row-major, NaN rows where none ended.
    pub fn episode_stat_rows(&self) -> Vec<f64> {
        self.slots
            .iter()
            .flat_map(|s| EpisodeStats::row_or_nan(s.info.episode.as_ref()))
            .collect()
    }
    /// Whether env `i` was reset at the start of the last step (next-step mode).
    pub fn was_reset(&self, i: usize) -> bool {
        self.slots.get(i).is_some_and(|s| s.reset_now)
    }
    /// Env `i`.
    pub fn env(&self, i: usize) -> Option<&Env> {
        self.envs.get(i)
    }

    fn refresh_outputs(&mut self) {
        let od = self.shared.spec.obs_dim;
        let ad = self.shared.spec.act_dim;
        let envs = &self.envs;
        let obs = &mut self.buf.obs;
        let reference = &mut self.buf.reference;
        let min_len = min_len(&self.pool, envs.len());
        in_pool(&self.pool, envs.len(), || {
            envs.par_iter()
                .zip(obs.par_chunks_mut(od))
                .zip(reference.par_chunks_mut(ad))
                .with_min_len(min_len)
                .for_each(|((e, o), r)| {
                    e.observe(o);
                    e.reference_action(r);
                })
        });
    }

    /// Resets every env; with `seed`, env i's generators restart from `(seed, i)`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<()> {
        let mask = vec![true; self.envs.len()];
        self.reset_masked(&mask, seed)
    }

    /// Resets the envs where `mask` is true.
    pub fn reset_masked(&mut self, mask: &[bool], seed: Option<u64>) -> Result<()> {
        if mask.len() != self.envs.len() {
            return Err(Error::input(
                "mask",
                format!("expected {} values, got {}", self.envs.len(), mask.len()),
            ));
        }
        let envs = &mut self.envs;
        let slots = &mut self.slots;
        let ml = min_len(&self.pool, envs.len());
        in_pool(&self.pool, envs.len(), || {
            reset_par(envs, slots, mask, seed, ml)
        })?;
        for (i, m) in mask.iter().enumerate() {
            if *m {
                self.buf.rewards[i] = 0.0;
                self.buf.terminated[i] = false;
                self.buf.truncated[i] = false;
            }
        }
        self.refresh_outputs();
        Ok(())
    }

    /// Steps every env with `actions` (`[N × act_dim]`, row-major). Non-finite actions are
    /// rejected before anything changes; finite ones are clipped to [−1, 1].
    pub fn step(&mut self, actions: &[f32]) -> Result<()> {
        let n = self.envs.len();
        let ad = self.shared.spec.act_dim;
        if actions.len() != n * ad {
            return Err(Error::input(
                "actions",
                format!(
                    "expected {n} x {ad} = {} values, got {}",
                    n * ad,
                    actions.len()
                ),
            ));
        }
        check_finite(actions, ad, |row| row)?;
        if self.autoreset == AutoReset::Disabled
            && let Some(i) = self.slots.iter().position(|s| s.needs_reset)
        {
            return Err(Error::input(
                "actions",
                format!(
                    "env {i} has finished its episode; reset it (reset with a mask) before stepping"
                ),
            ));
        }
        let od = self.shared.spec.obs_dim;
        let mode = self.autoreset;
        let envs = &mut self.envs;
        let slots = &mut self.slots;
        let obs = &mut self.buf.obs;
        let fin = &mut self.buf.final_obs;
        let reference = &mut self.buf.reference;
        let ml = min_len(&self.pool, n);
        // Envs step in groups of `GROUP`, their physics side by side in SIMD lanes
        // (`Env::step_group`, bit for bit each env alone, so results do not depend on the
        // grouping or the thread count).
        in_pool(&self.pool, n, || {
            envs.par_chunks_mut(GROUP)
                .zip(slots.par_chunks_mut(GROUP))
                .zip(obs.par_chunks_mut(od * GROUP))
                .zip(fin.par_chunks_mut(od * GROUP))
                .zip(actions.par_chunks(ad * GROUP))
                .zip(reference.par_chunks_mut(ad * GROUP))
                .with_min_len(ml)
                .for_each(|(((((envs, slots), obs), fin), actions), reference)| {
                    let mut active = [false; GROUP];
                    for (i, (env, slot)) in envs.iter_mut().zip(slots.iter_mut()).enumerate() {
                        slot.has_final = false;
                        slot.reset_now = false;
                        if mode == AutoReset::NextStep && slot.needs_reset {
                            // Reset without a seed cannot fail: the configuration was validated.
                            let _ = env.reset(None);
                            env.observe(&mut obs[i * od..][..od]);
                            slot.info = StepInfo::default();
                            slot.needs_reset = false;
                            slot.reset_now = true;
                        } else {
                            active[i] = true;
                        }
                    }
                    let k = envs.len();
                    let mut infos: [StepInfo; GROUP] = std::array::from_fn(|_| StepInfo::default());
                    Env::step_group(envs, &active[..k], actions, obs, &mut infos[..k]);
                    for (i, (env, slot)) in envs.iter_mut().zip(slots.iter_mut()).enumerate() {
                        let o = &mut obs[i * od..][..od];
                        if active[i] {
                            slot.info = std::mem::take(&mut infos[i]);
                            if slot.info.done() {
                                match mode {
                                    AutoReset::SameStep => {
                                        fin[i * od..][..od].copy_from_slice(o);
                                        slot.has_final = true;
                                        let _ = env.reset(None);
                                        env.observe(o);
                                    }
                                    AutoReset::NextStep | AutoReset::Disabled => {
                                        slot.needs_reset = true
                                    }
                                }
                            }
                        }
                        env.reference_action(&mut reference[i * ad..][..ad]);
                    }
                })
        });
        for (i, s) in self.slots.iter().enumerate() {
            self.buf.rewards[i] = s.info.reward;
            self.buf.terminated[i] = s.info.termination.is_some();
            self.buf.truncated[i] = s.info.truncated;
        }
        Ok(())
    }

    /// Approximate heap and inline bytes per env (batch buffers included).
    pub fn bytes_per_env(&self) -> usize {
        let od = self.shared.spec.obs_dim;
        let ad = self.shared.spec.act_dim;
        let env = std::mem::size_of::<Env>() + std::mem::size_of::<Slot>();
        let track = self
            .envs
            .first()
            .map_or(0, |e| e.track_final_errors().len() * 24);
        let buffers = 2 * od * 4 + ad * 4 + 8 + 2;
        env + track + buffers
    }

    /// Runs `f` on the batch's thread pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        in_pool(&self.pool, self.envs.len().max(2), f)
    }
}

static FORCE_SEQUENTIAL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes every batch of this process step on the caller's thread. Meant for the child of a
/// `fork()`: rayon's worker threads do not survive a fork, so a pool inherited from the
/// parent would deadlock (the Python bindings call this from a `pthread_atfork` child
/// hook). Results are the same either way.
pub fn force_sequential(on: bool) {
    FORCE_SEQUENTIAL.store(on, std::sync::atomic::Ordering::SeqCst);
}

/// Whether work runs unsplit on the caller's thread: forced (after a fork), a one-thread
/// pool, or a single env (nothing to parallelise; a hand-off costs more than the step).
/// Non-finite actions (rows of `ad`) are an error naming the env of the row (`env_of(row)`)
/// and the component.
pub(crate) fn check_finite(
    actions: &[f32],
    ad: usize,
    env_of: impl Fn(usize) -> usize,
) -> Result<()> {
    match actions.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(Error::input(
            "actions",
            format!(
                "non-finite value {} at env {}, component {}",
                actions[k],
                env_of(k / ad),
                k % ad
            ),
        )),
        None => Ok(()),
    }
}

fn sequential(pool: &Option<Arc<rayon::ThreadPool>>, n: usize) -> bool {
    FORCE_SEQUENTIAL.load(std::sync::atomic::Ordering::Relaxed)
        || n <= 1
        || pool.as_ref().is_some_and(|p| p.current_num_threads() == 1)
}

fn min_len(pool: &Option<Arc<rayon::ThreadPool>>, n: usize) -> usize {
    if sequential(pool, n) { usize::MAX } else { 1 }
}

fn in_pool<R: Send>(
    pool: &Option<Arc<rayon::ThreadPool>>,
    n: usize,
    f: impl FnOnce() -> R + Send,
) -> R {
    match pool {
        Some(p) if !sequential(pool, n) => p.install(f),
        _ => f(),
    }
}

fn reset_par(
    envs: &mut [Env],
    slots: &mut [Slot],
    mask: &[bool],
    seed: Option<u64>,
    min_len: usize,
) -> Result<()> {
    envs.par_iter_mut()
        .zip(slots.par_iter_mut())
        .zip(mask.par_iter())
        .with_min_len(min_len)
        .map(|((e, s), m)| {
            if *m {
                e.reset(seed)?;
                *s = Slot::default();
            }
            Ok(())
        })
        .collect::<Result<Vec<()>>>()
        .map(|_| ())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::env::ActionMode;
    use crate::task::TaskKind;

    fn batch(autoreset: AutoReset) -> Batch {
        let mut cfg = EnvConfig::new(TaskKind::Reach, ActionMode::Motor);
        cfg.episode_seconds = 0.1; // 5 steps
        Batch::new(cfg, 3, 1, autoreset, None).unwrap()
    }

    #[test]
    fn fnv1a_matches_the_reference_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn every_task_fits_in_4_kib_per_env() {
        let mut largest = (0, String::new());
        for task in TaskKind::ALL {
            for mode in ActionMode::ALL {
                let b = Batch::new(EnvConfig::new(task, mode), 2, 0, AutoReset::NextStep, None)
                    .unwrap();
                let bytes = b.bytes_per_env();
                assert!(bytes < 4096, "{task} {mode}: {bytes}");
                if bytes > largest.0 {
                    largest = (bytes, format!("{task} {mode}"));
                }
            }
        }
        // `cargo test -p quadmanip-core --lib 4_kib -- --nocapture` shows the margin.
        eprintln!("largest: {} bytes per env ({})", largest.0, largest.1);
    }

    #[test]
    fn buffers_fit_only_their_own_sizes() {
        let b = Buffers::new(3, 5, 2);
        assert!(b.fits(3, 5, 2));
        assert!(!b.fits(3, 5, 3) && !b.fits(2, 5, 2) && !b.fits(3, 4, 2));
    }

    #[test]
    fn next_step_resets_on_the_step_after_the_end_and_ignores_its_action() {
        let mut b = batch(AutoReset::NextStep);
        let a = b.reference_actions().to_vec();
        for _ in 0..5 {
            b.step(&a).unwrap();
        }
        assert!(
            b.truncated().iter().all(|&t| t),
            "the 5th step is the time limit"
        );
        assert!((0..3).all(|i| !b.was_reset(i)));
        // Any action: the ended envs reset instead of stepping.
        let wild = vec![1.0f32; a.len()];
        b.step(&wild).unwrap();
        assert!((0..3).all(|i| b.was_reset(i) && !b.has_final(i)));
        assert!(b.rewards().iter().all(|&r| r == 0.0));
        assert!(b.terminated().iter().chain(b.truncated()).all(|&f| !f));
        assert!(b.envs.iter().all(|e| e.steps() == 0));
    }

    #[test]
    fn same_step_keeps_the_final_observation_and_disabled_refuses_to_step_an_ended_env() {
        let mut b = batch(AutoReset::SameStep);
        let a = b.reference_actions().to_vec();
        for _ in 0..4 {
            b.step(&a).unwrap();
        }
        let before = b.observations().to_vec();
        b.step(&a).unwrap();
        assert!((0..3).all(|i| b.has_final(i) && b.truncated()[i]));
        assert_ne!(b.final_observations(), b.observations());
        assert_ne!(b.observations(), &before[..]);

        let mut d = batch(AutoReset::Disabled);
        for _ in 0..5 {
            d.step(&a).unwrap();
        }
        let e = d.step(&a).unwrap_err().to_string();
        assert!(e.contains("reset"), "{e}");
        assert!(
            d.reset_masked(&[true, false], None).is_err(),
            "a mask of the wrong length"
        );
        d.reset_masked(&[true, true, true], None).unwrap();
        d.step(&a).unwrap();
    }
}
