//! A deliberately small HTTP/1.1 layer over tokio for the operations endpoints: the loopback
//! metrics/health server (`GET /metrics`, `/healthz`, `/readyz`) and the client the Agones SDK
//! integration talks to its sidecar with (one request per connection, or one streaming `GET`
//! whose chunked body [`ChunkedDecoder`] decodes). Bounded header size and time, so a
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

/// An answer from a peer: its status and body (any status: the caller decides what it means).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Answer {
    pub status: u16,
    pub body: String,
}

impl Answer {
    pub fn ok(&self) -> bool {
        (200..300).contains(&self.status)
    }
}

/// Largest answer body read.
const MAX_ANSWER: u64 = 256 * 1024;

/// Sends one request (`body` as JSON when given) and returns the answer, whatever its status.
pub async fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    body: Option<&str>,
    timeout: Duration,
) -> Result<Answer, HttpError> {
    let exchange = async {
        let mut stream = TcpStream::connect(addr)
            .await
            .map_err(|source| HttpError::Connect { addr, source })?;
        let request = match body {
            Some(body) => format!(
                "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            ),
            None => format!(
                "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: application/json\r\nConnection: close\r\n\r\n"
            ),
        };
        let fail = |e: std::io::Error| HttpError::Exchange {
            addr,
            reason: e.to_string(),
        };
        stream.write_all(request.as_bytes()).await.map_err(fail)?;
        let mut reply = Vec::new();
        (&mut stream)
            .take(MAX_ANSWER)
            .read_to_end(&mut reply)
            .await
            .map_err(fail)?;
        let split = reply
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .ok_or_else(|| HttpError::Exchange {
                addr,
                reason: "no complete HTTP head in the reply".into(),
            })?;
        let head =
            parse_head(&reply[..split]).map_err(|reason| HttpError::Exchange { addr, reason })?;
        let raw = &reply[split + 4..];
        let body = if head.chunked {
            let mut chunks = ChunkedDecoder::default();
            let mut out = Vec::new();
            chunks
                .push(raw, &mut out)
                .map_err(|reason| HttpError::Exchange { addr, reason })?;
            out
        } else {
            raw.to_vec()
        };
        Ok(Answer {
            status: head.status,
            body: String::from_utf8_lossy(&body).into_owned(),
        })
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

/// POSTs a JSON body and returns the response body; non-2xx answers are errors.
pub async fn post_json(
    addr: SocketAddr,
    path: &str,
    body: &str,
    timeout: Duration,
) -> Result<String, HttpError> {
    let answer = request(addr, "POST", path, Some(body), timeout).await?;
    if !answer.ok() {
        return Err(HttpError::Status {
            addr,
            path: path.to_string(),
            status: answer.status,
        });
    }
    Ok(answer.body)
}

/// The parts of a response head the clients here use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Head {
    pub status: u16,
    /// `Transfer-Encoding: chunked`.
    pub chunked: bool,
}

/// Parses a response head (status line and headers, without the blank line).
pub fn parse_head(head: &[u8]) -> Result<Head, String> {
    let text = std::str::from_utf8(head).map_err(|_| "the reply head is not UTF-8".to_string())?;
    let mut lines = text.split("\r\n");
    let status_line = lines.next().unwrap_or("");
    let mut parts = status_line.split(' ');
    if !parts.next().is_some_and(|v| v.starts_with("HTTP/1.")) {
        return Err(format!("not an HTTP/1 status line: {status_line:?}"));
    }
    let status = parts
        .next()
        .and_then(|s| s.parse::<u16>().ok())
        .ok_or_else(|| format!("no status code in {status_line:?}"))?;
    let chunked = lines.any(|l| {
        l.split_once(':').is_some_and(|(k, v)| {
            k.trim().eq_ignore_ascii_case("transfer-encoding")
                && v.to_ascii_lowercase().contains("chunked")
        })
    });
    Ok(Head { status, chunked })
}

/// Decodes a `Transfer-Encoding: chunked` body as its bytes arrive, in any split.
#[derive(Debug, Default)]
pub struct ChunkedDecoder {
    pending: Vec<u8>,
    /// Bytes left in the current chunk's data (then its CRLF).
    left: Option<usize>,
    done: bool,
}

/// The longest chunk-size line accepted.
const MAX_CHUNK_LINE: usize = 256;

impl ChunkedDecoder {
    /// Feeds bytes; appends the decoded data to `out`. An error means the stream is broken.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<u8>) -> Result<(), String> {
        self.pending.extend_from_slice(bytes);
        let mut at = 0;
        loop {
            if self.done {
                self.pending.clear();
                return Ok(());
            }
            match self.left {
                Some(n) => {
                    // Data, then CRLF.
                    if self.pending.len() - at < n + 2 {
                        break;
                    }
                    out.extend_from_slice(&self.pending[at..at + n]);
                    if &self.pending[at + n..at + n + 2] != b"\r\n" {
                        return Err("a chunk is not followed by CRLF".into());
                    }
                    at += n + 2;
                    self.left = None;
                }
                None => {
                    let Some(end) = self.pending[at..].windows(2).position(|w| w == b"\r\n") else {
                        if self.pending.len() - at > MAX_CHUNK_LINE {
                            return Err("chunk-size line too long".into());
                        }
                        break;
                    };
                    let line = std::str::from_utf8(&self.pending[at..at + end])
                        .map_err(|_| "chunk-size line is not text".to_string())?;
                    let size = line.split(';').next().unwrap_or("").trim();
                    let n = usize::from_str_radix(size, 16)
                        .map_err(|_| format!("bad chunk size {size:?}"))?;
                    at += end + 2;
                    if n == 0 {
                        self.done = true;
                    } else {
                        self.left = Some(n);
                    }
                }
            }
        }
        self.pending.drain(..at);
        Ok(())
    }

    /// The last chunk arrived.
    pub fn finished(&self) -> bool {
        self.done
    }
}

/// A streaming `GET`: connects, sends the request, reads the head. The caller reads the body
/// from the returned stream (`leftover` holds body bytes that came with the head).
pub async fn open_stream(
    addr: SocketAddr,
    path: &str,
    timeout: Duration,
) -> Result<(TcpStream, Head, Vec<u8>), HttpError> {
    let open = async {
        let mut stream = TcpStream::connect(addr)
            .await
            .map_err(|source| HttpError::Connect { addr, source })?;
        let fail = |e: std::io::Error| HttpError::Exchange {
            addr,
            reason: e.to_string(),
        };
        let request =
            format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nAccept: application/json\r\n\r\n");
        stream.write_all(request.as_bytes()).await.map_err(fail)?;
        let mut data = Vec::with_capacity(1024);
        let mut buf = [0u8; 1024];
        loop {
            if let Some(split) = data.windows(4).position(|w| w == b"\r\n\r\n") {
                let head = parse_head(&data[..split])
                    .map_err(|reason| HttpError::Exchange { addr, reason })?;
                let leftover = data[split + 4..].to_vec();
                return Ok((stream, head, leftover));
            }
            if data.len() > MAX_HEAD {
                return Err(HttpError::Exchange {
                    addr,
                    reason: "reply head too long".into(),
                });
            }
            let n = stream.read(&mut buf).await.map_err(fail)?;
            if n == 0 {
                return Err(HttpError::Exchange {
                    addr,
                    reason: "closed before the reply head".into(),
                });
            }
            data.extend_from_slice(&buf[..n]);
        }
    };
    tokio::time::timeout(timeout, open)
        .await
        .unwrap_or_else(|_| {
            Err(HttpError::Exchange {
                addr,
                reason: format!("no reply head within {timeout:?}"),
            })
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunked_bodies_decode_in_any_split() {
        let wire = b"5\r\nhello\r\n7;ext=1\r\n, world\r\n0\r\n\r\n";
        for split in 1..wire.len() {
            let mut d = ChunkedDecoder::default();
            let mut out = Vec::new();
            d.push(&wire[..split], &mut out).unwrap();
            d.push(&wire[split..], &mut out).unwrap();
            assert_eq!(out, b"hello, world", "split at {split}");
            assert!(d.finished());
        }
        let mut out = Vec::new();
        assert!(ChunkedDecoder::default().push(b"zz\r\n", &mut out).is_err());
        assert!(
            ChunkedDecoder::default()
                .push(b"2\r\nabXY", &mut out)
                .is_err()
        );
        assert!(
            ChunkedDecoder::default()
                .push(&[b'1'; 300], &mut out)
                .is_err()
        );
    }

    #[test]
    fn heads_parse() {
        assert_eq!(
            parse_head(b"HTTP/1.1 409 Conflict\r\nTransfer-Encoding: Chunked\r\nX: y"),
            Ok(Head {
                status: 409,
                chunked: true
            })
        );
        assert_eq!(
            parse_head(b"HTTP/1.0 200 OK"),
            Ok(Head {
                status: 200,
                chunked: false
            })
        );
        assert!(parse_head(b"SSH-2.0-OpenSSH").is_err());
        assert!(parse_head(b"HTTP/1.1 abc").is_err());
    }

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
