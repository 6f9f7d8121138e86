//! The game host: the world, its local bots, every connection's session, input validator and
//! replication view, driven without sockets. The network shell (or an in-memory test network)
//! feeds it connections, stream bytes, datagrams and transport losses through `handle_*`, calls
//! `step` once per tick, and writes out what `poll_transmit` returns.
//!
//! Owns admission (max clients, refused with a reason), the join (a player entity per client,
//! `Welcome`), routing of datagrams (inputs to the validator, acks to the snapshot history,
//! pings answered with pongs) and the tick: bots' and clients' inputs → `World::step` →
//! replication on snapshot ticks. Time is passed in.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::Duration;

use engine_content::MapData;
use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientDatagram, DisconnectReason, MAX_NOTICE_LEN, PROTOCOL_VERSION, Phase, Pong, ServerMsg,
    Welcome,
};
use engine_protocol::snapshot::CodecConfig;
use glam::Vec3;

use super::input::{InputLimits, InputStats, InputValidator};
use super::limits::NetLimits;
use super::session::{Session, SessionConfig, SessionEvent, SessionStats};
use crate::replication::demo::{DemoRecorder, DemoSink, RecorderStats};
use crate::replication::own::InputPosition;
use crate::replication::{
    ClientOutput, ClientView, ReplicationConfig, ReplicationStats, Replicator,
};
use engine_sim::bots::WanderBot;
use engine_sim::command::{ClientId, Input};
use engine_sim::events::Event;
use engine_sim::world::{World, WorldConfig, WorldError};

/// A connection, as the shell numbers them.
pub type ConnId = u64;

/// First client id handed to network clients (local bots use 0..bots).
pub const FIRST_NET_CLIENT: ClientId = 1 << 16;

/// Host settings.
#[derive(Debug, Clone, PartialEq)]
pub struct HostConfig {
    /// Most network players at once; more are refused with `ServerFull`.
    pub max_clients: u32,
    /// Most spectators at once (their own slots); more are refused with `SpectatorsFull`.
    pub max_spectators: u32,
    pub session: SessionConfig,
    pub replication: ReplicationConfig,
    /// Local bot players.
    pub bots: u32,
    /// Seed of the bots' random inputs.
    pub bot_seed: u64,
    /// Datagram size used until the transport reports one.
    pub default_max_datagram: usize,
    /// Connection caps and rate limits the network shell applies.
    pub limits: NetLimits,
    /// Threads the world moves characters on (1: the tick thread alone).
    pub sim_threads: usize,
}

impl Default for HostConfig {
    fn default() -> Self {
        Self {
            max_clients: 16,
            max_spectators: 8,
            session: SessionConfig::default(),
            replication: ReplicationConfig::default(),
            bots: 0,
            bot_seed: 2011,
            default_max_datagram: 1200,
            limits: NetLimits::default(),
            sim_threads: 1,
        }
    }
}

/// What the shell must do for a connection.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transmit {
    /// Write these bytes, in order, to the connection's control stream.
    Stream { conn: ConnId, bytes: Vec<u8> },
    /// Send one datagram (unreliable; dropping it when the transport cannot is fine).
    Datagram { conn: ConnId, bytes: Vec<u8> },
    /// Finish the control stream after the bytes before, then close the connection with
    /// `reason.code()` and `reason.to_string()`.
    Close {
        conn: ConnId,
        reason: DisconnectReason,
    },
}

/// Host-wide counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HostStats {
    pub connections: u64,
    pub joins: u64,
    pub refused_full: u64,
    pub refused_version: u64,
    pub leaves: u64,
    /// Events for connections the host does not know (already gone): ignored.
    pub unknown_connection: u64,
    pub pings: u64,
    pub snapshot_ticks: u64,
    /// Inputs dropped by validation (rate limits, queue overflow) on connections already gone.
    pub inputs_dropped_departed: u64,
    pub notices: u64,
    pub map_changes: u64,
    /// Connections closed before they joined (refused, protocol violation, handshake timeout).
    pub handshakes_abandoned: u64,
    pub spectator_joins: u64,
    pub refused_spectators_full: u64,
    /// Input datagrams from spectators (who control nothing): dropped.
    pub spectator_inputs_rejected: u64,
    /// Camera datagrams from players (only spectators steer a camera): dropped.
    pub cameras_from_players: u64,
    /// Demo recordings started, and those stopped by a failing sink (disk full, too slow).
    pub recordings: u64,
    pub recordings_failed: u64,
}

