//! `EnvService.AsyncStep`: EnvPool-style asynchronous stepping over one stream (the proto's
//! `AsyncRequest`). The stream owns an [`AsyncBatch`]: a reader task applies `reset` and
//! `send` requests as they arrive (the batch's worker threads step each env at once), and a
//! blocking receiver returns a `batch` response whenever `batch_size` envs have finished. The
//! batch lives as long as the stream; an error ends the stream with its status.

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use quadmanip_core::asynchronous::AsyncBatch;
use quadmanip_core::batch::AutoReset;
use quadmanip_core::env::EnvConfig;
use tokio::sync::mpsc::Sender;
use tokio_stream::{Stream, StreamExt};
use tonic::{Status, Streaming};

use crate::pb::async_request::Request as Req;
use crate::pb::{AsyncCreate, AsyncRequest, AsyncResponse};
use crate::{
    EnvServer, ErrorKind, blocking, decode_f32, invalid, response_of, spec_message, status_of,
};

/// The response stream of `AsyncStep`.
pub type AsyncStream = Pin<Box<dyn Stream<Item = Result<AsyncResponse, Status>> + Send + 'static>>;

/// Builds the batch of a `create` request within the server's limits.
async fn create(server: &EnvServer, c: AsyncCreate) -> Result<Arc<AsyncBatch>, Status> {
    let r = c.session.ok_or_else(|| {
        invalid(
            ErrorKind::InvalidConfig,
            "create.session",
            "create.session: missing",
        )
    })?;
    let crate::Requested {
        task,
        mode,
        autoreset,
        num_envs: n,
        overrides: ov,
    } = server.requested(&r)?;
    if autoreset != AutoReset::NextStep {
        return Err(invalid(
            ErrorKind::InvalidConfig,
            "create.session.autoreset",
            format!(
                "create.session.autoreset: asynchronous envs reset on the next step; got {:?}",
                r.autoreset
            ),
        ));
    }
    let bs = if c.batch_size == 0 {
        n
    } else {
        c.batch_size as usize
    };
    let threads = if c.threads == 0 {
        std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
    } else {
        c.threads as usize
    };
    let seed = r.seed;
    blocking(move || {
        let cfg = EnvConfig::with_overrides(task, mode, &ov).map_err(status_of)?;
        AsyncBatch::new(cfg, n, bs, seed, threads.min(64))
            .map(Arc::new)
            .map_err(status_of)
    })
    .await
}

/// Applies one `reset` or `send`.
fn apply(b: &AsyncBatch, req: Option<Req>) -> Result<(), Status> {
    match req {
        Some(Req::Reset(r)) => b.async_reset(r.seed).map_err(status_of),
        Some(Req::Send(s)) => {
            let ids: Vec<usize> = s.env_ids.iter().map(|i| *i as usize).collect();
            let a = decode_f32(
                s.actions.as_ref(),
                "send.actions",
                &[ids.len(), b.spec().act_dim],
            )?;
            b.send(&ids, &a).map_err(status_of)
        }
        Some(Req::Create(_)) => Err(invalid(
            ErrorKind::InvalidInput,
            "create",
            "create: the stream already has its batch",
        )),
        None => Err(invalid(
            ErrorKind::InvalidInput,
            "request",
            "request: empty message",
        )),
    }
}

/// Returns a batch response whenever one is ready, until no more can come.
fn receive(b: &AsyncBatch, tx: &Sender<Result<AsyncResponse, Status>>) {
    loop {
        let out = match b.next_batch() {
            Ok(Some(r)) => Ok(AsyncResponse {
                spec: None,
                batch: Some(response_of(r.env_ids.len(), b.spec(), r.columns)),
                env_ids: r.env_ids.iter().map(|i| *i as u32).collect(),
            }),
            Ok(None) => return,
            Err(e) => Err(status_of(e)),
        };
        let failed = out.is_err();
        if tx.blocking_send(out).is_err() || failed {
            return;
        }
    }
}

/// Serves one `AsyncStep` stream (module docs).
pub(crate) fn serve_stream(server: EnvServer, mut inbound: Streaming<AsyncRequest>) -> AsyncStream {
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    tokio::spawn(async move {
        let first = match inbound.next().await {
            Some(Ok(AsyncRequest {
                request: Some(Req::Create(c)),
            })) => c,
            Some(Ok(_)) => {
                let _ = tx
                    .send(Err(invalid(
                        ErrorKind::InvalidInput,
                        "create",
                        "create: the first message of AsyncStep must be `create`",
                    )))
                    .await;
                return;
            }
            _ => return,
        };
        if let Err(e) = server.check_room() {
            let _ = tx.send(Err(e)).await;
            return;
        }
        let batch = match create(&server, first).await {
            Ok(b) => b,
            Err(e) => {
                let _ = tx.send(Err(e)).await;
                return;
            }
        };
        server.streams.fetch_add(1, Ordering::Relaxed);
        let spec = spec_message(
            "",
            batch.spec(),
            batch.config(),
            batch.len(),
            AutoReset::NextStep,
        );
        if tx
            .send(Ok(AsyncResponse {
                spec: Some(spec),
                batch: None,
                env_ids: Vec::new(),
            }))
            .await
            .is_ok()
        {
            let (b, t) = (batch.clone(), tx.clone());
            let receiver = tokio::task::spawn_blocking(move || receive(&b, &t));
            while let Some(Ok(msg)) = inbound.next().await {
                if let Err(e) = apply(&batch, msg.request) {
                    let _ = tx.send(Err(e)).await;
                    break;
                }
            }
            batch.close_inputs();
            let _ = receiver.await;
        }
        server.streams.fetch_sub(1, Ordering::Relaxed);
        tracing::info!("async stream ended");
    });
    Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx))
}
