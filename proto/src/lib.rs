//! The quadmanip gRPC service (`quadmanip.v1.EnvService`, tonic + prost): sessions, each a
//! [`Batch`] of environments, with unary and bidirectional-streaming steps, reference
//! actions, render, limits, optional token auth, health and reflection.
//!
//! Thin by design: requests are decoded and validated here, the work is delegated to
//! `quadmanip-core` on tokio's blocking pool (the batch itself steps on rayon), so the async
//! workers never run physics.
//!
//! Status codes: malformed or wrong-shape request → `INVALID_ARGUMENT` naming the field;
//! unknown session → `NOT_FOUND`; over a limit → `RESOURCE_EXHAUSTED`; missing or wrong
//! token → `UNAUTHENTICATED`. No request can crash the server: handlers return statuses and
//! a panic inside a blocking task becomes `INTERNAL` for that call only.

use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use quadmanip_core::Error;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig, EnvSpec};
use quadmanip_core::output::{STEP_COLUMNS, StepColumn, Values};
use quadmanip_core::task::TaskKind;
use subtle::ConstantTimeEq;
use tokio_stream::{Stream, StreamExt};
use tonic::Code;
use tonic::{Request, Response, Status, Streaming};
use tonic_types::{ErrorDetails, StatusExt};

/// Generated protocol types and the encoded file descriptor set (for reflection).
#[allow(missing_docs, clippy::all, clippy::pedantic, clippy::unwrap_used)]
pub mod pb {
    tonic::include_proto!("quadmanip.v1");
    /// Encoded descriptors of `quadmanip/v1/env.proto`.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("quadmanip_v1_descriptor");
}

mod asynchronous;
pub mod dm_env_rpc;

use pb::env_service_server::{EnvService, EnvServiceServer};
use pb::{
    CreateSessionRequest, Empty, RenderRequest, ResetRequest, ResetResponse, SessionRef, Space,
    Spec, StepRequest, StepResponse, Tensor,
};

/// Server limits.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Most sessions at once.
    pub max_sessions: usize,
    /// Most envs in one session.
    pub max_envs_per_session: usize,
    /// Largest encoded or decoded message (bytes).
    pub max_message_bytes: usize,
    /// Sessions unused for this long are closed.
    pub idle_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_sessions: 64,
            max_envs_per_session: 4096,
            max_message_bytes: 64 << 20,
            idle_timeout: Duration::from_secs(600),
        }
    }
}

// Tensors travel as little-endian bytes, copied as they are in memory.
#[cfg(not(target_endian = "little"))]
compile_error!("quadmanip-server assumes a little-endian machine (its tensors are little-endian)");

/// The error domain of the details every status carries.
pub const ERROR_DOMAIN: &str = "quadmanip.v1";

/// What kind of error a status is, as its `google.rpc.ErrorInfo.reason`: clients tell errors
/// apart by this, never by the message text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A configuration value (or a session's construction argument) is wrong.
    InvalidConfig,
    /// A call's argument (an action tensor, a seed, an index, …) is wrong.
    InvalidInput,
    /// The requested pose cannot be reached.
    Unreachable,
    /// The simulation diverged.
    Diverged,
}

impl ErrorKind {
    /// The `ErrorInfo.reason` string.
    pub fn reason(self) -> &'static str {
        match self {
            ErrorKind::InvalidConfig => "INVALID_CONFIG",
            ErrorKind::InvalidInput => "INVALID_INPUT",
            ErrorKind::Unreachable => "UNREACHABLE",
            ErrorKind::Diverged => "DIVERGED",
        }
    }
}

/// An `INVALID_ARGUMENT` status whose details name the offending `field`
/// (`google.rpc.BadRequest`) and the kind of error (`google.rpc.ErrorInfo`).
pub fn invalid(kind: ErrorKind, field: &str, message: impl Into<String>) -> Status {
    let message = message.into();
    let mut d = ErrorDetails::new();
    d.set_error_info(kind.reason(), ERROR_DOMAIN, HashMap::new());
    d.add_bad_request_violation(field, message.clone());
    Status::with_error_details(Code::InvalidArgument, message, d)
}

