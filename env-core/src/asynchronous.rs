//! EnvPool-style asynchronous stepping: `send` actions for some envs, `recv` the
//! `batch_size` envs that finished first.
//!
//! An [`AsyncBatch`] holds `num_envs` envs (a [`Batch`] split by [`Batch::into_singles`], so
//! env `i` keeps its index, seeds and streams) and a pool of worker threads. `send(env_ids,
//! actions)` queues one job per env; a worker steps that env as soon as it is free and marks it
//! ready; `recv()` blocks until `batch_size` envs are ready and returns them in the order they
//! finished, with every per-step output ([`STEP_COLUMNS`](crate::output::STEP_COLUMNS)) and
//! their ids. While the learner works on one batch, the workers step the others; a slow env
//! (a straggler, or a costlier task) holds back only itself.
//!
//! Envs auto-reset on the step after their episode ended (Gymnasium's `next_step`, EnvPool's
//! behaviour). Each env's rollout depends only on its own seed and actions, never on the order
//! or the thread it was stepped in: the rows `recv` returns are bit for bit those of a
//! synchronous [`Batch`] given the same actions (tested), only their order varies.
//!
//! An env is *in flight* from `send` (or `async_reset`) until `recv` returns it; sending to an
//! env in flight, or a `recv` that would wait for more envs than are in flight, is an
//! [`Error::InvalidInput`], never a deadlock.

use std::collections::VecDeque;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

use crate::batch::{AutoReset, Batch};
use crate::env::{EnvConfig, EnvSpec};
use crate::error::{Error, Result};
use crate::output::{StepColumn, Values, gather};

enum Job {
    Step(usize, Vec<f32>),
    Reset(usize, Option<u64>),
}

#[derive(Default)]
struct Queues {
    todo: VecDeque<Job>,
    ready: VecDeque<usize>,
    in_flight: Vec<bool>,
    n_in_flight: usize,
    failure: Option<Error>,
    /// No more `send`s will come (`close_inputs`): a waiting `next_batch` gives up.
    inputs_closed: bool,
    shutdown: bool,
}

struct Shared {
    envs: Vec<Mutex<Batch>>,
    queues: Mutex<Queues>,
    work: Condvar,
    done: Condvar,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A poisoned lock means a worker panicked; its failure is reported by `recv`.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// What [`AsyncBatch::recv`] returns: the ids of the envs, in the order they finished, and
/// every per-step output with their rows in that order.
pub struct Received {
    /// Env ids (indices into the batch).
    pub env_ids: Vec<usize>,
    /// Every column of `STEP_COLUMNS`, `batch_size` rows each.
    pub columns: Vec<(&'static StepColumn, Values<'static>)>,
}

/// Envs stepped by worker threads as their actions arrive (module docs).
pub struct AsyncBatch {
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
    spec: EnvSpec,
    config: EnvConfig,
    batch_size: usize,
}

impl std::fmt::Debug for AsyncBatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AsyncBatch")
            .field("num_envs", &self.len())
            .field("batch_size", &self.batch_size)
            .field("threads", &self.workers.len())
            .finish()
    }
}

fn work(shared: &Shared) {
    loop {
        let job = {
            let mut q = lock(&shared.queues);
            loop {
                if q.shutdown {
                    return;
                }
                if let Some(j) = q.todo.pop_front() {
                    break j;
                }
                q = shared.work.wait(q).unwrap_or_else(|p| p.into_inner());
            }
        };
        let (i, result) = match job {
            Job::Step(i, a) => (i, run(shared, i, |b| b.step(&a))),
            Job::Reset(i, seed) => (i, run(shared, i, |b| b.reset(seed))),
        };
        let mut q = lock(&shared.queues);
        if let Err(e) = result {
            q.failure.get_or_insert(e);
        }
        q.ready.push_back(i);
        drop(q);
        shared.done.notify_all();
    }
}

/// Runs `f` on env `i`; a panic (a bug) becomes an error instead of killing the worker.
fn run(shared: &Shared, i: usize, f: impl FnOnce(&mut Batch) -> Result<()>) -> Result<()> {
    let mut env = lock(&shared.envs[i]);
    match catch_unwind(AssertUnwindSafe(|| f(&mut env))) {
        Ok(r) => r,
        Err(_) => Err(Error::Diverged(format!(
            "env {i}: stepping failed with an internal error (please report)"
        ))),
    }
}

