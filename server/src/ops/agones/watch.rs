//! Allocation awareness: the `GET /watch/gameserver` stream, read as it arrives (a chunked body
//! of `{"result": GameServer}` lines), each update handed to the caller (the tick loop's hook,
//! through the control channel) and its state stored in the [`AgonesLink`]. A stream that
//! drops or fails is opened again with backoff (100 ms doubling to 2 s, reset by a working
//! stream); a malformed message is logged and counted, never fatal.
//!
//! [`MatchRequest`] reads the allocation's metadata that configures the match. Keys read, from
//! the GameServer's annotations or labels (an annotation wins), all under [`KEY_PREFIX`]:
//! - `deferred-engine/map`: the map to play, `default` (the embedded arena) or the file name
//!   of a `.glb`/`.gltf` in the server's maps directory (the folder of its configured `map`,
//!   else its working directory). No path separators, at most 100 characters.
//!
//! Any other key under the prefix, and an invalid value, is logged and ignored.

use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

use tokio::io::AsyncReadExt;
use tracing::{info, warn};

use super::AgonesSdk;
use super::http::ChunkedDecoder;
use super::wire::{GameServer, WatchDecoder};

/// Prefix of the annotation and label keys the server reads.
pub const KEY_PREFIX: &str = "deferred-engine/";
/// The map key.
pub const MAP_KEY: &str = "deferred-engine/map";
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);
/// The watch stream's head must arrive within this.
const OPEN_TIMEOUT: Duration = Duration::from_secs(2);

/// A map an allocation asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MapChoice {
    /// The embedded arena.
    Default,
    /// A file name in the maps directory.
    File(String),
}

/// What an allocation's metadata asks of the match.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MatchRequest {
    pub map: Option<MapChoice>,
    /// Keys under the prefix that were not used, with the reason (for the log).
    pub ignored: Vec<String>,
}

impl MatchRequest {
    pub fn from_game_server(gs: &GameServer) -> Self {
        let mut req = MatchRequest::default();
        // Annotations first: a key seen there shadows the label.
        let mut seen = std::collections::BTreeSet::new();
        for (source, map) in [("annotation", &gs.annotations), ("label", &gs.labels)] {
            for (key, value) in map.iter().filter(|(k, _)| k.starts_with(KEY_PREFIX)) {
                if !seen.insert(key.clone()) {
                    continue;
                }
                match key.as_str() {
                    MAP_KEY => match parse_map(value) {
                        Ok(choice) => req.map = Some(choice),
                        Err(why) => req.ignored.push(format!("{source} {key}={value:?}: {why}")),
                    },
                    _ => req.ignored.push(format!(
                        "{source} {key}: unknown key (this server reads {MAP_KEY})"
                    )),
                }
            }
        }
        req
    }
}

fn parse_map(value: &str) -> Result<MapChoice, String> {
    let v = value.trim();
    if v == "default" {
        return Ok(MapChoice::Default);
    }
    if v.is_empty() || v.len() > 100 {
        return Err("expected `default` or a map file name of 1 to 100 characters".into());
    }
    if !v
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
        || v.starts_with('.')
    {
        return Err("a map file name has only letters, digits, `.`, `_` and `-` (no paths)".into());
    }
    let lower = v.to_ascii_lowercase();
    if !(lower.ends_with(".glb") || lower.ends_with(".gltf")) {
        return Err("a map file ends in .glb or .gltf".into());
    }
    Ok(MapChoice::File(v.to_string()))
}

