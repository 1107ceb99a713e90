//! dm_env_rpc v1 (`dm_env_rpc.v1.Environment/Process`), DeepMind's agent–environment
//! protocol, on the same server as `quadmanip.v1.EnvService`.
//!
//! A **world** is one env (a [`Batch`] of one, auto-reset off). `CreateWorld` takes the
//! settings `task` (string, required), `action_mode` (string), `seed` (integer ≥ 0, default
//! 0) and `config` (a JSON string of `EnvConfig` overrides); anything else, or a setting of the
//! wrong type, is an error naming it. One connection joins a world at a time.
//!
//! Specs (uids are stable; `docs/grpc.md` lists them): the one action `action` float32
//! `[act_dim]` in [−1, 1], and the observations `observation` float32 `[obs_dim]` (per-element
//! bounds of the Gymnasium space; element names in `docs/environments.md`), `reward` and
//! `discount` float64, then the other per-step outputs of [`STEP_COLUMNS`] under their own
//! names (`terminated`, `truncated`, `reward_terms`, `termination_codes`, `success`,
//! `pos_err`, `ori_err`, `episode_stats`, `reference_action`), and the element names of the
//! two vectors, `observation_names` and `action_names` (strings). A sequence that ends terminally
//! answers `TERMINATED` with discount 0; one cut short by the time limit (or a `ResetWorld`
//! from another connection) answers `INTERRUPTED` with discount 1.
//!
//! Actions are checked as the protocol asks (the Gymnasium path clips instead): float32 only,
//! shape `[act_dim]` (one dimension may be −1; one element broadcasts), every element finite
//! and in [−1, 1], no unknown uid; a step without the action applies zeros. The step that
//! begins a sequence ignores its actions. Errors are `google.rpc.Status` responses carrying the
//! same `ErrorInfo`/`BadRequest` details as the quadmanip API, and the stream goes on.
//!
//! Seeds follow the Gymnasium env: the first sequence of a world starts as `reset(seed)`, later
//! ones as `reset()`; `Reset`/`ResetWorld` take an optional `seed` setting for the next
//! sequence. So a `dm_env_adaptor` rollout equals the in-process env's bit for bit.
//!
//! One deviation, documented: a `ResetWorld` from a connection not joined to the world does not
//! wait for the joined one to step; that connection's next step answers `INTERRUPTED` instead.

use std::collections::HashMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use prost::Message;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::output::{STEP_COLUMNS, StepColumn, Values};
use quadmanip_core::task::TaskKind;
use tokio_stream::{Stream, StreamExt};
use tonic::{Code, Request, Response, Status, Streaming};

use crate::{ErrorKind, Limits, blocking, invalid, lock, status_of};

/// Generated dm_env_rpc v1 types and their encoded descriptors (for reflection).
#[allow(missing_docs, clippy::all, clippy::pedantic, clippy::unwrap_used)]
pub mod pb {
    tonic::include_proto!("dm_env_rpc.v1");
    /// Encoded descriptors of `dm_env_rpc/v1/dm_env_rpc.proto` (and its imports).
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("dm_env_rpc_v1_descriptor");
}

use pb::environment_request::Payload as Req;
use pb::environment_response::Payload as Resp;
use pb::environment_server::{Environment, EnvironmentServer};
use pb::tensor::Payload as Data;
use pb::tensor_spec::{Value, value::Payload as Bound};
use pb::{
    ActionObservationSpecs, DataType, EnvironmentRequest, EnvironmentResponse,
    EnvironmentStateType as State, Tensor, TensorSpec,
};

/// The uid of the one action.
pub const ACTION_UID: u64 = 1;

/// The settings `CreateWorld` knows.
pub const WORLD_SETTINGS: [&str; 4] = ["task", "action_mode", "seed", "config"];

/// The settings `Reset` and `ResetWorld` know.
pub const RESET_SETTINGS: [&str; 1] = ["seed"];