/// Core error → gRPC status, with typed details.
pub fn status_of(e: Error) -> Status {
    let msg = e.to_string();
    match &e {
        Error::InvalidConfig { field, .. } => invalid(ErrorKind::InvalidConfig, field, msg),
        Error::Parse(_) => invalid(ErrorKind::InvalidConfig, "config_json", msg),
        Error::InvalidInput { name, .. } => invalid(ErrorKind::InvalidInput, name, msg),
        Error::Unreachable(_) => invalid(ErrorKind::Unreachable, "pose", msg),
        Error::Diverged(_) => Status::with_error_details(
            Code::Internal,
            msg,
            ErrorDetails::with_error_info(
                ErrorKind::Diverged.reason(),
                ERROR_DOMAIN,
                HashMap::new(),
            ),
        ),
        Error::Io { .. } => Status::internal(msg),
    }
}

struct Session {
    batch: Batch,
    last_used: Instant,
}

type Shared = Arc<Mutex<Session>>;

/// The service state: open sessions and limits.
#[derive(Clone)]
pub struct EnvServer {
    sessions: Arc<Mutex<HashMap<String, Shared>>>,
    limits: Limits,
    counter: Arc<AtomicU64>,
    salt: u64,
    /// Open `AsyncStep` streams (each holds a batch; counted with the sessions).
    streams: Arc<AtomicUsize>,
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding the lock cannot leave a session half-stepped in a way that
    // matters more than failing the call; keep serving.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn bytes_f32(v: &[f32]) -> Vec<u8> {
    bytemuck::cast_slice(v).to_vec()
}

fn tensor_f32(shape: &[usize], v: &[f32]) -> Tensor {
    Tensor {
        dtype: "float32".into(),
        shape: shape.iter().map(|s| *s as u64).collect(),
        data: bytes_f32(v),
    }
}

/// Decodes a float32 tensor of exactly `shape`; errors name `field`.
pub fn decode_f32(t: Option<&Tensor>, field: &str, shape: &[usize]) -> Result<Vec<f32>, Status> {
    let t =
        t.ok_or_else(|| invalid(ErrorKind::InvalidInput, field, format!("{field}: missing")))?;
    if t.dtype != "float32" {
        return Err(invalid(
            ErrorKind::InvalidInput,
            &format!("{field}.dtype"),
            format!("{field}.dtype: expected float32, got {:?}", t.dtype),
        ));
    }
    let want: Vec<u64> = shape.iter().map(|s| *s as u64).collect();
    if t.shape != want {
        return Err(invalid(
            ErrorKind::InvalidInput,
            &format!("{field}.shape"),
            format!("{field}.shape: expected {want:?}, got {:?}", t.shape),
        ));
    }
    let n: usize = shape.iter().product();
    if t.data.len() != 4 * n {
        return Err(invalid(
            ErrorKind::InvalidInput,
            &format!("{field}.data"),
            format!(
                "{field}.data: expected {} bytes for shape {want:?}, got {}",
                4 * n,
                t.data.len()
            ),
        ));
    }
    Ok(bytemuck::pod_collect_to_vec(&t.data))
}

fn spec_of(id: &str, b: &Batch) -> Spec {
    spec_message(id, b.spec(), b.config(), b.len(), b.autoreset())
}

/// The `Spec` message of `n` envs of `s` and `config`.
fn spec_message(id: &str, s: &EnvSpec, config: &EnvConfig, n: usize, autoreset: AutoReset) -> Spec {
    Spec {
        session_id: id.into(),
        task: s.task.id().into(),
        action_mode: s.action_mode.name().into(),
        num_envs: n as u32,
        autoreset: autoreset.name().into(),
        observation: Some(Space {
            dtype: "float32".into(),
            shape: vec![s.obs_dim as u64],
            low: s.obs_low.clone(),
            high: s.obs_high.clone(),
        }),
        action: Some(Space {
            dtype: "float32".into(),
            shape: vec![s.act_dim as u64],
            low: vec![-1.0; s.act_dim],
            high: vec![1.0; s.act_dim],
        }),
        obs_names: s.obs_names.clone(),
        action_names: s.action_names.clone(),
        reward_terms: s.reward_terms.clone(),
        control_dt: s.control_dt,
        max_steps: s.max_steps,
        config_json: serde_json::to_string(config).unwrap_or_default(),
    }
}