/// Streams GameServer updates to `on_update` until the task is dropped.
pub async fn watch_loop(sdk: AgonesSdk, mut on_update: impl FnMut(GameServer) + Send) {
    let link = sdk.link().clone();
    let mut backoff = BACKOFF_MIN;
    let mut failing = false;
    loop {
        match super::http::open_stream(sdk.addr(), "/watch/gameserver", OPEN_TIMEOUT).await {
            Ok((mut stream, head, leftover)) if (200..300).contains(&head.status) => {
                link.answered(sdk.now());
                if failing {
                    info!("Agones watch stream open again");
                }
                failing = false;
                let mut chunks = head.chunked.then(ChunkedDecoder::default);
                let mut lines = WatchDecoder::default();
                let mut body = Vec::new();
                let mut messages = Vec::new();
                let mut buf = vec![0u8; 16 * 1024];
                let mut pending = leftover;
                let mut got_any = false;
                loop {
                    body.clear();
                    let broken = match chunks.as_mut() {
                        Some(c) => c.push(&pending, &mut body).err(),
                        None => {
                            body.extend_from_slice(&pending);
                            None
                        }
                    };
                    lines.push(&body, &mut messages);
                    for m in messages.drain(..) {
                        match m {
                            Ok(gs) => {
                                got_any = true;
                                link.watch_messages.fetch_add(1, Relaxed);
                                link.answered(sdk.now());
                                link.set_state(gs.state);
                                on_update(gs);
                            }
                            Err(e) => {
                                link.watch_malformed.fetch_add(1, Relaxed);
                                warn!(error = %e, "Agones watch message ignored");
                            }
                        }
                    }
                    if let Some(why) = broken {
                        warn!(reason = %why, "Agones watch stream broken; reconnecting");
                        break;
                    }
                    if chunks.as_ref().is_some_and(ChunkedDecoder::finished) {
                        break;
                    }
                    match stream.read(&mut buf).await {
                        Ok(0) | Err(_) => break,
                        Ok(n) => pending = buf[..n].to_vec(),
                    }
                }
                info!("Agones watch stream ended; reconnecting");
                if got_any {
                    backoff = BACKOFF_MIN;
                }
            }
            Ok((_, head, _)) => {
                if !failing {
                    warn!(
                        status = head.status,
                        "Agones watch refused; retrying with backoff"
                    );
                }
                failing = true;
            }
            Err(e) => {
                if !failing {
                    warn!(error = %e, "Agones watch stream unavailable; retrying with backoff");
                }
                failing = true;
            }
        }
        link.watch_reconnects.fetch_add(1, Relaxed);
        tokio::time::sleep(backoff).await;
        backoff = (backoff * 2).min(BACKOFF_MAX);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::agones::wire::GsState;

    fn gs(annotations: &[(&str, &str)], labels: &[(&str, &str)]) -> GameServer {
        let map = |kv: &[(&str, &str)]| {
            kv.iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        };
        GameServer {
            name: "gs".into(),
            state: GsState::Allocated,
            state_name: "Allocated".into(),
            labels: map(labels),
            annotations: map(annotations),
        }
    }

    #[test]
    fn allocation_metadata_configures_the_map() {
        let r = MatchRequest::from_game_server(&gs(&[(MAP_KEY, "arena-b.glb")], &[]));
        assert_eq!(r.map, Some(MapChoice::File("arena-b.glb".into())));
        assert!(r.ignored.is_empty());
        // The annotation wins over the label; foreign keys are not ours to judge.
        let r = MatchRequest::from_game_server(&gs(
            &[(MAP_KEY, "default"), ("agones.dev/last-allocated", "x")],
            &[(MAP_KEY, "other.glb")],
        ));
        assert_eq!((r.map, r.ignored.len()), (Some(MapChoice::Default), 0));
        // A label alone works too.
        let r = MatchRequest::from_game_server(&gs(&[], &[(MAP_KEY, "x.gltf")]));
        assert_eq!(r.map, Some(MapChoice::File("x.gltf".into())));
        assert_eq!(
            MatchRequest::from_game_server(&gs(&[], &[])),
            MatchRequest::default()
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_ignored_with_a_reason() {
        for bad in [
            "../etc/passwd.glb",
            "/abs.glb",
            "maps/a.glb",
            ".hidden.glb",
            "arena.txt",
            "",
            "a b.glb",
            &"x".repeat(200),
        ] {
            let r = MatchRequest::from_game_server(&gs(&[(MAP_KEY, bad)], &[]));
            assert_eq!(r.map, None, "{bad}");
            assert_eq!(r.ignored.len(), 1, "{bad}");
            assert!(r.ignored[0].contains(MAP_KEY), "{:?}", r.ignored);
        }
        let r = MatchRequest::from_game_server(&gs(&[("deferred-engine/mode", "ctf")], &[]));
        assert_eq!(r.map, None);
        assert!(r.ignored[0].contains("unknown key"), "{:?}", r.ignored);
    }
}
