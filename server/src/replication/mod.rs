//! Replication: what each client hears about the world, deterministic and without I/O.
//!
//! Once per snapshot tick `Replicator::gather` reads the world into a table of replicated
//! entities (quantised exactly as clients will decode them) and a ground-plane grid. Then, per
//! client, `Replicator::update_client` recomputes its area of interest (`interest`), sends
//! reliable `Spawn` / `Despawn` messages for entities entering and leaving it (stamped with the
//! tick; a snapshot only ever names entities whose spawn went out before it on the ordered
//! control stream), and builds the client's `Frame`: fresh states for the entities the priority
//! accumulator picks within the byte budget (`priority`), the last-sent state for the rest, then
//! encodes it as a delta against the client's acknowledged baseline and records it in the
//! client's history. Gameplay events become `GameEvent` messages for the clients that know the
//! entities involved; the match state goes to everyone when it changes; the player's own state
//! (`own`) rides with every snapshot the budget allows. `update_client` writes all of it into
//! one `ClientOutput` (encoded stream frames, then datagrams) and charges the byte budget
//! itself, so the host only sends what it gets. The sim-to-wire translation (kinds, models,
//! entity states, events, names) is `wire.rs`.

pub mod demo;
pub mod interest;
pub mod own;
pub mod priority;
pub mod wire;

use engine_protocol::EntityId;
use engine_protocol::messages::{
    DespawnReason, EntityKind, GameEvent, MAX_SERVER_MESSAGE, MatchInfo, ModelKind, PlayerStatus,
    ScoreRow, ServerMsg, encode_frame,
};
use engine_protocol::snapshot::{
    CodecConfig, EntityState, Frame, SnapshotEncoder, SnapshotHistory,
};
use glam::Vec3;

use engine_sim::command::ClientId;
use engine_sim::events::Event;
use engine_sim::logic::{LogicSocket, MatchState};
use engine_sim::scene::Scene;
use engine_sim::world::World;
use interest::{Grid, InterestConfig, update_interest};
use own::{InputPosition, MoverTable, own_state};
use priority::{Candidate, PriorityConfig, choose};

/// Budget debt (in snapshots' worth of bytes) beyond which world messages are not charged.
const MAX_DEBT_SNAPSHOTS: f64 = 4.0;
/// Share of a snapshot's budget it may always spend on fresh states, even in debt.
const FLOOR_SHARE: f64 = 0.125;
/// Share of each snapshot's budget left to the world messages after it (events) before fresh
/// states take the rest.
const MESSAGE_SHARE: f64 = 0.25;
/// Scoreboard rows sent (the leaders; the protocol allows up to `MAX_SCORE_ROWS`).
const SCORE_ROWS: usize = 64;
/// A tight byte budget sends the player's own state (prediction) with at least every this
/// many snapshots; the others when the budget has room.
const OWN_STATE_EVERY: u32 = 4;

/// Replication settings (per server; every client gets the same).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplicationConfig {
    /// Snapshots per second (30 default, up to the tick rate; 60 supported).
    pub snapshot_rate: u32,
    /// Per-client budget for snapshot and world-message bytes.
    pub bytes_per_second: u32,
    pub interest: InterestConfig,
    pub priority: PriorityConfig,
    /// Frames remembered per client as delta baselines.
    pub history: usize,
    /// Bytes of UDP/IP/QUIC framing counted per datagram against the budget.
    pub datagram_overhead: usize,
}

impl Default for ReplicationConfig {
    fn default() -> Self {
        Self {
            snapshot_rate: 30,
            bytes_per_second: 64 * 1024,
            interest: InterestConfig::default(),
            priority: PriorityConfig::default(),
            history: 32,
            datagram_overhead: 48,
        }
    }
}

