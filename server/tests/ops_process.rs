//! The `server` binary as an operator runs it: the ready line, /metrics /healthz /readyz, the
//! stdin console, SIGTERM → countdown → clients told → final checkpoint → exit 0, `kill -9` and
//! `--resume`, a corrupt newest checkpoint falling back to the previous one, configuration
//! errors naming the key, Agones against a fake SDK server, a 10 s SIGSTOP stall.
#![allow(
    clippy::disallowed_methods,
    reason = "process tests wait on real time for a real server"
)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use engine_netclient::bot::{Bot, BotConfig, BotScript};
use engine_netclient::net::ConnectConfig;
use engine_protocol::messages::DisconnectReason;

mod common;
use common::fake_sdk::FakeSdk;
use common::process::*;

#[test]
fn ready_line_metrics_console_and_sigterm_countdown() {
    let dir = temp_dir("serve");
    // Port 0: the server binds a free port itself and names it in the ready line (on another
    // loopback address: the configuration refuses a `metrics_addr` equal to `bind`, which is
    // 127.0.0.1:0).
    let mut p = start(
        &dir,
        &[
            "--metrics-addr",
            "127.0.0.2:0",
            "--shutdown-countdown-s",
            "5",
            "--bots",
            "2",
        ],
    );
    let ready = p.ready();
    assert!(ready.line.contains("map=arena.glb"), "{}", ready.line);
    assert!(ready.line.contains("tick_rate=60"), "{}", ready.line);
    let metrics = ready
        .metrics
        .strip_prefix("http://")
        .unwrap_or_else(|| panic!("an http address in {}", ready.line));
    let bound: SocketAddr = metrics.parse().unwrap();
    assert!(
        bound.ip() == std::net::Ipv4Addr::new(127, 0, 0, 2) && bound.port() != 0,
        "{}",
        ready.line
    );

    // A real client joins, to hear the countdown.
    let rt = tokio::runtime::Runtime::new().unwrap();
    let bot = rt.block_on(async {
        let mut c = ConnectConfig::new(ready.addr);
        c.fingerprint = Some(ready.fingerprint);
        c.reconnect = false;
        let bot = Bot::start(BotConfig::new(c, BotScript::Idle)).unwrap();
        bot.wait_joined(T).await.unwrap();
        bot
    });

    // The metrics catch up with the joined player and the ticks run (the exporter is
    // refreshed periodically: wait for the state, not for a time).
    let ticks = |body: &str| -> u64 {
        body.lines()
            .find_map(|l| l.strip_prefix("engine_tick_seconds_count "))
            .expect("the tick count is exported")
            .parse()
            .unwrap()
    };
    let mut last = String::new();
    let body = wait_for(|| {
        let (status, body) = get(metrics, "/metrics");
        assert_eq!(status, 200);
        let caught_up = ticks(&body) > 30 && body.contains("engine_players 1");
        last.clone_from(&body);
        caught_up.then_some(body)
    })
    .unwrap_or_else(|| panic!("the metrics never showed 30 ticks and 1 player:\n{last}"));
    assert!(body.contains("engine_entities"), "{body}");
    // Health judges recent tick times (a busy machine can make it fail for a moment): the
    // state to reach is healthy.
    let mut health = (0, String::new());
    assert!(
        wait_for(|| {
            health = get(metrics, "/healthz");
            (health == (200, "ok\n".into())).then_some(())
        })
        .is_some(),
        "never healthy: {health:?}"
    );
    assert_eq!(get(metrics, "/readyz"), (200, "ready\n".into()));
    assert_eq!(get(metrics, "/nope").0, 404);

    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(s.contains("1 players"), "{s}");
    p.send("frobnicate now");
    p.line(|l| l.contains("unknown command `frobnicate`"), "help");
    p.line(|l| l.contains("shutdown cancel"), "help text");
    p.send("say hello players");
    p.line(|l| l.contains("said to 1 players"), "say reply");

    p.term();
    // Not ready while counting down, and the process still runs (it answers): the countdown
    // lasts 5 s (long enough that a stalled test thread still sees it), then the final
    // checkpoint is written; polled from the moment of the signal.
    let deadline = Instant::now() + T;
    loop {
        match try_get(metrics, "/readyz") {
            Some((503, _)) => break,
            Some(other) if Instant::now() < deadline => {
                assert_eq!(other.0, 200, "{other:?}");
                std::thread::sleep(Duration::from_millis(10));
            }
            other => panic!(
                "/readyz never said 503 while shutting down: {other:?}; stderr:\n{}",
                p.err.lock().unwrap()
            ),
        }
    }
    assert_eq!(p.wait(T), 0);
    let record = rt.block_on(bot.stop());
    let notices: Vec<&str> = record.notices.iter().map(|(_, t)| t.as_str()).collect();
    assert!(notices.contains(&"hello players"), "{notices:?}");
    assert!(
        notices
            .iter()
            .any(|t| t.starts_with("server shutting down in 5 s") && t.contains("SIGTERM")),
        "{notices:?}"
    );
    assert!(
        record
            .closes
            .iter()
            .any(|(r, by_peer)| *r == DisconnectReason::ServerShutdown && *by_peer),
        "{:?}",
        record.closes
    );
    assert!(!checkpoints(&dir).is_empty(), "final checkpoint written");
    assert!(p.err.lock().unwrap().contains("final checkpoint"));
}

