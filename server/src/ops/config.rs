//! The dedicated server's configuration: `server.toml` (every key optional, unknown keys
//! rejected), overridden by command-line flags, validated as a whole before anything starts.
//! `--print-default-config` prints [`default_config_toml`], the defaults with a comment per key.
//! An invalid file or flag is a [`ConfigError`] that names the key and the reason.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use engine_protocol::messages::{MAX_CLIENT_DATAGRAM, MAX_CLIENT_MESSAGE};
use serde::{Deserialize, Serialize};

use crate::net::limits::NetLimits;

/// Log line format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    Text,
    Json,
}

/// Orchestrator integration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Orchestrator {
    None,
    Agones,
}

/// Every setting of a dedicated server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServerConfig {
    /// UDP address the QUIC endpoint binds.
    pub bind: SocketAddr,
    pub max_players: u32,
    /// Spectators allowed at once (their own slots; 0: none).
    pub max_spectators: u32,
    /// Simulation ticks per second.
    pub tick_rate: u32,
    /// Snapshots per second sent to each client.
    pub snapshot_rate: u32,
    /// Lag compensation: the most milliseconds a hitscan shot is rewound to what its shooter
    /// saw; 0 turns it off.
    pub max_unlag_ms: u32,
    /// Map file; the embedded default arena when empty.
    pub map: Option<PathBuf>,
    /// Outbound bytes per second per client.
    pub bandwidth_cap: u32,
    /// Certificate, checkpoints and the fingerprint file live here.
    pub state_dir: PathBuf,
    pub log_format: LogFormat,
    /// Loopback HTTP address for `/metrics`, `/healthz` and `/readyz`; empty disables it.
    #[serde(with = "optional_addr")]
    pub metrics_addr: Option<SocketAddr>,
    /// Seconds between world checkpoints; 0 disables periodic checkpoints.
    pub checkpoint_interval_s: u32,
    /// Seconds of warning clients get before a shutdown.
    pub shutdown_countdown_s: u32,
    /// Seconds without traffic before a client is dropped.
    pub idle_timeout_s: u32,
    /// Local bot players the server adds itself.
    pub bots: u32,
    /// Seed of the world's random numbers.
    pub seed: u64,
    /// Run the soak harness's physics invariants on every tick (`ops::soak_check`): a soak
    /// target's mode, reported in /metrics and `status`.
    pub soak_invariants: bool,
    /// Threads the simulation spreads the characters' moves over; 0: the available cores
    /// minus one (for networking), at least one. The world is the same on any number.
    pub sim_threads: u32,
    /// Certificate chain and private key (PEM); a self-signed pair in `state_dir` when absent.
    pub cert_file: Option<PathBuf>,
    pub key_file: Option<PathBuf>,
    pub orchestrator: Orchestrator,
    /// Connections (handshaking or playing) from one IP address at once.
    pub max_connections_per_ip: u32,
    /// New handshakes per second from all addresses (excess Initials ignored before TLS).
    pub handshakes_per_s: u32,
    /// New handshakes per second from one IP address.
    pub handshakes_per_ip_per_s: u32,
    /// Datagrams per second one client may send (excess dropped and counted).
    pub client_messages_per_s: u32,
    /// Bytes per second one client may send (datagrams and control stream).
    pub client_bytes_per_s: u32,
    /// Seconds over a client rate limit before the client is disconnected; 0 only drops.
    pub rate_limit_kick_s: u32,
    /// Longest control-stream message a client may send (payload bytes).
    pub max_message_bytes: u32,
    /// Longest datagram a client may send (bytes).
    pub max_datagram_bytes: u32,
}

impl ServerConfig {
    /// The simulation's thread count `sim_threads` asks for on this machine.
    pub fn sim_thread_count(&self) -> usize {
        match self.sim_threads {
            0 => std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .saturating_sub(1)
                .max(1),
            n => n as usize,
        }
    }
}

