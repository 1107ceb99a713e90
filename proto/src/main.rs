//! `quadmanip-server`: serves quadmanip environments over gRPC (`quadmanip.v1.EnvService`),
//! with `grpc.health.v1` health and server reflection, on loopback by default.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use quadmanip_server::{Limits, serve};

#[derive(Parser)]
#[command(
    name = "quadmanip-server",
    version,
    about = "gRPC server of quadmanip environments"
)]
struct Args {
    /// Address to bind (loopback by default).
    #[arg(long, default_value = "127.0.0.1:50051")]
    addr: String,
    /// Most sessions at once.
    #[arg(long, default_value_t = 64)]
    max_sessions: usize,
    /// Most envs per session.
    #[arg(long, default_value_t = 4096)]
    max_envs: usize,
    /// Largest message (bytes).
    #[arg(long, default_value_t = 64 << 20)]
    max_message_bytes: usize,
    /// Close sessions idle for this many seconds.
    #[arg(long, default_value_t = 600.0)]
    idle_timeout: f64,
    /// File whose first line is the bearer token clients must send; QUADMANIP_TOKEN also works.
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// TLS certificate chain (PEM); with --tls-key, serve TLS only.
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
    tracing::info!("shutting down: finishing in-flight calls");
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_target(false)
        .init();
    let args = Args::parse();
    let token = match &args.token_file {
        Some(p) => match std::fs::read_to_string(p) {
            Ok(s) => Some(s.lines().next().unwrap_or("").trim().to_string()),
            Err(e) => {
                eprintln!(
                    "quadmanip-server: cannot read --token-file {}: {e}",
                    p.display()
                );
                return ExitCode::from(2);
            }
        },
        None => std::env::var("QUADMANIP_TOKEN").ok(),
    };
    if token.as_deref() == Some("") {
        eprintln!("quadmanip-server: the token is empty");
        return ExitCode::from(2);
    }
    if !(args.idle_timeout.is_finite() && args.idle_timeout > 0.0) {
        eprintln!("quadmanip-server: --idle-timeout must be > 0");
        return ExitCode::from(2);
    }
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(c), Some(k)) => match (std::fs::read(c), std::fs::read(k)) {
            (Ok(cert_pem), Ok(key_pem)) => {
                Some(quadmanip_server::TlsIdentity { cert_pem, key_pem })
            }
            (Err(e), _) | (_, Err(e)) => {
                eprintln!("quadmanip-server: cannot read the TLS certificate or key: {e}");
                return ExitCode::from(2);
            }
        },
        _ => None,
    };
    let limits = Limits {
        max_sessions: args.max_sessions,
        max_envs_per_session: args.max_envs,
        max_message_bytes: args.max_message_bytes,
        idle_timeout: Duration::from_secs_f64(args.idle_timeout),
    };
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("quadmanip-server: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    rt.block_on(async move {
        let listener = match tokio::net::TcpListener::bind(&args.addr).await {
            Ok(l) => l,
            Err(e) => {
                eprintln!("quadmanip-server: cannot bind {}: {e}", args.addr);
                return ExitCode::from(2);
            }
        };
        let local = listener
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        // The first stdout line tells scripts and tests where the server listens.
        println!("listening on {local}");
        tracing::info!(addr = %local, auth = token.is_some(), tls = tls.is_some(), "quadmanip-server ready");
        match serve(listener, limits, token, tls, shutdown_signal()).await {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("quadmanip-server: {e}");
                ExitCode::FAILURE
            }
        }
    })
}