/// Counters of one client's replication.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReplicationStats {
    pub snapshots: u64,
    pub keyframes: u64,
    /// Snapshots sent on the floor allowance because world messages had overdrawn the budget.
    pub snapshots_in_debt: u64,
    pub datagrams: u64,
    pub snapshot_bytes: u64,
    pub message_bytes: u64,
    /// Fresh entity states sent (chosen by priority).
    pub fresh_states: u64,
    /// Changed entities that had to wait for a later snapshot (budget).
    pub states_deferred: u64,
    pub spawns: u64,
    pub despawns_removed: u64,
    pub despawns_out_of_view: u64,
    pub events: u64,
    /// Cosmetic events not sent because the budget was overdrawn.
    pub events_dropped: u64,
    pub acks: u64,
    /// Acks for ticks not held (too old, never sent): ignored.
    pub acks_ignored: u64,
    /// Snapshots the encoder refused (a server bug; counted, never sent half-built).
    pub encode_errors: u64,
}

/// One replicated entity of the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Replicated {
    pub kind: EntityKind,
    pub model: ModelKind,
    /// Quantised: exactly what the client decodes.
    pub state: EntityState,
    /// Always in every client's area of interest (moving world geometry).
    pub always: bool,
}

/// Who a view is for: what it is shown and what it is charged.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Audience {
    /// A player: its area of interest around its body, its byte budget.
    #[default]
    Player,
    /// A spectator: no body; its area of interest is around the camera it reports (nothing
    /// but the always-relevant entities until it reports one), under its byte budget.
    Spectator { camera: Option<Vec3> },
    /// A recording (demo): every replicated entity, every event and every state change, with
    /// no byte budget (it is written to a file, not sent).
    Everything,
}

/// A client's replication state.
#[derive(Debug)]
pub struct ClientView {
    pub client: ClientId,
    pub player: Option<EntityId>,
    pub audience: Audience,
    /// Entity indices in the area of interest, sorted.
    in_view: Vec<u32>,
    /// Entities the client has been told about (spawned and not despawned), sorted by index.
    known: Vec<EntityId>,
    /// Priority accumulator by entity index.
    priority: Vec<f32>,
    history: SnapshotHistory,
    /// Byte budget tokens.
    tokens: f64,
    last_match: Option<MatchInfo>,
    last_match_tick: u32,
    last_status: Option<PlayerStatus>,
    /// Snapshots since the player's own state last went out (a tight byte budget skips some).
    own_skipped: u32,
    stats: ReplicationStats,
}

impl ClientView {
    pub fn new(client: ClientId, player: Option<EntityId>, config: &ReplicationConfig) -> Self {
        Self {
            client,
            player,
            audience: Audience::Player,
            in_view: Vec::new(),
            known: Vec::new(),
            priority: Vec::new(),
            history: SnapshotHistory::new(config.history),
            tokens: config.bytes_per_second as f64 / config.snapshot_rate.max(1) as f64,
            last_match: None,
            last_match_tick: 0,
            last_status: None,
            own_skipped: 0,
            stats: ReplicationStats::default(),
        }
    }

    pub fn stats(&self) -> ReplicationStats {
        self.stats
    }

    /// Does the client know this entity (spawned, not despawned)?
    pub fn knows(&self, id: EntityId) -> bool {
        self.known
            .binary_search_by_key(&id.index, |k| k.index)
            .is_ok_and(|i| self.known[i] == id)
    }

    /// Entities the client knows, by index.
    pub fn known(&self) -> &[EntityId] {
        &self.known
    }

    /// The client acknowledged the complete snapshot of `tick`.
    pub fn handle_ack(&mut self, tick: u32) {
        self.stats.acks += 1;
        if !self.history.ack(tick) {
            self.stats.acks_ignored += 1;
        }
    }

    /// A spectator's camera moved (finite, checked by the caller): its interest follows.
    pub fn set_camera(&mut self, position: Vec3) {
        if let Audience::Spectator { camera } = &mut self.audience {
            *camera = Some(position);
        }
    }

    /// Forgets the frames sent, so the next snapshot is a keyframe (a recording's seek point).
    pub fn force_keyframe(&mut self) {
        self.history.reset();
    }

    /// Budget bytes left for this snapshot interval (negative: in debt).
    pub fn tokens(&self) -> f64 {
        self.tokens
    }

    /// Charges bytes sent outside snapshots (world messages, own states) to the budget.
    fn charge(&mut self, bytes: usize) {
        self.tokens -= bytes as f64;
        self.stats.message_bytes += bytes as u64;
    }
}