/// A demo recording in progress.
#[derive(Debug)]
struct Recording {
    recorder: DemoRecorder,
    sink: Box<dyn DemoSink>,
    /// What the operator named it (the file).
    label: String,
}

/// How a recording ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    pub label: String,
    pub stats: RecorderStats,
    /// Why it stopped early (the sink failed, the map changed); `None` when asked to stop.
    pub failure: Option<String>,
}

/// Most departures kept for `take_departures` (older ones are dropped).
const MAX_DEPARTURES: usize = 1024;

/// A player who left: its client id and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Departure {
    pub client: ClientId,
    pub reason: DisconnectReason,
}

/// What a checkpoint holds besides the world: the network players of the moment (their
/// entities are removed on resume: their connections did not survive the restart) and the next
/// client id, so resumed ids never collide with checkpointed ones.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct HostState {
    pub next_client: ClientId,
    pub net_clients: Vec<ClientId>,
    pub world: Vec<u8>,
}

/// Why a checkpoint payload could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("checkpoint payload does not decode: {0}")]
    Format(String),
    #[error(transparent)]
    World(#[from] WorldError),
}

/// A connection's public state (for logs, tests and the admin console).
#[derive(Debug, Clone, PartialEq)]
pub struct ClientInfo {
    pub conn: ConnId,
    pub client: Option<ClientId>,
    pub player: Option<EntityId>,
    pub name: String,
    pub phase: Phase,
    pub session: SessionStats,
    pub input: InputStats,
    pub replication: Option<ReplicationStats>,
    pub spectator: bool,
}

#[derive(Debug)]
struct Conn {
    /// Joined as a spectator (no body, no commands).
    spectator: bool,
    session: Session,
    client: Option<ClientId>,
    player: Option<EntityId>,
    input: InputValidator,
    view: Option<ClientView>,
    max_datagram: usize,
}

/// The server without its sockets.
#[derive(Debug)]
pub struct Host {
    world: World,
    config: HostConfig,
    map: String,
    map_digest: String,
    bounds: (Vec3, Vec3),
    conns: BTreeMap<ConnId, Conn>,
    next_client: ClientId,
    bots: Vec<WanderBot>,
    replicator: Replicator,
    pending_events: Vec<(u32, Event)>,
    transmits: VecDeque<Transmit>,
    inputs: Vec<Input>,
    output: ClientOutput,
    snapshot_phase: u32,
    last_tick_at: Duration,
    stats: HostStats,
    departures: VecDeque<Departure>,
    recording: Option<Recording>,
    /// The last recording that ended on its own (failed), for the operator to ask about.
    recording_ended: Option<RecordingSummary>,
    /// New players and spectators are admitted (false while the server drains).
    accepting: bool,
}

/// Tells the operator about the map's spawn points the world left out (a foreign map's spawn
/// inside a wall or in the air): the map still plays with the others.
/// Logs the map's spawn points and entities the world left out at load, and why.
fn report_spawn_problems(world: &World) {
    for p in world.spawn_problems() {
        tracing::warn!("{p}");
    }
    for p in world.entity_problems() {
        tracing::warn!("map entity left out: {p}");
    }
}

/// The simulation's thread pool for `threads` threads: none for one (the tick runs alone).
fn sim_pool(threads: usize) -> Option<Arc<rayon::ThreadPool>> {
    if threads <= 1 {
        return None;
    }
    match rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("sim-{i}"))
        .build()
    {
        Ok(pool) => Some(Arc::new(pool)),
        Err(e) => {
            tracing::warn!(error = %e, "no simulation threads: the tick runs alone");
            None
        }
    }
}

/// A world for `map`, its octree built on `pool` when there is one.
fn build_world(
    pool: Option<&Arc<rayon::ThreadPool>>,
    map: &MapData,
    config: WorldConfig,
) -> Result<World, WorldError> {
    match pool {
        Some(pool) => pool.install(|| World::new(map, config)),
        None => World::new(map, config),
    }
}

