//! A deliberately small HTTP/1.1 layer over tokio for the operations endpoints: the loopback
//! metrics/health server (`GET /metrics`, `/healthz`, `/readyz`) and the client the Agones SDK
//! integration posts with. One request per connection, bounded header size and time, so a
//! misbehaving peer on the port costs a task for at most a few seconds.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::metrics::Metrics;

/// Largest request head accepted.
const MAX_HEAD: usize = 8 * 1024;
/// A connection that has not sent its request by then is closed.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(3);

/// A parsed request line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    pub method: String,
    pub path: String,
}

/// Reads a request head (up to the blank line) and parses its first line.
async fn read_request(stream: &mut TcpStream) -> Option<Request> {
    let mut head = Vec::with_capacity(512);
    let mut buf = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        if head.len() > MAX_HEAD {
            return None;
        }
        let n = stream.read(&mut buf).await.ok()?;
        if n == 0 {
            return None;
        }
        head.extend_from_slice(&buf[..n]);
    }
    let text = std::str::from_utf8(&head).ok()?;
    let mut parts = text.lines().next()?.split(' ');
    let method = parts.next()?.to_string();
    let path = parts.next()?.to_string();
    parts.next().filter(|v| v.starts_with("HTTP/1."))?;
    Some(Request { method, path })
}

fn response(status: u16, reason: &str, content_type: &str, body: &str) -> Vec<u8> {
    format!(
        "HTTP/1.1 {status} {reason}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .into_bytes()
}

/// What the endpoint answers to a request (pure, for tests).
pub fn route(metrics: &Metrics, request: &Request, now: Duration) -> Vec<u8> {
    if request.method != "GET" && request.method != "HEAD" {
        return response(405, "Method Not Allowed", "text/plain", "GET only\n");
    }
    let path = request.path.split('?').next().unwrap_or("");
    match path {
        "/metrics" => response(200, "OK", "text/plain; version=0.0.4", &metrics.render()),
        "/healthz" => match metrics.health(now) {
            Ok(()) => response(200, "OK", "text/plain", "ok\n"),
            Err(why) => response(
                503,
                "Service Unavailable",
                "text/plain",
                &format!("{why}\n"),
            ),
        },
        "/readyz" => match metrics.readiness() {
            Ok(()) => response(200, "OK", "text/plain", "ready\n"),
            Err(why) => response(
                503,
                "Service Unavailable",
                "text/plain",
                &format!("{why}\n"),
            ),
        },
        _ => response(
            404,
            "Not Found",
            "text/plain",
            "try /metrics, /healthz or /readyz\n",
        ),
    }
}

/// Serves the operations endpoints until the task is dropped. `now` gives the time since the
/// server started (the clock lives in the shell that calls this).
pub async fn serve(listener: TcpListener, metrics: Arc<Metrics>, now: fn() -> Duration) {
    loop {
        let Ok((mut stream, _)) = listener.accept().await else {
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        let metrics = metrics.clone();
        tokio::spawn(async move {
            let Ok(Some(request)) =
                tokio::time::timeout(REQUEST_TIMEOUT, read_request(&mut stream)).await
            else {
                let _ = stream
                    .write_all(&response(400, "Bad Request", "text/plain", "bad request\n"))
                    .await;
                return;
            };
            let _ = stream.write_all(&route(&metrics, &request, now())).await;
            let _ = stream.shutdown().await;
        });
    }
}

/// An HTTP error talking to a peer.
#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    #[error("connecting to {addr}: {source}")]
    Connect {
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("talking to {addr}: {reason}")]
    Exchange { addr: SocketAddr, reason: String },
    #[error("{addr} answered {status} to {path}")]
    Status {
        addr: SocketAddr,
        path: String,
        status: u16,
    },
}

/// POSTs a JSON body and returns the response body; non-2xx answers are errors.
pub async fn post_json(
    addr: SocketAddr,
    path: &str,
    body: &str,
    timeout: Duration,
) -> Result<String, HttpError> {
    let exchange = async {
        let mut stream = TcpStream::connect(addr)
            .await
            .map_err(|source| HttpError::Connect { addr, source })?;
        let request = format!(
            "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
            body.len()
        );
        let fail = |e: std::io::Error| HttpError::Exchange {
            addr,
            reason: e.to_string(),
        };
        stream.write_all(request.as_bytes()).await.map_err(fail)?;
        let mut reply = Vec::new();
        (&mut stream)
            .take(64 * 1024)
            .read_to_end(&mut reply)
            .await
            .map_err(fail)?;
        let text = String::from_utf8_lossy(&reply).into_owned();
        let status = text
            .lines()
            .next()
            .and_then(|l| l.split(' ').nth(1))
            .and_then(|s| s.parse::<u16>().ok())
            .ok_or_else(|| HttpError::Exchange {
                addr,
                reason: "no HTTP status line in the reply".into(),
            })?;
        if !(200..300).contains(&status) {
            return Err(HttpError::Status {
                addr,
                path: path.to_string(),
                status,
            });
        }
        Ok(text
            .split_once("\r\n\r\n")
            .map_or(String::new(), |(_, b)| b.to_string()))
    };
    tokio::time::timeout(timeout, exchange)
        .await
        .unwrap_or_else(|_| {
            Err(HttpError::Exchange {
                addr,
                reason: format!("no answer within {timeout:?}"),
            })
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes() {
        let m = Metrics::new(Duration::from_millis(16));
        let get = |path: &str| Request {
            method: "GET".into(),
            path: path.into(),
        };
        let status = |bytes: Vec<u8>| String::from_utf8(bytes).unwrap()[9..12].to_string();
        assert_eq!(status(route(&m, &get("/healthz"), Duration::ZERO)), "503");
        m.record_tick(Duration::from_millis(1), Duration::from_millis(10));
        assert_eq!(
            status(route(&m, &get("/healthz"), Duration::from_millis(20))),
            "200"
        );
        assert_eq!(status(route(&m, &get("/readyz"), Duration::ZERO)), "503");
        m.set_ready(true);
        assert_eq!(
            status(route(&m, &get("/readyz?verbose"), Duration::ZERO)),
            "200"
        );
        assert_eq!(status(route(&m, &get("/metrics"), Duration::ZERO)), "200");
        assert_eq!(status(route(&m, &get("/nope"), Duration::ZERO)), "404");
        let post = Request {
            method: "POST".into(),
            path: "/metrics".into(),
        };
        assert_eq!(status(route(&m, &post, Duration::ZERO)), "405");
    }
}