impl AsyncBatch {
    /// `num_envs` envs of `config` seeded with `seed` (env `i` as in a [`Batch`] of the same
    /// seed), returned `batch_size` at a time, stepped on `threads` worker threads.
    pub fn new(
        config: EnvConfig,
        num_envs: usize,
        batch_size: usize,
        seed: u64,
        threads: usize,
    ) -> Result<Self> {
        Self::mixed(vec![(config, num_envs)], batch_size, seed, threads)
    }

    /// A pool of several configurations with the same spaces (e.g. envs of two physics rates,
    /// a share of costlier stragglers): `parts[k]` is a configuration and its number of envs;
    /// env ids (and seed streams) run on from one part to the next. [`spec`](Self::spec) and
    /// [`config`](Self::config) are the first part's.
    pub fn mixed(
        parts: Vec<(EnvConfig, usize)>,
        batch_size: usize,
        seed: u64,
        threads: usize,
    ) -> Result<Self> {
        let num_envs: usize = parts.iter().map(|(_, n)| n).sum();
        if batch_size == 0 || batch_size > num_envs {
            return Err(Error::input(
                "batch_size",
                format!("must be in 1..={num_envs} (num_envs), got {batch_size}"),
            ));
        }
        if threads == 0 {
            return Err(Error::input("threads", "must be at least 1"));
        }
        let mut envs: Vec<Mutex<Batch>> = Vec::with_capacity(num_envs);
        let mut first: Option<(EnvSpec, EnvConfig)> = None;
        for (k, (cfg, n)) in parts.into_iter().enumerate() {
            let start = envs.len();
            let part = Batch::with_indices(cfg, start..start + n, seed, AutoReset::NextStep, None)?;
            match &first {
                None => first = Some((part.spec().clone(), part.config().clone())),
                Some((spec, _)) => {
                    let s = part.spec();
                    if (
                        s.obs_names.as_slice(),
                        s.action_names.as_slice(),
                        &s.obs_low,
                        &s.obs_high,
                    ) != (
                        spec.obs_names.as_slice(),
                        spec.action_names.as_slice(),
                        &spec.obs_low,
                        &spec.obs_high,
                    ) {
                        return Err(Error::input(
                            "parts",
                            format!(
                                "part {k} has other spaces than part 0 (a pool has one observation and action space)"
                            ),
                        ));
                    }
                }
            }
            envs.extend(part.into_singles().into_iter().map(Mutex::new));
        }
        let Some((spec, config)) = first else {
            return Err(Error::input("parts", "a pool needs at least one part"));
        };
        let shared = Arc::new(Shared {
            queues: Mutex::new(Queues {
                in_flight: vec![false; envs.len()],
                ..Queues::default()
            }),
            envs,
            work: Condvar::new(),
            done: Condvar::new(),
        });
        let workers = (0..threads.min(num_envs))
            .map(|k| {
                let s = shared.clone();
                std::thread::Builder::new()
                    .name(format!("quadmanip-async-{k}"))
                    .spawn(move || work(&s))
                    .map_err(|e| Error::input("threads", format!("cannot start a worker: {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            shared,
            workers,
            spec,
            config,
            batch_size,
        })
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.shared.envs.len()
    }

    /// Whether there are no envs (never: at least one).
    pub fn is_empty(&self) -> bool {
        self.shared.envs.is_empty()
    }

    /// Envs per `recv`.
    pub fn batch_size(&self) -> usize {
        self.batch_size
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.workers.len()
    }

    /// The spaces and layout (as a [`Batch`]'s).
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The resolved configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Resets every env (with `seed`, env `i` restarts from `(seed, i)`); their reset outputs
    /// then arrive through `recv`. Refused while an env is in flight; results ready but not
    /// yet received are dropped.
    pub fn async_reset(&self, seed: Option<u64>) -> Result<()> {
        let mut q = lock(&self.shared.queues);
        if q.n_in_flight > q.ready.len() {
            return Err(Error::input(
                "async_reset",
                format!(
                    "{} envs are still being stepped; recv them first",
                    q.n_in_flight - q.ready.len()
                ),
            ));
        }
        q.ready.clear();
        q.failure = None;
        let n = self.len();
        q.in_flight.iter_mut().for_each(|f| *f = true);
        q.n_in_flight = n;
        q.todo.extend((0..n).map(|i| Job::Reset(i, seed)));
        drop(q);
        self.shared.work.notify_all();
        self.shared.done.notify_all();
        Ok(())
    }

    /// Queues one step for each env of `env_ids` with its row of `actions`
    /// (`[len(env_ids) × act_dim]`). Checked before anything is queued: ids in range, unique
    /// and not in flight, finite actions (clipped to [−1, 1] as a batch clips them).
    pub fn send(&self, env_ids: &[usize], actions: &[f32]) -> Result<()> {
        let ad = self.spec.act_dim;
        if actions.len() != env_ids.len() * ad {
            return Err(Error::input(
                "actions",
                format!(
                    "expected {} x {ad} = {} values for {} env ids, got {}",
                    env_ids.len(),
                    env_ids.len() * ad,
                    env_ids.len(),
                    actions.len()
                ),
            ));
        }
        crate::batch::check_finite(actions, ad, |row| env_ids[row])?;
        let mut q = lock(&self.shared.queues);
        let mut seen = vec![false; self.len()];
        for &i in env_ids {
            if i >= self.len() {
                return Err(Error::input(
                    "env_id",
                    format!("{i} is not an env (there are {})", self.len()),
                ));
            }
            if seen[i] {
                return Err(Error::input("env_id", format!("env {i} appears twice")));
            }
            if q.in_flight[i] {
                return Err(Error::input(
                    "env_id",
                    format!("env {i} is in flight: recv it before sending it an action"),
                ));
            }
            seen[i] = true;
        }
        for (&i, a) in env_ids.iter().zip(actions.chunks(ad)) {
            q.in_flight[i] = true;
            q.todo.push_back(Job::Step(i, a.to_vec()));
        }
        q.n_in_flight += env_ids.len();
        drop(q);
        self.shared.work.notify_all();
        self.shared.done.notify_all();
        Ok(())
    }

    /// Waits for the `batch_size` envs that finish first and returns them. An error of a
    /// worker (never expected: inputs are checked in `send`) is returned here.
    pub fn recv(&self) -> Result<Received> {
        self.receive(false)?
            .ok_or_else(|| Error::input("recv", "no batch can come"))
    }

    /// Like [`recv`](Self::recv), but while fewer than `batch_size` envs are in flight it waits
    /// for more `send`s instead of failing; `None` once [`close_inputs`](Self::close_inputs)
    /// has been called and no full batch can come. For a server that receives on one thread
    /// while another sends.
    pub fn next_batch(&self) -> Result<Option<Received>> {
        self.receive(true)
    }

    /// No more `send`s will come: wakes a waiting [`next_batch`](Self::next_batch).
    pub fn close_inputs(&self) {
        lock(&self.shared.queues).inputs_closed = true;
        self.shared.done.notify_all();
    }

    fn receive(&self, wait_for_sends: bool) -> Result<Option<Received>> {
        let bs = self.batch_size;
        let mut q = lock(&self.shared.queues);
        loop {
            if let Some(e) = q.failure.take() {
                return Err(e);
            }
            if q.ready.len() >= bs {
                break;
            }
            if q.n_in_flight < bs && (!wait_for_sends || q.inputs_closed) {
                if wait_for_sends {
                    return Ok(None);
                }
                return Err(Error::input(
                    "recv",
                    format!(
                        "would wait forever: {} envs are in flight and a batch is {bs}; send actions (or async_reset) first",
                        q.n_in_flight
                    ),
                ));
            }
            q = self.shared.done.wait(q).unwrap_or_else(|p| p.into_inner());
        }
        let env_ids: Vec<usize> = q.ready.drain(..bs).collect();
        for &i in &env_ids {
            q.in_flight[i] = false;
        }
        q.n_in_flight -= bs;
        drop(q);
        // These envs are out of flight: no worker holds them.
        let guards: Vec<MutexGuard<'_, Batch>> = env_ids
            .iter()
            .map(|&i| lock(&self.shared.envs[i]))
            .collect();
        let parts: Vec<&Batch> = guards.iter().map(|g| &**g).collect();
        let columns = gather(&parts);
        Ok(Some(Received { env_ids, columns }))
    }
}

impl Drop for AsyncBatch {
    fn drop(&mut self) {
        lock(&self.shared.queues).shutdown = true;
        self.shared.work.notify_all();
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::ActionMode;
    use crate::output::STEP_COLUMNS;
    use crate::rng::Rng;
    use crate::task::TaskKind;

    fn cfg(task: TaskKind) -> EnvConfig {
        let mut c = EnvConfig::new(task, ActionMode::Motor);
        c.episode_seconds = 0.3; // episodes end (and auto-reset) within the test
        c
    }

    /// Env `i`'s action at its `k`-th step: a function of the env and its own step count, so
    /// the synchronous batch can be given the same actions whatever order `recv` returns.
    fn action(i: usize, k: usize, ad: usize) -> Vec<f32> {
        let mut r = Rng::derive(99, (i * 10_000 + k) as u64, 0);
        (0..ad).map(|_| r.uniform_in(-1.0, 1.0) as f32).collect()
    }

    fn rows(c: &Values<'_>, width: usize) -> Vec<Vec<u8>> {
        let bytes: Vec<u8> = match c {
            Values::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::F64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Values::Bool(v) => v.iter().map(|x| u8::from(*x)).collect(),
            Values::I8(v) => v.iter().map(|x| *x as u8).collect(),
        };
        let per = bytes.len() / width;
        bytes.chunks(per).map(<[u8]>::to_vec).collect()
    }

    #[test]
    fn rows_equal_the_synchronous_batch_bit_for_bit_whatever_the_order() {
        let (n, bs, steps) = (6, 2, 40);
        let a = AsyncBatch::new(cfg(TaskKind::PickPlace), n, bs, 5, 3).unwrap();
        let ad = a.spec().act_dim;
        let mut sync =
            Batch::new(cfg(TaskKind::PickPlace), n, 5, AutoReset::NextStep, None).unwrap();
        // What the synchronous batch gives each env at each of its steps (row bytes per column).
        let mut expected: Vec<Vec<Vec<Vec<u8>>>> = vec![Vec::new(); n];
        sync.reset(Some(5)).unwrap();
        let record = |b: &Batch, out: &mut Vec<Vec<Vec<Vec<u8>>>>| {
            let cols: Vec<Vec<Vec<u8>>> = STEP_COLUMNS
                .iter()
                .map(|c| rows(&c.values(b), b.len()))
                .collect();
            for (i, o) in out.iter_mut().enumerate() {
                o.push(cols.iter().map(|c| c[i].clone()).collect());
            }
        };
        record(&sync, &mut expected);
        for k in 0..steps {
            let acts: Vec<f32> = (0..n).flat_map(|i| action(i, k, ad)).collect();
            sync.step(&acts).unwrap();
            record(&sync, &mut expected);
        }
        a.async_reset(Some(5)).unwrap();
        // Every received env is sent its next action (envs past `steps` too, so that a batch
        // can always fill); rows are compared up to `steps`.
        let mut count = vec![0usize; n];
        let mut received = 0;
        while count.iter().any(|c| *c <= steps) {
            let r = a.recv().unwrap();
            assert_eq!(r.env_ids.len(), bs);
            for (row, &i) in r.env_ids.iter().enumerate() {
                let got: Vec<Vec<u8>> = r
                    .columns
                    .iter()
                    .map(|(_, v)| rows(v, bs)[row].clone())
                    .collect();
                if count[i] <= steps {
                    assert_eq!(got, expected[i][count[i]], "env {i}, step {}", count[i]);
                }
                count[i] += 1;
                received += 1;
            }
            let acts: Vec<f32> = r
                .env_ids
                .iter()
                .flat_map(|&i| action(i, count[i] - 1, ad))
                .collect();
            a.send(&r.env_ids, &acts).unwrap();
        }
        assert!(received >= n * (steps + 1), "{count:?}");
    }

    #[test]
    fn misuse_is_an_error_not_a_deadlock() {
        let a = AsyncBatch::new(cfg(TaskKind::Reach), 4, 2, 0, 2).unwrap();
        let ad = a.spec().act_dim;
        assert!(a.recv().is_err(), "nothing in flight");
        a.async_reset(None).unwrap();
        assert!(a.send(&[0], &vec![0.0; ad]).is_err(), "env 0 is in flight");
        let r = a.recv().unwrap();
        let i = r.env_ids[0];
        assert!(a.send(&[i, i], &vec![0.0; 2 * ad]).is_err(), "twice");
        assert!(a.send(&[9], &vec![0.0; ad]).is_err(), "out of range");
        assert!(a.send(&[i], &vec![f32::NAN; ad]).is_err(), "non-finite");
        assert!(a.send(&[i], &vec![0.0; ad + 1]).is_err(), "shape");
        a.recv().unwrap();
        assert!(a.recv().is_err(), "all received, none sent");
        a.close_inputs();
        assert!(
            a.next_batch().unwrap().is_none(),
            "closed: no batch can come"
        );
        assert!(AsyncBatch::new(cfg(TaskKind::Reach), 4, 5, 0, 2).is_err());
        assert!(AsyncBatch::new(cfg(TaskKind::Reach), 4, 0, 0, 2).is_err());
        assert!(AsyncBatch::new(cfg(TaskKind::Reach), 4, 2, 0, 0).is_err());
    }

    #[test]
    fn a_mixed_pool_steps_each_part_as_its_own_batch() {
        let mut slow = cfg(TaskKind::Reach);
        slow.physics_hz = 4000.0;
        let a =
            AsyncBatch::mixed(vec![(cfg(TaskKind::Reach), 2), (slow.clone(), 2)], 4, 1, 2).unwrap();
        let ad = a.spec().act_dim;
        let mut want = Batch::with_indices(slow, 2..4, 1, AutoReset::NextStep, None).unwrap();
        a.async_reset(Some(1)).unwrap();
        want.reset(Some(1)).unwrap();
        for k in 0..20 {
            let r = a.recv().unwrap();
            let od = a.spec().obs_dim;
            let Values::F32(obs) = &r.columns[0].1 else {
                panic!("obs is float32")
            };
            for (row, &i) in r.env_ids.iter().enumerate() {
                if i >= 2 {
                    let w = &want.observations()[(i - 2) * od..(i - 1) * od];
                    assert_eq!(&obs[row * od..(row + 1) * od], w, "env {i}, step {k}");
                }
            }
            let acts: Vec<f32> = r.env_ids.iter().flat_map(|&i| action(i, k, ad)).collect();
            a.send(&r.env_ids, &acts).unwrap();
            let w: Vec<f32> = (2..4).flat_map(|i| action(i, k, ad)).collect();
            want.step(&w).unwrap();
        }
        let other = AsyncBatch::mixed(
            vec![(cfg(TaskKind::Reach), 2), (cfg(TaskKind::PickPlace), 2)],
            2,
            0,
            1,
        );
        assert!(other.is_err(), "a pool has one action space");
    }

    #[test]
    fn singles_step_as_the_rows_of_their_batch() {
        let mut b = Batch::new(cfg(TaskKind::Reach), 3, 8, AutoReset::NextStep, None).unwrap();
        let mut singles = Batch::from_state(&b.state(), None).unwrap().into_singles();
        let ad = b.spec().act_dim;
        for k in 0..20 {
            let acts: Vec<f32> = (0..3).flat_map(|i| action(i, k, ad)).collect();
            b.step(&acts).unwrap();
            for (i, s) in singles.iter_mut().enumerate() {
                s.step(&action(i, k, ad)).unwrap();
                let od = b.spec().obs_dim;
                assert_eq!(s.observations(), &b.observations()[i * od..(i + 1) * od]);
                assert_eq!(s.rewards()[0].to_bits(), b.rewards()[i].to_bits());
            }
        }
    }
}