impl Host {
    pub fn new(
        map: &MapData,
        world_config: WorldConfig,
        config: HostConfig,
    ) -> Result<Self, WorldError> {
        // The simulation's threads exist before the world, so its octree builds on them.
        let pool = sim_pool(config.sim_threads);
        let mut world = build_world(pool.as_ref(), map, world_config)?;
        world.set_thread_pool(pool);
        Ok(Self::with_world(world, map, config))
    }

    /// A host around an existing world (tests and benchmarks build worlds their own way).
    pub fn with_world(mut world: World, map: &MapData, config: HostConfig) -> Self {
        report_spawn_problems(&world);
        if world.thread_pool().is_none() {
            world.set_thread_pool(sim_pool(config.sim_threads));
        }
        let bounds = (
            Vec3::from_array(map.bounds.min),
            Vec3::from_array(map.bounds.max),
        );
        let bots = (0..config.bots)
            .map(|c| {
                WanderBot::new(
                    c,
                    world.add_player(c),
                    config.bot_seed.wrapping_add(c as u64 * 7919),
                )
            })
            .collect();
        let tick_rate = world.config.tick_rate;
        let mut replication = config.replication;
        replication.snapshot_rate = replication.snapshot_rate.clamp(1, tick_rate);
        let codec = CodecConfig::new(bounds.0, bounds.1, tick_rate);
        Self {
            replicator: Replicator::new(replication, codec),
            world,
            map: map.source.clone(),
            map_digest: map.digest_hex(),
            bounds,
            conns: BTreeMap::new(),
            next_client: FIRST_NET_CLIENT,
            bots,
            pending_events: Vec::new(),
            transmits: VecDeque::new(),
            inputs: Vec::new(),
            output: ClientOutput::default(),
            snapshot_phase: 0,
            last_tick_at: Duration::ZERO,
            stats: HostStats::default(),
            departures: VecDeque::new(),
            recording: None,
            recording_ended: None,
            accepting: true,
            config,
        }
    }

    /// Everything a checkpoint needs (see [`HostState`]), postcard-encoded.
    pub fn save_state(&self) -> Vec<u8> {
        let state = HostState {
            next_client: self.next_client,
            net_clients: self.conns.values().filter_map(|c| c.client).collect(),
            world: self.world.save_state(),
        };
        postcard::to_allocvec(&state).expect("plain data serialises")
    }

    /// A host continuing from a checkpoint payload written by [`Host::save_state`] for `map`:
    /// the world as it was, minus the network players of the time (they reconnect as new
    /// players), the local bots taking their own players back.
    pub fn resume(
        map: &MapData,
        world_config: WorldConfig,
        config: HostConfig,
        payload: &[u8],
    ) -> Result<Self, ResumeError> {
        let state: HostState =
            postcard::from_bytes(payload).map_err(|e| ResumeError::Format(e.to_string()))?;
        let mut world = World::load_state(map, world_config, &state.world)?;
        for client in &state.net_clients {
            world.remove_player(*client);
        }
        let mut host = Self::with_world(world, map, config);
        host.next_client = state.next_client.max(FIRST_NET_CLIENT);
        Ok(host)
    }

    /// The inputs the last tick ran with (bots' and clients'), for invariant checks and
    /// reproduction logs.
    pub fn last_inputs(&self) -> &[Input] {
        &self.inputs
    }

    /// Players who left since the last call, oldest first (bounded).
    pub fn take_departures(&mut self) -> Vec<Departure> {
        self.departures.drain(..).collect()
    }

    /// The map being played: its source name and content digest.
    pub fn map(&self) -> (&str, &str) {
        (&self.map, &self.map_digest)
    }

    /// The connection playing as `client`.
    pub fn conn_of(&self, client: ClientId) -> Option<ConnId> {
        self.conns
            .iter()
            .find(|(_, c)| c.client == Some(client))
            .map(|(&id, _)| id)
    }

