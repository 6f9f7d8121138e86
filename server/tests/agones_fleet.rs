//! The server in an Agones fleet, against the fake SDK sidecar (`common/fake_sdk.rs`, the REST
//! shapes of `../shared/agones/`): allocation noticed within a second and its map applied,
//! the `players` List following joins, leaves and kicks exactly, the List re-synced after the
//! sidecar restarts, unhealthy while the sidecar hangs, and the drain order on Shutdown.
#![allow(
    clippy::disallowed_methods,
    reason = "process tests wait on real time for a real server"
)]

mod common;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use common::fake_sdk::FakeSdk;
use common::process::*;
use engine_netclient::bot::{Bot, BotConfig, BotScript};
use engine_netclient::net::ConnectConfig;
use engine_protocol::messages::DisconnectReason;

/// A server under the fake sidecar, its metrics on 127.0.0.2.
fn agones_server(dir: &std::path::Path, sdk: &FakeSdk, extra: &[&str]) -> (Proc, Ready, String) {
    let mut args = vec!["--orchestrator", "agones", "--metrics-addr", "127.0.0.2:0"];
    args.extend_from_slice(extra);
    let p = start_with_env(
        dir,
        &args,
        &[("AGONES_SDK_HTTP_PORT", sdk.port().to_string())],
    );
    let ready = p.ready();
    let metrics = ready.metrics.trim_start_matches("http://").to_string();
    sdk.wait("the watch stream open", |f| f.watchers() > 0);
    (p, ready, metrics)
}

/// The value of one exported series (`name{labels}` as written).
fn metric(metrics: &str, series: &str) -> Option<String> {
    get(metrics, "/metrics")
        .1
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{series} ")).map(str::to_string))
}

fn join(rt: &tokio::runtime::Runtime, ready: &Ready) -> (Bot, u32) {
    rt.block_on(async {
        let mut c = ConnectConfig::new(ready.addr);
        c.fingerprint = Some(ready.fingerprint);
        c.reconnect = false;
        let bot = Bot::start(BotConfig::new(c, BotScript::Idle)).unwrap();
        let id = bot.wait_joined(T).await.unwrap().client;
        (bot, id)
    })
}

fn ids(set: &BTreeSet<u32>) -> BTreeSet<String> {
    set.iter().map(u32::to_string).collect()
}

fn listed(sdk: &FakeSdk) -> BTreeSet<String> {
    let (_, values) = sdk.list("players").unwrap();
    let set: BTreeSet<String> = values.iter().cloned().collect();
    assert_eq!(
        set.len(),
        values.len(),
        "duplicates in the list: {values:?}"
    );
    set
}