/// Everything one `update_client` sends a client, already charged to its byte budget: the
/// control-stream frames (spawns and despawns, the match state, the status, the events, in that
/// order), then the datagrams (the snapshot's parts, then the player's own state).
#[derive(Debug, Default)]
pub struct ClientOutput {
    /// Length-prefixed frames for the control stream, in send order.
    pub stream: Vec<u8>,
    /// Messages in `stream`.
    pub messages: u64,
    /// Messages over the stream's size limit, not sent (a server bug, counted).
    pub unsendable: u64,
    pub datagrams: Vec<Vec<u8>>,
    /// Frame lengths of this update's spawns and despawns: charged after the snapshot, which
    /// plans with the budget as it stood before them.
    view_frames: Vec<usize>,
}

impl ClientOutput {
    pub fn clear(&mut self) {
        self.stream.clear();
        self.messages = 0;
        self.unsendable = 0;
        self.datagrams.clear();
        self.view_frames.clear();
    }

    /// Appends `msg` as one stream frame; its bytes (0 when it is over the limit).
    fn frame(&mut self, msg: &ServerMsg) -> usize {
        let before = self.stream.len();
        match encode_frame(msg, MAX_SERVER_MESSAGE, &mut self.stream) {
            Ok(()) => {
                self.messages += 1;
                self.stream.len() - before
            }
            Err(_) => {
                self.unsendable += 1;
                0
            }
        }
    }

    /// Appends `msg` and charges it to `view`'s budget.
    fn send(&mut self, view: &mut ClientView, msg: &ServerMsg) {
        let bytes = self.frame(msg);
        view.charge(bytes);
    }
}

/// The per-tick replicated table and the machinery shared by every client.
#[derive(Debug)]
pub struct Replicator {
    pub config: ReplicationConfig,
    codec: CodecConfig,
    tick: u32,
    slots: Vec<Option<Replicated>>,
    present: Vec<u32>,
    always: Vec<u32>,
    grid: Grid,
    match_info: MatchInfo,
    encoder: SnapshotEncoder,
    /// The movers as the players' own states describe them.
    movers: MoverTable,
    scratch_interest: Vec<(f32, u32)>,
    scratch_always: Vec<u32>,
    scratch_plan: Vec<Option<EntityState>>,
    scratch_candidates: Vec<Candidate>,
    scratch_fresh: Vec<EntityState>,
    scratch_chosen: Vec<usize>,
}

/// Events a client must hear even when its byte budget is spent: deaths, respawns, the match,
/// elevators, and anything done to or by its own player. The rest (other players' shots, hits
/// and damage, explosions, crushes) is cosmetic — the snapshots show their effect — and is
/// dropped, counted, while the budget is overdrawn.
pub fn essential(event: &GameEvent, own: Option<EntityId>) -> bool {
    let mine = |id: Option<EntityId>| id.is_some() && id == own;
    match *event {
        GameEvent::Died { .. }
        | GameEvent::Respawned { .. }
        | GameEvent::Elevator { .. }
        | GameEvent::MatchOver { .. }
        | GameEvent::MatchRestarted
        | GameEvent::Rejected { .. } => true,
        GameEvent::Damaged { target, source, .. } => mine(Some(target)) || mine(source),
        GameEvent::Fired { shooter, .. } => mine(Some(shooter)),
        GameEvent::Hit {
            shooter, target, ..
        } => mine(Some(shooter)) || mine(target),
        GameEvent::Crushed { rider, .. } => mine(Some(rider)),
        // The own player's teleport turns its view; a pickup changes its status.
        GameEvent::Teleported { entity, .. } | GameEvent::PickedUp { entity, .. } => {
            mine(Some(entity))
        }
        GameEvent::Launched { entity, .. } => mine(Some(entity)),
        GameEvent::Exploded { .. } => false,
    }
}

impl Replicator {
    pub fn new(config: ReplicationConfig, codec: CodecConfig) -> Self {
        Self {
            config,
            codec,
            tick: 0,
            slots: Vec::new(),
            present: Vec::new(),
            always: Vec::new(),
            grid: Grid::default(),
            match_info: MatchInfo {
                restart_at: None,
                winner: None,
                frag_limit: 0,
                scores: Vec::new(),
            },
            encoder: SnapshotEncoder::new(),
            movers: MoverTable::default(),
            scratch_interest: Vec::new(),
            scratch_always: Vec::new(),
            scratch_plan: Vec::new(),
            scratch_candidates: Vec::new(),
            scratch_fresh: Vec::new(),
            scratch_chosen: Vec::new(),
        }
    }