    /// Sends a text message to every player in game (`ServerMsg::Notice`); longer texts are cut
    /// at a character boundary to `MAX_NOTICE_LEN`. Returns how many got it.
    pub fn notice(&mut self, now: Duration, text: &str) -> usize {
        let mut end = text.len().min(MAX_NOTICE_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let text: String = text[..end]
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        let msg = ServerMsg::Notice {
            tick: self.world.tick() as u32,
            text,
        };
        if let Some(r) = &mut self.recording {
            r.recorder.note_message(&msg);
        }
        let ids: Vec<ConnId> = self.conns.keys().copied().collect();
        let mut sent = 0;
        for id in ids {
            if let Some(c) = self.conns.get_mut(&id)
                && c.session.phase() == Phase::InGame
            {
                c.session.send(now, &msg);
                sent += 1;
            }
            self.pump(id, now);
        }
        self.stats.notices += 1;
        sent
    }

    /// Switches to another map: a fresh world for `map` (same tick rate and seed), the local
    /// bots back on it, and every connection closed with `MapChange` so the clients reconnect
    /// (they do on their own: the reason is retryable) and join the new map with its `Welcome`.
    pub fn switch_map(&mut self, map: &MapData, now: Duration) -> Result<(), WorldError> {
        let mut world = build_world(self.world.thread_pool(), map, self.world.config.clone())?;
        // A demo is of one map: the recording ends with it.
        self.end_recording(Some(format!("the map changed to {}", map.source)));
        // The same threads go on with the new map.
        world.set_thread_pool(self.world.thread_pool().cloned());
        let ids: Vec<ConnId> = self.conns.keys().copied().collect();
        for id in ids {
            if let Some(c) = self.conns.get_mut(&id) {
                c.session.close(
                    now,
                    DisconnectReason::MapChange {
                        map: map.source.clone(),
                    },
                );
            }
            self.pump(id, now);
        }
        let mut fresh = Self::with_world(world, map, self.config.clone());
        // Connections stay (closing) until the transport reports them gone.
        fresh.conns = std::mem::take(&mut self.conns);
        fresh.transmits = std::mem::take(&mut self.transmits);
        fresh.next_client = self.next_client;
        fresh.stats = self.stats;
        fresh.stats.map_changes += 1;
        fresh.departures = std::mem::take(&mut self.departures);
        fresh.recording_ended = self.recording_ended.take();
        *self = fresh;
        Ok(())
    }

    /// Overrides the quantisation bounds (a world larger than its map, e.g. a benchmark field).
    pub fn set_bounds(&mut self, min: Vec3, max: Vec3) {
        self.bounds = (min, max);
        let mut replication = self.replicator.config;
        replication.snapshot_rate = replication
            .snapshot_rate
            .clamp(1, self.world.config.tick_rate);
        self.replicator = Replicator::new(
            replication,
            CodecConfig::new(min, max, self.world.config.tick_rate),
        );
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// Mutable world access for tools and tests that set up situations.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    pub fn config(&self) -> &HostConfig {
        &self.config
    }

    pub fn tick(&self) -> u64 {
        self.world.tick()
    }

    pub fn stats(&self) -> HostStats {
        self.stats
    }

    pub fn replicator(&self) -> &Replicator {
        &self.replicator
    }

    /// Network players in game.
    pub fn players(&self) -> usize {
        self.conns
            .values()
            .filter(|c| c.session.phase() == Phase::InGame && !c.spectator)
            .count()
    }

    /// Spectators in game now.
    pub fn spectators(&self) -> usize {
        self.conns
            .values()
            .filter(|c| c.session.phase() == Phase::InGame && c.spectator)
            .count()
    }

    /// The client ids of the network players in game, into `out` (cleared first).
    pub fn player_ids(&self, out: &mut Vec<ClientId>) {
        out.clear();
        out.extend(
            self.conns
                .values()
                .filter(|c| c.session.phase() == Phase::InGame && !c.spectator)
                .filter_map(|c| c.client),
        );
    }

    /// Whether new players and spectators are admitted; a server that drains refuses them
    /// with `ServerShutdown` (those in the game stay until the end).
    pub fn set_accepting(&mut self, accepting: bool) {
        self.accepting = accepting;
    }

    /// Every connection's state, by connection id.
    pub fn clients(&self) -> Vec<ClientInfo> {
        self.conns
            .iter()
            .map(|(&conn, c)| ClientInfo {
                conn,
                client: c.client,
                player: c.player,
                name: c.session.name().to_string(),
                phase: c.session.phase(),
                session: c.session.stats(),
                input: c.input.stats(),
                replication: c.view.as_ref().map(ClientView::stats),
                spectator: c.spectator,
            })
            .collect()
    }

    /// The replication view of a connection (what it knows).
    pub fn view(&self, conn: ConnId) -> Option<&ClientView> {
        self.conns.get(&conn).and_then(|c| c.view.as_ref())
    }

    /// A new transport connection (TLS done, control stream open).
    pub fn handle_connect(&mut self, conn: ConnId, now: Duration) {
        self.stats.connections += 1;
        let tick_rate = self.world.config.tick_rate;
        self.conns.insert(
            conn,
            Conn {
                session: Session::new(now, self.config.session),
                client: None,
                player: None,
                input: InputValidator::new(InputLimits::new(tick_rate)),
                view: None,
                max_datagram: self.config.default_max_datagram,
                spectator: false,
            },
        );
    }

    /// The largest datagram the connection carries now (it changes with path MTU discovery).
    pub fn handle_max_datagram(&mut self, conn: ConnId, size: usize) {
        if let Some(c) = self.conns.get_mut(&conn) {
            c.max_datagram = size;
        }
    }

    pub fn handle_stream(&mut self, conn: ConnId, now: Duration, bytes: &[u8]) {
        let Some(c) = self.conns.get_mut(&conn) else {
            self.stats.unknown_connection += 1;
            return;
        };
        c.session.handle_stream(now, bytes);
        self.pump(conn, now);
    }

    pub fn handle_datagram(&mut self, conn: ConnId, now: Duration, bytes: &[u8]) {
        let Some(c) = self.conns.get_mut(&conn) else {
            self.stats.unknown_connection += 1;
            return;
        };
        c.session.handle_datagram(now, bytes);
        self.pump(conn, now);
    }

    /// The transport is gone (the peer closed it, it timed out, or our close completed).
    pub fn handle_disconnect(&mut self, conn: ConnId, now: Duration, reason: DisconnectReason) {
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        c.session.handle_transport_closed(reason);
        self.pump(conn, now);
        self.conns.remove(&conn);
    }

    /// Removes a player with a reason (the admin console's kick).
    pub fn kick(&mut self, conn: ConnId, now: Duration, detail: &str) {
        if let Some(c) = self.conns.get_mut(&conn) {
            c.session.close(
                now,
                DisconnectReason::Kicked {
                    detail: detail.to_string(),
                },
            );
            self.pump(conn, now);
        }
    }

    /// Says goodbye to everyone (`ServerShutdown`).
    pub fn shutdown(&mut self, now: Duration) {
        if let Some(summary) = self.stop_recording() {
            tracing::info!(demo = %summary.label, records = summary.stats.records, bytes = summary.stats.bytes, "demo recording closed at shutdown");
        }
        let ids: Vec<ConnId> = self.conns.keys().copied().collect();
        for id in ids {
            if let Some(c) = self.conns.get_mut(&id) {
                c.session.close(now, DisconnectReason::ServerShutdown);
            }
            self.pump(id, now);
        }
    }

    /// The earliest session deadline (the shell may sleep until then or the next tick).
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.conns
            .values()
            .filter_map(|c| c.session.poll_timeout())
            .min()
    }

