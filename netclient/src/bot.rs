//! Headless bot client: connects like a player, sends scripted or random inputs at the tick
//! rate, and records what it receives — frames, spawns, despawns, events, match state, closes
//! and (optionally) the interpolated view it would draw. Used by the loopback tests and by
//! soak runs with many bots; reconnects like any client.

use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, DespawnReason, DisconnectReason, EntityKind, GameEvent, MatchInfo, ModelKind,
    PlayerStatus, Welcome,
};
use engine_protocol::snapshot::Frame;

use crate::net::{ClientEvent, ConnectConfig, ConnectError, InterpolatedEntity, NetClient};

/// One step of a scripted bot: `frames` input frames of `commands`.
#[derive(Debug, Clone, PartialEq)]
pub struct BotStep {
    pub frames: u32,
    pub commands: Vec<ClientCommand>,
}

/// What an external driver wants for one input frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Drive {
    pub commands: Vec<ClientCommand>,
    /// Leave the game now and join again after this long (churn).
    pub leave_for: Option<Duration>,
}

/// An external source of a bot's inputs (the soak harness, `engine-soak`, feeds it its script
/// language's output). Called once per input frame while the bot is in game.
pub trait BotDriver: Send {
    /// `own` is the bot's own player position in its interpolated view (what it would draw),
    /// `None` before it has one.
    fn next(&mut self, own: Option<glam::Vec3>) -> Drive;
}

/// A driver shared between the bot's task and whoever built it.
#[derive(Clone)]
pub struct SharedDriver(pub Arc<Mutex<dyn BotDriver>>);

impl SharedDriver {
    pub fn new(driver: impl BotDriver + 'static) -> Self {
        Self(Arc::new(Mutex::new(driver)))
    }
}

impl std::fmt::Debug for SharedDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SharedDriver")
    }
}

impl PartialEq for SharedDriver {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// What the bot sends.
#[derive(Debug, Clone, PartialEq)]
pub enum BotScript {
    /// Empty input frames (keeps the session alive, moves nothing).
    Idle,
    /// The same commands every frame.
    Constant(Vec<ClientCommand>),
    /// The steps in order, then idle.
    Steps(Vec<BotStep>),
    /// The steps in order, forever.
    Loop(Vec<BotStep>),
    /// Wanders: holds a random heading and speed for a while, looks around, sometimes jumps and
    /// fires. Reproducible from the seed.
    Random { seed: u64 },
    /// Whatever the external driver says, frame by frame (it sees the bot's own position).
    Driven(SharedDriver),
}

/// Bot settings.
#[derive(Debug, Clone)]
pub struct BotConfig {
    pub connect: ConnectConfig,
    pub script: BotScript,
    /// Input frames per second (None: the server's tick rate).
    pub input_rate: Option<u32>,
    /// Record every applied frame.
    pub record_frames: bool,
    /// Record the interpolated view at every input frame.
    pub record_view: bool,
    /// Most entries kept in each list of the [`BotRecord`] (frames, view samples, spawns,
    /// despawns, events, match updates, notices, welcomes, closes); past it the oldest are
    /// dropped (in batches of an eighth, so at least seven eighths stay) and counted in
    /// [`BotRecord::dropped`]. A long-running bot's memory stays bounded by it.
    pub max_records: usize,
}

impl BotConfig {
    pub fn new(connect: ConnectConfig, script: BotScript) -> Self {
        Self {
            connect,
            script,
            input_rate: None,
            record_frames: true,
            record_view: false,
            max_records: 20_000,
        }
    }
}

/// The interpolated view at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSample {
    pub at: Duration,
    pub render_tick: f64,
    pub entities: Vec<InterpolatedEntity>,
}

/// Everything the bot received.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BotRecord {
    pub welcomes: Vec<Welcome>,
    /// Applied frames with their arrival time.
    pub frames: Vec<(Duration, Frame)>,
    pub views: Vec<ViewSample>,
    pub spawns: Vec<(u32, EntityId, EntityKind, ModelKind, String)>,
    pub despawns: Vec<(u32, EntityId, DespawnReason)>,
    pub events: Vec<(u32, GameEvent)>,
    pub matches: Vec<(u32, MatchInfo)>,
    /// Server notices (operator messages, shutdown countdown): (tick, text).
    pub notices: Vec<(u32, String)>,
    /// The bot's own status as the server last sent it: (tick, status).
    pub status: Option<(u32, PlayerStatus)>,
    /// Why sessions ended, and whether the server ended them.
    pub closes: Vec<(DisconnectReason, bool)>,
    /// Input frames sent, over all connections.
    pub inputs_sent: u64,
    /// Times the driver made the bot leave and rejoin.
    pub leaves: u64,
    /// Entries dropped from the lists above to stay within `max_records`.
    pub dropped: u64,
}

