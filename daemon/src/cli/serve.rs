//! `lumitexel serve`: open the rig, list the capture folders a previous run left incomplete,
//! bind, print `listening on http://ADDR`, serve until Ctrl-C or SIGTERM; then stop every
//! axis and switch every lamp off before exiting.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, bail};
use lumitexel_daemon::session::service::Sessions;
use lumitexel_daemon::{AppState, Storage, config, router};
use tokio::sync::broadcast;

/// Default listen address: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:7878";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML); without it, the built-in simulated turntable rig
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Address to listen on; anything but loopback requires a token
    #[arg(long, value_name = "ADDR", default_value = DEFAULT_LISTEN)]
    pub listen: String,
    /// Data directory; captures go to DIR/captures/<id>/
    #[arg(long, value_name = "DIR", default_value = "lumitexel-data")]
    pub data: PathBuf,
    /// Token every request must carry as `Authorization: Bearer <token>`
    #[arg(
        long,
        value_name = "T",
        env = "LUMITEXEL_TOKEN",
        hide_env_values = true
    )]
    pub token: Option<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = config::load(args.config.as_deref())?;
    super::runtime()?.block_on(async move {
        let addresses: Vec<SocketAddr> = tokio::net::lookup_host(&args.listen)
            .await
            .with_context(|| format!("cannot resolve listen address `{}`", args.listen))?
            .collect();
        let token = args.token.filter(|t| !t.trim().is_empty());
        check_exposure(&addresses, token.is_some(), &args.listen)?;
        let (events, _) = broadcast::channel(1024);
        let rig = open_serving_rig(&config, events).await?;
        let reconnector = lumitexel_daemon::reconnector::spawn(rig.clone());
        let storage = Storage::open(&args.data)?;
        warn_incomplete(&storage);
        let listener = tokio::net::TcpListener::bind(&addresses[..])
            .await
            .with_context(|| format!("cannot listen on `{}`", args.listen))?;
        let local = listener.local_addr()?;
        tracing::info!(rig = rig.name(), devices = rig.devices().len(), data = %args.data.display(), "serving");
        let storage = Arc::new(storage);
        let config_text = match &args.config {
            Some(path) => std::fs::read_to_string(path).unwrap_or_default(),
            None => lumitexel_daemon::DEFAULT_RIG_TOML.to_owned(),
        };
        let recent_events = lumitexel_daemon::api::events::RecentEvents::follow(rig.events());
        let sessions = Arc::new(Sessions::new(storage.root().join("sessions"), config_text));
        sessions.resume_unfinished(&rig);
        let state =
            AppState::with_sessions(rig.clone(), storage, token, (sessions, recent_events));
        println!("listening on http://{local}");
        use std::io::Write;
        std::io::stdout().flush()?;
        let stopping = Arc::new(tokio::sync::Notify::new());
        let server = axum::serve(listener, router(state)).with_graceful_shutdown({
            let stopping = stopping.clone();
            async move {
                shutdown_signal().await;
                tracing::info!("shutting down");
                reconnector.abort();
                stop_the_rig(&rig).await;
                stopping.notify_one();
            }
        });
        tokio::select! {
            served = server.into_future() => served.context("server failed")?,
            () = async {
                stopping.notified().await;
                tokio::time::sleep(Duration::from_secs(5)).await;
            } => tracing::warn!("connections still open after 5 s; exiting anyway"),
        }
        Ok(())
    })
}

/// Open the rig off the async threads (drivers block); a device that cannot be opened keeps
/// its place as `disconnected`, is named here, and is retried while the daemon serves.
async fn open_serving_rig(
    config: &config::RigConfig,
    events: broadcast::Sender<lumitexel_protocol::Event>,
) -> anyhow::Result<Arc<lumitexel_daemon::Rig>> {
    let config = config.clone();
    let (rig, unopened) =
        tokio::task::spawn_blocking(move || lumitexel_daemon::Rig::open_serving(&config, events))
            .await
            .context("opening the rig")??;
    for failure in &unopened {
        let reason = std::error::Error::source(failure).map_or_else(String::new, |s| s.to_string());
        tracing::error!(
            device = failure.device().unwrap_or(""),
            "{failure}: {reason}; serving the rest and retrying it"
        );
    }
    rig.refresh().await;
    Ok(Arc::new(rig))
}

/// Stop every axis and switch every lamp off (the e-stop's path, latched: nothing starts
/// again while the server drains), and say what did not answer.
async fn stop_the_rig(rig: &lumitexel_daemon::Rig) {
    let response = rig.emergency_stop("the daemon is shutting down").await;
    tracing::info!(stopped = ?response.stopped, "axes stopped and lamps off before exit");
    for failure in &response.errors {
        tracing::error!(device = %failure.device, code = %failure.code, "not stopped before exit: {}", failure.message);
    }
}

/// Say which capture folders are not complete captures, so that nobody takes them for one.
fn warn_incomplete(storage: &Storage) {
    match storage.incomplete() {
        Ok(found) if found.is_empty() => {}
        Ok(found) => {
            let bytes: u64 = found.iter().map(|c| c.bytes).sum();
            for folder in &found {
                tracing::warn!(capture = %folder.id, state = ?folder.state, bytes = folder.bytes, reason = folder.reason.as_deref().unwrap_or(""), "incomplete capture folder");
            }
            tracing::warn!(
                folders = found.len(),
                bytes,
                "capture folders without a complete record: GET /api/v1/captures/incomplete lists them, DELETE /api/v1/captures/ID removes one"
            );
        }
        Err(e) => tracing::warn!("cannot list incomplete capture folders: {e}"),
    }
}

/// Refuse to listen beyond loopback without a token.
fn check_exposure(addresses: &[SocketAddr], has_token: bool, listen: &str) -> anyhow::Result<()> {
    if addresses.is_empty() {
        bail!("listen address `{listen}` resolves to nothing");
    }
    if !has_token && !addresses.iter().all(|a| a.ip().is_loopback()) {
        bail!(
            "refusing to listen on `{listen}` (not loopback) without a token: pass --token or set \
             LUMITEXEL_TOKEN, or listen on 127.0.0.1"
        );
    }
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_may_go_without_a_token() {
        let loopback: Vec<SocketAddr> = vec![
            "127.0.0.1:7878".parse().unwrap(),
            "[::1]:7878".parse().unwrap(),
        ];
        assert!(check_exposure(&loopback, false, "localhost:7878").is_ok());
        let everywhere: Vec<SocketAddr> = vec!["0.0.0.0:7878".parse().unwrap()];
        let err = check_exposure(&everywhere, false, "0.0.0.0:7878")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("without a token") && err.contains("LUMITEXEL_TOKEN"),
            "{err}"
        );
        assert!(check_exposure(&everywhere, true, "0.0.0.0:7878").is_ok());
    }
}