    /// Runs session deadlines due at `now` without stepping the world; forgets sessions that
    /// have closed (their close already went to the shell).
    pub fn handle_timeout(&mut self, now: Duration) {
        let ids: Vec<ConnId> = self.conns.keys().copied().collect();
        for id in ids {
            if let Some(c) = self.conns.get_mut(&id) {
                c.session.handle_timeout(now);
            }
            self.pump(id, now);
            if self.conns.get(&id).is_some_and(|c| c.session.is_closed()) {
                self.conns.remove(&id);
            }
        }
    }

    pub fn poll_transmit(&mut self) -> Option<Transmit> {
        self.transmits.pop_front()
    }

    /// Handles the session's events and moves its output to the transmit queue.
    fn pump(&mut self, conn: ConnId, now: Duration) {
        loop {
            let Some(c) = self.conns.get_mut(&conn) else {
                return;
            };
            let Some(event) = c.session.poll_event() else {
                break;
            };
            match event {
                SessionEvent::JoinRequest { name, spectate } => {
                    if spectate {
                        self.join_spectator(conn, now, name);
                    } else {
                        self.join(conn, now, name);
                    }
                }
                SessionEvent::Datagram(d) => self.datagram(conn, now, d),
                SessionEvent::Closed { .. } => self.leave(conn),
            }
        }
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        if let Some(bytes) = c.session.poll_stream() {
            self.transmits.push_back(Transmit::Stream { conn, bytes });
        }
        while let Some(bytes) = c.session.poll_datagram() {
            self.transmits.push_back(Transmit::Datagram { conn, bytes });
        }
        if let Some(reason) = c.session.poll_close() {
            if matches!(reason, DisconnectReason::VersionMismatch { .. }) {
                self.stats.refused_version += 1;
            }
            if c.client.is_none() {
                self.stats.handshakes_abandoned += 1;
            }
            self.transmits.push_back(Transmit::Close { conn, reason });
        }
    }