/// Appends `item`, first dropping the oldest entries when `list` holds `max` already: an
/// eighth of `max` at a time, so the cost of the shift is amortised over many pushes.
fn push_bounded<T>(list: &mut Vec<T>, item: T, max: usize, dropped: &mut u64) {
    if max == 0 {
        *dropped += 1;
        return;
    }
    if list.len() >= max {
        let excess = list.len() + 1 - max;
        let n = excess.max(max / 8).min(list.len());
        list.drain(..n);
        *dropped += n as u64;
    }
    list.push(item);
}

impl BotRecord {
    /// The position of `id` in every recorded frame that has it: (tick, position).
    pub fn track(&self, id: EntityId) -> Vec<(u32, glam::Vec3)> {
        self.frames
            .iter()
            .filter_map(|(_, f)| {
                f.get(id.index)
                    .filter(|e| e.id == id)
                    .map(|e| (f.tick, e.position))
            })
            .collect()
    }
}

struct Script {
    script: BotScript,
    step: usize,
    left: u32,
    rng: u64,
    yaw: f32,
    forward: f32,
    strafe: f32,
    hold: u32,
}

impl Script {
    fn new(script: BotScript) -> Self {
        let rng = match script {
            BotScript::Random { seed } => seed | 1,
            _ => 1,
        };
        Self {
            script,
            step: 0,
            left: 0,
            rng,
            yaw: 0.0,
            forward: 0.0,
            strafe: 0.0,
            hold: 0,
        }
    }

    fn rand(&mut self) -> f32 {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        (self.rng >> 40) as f32 / (1u64 << 24) as f32
    }

    fn next(&mut self, own: impl FnOnce() -> Option<glam::Vec3>) -> Drive {
        if let BotScript::Driven(d) = &self.script {
            return d.0.lock().unwrap_or_else(|p| p.into_inner()).next(own());
        }
        Drive {
            commands: self.builtin(),
            leave_for: None,
        }
    }

    fn builtin(&mut self) -> Vec<ClientCommand> {
        match &self.script {
            BotScript::Driven(_) => Vec::new(),
            BotScript::Idle => Vec::new(),
            BotScript::Constant(c) => c.clone(),
            BotScript::Steps(steps) | BotScript::Loop(steps) => {
                let looping = matches!(self.script, BotScript::Loop(_));
                let steps = steps.clone();
                loop {
                    if self.step >= steps.len() {
                        if looping && !steps.is_empty() && steps.iter().any(|s| s.frames > 0) {
                            self.step = 0;
                        } else {
                            return Vec::new();
                        }
                    }
                    let s = &steps[self.step];
                    if self.left == 0 {
                        self.left = s.frames;
                    }
                    if self.left == 0 {
                        self.step += 1;
                        continue;
                    }
                    self.left -= 1;
                    let out = s.commands.clone();
                    if self.left == 0 {
                        self.step += 1;
                    }
                    return out;
                }
            }
            BotScript::Random { .. } => {
                if self.hold == 0 {
                    self.hold = 30 + (self.rand() * 120.0) as u32;
                    self.yaw = (self.rand() * 2.0 - 1.0) * std::f32::consts::PI;
                    self.forward = self.rand() * 1.3 - 0.3;
                    self.strafe = self.rand() - 0.5;
                }
                self.hold -= 1;
                self.yaw += 0.01;
                let mut c = vec![
                    ClientCommand::Look {
                        yaw: self.yaw,
                        pitch: 0.0,
                    },
                    ClientCommand::Move {
                        forward: self.forward,
                        strafe: self.strafe,
                        run: false,
                    },
                ];
                let r = self.rand();
                if r < 0.01 {
                    c.push(ClientCommand::Jump);
                } else if r < 0.03 {
                    c.push(ClientCommand::Fire);
                }
                c
            }
        }
    }
}

/// A running bot.
#[derive(Debug)]
pub struct Bot {
    client: Arc<NetClient>,
    record: Arc<Mutex<BotRecord>>,
    script: Arc<Mutex<Option<BotScript>>>,
    task: tokio::task::JoinHandle<()>,
    max_records: usize,
}

impl std::fmt::Debug for Script {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Script")
            .field("script", &self.script)
            .finish()
    }
}

