//! Player tracking with Agones Counters and Lists (Beta, feature gate `CountsAndLists`): the
//! `players` List holds the id of every player in the game (capacity = `max_players`), the
//! `sessions` Counter the live sessions, players and spectators (capacity = `max_players +
//! max_spectators`), so allocation can fill partly-full servers.
//!
//! The tick thread only diffs who is in the game ([`PlayerDiff`]) and sends [`SidecarOp`]s down
//! an unbounded channel (never blocking); one task ([`run_writer`]) applies them in order, and
//! also carries the operator's `Reserve`/`Ready`, the drain label and the final `Shutdown`, so
//! those are ordered with the player updates. Updates are idempotent: adding an id the list
//! already holds, or removing one it does not, is success (the writer checks the list when the
//! sidecar answers with an error). When the sidecar does not answer, the writer stops sending
//! single updates and re-syncs the whole list once it is back: it reads the list, removes what
//! the server does not hold, adds what is missing, sets the capacity and the counter, and
//! reads it again to confirm.

use std::collections::BTreeSet;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tracing::{debug, info, warn};

use super::wire::{self, ListStatus};
use super::{AgonesError, AgonesSdk};

/// The List and Counter names the Fleet declares (`deploy/fleet.yaml`).
pub const PLAYERS_LIST: &str = "players";
pub const SESSIONS_COUNTER: &str = "sessions";
/// Label the server sets while it accepts players (`agones.dev/sdk-accepting`: "true" /
/// "false"); the allocation example selects on it.
pub const ACCEPTING_LABEL: &str = "accepting";
/// Retry backoff of the re-sync while the sidecar is away.
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// Something for the sidecar, in the order the server decided it.
#[derive(Debug)]
pub enum SidecarOp {
    /// A player (by client id) entered the game.
    Joined(u32),
    /// A player left: quit, kick, timeout or shutdown.
    Left(u32),
    /// Live sessions now (players and spectators).
    Sessions(u32),
    /// `Reserve` for this many seconds (0: until Ready or allocated).
    Reserve(u32),
    /// `Ready` again (after a reservation).
    Ready,
    /// Whether the server accepts joins (the `accepting` label).
    Accepting(bool),
    /// `Shutdown`, after everything queued before it; the result goes back.
    Shutdown(oneshot::Sender<Result<(), String>>),
}

/// Capacities the writer keeps the List and Counter at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacities {
    pub players: u32,
    pub sessions: u32,
}

/// The players in the game, tracked on the tick thread: each call with the current ids (any
/// order) yields who left and who joined since the last call, removals first (they free list
/// capacity for the additions).
#[derive(Debug, Default)]
pub struct PlayerDiff {
    known: BTreeSet<u32>,
    scratch: BTreeSet<u32>,
}

impl PlayerDiff {
    pub fn update(&mut self, now: &[u32], out: &mut Vec<SidecarOp>) {
        self.scratch.clear();
        self.scratch.extend(now.iter().copied());
        if self.scratch == self.known {
            return;
        }
        for &gone in self.known.difference(&self.scratch) {
            out.push(SidecarOp::Left(gone));
        }
        for &new in self.scratch.difference(&self.known) {
            out.push(SidecarOp::Joined(new));
        }
        std::mem::swap(&mut self.known, &mut self.scratch);
    }

    pub fn len(&self) -> usize {
        self.known.len()
    }

    pub fn is_empty(&self) -> bool {
        self.known.is_empty()
    }
}

/// The writer's view of the truth.
#[derive(Debug, Default)]
struct Truth {
    players: BTreeSet<String>,
    sessions: u32,
}

