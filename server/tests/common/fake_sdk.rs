//! A fake Agones SDK sidecar for the tests, on 127.0.0.1, speaking the REST API of
//! `../shared/agones/sdk-rest-{sdk,beta}.swagger.json`: the lifecycle calls, `GET /gameserver`,
//! the `GET /watch/gameserver` stream (chunked, one `{"result": GameServer}` per line, the
//! current GameServer first, then every change), metadata labels, and the Beta Lists and
//! Counters with the gateway's error answers (`google.rpc.Status` bodies: NOT_FOUND 404,
//! ALREADY_EXISTS 409, OUT_OF_RANGE and INVALID_ARGUMENT 400). Request bodies are checked
//! strictly against the swagger shapes (no unknown fields, int64 as strings): a wrong shape is a
//! 400 and is recorded, so a test sees it. Every request is recorded in order.
//!
//! It can be stopped and restarted on the same port with its state kept (the GameServer
//! resource outlives a sidecar restart), or made to hang (accept, never answer).
#![allow(dead_code, reason = "each test file uses a part of the fake")]

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde_json::{Map, Value, json};

/// One request as the fake saw it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seen {
    pub method: String,
    pub path: String,
    pub body: String,
    /// The status the fake answered (0: it hung).
    pub status: u16,
    /// What the `on_shutdown` probe said when this was `POST /shutdown`.
    pub note: Option<String>,
}

impl Seen {
    /// `"POST /ready"`.
    pub fn line(&self) -> String {
        format!("{} {}", self.method, self.path)
    }
}

#[derive(Default)]
struct State {
    name: String,
    state: String,
    labels: BTreeMap<String, String>,
    annotations: BTreeMap<String, String>,
    lists: BTreeMap<String, (i64, Vec<String>)>,
    counters: BTreeMap<String, (i64, i64)>,
    log: Vec<Seen>,
    watchers: Vec<TcpStream>,
    on_shutdown: Option<Box<dyn Fn() -> String + Send>>,
}

struct Running {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

/// The fake sidecar.
pub struct FakeSdk {
    port: u16,
    state: Arc<Mutex<State>>,
    hang: Arc<AtomicBool>,
    running: Mutex<Option<Running>>,
}

impl FakeSdk {
    /// Starts on a free port with a `players` List (capacity `players`) and a `sessions`
    /// Counter declared, as `deploy/fleet.yaml` declares them, in state `Scheduled`.
    pub fn start(players: i64) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let mut state = State {
            name: "deferred-engine-x7k2p".into(),
            state: "Scheduled".into(),
            ..State::default()
        };
        state.lists.insert("players".into(), (players, Vec::new()));
        state.counters.insert("sessions".into(), (0, 1000));
        let fake = Self {
            port,
            state: Arc::new(Mutex::new(state)),
            hang: Arc::new(AtomicBool::new(false)),
            running: Mutex::new(None),
        };
        fake.serve(listener);
        fake
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    fn serve(&self, listener: TcpListener) {
        let stop = Arc::new(AtomicBool::new(false));
        let (state, hang, flag) = (self.state.clone(), self.hang.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            for conn in listener.incoming() {
                if flag.load(Ordering::SeqCst) {
                    break;
                }
                let Ok(conn) = conn else { continue };
                let (state, hang, flag) = (state.clone(), hang.clone(), flag.clone());
                std::thread::spawn(move || handle(conn, &state, &hang, &flag));
            }
        });
        *self.running.lock().unwrap() = Some(Running { stop, thread });
    }

    /// The sidecar goes away: the port is closed and every open watch stream cut.
    pub fn stop(&self) {
        let Some(r) = self.running.lock().unwrap().take() else {
            return;
        };
        r.stop.store(true, Ordering::SeqCst);
        let _ = TcpStream::connect(("127.0.0.1", self.port));
        r.thread.join().unwrap();
        for w in self.state.lock().unwrap().watchers.drain(..) {
            let _ = w.shutdown(std::net::Shutdown::Both);
        }
    }