impl Default for ServerConfig {
    fn default() -> Self {
        let limits = NetLimits::default();
        Self {
            bind: "0.0.0.0:4433".parse().expect("valid literal"),
            max_players: 16,
            max_spectators: 8,
            tick_rate: 60,
            snapshot_rate: 30,
            max_unlag_ms: 250,
            map: None,
            bandwidth_cap: 64 * 1024,
            state_dir: crate::net::tls::default_state_dir(),
            log_format: LogFormat::Text,
            metrics_addr: Some("127.0.0.1:9100".parse().expect("valid literal")),
            checkpoint_interval_s: 30,
            shutdown_countdown_s: 10,
            idle_timeout_s: 10,
            bots: 0,
            seed: 2011,
            soak_invariants: false,
            sim_threads: 0,
            cert_file: None,
            key_file: None,
            orchestrator: Orchestrator::None,
            max_connections_per_ip: limits.max_connections_per_ip,
            handshakes_per_s: limits.handshakes_per_s,
            handshakes_per_ip_per_s: limits.handshakes_per_ip_per_s,
            client_messages_per_s: limits.client_messages_per_s,
            client_bytes_per_s: limits.client_bytes_per_s,
            rate_limit_kick_s: limits.rate_limit_kick_s,
            max_message_bytes: limits.max_stream_message as u32,
            max_datagram_bytes: limits.max_datagram as u32,
        }
    }
}

impl ServerConfig {
    /// The connection and traffic limits this configuration sets.
    pub fn net_limits(&self) -> NetLimits {
        NetLimits {
            max_connections_per_ip: self.max_connections_per_ip,
            handshakes_per_s: self.handshakes_per_s,
            handshakes_per_ip_per_s: self.handshakes_per_ip_per_s,
            client_messages_per_s: self.client_messages_per_s,
            client_bytes_per_s: self.client_bytes_per_s,
            rate_limit_kick_s: self.rate_limit_kick_s,
            max_stream_message: self.max_message_bytes as usize,
            max_datagram: self.max_datagram_bytes as usize,
        }
    }
}

/// A configuration problem, naming the key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {reason}")]
    Read { path: String, reason: String },
    #[error("{path}:{line}:{column}: {reason}")]
    Parse {
        path: String,
        line: usize,
        column: usize,
        reason: String,
    },
    #[error("invalid `{key}`: {reason}")]
    Invalid { key: &'static str, reason: String },
}

fn invalid(key: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key,
        reason: reason.into(),
    }
}

/// Flags that override the file, one per key (clap, flattened into the server's arguments).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigFlags {
    /// Configuration file (TOML); `server.toml` in the working directory when present.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// UDP address to bind, e.g. 0.0.0.0:4433.
    #[arg(long)]
    pub bind: Option<SocketAddr>,
    /// UDP port (keeps the bind address's IP).
    #[arg(long)]
    pub port: Option<u16>,
    /// Players allowed at once.
    #[arg(long, alias = "max-clients")]
    pub max_players: Option<u32>,
    /// Spectators allowed at once (0: none).
    #[arg(long)]
    pub max_spectators: Option<u32>,
    /// Simulation ticks per second.
    #[arg(long)]
    pub tick_rate: Option<u32>,
    /// Snapshots per second per client.
    #[arg(long)]
    pub snapshot_rate: Option<u32>,
    /// Map file (.glb or .gltf); the embedded default arena when omitted.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Outbound bytes per second per client.
    #[arg(long, alias = "bytes-per-second")]
    pub bandwidth_cap: Option<u32>,
    /// Certificate, checkpoints and the fingerprint file (default:
    /// $XDG_STATE_HOME/deferred-engine/server or ~/.local/state/deferred-engine/server).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Log lines as text or JSON (RUST_LOG sets the level).
    #[arg(long, value_enum)]
    pub log_format: Option<LogFormat>,
    /// Loopback address for metrics and health; `off` disables it.
    #[arg(long, value_parser = parse_optional_addr)]
    pub metrics_addr: Option<OptionalAddr>,
    /// Seconds between world checkpoints; 0 disables them.
    #[arg(long)]
    pub checkpoint_interval_s: Option<u32>,
    /// Seconds of warning before a shutdown.
    #[arg(long)]
    pub shutdown_countdown_s: Option<u32>,
    /// Seconds without traffic before a client is dropped.
    #[arg(long)]
    pub idle_timeout_s: Option<u32>,
    /// Local bot players to add.
    #[arg(long)]
    pub bots: Option<u32>,
    /// Seed of the world's and the bots' random numbers.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Check the soak invariants on every tick and report them in /metrics and `status` (for
    /// servers that `soak run --target` aims bots at).
    #[arg(long)]
    pub soak_invariants: bool,
    /// Simulation threads (0: the available cores minus one).
    #[arg(long)]
    pub sim_threads: Option<u32>,
    /// PEM certificate chain instead of the self-signed one (needs --key-file).
    #[arg(long, alias = "cert")]
    pub cert_file: Option<PathBuf>,
    /// PEM private key of --cert-file.
    #[arg(long, alias = "key")]
    pub key_file: Option<PathBuf>,
    /// `agones` reports Ready/Health/Shutdown to the Agones SDK sidecar.
    #[arg(long, value_enum)]
    pub orchestrator: Option<Orchestrator>,
    /// Connections from one IP address at once.
    #[arg(long)]
    pub max_connections_per_ip: Option<u32>,
    /// New handshakes per second, all addresses together.
    #[arg(long)]
    pub handshakes_per_s: Option<u32>,
    /// New handshakes per second from one IP address.
    #[arg(long)]
    pub handshakes_per_ip_per_s: Option<u32>,
    /// Datagrams per second one client may send.
    #[arg(long)]
    pub client_messages_per_s: Option<u32>,
    /// Bytes per second one client may send.
    #[arg(long)]
    pub client_bytes_per_s: Option<u32>,
    /// Seconds over a client rate limit before disconnecting it (0: only drop).
    #[arg(long)]
    pub rate_limit_kick_s: Option<u32>,
    /// Longest control-stream message a client may send, bytes.
    #[arg(long)]
    pub max_message_bytes: Option<u32>,
    /// Longest datagram a client may send, bytes.
    #[arg(long)]
    pub max_datagram_bytes: Option<u32>,
}