#[test]
fn allocation_is_noticed_within_a_second_and_configures_the_match() {
    let dir = temp_dir("agones-alloc");
    // A second map in the working directory (the maps directory without `--map`).
    let mut bytes = engine_content::DEFAULT_MAP_GLB.to_vec();
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let space = bytes[20..20 + json_len]
        .iter()
        .position(|&b| b == b' ')
        .unwrap();
    bytes[20 + space] = b'_';
    std::fs::write(dir.join("arena-b.glb"), &bytes).unwrap();

    let sdk = FakeSdk::start(16);
    let (mut p, _ready, metrics) = agones_server(&dir, &sdk, &[]);
    let state = |s: &str| metric(&metrics, &format!("engine_agones_state{{state=\"{s}\"}}"));
    wait_for(|| (state("Ready").as_deref() == Some("1")).then_some(()))
        .expect("/metrics shows Ready");

    // A broken message on the stream is counted and changes nothing.
    sdk.push_raw("{\"result\": {\"status\": ");
    wait_for(|| {
        (metric(&metrics, "engine_agones_watch_malformed_total").as_deref() == Some("1"))
            .then_some(())
    })
    .expect("the malformed message is counted");
    assert_eq!(state("Ready").as_deref(), Some("1"));

    sdk.set_annotation("deferred-engine/map", "arena-b.glb");
    sdk.set_annotation("deferred-engine/mode", "ctf");
    let t0 = Instant::now();
    sdk.push_state("Allocated");
    while state("Allocated").as_deref() != Some("1") {
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "Allocated not noticed within 1 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(t0.elapsed() < Duration::from_secs(1), "{:?}", t0.elapsed());
    assert_eq!(state("Ready").as_deref(), Some("0"));
    assert!(p.stderr_has("allocated: switched to the requested map", T));
    assert!(p.stderr_has("deferred-engine/mode: unknown key", T));
    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(s.contains("arena-b.glb"), "{s}");
    assert!(s.contains("agones Allocated, sidecar up"), "{s}");

    // Reserve for maintenance, then Ready again.
    p.send("reserve 30");
    p.line(
        |l| l.contains("reserve this server for 30 s"),
        "reserve reply",
    );
    sdk.wait("Reserve", |f| f.state() == "Reserved");
    let reserve = sdk
        .log()
        .into_iter()
        .find(|r| r.path == "/reserve")
        .unwrap();
    assert_eq!(
        (reserve.body.as_str(), reserve.status),
        (r#"{"seconds":"30"}"#, 200)
    );
    wait_for(|| (state("Reserved").as_deref() == Some("1")).then_some(()))
        .expect("/metrics shows Reserved");
    p.send("unreserve");
    sdk.wait("Ready again", |f| f.state() == "Ready");
    p.send("shutdown 0 done");
    assert_eq!(p.wait(T), 0);
}

#[test]
fn the_players_list_follows_twenty_joins_and_leaves_with_churn_exactly() {
    let dir = temp_dir("agones-players");
    let sdk = FakeSdk::start(4); // the Fleet's capacity; the server sets its own max_players
    // All bots come from 127.0.0.1: lift the per-address limits for them.
    let (mut p, ready, _metrics) = agones_server(
        &dir,
        &sdk,
        &[
            "--max-players",
            "24",
            "--max-connections-per-ip",
            "64",
            "--handshakes-per-ip-per-s",
            "64",
        ],
    );
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut bots: Vec<(Bot, u32)> = Vec::new();
    let mut all = BTreeSet::new();
    let check = |sdk: &FakeSdk, truth: &BTreeSet<u32>, what: &str| {
        let want = ids(truth);
        sdk.wait(what, |f| {
            listed(f) == want && f.counter("sessions").map(|c| c.0) == Some(want.len() as i64)
        });
    };
    for _ in 0..20 {
        let b = join(&rt, &ready);
        all.insert(b.1);
        bots.push(b);
    }
    let mut truth: BTreeSet<u32> = bots.iter().map(|b| b.1).collect();
    check(&sdk, &truth, "the 20 players listed");
    assert_eq!(sdk.list("players").unwrap().0, 24, "capacity = max_players");
    assert_eq!(
        sdk.counter("sessions").unwrap().1,
        24 + 8,
        "players + spectators"
    );

    // Churn: 6 quit, 2 are kicked, 5 new join, 3 more quit.
    for _ in 0..6 {
        let (bot, id) = bots.remove(0);
        rt.block_on(bot.stop());
        truth.remove(&id);
    }
    for _ in 0..2 {
        let (bot, id) = bots.remove(0);
        p.send(&format!("kick {id} churn"));
        p.line(|l| l.contains(&format!("kicked client {id}")), "kick reply");
        truth.remove(&id);
        rt.block_on(bot.stop());
    }
    for _ in 0..5 {
        let b = join(&rt, &ready);
        truth.insert(b.1);
        all.insert(b.1);
        bots.push(b);
    }
    for _ in 0..3 {
        let (bot, id) = bots.pop().unwrap();
        rt.block_on(bot.stop());
        truth.remove(&id);
    }
    check(&sdk, &truth, "the list after the churn");
    assert_eq!(truth.len(), 14);

    // Exactly: every id added once and removed once at most, adds before removes, in order,
    // and no request the swagger does not allow.
    let log = sdk.log();
    for id in ids(&all) {
        let ops: Vec<&str> = log
            .iter()
            .filter(|r| r.path.starts_with("/v1beta1/lists/players:"))
            .filter(|r| r.body == format!("{{\"value\":\"{id}\"}}"))
            .map(|r| r.path.as_str())
            .collect();
        let left = !ids(&truth).contains(&id);
        let want: &[&str] = if left {
            &[
                "/v1beta1/lists/players:addValue",
                "/v1beta1/lists/players:removeValue",
            ]
        } else {
            &["/v1beta1/lists/players:addValue"]
        };
        assert_eq!(ops, want, "player {id}");
    }
    assert!(log.iter().all(|r| r.status != 400), "{log:?}");
    for (bot, _) in bots {
        rt.block_on(bot.stop());
    }
    p.send("shutdown 0 done");
    assert_eq!(p.wait(T), 0);
    assert_eq!(listed(&sdk), BTreeSet::new(), "emptied before Shutdown");
}

#[test]
fn the_list_resyncs_after_the_sidecar_restarts() {
    let dir = temp_dir("agones-resync");
    let sdk = FakeSdk::start(16);
    let (mut p, ready, metrics) = agones_server(&dir, &sdk, &[]);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut bots: Vec<(Bot, u32)> = (0..3).map(|_| join(&rt, &ready)).collect();
    let mut truth: BTreeSet<u32> = bots.iter().map(|b| b.1).collect();
    sdk.wait("3 players listed", |f| listed(f) == ids(&truth));

    sdk.stop();
    // While it is away: one leaves, two join; and the list drifts (a stale id appears).
    let (bot, id) = bots.remove(0);
    rt.block_on(bot.stop());
    truth.remove(&id);
    for _ in 0..2 {
        let b = join(&rt, &ready);
        truth.insert(b.1);
        bots.push(b);
    }
    let mut stale: Vec<String> = sdk.list("players").unwrap().1;
    stale.push("999999".into());
    let stale: Vec<&str> = stale.iter().map(String::as_str).collect();
    sdk.set_list_values("players", &stale);
    wait_for(|| {
        (metric(&metrics, "engine_agones_players_list_in_sync").as_deref() == Some("0"))
            .then_some(())
    })
    .expect("/metrics says the list is out of sync");
    sdk.clear_log();
    sdk.restart();

    sdk.wait("the list re-synced", |f| listed(f) == ids(&truth));
    let lines = sdk.lines();
    let first_get = lines
        .iter()
        .position(|l| l == "GET /v1beta1/lists/players")
        .expect("the list is read back");
    let first_fix = lines
        .iter()
        .position(|l| l.starts_with("POST /v1beta1/lists/players:"))
        .unwrap();
    assert!(first_get < first_fix, "read before fixing: {lines:?}");
    assert!(
        sdk.log()
            .iter()
            .any(|r| r.path.ends_with(":removeValue") && r.body.contains("999999")),
        "the stale id removed: {lines:?}"
    );
    wait_for(|| {
        (metric(&metrics, "engine_agones_players_list_in_sync").as_deref() == Some("1"))
            .then_some(())
    })
    .expect("/metrics says in sync again");
    let syncs: u64 = metric(&metrics, "engine_agones_list_syncs_total")
        .unwrap()
        .parse()
        .unwrap();
    assert!(syncs >= 2, "{syncs}");
    // And it keeps following afterwards.
    let (bot, id) = bots.remove(0);
    rt.block_on(bot.stop());
    truth.remove(&id);
    sdk.wait("a leave after the re-sync", |f| listed(f) == ids(&truth));
    for (bot, _) in bots {
        rt.block_on(bot.stop());
    }
    p.send("shutdown 0 done");
    assert_eq!(p.wait(T), 0);
}

#[test]
fn unhealthy_is_reported_while_the_sidecar_is_down() {
    let dir = temp_dir("agones-unhealthy");
    let sdk = FakeSdk::start(16);
    let (mut p, _ready, metrics) = agones_server(&dir, &sdk, &[]);
    let m = |name: &str| metric(&metrics, name);
    sdk.wait("a health ping", |f| {
        f.lines().iter().any(|l| l == "POST /health")
    });
    wait_for(|| (m("engine_agones_healthy").as_deref() == Some("1")).then_some(()))
        .expect("healthy while the sidecar answers");

    // The sidecar hangs: requests arrive and are never answered.
    sdk.hang(true);
    wait_for(|| (m("engine_agones_sidecar_up").as_deref() == Some("0")).then_some(()))
        .expect("/metrics says the sidecar is down");
    assert_eq!(m("engine_agones_healthy").as_deref(), Some("0"));
    assert!(p.stderr_has("unreachable for longer than the 2 s health period", T));
    p.send("status");
    let s = p.line(|l| l.starts_with("tick "), "status reply");
    assert!(
        s.contains("sidecar UNREACHABLE") && s.contains("unhealthy"),
        "{s}"
    );
    // Health is withheld from then on (only probes reach the sidecar), and the server lives.
    sdk.clear_log();
    std::thread::sleep(Duration::from_secs(5));
    let lines = sdk.lines();
    assert!(!lines.iter().any(|l| l == "POST /health"), "{lines:?}");
    assert!(
        lines.iter().any(|l| l == "GET /gameserver"),
        "probed: {lines:?}"
    );
    assert!(p.child.try_wait().unwrap().is_none(), "the server crashed");
    assert_eq!(
        get(&metrics, "/healthz").0,
        200,
        "the tick loop itself is fine"
    );

    sdk.hang(false);
    wait_for(|| (m("engine_agones_healthy").as_deref() == Some("1")).then_some(()))
        .expect("healthy again");
    assert_eq!(m("engine_agones_sidecar_up").as_deref(), Some("1"));
    sdk.wait("Health resumed", |f| {
        f.log()
            .iter()
            .any(|r| r.path == "/health" && r.status == 200)
    });
    assert!(p.stderr_has("Agones sidecar reachable again", T));
    p.send("shutdown 0 done");
    assert_eq!(p.wait(T), 0);
}

#[test]
fn drain_on_shutdown_tells_players_refuses_joins_checkpoints_then_calls_shutdown() {
    let dir = temp_dir("agones-drain");
    let sdk = FakeSdk::start(16);
    let ckpt_dir = dir.clone();
    sdk.on_shutdown(move || format!("checkpoints={}", checkpoints(&ckpt_dir).len()));
    let (mut p, ready, metrics) = agones_server(
        &dir,
        &sdk,
        &[
            "--shutdown-countdown-s",
            "3",
            "--checkpoint-interval-s",
            "0",
        ],
    );
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (bot, id) = join(&rt, &ready);
    sdk.wait("the player listed", |f| listed(f).contains(&id.to_string()));
    assert!(checkpoints(&dir).is_empty());
    assert_eq!(get(&metrics, "/readyz").0, 200);

    sdk.push_state("Shutdown");
    // Not ready and not accepting from the start of the countdown.
    wait_for(|| (get(&metrics, "/readyz").0 == 503).then_some(())).expect("/readyz 503");
    sdk.wait("the accepting label cleared", |f| {
        f.labels()
            .get("agones.dev/sdk-accepting")
            .map(String::as_str)
            == Some("false")
    });
    let late = rt.block_on(async {
        let mut c = ConnectConfig::new(ready.addr);
        c.fingerprint = Some(ready.fingerprint);
        c.reconnect = false;
        let late = Bot::start(BotConfig::new(c, BotScript::Idle)).unwrap();
        let joined = late.wait_joined(Duration::from_secs(2)).await;
        (late, joined)
    });
    assert!(late.1.is_err(), "a join during the drain was accepted");
    assert_eq!(p.wait(T), 0);
    let late = rt.block_on(late.0.stop());
    assert!(late.welcomes.is_empty());
    assert!(
        late.closes
            .iter()
            .any(|(r, _)| *r == DisconnectReason::ServerShutdown),
        "{:?}",
        late.closes
    );
    let record = rt.block_on(bot.stop());
    assert!(
        record
            .notices
            .iter()
            .any(|(_, t)| t == "server shutting down in 3 s: Agones Shutdown"),
        "{:?}",
        record.notices
    );

    let log = sdk.log();
    let at = |pred: &dyn Fn(&common::fake_sdk::Seen) -> bool, what: &str| {
        log.iter()
            .position(pred)
            .unwrap_or_else(|| panic!("no {what} in {:?}", sdk.lines()))
    };
    let label = at(
        &|r| r.path == "/metadata/label" && r.body.contains("\"false\""),
        "accepting=false",
    );
    let removed = at(
        &|r| r.path.ends_with(":removeValue") && r.body.contains(&format!("\"{id}\"")),
        "the player removed",
    );
    let shutdown = at(&|r| r.path == "/shutdown", "Shutdown");
    assert!(label < removed && removed < shutdown, "{:?}", sdk.lines());
    assert_eq!(shutdown, log.len() - 1, "Shutdown last: {:?}", sdk.lines());
    assert_eq!(
        log[shutdown].note.as_deref(),
        Some("checkpoints=1"),
        "the final checkpoint is on disk before Shutdown"
    );
}