/// Where an observation's values come from.
#[derive(Clone, Copy)]
enum Source {
    Column(&'static StepColumn),
    Discount,
    /// The element names of the observation vector (constant strings).
    ObservationNames,
    /// The element names of the action vector (constant strings).
    ActionNames,
}

/// The observations in uid order (uid = position + 1): the step columns that mean something
/// for one env without auto-reset, `obs` and `rewards` under dm_env's names, and `discount`.
fn observation_sources() -> Vec<(&'static str, Source)> {
    let mut out = Vec::new();
    for c in &STEP_COLUMNS {
        match c.name {
            // Auto-reset bookkeeping: a world never resets on its own.
            "final_obs" | "has_final" | "was_reset" => {}
            "obs" => out.push(("observation", Source::Column(c))),
            "rewards" => {
                out.push(("reward", Source::Column(c)));
                out.push(("discount", Source::Discount));
            }
            name => out.push((name, Source::Column(c))),
        }
    }
    out.push(("observation_names", Source::ObservationNames));
    out.push(("action_names", Source::ActionNames));
    out
}

/// Where the current sequence stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// The next step begins a sequence (after creation, join, reset or a last step).
    Idle,
    /// A sequence is under way.
    Running,
}

struct World {
    batch: Batch,
    joined: bool,
    phase: Phase,
    /// The seed the next sequence starts from (`None`: the env's own stream goes on).
    next_seed: Option<u64>,
    /// A `ResetWorld` from another connection: the joined connection's next step answers
    /// `INTERRUPTED`.
    interrupt: bool,
    last_used: Instant,
}

type SharedWorld = Arc<Mutex<World>>;

/// The dm_env_rpc service state: the worlds, shared by every connection.
#[derive(Clone)]
pub struct DmEnvServer {
    worlds: Arc<Mutex<HashMap<String, SharedWorld>>>,
    limits: Limits,
    counter: Arc<AtomicU64>,
}

fn failed_precondition(field: &str, message: String) -> Status {
    let mut d = tonic_types::ErrorDetails::new();
    d.set_error_info(
        ErrorKind::InvalidInput.reason(),
        crate::ERROR_DOMAIN,
        HashMap::new(),
    );
    d.add_precondition_failure_violation("STATE", field, message.clone());
    <Status as tonic_types::StatusExt>::with_error_details(Code::FailedPrecondition, message, d)
}

fn input(field: &str, message: String) -> Status {
    invalid(ErrorKind::InvalidInput, field, message)
}

fn setting_error(field: &str, message: String) -> Status {
    invalid(ErrorKind::InvalidConfig, field, message)
}

/// A tonic status as the `google.rpc.Status` of an error response, details included.
pub fn rpc_status(s: &Status) -> tonic_types::pb::Status {
    let mut out = tonic_types::pb::Status::decode(s.details()).unwrap_or_default();
    out.code = s.code() as i32;
    out.message = s.message().to_owned();
    out
}

fn dtype_name(t: &Tensor) -> &'static str {
    match &t.payload {
        None => "no payload",
        Some(Data::Floats(_)) => "float32",
        Some(Data::Doubles(_)) => "float64",
        Some(Data::Int8s(_)) => "int8",
        Some(Data::Int32s(_)) => "int32",
        Some(Data::Int64s(_)) => "int64",
        Some(Data::Uint8s(_)) => "uint8",
        Some(Data::Uint32s(_)) => "uint32",
        Some(Data::Uint64s(_)) => "uint64",
        Some(Data::Bools(_)) => "bool",
        Some(Data::Strings(_)) => "string",
        Some(Data::Protos(_)) => "proto",
    }
}

/// A setting that must be a scalar (shape `[]` or all ones).
fn check_scalar(t: &Tensor, field: &str) -> Result<(), Status> {
    if t.shape.iter().all(|d| *d == 1) {
        Ok(())
    } else {
        Err(setting_error(
            field,
            format!("{field}: expected a scalar, got shape {:?}", t.shape),
        ))
    }
}

fn setting_string(t: &Tensor, field: &str) -> Result<String, Status> {
    check_scalar(t, field)?;
    match &t.payload {
        Some(Data::Strings(s)) if s.array.len() == 1 => Ok(s.array[0].clone()),
        _ => Err(setting_error(
            field,
            format!("{field}: expected one string, got {}", dtype_name(t)),
        )),
    }
}