/// Column values as a tensor of `shape` (little-endian bytes, the column's dtype).
fn tensor_of(c: &StepColumn, shape: &[usize], values: Values<'_>) -> Tensor {
    // The wire is little-endian, as the machines this serves on.
    let data: Vec<u8> = match values {
        Values::F32(v) => bytemuck::cast_slice(&v).to_vec(),
        Values::F64(v) => bytemuck::cast_slice(&v).to_vec(),
        Values::Bool(v) => v.iter().map(|x| u8::from(*x)).collect(),
        Values::I8(v) => bytemuck::cast_slice(&v).to_vec(),
    };
    Tensor {
        dtype: c.dtype.name().into(),
        shape: shape.iter().map(|s| *s as u64).collect(),
        data,
    }
}

/// Every column of `columns` (rows of `n` envs of `spec`), each in the field of its name.
pub fn response_of<'a>(
    n: usize,
    spec: &EnvSpec,
    columns: impl IntoIterator<Item = (&'a StepColumn, Values<'a>)>,
) -> StepResponse {
    let mut r = StepResponse::default();
    for (c, v) in columns {
        if let Some(f) = response_field(&mut r, c.name) {
            *f = Some(tensor_of(c, &c.shape(n, spec), v));
        }
    }
    r
}

/// Everything of the last step of `b`, as a response: every column of [`STEP_COLUMNS`] in
/// the field of its name.
pub fn step_response(b: &Batch) -> StepResponse {
    response_of(
        b.len(),
        b.spec(),
        STEP_COLUMNS.iter().map(|c| (c, c.values(b))),
    )
}

/// The response field that carries the column `name`.
fn response_field<'a>(r: &'a mut StepResponse, name: &str) -> Option<&'a mut Option<Tensor>> {
    Some(match name {
        "obs" => &mut r.obs,
        "rewards" => &mut r.rewards,
        "terminated" => &mut r.terminated,
        "truncated" => &mut r.truncated,
        "final_obs" => &mut r.final_obs,
        "has_final" => &mut r.has_final,
        "was_reset" => &mut r.was_reset,
        "reward_terms" => &mut r.reward_terms,
        "termination_codes" => &mut r.termination_codes,
        "success" => &mut r.success,
        "pos_err" => &mut r.pos_err,
        "ori_err" => &mut r.ori_err,
        "episode_stats" => &mut r.episode_stats,
        "reference_action" => &mut r.reference_action,
        _ => return None,
    })
}

#[cfg(test)]
mod output_tests {
    use super::*;

    #[test]
    fn the_response_carries_every_step_column() {
        let mut r = StepResponse::default();
        let missing: Vec<&str> = STEP_COLUMNS
            .iter()
            .map(|c| c.name)
            .filter(|n| response_field(&mut r, n).is_none())
            .collect();
        assert!(missing.is_empty(), "the protocol lacks {missing:?}");
    }
}

pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, Status> + Send + 'static,
) -> Result<T, Status> {
    match tokio::task::spawn_blocking(f).await {
        Ok(r) => r,
        Err(e) => Err(Status::internal(format!("worker failed: {e}"))),
    }
}

fn step_session(sess: &Shared, req: &StepRequest) -> Result<StepResponse, Status> {
    let mut s = lock(sess);
    let (n, ad) = (s.batch.len(), s.batch.spec().act_dim);
    let actions = decode_f32(req.actions.as_ref(), "actions", &[n, ad])?;
    s.batch.step(&actions).map_err(status_of)?;
    s.last_used = Instant::now();
    Ok(step_response(&s.batch))
}

