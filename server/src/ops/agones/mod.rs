//! Agones integration through the local SDK server's REST interface (the sidecar every
//! GameServer pod has, on `localhost:$AGONES_SDK_HTTP_PORT`, 9358 by default), with the shapes
//! of `../shared/agones/sdk-rest-*.swagger.json`:
//! - lifecycle: `Ready` once the port is bound and the map loaded, `Health` every
//!   [`HEALTH_PERIOD`] while the tick loop is healthy and the sidecar reachable, `Reserve` on
//!   the operator's request, `Shutdown` last, after the final checkpoint;
//! - [`watch`]: the `GET /watch/gameserver` stream (state changes, allocation metadata that
//!   configures the match), reconnected with backoff;
//! - [`players`]: the Beta Counters and Lists player tracking, written by one task in order;
//! - [`link`]: what is known of the sidecar (state, reachability, counters) for the metrics,
//!   the `status` console line and the health verdict; [`wire`]: the JSON shapes, no I/O.
//!
//! Nothing here runs on the tick thread: it talks to the sidecar from the operations runtime.

pub mod link;
pub mod players;
pub mod watch;
pub mod wire;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tracing::{info, warn};

use super::http::{self, Answer, HttpError};
use super::metrics::Metrics;
use link::AgonesLink;

/// How often health is reported (the Fleet's `health.periodSeconds` must be larger). The
/// sidecar counts as unreachable once it has not answered for longer than this.
pub const HEALTH_PERIOD: Duration = Duration::from_secs(2);
/// The most one request to the sidecar may take.
pub const TIMEOUT: Duration = Duration::from_secs(2);

/// A client of the SDK server at `addr`; every answer and failure is noted in its [`link`].
#[derive(Debug, Clone)]
pub struct AgonesSdk {
    addr: SocketAddr,
    link: Arc<AgonesLink>,
    clock: fn() -> Duration,
}

impl AgonesSdk {
    /// `clock` gives the time since the server started (the link's reachability uses it).
    pub fn new(addr: SocketAddr, clock: fn() -> Duration) -> Self {
        Self {
            addr,
            link: Arc::new(AgonesLink::new(clock())),
            clock,
        }
    }