fn setting_seed(t: &Tensor, field: &str) -> Result<u64, Status> {
    check_scalar(t, field)?;
    let v: Option<i128> = match &t.payload {
        Some(Data::Int32s(a)) if a.array.len() == 1 => Some(a.array[0].into()),
        Some(Data::Int64s(a)) if a.array.len() == 1 => Some(a.array[0].into()),
        Some(Data::Uint32s(a)) if a.array.len() == 1 => Some(a.array[0].into()),
        Some(Data::Uint64s(a)) if a.array.len() == 1 => Some(a.array[0].into()),
        Some(Data::Int8s(a)) if a.array.len() == 1 => Some((a.array[0] as i8).into()),
        Some(Data::Uint8s(a)) if a.array.len() == 1 => Some(a.array[0].into()),
        _ => None,
    };
    match v {
        Some(v) if v >= 0 => Ok(v as u64),
        Some(v) => Err(setting_error(
            field,
            format!("{field}: must be non-negative, got {v}"),
        )),
        None => Err(setting_error(
            field,
            format!("{field}: expected one integer, got {}", dtype_name(t)),
        )),
    }
}

fn unknown_setting(name: &str, known: &[&str]) -> Status {
    setting_error(
        &format!("settings.{name}"),
        format!(
            "settings.{name}: unknown setting (known: {})",
            if known.is_empty() {
                "none".to_owned()
            } else {
                known.join(", ")
            }
        ),
    )
}

/// The optional `seed` of `Reset`/`ResetWorld` settings.
fn reset_seed(settings: &HashMap<String, Tensor>) -> Result<Option<u64>, Status> {
    let mut seed = None;
    for (name, t) in settings {
        match name.as_str() {
            "seed" => seed = Some(setting_seed(t, "settings.seed")?),
            other => return Err(unknown_setting(other, &RESET_SETTINGS)),
        }
    }
    Ok(seed)
}

/// The `CreateWorld` settings as an env configuration and seed.
fn world_config(settings: &HashMap<String, Tensor>) -> Result<(EnvConfig, u64), Status> {
    let (mut task, mut mode, mut seed, mut config) = (None, None, 0, serde_json::json!({}));
    for (name, t) in settings {
        let field = format!("settings.{name}");
        match name.as_str() {
            "task" => {
                let s = setting_string(t, &field)?;
                task = Some(
                    s.parse::<TaskKind>()
                        .map_err(|e| setting_error(&field, e.to_string()))?,
                );
            }
            "action_mode" => {
                let s = setting_string(t, &field)?;
                mode = Some(
                    s.parse::<ActionMode>()
                        .map_err(|e| setting_error(&field, e.to_string()))?,
                );
            }
            "seed" => seed = setting_seed(t, &field)?,
            "config" => {
                let s = setting_string(t, &field)?;
                config = serde_json::from_str(&s)
                    .map_err(|e| setting_error(&field, format!("{field}: not JSON: {e}")))?;
            }
            other => return Err(unknown_setting(other, &WORLD_SETTINGS)),
        }
    }
    let task = task.ok_or_else(|| {
        setting_error(
            "settings.task",
            format!(
                "settings.task: required (one of {})",
                TaskKind::ALL.map(|t| t.id()).join(", ")
            ),
        )
    })?;
    let cfg = EnvConfig::with_overrides(task, mode.unwrap_or(ActionMode::Dob), &config)
        .map_err(status_of)?;
    Ok((cfg, seed))
}

fn floats(v: Vec<f32>) -> Bound {
    Bound::Floats(pb::tensor::FloatArray { array: v })
}

fn spec(
    name: &str,
    dtype: DataType,
    shape: Vec<i32>,
    bounds: Option<(Bound, Bound)>,
) -> TensorSpec {
    let (min, max) = match bounds {
        Some((lo, hi)) => (
            Some(Value { payload: Some(lo) }),
            Some(Value { payload: Some(hi) }),
        ),
        None => (None, None),
    };
    TensorSpec {
        name: name.to_owned(),
        shape,
        dtype: dtype as i32,
        min,
        max,
    }
}