    fn join(&mut self, conn: ConnId, now: Duration, name: String) {
        if !self.accepting {
            if let Some(c) = self.conns.get_mut(&conn) {
                c.session.refuse(now, DisconnectReason::ServerShutdown);
            }
            tracing::info!(conn, name = %name, "join refused: the server is shutting down");
            return;
        }
        let max = self.config.max_clients;
        if self.players() as u32 >= max {
            self.stats.refused_full += 1;
            if let Some(c) = self.conns.get_mut(&conn) {
                c.session
                    .refuse(now, DisconnectReason::ServerFull { max_clients: max });
            }
            return;
        }
        let client = self.next_client;
        self.next_client = self.next_client.wrapping_add(1).max(FIRST_NET_CLIENT);
        let player = self.world.add_player(client);
        let welcome = self.welcome(client, player);
        let config = self.replicator.config;
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        c.session.accept(now, welcome);
        c.client = Some(client);
        c.player = Some(player);
        c.view = Some(ClientView::new(client, Some(player), &config));
        self.stats.joins += 1;
        tracing::info!(conn, client, %player, name = %name, "player joined");
    }

    /// A spectator joins: its own slot limit, no body, a view around the camera it reports.
    fn join_spectator(&mut self, conn: ConnId, now: Duration, name: String) {
        if !self.accepting {
            if let Some(c) = self.conns.get_mut(&conn) {
                c.session.refuse(now, DisconnectReason::ServerShutdown);
            }
            tracing::info!(conn, name = %name, "join refused: the server is shutting down");
            return;
        }
        let max = self.config.max_spectators;
        if self.spectators() as u32 >= max {
            self.stats.refused_spectators_full += 1;
            if let Some(c) = self.conns.get_mut(&conn) {
                c.session.refuse(
                    now,
                    DisconnectReason::SpectatorsFull {
                        max_spectators: max,
                    },
                );
            }
            return;
        }
        let client = self.next_client;
        self.next_client = self.next_client.wrapping_add(1).max(FIRST_NET_CLIENT);
        let welcome = self.welcome(client, EntityId::NOBODY);
        let config = self.replicator.config;
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        c.session.accept(now, welcome);
        c.client = Some(client);
        c.player = None;
        c.spectator = true;
        let mut view = ClientView::new(client, None, &config);
        view.audience = crate::replication::Audience::Spectator { camera: None };
        c.view = Some(view);
        self.stats.spectator_joins += 1;
        tracing::info!(conn, client, name = %name, "spectator joined");
    }

    /// The welcome of a client joining now.
    fn welcome(&self, client: ClientId, player: EntityId) -> Welcome {
        let tick_rate = self.world.config.tick_rate;
        Welcome {
            version: PROTOCOL_VERSION,
            client,
            player,
            tick_rate,
            snapshot_rate: self.replicator.config.snapshot_rate,
            tick: self.world.tick() as u32,
            map: self.map.clone(),
            map_digest: self.map_digest.clone(),
            bounds_min: self.bounds.0.to_array(),
            bounds_max: self.bounds.1.to_array(),
            max_input_rate: InputLimits::new(tick_rate).max_rate(),
            movement: engine_sim::movement::params(&self.world.config),
        }
    }

