//! The `server` binary run as an operator runs it, for the process tests: start it, read its
//! ready line and console replies, signal it, wait for it; plain HTTP `GET`s for /metrics.
#![allow(dead_code, reason = "each test file uses a part of the helpers")]
#![allow(
    clippy::disallowed_methods,
    reason = "process tests wait on real time for a real server"
)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use engine_protocol::messages::Fingerprint;

pub const BIN: &str = env!("CARGO_BIN_EXE_server");
/// The deadline of every wait for a state: generous, because these tests share a small
/// machine with others; a wait returns as soon as its state is reached.
pub const T: Duration = Duration::from_secs(30);

/// Polls `f` every 20 ms until it gives a value or `T` passes.
pub fn wait_for<V>(mut f: impl FnMut() -> Option<V>) -> Option<V> {
    let deadline = Instant::now() + T;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("engine-ops-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub struct Proc {
    pub child: Child,
    pub stdin: Option<ChildStdin>,
    pub out: Receiver<String>,
    pub err: Arc<Mutex<String>>,
}

pub fn lines(r: impl Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for l in BufReader::new(r).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    rx
}

pub fn start(dir: &Path, extra: &[&str]) -> Proc {
    start_with_env(dir, extra, &[])
}

/// [`start`] with environment variables (`AGONES_SDK_HTTP_PORT`).
pub fn start_with_env(dir: &Path, extra: &[&str], env: &[(&str, String)]) -> Proc {
    let mut cmd = Command::new(BIN);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.current_dir(dir)
        .args(["--bind", "127.0.0.1:0", "--no-advertise", "--state-dir"])
        .arg(dir.join("state"));
    if !extra.contains(&"--metrics-addr") {
        cmd.args(["--metrics-addr", "off"]);
    }
    let mut child = cmd
        .args(extra)
        .env("RUST_LOG", "info")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("server binary starts");
    let out = lines(child.stdout.take().unwrap());
    let err = Arc::new(Mutex::new(String::new()));
    let errs = lines(child.stderr.take().unwrap());
    let sink = err.clone();
    std::thread::spawn(move || {
        for l in errs {
            let mut s = sink.lock().unwrap();
            s.push_str(&l);
            s.push('\n');
        }
    });
    Proc {
        stdin: child.stdin.take(),
        child,
        out,
        err,
    }
}

impl Proc {
    pub fn line(&self, pred: impl Fn(&str) -> bool, what: &str) -> String {
        loop {
            match self.out.recv_timeout(T) {
                Ok(l) if pred(&l) => return l,
                Ok(_) => {}
                Err(_) => {
                    std::thread::sleep(Duration::from_millis(300));
                    panic!("no {what} on stdout; stderr:\n{}", self.err.lock().unwrap())
                }
            }
        }
    }

    pub fn ready(&self) -> Ready {
        let l = self.line(|l| l.starts_with("ready "), "ready line");
        let field = |k: &str| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix(k))
                .unwrap_or_else(|| panic!("{k} in {l}"))
                .to_string()
        };
        Ready {
            addr: field("addr=").parse().unwrap(),
            fingerprint: field("fingerprint=").parse().unwrap(),
            metrics: field("metrics="),
            line: l,
        }
    }

    pub fn send(&mut self, line: &str) {
        let s = self.stdin.as_mut().unwrap();
        writeln!(s, "{line}").unwrap();
        s.flush().unwrap();
    }

    pub fn term(&self) {
        let ok = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
    }

    pub fn wait(&mut self, timeout: Duration) -> i32 {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s.code().unwrap_or(-1);
            }
            assert!(
                Instant::now() < deadline,
                "server did not exit; stderr:\n{}",
                self.err.lock().unwrap()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn stderr_has(&self, needle: &str, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.err.lock().unwrap().contains(needle) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub struct Ready {
    pub addr: SocketAddr,
    pub fingerprint: Fingerprint,
    pub metrics: String,
    pub line: String,
}

pub fn get(addr: &str, path: &str) -> (u16, String) {
    try_get(addr, path).unwrap_or_else(|| panic!("GET {path} from {addr} failed"))
}

/// `GET path`: status and body, or None if nothing answers.
pub fn try_get(addr: &str, path: &str) -> Option<(u16, String)> {
    let mut s = TcpStream::connect(addr).ok()?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let status = text.split(' ').nth(1)?.parse().ok()?;
    let body = text.split_once("\r\n\r\n")?.1.to_string();
    Some((status, body))
}

pub fn checkpoints(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("state/checkpoints"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|e| e == "ckpt"));
    v.sort();
    v
}

pub fn tick_of(p: &Path) -> u64 {
    let n = p.file_stem().unwrap().to_str().unwrap();
    n.trim_start_matches("checkpoint-").parse().unwrap()
}