    /// The sidecar comes back on the same port, with the state it had.
    pub fn restart(&self) {
        let mut tries = 0;
        let listener = loop {
            match TcpListener::bind(("127.0.0.1", self.port)) {
                Ok(l) => break l,
                Err(e) => {
                    tries += 1;
                    assert!(tries < 100, "rebinding port {}: {e}", self.port);
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
        };
        self.serve(listener);
    }

    /// While set, requests are read and recorded but never answered.
    pub fn hang(&self, on: bool) {
        self.hang.store(on, Ordering::SeqCst);
    }

    /// Sets the GameServer state and tells every watcher.
    pub fn push_state(&self, state: &str) {
        let mut s = self.state.lock().unwrap();
        s.state = state.into();
        broadcast(&mut s);
    }

    /// Sets an annotation (not pushed: the next change carries it, as an allocation does).
    pub fn set_annotation(&self, key: &str, value: &str) {
        self.state
            .lock()
            .unwrap()
            .annotations
            .insert(key.into(), value.into());
    }

    /// Sends raw bytes as one watch message line (a broken sidecar).
    pub fn push_raw(&self, line: &str) {
        let mut s = self.state.lock().unwrap();
        let chunk = chunk(&format!("{line}\n"));
        s.watchers.retain_mut(|w| w.write_all(&chunk).is_ok());
    }

    pub fn watchers(&self) -> usize {
        self.state.lock().unwrap().watchers.len()
    }

    pub fn state(&self) -> String {
        self.state.lock().unwrap().state.clone()
    }

    pub fn labels(&self) -> BTreeMap<String, String> {
        self.state.lock().unwrap().labels.clone()
    }

    /// A List's capacity and values.
    pub fn list(&self, name: &str) -> Option<(i64, Vec<String>)> {
        self.state.lock().unwrap().lists.get(name).cloned()
    }

    /// Replaces a List's values behind the server's back (drift while it could not see).
    pub fn set_list_values(&self, name: &str, values: &[&str]) {
        let mut s = self.state.lock().unwrap();
        let l = s.lists.get_mut(name).expect("declared list");
        l.1 = values.iter().map(|v| v.to_string()).collect();
    }

    /// A Counter's count and capacity.
    pub fn counter(&self, name: &str) -> Option<(i64, i64)> {
        self.state.lock().unwrap().counters.get(name).copied()
    }

    pub fn log(&self) -> Vec<Seen> {
        self.state.lock().unwrap().log.clone()
    }

    /// `"METHOD path"` of every request so far.
    pub fn lines(&self) -> Vec<String> {
        self.log().iter().map(Seen::line).collect()
    }

    pub fn clear_log(&self) {
        self.state.lock().unwrap().log.clear();
    }

    /// Runs `probe` when `POST /shutdown` arrives and records what it says.
    pub fn on_shutdown(&self, probe: impl Fn() -> String + Send + 'static) {
        self.state.lock().unwrap().on_shutdown = Some(Box::new(probe));
    }

    /// Waits until `f` holds (30 s at most).
    pub fn wait(&self, what: &str, mut f: impl FnMut(&Self) -> bool) {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while !f(self) {
            assert!(
                std::time::Instant::now() < deadline,
                "the fake sidecar never saw {what}; requests: {:?}",
                self.lines()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for FakeSdk {
    fn drop(&mut self) {
        self.stop();
    }
}

fn game_server(s: &State) -> Value {
    let lists: Map<String, Value> = s
        .lists
        .iter()
        .map(|(k, (cap, values))| {
            (
                k.clone(),
                json!({ "capacity": cap.to_string(), "values": values }),
            )
        })
        .collect();
    let counters: Map<String, Value> = s
        .counters
        .iter()
        .map(|(k, (count, cap))| {
            (
                k.clone(),
                json!({ "count": count.to_string(), "capacity": cap.to_string() }),
            )
        })
        .collect();
    json!({
        "object_meta": {
            "name": s.name,
            "namespace": "default",
            "uid": "5f1a9c3e-0000-4000-8000-000000000001",
            "resource_version": "1",
            "generation": "1",
            "creation_timestamp": "1767225600",
            "labels": s.labels,
            "annotations": s.annotations,
        },
        "spec": { "health": { "disabled": false, "period_seconds": 5, "failure_threshold": 3, "initial_delay_seconds": 10 } },
        "status": {
            "state": s.state,
            "address": "127.0.0.1",
            "ports": [{ "name": "game", "port": 7777 }],
            "counters": counters,
            "lists": lists,
        }
    })
}

fn chunk(data: &str) -> Vec<u8> {
    let mut out = format!("{:x}\r\n", data.len()).into_bytes();
    out.extend_from_slice(data.as_bytes());
    out.extend_from_slice(b"\r\n");
    out
}

fn broadcast(s: &mut State) {
    let msg = chunk(&format!("{}\n", json!({ "result": game_server(s) })));
    s.watchers.retain_mut(|w| w.write_all(&msg).is_ok());
}

fn rpc_error(status: u16, code: i64, message: &str) -> (u16, String) {
    (
        status,
        json!({ "code": code, "message": message, "details": [] }).to_string(),
    )
}

/// The body as an object with exactly the allowed fields (`int64` ones as strings).
fn strict_body(
    body: &str,
    allowed: &[&str],
    int64: &[&str],
    required: &[&str],
) -> Result<Map<String, Value>, (u16, String)> {
    let bad = |why: String| rpc_error(400, 3, &why);
    let v: Value = serde_json::from_str(body).map_err(|e| bad(format!("invalid JSON: {e}")))?;
    let o = v
        .as_object()
        .ok_or_else(|| bad("body is not an object".into()))?;
    for (k, v) in o {
        if !allowed.contains(&k.as_str()) {
            return Err(bad(format!("unknown field {k:?}")));
        }
        if int64.contains(&k.as_str()) && v.as_str().is_none_or(|s| s.parse::<i64>().is_err()) {
            return Err(bad(format!("{k} must be an int64 string, got {v}")));
        }
    }
    for r in required {
        if !o.contains_key(*r) {
            return Err(bad(format!("missing {r}")));
        }
    }
    Ok(o.clone())
}

fn int(o: &Map<String, Value>, k: &str) -> Option<i64> {
    o.get(k)
        .and_then(Value::as_str)
        .and_then(|s| s.parse().ok())
}

fn handle(mut conn: TcpStream, state: &Mutex<State>, hang: &AtomicBool, stop: &AtomicBool) {
    let _ = conn.set_read_timeout(Some(Duration::from_secs(5)));
    let mut reader = BufReader::new(conn.try_clone().unwrap());
    let mut first = String::new();
    if reader.read_line(&mut first).is_err() || first.is_empty() {
        return;
    }
    let mut parts = first.split_whitespace();
    let method = parts.next().unwrap_or("").to_string();
    let path = parts.next().unwrap_or("").to_string();
    let mut len = 0usize;
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h).is_err() || h == "\r\n" || h.is_empty() {
            break;
        }
        if let Some((k, v)) = h.split_once(':')
            && k.eq_ignore_ascii_case("content-length")
        {
            len = v.trim().parse().unwrap_or(0);
        }
    }
    let mut body = vec![0u8; len];
    if reader.read_exact(&mut body).is_err() {
        return;
    }
    let body = String::from_utf8_lossy(&body).into_owned();
    if hang.load(Ordering::SeqCst) {
        state.lock().unwrap().log.push(Seen {
            method,
            path,
            body,
            status: 0,
            note: None,
        });
        while hang.load(Ordering::SeqCst) && !stop.load(Ordering::SeqCst) {
            std::thread::sleep(Duration::from_millis(20));
        }
        return;
    }
    let mut s = state.lock().unwrap();
    if method == "GET" && path == "/watch/gameserver" {
        s.log.push(Seen {
            method,
            path,
            body,
            status: 200,
            note: None,
        });
        let mut head =
            b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n"
                .to_vec();
        head.extend(chunk(&format!(
            "{}\n",
            json!({ "result": game_server(&s) })
        )));
        if conn.write_all(&head).is_ok() {
            s.watchers.push(conn);
        }
        return;
    }
    let mut note = None;
    let (status, reply) = route(&mut s, &method, &path, &body, &mut note);
    s.log.push(Seen {
        method,
        path,
        body,
        status,
        note,
    });
    drop(s);
    let _ = conn.write_all(
        format!(
            "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
            reply.len()
        )
        .as_bytes(),
    );
}

fn route(
    s: &mut State,
    method: &str,
    path: &str,
    body: &str,
    note: &mut Option<String>,
) -> (u16, String) {
    let empty = || (200, "{}".to_string());
    match (method, path) {
        ("POST", "/ready" | "/health" | "/shutdown" | "/allocate") => {
            if let Err(e) = strict_body(body, &[], &[], &[]) {
                return e;
            }
            let next = match path {
                "/ready" => Some("Ready"),
                "/shutdown" => Some("Shutdown"),
                "/allocate" => Some("Allocated"),
                _ => None,
            };
            if path == "/shutdown" {
                *note = s.on_shutdown.as_ref().map(|f| f());
            }
            if let Some(next) = next {
                s.state = next.into();
                broadcast(s);
            }
            empty()
        }
        ("POST", "/reserve") => match strict_body(body, &["seconds"], &["seconds"], &[]) {
            Ok(_) => {
                s.state = "Reserved".into();
                broadcast(s);
                empty()
            }
            Err(e) => e,
        },
        ("PUT", "/metadata/label" | "/metadata/annotation") => {
            let o = match strict_body(body, &["key", "value"], &[], &["key", "value"]) {
                Ok(o) => o,
                Err(e) => return e,
            };
            let (Some(k), Some(v)) = (
                o.get("key").and_then(Value::as_str),
                o.get("value").and_then(Value::as_str),
            ) else {
                return rpc_error(400, 3, "key and value are strings");
            };
            let key = format!("agones.dev/sdk-{k}");
            if path == "/metadata/label" {
                s.labels.insert(key, v.into());
            } else {
                s.annotations.insert(key, v.into());
            }
            broadcast(s);
            empty()
        }
        ("GET", "/gameserver") => (200, game_server(s).to_string()),
        _ => beta(s, method, path, body),
    }
}

/// The Beta Counters and Lists.
fn beta(s: &mut State, method: &str, path: &str, body: &str) -> (u16, String) {
    if let Some(rest) = path.strip_prefix("/v1beta1/lists/") {
        let (name, verb) = match rest.split_once(':') {
            Some((n, v)) => (n.to_string(), Some(v)),
            None => (rest.to_string(), None),
        };
        let Some((cap, values)) = s.lists.get_mut(&name) else {
            return rpc_error(404, 5, &format!("NOT_FOUND. {name} List not found"));
        };
        let list = |name: &str, cap: i64, values: &[String]| {
            json!({ "name": name, "capacity": cap.to_string(), "values": values }).to_string()
        };
        return match (method, verb) {
            ("GET", None) => (200, list(&name, *cap, values)),
            ("POST", Some(verb @ ("addValue" | "removeValue"))) => {
                let o = match strict_body(body, &["value"], &[], &["value"]) {
                    Ok(o) => o,
                    Err(e) => return e,
                };
                let Some(v) = o.get("value").and_then(Value::as_str) else {
                    return rpc_error(400, 3, "value is a string");
                };
                let at = values.iter().position(|x| x == v);
                match (verb, at) {
                    ("addValue", Some(_)) => {
                        return rpc_error(
                            409,
                            6,
                            &format!("ALREADY_EXISTS. Value: {v} already in List: {name}"),
                        );
                    }
                    ("addValue", None) if values.len() as i64 >= *cap => {
                        return rpc_error(
                            400,
                            11,
                            &format!(
                                "OUT_OF_RANGE. No available capacity. Current Capacity: {cap}"
                            ),
                        );
                    }
                    ("addValue", None) => values.push(v.to_string()),
                    (_, None) => {
                        return rpc_error(
                            404,
                            5,
                            &format!("NOT_FOUND. Value: {v} not found in List: {name}"),
                        );
                    }
                    (_, Some(i)) => {
                        values.remove(i);
                    }
                }
                let reply = list(&name, *cap, values);
                broadcast(s);
                (200, reply)
            }
            ("PATCH", None) => {
                let o = match strict_body(body, &["capacity", "values"], &["capacity"], &[]) {
                    Ok(o) => o,
                    Err(e) => return e,
                };
                if let Some(c) = int(&o, "capacity") {
                    if !(0..=1000).contains(&c) {
                        return rpc_error(400, 11, "OUT_OF_RANGE. capacity");
                    }
                    *cap = c;
                    values.truncate(c as usize);
                }
                if let Some(v) = o.get("values") {
                    let Some(a) = v.as_array() else {
                        return rpc_error(400, 3, "values is an array");
                    };
                    *values = a
                        .iter()
                        .filter_map(|x| x.as_str().map(String::from))
                        .collect();
                }
                let reply = list(&name, *cap, values);
                broadcast(s);
                (200, reply)
            }
            _ => rpc_error(405, 12, "method not allowed"),
        };
    }
    if let Some(name) = path.strip_prefix("/v1beta1/counters/") {
        let name = name.to_string();
        let Some((count, cap)) = s.counters.get_mut(&name) else {
            return rpc_error(404, 5, &format!("NOT_FOUND. {name} Counter not found"));
        };
        let counter = |count: i64, cap: i64| {
            json!({ "name": name, "count": count.to_string(), "capacity": cap.to_string() })
                .to_string()
        };
        return match method {
            "GET" => (200, counter(*count, *cap)),
            "PATCH" => {
                let o = match strict_body(
                    body,
                    &["count", "capacity", "countDiff"],
                    &["count", "capacity", "countDiff"],
                    &[],
                ) {
                    Ok(o) => o,
                    Err(e) => return e,
                };
                let new_cap = int(&o, "capacity").unwrap_or(*cap);
                let mut new_count = int(&o, "count").unwrap_or(*count);
                new_count += int(&o, "countDiff").unwrap_or(0);
                if new_cap < 0 || !(0..=new_cap).contains(&new_count) {
                    return rpc_error(400, 11, "OUT_OF_RANGE. count out of [0, capacity]");
                }
                (*count, *cap) = (new_count, new_cap);
                let reply = counter(*count, *cap);
                broadcast(s);
                (200, reply)
            }
            _ => rpc_error(405, 12, "method not allowed"),
        };
    }
    rpc_error(404, 5, &format!("no route {method} {path}"))
}

/// `addr` of the fake, for `AGONES_SDK_HTTP_PORT`.
pub fn addr(fake: &FakeSdk) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], fake.port()))
}