    /// Starts recording a demo into `sink` (its header is written at once; the first record
    /// is the next snapshot tick). `label` names it in logs; `marked` is a body the demo is
    /// about; `keyframe_every` ticks between seek points (0: five seconds).
    pub fn start_recording(
        &mut self,
        mut sink: Box<dyn DemoSink>,
        label: &str,
        marked: Option<EntityId>,
        note: String,
        keyframe_every: u32,
    ) -> Result<(), String> {
        if let Some(r) = &self.recording {
            return Err(format!("already recording {}", r.label));
        }
        let mut recorder = DemoRecorder::new(&self.replicator, keyframe_every);
        let welcome = self.welcome(0, engine_protocol::demo::NOBODY);
        let header = recorder.header(welcome, marked, note)?;
        sink.write(header)?;
        recorder.confirm();
        self.stats.recordings += 1;
        tracing::info!(demo = %label, tick = self.world.tick(), "demo recording started");
        self.recording = Some(Recording {
            recorder,
            sink,
            label: label.to_string(),
        });
        Ok(())
    }

    /// Stops the recording (flushing its sink); what it wrote, or `None` when none was on.
    pub fn stop_recording(&mut self) -> Option<RecordingSummary> {
        let mut r = self.recording.take()?;
        let failure = r.sink.finish().err();
        Some(RecordingSummary {
            label: r.label,
            stats: r.recorder.stats(),
            failure,
        })
    }

    /// The recording in progress: its label and counters.
    pub fn recording(&self) -> Option<(&str, RecorderStats)> {
        self.recording
            .as_ref()
            .map(|r| (r.label.as_str(), r.recorder.stats()))
    }

    /// The last recording that stopped on its own, and why (taken: asked once).
    pub fn take_ended_recording(&mut self) -> Option<RecordingSummary> {
        self.recording_ended.take()
    }

    /// Ends the recording because of `failure` (logged; the server goes on).
    fn end_recording(&mut self, failure: Option<String>) {
        let Some(mut summary) = self.stop_recording() else {
            return;
        };
        if let Some(why) = failure {
            self.stats.recordings_failed += 1;
            tracing::warn!(demo = %summary.label, records = summary.stats.records, reason = %why, "demo recording stopped");
            summary.failure = Some(why);
        }
        self.recording_ended = Some(summary);
    }

    /// Writes this snapshot tick's demo record, ending the recording if its sink fails.
    fn record_demo(&mut self, events: &[(u32, Event)]) {
        let Some(r) = &mut self.recording else {
            return;
        };
        let result = r
            .recorder
            .record(&mut self.replicator, &self.world, events)
            .and_then(|bytes| r.sink.write(bytes));
        match result {
            Ok(()) => r.recorder.confirm(),
            Err(why) => self.end_recording(Some(why)),
        }
    }

    fn leave(&mut self, conn: ConnId) {
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        c.view = None;
        let dropped = {
            let s = c.input.stats();
            s.rate_limited + s.frames_rate_limited + s.frames_overflow
        };
        self.stats.inputs_dropped_departed += dropped;
        if let Some(client) = c.client.take() {
            self.world.remove_player(client);
            self.stats.leaves += 1;
            let reason = c.session.close_reason().cloned();
            if self.departures.len() >= MAX_DEPARTURES {
                self.departures.pop_front();
            }
            self.departures.push_back(Departure {
                client,
                reason: reason.clone().unwrap_or(DisconnectReason::ClientQuit),
            });
            let reason = reason.map(|r| r.to_string());
            tracing::info!(
                conn,
                client,
                reason = reason.as_deref().unwrap_or("-"),
                "player left"
            );
        }
        c.player = None;
    }

    fn datagram(&mut self, conn: ConnId, now: Duration, d: ClientDatagram) {
        let tick = self.world.tick();
        let since = now.saturating_sub(self.last_tick_at);
        let Some(c) = self.conns.get_mut(&conn) else {
            return;
        };
        match d {
            ClientDatagram::Input(_) if c.spectator => self.stats.spectator_inputs_rejected += 1,
            ClientDatagram::Input(p) => c.input.handle_packet(now, &p),
            ClientDatagram::Camera { position } => match c.view.as_mut() {
                Some(v) if c.spectator => {
                    // Finite (verified); kept within reach of the map so the grid stays sane.
                    let (lo, hi) = self.bounds;
                    let margin = Vec3::splat(1000.0);
                    let p = Vec3::from_array(position).clamp(lo - margin, hi + margin);
                    v.set_camera(p);
                }
                _ => self.stats.cameras_from_players += 1,
            },
            ClientDatagram::Ack { tick } => {
                if let Some(v) = c.view.as_mut() {
                    v.handle_ack(tick);
                }
            }
            ClientDatagram::Ping {
                nonce,
                client_time_us,
            } => {
                self.stats.pings += 1;
                let pong = Pong {
                    nonce,
                    client_time_us,
                    server_tick: tick as u32,
                    since_tick_us: since.as_micros().min(u32::MAX as u128) as u32,
                };
                c.session.send_datagram(now, pong.encode());
            }
        }
    }