    pub fn codec(&self) -> &CodecConfig {
        &self.codec
    }

    /// Tick of the last gather.
    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// The replicated state of entity slot `index` at the last gather.
    pub fn entity(&self, index: u32) -> Option<&Replicated> {
        self.slots.get(index as usize).and_then(Option::as_ref)
    }

    /// Entities replicated at the last gather.
    pub fn len(&self) -> usize {
        self.present.len()
    }

    pub fn is_empty(&self) -> bool {
        self.present.is_empty()
    }

    /// The match state at the last gather.
    pub fn match_info(&self) -> &MatchInfo {
        &self.match_info
    }

    /// Reads the world's replicated entities, match state and movers.
    pub fn gather(&mut self, world: &World) {
        self.movers.gather(world);
        self.tick = world.tick() as u32;
        let tick = self.tick;
        for &i in &self.present {
            self.slots[i as usize] = None;
        }
        self.present.clear();
        self.always.clear();
        let mut scores = Vec::new();
        let mut frag_limit = 0;
        let mut restart_at = None;
        let mut winner = None;
        for e in world.scene().iter() {
            match &e.logic {
                Some(LogicSocket::Player(p)) => scores.push(ScoreRow {
                    entity: e.id,
                    frags: p.frags,
                    deaths: p.deaths,
                }),
                Some(LogicSocket::GameRule(r)) => {
                    frag_limit = r.frag_limit;
                    winner = r.winner;
                    if let MatchState::Over { restart_at: at } = r.state {
                        restart_at = Some(at.min(u32::MAX as u64) as u32);
                    }
                }
                _ => {}
            }
            let (Some(render), Some(physics), Some(kind)) =
                (&e.render, &e.physics, e.kind.descriptor().replicated)
            else {
                continue;
            };
            let state = wire::entity_state(e.id, render, physics, tick);
            let index = e.id.index as usize;
            if self.slots.len() <= index {
                self.slots.resize(index + 1, None);
            }
            let always = kind == EntityKind::Elevator;
            self.slots[index] = Some(Replicated {
                kind,
                model: render.model,
                state: self.codec.quantize(&state),
                always,
            });
            self.present.push(e.id.index);
            if always {
                self.always.push(e.id.index);
            }
        }
        // Quantise the world once for every client's budget planning and encoding this tick.
        let slots = &self.slots;
        self.encoder.prepare(
            &self.codec,
            self.present
                .iter()
                .filter_map(|&i| slots[i as usize].as_ref().map(|r| &r.state)),
        );
        scores.sort_by(|a, b| b.frags.cmp(&a.frags).then(a.entity.cmp(&b.entity)));
        scores.truncate(SCORE_ROWS);
        self.match_info = MatchInfo {
            restart_at,
            winner,
            frag_limit,
            scores,
        };
        let slots = &self.slots;
        self.grid.rebuild(
            self.config.interest.enter_radius,
            self.present.iter().filter_map(|&i| {
                slots[i as usize]
                    .as_ref()
                    .filter(|r| !r.always)
                    .map(|r| (i, r.state.position))
            }),
        );
    }

    /// The match-state message for this client if it changed since the last one it got: at
    /// once when the match ends, restarts or the frag limit changes, at most once a second
    /// for score changes alone.
    fn match_update(&self, view: &mut ClientView) -> Option<ServerMsg> {
        let m = &self.match_info;
        let phase_changed = view.last_match.as_ref().is_none_or(|l| {
            (l.restart_at, l.winner, l.frag_limit) != (m.restart_at, m.winner, m.frag_limit)
        });
        let scores_changed = view
            .last_match
            .as_ref()
            .is_some_and(|l| l.scores != m.scores);
        let due = self.tick >= view.last_match_tick.saturating_add(self.codec.tick_rate());
        if !(phase_changed || (scores_changed && due)) {
            return None;
        }
        view.last_match = Some(m.clone());
        view.last_match_tick = self.tick;
        Some(ServerMsg::Match {
            tick: self.tick,
            info: self.match_info.clone(),
        })
    }