impl EnvServer {
    /// A server with `limits`.
    pub fn new(limits: Limits) -> Self {
        let salt = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self {
            sessions: Arc::new(Mutex::new(HashMap::new())),
            limits,
            counter: Arc::new(AtomicU64::new(0)),
            salt,
            streams: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// Open sessions.
    pub fn session_count(&self) -> usize {
        lock(&self.sessions).len()
    }

    fn get(&self, id: &str) -> Result<Shared, Status> {
        lock(&self.sessions)
            .get(id)
            .cloned()
            .ok_or_else(|| Status::not_found(format!("session_id: no session {id:?}")))
    }

    fn remove(&self, id: &str) -> bool {
        lock(&self.sessions).remove(id).is_some()
    }

    /// Closes sessions idle for longer than the limit; returns how many.
    pub fn reap_idle(&self) -> usize {
        let timeout = self.limits.idle_timeout;
        let mut map = lock(&self.sessions);
        let before = map.len();
        map.retain(|_, s| match s.try_lock() {
            Ok(g) => g.last_used.elapsed() < timeout,
            Err(_) => true, // in use
        });
        before - map.len()
    }

    /// What `r` asks for, checked (names, the per-session env limit, the overrides' JSON).
    fn requested(&self, r: &CreateSessionRequest) -> Result<Requested, Status> {
        let task: TaskKind = r.task.parse().map_err(status_of)?;
        let mode: ActionMode = if r.action_mode.is_empty() {
            Ok(ActionMode::Dob)
        } else {
            r.action_mode.parse()
        }
        .map_err(status_of)?;
        let autoreset: AutoReset = if r.autoreset.is_empty() {
            Ok(AutoReset::NextStep)
        } else {
            r.autoreset.parse()
        }
        .map_err(status_of)?;
        let n = r.num_envs as usize;
        if n == 0 {
            return Err(invalid(
                ErrorKind::InvalidConfig,
                "num_envs",
                "num_envs: must be at least 1",
            ));
        }
        if n > self.limits.max_envs_per_session {
            return Err(Status::resource_exhausted(format!(
                "num_envs: {n} is above the limit of {} per session",
                self.limits.max_envs_per_session
            )));
        }
        let overrides: serde_json::Value = if r.config_json.trim().is_empty() {
            serde_json::json!({})
        } else {
            serde_json::from_str(&r.config_json).map_err(|e| {
                invalid(
                    ErrorKind::InvalidConfig,
                    "config_json",
                    format!("config_json: not JSON: {e}"),
                )
            })?
        };
        Ok(Requested {
            task,
            mode,
            autoreset,
            num_envs: n,
            overrides,
        })
    }

    /// `RESOURCE_EXHAUSTED` when the sessions (and async streams) are at the limit.
    fn check_room(&self) -> Result<(), Status> {
        let max = self.limits.max_sessions;
        if self.session_count() + self.streams.load(Ordering::Relaxed) >= max {
            return Err(Status::resource_exhausted(format!(
                "sessions: the limit of {max} is reached"
            )));
        }
        Ok(())
    }

    /// The tonic service with the message-size limits applied.
    pub fn into_service(self) -> EnvServiceServer<Self> {
        let max = self.limits.max_message_bytes;
        EnvServiceServer::new(self)
            .max_decoding_message_size(max)
            .max_encoding_message_size(max)
    }
}

/// A checked `CreateSessionRequest`.
struct Requested {
    task: TaskKind,
    mode: ActionMode,
    autoreset: AutoReset,
    num_envs: usize,
    overrides: serde_json::Value,
}

type StepStream = Pin<Box<dyn Stream<Item = Result<StepResponse, Status>> + Send + 'static>>;

#[tonic::async_trait]
impl EnvService for EnvServer {
    async fn create_session(
        &self,
        req: Request<CreateSessionRequest>,
    ) -> Result<Response<Spec>, Status> {
        let r = req.into_inner();
        let Requested {
            task,
            mode,
            autoreset: ar,
            num_envs: n,
            overrides: ov,
        } = self.requested(&r)?;
        self.check_room()?;
        let seed = r.seed;
        let batch = blocking(move || {
            let cfg = EnvConfig::with_overrides(task, mode, &ov).map_err(status_of)?;
            Batch::new(cfg, n, seed, ar, None).map_err(status_of)
        })
        .await?;
        let k = self.counter.fetch_add(1, Ordering::Relaxed);
        let id = format!(
            "s{k}-{:08x}",
            (self.salt ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15)) as u32
        );
        let spec = spec_of(&id, &batch);
        self.check_room()?;
        lock(&self.sessions).insert(
            id.clone(),
            Arc::new(Mutex::new(Session {
                batch,
                last_used: Instant::now(),
            })),
        );
        tracing::info!(session = %id, task = %task, mode = %mode, num_envs = n, "session created");
        Ok(Response::new(spec))
    }

    async fn get_spec(&self, req: Request<SessionRef>) -> Result<Response<Spec>, Status> {
        let id = req.into_inner().session_id;
        let s = self.get(&id)?;
        let spec = spec_of(&id, &lock(&s).batch);
        Ok(Response::new(spec))
    }

    async fn reset(&self, req: Request<ResetRequest>) -> Result<Response<ResetResponse>, Status> {
        let r = req.into_inner();
        let sess = self.get(&r.session_id)?;
        let out = blocking(move || {
            let mut s = lock(&sess);
            let n = s.batch.len();
            let mask = if r.mask.is_empty() {
                vec![true; n]
            } else if r.mask.len() == n {
                r.mask.clone()
            } else {
                return Err(invalid(
                    ErrorKind::InvalidInput,
                    "mask",
                    format!("mask: expected {n} values, got {}", r.mask.len()),
                ));
            };
            s.batch.reset_masked(&mask, r.seed).map_err(status_of)?;
            s.last_used = Instant::now();
            let (od, ad) = (s.batch.spec().obs_dim, s.batch.spec().act_dim);
            Ok(ResetResponse {
                obs: Some(tensor_f32(&[n, od], s.batch.observations())),
                reference_action: Some(tensor_f32(&[n, ad], s.batch.reference_actions())),
            })
        })
        .await?;
        Ok(Response::new(out))
    }

    async fn step(&self, req: Request<StepRequest>) -> Result<Response<StepResponse>, Status> {
        let r = req.into_inner();
        let sess = self.get(&r.session_id)?;
        let out = blocking(move || step_session(&sess, &r)).await?;
        Ok(Response::new(out))
    }

    type StreamStepStream = StepStream;

    async fn stream_step(
        &self,
        req: Request<Streaming<StepRequest>>,
    ) -> Result<Response<StepStream>, Status> {
        let mut inbound = req.into_inner();
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        let server = self.clone();
        tokio::spawn(async move {
            let mut used: Vec<String> = Vec::new();
            while let Some(msg) = inbound.next().await {
                let r = match msg {
                    Ok(r) => r,
                    Err(_) => break, // the client went away
                };
                if !used.contains(&r.session_id) {
                    used.push(r.session_id.clone());
                }
                let result = match server.get(&r.session_id) {
                    Ok(sess) => blocking(move || step_session(&sess, &r)).await,
                    Err(e) => Err(e),
                };
                if tx.send(result).await.is_err() {
                    break;
                }
            }
            for id in used {
                if server.remove(&id) {
                    tracing::info!(session = %id, "session closed with its stream");
                }
            }
        });
        let out = tokio_stream::wrappers::ReceiverStream::new(rx);
        Ok(Response::new(Box::pin(out) as StepStream))
    }

    type AsyncStepStream = asynchronous::AsyncStream;

    async fn async_step(
        &self,
        req: Request<Streaming<pb::AsyncRequest>>,
    ) -> Result<Response<asynchronous::AsyncStream>, Status> {
        Ok(Response::new(asynchronous::serve_stream(
            self.clone(),
            req.into_inner(),
        )))
    }

    async fn reference_action(&self, req: Request<SessionRef>) -> Result<Response<Tensor>, Status> {
        let s = self.get(&req.into_inner().session_id)?;
        let g = lock(&s);
        let (n, ad) = (g.batch.len(), g.batch.spec().act_dim);
        Ok(Response::new(tensor_f32(
            &[n, ad],
            g.batch.reference_actions(),
        )))
    }

    async fn render(&self, req: Request<RenderRequest>) -> Result<Response<Tensor>, Status> {
        let r = req.into_inner();
        let sess = self.get(&r.session_id)?;
        let t = blocking(move || {
            let s = lock(&sess);
            let env = s.batch.env(r.index as usize).ok_or_else(|| {
                invalid(
                    ErrorKind::InvalidInput,
                    "index",
                    format!("index: no env {} in the session", r.index),
                )
            })?;
            let (w, h) = (
                if r.width == 0 { 480 } else { r.width },
                if r.height == 0 { 360 } else { r.height },
            );
            let f =
                quadmanip_core::render::render(env, w as usize, h as usize).map_err(status_of)?;
            Ok(Tensor {
                dtype: "uint8".into(),
                shape: vec![f.height as u64, f.width as u64, 3],
                data: f.data,
            })
        })
        .await?;
        Ok(Response::new(t))
    }

    async fn close_session(&self, req: Request<SessionRef>) -> Result<Response<Empty>, Status> {
        let id = req.into_inner().session_id;
        if self.remove(&id) {
            tracing::info!(session = %id, "session closed");
            Ok(Response::new(Empty {}))
        } else {
            Err(Status::not_found(format!("session_id: no session {id:?}")))
        }
    }

    async fn ping(&self, _req: Request<Empty>) -> Result<Response<Empty>, Status> {
        Ok(Response::new(Empty {}))
    }
}

/// Checks `authorization: Bearer <token>` when a token is configured.
pub fn token_interceptor(
    token: Option<Arc<String>>,
) -> impl FnMut(Request<()>) -> Result<Request<()>, Status> + Clone {
    move |req: Request<()>| {
        let Some(t) = &token else { return Ok(req) };
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok());
        match given {
            Some(v)
                if v.strip_prefix("Bearer ")
                    .is_some_and(|g| bool::from(g.as_bytes().ct_eq(t.as_bytes()))) =>
            {
                Ok(req)
            }
            Some(_) => Err(Status::unauthenticated("authorization: wrong token")),
            None => Err(Status::unauthenticated(
                "authorization: missing bearer token",
            )),
        }
    }
}

