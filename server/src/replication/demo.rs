//! Demo recording: the replication of an all-seeing viewer, written as demo records
//! (`engine_protocol::demo`) instead of being sent. Deterministic, no I/O: the recorder turns
//! each snapshot tick into record bytes and hands them to a [`DemoSink`]; the server's file sink
//! (`net::demo_file`) writes them on its own thread.
//!
//! The viewer is a [`ClientView`] with [`Audience::Everything`]: every replicated entity is in
//! its interest, it has no byte budget and hears every event, so a record holds exactly what a
//! client that sees everything would receive (spawns, despawns, events, the match state and the
//! operator's notices on the control stream; the snapshot's datagrams). Its baseline is always
//! the previous record (a file loses nothing), except every `keyframe_every` ticks, when the
//! snapshot is encoded against nothing and a catalog of everything alive rides along.

use engine_protocol::demo::{DemoHeader, DemoRecord, NOBODY, encode_header, encode_record};
use engine_protocol::messages::{MAX_SERVER_MESSAGE, ServerMsg, Welcome, encode_frame};
use engine_sim::events::Event;
use engine_sim::world::World;

use super::own::InputPosition;
use super::{Audience, ClientOutput, ClientView, Replicator, wire};

/// Where demo bytes go. `write` must not block the tick: a sink that cannot keep up or fails
/// says why, and the recording stops there (the file keeps every record before).
pub trait DemoSink: Send + std::fmt::Debug {
    fn write(&mut self, bytes: Vec<u8>) -> Result<(), String>;
    /// The recording ended: flush and close (without blocking the tick either).
    fn finish(&mut self) -> Result<(), String>;
}