    /// The player's own status message if it changed since the last one this client got.
    fn status_update(
        &self,
        view: &mut ClientView,
        status: Option<PlayerStatus>,
    ) -> Option<ServerMsg> {
        let status = status.filter(PlayerStatus::is_valid)?;
        if view.last_status == Some(status) {
            return None;
        }
        view.last_status = Some(status);
        Some(ServerMsg::Status {
            tick: self.tick,
            status,
        })
    }

    /// The event message for this client, if it concerns it.
    fn event_for(&self, view: &mut ClientView, tick: u32, event: &Event) -> Option<ServerMsg> {
        let (event, about) = wire::wire_event(event)?;
        let viewer = self.viewer(view);
        let near = |p: [f32; 3]| {
            viewer.is_some_and(|v| {
                v.distance(Vec3::from_array(p)) <= self.config.interest.leave_radius
            })
        };
        let relevant = match event {
            _ if view.audience == Audience::Everything => true,
            GameEvent::Rejected { entity, .. } => view.player == Some(entity),
            // Short-lived projectiles may come and go between snapshots: explosions and hits
            // are heard by everyone near them.
            GameEvent::Exploded { point, .. }
            | GameEvent::Hit {
                point: Some(point), ..
            } if near(point) => true,
            _ => {
                about.iter().all(Option::is_none)
                    || about.iter().flatten().any(|&id| view.knows(id))
            }
        };
        if !relevant {
            return None;
        }
        if view.audience != Audience::Everything
            && view.tokens <= 0.0
            && !essential(&event, view.player)
        {
            view.stats.events_dropped += 1;
            return None;
        }
        view.stats.events += 1;
        Some(ServerMsg::Event { tick, event })
    }

    fn position(&self, i: u32) -> Option<Vec3> {
        self.entity(i).map(|r| r.state.position)
    }

    /// Where a view looks from: its player's body, or a spectator's camera.
    fn viewer(&self, view: &ClientView) -> Option<Vec3> {
        match view.audience {
            Audience::Spectator { camera } => camera,
            _ => view
                .player
                .and_then(|p| self.entity(p.index))
                .map(|r| r.state.position),
        }
    }

    /// One client's update on a snapshot tick, everything it is sent written to `out` (cleared
    /// first) and charged to its byte budget, in this order: interest, spawns and despawns, the
    /// snapshot (planned with the budget as it stood before them), the match state, the
    /// player's status, the `events` (world events since the last snapshot tick, with their
    /// ticks; cosmetic ones stop once the budget is spent), then the player's own state.
    /// `max_payload` is the largest datagram the connection carries now; `input` is where the
    /// player's input queue stands.
    pub fn update_client(
        &mut self,
        view: &mut ClientView,
        world: &World,
        events: &[(u32, Event)],
        input: InputPosition,
        max_payload: usize,
        out: &mut ClientOutput,
    ) {
        out.clear();
        self.update_view(view, world.scene(), out);
        self.snapshot(view, max_payload, out);
        for &bytes in &out.view_frames {
            view.charge(bytes);
        }
        if let Some(m) = self.match_update(view) {
            out.send(view, &m);
        }
        let status = view.player.and_then(|p| world.player_status(p));
        if let Some(m) = self.status_update(view, status) {
            out.send(view, &m);
        }
        for (tick, e) in events {
            if let Some(m) = self.event_for(view, *tick, e) {
                out.send(view, &m);
            }
        }
        self.own_state(view, world, input, out);
    }

    /// The player's exact state for its prediction, with every snapshot: within the byte
    /// budget, or at least every `OWN_STATE_EVERY` snapshots.
    fn own_state(
        &self,
        view: &mut ClientView,
        world: &World,
        input: InputPosition,
        out: &mut ClientOutput,
    ) {
        let Some(own) = view
            .player
            .and_then(|p| own_state(world, &self.movers, p, input))
        else {
            return;
        };
        let Ok(bytes) = own.encode() else {
            return;
        };
        if view.tokens >= bytes.len() as f64 || view.own_skipped + 1 >= OWN_STATE_EVERY {
            view.charge(bytes.len());
            out.datagrams.push(bytes);
            view.own_skipped = 0;
        } else {
            view.own_skipped += 1;
        }
    }