    /// One tick at time `now`: session deadlines, inputs (bots and clients), the world step,
    /// then replication when a snapshot is due. Returns the world's events.
    pub fn step(&mut self, now: Duration) -> Vec<Event> {
        let events = self.simulate(now);
        self.replicate_if_due(now);
        events
    }

    /// A tick with the given inputs instead of the bots' and clients' (replaying a recorded
    /// run: a soak reproduction), then replication when a snapshot is due, so a recording
    /// shows it. Returns the world's events.
    pub fn step_with_inputs(&mut self, tick: u64, inputs: &[Input], now: Duration) -> Vec<Event> {
        let events = self.world.step(tick, inputs);
        self.last_tick_at = now;
        self.pending_events
            .extend(events.iter().map(|e| (tick as u32, e.clone())));
        self.replicate_if_due(now);
        events
    }

    /// Replicates the current tick now if it was not a snapshot tick (a recording's last tick:
    /// the violation of a replayed reproduction).
    pub fn snapshot_now(&mut self, now: Duration) {
        if self.replicator.tick() != self.world.tick() as u32 || self.stats.snapshot_ticks == 0 {
            self.replicate(now);
        }
    }

    /// The first half of `step`: session deadlines, inputs, the world step (for profiling the
    /// two halves separately).
    pub fn simulate(&mut self, now: Duration) -> Vec<Event> {
        self.handle_timeout(now);
        self.inputs.clear();
        for bot in &mut self.bots {
            bot.inputs(&mut self.inputs);
        }
        for c in self.conns.values_mut() {
            if let (Some(client), Some(entity)) = (c.client, c.player) {
                let inputs = &mut self.inputs;
                c.input.drain(|_, command| {
                    inputs.push(Input {
                        client,
                        entity,
                        command,
                    })
                });
            }
        }
        let tick = self.world.tick() + 1;
        let events = self.world.step(tick, &self.inputs);
        self.last_tick_at = now;
        self.pending_events
            .extend(events.iter().map(|e| (tick as u32, e.clone())));
        events
    }

    /// The second half of `step`: replication, when this tick is a snapshot tick.
    pub fn replicate_if_due(&mut self, now: Duration) {
        let rate = self.world.config.tick_rate;
        self.snapshot_phase += self.replicator.config.snapshot_rate;
        if self.snapshot_phase >= rate {
            self.snapshot_phase -= rate;
            self.replicate(now);
        }
    }

    fn replicate(&mut self, now: Duration) {
        self.stats.snapshot_ticks += 1;
        self.replicator.gather(&self.world);
        let ids: Vec<ConnId> = self.conns.keys().copied().collect();
        let events = std::mem::take(&mut self.pending_events);
        self.record_demo(&events);
        for id in ids {
            let Some(c) = self.conns.get_mut(&id) else {
                continue;
            };
            let Some(view) = c.view.as_mut() else {
                continue;
            };
            if c.session.phase() != Phase::InGame {
                continue;
            }
            let input = InputPosition {
                last_applied: c.input.applied(),
                age: c.input.age(),
                backlog: c.input.backlog().min(u16::MAX as usize) as u16,
                starved: c.input.stats().ticks_starved as u32,
            };
            let out = &mut self.output;
            self.replicator
                .update_client(view, &self.world, &events, input, c.max_datagram, out);
            c.session
                .send_frames(now, &out.stream, out.messages, out.unsendable);
            for d in out.datagrams.drain(..) {
                c.session.send_datagram(now, d);
            }
            self.pump(id, now);
        }
    }
}
