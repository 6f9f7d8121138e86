//! The hostile-peer suite driven by an independent QUIC implementation: `tests/peers/
//! aioquic_peer.py` (Python aioquic, which shares no code with quinn or our protocol crate)
//! plays wrong ALPN, oversized datagrams and stream frames, input sequence abuse and a stream
//! flood against a real in-process server, while a legitimate bot plays on. The script reports
//! JSON; this test checks it against the server's counters.
//!
//! Needs the virtual environment `scripts/test.sh` creates (`ENGINE_VENV`, default
//! `/var/tmp/engine-venv`, with aioquic installed); without it the test fails and says how to
//! create it.

#[path = "common/hostile.rs"]
mod hostile;
#[path = "common/loopback.rs"]
mod loopback;

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use engine_client::bot::BotScript;
use engine_protocol::messages::{ClientCommand, PROTOCOL_VERSION};
use engine_server::net::limits::NetLimits;
use hostile::{host, info, load};
use loopback::{bot, eventually, start, state_dir};

const VENV_HELP: &str = "python3 -m venv /var/tmp/engine-venv && \
     /var/tmp/engine-venv/bin/pip install aioquic==1.9.3 (or run scripts/test.sh)";

fn python() -> PathBuf {
    let venv = std::env::var_os("ENGINE_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/var/tmp/engine-venv"));
    let py = venv.join("bin").join("python3");
    let ok = Command::new(&py)
        .args(["-c", "import aioquic"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "{} cannot import aioquic: the aioquic peer needs its virtual environment. Create it \
         with: {VENV_HELP}",
        py.display()
    );
    py
}

fn script() -> PathBuf {
    let dir = std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    PathBuf::from(dir).join("peers").join("aioquic_peer.py")
}

async fn next_line(rx: &mut tokio::sync::mpsc::UnboundedReceiver<String>) -> String {
    tokio::time::timeout(Duration::from_secs(30), rx.recv())
        .await
        .ok()
        .flatten()
        .expect("the peer reports")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_independent_quic_stack_cannot_hurt_the_server() {
    let py = python();
    let dir = state_dir("hostile-aioquic");
    let server = start(&dir, host(NetLimits::default()), false);
    let b = bot(
        &server,
        "legit",
        BotScript::Constant(vec![ClientCommand::Move {
            forward: 1.0,
            strafe: 0.0,
            run: false,
        }]),
    );
    b.wait_joined(Duration::from_secs(10)).await.unwrap();
    let stats = server.endpoint_stats();
    let mut child = Command::new(&py)
        .arg(script())
        .args(["--host", "127.0.0.1", "--port"])
        .arg(server.addr().port().to_string())
        .arg("--fingerprint")
        .arg(server.fingerprint().to_string())
        .args(["--protocol-version", &PROTOCOL_VERSION.to_string()])
        .arg("--pause")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("the peer starts");
    let mut stdin = child.stdin.take().unwrap();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    let stdout = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    // Paused after the sequence abuse, with the connection still open: its input counters.
    let line = next_line(&mut rx).await;
    assert!(line.contains("\"checkpoint\": \"sequence\""), "{line}");
    assert!(
        eventually(Duration::from_secs(5), || info(&server, "aioquic-seq")
            .is_some_and(|c| c.input.datagrams == 9))
        .await,
        "the nine input datagrams arrived"
    );
    let s = info(&server, "aioquic-seq").unwrap().input;
    assert_eq!(
        (s.frames_accepted, s.frames_duplicate, s.frames_stale),
        (4, 4, 3),
        "each sequence number applied once; replays and the far future are stale: {s:?}"
    );
    assert!(s.frames_missing >= 900, "{s:?}");
    stdin.write_all(b"go\n").unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&next_line(&mut rx).await).expect("the report is JSON");
    let _ = child.wait();
    eprintln!("aioquic peer: {report}");

    // Wrong ALPN: the handshake fails on both sides.
    assert_eq!(report["wrong_alpn"]["refused"], true, "{report}");
    assert!(load(&stats.handshakes_failed) >= 1);
    // Oversized datagrams are dropped without closing; an oversized frame closes (code 6).
    let o = &report["oversized"];
    assert_eq!(o["open_after_datagrams"], true, "{report}");
    assert_eq!(o["frame_close"]["error_code"], 6, "{report}");
    assert_eq!(load(&stats.datagrams_oversized), 30, "{report}");
    // Streams beyond the server's grant: the connection ends with a transport error.
    let f = &report["stream_flood"];
    assert_eq!(f["opened"], 25, "{report}");
    assert_eq!(
        f["close"]["error_code"], 4,
        "STREAM_LIMIT_ERROR from the server: {report}"
    );
    assert!(load(&stats.transport_errors) >= 1);
    // Nobody from the peer is left, the legitimate bot plays on.
    assert!(
        eventually(Duration::from_secs(5), || server.host().players() == 1).await,
        "only the legitimate player remains"
    );
    let before = b.record().frames.len();
    assert!(
        eventually(Duration::from_secs(5), || b.record().frames.len()
            >= before + 10)
        .await
    );
    b.stop().await;
}
