//! The dedicated server in real time: loads the TLS identity, binds the quinn endpoint on a tokio
//! runtime, and runs the host on its own tick thread — network events are handled as they
//! arrive, ticks run on the fixed-step schedule with bounded catch-up, output goes back out
//! after every batch. `RunningServer` is what the binary and the loopback tests start and stop.
//!
//! This is one of the two places allowed to read the clock (the other is the client shell).

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use engine_content::MapData;
use engine_protocol::messages::Fingerprint;
use thiserror::Error;
use tracing::{info, warn};

use super::endpoint::{
    AcceptConfig, ConnHandle, EndpointStats, NetEvent, accept_loop, bind_server, transport_config,
};
use super::host::{ConnId, Host, HostConfig, Transmit};
use super::tls::{CertSource, TlsError, advertise, load_identity, server_config};
use engine_sim::events::Event;
use engine_sim::tick::{FixedStep, TickStats};
use engine_sim::world::{WorldConfig, WorldError};

/// How the tick loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Step as fast as possible instead of in real time.
    pub fast: bool,
    pub max_catch_up: u32,
    /// Stop after this many ticks.
    pub ticks: Option<u64>,
    /// Log tick statistics this often (None: never).
    pub report_every: Option<Duration>,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            fast: false,
            max_catch_up: 5,
            ticks: None,
            report_every: None,
        }
    }
}

/// Code the tick loop calls on its own thread with the host locked: operations (metrics,
/// console, checkpoints, the shutdown countdown) and soak instrumentation (the `engine-soak` invariant checks).
/// `now` is the loop's time since it started.
pub trait LoopHook: Send {
    /// After every tick: the world's events and how long the tick took.
    fn after_tick(&mut self, host: &mut Host, events: &[Event], took: Duration, now: Duration) {
        let _ = (host, events, took, now);
    }
    /// Just before `after_tick`: how the tick's time split between the simulation (session
    /// deadlines, inputs, the world's step) and replication (snapshots and events out).
    fn tick_split(&mut self, simulate: Duration, replicate: Duration) {
        let _ = (simulate, replicate);
    }
    /// Once per loop pass, after the due ticks and network events. `true` stops the server
    /// (the goodbyes go out after `before_shutdown`).
    fn poll(&mut self, host: &mut Host, now: Duration) -> bool {
        let _ = (host, now);
        false
    }
    /// The server is stopping (a stop request, the tick limit or `poll`), before the goodbyes.
    fn before_shutdown(&mut self, host: &mut Host, now: Duration) {
        let _ = (host, now);
    }
}

/// The hook of a plain server: nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoHook;

impl LoopHook for NoHook {}

/// Everything the dedicated server needs besides the map.
#[derive(Debug, Clone)]
pub struct ServerOptions {
    pub bind: SocketAddr,
    pub cert: CertSource,
    /// Directory to write the local fingerprint file to (None: do not advertise).
    pub rendezvous: Option<PathBuf>,
    pub host: HostConfig,
    pub run: LoopConfig,
    /// Tokio worker threads for the network I/O.
    pub io_threads: usize,
}