/// The specs of a world of `b`.
fn specs_of(b: &Batch) -> ActionObservationSpecs {
    let s = b.spec();
    let ad = s.act_dim as i32;
    let unit = || Some((floats(vec![-1.0]), floats(vec![1.0])));
    let mut actions = HashMap::new();
    actions.insert(
        ACTION_UID,
        spec("action", DataType::Float, vec![ad], unit()),
    );
    let mut observations = HashMap::new();
    for (k, (name, src)) in observation_sources().into_iter().enumerate() {
        let uid = k as u64 + 1;
        let ts = match src {
            Source::Discount => spec(
                name,
                DataType::Double,
                vec![],
                Some((
                    Bound::Doubles(pb::tensor::DoubleArray { array: vec![0.0] }),
                    Bound::Doubles(pb::tensor::DoubleArray { array: vec![1.0] }),
                )),
            ),
            Source::ObservationNames => spec(name, DataType::String, vec![s.obs_dim as i32], None),
            Source::ActionNames => spec(name, DataType::String, vec![ad], None),
            Source::Column(c) => {
                let shape: Vec<i32> = c.shape(1, s)[1..].iter().map(|d| *d as i32).collect();
                let dtype = match c.values(b) {
                    Values::F32(_) => DataType::Float,
                    Values::F64(_) => DataType::Double,
                    Values::Bool(_) => DataType::Bool,
                    Values::I8(_) => DataType::Int8,
                };
                let bounds = match c.name {
                    "obs" => Some((floats(s.obs_low.clone()), floats(s.obs_high.clone()))),
                    "reference_action" => unit(),
                    _ => None,
                };
                spec(name, dtype, shape, bounds)
            }
        };
        observations.insert(uid, ts);
    }
    ActionObservationSpecs {
        actions,
        observations,
    }
}

/// The value of observation `src` for the world's env now.
fn observation(src: Source, b: &Batch) -> Tensor {
    let names = |v: &[String]| Tensor {
        payload: Some(Data::Strings(pb::tensor::StringArray { array: v.to_vec() })),
        shape: vec![v.len() as i32],
    };
    match src {
        Source::ObservationNames => names(&b.spec().obs_names),
        Source::ActionNames => names(&b.spec().action_names),
        Source::Discount => Tensor {
            payload: Some(Data::Doubles(pb::tensor::DoubleArray {
                array: vec![if b.terminated()[0] { 0.0 } else { 1.0 }],
            })),
            shape: vec![],
        },
        Source::Column(c) => {
            let shape: Vec<i32> = c.shape(1, b.spec())[1..]
                .iter()
                .map(|d| *d as i32)
                .collect();
            let payload = match c.values(b) {
                Values::F32(v) => Data::Floats(pb::tensor::FloatArray {
                    array: v.into_owned(),
                }),
                Values::F64(v) => Data::Doubles(pb::tensor::DoubleArray {
                    array: v.into_owned(),
                }),
                Values::Bool(v) => Data::Bools(pb::tensor::BoolArray {
                    array: v.into_owned(),
                }),
                Values::I8(v) => Data::Int8s(pb::tensor::Int8Array {
                    array: v.iter().map(|x| *x as u8).collect(),
                }),
            };
            Tensor {
                payload: Some(payload),
                shape,
            }
        }
    }
}

/// Decodes the action tensor as the protocol asks: float32, shape `[ad]` (or `[-1]`, or one
/// element broadcast), finite and in [−1, 1].
pub fn decode_action(t: &Tensor, ad: usize) -> Result<Vec<f32>, Status> {
    let field = "actions[1] (action)";
    let Some(Data::Floats(f)) = &t.payload else {
        return Err(input(
            field,
            format!("{field}: expected float32, got {}", dtype_name(t)),
        ));
    };
    let v = &f.array;
    let dim_ok =
        matches!(t.shape.as_slice(), [d] if *d == ad as i32 || (*d == -1 && v.len() == ad));
    if !dim_ok {
        return Err(input(
            field,
            format!("{field}: expected shape [{ad}], got {:?}", t.shape),
        ));
    }
    let a = match v.len() {
        n if n == ad => v.clone(),
        1 => vec![v[0]; ad],
        n => {
            return Err(input(
                field,
                format!("{field}: expected {ad} values (or one to broadcast), got {n}"),
            ));
        }
    };
    if let Some((k, x)) = a
        .iter()
        .enumerate()
        .find(|(_, x)| !(x.is_finite() && (-1.0..=1.0).contains(*x)))
    {
        return Err(input(
            field,
            format!("{field}: component {k} is {x}, outside [-1, 1]"),
        ));
    }
    Ok(a)
}