/// An address or `off`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OptionalAddr(pub Option<SocketAddr>);

fn parse_optional_addr(s: &str) -> Result<OptionalAddr, String> {
    if s.eq_ignore_ascii_case("off") || s.is_empty() {
        return Ok(OptionalAddr(None));
    }
    s.parse()
        .map(|a| OptionalAddr(Some(a)))
        .map_err(|e| format!("`{s}` is not an address like 127.0.0.1:9100 or `off`: {e}"))
}

impl ServerConfig {
    /// Parses a TOML document; `path` names it in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        toml::from_str::<ServerConfig>(text).map_err(|e| {
            let (line, column) = e
                .span()
                .map(|span| line_column(text, span.start))
                .unwrap_or((1, 1));
            ConfigError::Parse {
                path: path.to_string(),
                line,
                column,
                reason: e.message().to_string(),
            }
        })
    }

    /// Reads a file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The configuration to run with: the file the flags name (or `server.toml` if it exists in
    /// the working directory, or the defaults), the flags applied over it, validated.
    pub fn resolve(flags: &ConfigFlags) -> Result<Self, ConfigError> {
        let mut config = match &flags.config {
            Some(path) => Self::from_file(path)?,
            None if Path::new("server.toml").is_file() => {
                Self::from_file(Path::new("server.toml"))?
            }
            None => Self::default(),
        };
        config.apply(flags);
        config.validate()?;
        Ok(config)
    }

    /// Applies the flags that were given.
    pub fn apply(&mut self, f: &ConfigFlags) {
        if let Some(v) = f.bind {
            self.bind = v;
        }
        if let Some(port) = f.port {
            self.bind.set_port(port);
        }
        if f.soak_invariants {
            self.soak_invariants = true;
        }
        macro_rules! take {
            ($($field:ident),*) => {$(
                if let Some(v) = &f.$field {
                    self.$field = v.clone();
                }
            )*};
        }
        take!(
            max_players,
            max_spectators,
            tick_rate,
            snapshot_rate,
            bandwidth_cap,
            state_dir,
            log_format,
            checkpoint_interval_s,
            shutdown_countdown_s,
            idle_timeout_s,
            bots,
            seed,
            sim_threads,
            orchestrator,
            max_connections_per_ip,
            handshakes_per_s,
            handshakes_per_ip_per_s,
            client_messages_per_s,
            client_bytes_per_s,
            rate_limit_kick_s,
            max_message_bytes,
            max_datagram_bytes
        );
        if let Some(v) = &f.map {
            self.map = Some(v.clone());
        }
        if let Some(v) = f.metrics_addr {
            self.metrics_addr = v.0;
        }
        if let Some(v) = &f.cert_file {
            self.cert_file = Some(v.clone());
        }
        if let Some(v) = &f.key_file {
            self.key_file = Some(v.clone());
        }
    }

    /// Checks every value and their combinations.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_unlag_ms > 1000 {
            return Err(invalid(
                "max_unlag_ms",
                format!("{} is outside 0..=1000", self.max_unlag_ms),
            ));
        }
        if self.sim_threads > 256 {
            return Err(invalid(
                "sim_threads",
                format!("{} is outside 0..=256", self.sim_threads),
            ));
        }
        if !(1..=1024).contains(&self.max_players) {
            return Err(invalid(
                "max_players",
                format!("{} is outside 1..=1024", self.max_players),
            ));
        }
        if self.max_spectators > 1024 {
            return Err(invalid(
                "max_spectators",
                format!("{} is outside 0..=1024", self.max_spectators),
            ));
        }
        if !(1..=1000).contains(&self.tick_rate) {
            return Err(invalid(
                "tick_rate",
                format!("{} is outside 1..=1000", self.tick_rate),
            ));
        }
        if self.snapshot_rate == 0 || self.snapshot_rate > self.tick_rate {
            return Err(invalid(
                "snapshot_rate",
                format!(
                    "{} must be within 1..=tick_rate ({})",
                    self.snapshot_rate, self.tick_rate
                ),
            ));
        }
        if !self.tick_rate.is_multiple_of(self.snapshot_rate) {
            return Err(invalid(
                "snapshot_rate",
                format!(
                    "{} must divide the tick rate {} (snapshots go out every N ticks)",
                    self.snapshot_rate, self.tick_rate
                ),
            ));
        }
        if self.bandwidth_cap < 4 * 1024 {
            return Err(invalid(
                "bandwidth_cap",
                format!(
                    "{} B/s is below the 4096 B/s a client needs to stay in sync",
                    self.bandwidth_cap
                ),
            ));
        }
        if self.state_dir.as_os_str().is_empty() {
            return Err(invalid("state_dir", "must not be empty"));
        }
        if let Some(addr) = self.metrics_addr
            && !addr.ip().is_loopback()
        {
            return Err(invalid(
                "metrics_addr",
                format!(
                    "{addr} is not a loopback address (metrics and health are not for the public network)"
                ),
            ));
        }
        // The same fixed address for both is almost always a typo in the config. Port 0 (any
        // free port) on both is not: each gets its own.
        if self
            .metrics_addr
            .is_some_and(|m| m == self.bind && m.port() != 0)
        {
            return Err(invalid("metrics_addr", "must differ from `bind`"));
        }
        if !(1..=3600).contains(&self.idle_timeout_s) {
            return Err(invalid(
                "idle_timeout_s",
                format!("{} is outside 1..=3600", self.idle_timeout_s),
            ));
        }
        if self.shutdown_countdown_s > 3600 {
            return Err(invalid(
                "shutdown_countdown_s",
                format!("{} is above 3600", self.shutdown_countdown_s),
            ));
        }
        if self.bots > 1024 {
            return Err(invalid("bots", format!("{} is above 1024", self.bots)));
        }
        self.validate_limits()?;
        if self.cert_file.is_some() != self.key_file.is_some() {
            return Err(invalid(
                if self.cert_file.is_some() {
                    "key_file"
                } else {
                    "cert_file"
                },
                "cert_file and key_file go together",
            ));
        }
        for (key, path) in [
            ("cert_file", &self.cert_file),
            ("key_file", &self.key_file),
            ("map", &self.map),
        ] {
            if let Some(p) = path
                && !p.is_file()
            {
                return Err(invalid(
                    key,
                    format!("{} is not a readable file", p.display()),
                ));
            }
        }
        Ok(())
    }
}