    /// `127.0.0.1:$AGONES_SDK_HTTP_PORT` (9358 when unset). A malformed port is an error.
    pub fn from_env(clock: fn() -> Duration) -> Result<Self, String> {
        let port = match std::env::var("AGONES_SDK_HTTP_PORT") {
            Ok(p) => p
                .parse::<u16>()
                .map_err(|_| format!("AGONES_SDK_HTTP_PORT={p} is not a port number"))?,
            Err(_) => 9358,
        };
        Ok(Self::new(SocketAddr::from(([127, 0, 0, 1], port)), clock))
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn link(&self) -> &Arc<AgonesLink> {
        &self.link
    }

    pub fn now(&self) -> Duration {
        (self.clock)()
    }

    /// One request; any answer (whatever its status) proves the sidecar is there.
    pub async fn call(
        &self,
        method: &str,
        path: &str,
        body: Option<&str>,
    ) -> Result<Answer, HttpError> {
        match http::request(self.addr, method, path, body, TIMEOUT).await {
            Ok(answer) => {
                self.link.answered(self.now());
                Ok(answer)
            }
            Err(e) => {
                self.link
                    .requests_failed
                    .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                Err(e)
            }
        }
    }

    /// A request whose non-2xx answer is an error.
    async fn expect_ok(&self, method: &str, path: &str, body: &str) -> Result<Answer, HttpError> {
        let answer = self.call(method, path, Some(body)).await?;
        if !answer.ok() {
            return Err(HttpError::Status {
                addr: self.addr,
                path: path.to_string(),
                status: answer.status,
            });
        }
        Ok(answer)
    }

    pub async fn ready(&self) -> Result<(), HttpError> {
        self.expect_ok("POST", "/ready", "{}").await.map(drop)
    }

    pub async fn health(&self) -> Result<(), HttpError> {
        self.expect_ok("POST", "/health", "{}").await.map(drop)
    }

    pub async fn shutdown(&self) -> Result<(), HttpError> {
        self.expect_ok("POST", "/shutdown", "{}").await.map(drop)
    }

    /// `Reserve` for `seconds` (0: until `Ready` or an allocation).
    pub async fn reserve(&self, seconds: u32) -> Result<(), HttpError> {
        self.expect_ok("POST", "/reserve", &wire::duration_body(seconds))
            .await
            .map(drop)
    }

    /// Sets a label (Agones stores it as `agones.dev/sdk-<key>`).
    pub async fn set_label(&self, key: &str, value: &str) -> Result<(), HttpError> {
        self.expect_ok("PUT", "/metadata/label", &wire::key_value_body(key, value))
            .await
            .map(drop)
    }

    /// `GET /gameserver`.
    pub async fn game_server(&self) -> Result<wire::GameServer, AgonesError> {
        let answer = self.call("GET", "/gameserver", None).await?;
        if !answer.ok() {
            return Err(AgonesError::Answer {
                path: "/gameserver".into(),
                status: answer.status,
                body: answer.body,
            });
        }
        Ok(wire::parse_game_server(&answer.body)?)
    }

    /// Reports health every [`HEALTH_PERIOD`] while the tick loop is healthy (`metrics`) and
    /// the sidecar answers. A sidecar silent for longer than the period makes the server
    /// unhealthy: Health is withheld (and the logs, `/metrics` and `status` say so), and it is
    /// probed with `GET /gameserver` until it answers again. Runs until the task is dropped.
    pub async fn health_loop(self, metrics: Arc<Metrics>) {
        let mut interval = tokio::time::interval(HEALTH_PERIOD);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut tick_was_healthy = true;
        loop {
            interval.tick().await;
            let tick_verdict = metrics.health(self.now());
            let sidecar_up = self.link.up();
            let mut pinged = false;
            if sidecar_up && tick_verdict.is_ok() {
                match self.health().await {
                    Ok(()) => pinged = true,
                    Err(e) => warn!(error = %e, "Agones health ping failed"),
                }
            } else if !sidecar_up || self.link.silent_for(self.now()) > HEALTH_PERIOD / 2 {
                // Not pinging: find out whether the sidecar is there without claiming health.
                let _ = self.call("GET", "/gameserver", None).await;
            }
            let silent = self.link.silent_for(self.now());
            let up = silent <= HEALTH_PERIOD;
            let was_up = self.link.set_up(up);
            if was_up && !up {
                warn!(
                    silent_s = silent.as_secs_f64(),
                    "Agones sidecar unreachable for longer than the {} s health period: \
                     withholding Health, the server reports itself unhealthy",
                    HEALTH_PERIOD.as_secs()
                );
            } else if !was_up && up {
                info!("Agones sidecar reachable again; Health resumed");
            }
            match &tick_verdict {
                Ok(()) if !tick_was_healthy => {
                    info!("tick loop healthy again; resuming Agones health pings");
                }
                Err(why) if tick_was_healthy => {
                    warn!(reason = %why, "tick loop unhealthy; withholding Agones health pings");
                }
                _ => {}
            }
            tick_was_healthy = tick_verdict.is_ok();
            self.link.set_healthy(pinged && up);
        }
    }
}

/// A failed exchange with the sidecar.
#[derive(Debug, thiserror::Error)]
pub enum AgonesError {
    #[error(transparent)]
    Http(#[from] HttpError),
    #[error("the Agones sidecar answered {status} to {path}: {body}")]
    Answer {
        path: String,
        status: u16,
        body: String,
    },
    #[error(transparent)]
    Wire(#[from] wire::WireError),
}

impl AgonesError {
    /// The sidecar did not answer at all (as opposed to answering something unwanted).
    pub fn unreachable(&self) -> bool {
        matches!(self, AgonesError::Http(_))
    }
}