impl Bot {
    /// Starts the bot on the current tokio runtime.
    pub fn start(config: BotConfig) -> Result<Self, ConnectError> {
        let mut connect = config.connect.clone();
        connect.session.emit_frames = config.record_frames;
        let client = Arc::new(NetClient::start(connect)?);
        let record = Arc::new(Mutex::new(BotRecord::default()));
        let script = Arc::new(Mutex::new(None));
        let max_records = config.max_records;
        let task = tokio::spawn(run(client.clone(), record.clone(), script.clone(), config));
        Ok(Self {
            client,
            record,
            script,
            task,
            max_records,
        })
    }

    pub fn client(&self) -> &NetClient {
        &self.client
    }

    /// What the bot received so far.
    pub fn record(&self) -> MutexGuard<'_, BotRecord> {
        self.record.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Replaces the script from the next input frame on.
    pub fn set_script(&self, script: BotScript) {
        *self.script.lock().unwrap_or_else(|p| p.into_inner()) = Some(script);
    }

    pub async fn wait_joined(&self, timeout: Duration) -> Result<Welcome, ConnectError> {
        self.client.wait_joined(timeout).await
    }

    /// The interpolated view of one entity now.
    pub fn view_of(&self, id: EntityId) -> Option<InterpolatedEntity> {
        let now = self.client.now();
        self.client.with_session(|s| s.entity(now, id))
    }

    /// Stops sending, says goodbye, returns the record.
    pub async fn stop(self) -> BotRecord {
        let Bot {
            client,
            record,
            task,
            max_records,
            ..
        } = self;
        task.abort();
        let _ = task.await;
        if let Ok(mut c) = Arc::try_unwrap(client) {
            c.close().await;
            drain(&c, &record, max_records);
        }
        let r = record.lock().unwrap_or_else(|p| p.into_inner());
        r.clone()
    }
}

fn drain(client: &NetClient, record: &Mutex<BotRecord>, max: usize) {
    let events = client.take_events();
    if events.is_empty() {
        return;
    }
    let now = client.now();
    let mut guard = record.lock().unwrap_or_else(|p| p.into_inner());
    let r = &mut *guard;
    let d = &mut r.dropped;
    for e in events {
        match e {
            ClientEvent::Joined(w) => push_bounded(&mut r.welcomes, w, max, d),
            ClientEvent::Spawned {
                tick,
                entity,
                kind,
                model,
                name,
            } => push_bounded(&mut r.spawns, (tick, entity, kind, model, name), max, d),
            ClientEvent::Despawned {
                tick,
                entity,
                reason,
            } => push_bounded(&mut r.despawns, (tick, entity, reason), max, d),
            ClientEvent::Game { tick, event } => push_bounded(&mut r.events, (tick, event), max, d),
            ClientEvent::Match { tick, info } => push_bounded(&mut r.matches, (tick, info), max, d),
            ClientEvent::Notice { tick, text } => {
                push_bounded(&mut r.notices, (tick, text), max, d)
            }
            ClientEvent::Status { tick, status } => r.status = Some((tick, status)),
            ClientEvent::Frame(f) => push_bounded(&mut r.frames, (now, f), max, d),
            ClientEvent::Closed { reason, by_peer } => {
                push_bounded(&mut r.closes, (reason, by_peer), max, d);
            }
        }
    }
}