/// A PEM certificate chain and private key for TLS.
#[derive(Debug, Clone)]
pub struct TlsIdentity {
    /// Certificate chain (PEM).
    pub cert_pem: Vec<u8>,
    /// Private key (PEM).
    pub key_pem: Vec<u8>,
}

/// Serves on `listener` until `shutdown` resolves (in-flight calls finish first); with
/// `tls`, only TLS connections are accepted.
pub async fn serve(
    listener: tokio::net::TcpListener,
    limits: Limits,
    token: Option<String>,
    tls: Option<TlsIdentity>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let server = EnvServer::new(limits.clone());
    let dm_env = dm_env_rpc::DmEnvServer::new(limits.clone());
    let reaper = server.clone();
    let dm_reaper = dm_env.clone();
    let reap_every =
        (limits.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(5));
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(reap_every);
        loop {
            tick.tick().await;
            let n = reaper.reap_idle();
            if n > 0 {
                tracing::info!(closed = n, "idle sessions closed");
            }
            let n = dm_reaper.reap_idle();
            if n > 0 {
                tracing::info!(destroyed = n, "idle dm_env_rpc worlds destroyed");
            }
        }
    });
    let (reporter, health) = tonic_health::server::health_reporter();
    reporter.set_serving::<EnvServiceServer<EnvServer>>().await;
    reporter
        .set_serving::<dm_env_rpc::pb::environment_server::EnvironmentServer<dm_env_rpc::DmEnvServer>>()
        .await;
    // Reflection in both versions (grpcurl speaks v1, Python's grpcio-reflection v1alpha),
    // each listing every service served here: the env, health and both reflections.
    let described = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(dm_env_rpc::pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    let reflection = described()
        .register_encoded_file_descriptor_set(tonic_reflection::pb::v1alpha::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = described()
        .register_encoded_file_descriptor_set(tonic_reflection::pb::v1::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;
    let max = limits.max_message_bytes;
    let env = tonic::service::interceptor::InterceptedService::new(
        EnvServiceServer::new(server)
            .max_decoding_message_size(max)
            .max_encoding_message_size(max),
        token_interceptor(token.clone().map(Arc::new)),
    );
    let dm_env = tonic::service::interceptor::InterceptedService::new(
        dm_env.into_service(),
        token_interceptor(token.map(Arc::new)),
    );
    // No Nagle: small step responses would otherwise wait for delayed ACKs (~40 ms).
    let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener).map(|s| {
        s.and_then(|s| {
            s.set_nodelay(true)?;
            Ok(s)
        })
    });
    let mut builder = tonic::transport::Server::builder();
    if let Some(id) = tls {
        let identity = tonic::transport::Identity::from_pem(id.cert_pem, id.key_pem);
        builder =
            builder.tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))?;
    }
    builder
        .add_service(health)
        .add_service(reflection)
        .add_service(reflection_v1alpha)
        .add_service(env)
        .add_service(dm_env)
        .serve_with_incoming_shutdown(incoming, shutdown)
        .await?;
    Ok(())
}