/// What one connection holds: the world it joined, if any.
struct Connection {
    server: DmEnvServer,
    joined: Option<(String, SharedWorld)>,
}

impl DmEnvServer {
    /// A server with `limits` (at most `max_sessions` worlds).
    pub fn new(limits: Limits) -> Self {
        Self {
            worlds: Arc::new(Mutex::new(HashMap::new())),
            limits,
            counter: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Worlds that exist.
    pub fn world_count(&self) -> usize {
        lock(&self.worlds).len()
    }

    /// Destroys worlds no connection has joined and none has used for longer than the idle
    /// limit; returns how many.
    pub fn reap_idle(&self) -> usize {
        let timeout = self.limits.idle_timeout;
        let mut map = lock(&self.worlds);
        let before = map.len();
        map.retain(|_, w| match w.try_lock() {
            Ok(g) => g.joined || g.last_used.elapsed() < timeout,
            Err(_) => true,
        });
        before - map.len()
    }

    fn world(&self, name: &str) -> Result<SharedWorld, Status> {
        lock(&self.worlds).get(name).cloned().ok_or_else(|| {
            let mut d = tonic_types::ErrorDetails::new();
            d.set_resource_info("world", name, "", "no such world");
            <Status as tonic_types::StatusExt>::with_error_details(
                Code::NotFound,
                format!("world_name: no world {name:?}"),
                d,
            )
        })
    }

    /// The tonic service with the message-size limits applied.
    pub fn into_service(self) -> EnvironmentServer<Self> {
        let max = self.limits.max_message_bytes;
        EnvironmentServer::new(self)
            .max_decoding_message_size(max)
            .max_encoding_message_size(max)
    }
}

impl Connection {
    async fn handle(&mut self, req: EnvironmentRequest) -> Result<Resp, Status> {
        match req.payload {
            None => Err(input(
                "payload",
                "payload: the request carries no message".into(),
            )),
            Some(Req::Extension(_)) => Err(Status::unimplemented(
                "extension: this server supports no extensions",
            )),
            Some(Req::CreateWorld(r)) => self.create_world(r).await,
            Some(Req::JoinWorld(r)) => self.join_world(r),
            Some(Req::LeaveWorld(_)) => {
                self.leave();
                Ok(Resp::LeaveWorld(pb::LeaveWorldResponse {}))
            }
            Some(Req::DestroyWorld(r)) => self.destroy_world(&r.world_name),
            Some(Req::Reset(r)) => {
                let seed = reset_seed(&r.settings)?;
                let Some((_, w)) = &self.joined else {
                    return Err(failed_precondition(
                        "reset",
                        "reset: not joined to a world (JoinWorld first)".into(),
                    ));
                };
                let mut g = lock(w);
                g.phase = Phase::Idle;
                g.interrupt = false;
                if seed.is_some() {
                    g.next_seed = seed;
                }
                Ok(Resp::Reset(pb::ResetResponse {
                    specs: Some(specs_of(&g.batch)),
                }))
            }
            Some(Req::ResetWorld(r)) => {
                let seed = reset_seed(&r.settings)?;
                let w = self.server.world(&r.world_name)?;
                let mine = self
                    .joined
                    .as_ref()
                    .is_some_and(|(n, _)| *n == r.world_name);
                let mut g = lock(&w);
                if g.joined && !mine && g.phase == Phase::Running {
                    g.interrupt = true;
                } else {
                    g.phase = Phase::Idle;
                    g.interrupt = false;
                }
                if seed.is_some() {
                    g.next_seed = seed;
                }
                g.last_used = Instant::now();
                Ok(Resp::ResetWorld(pb::ResetWorldResponse {}))
            }
            Some(Req::Step(r)) => {
                let Some((_, w)) = &self.joined else {
                    return Err(failed_precondition(
                        "step",
                        "step: not joined to a world (JoinWorld first)".into(),
                    ));
                };
                let w = w.clone();
                blocking(move || step_world(&w, &r)).await
            }
        }
    }

    async fn create_world(&mut self, r: pb::CreateWorldRequest) -> Result<Resp, Status> {
        let (cfg, seed) = world_config(&r.settings)?;
        let max = self.server.limits.max_sessions;
        if self.server.world_count() >= max {
            return Err(Status::resource_exhausted(format!(
                "worlds: the limit of {max} is reached"
            )));
        }
        let batch = blocking(move || {
            Batch::new(cfg, 1, seed, AutoReset::Disabled, None).map_err(status_of)
        })
        .await?;
        let k = self.server.counter.fetch_add(1, Ordering::Relaxed);
        let name = format!("{}-{k}", batch.spec().task.id());
        let world = World {
            batch,
            joined: false,
            phase: Phase::Idle,
            next_seed: Some(seed),
            interrupt: false,
            last_used: Instant::now(),
        };
        let mut map = lock(&self.server.worlds);
        if map.len() >= max {
            return Err(Status::resource_exhausted(format!(
                "worlds: the limit of {max} is reached"
            )));
        }
        map.insert(name.clone(), Arc::new(Mutex::new(world)));
        tracing::info!(world = %name, "dm_env_rpc world created");
        Ok(Resp::CreateWorld(pb::CreateWorldResponse {
            world_name: name,
        }))
    }

    fn join_world(&mut self, r: pb::JoinWorldRequest) -> Result<Resp, Status> {
        if let Some((n, _)) = &self.joined {
            return Err(failed_precondition(
                "join_world",
                format!(
                    "join_world: this connection is already joined to {n:?} (LeaveWorld first)"
                ),
            ));
        }
        if let Some(name) = r.settings.keys().next() {
            return Err(unknown_setting(name, &[]));
        }
        let w = self.server.world(&r.world_name)?;
        let specs = {
            let mut g = lock(&w);
            if g.joined {
                return Err(failed_precondition(
                    "world_name",
                    format!(
                        "world_name: {:?} already has its one agent joined",
                        r.world_name
                    ),
                ));
            }
            g.joined = true;
            g.phase = Phase::Idle;
            g.interrupt = false;
            g.last_used = Instant::now();
            specs_of(&g.batch)
        };
        self.joined = Some((r.world_name, w));
        Ok(Resp::JoinWorld(pb::JoinWorldResponse {
            specs: Some(specs),
        }))
    }

    fn leave(&mut self) {
        if let Some((_, w)) = self.joined.take() {
            let mut g = lock(&w);
            g.joined = false;
            g.phase = Phase::Idle;
            g.interrupt = false;
            g.last_used = Instant::now();
        }
    }

    fn destroy_world(&mut self, name: &str) -> Result<Resp, Status> {
        let w = self.server.world(name)?;
        if lock(&w).joined {
            return Err(failed_precondition(
                "world_name",
                format!("world_name: {name:?} has an agent joined (LeaveWorld first)"),
            ));
        }
        lock(&self.server.worlds).remove(name);
        tracing::info!(world = %name, "dm_env_rpc world destroyed");
        Ok(Resp::DestroyWorld(pb::DestroyWorldResponse {}))
    }
}

/// One `Step` on a joined world.
fn step_world(w: &SharedWorld, r: &pb::StepRequest) -> Result<Resp, Status> {
    let sources = observation_sources();
    let mut requested: Vec<u64> = Vec::with_capacity(r.requested_observations.len());
    for uid in &r.requested_observations {
        if *uid == 0 || *uid as usize > sources.len() {
            return Err(input(
                "requested_observations",
                format!(
                    "requested_observations: no observation with uid {uid} (uids are 1..={})",
                    sources.len()
                ),
            ));
        }
        if !requested.contains(uid) {
            requested.push(*uid);
        }
    }
    let mut g = lock(w);
    g.last_used = Instant::now();
    let state = if g.phase == Phase::Idle {
        // A sequence begins; the actions are ignored, as the protocol says.
        let seed = g.next_seed.take();
        g.batch.reset(seed).map_err(status_of)?;
        g.phase = Phase::Running;
        State::Running
    } else if g.interrupt {
        g.interrupt = false;
        g.phase = Phase::Idle;
        State::Interrupted
    } else {
        let ad = g.batch.spec().act_dim;
        let mut action = vec![0.0; ad];
        for (uid, t) in &r.actions {
            if *uid != ACTION_UID {
                return Err(input(
                    "actions",
                    format!(
                        "actions: no action with uid {uid} (the one action, `action`, is uid {ACTION_UID})"
                    ),
                ));
            }
            action = decode_action(t, ad)?;
        }
        g.batch.step(&action).map_err(status_of)?;
        if g.batch.terminated()[0] {
            g.phase = Phase::Idle;
            State::Terminated
        } else if g.batch.truncated()[0] {
            g.phase = Phase::Idle;
            State::Interrupted
        } else {
            State::Running
        }
    };
    let observations = requested
        .into_iter()
        .map(|uid| (uid, observation(sources[uid as usize - 1].1, &g.batch)))
        .collect();
    Ok(Resp::Step(pb::StepResponse {
        state: state as i32,
        observations,
    }))
}

type ProcessStream =
    Pin<Box<dyn Stream<Item = Result<EnvironmentResponse, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl Environment for DmEnvServer {
    type ProcessStream = ProcessStream;

    async fn process(
        &self,
        req: Request<Streaming<EnvironmentRequest>>,
    ) -> Result<Response<ProcessStream>, Status> {
        let mut inbound = req.into_inner();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let mut conn = Connection {
            server: self.clone(),
            joined: None,
        };
        tokio::spawn(async move {
            // Requests are handled one after the other, so pipelined requests are answered in
            // the order they came.
            while let Some(msg) = inbound.next().await {
                let Ok(req) = msg else { break };
                let payload = match conn.handle(req).await {
                    Ok(p) => p,
                    Err(s) => Resp::Error(rpc_status(&s)),
                };
                let resp = EnvironmentResponse {
                    payload: Some(payload),
                };
                if tx.send(Ok(resp)).await.is_err() {
                    break;
                }
            }
            conn.leave();
        });
        let out = tokio_stream::wrappers::ReceiverStream::new(rx);
        Ok(Response::new(Box::pin(out) as ProcessStream))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn action(shape: Vec<i32>, v: Vec<f32>) -> Tensor {
        Tensor {
            payload: Some(Data::Floats(pb::tensor::FloatArray { array: v })),
            shape,
        }
    }

    #[test]
    fn actions_are_checked_as_the_protocol_asks() {
        assert_eq!(
            decode_action(&action(vec![2], vec![0.5, -1.0]), 2).ok(),
            Some(vec![0.5, -1.0])
        );
        assert_eq!(
            decode_action(&action(vec![-1], vec![0.5, 1.0]), 2).ok(),
            Some(vec![0.5, 1.0])
        );
        assert_eq!(
            decode_action(&action(vec![2], vec![0.25]), 2).ok(),
            Some(vec![0.25, 0.25])
        );
        for bad in [
            action(vec![2, 1], vec![0.0, 0.0]),
            action(vec![], vec![0.0]),
            action(vec![3], vec![0.0, 0.0]),
            action(vec![-1], vec![0.0]),
            action(vec![2], vec![0.0, 1.5]),
            action(vec![2], vec![f32::NAN, 0.0]),
            action(vec![2], vec![f32::MIN, 0.0]),
            Tensor {
                payload: Some(Data::Doubles(pb::tensor::DoubleArray {
                    array: vec![0.0, 0.0],
                })),
                shape: vec![2],
            },
        ] {
            assert!(decode_action(&bad, 2).is_err(), "{bad:?} was accepted");
        }
    }

    #[test]
    fn errors_keep_their_details() {
        let s = input("actions", "actions: bad".into());
        let r = rpc_status(&s);
        assert_eq!(r.code, Code::InvalidArgument as i32);
        assert_eq!(r.message, "actions: bad");
        let urls: Vec<&str> = r.details.iter().map(|a| a.type_url.as_str()).collect();
        assert!(
            urls.iter().any(|u| u.ends_with("google.rpc.BadRequest")),
            "{urls:?}"
        );
        assert!(
            urls.iter().any(|u| u.ends_with("google.rpc.ErrorInfo")),
            "{urls:?}"
        );
    }

    #[test]
    fn observation_uids_name_each_output_once() {
        let names: Vec<&str> = observation_sources().iter().map(|(n, _)| *n).collect();
        assert_eq!(&names[..3], ["observation", "reward", "discount"]);
        let mut sorted = names.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len(), "{names:?}");
        assert!(names.contains(&"reference_action") && names.contains(&"success"));
    }
}