/// Flags of a `client bot` command line (for the binary to embed as a subcommand).
#[derive(Debug, Clone, clap::Args)]
pub struct BotArgs {
    /// Server address.
    #[arg(default_value = "127.0.0.1:4433")]
    pub server: std::net::SocketAddr,
    /// SHA-256 fingerprint the server printed; read from the local rendezvous file if omitted.
    #[arg(long)]
    pub fingerprint: Option<engine_protocol::messages::Fingerprint>,
    /// Number of bots.
    #[arg(long, default_value_t = 1)]
    pub count: u32,
    /// How long to play, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// What the bots do: idle, walk or random.
    #[arg(long, default_value = "random")]
    pub script: String,
    /// Name prefix (bots are `<name>-<i>`).
    #[arg(long, default_value = "bot")]
    pub name: String,
    /// Seed of the random script (bot i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// A bot run's summary line per bot.
pub fn summary(name: &str, r: &BotRecord) -> String {
    format!(
        "{name}: {} joins, {} frames, {} spawns, {} despawns, {} events, {} inputs sent, closes: {}",
        r.welcomes.len(),
        r.frames.len(),
        r.spawns.len(),
        r.despawns.len(),
        r.events.len(),
        r.inputs_sent,
        r.closes
            .iter()
            .map(|(reason, _)| reason.to_string())
            .collect::<Vec<_>>()
            .join("; ")
    )
}

/// Runs `args.count` bots against the server for `args.seconds` and returns one summary line per
/// bot. Blocks (it runs its own tokio runtime).
pub fn run_cli(args: &BotArgs) -> Result<Vec<String>, BotCliError> {
    let script = |i: u32| match args.script.as_str() {
        "idle" => Ok(BotScript::Idle),
        "walk" => Ok(BotScript::Constant(vec![ClientCommand::Move {
            forward: 1.0,
            strafe: 0.0,
            run: false,
        }])),
        "random" => Ok(BotScript::Random {
            seed: args.seed.wrapping_add(i as u64),
        }),
        other => Err(BotCliError::Script(other.to_string())),
    };
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(BotCliError::Seconds(args.seconds));
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(BotCliError::Runtime)?;
    runtime.block_on(async {
        let mut bots = Vec::new();
        for i in 0..args.count {
            let mut connect = ConnectConfig::new(args.server);
            connect.fingerprint = args.fingerprint;
            connect.session.name = format!("{}-{i}", args.name);
            let mut config = BotConfig::new(connect, script(i)?);
            config.max_records = 1000;
            bots.push((connect_name(&config), Bot::start(config)?));
        }
        tokio::time::sleep(Duration::from_secs_f64(args.seconds)).await;
        let mut lines = Vec::new();
        for (name, bot) in bots {
            let record = bot.stop().await;
            lines.push(summary(&name, &record));
        }
        Ok(lines)
    })
}

fn connect_name(c: &BotConfig) -> String {
    c.connect.session.name.clone()
}

/// Why a bot command line could not run.
#[derive(Debug, thiserror::Error)]
pub enum BotCliError {
    #[error("unknown script {0:?} (expected idle, walk or random)")]
    Script(String),
    #[error("--seconds must be a positive number, got {0}")]
    Seconds(f64),
    #[error("cannot start the network runtime: {0}")]
    Runtime(std::io::Error),
    #[error(transparent)]
    Connect(#[from] ConnectError),
}

async fn run(
    client: Arc<NetClient>,
    record: Arc<Mutex<BotRecord>>,
    next_script: Arc<Mutex<Option<BotScript>>>,
    config: BotConfig,
) {
    let mut script = Script::new(config.script.clone());
    let mut rate = config.input_rate.unwrap_or(60).max(1);
    let mut interval = tokio::time::interval(Duration::from_secs_f64(1.0 / rate as f64));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut seq_seen = client.connections();
    let mut view = Vec::new();
    loop {
        interval.tick().await;
        drain(&client, &record, config.max_records);
        if let Some(s) = next_script.lock().unwrap_or_else(|p| p.into_inner()).take() {
            script = Script::new(s);
        }
        let connections = client.connections();
        if connections != seq_seen {
            seq_seen = connections;
            if config.input_rate.is_none()
                && let Some(r) = client.with_session(|s| s.welcome().map(|w| w.tick_rate))
                && r != rate
            {
                rate = r;
                interval = tokio::time::interval(Duration::from_secs_f64(1.0 / rate as f64));
                interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            }
        }
        let joined = client.with_session(|s| s.welcome().is_some() && !s.is_closed());
        if !joined {
            continue;
        }
        let drive = script.next(|| {
            let now = client.now();
            client
                .with_session(|s| s.player().and_then(|p| s.entity(now, p)))
                .map(|e| e.position)
        });
        client.send_input(&drive.commands);
        {
            let mut r = record.lock().unwrap_or_else(|p| p.into_inner());
            r.inputs_sent += 1;
            if drive.leave_for.is_some() {
                r.leaves += 1;
            }
        }
        if let Some(away) = drive.leave_for {
            client.leave_for(away);
            continue;
        }
        if config.record_view {
            let now = client.now();
            let rt = client.with_session(|s| {
                s.entities(now, &mut view);
                s.render_tick(now)
            });
            if let Some(render_tick) = rt {
                let mut guard = record.lock().unwrap_or_else(|p| p.into_inner());
                let r = &mut *guard;
                let sample = ViewSample {
                    at: now,
                    render_tick,
                    entities: view.clone(),
                };
                push_bounded(&mut r.views, sample, config.max_records, &mut r.dropped);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_lists_stay_within_the_bound_and_keep_the_newest() {
        let mut list = Vec::new();
        let mut dropped = 0;
        for i in 0..10_000u32 {
            push_bounded(&mut list, i, 64, &mut dropped);
            assert!(list.len() <= 64);
        }
        assert!(list.len() >= 56, "{} kept", list.len());
        assert_eq!(list.last(), Some(&9_999));
        assert!(
            list.windows(2).all(|w| w[1] == w[0] + 1),
            "contiguous, oldest dropped"
        );
        assert_eq!(dropped + list.len() as u64, 10_000);

        let mut none = Vec::new();
        push_bounded(&mut none, 1, 0, &mut dropped);
        assert!(none.is_empty());
    }
}