#[derive(Debug, Error)]
pub enum ServerError {
    #[error(transparent)]
    Tls(#[from] TlsError),
    #[error(transparent)]
    World(#[from] WorldError),
    #[error("cannot bind UDP {addr}: {source} (is another server running on that port?)")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
}

/// A server running on its own threads.
#[derive(Debug)]
pub struct RunningServer {
    addr: SocketAddr,
    fingerprint: Fingerprint,
    rendezvous_file: Option<PathBuf>,
    host: Arc<Mutex<Host>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    endpoint: quinn::Endpoint,
    runtime: Option<tokio::runtime::Runtime>,
    stats: Arc<EndpointStats>,
}

/// Sets the stop flag of a running server (from a signal handler, another thread).
#[derive(Debug, Clone)]
pub struct StopHandle(Arc<AtomicBool>);

impl StopHandle {
    pub fn stop(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

impl RunningServer {
    /// Loads the identity, builds the world, binds and starts the threads.
    pub fn start(
        map: &MapData,
        world: WorldConfig,
        options: ServerOptions,
    ) -> Result<Self, ServerError> {
        let host = Host::new(map, world, options.host.clone())?;
        Self::start_with_host(host, options)
    }

    /// Starts around a prepared host (tests and benchmarks build their own worlds).
    pub fn start_with_host(host: Host, options: ServerOptions) -> Result<Self, ServerError> {
        Self::start_with_hook(host, options, Box::new(NoHook))
    }

    /// Starts around a prepared host with a hook the tick loop calls (see [`LoopHook`]).
    pub fn start_with_hook(
        host: Host,
        options: ServerOptions,
        mut hook: Box<dyn LoopHook>,
    ) -> Result<Self, ServerError> {
        let identity = load_identity(&options.cert)?;
        let s = options.host.session;
        let server = server_config(&identity, transport_config(s.idle_timeout, s.keep_alive))?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(options.io_threads.max(1))
            .thread_name("net-io")
            .enable_all()
            .build()
            .map_err(ServerError::Runtime)?;
        let stats = Arc::new(EndpointStats::default());
        let endpoint = {
            let _guard = runtime.enter();
            bind_server(server, options.bind, stats.clone()).map_err(|source| {
                ServerError::Bind {
                    addr: options.bind,
                    source,
                }
            })?
        };
        let addr = endpoint.local_addr().map_err(|source| ServerError::Bind {
            addr: options.bind,
            source,
        })?;
        let rendezvous_file = match &options.rendezvous {
            Some(dir) => match advertise(dir, addr.port(), &identity.fingerprint) {
                Ok(p) => Some(p),
                Err(e) => {
                    warn!(error = %e, "could not write the local fingerprint file");
                    None
                }
            },
            None => None,
        };
        let (tx, rx) = std::sync::mpsc::channel();
        let accept = AcceptConfig {
            max_connections: options.host.max_clients as usize * 2 + 16,
            handshake_timeout: s.handshake_timeout,
            close_linger: s.close_linger,
            limits: options.host.limits,
        };
        runtime.spawn(accept_loop(endpoint.clone(), tx, accept, stats.clone()));
        let host = Arc::new(Mutex::new(host));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (host, stop, stats) = (host.clone(), stop.clone(), stats.clone());
            let run = options.run;
            let linger = s.close_linger;
            std::thread::Builder::new()
                .name("tick".into())
                .spawn(move || tick_loop(&host, rx, &stop, run, linger, &stats, hook.as_mut()))
                .map_err(ServerError::Runtime)?
        };
        Ok(Self {
            addr,
            fingerprint: identity.fingerprint,
            rendezvous_file,
            host,
            stop,
            thread: Some(thread),
            endpoint,
            runtime: Some(runtime),
            stats,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn fingerprint(&self) -> Fingerprint {
        self.fingerprint
    }

    /// The local fingerprint file written, if any.
    pub fn rendezvous_file(&self) -> Option<&PathBuf> {
        self.rendezvous_file.as_ref()
    }

    pub fn stop_handle(&self) -> StopHandle {
        StopHandle(self.stop.clone())
    }

    pub fn endpoint_stats(&self) -> &EndpointStats {
        &self.stats
    }

    /// The shell's counters, shared (the metrics endpoint renders them).
    pub fn endpoint_stats_shared(&self) -> Arc<EndpointStats> {
        self.stats.clone()
    }

    /// Locks the host (briefly: the tick thread waits meanwhile).
    pub fn host(&self) -> MutexGuard<'_, Host> {
        self.host.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Whether the tick thread has finished (tick limit reached or stopped).
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Blocks until the tick thread ends (a tick limit, or `StopHandle::stop`), then shuts down.
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.finish();
    }

    /// Says goodbye to every client, waits for the goodbyes to go out, and stops.
    pub fn shutdown(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.finish();
    }

    fn finish(&mut self) {
        if let Some(rt) = self.runtime.take() {
            let endpoint = self.endpoint.clone();
            // A runtime can be neither blocked on nor dropped from inside another runtime (the
            // caller may be async): wind it down on a thread of its own.
            let winder = std::thread::spawn(move || {
                rt.block_on(async {
                    let idle = endpoint.wait_idle();
                    let _ = tokio::time::timeout(Duration::from_secs(1), idle).await;
                    endpoint.close(quinn::VarInt::from_u32(1), b"server shutting down");
                });
                rt.shutdown_timeout(Duration::from_millis(200));
            });
            let _ = winder.join();
        }
        if let Some(f) = self.rendezvous_file.take() {
            let _ = std::fs::remove_file(f);
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.finish();
    }
}

fn lock(host: &Mutex<Host>) -> MutexGuard<'_, Host> {
    host.lock().unwrap_or_else(|p| p.into_inner())
}

fn apply(
    host: &mut Host,
    handles: &mut BTreeMap<ConnId, ConnHandle>,
    now: Duration,
    event: NetEvent,
) {
    match event {
        NetEvent::Connected { conn, handle } => {
            if let Some(size) = handle.max_datagram_size() {
                host.handle_max_datagram(conn, size);
            }
            info!(conn, peer = %handle.remote_address(), "connection");
            handles.insert(conn, handle);
            host.handle_connect(conn, now);
        }
        NetEvent::Stream { conn, bytes } => host.handle_stream(conn, now, &bytes),
        NetEvent::Datagram { conn, bytes } => host.handle_datagram(conn, now, &bytes),
        NetEvent::Lost { conn, reason } => {
            host.handle_disconnect(conn, now, reason);
            handles.remove(&conn);
        }
    }
}

fn flush(
    host: &mut Host,
    handles: &BTreeMap<ConnId, ConnHandle>,
    stats: &EndpointStats,
    now: Duration,
) {
    let limit = host.config().session.max_stream_backlog;
    for (conn, h) in handles {
        if let Some(size) = h.max_datagram_size() {
            host.handle_max_datagram(*conn, size);
        }
        if h.backlog() > limit {
            host.kick(*conn, now, "client does not read its control stream");
        }
    }
    while let Some(t) = host.poll_transmit() {
        match t {
            Transmit::Stream { conn, bytes } => {
                if let Some(h) = handles.get(&conn) {
                    h.write(bytes);
                }
            }
            Transmit::Datagram { conn, bytes } => {
                if !handles.get(&conn).is_some_and(|h| h.send_datagram(bytes)) {
                    stats.datagrams_unsent.fetch_add(1, Ordering::Relaxed);
                }
            }
            Transmit::Close { conn, reason } => {
                if let Some(h) = handles.get(&conn) {
                    h.close(reason);
                }
            }
        }
    }
}

#[allow(
    clippy::disallowed_methods,
    reason = "the real-time tick loop is where the server reads the clock"
)]
fn tick_loop(
    host: &Mutex<Host>,
    rx: std::sync::mpsc::Receiver<NetEvent>,
    stop: &AtomicBool,
    run: LoopConfig,
    linger: Duration,
    stats: &EndpointStats,
    hook: &mut dyn LoopHook,
) {
    let tick_rate = lock(host).world().config.tick_rate;
    let step = Duration::from_secs_f64(1.0 / tick_rate as f64);
    let mut clock = FixedStep::new(step, run.max_catch_up);
    let mut tick_stats = TickStats::new(step);
    let mut slow_ticks = super::slow_ticks::SlowTicks::new(&lock(host).stats());
    let mut handles = BTreeMap::new();
    let start = Instant::now();
    let mut last_report = Instant::now();
    let mut ticks = 0u64;
    loop {
        let now = start.elapsed();
        {
            let mut h = lock(host);
            while let Ok(ev) = rx.try_recv() {
                apply(&mut h, &mut handles, now, ev);
            }
            let stopping = stop.load(Ordering::SeqCst)
                || run.ticks.is_some_and(|n| ticks >= n)
                || hook.poll(&mut h, now);
            if stopping {
                hook.before_shutdown(&mut h, now);
                h.shutdown(now);
                flush(&mut h, &handles, stats, start.elapsed());
                drop(h);
                drain_until_gone(host, &rx, &mut handles, start, linger, stats);
                return;
            }
            let due = if run.fast { 1 } else { clock.advance(now) };
            if clock.dropped() > 0 {
                warn!(
                    dropped_ticks = clock.take_dropped(),
                    "server stalled: backlog beyond the catch-up bound was dropped"
                );
            }
            for _ in 0..due {
                let began = Instant::now();
                let at = start.elapsed();
                let events = h.simulate(at);
                let simulated = began.elapsed();
                h.replicate_if_due(at);
                let took = began.elapsed();
                tick_stats.record(took);
                if let Some(n) = slow_ticks.record(
                    h.tick(),
                    took,
                    simulated,
                    &h.stats(),
                    events.len(),
                    h.players(),
                    step,
                    start.elapsed(),
                ) {
                    warn!(
                        tick = n.tick,
                        took_us = n.took.as_micros() as u64,
                        simulate_us = n.simulate.as_micros() as u64,
                        replicate_us = n.replicate().as_micros() as u64,
                        joins = n.joins,
                        leaves = n.leaves,
                        map_changes = n.map_changes,
                        snapshot = n.snapshot,
                        events = n.events,
                        players = n.players,
                        "slow tick: over twice the tick budget"
                    );
                }
                hook.tick_split(simulated, took.saturating_sub(simulated));
                hook.after_tick(&mut h, &events, took, start.elapsed());
                for e in &events {
                    if let Event::MatchOver { winner, frags } = e {
                        info!(?winner, frags, "match over");
                    }
                }
                ticks += 1;
            }
            if due == 0 {
                h.handle_timeout(now);
            }
            flush(&mut h, &handles, stats, start.elapsed());
            if let Some(every) = run.report_every
                && last_report.elapsed() >= every
            {
                let s = tick_stats.summary();
                let slow = slow_ticks.take_slowest().unwrap_or_default();
                info!(
                    tick = h.tick(),
                    players = h.players(),
                    p50_us = s.p50_us,
                    p99_us = s.p99_us,
                    max_us = s.max_us,
                    over_budget = s.over_budget,
                    slowest_tick = slow.tick,
                    slowest_simulate_us = slow.simulate.as_micros() as u64,
                    slowest_replicate_us = slow.replicate().as_micros() as u64,
                    slowest_joins = slow.joins,
                    slowest_leaves = slow.leaves,
                    slowest_snapshot = slow.snapshot,
                    slowest_events = slow.events,
                    "tick statistics"
                );
                tick_stats.reset_window();
                last_report = Instant::now();
            }
        }
        if run.fast {
            continue;
        }
        let wait = clock.until_next(start.elapsed());
        match rx.recv_timeout(wait) {
            Ok(ev) => {
                let mut h = lock(host);
                apply(&mut h, &mut handles, start.elapsed(), ev);
                flush(&mut h, &handles, stats, start.elapsed());
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                std::thread::sleep(wait);
            }
        }
    }
}

#[allow(
    clippy::disallowed_methods,
    reason = "the real-time tick loop is where the server reads the clock"
)]
fn drain_until_gone(
    host: &Mutex<Host>,
    rx: &std::sync::mpsc::Receiver<NetEvent>,
    handles: &mut BTreeMap<ConnId, ConnHandle>,
    start: Instant,
    linger: Duration,
    stats: &EndpointStats,
) {
    let deadline = Instant::now() + linger + Duration::from_millis(200);
    while !handles.is_empty() && Instant::now() < deadline {
        if let Ok(ev) = rx.recv_timeout(Duration::from_millis(10)) {
            let mut h = lock(host);
            apply(&mut h, handles, start.elapsed(), ev);
            flush(&mut h, handles, stats, start.elapsed());
        }
        let mut h = lock(host);
        h.handle_timeout(start.elapsed());
        flush(&mut h, handles, stats, start.elapsed());
    }
}
