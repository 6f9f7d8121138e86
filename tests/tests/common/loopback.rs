//! Fixtures for the real QUIC loopback tests: a dedicated server on 127.0.0.1 with an ephemeral
//! port and its own state directory (so tests run in parallel), bots pinned to its fingerprint,
//! and a polling `eventually` for conditions that take real network time.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use engine_client::bot::{Bot, BotConfig, BotScript};
use engine_client::net::{ConnectConfig, SessionConfig};
use engine_server::net::host::HostConfig;
use engine_server::net::run::{LoopConfig, RunningServer, ServerError, ServerOptions};
use engine_server::net::tls::CertSource;
use engine_sim::world::WorldConfig;

/// A fresh, unique state directory for one test, removed when dropped.
pub struct StateDir(PathBuf);

impl std::ops::Deref for StateDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for StateDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub fn state_dir(test: &str) -> StateDir {
    let d = std::env::temp_dir().join(format!("engine-net-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    StateDir(d)
}

pub fn options(dir: &std::path::Path, bind: SocketAddr, host: HostConfig) -> ServerOptions {
    ServerOptions {
        bind,
        cert: CertSource::SelfSigned {
            state_dir: dir.to_path_buf(),
        },
        rendezvous: Some(dir.join("rendezvous")),
        host,
        run: LoopConfig::default(),
        io_threads: 1,
    }
}

pub fn start(dir: &std::path::Path, host: HostConfig, soldiers: bool) -> RunningServer {
    start_on(dir, SocketAddr::from(([127, 0, 0, 1], 0)), host, soldiers)
}

/// A server on `bind`. A restart on the address of a server that just shut down (the
/// reconnect tests) waits while the port is still taken, for up to 30 s, instead of failing on
/// the first try: the address is the point of those tests, and another process on the machine
/// may hold the ephemeral port for a moment.
pub fn start_on(
    dir: &std::path::Path,
    bind: SocketAddr,
    host: HostConfig,
    soldiers: bool,
) -> RunningServer {
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers,
        ..WorldConfig::default()
    };
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    loop {
        match RunningServer::start(&map, world.clone(), options(dir, bind, host.clone())) {
            Ok(server) => return server,
            Err(ServerError::Bind { source, .. })
                if source.kind() == std::io::ErrorKind::AddrInUse
                    && std::time::Instant::now() < deadline =>
            {
                std::thread::sleep(Duration::from_millis(100));
            }
            Err(e) => panic!("server on {bind} does not start: {e}"),
        }
    }
}

pub fn connect_config(server: &RunningServer, name: &str) -> ConnectConfig {
    let mut c = ConnectConfig::new(server.addr());
    c.fingerprint = Some(server.fingerprint());
    c.session = SessionConfig {
        name: name.into(),
        ..SessionConfig::default()
    };
    c
}

pub fn bot(server: &RunningServer, name: &str, script: BotScript) -> Bot {
    Bot::start(BotConfig::new(connect_config(server, name), script)).expect("bot starts")
}

/// Polls `f` every 10 ms until it is true or `timeout` passes; returns whether it became true.
pub async fn eventually(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        if f() {
            return true;
        }
        if tokio::time::Instant::now() >= deadline {
            return false;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}