/// Applies [`SidecarOp`]s in order until every sender is gone (see the module docs).
pub async fn run_writer(
    sdk: AgonesSdk,
    capacities: Capacities,
    mut ops: mpsc::UnboundedReceiver<SidecarOp>,
) {
    let mut truth = Truth::default();
    // Start with a full sync: the list may hold ids from before a restart of this process.
    let mut dirty = true;
    let mut backoff = BACKOFF_MIN;
    let mut failing = false;
    let link = sdk.link().clone();
    loop {
        if dirty {
            match sync(&sdk, &truth, capacities).await {
                Ok(fixed) => {
                    if failing || fixed > 0 {
                        info!(
                            fixed,
                            players = truth.players.len(),
                            "Agones players list re-synced"
                        );
                    }
                    dirty = false;
                    failing = false;
                    backoff = BACKOFF_MIN;
                    link.list_in_sync
                        .store(true, std::sync::atomic::Ordering::Relaxed);
                }
                Err(e) => {
                    link.list_in_sync
                        .store(false, std::sync::atomic::Ordering::Relaxed);
                    if !failing {
                        warn!(error = %e, "Agones players list out of sync; re-syncing with backoff");
                    }
                    failing = true;
                    // Keep taking ops (the truth moves on) until the backoff ends.
                    let sleep = tokio::time::sleep(backoff);
                    tokio::pin!(sleep);
                    loop {
                        tokio::select! {
                            () = &mut sleep => break,
                            op = ops.recv() => match op {
                                Some(op) => {
                                    if let Some(op) = apply_offline(&sdk, &mut truth, op).await {
                                        finish_shutdown(&sdk, op).await;
                                    }
                                }
                                None => return,
                            },
                        }
                    }
                    backoff = (backoff * 2).min(BACKOFF_MAX);
                    continue;
                }
            }
        }
        let Some(op) = ops.recv().await else { return };
        match op {
            SidecarOp::Joined(id) => {
                let id = id.to_string();
                truth.players.insert(id.clone());
                dirty = !add(&sdk, &id).await;
                record(&sdk, &truth);
            }
            SidecarOp::Left(id) => {
                let id = id.to_string();
                truth.players.remove(&id);
                dirty = !remove(&sdk, &id).await;
                record(&sdk, &truth);
            }
            SidecarOp::Sessions(n) => {
                truth.sessions = n;
                if let Err(e) = set_counter(&sdk, n, capacities.sessions).await {
                    debug!(error = %e, "Agones sessions counter not updated");
                    dirty = e.unreachable();
                }
            }
            other => {
                if let Some(shutdown) = apply_other(&sdk, other).await {
                    finish_shutdown(&sdk, shutdown).await;
                }
            }
        }
    }
}

/// While out of sync: player ops only move the truth (the re-sync sends it); the rest is sent.
async fn apply_offline(sdk: &AgonesSdk, truth: &mut Truth, op: SidecarOp) -> Option<SidecarOp> {
    match op {
        SidecarOp::Joined(id) => {
            truth.players.insert(id.to_string());
            None
        }
        SidecarOp::Left(id) => {
            truth.players.remove(&id.to_string());
            None
        }
        SidecarOp::Sessions(n) => {
            truth.sessions = n;
            None
        }
        other => apply_other(sdk, other).await,
    }
}

/// The lifecycle ops; `Shutdown` is handed back to be finished by the caller.
async fn apply_other(sdk: &AgonesSdk, op: SidecarOp) -> Option<SidecarOp> {
    match op {
        SidecarOp::Reserve(seconds) => match sdk.reserve(seconds).await {
            Ok(()) => info!(seconds, "Agones: Reserve"),
            Err(e) => warn!(error = %e, "Agones Reserve failed"),
        },
        SidecarOp::Ready => match sdk.ready().await {
            Ok(()) => info!("Agones: Ready"),
            Err(e) => warn!(error = %e, "Agones Ready failed"),
        },
        SidecarOp::Accepting(yes) => {
            let value = if yes { "true" } else { "false" };
            match sdk.set_label(ACCEPTING_LABEL, value).await {
                Ok(()) => info!(
                    accepting = yes,
                    "Agones: label agones.dev/sdk-{ACCEPTING_LABEL}={value}"
                ),
                Err(e) => warn!(error = %e, "Agones label {ACCEPTING_LABEL} not set"),
            }
        }
        shutdown @ SidecarOp::Shutdown(_) => return Some(shutdown),
        SidecarOp::Joined(_) | SidecarOp::Left(_) | SidecarOp::Sessions(_) => {}
    }
    None
}

async fn finish_shutdown(sdk: &AgonesSdk, op: SidecarOp) {
    if let SidecarOp::Shutdown(done) = op {
        let result = sdk.shutdown().await.map_err(|e| e.to_string());
        let _ = done.send(result);
    }
}

fn record(sdk: &AgonesSdk, truth: &Truth) {
    sdk.link().list_values.store(
        truth.players.len() as u64,
        std::sync::atomic::Ordering::Relaxed,
    );
}

fn list_path(suffix: &str) -> String {
    format!("/v1beta1/lists/{PLAYERS_LIST}{suffix}")
}

/// Reads the players list.
pub async fn get_list(sdk: &AgonesSdk) -> Result<ListStatus, AgonesError> {
    let path = list_path("");
    let answer = sdk.call("GET", &path, None).await?;
    if !answer.ok() {
        return Err(AgonesError::Answer {
            path,
            status: answer.status,
            body: answer.body,
        });
    }
    Ok(wire::parse_list(&answer.body)?)
}