impl ServerConfig {
    fn validate_limits(&self) -> Result<(), ConfigError> {
        let within = |key: &'static str, v: u32, lo: u32, hi: u32, why: &str| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(invalid(key, format!("{v} is outside {lo}..={hi}{why}")))
            }
        };
        within(
            "max_connections_per_ip",
            self.max_connections_per_ip,
            1,
            1024,
            "",
        )?;
        within("handshakes_per_s", self.handshakes_per_s, 1, 100_000, "")?;
        within(
            "handshakes_per_ip_per_s",
            self.handshakes_per_ip_per_s,
            1,
            self.handshakes_per_s.max(1),
            " (at most handshakes_per_s)",
        )?;
        // A client sends an input datagram per tick, an ack per snapshot and two pings a second.
        within(
            "client_messages_per_s",
            self.client_messages_per_s,
            self.tick_rate + self.snapshot_rate + 2,
            1_000_000,
            " (a client legitimately sends tick_rate + snapshot_rate + 2 a second)",
        )?;
        within(
            "client_bytes_per_s",
            self.client_bytes_per_s,
            4096,
            1 << 30,
            "",
        )?;
        within("rate_limit_kick_s", self.rate_limit_kick_s, 0, 3600, "")?;
        within(
            "max_message_bytes",
            self.max_message_bytes,
            64,
            MAX_CLIENT_MESSAGE as u32,
            " (the protocol's limit is the maximum)",
        )?;
        within(
            "max_datagram_bytes",
            self.max_datagram_bytes,
            128,
            MAX_CLIENT_DATAGRAM as u32,
            " (the protocol's limit is the maximum)",
        )
    }
}