    /// Interest, then spawns and despawns for what entered and left it.
    fn update_view(&mut self, view: &mut ClientView, scene: &Scene, out: &mut ClientOutput) {
        // Interest.
        let player = view
            .player
            .filter(|p| self.entity(p.index).is_some_and(|r| r.state.id == *p));
        let centre = match view.audience {
            Audience::Spectator { camera } => camera,
            _ => player.and_then(|p| self.position(p.index)),
        };
        let mut always = std::mem::take(&mut self.scratch_always);
        always.clear();
        always.extend_from_slice(&self.always);
        always.extend(player.map(|p| p.index));
        let mut in_view = std::mem::take(&mut view.in_view);
        let mut scratch = std::mem::take(&mut self.scratch_interest);
        match view.audience {
            Audience::Player | Audience::Spectator { .. } => update_interest(
                &self.config.interest,
                &self.grid,
                centre,
                &always,
                |i| self.position(i),
                &mut in_view,
                &mut scratch,
            ),
            Audience::Everything => {
                in_view.clear();
                in_view.extend_from_slice(&self.present);
            }
        }
        self.scratch_interest = scratch;
        self.scratch_always = always;

        // Spawns and despawns: merge the known list with the new set.
        let mut known = Vec::with_capacity(in_view.len());
        let old = std::mem::take(&mut view.known);
        let (mut a, mut b) = (0, 0);
        while a < old.len() || b < in_view.len() {
            let o = old.get(a).copied();
            let n = in_view
                .get(b)
                .and_then(|&i| self.entity(i))
                .map(|r| r.state.id);
            match (o, n) {
                (Some(o), Some(n)) if o.index == n.index => {
                    if o != n {
                        self.despawn(view, o, out);
                        self.spawn(view, scene, n, out);
                    }
                    known.push(n);
                    a += 1;
                    b += 1;
                }
                (Some(o), n) if n.is_none_or(|n| o.index < n.index) => {
                    self.despawn(view, o, out);
                    a += 1;
                }
                (_, Some(n)) => {
                    self.spawn(view, scene, n, out);
                    known.push(n);
                    b += 1;
                }
                (_, None) => b += 1,
            }
        }
        view.known = known;
        view.in_view = in_view;
    }

    fn spawn(&self, view: &mut ClientView, scene: &Scene, id: EntityId, out: &mut ClientOutput) {
        let Some(r) = self.entity(id.index) else {
            return;
        };
        let name = scene
            .get(id)
            .map(|e| wire::wire_name(&e.name))
            .unwrap_or_default();
        let i = id.index as usize;
        if view.priority.len() <= i {
            view.priority.resize(i + 1, 0.0);
        }
        view.priority[i] = 0.0;
        view.stats.spawns += 1;
        let bytes = out.frame(&ServerMsg::Spawn {
            tick: self.tick,
            entity: id,
            kind: r.kind,
            model: r.model,
            name,
        });
        out.view_frames.push(bytes);
    }

    fn despawn(&self, view: &mut ClientView, id: EntityId, out: &mut ClientOutput) {
        let still_there = self.entity(id.index).is_some_and(|r| r.state.id == id);
        let reason = if still_there {
            view.stats.despawns_out_of_view += 1;
            DespawnReason::OutOfView
        } else {
            view.stats.despawns_removed += 1;
            DespawnReason::Removed
        };
        let bytes = out.frame(&ServerMsg::Despawn {
            tick: self.tick,
            entity: id,
            reason,
        });
        out.view_frames.push(bytes);
    }