/// Adds `id`; `true` when the list holds it afterwards (an "already there" answer included).
async fn add(sdk: &AgonesSdk, id: &str) -> bool {
    change(sdk, id, true).await
}

/// Removes `id`; `true` when the list lacks it afterwards (a "not there" answer included).
async fn remove(sdk: &AgonesSdk, id: &str) -> bool {
    change(sdk, id, false).await
}

/// `addValue` (`present`) or `removeValue`; a refusal is checked against the list itself, so
/// "already there" and "not there" count as done whatever status the sidecar gives them.
async fn change(sdk: &AgonesSdk, id: &str, present: bool) -> bool {
    let verb = if present { ":addValue" } else { ":removeValue" };
    match sdk
        .call("POST", &list_path(verb), Some(&wire::list_value_body(id)))
        .await
    {
        Ok(a) if a.ok() => true,
        Ok(a) => {
            let status = wire::parse_rpc_status(&a.body);
            debug!(
                id,
                verb,
                status = a.status,
                ?status,
                "refused; checking the list"
            );
            confirm(sdk, id, present).await
        }
        Err(_) => false,
    }
}

/// Whether the list holds (`present`) or lacks `id` now.
async fn confirm(sdk: &AgonesSdk, id: &str, present: bool) -> bool {
    match get_list(sdk).await {
        Ok(list) => list.values.iter().any(|v| v == id) == present,
        Err(_) => false,
    }
}

async fn set_counter(sdk: &AgonesSdk, count: u32, capacity: u32) -> Result<(), AgonesError> {
    let path = format!("/v1beta1/counters/{SESSIONS_COUNTER}");
    let answer = sdk
        .call(
            "PATCH",
            &path,
            Some(&wire::counter_set_body(count.into(), capacity.into())),
        )
        .await?;
    if !answer.ok() {
        return Err(AgonesError::Answer {
            path,
            status: answer.status,
            body: answer.body,
        });
    }
    wire::parse_counter(&answer.body)?;
    Ok(())
}

/// Brings the list and the counter to the truth; returns how many values it changed.
async fn sync(sdk: &AgonesSdk, truth: &Truth, caps: Capacities) -> Result<usize, AgonesError> {
    let link = sdk.link();
    link.list_syncs
        .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let list = get_list(sdk).await?;
    if list.capacity != i64::from(caps.players) {
        let path = list_path("");
        let a = sdk
            .call(
                "PATCH",
                &path,
                Some(&wire::list_capacity_body(caps.players.into())),
            )
            .await?;
        if !a.ok() {
            return Err(AgonesError::Answer {
                path,
                status: a.status,
                body: a.body,
            });
        }
    }
    link.list_capacity
        .store(caps.players.into(), std::sync::atomic::Ordering::Relaxed);
    let listed: BTreeSet<String> = list.values.into_iter().collect();
    let mut fixed = 0;
    for extra in listed.difference(&truth.players) {
        remove(sdk, extra).await;
        fixed += 1;
    }
    for missing in truth.players.difference(&listed) {
        add(sdk, missing).await;
        fixed += 1;
    }
    if let Err(e) = set_counter(sdk, truth.sessions, caps.sessions).await {
        if e.unreachable() {
            return Err(e);
        }
        warn!(error = %e, "Agones `{SESSIONS_COUNTER}` counter not set (is it declared in the Fleet?)");
    }
    let after = get_list(sdk).await?;
    let now: BTreeSet<String> = after.values.into_iter().collect();
    if now != truth.players {
        return Err(AgonesError::Answer {
            path: list_path(""),
            status: 200,
            body: format!(
                "the list still differs after the re-sync ({} listed, {} in the game)",
                now.len(),
                truth.players.len()
            ),
        });
    }
    record(sdk, truth);
    Ok(fixed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(ops: &[SidecarOp]) -> Vec<String> {
        ops.iter()
            .map(|o| match o {
                SidecarOp::Joined(id) => format!("+{id}"),
                SidecarOp::Left(id) => format!("-{id}"),
                other => format!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn the_diff_names_leavers_first_then_joiners_once() {
        let mut d = PlayerDiff::default();
        let mut out = Vec::new();
        d.update(&[3, 1], &mut out);
        assert_eq!(names(&out), ["+1", "+3"]);
        out.clear();
        d.update(&[1, 3], &mut out);
        assert!(out.is_empty(), "unchanged: {:?}", names(&out));
        d.update(&[4, 1, 5], &mut out);
        assert_eq!(names(&out), ["-3", "+4", "+5"]);
        out.clear();
        d.update(&[], &mut out);
        assert_eq!(names(&out), ["-1", "-4", "-5"]);
        assert!(d.is_empty());
    }
}