/// `"127.0.0.1:9100"`, or `""` / `"off"` for none.
mod optional_addr {
    use std::net::SocketAddr;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(addr: &Option<SocketAddr>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&addr.map_or(String::new(), |a| a.to_string()))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<SocketAddr>, D::Error> {
        let text = String::deserialize(d)?;
        super::parse_optional_addr(&text)
            .map(|a| a.0)
            .map_err(serde::de::Error::custom)
    }
}

fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// The defaults as a commented `server.toml`.
pub fn default_config_toml() -> String {
    let d = ServerConfig::default();
    let metrics = d.metrics_addr.map_or(String::new(), |a| a.to_string());
    format!(
        r#"# Dedicated server configuration. Every key is optional; flags override this file
# (`server --help`). Unknown keys are an error.

# UDP address of the QUIC endpoint.
bind = "{bind}"
# Players allowed at once; further clients are refused with a reason.
max_players = {max_players}
# Spectators allowed at once (0..=1024), on their own slots: no body, no commands.
max_spectators = {max_spectators}
# Simulation ticks per second (1..=1000).
tick_rate = {tick_rate}
# Snapshots per second per client; must divide tick_rate (30 default, 60 supported).
snapshot_rate = {snapshot_rate}
# Lag compensation: hitscan shots are resolved against the players as the shooter saw them,
# rewound at most this many milliseconds (0..=1000; 0 turns it off).
max_unlag_ms = {max_unlag_ms}
# Map file (.glb or .gltf). Commented out: the embedded default arena.
# map = "assets/maps/arena.glb"
# Outbound bytes per second per client (snapshots are prioritised within it).
bandwidth_cap = {bandwidth_cap}
# Certificate, checkpoints and the fingerprint file (the default is
# $XDG_STATE_HOME/deferred-engine/server or ~/.local/state/deferred-engine/server).
state_dir = "{state_dir}"
# "text" or "json" (RUST_LOG sets the level).
log_format = "text"
# Loopback HTTP address for /metrics, /healthz and /readyz; "" disables it.
metrics_addr = "{metrics}"
# Seconds between world checkpoints in state_dir; 0 disables them.
checkpoint_interval_s = {checkpoint}
# Seconds of warning before a shutdown (SIGTERM, Ctrl-C, `shutdown` on the console).
shutdown_countdown_s = {countdown}
# Seconds without traffic before a client is dropped.
idle_timeout_s = {idle}
# Local bot players.
bots = {bots}
# Check the soak harness's physics invariants on every tick, reported in /metrics
# (engine_soak_violations_total) and `status`: for a server that soak bots are aimed at
# (`soak run --target`). Costs a little per character per tick.
soak_invariants = {soak_invariants}
# Seed of the world's random numbers.
seed = {seed}
# Threads the simulation spreads characters' moves over; 0: the cores minus one.
sim_threads = {sim_threads}
# Certificate chain and key (PEM). Commented out: a self-signed pair kept in state_dir.
# cert_file = "cert.pem"
# key_file = "key.pem"
# "none", or "agones" to report Ready/Health/Shutdown to the Agones SDK sidecar.
orchestrator = "none"

# Limits against hostile or broken peers (PROTOCOL.md, "Limits"). Each rejection is counted in
# engine_limit_rejections_total{{limit=...}}.
# Connections (handshaking or playing) from one IP address at once; more are refused.
max_connections_per_ip = {per_ip}
# New handshakes per second from all addresses together (one second of burst); excess Initial
# packets are ignored before any TLS work (a real client retransmits).
handshakes_per_s = {hs}
# New handshakes per second from one IP address (one second of burst; at most handshakes_per_s).
handshakes_per_ip_per_s = {hs_ip}
# Datagrams per second one client may send, one second of burst (at least
# tick_rate + snapshot_rate + 2); excess dropped unread and counted.
client_messages_per_s = {msgs}
# Bytes per second one client may send (datagrams and control stream, one second of burst);
# excess datagrams dropped, control-stream bytes over it disconnect.
client_bytes_per_s = {bytes}
# Seconds of continuous excess over a client rate limit before the client is disconnected
# (ProtocolViolation); 0 only drops.
rate_limit_kick_s = {kick}
# Longest control-stream message a client may send, payload bytes (64..=1024).
max_message_bytes = {max_msg}
# Longest datagram a client may send, bytes (128..=512); longer ones are dropped and counted.
max_datagram_bytes = {max_dgram}
"#,
        bind = d.bind,
        max_players = d.max_players,
        max_spectators = d.max_spectators,
        tick_rate = d.tick_rate,
        max_unlag_ms = d.max_unlag_ms,
        snapshot_rate = d.snapshot_rate,
        bandwidth_cap = d.bandwidth_cap,
        state_dir = d.state_dir.display(),
        checkpoint = d.checkpoint_interval_s,
        countdown = d.shutdown_countdown_s,
        idle = d.idle_timeout_s,
        bots = d.bots,
        seed = d.seed,
        soak_invariants = d.soak_invariants,
        sim_threads = d.sim_threads,
        per_ip = d.max_connections_per_ip,
        hs = d.handshakes_per_s,
        hs_ip = d.handshakes_per_ip_per_s,
        msgs = d.client_messages_per_s,
        bytes = d.client_bytes_per_s,
        kick = d.rate_limit_kick_s,
        max_msg = d.max_message_bytes,
        max_dgram = d.max_datagram_bytes,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printed_defaults_parse_back_to_the_defaults() {
        let parsed = ServerConfig::from_toml(&default_config_toml(), "defaults").unwrap();
        assert_eq!(parsed, ServerConfig::default());
        parsed.validate().unwrap();
    }

    #[test]
    fn errors_name_the_key_and_the_line() {
        let e = ServerConfig::from_toml("tick_rate = 60\nmax_playerz = 3\n", "s.toml").unwrap_err();
        let text = e.to_string();
        assert!(text.starts_with("s.toml:2:"), "{text}");
        assert!(text.contains("max_playerz"), "{text}");
        let e = ServerConfig::from_toml("tick_rate = \"fast\"\n", "s.toml").unwrap_err();
        assert!(e.to_string().starts_with("s.toml:1:"), "{e}");
        let e = ServerConfig::from_toml("bind = \"nowhere\"\n", "s.toml").unwrap_err();
        assert!(e.to_string().contains("s.toml:1"), "{e}");

        let bad = |edit: fn(&mut ServerConfig)| {
            let mut c = ServerConfig::default();
            edit(&mut c);
            match c.validate() {
                Err(ConfigError::Invalid { key, .. }) => key,
                other => panic!("expected a key error, got {other:?}"),
            }
        };
        assert_eq!(bad(|c| c.tick_rate = 0), "tick_rate");
        assert_eq!(bad(|c| c.snapshot_rate = 120), "snapshot_rate");
        assert_eq!(bad(|c| c.snapshot_rate = 25), "snapshot_rate");
        assert_eq!(bad(|c| c.max_players = 0), "max_players");
        assert_eq!(bad(|c| c.max_spectators = 5000), "max_spectators");
        assert_eq!(bad(|c| c.sim_threads = 300), "sim_threads");
        assert_eq!(bad(|c| c.bandwidth_cap = 100), "bandwidth_cap");
        assert_eq!(
            bad(|c| c.metrics_addr = Some("0.0.0.0:9100".parse().unwrap())),
            "metrics_addr"
        );
        assert_eq!(
            bad(|c| {
                c.bind = "127.0.0.1:4433".parse().unwrap();
                c.metrics_addr = Some(c.bind);
            }),
            "metrics_addr"
        );
        // Both on any free port: each gets its own, nothing to refuse.
        let mut ephemeral = ServerConfig::default();
        ephemeral.bind = "127.0.0.1:0".parse().unwrap();
        ephemeral.metrics_addr = Some(ephemeral.bind);
        ephemeral
            .validate()
            .expect("port 0 twice is two free ports");
        assert_eq!(
            bad(|c| c.cert_file = Some("/nonexistent.pem".into())),
            "key_file"
        );
        assert_eq!(bad(|c| c.map = Some("/nonexistent.glb".into())), "map");
        assert_eq!(bad(|c| c.idle_timeout_s = 0), "idle_timeout_s");
    }

    #[test]
    fn flags_override_the_file() {
        let mut c = ServerConfig::from_toml(
            "tick_rate = 30\nsnapshot_rate = 30\nbind = \"127.0.0.1:5000\"\n",
            "f",
        )
        .unwrap();
        let flags = ConfigFlags {
            port: Some(6000),
            tick_rate: Some(120),
            metrics_addr: Some(OptionalAddr(None)),
            ..ConfigFlags::default()
        };
        c.apply(&flags);
        assert_eq!(c.bind, "127.0.0.1:6000".parse().unwrap());
        assert_eq!((c.tick_rate, c.snapshot_rate), (120, 30));
        assert_eq!(c.metrics_addr, None);
        c.validate().unwrap();
    }

    #[test]
    fn limits_are_keys_flags_and_validated() {
        let c = ServerConfig::from_toml(
            "max_connections_per_ip = 2\nhandshakes_per_s = 10\nhandshakes_per_ip_per_s = 3\n\
             client_messages_per_s = 200\nclient_bytes_per_s = 8192\nrate_limit_kick_s = 0\n\
             max_message_bytes = 256\nmax_datagram_bytes = 300\n",
            "s.toml",
        )
        .unwrap();
        c.validate().unwrap();
        let l = c.net_limits();
        assert_eq!(
            (
                l.max_connections_per_ip,
                l.handshakes_per_s,
                l.handshakes_per_ip_per_s
            ),
            (2, 10, 3)
        );
        assert_eq!((l.client_messages_per_s, l.client_bytes_per_s), (200, 8192));
        assert_eq!(
            (l.rate_limit_kick_s, l.max_stream_message, l.max_datagram),
            (0, 256, 300)
        );
        assert_eq!(ServerConfig::default().net_limits(), NetLimits::default());
        let mut f = c.clone();
        f.apply(&ConfigFlags {
            handshakes_per_s: Some(50),
            max_datagram_bytes: Some(512),
            ..ConfigFlags::default()
        });
        assert_eq!((f.handshakes_per_s, f.max_datagram_bytes), (50, 512));
        let bad = |change: fn(&mut ServerConfig)| {
            let mut c = ServerConfig::default();
            change(&mut c);
            match c.validate() {
                Err(ConfigError::Invalid { key, .. }) => key,
                other => panic!("{other:?}"),
            }
        };
        assert_eq!(
            bad(|c| c.max_connections_per_ip = 0),
            "max_connections_per_ip"
        );
        assert_eq!(
            bad(|c| c.handshakes_per_ip_per_s = 100),
            "handshakes_per_ip_per_s"
        );
        assert_eq!(
            bad(|c| c.client_messages_per_s = 60),
            "client_messages_per_s"
        );
        assert_eq!(bad(|c| c.client_bytes_per_s = 100), "client_bytes_per_s");
        assert_eq!(bad(|c| c.max_message_bytes = 4096), "max_message_bytes");
        assert_eq!(bad(|c| c.max_datagram_bytes = 513), "max_datagram_bytes");
    }
}