/// A demo kept in memory (tools that replay into a demo and hand it on, benchmarks, tests):
/// the bytes are shared with the handle `bytes` returns.
#[derive(Debug, Clone, Default)]
pub struct MemorySink(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl MemorySink {
    /// A handle on the bytes written so far (also after the sink went to the host).
    pub fn bytes(&self) -> std::sync::Arc<std::sync::Mutex<Vec<u8>>> {
        self.0.clone()
    }

    /// A copy of the bytes written so far.
    pub fn contents(&self) -> Vec<u8> {
        self.0.lock().map(|b| b.clone()).unwrap_or_default()
    }
}

impl DemoSink for MemorySink {
    fn write(&mut self, bytes: Vec<u8>) -> Result<(), String> {
        self.0
            .lock()
            .map_err(|_| "the demo buffer's lock is poisoned".to_string())?
            .extend_from_slice(&bytes);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

/// The largest datagram a record carries: what every QUIC path takes (a player's default).
const DEMO_DATAGRAM: usize = 1200;

/// Keyframe spacing when none is configured: five seconds.
pub const DEFAULT_KEYFRAME_SECONDS: u32 = 5;

/// Counters of one recording.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderStats {
    pub records: u64,
    pub keyframes: u64,
    /// Bytes of the file so far, header included.
    pub bytes: u64,
    /// Messages over the frame limit, left out (a server bug, counted).
    pub unsendable: u64,
}

/// One recording's replication state.
#[derive(Debug)]
pub struct DemoRecorder {
    view: ClientView,
    keyframe_every: u32,
    last_keyframe: Option<u32>,
    output: ClientOutput,
    /// Messages sent to everyone between snapshot ticks (operator notices), for the next record.
    pending: Vec<u8>,
    stats: RecorderStats,
    /// The last record made and not yet confirmed written: (bytes, keyframe).
    unconfirmed: Option<(usize, bool)>,
}

impl DemoRecorder {
    /// A recorder for `replicator`'s world; `keyframe_every` ticks between seek points (0: the
    /// default five seconds).
    pub fn new(replicator: &Replicator, keyframe_every: u32) -> Self {
        let mut view = ClientView::new(u32::MAX, None, &replicator.config);
        view.audience = Audience::Everything;
        let tick_rate = replicator.codec().tick_rate().max(1);
        Self {
            view,
            keyframe_every: if keyframe_every == 0 {
                DEFAULT_KEYFRAME_SECONDS * tick_rate
            } else {
                keyframe_every
            },
            last_keyframe: None,
            output: ClientOutput::default(),
            pending: Vec::new(),
            stats: RecorderStats::default(),
            unconfirmed: None,
        }
    }

    pub fn stats(&self) -> RecorderStats {
        self.stats
    }

    pub fn keyframe_every(&self) -> u32 {
        self.keyframe_every
    }

    /// The file's header: `welcome` is the one a player joining now would get, turned into an
    /// all-seeing viewer's.
    pub fn header(
        &mut self,
        mut welcome: Welcome,
        marked: Option<engine_protocol::EntityId>,
        note: String,
    ) -> Result<Vec<u8>, String> {
        welcome.client = 0;
        welcome.player = NOBODY;
        welcome.max_input_rate = 0;
        let header = DemoHeader {
            start_tick: welcome.tick,
            welcome,
            keyframe_every: self.keyframe_every,
            marked,
            note,
        };
        let bytes = encode_header(&header).map_err(|e| format!("demo header: {e}"))?;
        self.unconfirmed = Some((bytes.len(), false));
        Ok(bytes)
    }

    /// A message every client got outside replication (an operator notice): it goes into the
    /// next record's control stream.
    pub fn note_message(&mut self, msg: &ServerMsg) {
        if encode_frame(msg, MAX_SERVER_MESSAGE, &mut self.pending).is_err() {
            self.stats.unsendable += 1;
        }
    }

    /// The record of this snapshot tick (counted once the sink took it: [`Self::confirm`]) (`replicator` has gathered the world; `events` are the
    /// world's events since the last snapshot tick), as file bytes.
    pub fn record(
        &mut self,
        replicator: &mut Replicator,
        world: &World,
        events: &[(u32, Event)],
    ) -> Result<Vec<u8>, String> {
        let tick = replicator.tick();
        let keyframe = self
            .last_keyframe
            .is_none_or(|k| tick < k || tick - k >= self.keyframe_every);
        if keyframe {
            self.view.force_keyframe();
        }
        let out = &mut self.output;
        replicator.update_client(
            &mut self.view,
            world,
            events,
            InputPosition::default(),
            DEMO_DATAGRAM,
            out,
        );
        self.stats.unsendable += out.unsendable;
        // A file loses nothing: the next record is a delta against this one.
        self.view.handle_ack(tick);
        let mut stream = std::mem::take(&mut self.pending);
        stream.extend_from_slice(&out.stream);
        let mut record = DemoRecord {
            tick,
            keyframe,
            catalog: Vec::new(),
            stream,
            datagrams: std::mem::take(&mut out.datagrams),
        };
        if keyframe {
            self.catalog(replicator, world, &mut record.catalog);
            self.last_keyframe = Some(tick);
        }
        let mut bytes = Vec::new();
        encode_record(&record, &mut bytes).map_err(|e| format!("demo record: {e}"))?;
        self.unconfirmed = Some((bytes.len(), keyframe));
        Ok(bytes)
    }

    /// The sink took the last header or record: it counts in the stats.
    pub fn confirm(&mut self) {
        let Some((bytes, keyframe)) = self.unconfirmed.take() else {
            return;
        };
        if self.stats.bytes > 0 {
            self.stats.records += 1;
            self.stats.keyframes += u64::from(keyframe);
        }
        self.stats.bytes += bytes as u64;
    }

    /// What a viewer starting at this record must know first: a spawn for every entity the
    /// recording knows, then the match state.
    fn catalog(&mut self, replicator: &Replicator, world: &World, out: &mut Vec<u8>) {
        let tick = replicator.tick();
        for &id in self.view.known() {
            let Some(r) = replicator.entity(id.index) else {
                continue;
            };
            let name = world
                .scene()
                .get(id)
                .map(|e| wire::wire_name(&e.name))
                .unwrap_or_default();
            let spawn = ServerMsg::Spawn {
                tick,
                entity: id,
                kind: r.kind,
                model: r.model,
                name,
            };
            if encode_frame(&spawn, MAX_SERVER_MESSAGE, out).is_err() {
                self.stats.unsendable += 1;
            }
        }
        let info = ServerMsg::Match {
            tick,
            info: replicator.match_info().clone(),
        };
        if encode_frame(&info, MAX_SERVER_MESSAGE, out).is_err() {
            self.stats.unsendable += 1;
        }
    }
}