    fn snapshot(&mut self, view: &mut ClientView, max_payload: usize, out: &mut ClientOutput) {
        let cfg = self.config;
        let per_snapshot = cfg.bytes_per_second as f64 / cfg.snapshot_rate.max(1) as f64;
        // World messages (spawn bursts, event floods) may overdraw the budget; the debt is
        // bounded so they cannot starve snapshots for long, and every snapshot still spends a
        // floor allowance on the most urgent fresh states (the client's own player first).
        view.tokens = view.tokens.max(-MAX_DEBT_SNAPSHOTS * per_snapshot);
        view.tokens = (view.tokens + per_snapshot).min(2.0 * per_snapshot);
        if view.tokens <= FLOOR_SHARE * per_snapshot {
            view.stats.snapshots_in_debt += 1;
        }
        let spendable =
            (view.tokens - MESSAGE_SHARE * per_snapshot).max(FLOOR_SHARE * per_snapshot);
        let tick = self.tick;
        if view.history.latest().is_some_and(|f| f.tick >= tick) {
            return;
        }
        let base = view.history.baseline();
        let base_tick = base.map(|b| b.tick);
        let prev = view.history.latest();
        let viewer = self.viewer(view);
        let plan = &mut self.scratch_plan;
        let candidates = &mut self.scratch_candidates;
        let fresh = &mut self.scratch_fresh;
        plan.clear();
        candidates.clear();
        fresh.clear();
        let mut carried_bits: i64 = 0;
        for &i in &view.in_view {
            let Some(r) = self.slots.get(i as usize).and_then(Option::as_ref) else {
                continue;
            };
            let cur = r.state;
            let same = |s: &&EntityState| s.id == cur.id;
            let carried = prev.and_then(|f| f.get(i)).filter(same).copied();
            let b = base.and_then(|f| f.get(i)).filter(same);
            let carried_cost = carried.map_or(0, |c| {
                self.encoder.entry_bits(&self.codec, tick, base_tick, b, &c) as i64
            });
            carried_bits += carried_cost;
            if carried == Some(cur) {
                plan.push(Some(cur));
                continue;
            }
            let own = view.player == Some(cur.id);
            let acc = &mut view.priority[i as usize];
            *acc += cfg
                .priority
                .gain(viewer, cur.position, own, carried.is_none());
            let fresh_cost =
                self.encoder
                    .entry_bits(&self.codec, tick, base_tick, b, &cur) as i64;
            candidates.push(Candidate {
                slot: plan.len(),
                priority: *acc,
                extra_bits: fresh_cost - carried_cost,
            });
            fresh.push(cur);
            plan.push(carried);
        }
        // Bits the budget leaves for fresh states: tokens minus headers, framing and what the
        // carried states already cost.
        let parts_estimate = 1 + (carried_bits / 8) as usize / max_payload.max(1);
        let overhead =
            parts_estimate * (engine_protocol::snapshot::HEADER_LEN + cfg.datagram_overhead);
        let budget = match view.audience {
            Audience::Player | Audience::Spectator { .. } => {
                ((spendable - overhead as f64) * 8.0) as i64 - carried_bits
            }
            // Unbounded, with room for negative extra costs.
            Audience::Everything => i64::MAX / 4,
        };
        // Candidates are in plan order; `fresh[k]` belongs to `candidates[k]` before sorting.
        let slot_to_fresh: Vec<(usize, usize)> = candidates
            .iter()
            .enumerate()
            .map(|(k, c)| (c.slot, k))
            .collect();
        let chosen = &mut self.scratch_chosen;
        choose(candidates, budget, chosen);
        for &slot in chosen.iter() {
            let k = slot_to_fresh
                .binary_search_by_key(&slot, |&(s, _)| s)
                .map(|j| slot_to_fresh[j].1)
                .unwrap_or(usize::MAX);
            if let Some(state) = fresh.get(k) {
                plan[slot] = Some(*state);
                view.priority[state.id.index as usize] = 0.0;
            }
        }
        view.stats.fresh_states += chosen.len() as u64;
        view.stats.states_deferred += (candidates.len() - chosen.len()) as u64;
        let frame = Frame {
            tick,
            entities: plan.iter().flatten().copied().collect(),
        };
        match self
            .encoder
            .encode(&self.codec, &frame, base, max_payload, &mut out.datagrams)
        {
            Ok(stats) => {
                view.tokens -= (stats.bytes + stats.datagrams * cfg.datagram_overhead) as f64;
                view.stats.snapshots += 1;
                view.stats.keyframes += u64::from(stats.keyframe);
                view.stats.datagrams += stats.datagrams as u64;
                view.stats.snapshot_bytes += stats.bytes as u64;
                view.history.record(frame);
            }
            Err(_) => {
                out.datagrams.clear();
                view.stats.encode_errors += 1;
            }
        }
    }
}
