//! Agones integration through the local SDK server's REST interface (the sidecar every
//! GameServer pod has, on `localhost:$AGONES_SDK_HTTP_PORT`, 9358 by default): `Ready` once the
//! port is bound and the map loaded, `Health` every [`HEALTH_PERIOD`] but only while the tick
//! loop is healthy (so a stalled or overloaded server is restarted by Agones), `Shutdown` on
//! exit.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tracing::{info, warn};

use super::http::{HttpError, post_json};
use super::metrics::Metrics;

/// How often health is reported (the Fleet's `health.periodSeconds` must be larger).
pub const HEALTH_PERIOD: Duration = Duration::from_secs(2);
const TIMEOUT: Duration = Duration::from_secs(2);

/// The SDK server's address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgonesSdk {
    addr: SocketAddr,
}

impl AgonesSdk {
    pub fn new(addr: SocketAddr) -> Self {
        Self { addr }
    }

    /// `127.0.0.1:$AGONES_SDK_HTTP_PORT` (9358 when unset). A malformed port is an error.
    pub fn from_env() -> Result<Self, String> {
        let port = match std::env::var("AGONES_SDK_HTTP_PORT") {
            Ok(p) => p
                .parse::<u16>()
                .map_err(|_| format!("AGONES_SDK_HTTP_PORT={p} is not a port number"))?,
            Err(_) => 9358,
        };
        Ok(Self::new(SocketAddr::from(([127, 0, 0, 1], port))))
    }

    pub async fn ready(&self) -> Result<(), HttpError> {
        post_json(self.addr, "/ready", "{}", TIMEOUT)
            .await
            .map(drop)
    }

    pub async fn health(&self) -> Result<(), HttpError> {
        post_json(self.addr, "/health", "{}", TIMEOUT)
            .await
            .map(drop)
    }

    pub async fn shutdown(&self) -> Result<(), HttpError> {
        post_json(self.addr, "/shutdown", "{}", TIMEOUT)
            .await
            .map(drop)
    }

    /// Reports health every [`HEALTH_PERIOD`] while `metrics` says the tick loop is healthy;
    /// runs until the task is dropped. `now` is the time since the server started.
    pub async fn health_loop(self, metrics: Arc<Metrics>, now: fn() -> Duration) {
        let mut interval = tokio::time::interval(HEALTH_PERIOD);
        let mut was_healthy = true;
        loop {
            interval.tick().await;
            match metrics.health(now()) {
                Ok(()) => {
                    if !was_healthy {
                        info!("tick loop healthy again; resuming Agones health pings");
                    }
                    was_healthy = true;
                    if let Err(e) = self.health().await {
                        warn!(error = %e, "Agones health ping failed");
                    }
                }
                Err(why) => {
                    if was_healthy {
                        warn!(reason = %why, "tick loop unhealthy; withholding Agones health pings");
                    }
                    was_healthy = false;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpListener;
    use tokio::sync::mpsc;

    /// A fake SDK server: records each request's line and body, answers `status`.
    async fn fake_sdk(status: u16) -> (SocketAddr, mpsc::UnboundedReceiver<(String, String)>) {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let (tx, rx) = mpsc::unbounded_channel();
        tokio::spawn(async move {
            loop {
                let (mut s, _) = listener.accept().await.unwrap();
                let mut data = Vec::new();
                let mut buf = [0u8; 512];
                // Head, then the Content-Length body.
                loop {
                    let n = s.read(&mut buf).await.unwrap();
                    data.extend_from_slice(&buf[..n]);
                    let text = String::from_utf8_lossy(&data).to_string();
                    if let Some((head, body)) = text.split_once("\r\n\r\n") {
                        let len: usize = head
                            .lines()
                            .find_map(|l| l.strip_prefix("Content-Length: "))
                            .and_then(|v| v.trim().parse().ok())
                            .unwrap_or(0);
                        if body.len() >= len {
                            let line = head.lines().next().unwrap().to_string();
                            tx.send((line, body.to_string())).unwrap();
                            break;
                        }
                    }
                    if n == 0 {
                        break;
                    }
                }
                let reply = format!("HTTP/1.1 {status} X\r\nContent-Length: 2\r\n\r\n{{}}");
                s.write_all(reply.as_bytes()).await.unwrap();
            }
        });
        (addr, rx)
    }

    #[tokio::test]
    async fn lifecycle_calls_reach_the_sdk_server() {
        let (addr, mut seen) = fake_sdk(200).await;
        let sdk = AgonesSdk::new(addr);
        sdk.ready().await.unwrap();
        sdk.health().await.unwrap();
        sdk.shutdown().await.unwrap();
        for path in ["/ready", "/health", "/shutdown"] {
            let (line, body) = seen.recv().await.unwrap();
            assert_eq!(line, format!("POST {path} HTTP/1.1"));
            assert_eq!(body, "{}");
        }
    }

    #[tokio::test]
    async fn errors_are_reported_not_fatal() {
        let (addr, _seen) = fake_sdk(500).await;
        let e = AgonesSdk::new(addr).ready().await.unwrap_err();
        assert!(matches!(e, HttpError::Status { status: 500, .. }), "{e}");
        // Nobody listening.
        let closed = TcpListener::bind("127.0.0.1:0")
            .await
            .unwrap()
            .local_addr()
            .unwrap();
        assert!(AgonesSdk::new(closed).health().await.is_err());
    }

    #[tokio::test]
    async fn health_is_withheld_while_the_tick_loop_is_unhealthy() {
        let (addr, mut seen) = fake_sdk(200).await;
        let metrics = Arc::new(Metrics::new(Duration::from_millis(16)));
        // No tick has run: unhealthy, so nothing is sent.
        let task = tokio::spawn(
            AgonesSdk::new(addr).health_loop(metrics.clone(), || Duration::from_millis(100)),
        );
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(seen.try_recv().is_err(), "health sent while unhealthy");
        // Ticks within budget: the next period pings.
        metrics.record_tick(Duration::from_millis(1), Duration::from_millis(90));
        let (line, _) = tokio::time::timeout(HEALTH_PERIOD * 2, seen.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(line, "POST /health HTTP/1.1");
        task.abort();
    }
}
