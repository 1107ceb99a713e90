//! A real server on a loopback port, driven by a raw tonic client: bitwise identity with the
//! in-process batch, every error code, streams, idle sessions, and fuzzed requests.

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use proptest::prelude::*;
use prost::Message;
use quadmanip_core::batch::{AutoReset, Batch};
use quadmanip_core::env::{ActionMode, EnvConfig};
use quadmanip_core::rng::Rng;
use quadmanip_core::task::TaskKind;
use quadmanip_server::pb::env_service_client::EnvServiceClient;
use quadmanip_server::pb::{
    CreateSessionRequest, Empty, ResetRequest, SessionRef, StepRequest, Tensor,
};
use quadmanip_server::{Limits, decode_f32, serve};
use tonic::Code;
use tonic::transport::Channel;

struct Running {
    addr: String,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    handle: tokio::task::JoinHandle<()>,
}

impl Running {
    async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let _ = tokio::time::timeout(Duration::from_secs(10), self.handle).await;
    }
}

async fn start(limits: Limits, token: Option<&str>) -> Running {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let token = token.map(str::to_string);
    let handle = tokio::spawn(async move {
        serve(listener, limits, token, None, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    Running {
        addr,
        stop: Some(tx),
        handle,
    }
}

async fn client(addr: &str) -> EnvServiceClient<Channel> {
    for _ in 0..50 {
        if let Ok(c) = EnvServiceClient::connect(addr.to_string()).await {
            return c;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("cannot connect to {addr}");
}

fn f32_tensor(shape: &[usize], v: &[f32]) -> Tensor {
    Tensor {
        dtype: "float32".into(),
        shape: shape.iter().map(|s| *s as u64).collect(),
        data: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn create(task: &str, mode: &str, n: u32, seed: u64, autoreset: &str) -> CreateSessionRequest {
    CreateSessionRequest {
        task: task.into(),
        action_mode: mode.into(),
        num_envs: n,
        seed,
        autoreset: autoreset.into(),
        config_json: String::new(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn remote_steps_are_bitwise_identical_to_in_process() {
    let srv = start(Limits::default(), None).await;
    let mut c = client(&srv.addr).await;
    let spec = c
        .create_session(create("PickPlace-v1", "motor", 4, 9, "same_step"))
        .await
        .unwrap()
        .into_inner();
    let id = spec.session_id.clone();
    assert_eq!(
        spec.obs_names.len() as u64,
        spec.observation.as_ref().unwrap().shape[0]
    );
    let r = c
        .reset(ResetRequest {
            session_id: id.clone(),
            seed: Some(9),
            mask: vec![],
        })
        .await
        .unwrap()
        .into_inner();
    let mut local = Batch::new(
        EnvConfig::new(TaskKind::PickPlace, ActionMode::Motor),
        4,
        9,
        AutoReset::SameStep,
        None,
    )
    .unwrap();
    local.reset(Some(9)).unwrap();
    let to_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    assert_eq!(r.obs.unwrap().data, to_bytes(local.observations()));
    let mut rng = Rng::new(3, 3);
    for k in 0..120 {
        let a: Vec<f32> = if k % 2 == 0 {
            local.reference_actions().to_vec()
        } else {
            (0..28).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect()
        };
        let resp = c
            .step(StepRequest {
                session_id: id.clone(),
                actions: Some(f32_tensor(&[4, 7], &a)),
            })
            .await
            .unwrap()
            .into_inner();
        local.step(&a).unwrap();
        assert_eq!(resp.obs.unwrap().data, to_bytes(local.observations()));
        let rew: Vec<u8> = local
            .rewards()
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        assert_eq!(resp.rewards.unwrap().data, rew);
        assert_eq!(
            resp.reference_action.unwrap().data,
            to_bytes(local.reference_actions())
        );
    }
    c.close_session(SessionRef { session_id: id })
        .await
        .unwrap();
    srv.stop().await;
}

/// The `ErrorInfo.reason` and the first `BadRequest` field of a status.
fn details(e: &tonic::Status) -> (String, String) {
    use tonic_types::StatusExt;
    let info = e.get_details_error_info().expect("ErrorInfo");
    assert_eq!(info.domain, quadmanip_server::ERROR_DOMAIN);
    let bad = e.get_details_bad_request().expect("BadRequest");
    (info.reason, bad.field_violations[0].field.clone())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_error_has_its_code_and_names_the_field() {
    let limits = Limits {
        max_sessions: 2,
        max_envs_per_session: 8,
        ..Limits::default()
    };
    let srv = start(limits, None).await;
    let mut c = client(&srv.addr).await;
    let id = c
        .create_session(create("Reach-v1", "dob", 2, 0, ""))
        .await
        .unwrap()
        .into_inner()
        .session_id;
    // Malformed requests: INVALID_ARGUMENT naming the field.
    let bad = |t: Option<Tensor>| StepRequest {
        session_id: id.clone(),
        actions: t,
    };
    for (req, field) in [
        (bad(None), "actions"),
        (bad(Some(f32_tensor(&[2, 5], &[0.0; 10]))), "actions.shape"),
        (
            bad(Some(Tensor {
                dtype: "float64".into(),
                shape: vec![2, 6],
                data: vec![0; 96],
            })),
            "actions.dtype",
        ),
        (
            bad(Some(Tensor {
                dtype: "float32".into(),
                shape: vec![2, 6],
                data: vec![0; 7],
            })),
            "actions.data",
        ),
        (bad(Some(f32_tensor(&[2, 6], &[f32::NAN; 12]))), "actions"),
    ] {
        let e = c.step(req).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        assert!(
            e.message().contains(field),
            "{} should name {field}",
            e.message()
        );
        // The typed details name the field and the kind; clients need not read the text.
        assert_eq!(details(&e), ("INVALID_INPUT".into(), field.into()), "{e:?}");
    }
    let e = c
        .create_session(create("Fly-v0", "dob", 1, 0, ""))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("task"));
    assert_eq!(details(&e), ("INVALID_INPUT".into(), "task".into()));
    let mut r = create("Reach-v1", "dob", 1, 0, "");
    r.config_json = r#"{"reach": {"pos_tolx": 1}}"#.into();
    let e = c.create_session(r).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("reach.pos_tolx"));
    assert_eq!(
        details(&e),
        ("INVALID_CONFIG".into(), "reach.pos_tolx".into())
    );
    let e = c
        .reset(ResetRequest {
            session_id: id.clone(),
            seed: None,
            mask: vec![true],
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("mask"));
    // Unknown session: NOT_FOUND.
    let e = c
        .step(StepRequest {
            session_id: "nope".into(),
            actions: None,
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    let e = c
        .get_spec(SessionRef {
            session_id: "nope".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    // Limits: RESOURCE_EXHAUSTED.
    let e = c
        .create_session(create("Reach-v1", "dob", 9, 0, ""))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted);
    c.create_session(create("Reach-v1", "dob", 1, 0, ""))
        .await
        .unwrap();
    let e = c
        .create_session(create("Reach-v1", "dob", 1, 0, ""))
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted);
    // The session that saw all of this still works.
    c.step(StepRequest {
        session_id: id.clone(),
        actions: Some(f32_tensor(&[2, 6], &[0.0; 12])),
    })
    .await
    .unwrap();
    c.ping(Empty {}).await.unwrap();
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_is_required_when_configured() {
    let srv = start(Limits::default(), Some("s3cret")).await;
    let mut c = client(&srv.addr).await;
    let e = c.ping(Empty {}).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated);
    let mut req = tonic::Request::new(Empty {});
    req.metadata_mut()
        .insert("authorization", "Bearer wrong".parse().unwrap());
    assert_eq!(c.ping(req).await.unwrap_err().code(), Code::Unauthenticated);
    let mut req = tonic::Request::new(Empty {});
    req.metadata_mut()
        .insert("authorization", "Bearer s3cret".parse().unwrap());
    c.ping(req).await.unwrap();
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streaming_steps_in_order_and_a_dead_client_frees_its_session() {
    let srv = start(Limits::default(), None).await;
    let mut c = client(&srv.addr).await;
    let id = c
        .create_session(create("Reach-v1", "setpoint", 3, 1, ""))
        .await
        .unwrap()
        .into_inner()
        .session_id;
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    let mut out = c
        .stream_step(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    for _ in 0..10 {
        tx.send(StepRequest {
            session_id: id.clone(),
            actions: Some(f32_tensor(&[3, 6], &[0.1; 18])),
        })
        .await
        .unwrap();
    }
    for _ in 0..10 {
        let r = out.message().await.unwrap().unwrap();
        let od = (quadmanip_core::env::OBS_BASE + 6) as u64;
        assert_eq!(r.obs.unwrap().shape, vec![3, od]);
    }
    // The client dies mid-stream: its session is freed.
    drop(tx);
    drop(out);
    drop(c);
    let mut c = client(&srv.addr).await;
    let mut gone = false;
    for _ in 0..100 {
        if c.get_spec(SessionRef {
            session_id: id.clone(),
        })
        .await
        .is_err()
        {
            gone = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(gone, "session outlived its stream");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_sessions_are_closed() {
    let srv = start(
        Limits {
            idle_timeout: Duration::from_millis(200),
            ..Limits::default()
        },
        None,
    )
    .await;
    let mut c = client(&srv.addr).await;
    let id = c
        .create_session(create("Reach-v1", "dob", 1, 0, ""))
        .await
        .unwrap()
        .into_inner()
        .session_id;
    tokio::time::sleep(Duration::from_millis(600)).await;
    let e = c.get_spec(SessionRef { session_id: id }).await.unwrap_err();
    assert_eq!(e.code(), Code::NotFound);
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fuzzed_requests_never_crash_the_server() {
    let srv = start(Limits::default(), None).await;
    let mut c = client(&srv.addr).await;
    let id = c
        .create_session(create("Reach-v1", "motor", 2, 0, ""))
        .await
        .unwrap()
        .into_inner()
        .session_id;
    let mut rng = Rng::new(99, 1);
    let mut accepted = 0usize;
    for k in 0..400 {
        let len = (rng.next_u64() % 120) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        // Arbitrary bytes as a Tensor, or a tensor with a random shape and dtype, and every
        // eighth a well-formed [2, 6] one whose values may hold a non-finite one.
        let well_formed: Vec<f32> = (0..12)
            .map(|_| match rng.next_u64() % 16 {
                0 => f32::NAN,
                1 => f32::INFINITY,
                _ => rng.uniform_in(-3.0, 3.0) as f32,
            })
            .collect();
        let t = if k % 8 == 7 {
            f32_tensor(&[2, 6], &well_formed)
        } else {
            Tensor::decode(bytes.as_slice()).unwrap_or_else(|_| Tensor {
                dtype: ["float32", "float64", "", "bool"][k % 4].into(),
                shape: (0..(rng.next_u64() % 4))
                    .map(|_| rng.next_u64() % 16)
                    .collect(),
                data: bytes,
            })
        };
        // Exactly a float32 [2, 6] tensor of 48 bytes of finite values may step.
        let valid = t.dtype == "float32"
            && t.shape == [2, 6]
            && t.data.len() == 48
            && t.data
                .chunks_exact(4)
                .all(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]).is_finite());
        accepted += usize::from(valid);
        let r = c
            .step(StepRequest {
                session_id: id.clone(),
                actions: Some(t),
            })
            .await;
        match r {
            Ok(_) => assert!(valid, "request {k} stepped with an invalid tensor"),
            Err(e) => {
                assert!(!valid, "request {k}: a valid tensor was refused: {e:?}");
                assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
            }
        }
    }
    // The fuzz reaches both sides, and the server still serves.
    assert!(accepted > 0 && accepted < 400, "{accepted} accepted");
    c.ping(Empty {}).await.unwrap();
    srv.stop().await;
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn decoding_arbitrary_bytes_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        if let Ok(req) = StepRequest::decode(bytes.as_slice()) {
            let t = req.actions.as_ref();
            let ok = t.is_some_and(|t| t.dtype == "float32" && t.shape == [2, 6] && t.data.len() == 48);
            match decode_f32(t, "actions", &[2, 6]) {
                // Accepted exactly when well-formed, and then the values are the bytes'.
                Ok(v) => {
                    prop_assert!(ok);
                    let data = &t.unwrap().data;
                    for (x, b) in v.iter().zip(data.chunks_exact(4)) {
                        prop_assert_eq!(x.to_bits(), u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
                    }
                }
                Err(e) => {
                    prop_assert!(!ok);
                    prop_assert_eq!(e.code(), Code::InvalidArgument);
                    prop_assert!(e.message().starts_with("actions"), "{}", e.message());
                }
            }
        }
        // The other requests decode or fail without panicking; a decoded one re-encodes to
        // a message that decodes to itself.
        if let Ok(r) = CreateSessionRequest::decode(bytes.as_slice()) {
            prop_assert_eq!(CreateSessionRequest::decode(r.encode_to_vec().as_slice()).unwrap(), r);
        }
        if let Ok(r) = ResetRequest::decode(bytes.as_slice()) {
            prop_assert_eq!(ResetRequest::decode(r.encode_to_vec().as_slice()).unwrap(), r);
        }
    }
}

/// The protocol's comments name the step columns' shapes and the episode-statistics columns as
/// the core declares them (a stranger reads the .proto, not the Rust).
#[test]
fn the_proto_documents_the_columns_the_core_declares() {
    let proto = include_str!("../quadmanip/v1/env.proto");
    let w = quadmanip_core::env::EpisodeStats::WIDTH;
    assert!(
        proto.contains(&format!("float64 [N, {w}]")),
        "episode_stats width {w}"
    );
    for f in quadmanip_core::env::EpisodeStats::FIELDS {
        assert!(proto.contains(f), "episode_stats column `{f}` undocumented");
    }
    let n = quadmanip_core::env::N_REWARD_TERMS;
    assert!(proto.contains(&format!("reward_terms = 8;      // float64 [N, {n}]")));
    for t in quadmanip_core::env::Termination::ALL {
        assert!(
            proto.contains(t.name()),
            "termination reason `{}`",
            t.name()
        );
    }
}