#[test]
fn console_map_switch_kick_checkpoint_and_shutdown_cancel_as_an_operator_uses_them() {
    let dir = temp_dir("map-switch");
    // A second, different map: the arena with one name changed (a space in the JSON chunk
    // becomes '_'), so its digest differs.
    let mut bytes = engine_content::DEFAULT_MAP_GLB.to_vec();
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let space = bytes[20..20 + json_len]
        .iter()
        .position(|&b| b == b' ')
        .expect("a space in a name");
    bytes[20 + space] = b'_';
    let other = dir.join("arena-b.glb");
    std::fs::write(&other, &bytes).unwrap();
    let new_digest = engine_content::load_map_file(&other).unwrap().digest_hex();
    let old_digest = engine_content::default_map_ref().digest_hex();
    assert_ne!(new_digest, old_digest);
    let truncated = dir.join("broken.glb");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();

    let mut p = start(&dir, &[]);
    let ready = p.ready();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let bot = rt.block_on(async {
        let mut c = ConnectConfig::new(ready.addr);
        c.fingerprint = Some(ready.fingerprint);
        let bot = Bot::start(BotConfig::new(c, BotScript::Idle)).unwrap();
        bot.wait_joined(T).await.unwrap();
        bot
    });
    // Files that cannot be played are refused and the world stays.
    p.send("map /nonexistent/nowhere.glb");
    p.line(
        |l| l.contains("cannot load map") && l.contains("staying on arena.glb"),
        "refusal",
    );
    p.send(&format!("map {}", truncated.display()));
    p.line(
        |l| l.contains("cannot load map") && l.contains("staying on arena.glb"),
        "refusal",
    );
    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(
        s.contains("map arena.glb") && s.contains("1 players"),
        "{s}"
    );

    p.send(&format!("map {}", other.display()));
    p.line(
        |l| l.contains("switched to") && l.contains("arena-b.glb"),
        "switch reply",
    );
    // The player is told why, reconnects by itself and is welcomed on the new map.
    let deadline = Instant::now() + T;
    loop {
        let r = bot.record();
        if r.welcomes.len() >= 2 {
            let w = r.welcomes.last().unwrap();
            assert_eq!(w.map_digest, new_digest, "{w:?}");
            assert!(w.map.contains("arena-b.glb"), "{w:?}");
            assert!(
                r.closes.iter().any(|(reason, by_peer)| matches!(
                    reason,
                    DisconnectReason::MapChange { .. }
                ) && *by_peer),
                "{:?}",
                r.closes
            );
            break;
        }
        drop(r);
        assert!(
            Instant::now() < deadline,
            "the player did not rejoin on the new map"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(s.contains("arena-b.glb") && s.contains("1 players"), "{s}");
    let client = p.line(
        |l| l.trim_start().starts_with("client "),
        "the status's client line",
    );
    let id: u32 = client.split_whitespace().nth(1).unwrap().parse().unwrap();

    // kick: the player hears why (it reconnects by itself afterwards).
    p.send(&format!("kick {id} camping"));
    p.line(
        |l| l.contains(&format!("kicked client {id}: camping")),
        "kick reply",
    );
    let deadline = Instant::now() + T;
    while !bot.record().closes.iter().any(|(r, by_peer)| {
        matches!(r, DisconnectReason::Kicked { detail } if detail.contains("camping")) && *by_peer
    }) {
        assert!(Instant::now() < deadline, "the kick never arrived");
        std::thread::sleep(Duration::from_millis(50));
    }
    p.send("kick 999999");
    p.line(|l| l.contains("no client 999999"), "unknown client");

    // checkpoint: written to the state directory.
    let before = checkpoints(&dir).last().cloned();
    p.send("checkpoint");
    p.line(
        |l| l.contains("checkpoint of tick") && l.contains("queued"),
        "checkpoint reply",
    );
    let deadline = Instant::now() + T;
    while checkpoints(&dir).last().cloned() == before {
        assert!(Instant::now() < deadline, "no checkpoint file");
        std::thread::sleep(Duration::from_millis(50));
    }

    // shutdown with a delay and a reason, cancelled; then a short one that runs out.
    p.send("shutdown 60 maintenance");
    p.line(
        |l| l.contains("shutting down in 60 s: maintenance"),
        "shutdown reply",
    );
    p.send("shutdown cancel");
    p.line(|l| l.contains("shutdown cancelled"), "cancel reply");
    p.send("shutdown cancel");
    p.line(|l| l.contains("no shutdown pending"), "nothing to cancel");
    p.send("shutdown 1 done testing");
    assert_eq!(p.wait(T), 0);
    rt.block_on(bot.stop());
}

#[test]
fn kill_9_then_resume_and_a_corrupt_checkpoint_falls_back() {
    let dir = temp_dir("resume");
    let mut p = start(&dir, &["--checkpoint-interval-s", "1", "--bots", "2"]);
    p.ready();
    let deadline = Instant::now() + T;
    while checkpoints(&dir).len() < 3 {
        assert!(Instant::now() < deadline, "no checkpoints");
        std::thread::sleep(Duration::from_millis(100));
    }
    p.child.kill().unwrap(); // SIGKILL: no goodbye, no final checkpoint.
    p.child.wait().unwrap();
    let files = checkpoints(&dir);
    let newest = tick_of(files.last().unwrap());

    let mut q = start(&dir, &["--resume", "--checkpoint-interval-s", "0"]);
    q.ready();
    assert!(
        q.stderr_has(&format!("resumed from checkpoint tick {newest}"), T),
        "{}",
        q.err.lock().unwrap()
    );
    q.send("status");
    let s = q.line(|l| l.starts_with("tick "), "status");
    let tick: u64 = s[5..].split(' ').next().unwrap().parse().unwrap();
    assert!(tick >= newest, "resumed at {tick}, checkpoint {newest}");
    q.child.kill().unwrap();
    q.child.wait().unwrap();

    // Truncate the newest checkpoint: the previous good one is used, with a message.
    let files = checkpoints(&dir);
    let newest = files.last().unwrap().clone();
    let bytes = std::fs::read(&newest).unwrap();
    std::fs::write(&newest, &bytes[..bytes.len() / 2]).unwrap();
    let previous = tick_of(&files[files.len() - 2]);
    let r = start(&dir, &["--resume", "--checkpoint-interval-s", "0"]);
    r.ready();
    assert!(r.stderr_has("rejected", T), "{}", r.err.lock().unwrap());
    assert!(r.err.lock().unwrap().contains("truncated"));
    assert!(
        r.stderr_has(&format!("resumed from checkpoint tick {previous}"), T),
        "{}",
        r.err.lock().unwrap()
    );
}

#[test]
fn invalid_configuration_refuses_to_start_naming_the_key() {
    let dir = temp_dir("config");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args(["--tick-rate", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("`tick_rate`"), "{err}");

    std::fs::write(dir.join("server.toml"), "tick_rate = 60\nmax_playerz = 3\n").unwrap();
    let out = Command::new(BIN).current_dir(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("server.toml:2:"), "{err}");
    assert!(err.contains("max_playerz"), "{err}");

    let out = Command::new(BIN)
        .arg("--print-default-config")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("tick_rate = 60"), "{text}");
    assert!(text.contains("# "), "commented");
}

#[test]
fn agones_sees_ready_health_and_shutdown() {
    let dir = temp_dir("agones");
    let sdk = FakeSdk::start(16);
    let mut p = start_with_env(
        &dir,
        &["--orchestrator", "agones", "--shutdown-countdown-s", "0"],
        &[("AGONES_SDK_HTTP_PORT", sdk.port().to_string())],
    );
    p.ready();
    sdk.wait("a health ping", |f| {
        f.lines().iter().any(|l| l == "POST /health")
    });
    assert_eq!(sdk.lines()[0], "POST /ready");
    p.term();
    assert_eq!(p.wait(T), 0);
    let lines = sdk.lines();
    assert_eq!(
        lines.last().map(String::as_str),
        Some("POST /shutdown"),
        "{lines:?}"
    );
    assert_eq!(sdk.state(), "Shutdown");
    assert!(
        sdk.log().iter().all(|r| r.status != 400),
        "a request the swagger does not allow: {:?}",
        sdk.log()
    );
}

/// The clock jumps under the server (a VM suspended, SIGSTOP): after a 10 s stall the tick
/// loop runs its bounded catch-up and drops the rest of the backlog, saying so, rather than
/// simulating ten seconds at once; nothing is simulated twice, and a player whose idle timeout
/// allows the stall stays connected and in the game.
#[cfg(unix)]
#[test]
fn a_ten_second_stall_is_caught_up_within_its_bound_and_the_player_stays() {
    let dir = temp_dir("stall");
    let mut p = start(
        &dir,
        &[
            "--metrics-addr",
            "127.0.0.2:0",
            "--idle-timeout-s",
            "30",
            "--shutdown-countdown-s",
            "0",
        ],
    );
    let ready = p.ready();
    let metrics = ready.metrics.strip_prefix("http://").unwrap().to_string();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let bot = rt.block_on(async {
        let mut c = ConnectConfig::new(ready.addr);
        c.fingerprint = Some(ready.fingerprint);
        c.reconnect = false;
        c.session.idle_timeout = Duration::from_secs(30);
        let bot = Bot::start(BotConfig::new(c, BotScript::Idle)).unwrap();
        bot.wait_joined(T).await.unwrap();
        bot
    });
    let ticks = || -> u64 {
        get(&metrics, "/metrics")
            .1
            .lines()
            .find_map(|l| l.strip_prefix("engine_tick_seconds_count "))
            .expect("the tick count is exported")
            .parse()
            .unwrap()
    };
    wait_for(|| (ticks() > 60).then_some(())).expect("ticks run");
    let signal = |sig: &str| {
        let ok = Command::new("kill")
            .args([sig, &p.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
    };
    let (t0, w0) = (ticks(), Instant::now());
    signal("-STOP");
    std::thread::sleep(Duration::from_secs(10));
    signal("-CONT");
    assert!(
        p.stderr_has("server stalled", T),
        "no stall warning; stderr:\n{}",
        p.err.lock().unwrap()
    );
    std::thread::sleep(Duration::from_secs(2));
    let (t1, elapsed) = (ticks(), w0.elapsed().as_secs_f64());
    let ran = t1 - t0;
    // Awake for `elapsed - 10` s at 60 Hz, plus at most 5 catch-up ticks (and the exporter's
    // refresh): far fewer than the 60 Hz × elapsed a loop replaying the stall would run.
    let awake = ((elapsed - 10.0) * 60.0).max(0.0);
    assert!(
        (ran as f64) < awake + 5.0 + 60.0 && ran > 30,
        "{ran} ticks in {elapsed:.1} s with a 10 s stall"
    );
    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(s.contains("1 players"), "{s}");
    assert!(bot.record().closes.is_empty(), "{:?}", bot.record().closes);
    rt.block_on(bot.stop());
    p.term();
    assert_eq!(p.wait(T), 0);
}

/// Demos as an operator records them: `--record FILE` from the start, `record` status,
/// `record stop`, `record start` into the state directory with a notice in it, `record stop`;
/// an existing file is refused, and both files are whole demos a client plays; /metrics
/// follows the recordings.
#[test]
fn the_operator_records_demos_from_the_flag_and_the_console() {
    let dir = temp_dir("record");
    let boot = dir.join("boot.edemo");
    let mut p = start(
        &dir,
        &[
            "--bots",
            "2",
            "--record",
            boot.to_str().unwrap(),
            "--metrics-addr",
            "127.0.0.1:0",
        ],
    );
    let ready = p.ready();
    let metrics = ready.metrics.trim_start_matches("http://").to_string();
    let metric = |name: &str| -> Option<u64> {
        get(&metrics, "/metrics")
            .1
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name} ")))
            .and_then(|v| v.parse().ok())
    };
    wait_for(|| {
        (metric("engine_recording_active") == Some(1)
            && metric("engine_recordings_total") == Some(1)
            && metric("engine_recording_bytes").is_some_and(|b| b > 0))
        .then_some(())
    })
    .expect("/metrics shows the recording");
    std::thread::sleep(Duration::from_millis(700));
    p.send("record");
    let s = p.line(|l| l.starts_with("recording "), "record status");
    assert!(s.contains("boot.edemo") && s.contains("records"), "{s}");
    p.send("record start");
    p.line(
        |l| l.contains("not recording: already recording"),
        "refused",
    );
    p.send("record stop");
    let s = p.line(|l| l.starts_with("stopped recording"), "stop reply");
    assert!(s.contains("boot.edemo"), "{s}");
    wait_for(|| (metric("engine_recording_active") == Some(0)).then_some(()))
        .expect("/metrics shows the recording stopped");
    assert_eq!(metric("engine_recordings_failed_total"), Some(0));
    assert_eq!(metric("engine_spectators"), Some(0));
    p.send(&format!("record start {}", boot.display()));
    p.line(
        |l| l.contains("not recording: cannot create demo"),
        "exists",
    );
    p.send("record start");
    let s = p.line(|l| l.starts_with("recording a demo to"), "start reply");
    let second = PathBuf::from(s.trim_start_matches("recording a demo to ").trim());
    assert!(second.starts_with(dir.join("state")), "{second:?}");
    std::thread::sleep(Duration::from_millis(300));
    p.send("say recorded notice");
    p.line(|l| l.contains("said to"), "say reply");
    std::thread::sleep(Duration::from_millis(300));
    p.send("shutdown 0 done");
    assert_eq!(p.wait(T), 0);
    for (file, notice) in [(&boot, false), (&second, true)] {
        let bytes = std::fs::read(file).unwrap();
        let demo = engine_protocol::demo::Demo::parse(&bytes).unwrap();
        assert_eq!(demo.damage, None, "{file:?}");
        assert!(demo.records.len() >= 5, "{file:?}: {}", demo.records.len());
        assert!(demo.records[0].keyframe);
        let mut reader = engine_protocol::messages::FrameReader::new(
            engine_protocol::messages::MAX_SERVER_MESSAGE,
        );
        for r in &demo.records {
            reader.push(&r.stream);
        }
        let mut notices = Vec::new();
        while let Ok(Some(m)) = reader.next_message::<engine_protocol::messages::ServerMsg>() {
            if let engine_protocol::messages::ServerMsg::Notice { text, .. } = m {
                notices.push(text);
            }
        }
        assert_eq!(
            notices.iter().any(|t| t == "recorded notice"),
            notice,
            "{file:?}: {notices:?}"
        );
        let mut player = engine_netclient::demo::DemoPlayer::new(demo).unwrap();
        player.seek(f64::from(player.span().1));
        let mut out = Vec::new();
        player.entities(&mut out);
        assert!(out.len() >= 2, "the bots are in it: {out:?}");
    }
}
