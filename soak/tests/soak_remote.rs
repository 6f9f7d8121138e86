//! A soak aimed at a server that is already running (issue 21, part 2): the test starts the
//! `server` binary with `--soak-invariants`, then `soak run --target` against it. A clean
//! server passes with its verdict in the report; one that plants a fault (`--plant-fault`)
//! fails the soak through its own metrics, the violation named. Tick timings are not judged
//! (see `soak_process.rs`).
#![allow(
    clippy::disallowed_methods,
    reason = "a process test waits on real processes"
)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

mod common;

use common::{BIN, temp_dir};

/// The workspace's `server` binary, built beside this test by `cargo nextest run --workspace`
/// (or `cargo build -p engine-server`).
fn server_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(Path::parent).unwrap();
    let bin = dir.join("server");
    assert!(
        bin.is_file(),
        "no server binary at {} (build it: cargo build -p engine-server)",
        bin.display()
    );
    bin
}

struct Server {
    child: Child,
    addr: String,
    fingerprint: String,
    metrics: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts a server on loopback with the soak invariants on, and reads its ready line.
fn server(dir: &Path, extra: &[&str]) -> Server {
    let mut child = Command::new(server_bin())
        .current_dir(dir)
        .args(["--bind", "127.0.0.1:0", "--no-advertise", "--metrics-addr"])
        .args(["127.0.0.1:0", "--soak-invariants", "--state-dir"])
        .arg(dir.join("state"))
        .args(extra)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    let line = out
        .lines()
        .map_while(Result::ok)
        .find(|l| l.starts_with("ready "))
        .expect("the server's ready line");
    let field = |k: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(k))
            .unwrap_or_else(|| panic!("{k} in {line}"))
            .to_string()
    };
    Server {
        addr: field("addr="),
        fingerprint: field("fingerprint="),
        metrics: field("metrics="),
        child,
    }
}

/// A script whose expectations a remote soak judges on what the bot sees of itself: it moves
/// (passes), its feet stay low (passes), ground contact is not visible from a client (void),
/// and with `reach_far` a point 500 m away it never gets near (fails).
fn script(dir: &Path, reach_far: bool) -> std::path::PathBuf {
    let far = if reach_far {
        "expect near 500 500 within 1\n"
    } else {
        ""
    };
    let path = dir.join(format!("remote-{reach_far}.txt"));
    std::fs::write(
        &path,
        format!(
            "name remote\ngoto 0 -13 run timeout 15s\nexpect moved 2 in 3s\nexpect height below \
             2 for 1s\nexpect on_ground\n{far}repeat {{\n  run 1 0 1s\n  turn 180\n}}\n"
        ),
    )
    .unwrap();
    path
}

fn soak(
    dir: &Path,
    s: &Server,
    name: &str,
    script: &Path,
) -> (std::process::Output, serde_json::Value) {
    let report = dir.join(format!("{name}.json"));
    let out = Command::new(BIN)
        .current_dir(dir)
        .args([
            "run",
            "--bots",
            "2",
            "--duration",
            "20s",
            "--churn",
            "0",
            "--script",
        ])
        .arg(script)
        .args(["--target", &s.addr, "--cert-hash", &s.fingerprint])
        .args(["--target-metrics", &s.metrics, "--out-dir", name])
        .args(["--max-tick-p99", "1000", "--max-tick", "1000", "--report"])
        .arg(&report)
        .output()
        .unwrap();
    let json = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (out, json)
}

#[test]
fn a_remote_soak_takes_the_servers_verdict_and_fails_on_its_planted_fault() {
    let dir = temp_dir("remote");
    std::fs::create_dir_all(dir.join("clean")).unwrap();
    std::fs::create_dir_all(dir.join("faulty")).unwrap();

    let clean = server(&dir.join("clean"), &[]);
    let (out, json) = soak(&dir, &clean, "clean-run", &script(&dir, false));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("server    "),
        "the summary has the server's side: {stdout}"
    );
    assert_eq!(json["target"].as_str(), Some(clean.addr.as_str()));
    let v = &json["server_verdict"];
    assert_eq!(v["violations"].as_u64(), Some(0), "{json}");
    // Two bots for 20 s at 60 Hz: thousands of character checks on the server.
    assert!(v["checks"].as_u64().unwrap() > 1000, "{json}");
    // The server's ticks and heap, read from its metrics.
    assert!(json["ticks"].as_u64().unwrap() > 600, "{json}");
    assert!(json["tick_p99_ms"].as_f64().unwrap() > 0.0, "{json}");
    assert!(
        json["heap_samples"].as_array().unwrap().len() >= 3,
        "{json}"
    );
    assert!(json["series"].as_array().unwrap().len() >= 3, "{json}");
    // The bots' expectations, judged on what each saw of itself: two pass, one is void.
    let e = &json["expectations"];
    assert_eq!(e["started"].as_u64(), Some(6), "{json}");
    assert_eq!(e["passed"].as_u64(), Some(4), "{json}");
    assert_eq!(e["voided"].as_u64(), Some(2), "{json}");
    assert_eq!(e["failed"].as_u64(), Some(0), "{json}");
    drop(clean);

    // The fault: 7 s after the server started, a player is lifted out of the map.
    let faulty = server(&dir.join("faulty"), &["--plant-fault", "420"]);
    let (out, json) = soak(&dir, &faulty, "faulty-run", &script(&dir, true));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("FAIL"), "{stdout}");
    assert!(stdout.contains("fell below the map"), "{stdout}");
    let v = &json["server_verdict"];
    assert!(v["violations"].as_u64().unwrap() >= 1, "{json}");
    assert!(v["by_kind"]["below_map"].as_u64() == Some(1), "{json}");
    // And the bots' own unreachable expectation, named with its line.
    assert!(
        stdout.contains("failed `expect near 500 500 within 1` (") && stdout.contains(":6)"),
        "{stdout}"
    );
    assert_eq!(json["expectations"]["failed"].as_u64(), Some(2), "{json}");
    assert!(
        json["failures"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f.as_str().unwrap().contains("broke")),
        "{json}"
    );
}
