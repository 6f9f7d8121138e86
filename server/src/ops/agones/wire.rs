//! The SDK sidecar's REST shapes (`../shared/agones/sdk-rest-*.swagger.json`), read and written
//! without I/O: the `GameServer` the watch stream and `GET /gameserver` carry, the newline-
//! delimited `{"result": GameServer}` watch stream, the Beta `List` and `Counter` answers, the
//! `google.rpc.Status` error body, and the request bodies (int64 fields as JSON strings, as the
//! proto3 JSON mapping writes them). Whatever the sidecar sends, a bad message is a
//! [`WireError`], never a panic.

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};

/// A GameServer's lifecycle state, as Agones names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum GsState {
    PortAllocation,
    Creating,
    Starting,
    Scheduled,
    RequestReady,
    Ready,
    Reserved,
    Allocated,
    Shutdown,
    Error,
    Unhealthy,
    /// A state this server does not know (a newer Agones).
    Unknown,
}

impl GsState {
    /// Every state with its Agones name, in lifecycle order (the metrics' `state` label).
    pub const ALL: [(GsState, &'static str); 11] = [
        (GsState::PortAllocation, "PortAllocation"),
        (GsState::Creating, "Creating"),
        (GsState::Starting, "Starting"),
        (GsState::Scheduled, "Scheduled"),
        (GsState::RequestReady, "RequestReady"),
        (GsState::Ready, "Ready"),
        (GsState::Reserved, "Reserved"),
        (GsState::Allocated, "Allocated"),
        (GsState::Shutdown, "Shutdown"),
        (GsState::Error, "Error"),
        (GsState::Unhealthy, "Unhealthy"),
    ];

    pub fn parse(name: &str) -> Self {
        Self::ALL
            .iter()
            .find(|(_, n)| *n == name)
            .map_or(GsState::Unknown, |(s, _)| *s)
    }

    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(s, _)| *s == self)
            .map_or("Unknown", |(_, n)| n)
    }
}

/// What the server reads of a GameServer (`sdkGameServer`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GameServer {
    pub name: String,
    pub state: GsState,
    /// The state as sent (differs from `state.name()` for an unknown state).
    pub state_name: String,
    pub labels: BTreeMap<String, String>,
    pub annotations: BTreeMap<String, String>,
}

/// A message from the sidecar the server could not use.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("malformed JSON from the Agones sidecar: {0}")]
    Malformed(String),
    #[error("unexpected shape from the Agones sidecar: {0}")]
    Shape(String),
    #[error("the Agones sidecar's watch stream reported an error: {0}")]
    StreamError(String),
    #[error("a watch message longer than {0} bytes from the Agones sidecar")]
    TooLong(usize),
}

fn object<'a>(v: &'a Value, what: &str) -> Result<&'a Map<String, Value>, WireError> {
    v.as_object()
        .ok_or_else(|| WireError::Shape(format!("{what} is not an object")))
}

/// A `map<string, string>`; a missing or null field is empty, non-string values are refused.
fn string_map(v: Option<&Value>, what: &str) -> Result<BTreeMap<String, String>, WireError> {
    let Some(v) = v.filter(|v| !v.is_null()) else {
        return Ok(BTreeMap::new());
    };
    object(v, what)?
        .iter()
        .map(|(k, v)| match v.as_str() {
            Some(s) => Ok((k.clone(), s.to_string())),
            None => Err(WireError::Shape(format!("{what}.{k} is not a string"))),
        })
        .collect()
}

/// An int64 field: the proto3 JSON mapping writes it as a string, but a number is accepted.
fn int64(v: Option<&Value>, what: &str) -> Result<i64, WireError> {
    match v {
        None | Some(Value::Null) => Ok(0),
        Some(Value::String(s)) => s
            .parse()
            .map_err(|_| WireError::Shape(format!("{what} is not an int64: {s:?}"))),
        Some(Value::Number(n)) => n
            .as_i64()
            .ok_or_else(|| WireError::Shape(format!("{what} is not an int64: {n}"))),
        Some(other) => Err(WireError::Shape(format!("{what} is not an int64: {other}"))),
    }
}

fn parse_json(text: &str) -> Result<Value, WireError> {
    serde_json::from_str(text).map_err(|e| WireError::Malformed(e.to_string()))
}

/// An `sdkGameServer` object.
pub fn game_server_from(v: &Value) -> Result<GameServer, WireError> {
    let gs = object(v, "GameServer")?;
    let meta = match gs.get("object_meta") {
        Some(m) if !m.is_null() => Some(object(m, "object_meta")?),
        _ => None,
    };
    let status = match gs.get("status") {
        Some(s) if !s.is_null() => Some(object(s, "status")?),
        _ => None,
    };
    let state_name = match status.and_then(|s| s.get("state")) {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(other) => return Err(WireError::Shape(format!("status.state is {other}"))),
    };
    let name = match meta.and_then(|m| m.get("name")) {
        Some(Value::String(s)) => s.clone(),
        _ => String::new(),
    };
    Ok(GameServer {
        name,
        state: GsState::parse(&state_name),
        state_name,
        labels: string_map(meta.and_then(|m| m.get("labels")), "object_meta.labels")?,
        annotations: string_map(
            meta.and_then(|m| m.get("annotations")),
            "object_meta.annotations",
        )?,
    })
}

/// `GET /gameserver`'s answer.
pub fn parse_game_server(text: &str) -> Result<GameServer, WireError> {
    game_server_from(&parse_json(text)?)
}

/// One message of `GET /watch/gameserver`: `{"result": GameServer}`, or `{"error": Status}`.
pub fn parse_watch_message(text: &str) -> Result<GameServer, WireError> {
    let v = parse_json(text)?;
    let o = object(&v, "watch message")?;
    if let Some(result) = o.get("result") {
        return game_server_from(result);
    }
    if let Some(e) = o.get("error") {
        let status = rpc_status_from(e);
        return Err(WireError::StreamError(status.map_or_else(
            || e.to_string(),
            |s| format!("code {}: {}", s.code, s.message),
        )));
    }
    Err(WireError::Shape(
        "watch message has neither `result` nor `error`".into(),
    ))
}

/// Splits the watch stream's body into messages (one JSON object per line, as the gateway
/// writes them), whatever the split of the bytes; a line that is too long is dropped whole.
#[derive(Debug)]
pub struct WatchDecoder {
    line: Vec<u8>,
    max: usize,
    skipping: bool,
}

/// The longest watch message accepted (a GameServer with many labels is a few kB).
pub const MAX_WATCH_MESSAGE: usize = 1 << 20;

impl Default for WatchDecoder {
    fn default() -> Self {
        Self::new(MAX_WATCH_MESSAGE)
    }
}

impl WatchDecoder {
    pub fn new(max: usize) -> Self {
        Self {
            line: Vec::new(),
            max,
            skipping: false,
        }
    }

    /// Feeds body bytes; each complete message (or the reason it is unusable) goes to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Result<GameServer, WireError>>) {
        for &b in bytes {
            if b == b'\n' {
                if self.skipping {
                    self.skipping = false;
                } else {
                    let text = String::from_utf8_lossy(&self.line);
                    if !text.trim().is_empty() {
                        out.push(parse_watch_message(&text));
                    }
                }
                self.line.clear();
            } else if !self.skipping {
                self.line.push(b);
                if self.line.len() > self.max {
                    out.push(Err(WireError::TooLong(self.max)));
                    self.line.clear();
                    self.skipping = true;
                }
            }
        }
    }
}

/// A Beta `List` (`betaList`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ListStatus {
    pub name: String,
    pub capacity: i64,
    pub values: Vec<String>,
}

pub fn parse_list(text: &str) -> Result<ListStatus, WireError> {
    let v = parse_json(text)?;
    let o = object(&v, "List")?;
    let values = match o.get("values") {
        None | Some(Value::Null) => Vec::new(),
        Some(Value::Array(a)) => a
            .iter()
            .map(|v| {
                v.as_str()
                    .map(str::to_string)
                    .ok_or_else(|| WireError::Shape(format!("List value {v} is not a string")))
            })
            .collect::<Result<_, _>>()?,
        Some(other) => return Err(WireError::Shape(format!("List.values is {other}"))),
    };
    Ok(ListStatus {
        name: o
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string(),
        capacity: int64(o.get("capacity"), "List.capacity")?,
        values,
    })
}

/// A Beta `Counter` (`betaCounter`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterStatus {
    pub count: i64,
    pub capacity: i64,
}

pub fn parse_counter(text: &str) -> Result<CounterStatus, WireError> {
    let v = parse_json(text)?;
    let o = object(&v, "Counter")?;
    Ok(CounterStatus {
        count: int64(o.get("count"), "Counter.count")?,
        capacity: int64(o.get("capacity"), "Counter.capacity")?,
    })
}

/// The error body the gateway sends with a non-2xx status (`googlerpcStatus`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RpcStatus {
    pub code: i64,
    pub message: String,
}

/// gRPC status codes the player tracking reads.
pub const CODE_NOT_FOUND: i64 = 5;
pub const CODE_ALREADY_EXISTS: i64 = 6;
pub const CODE_OUT_OF_RANGE: i64 = 11;

fn rpc_status_from(v: &Value) -> Option<RpcStatus> {
    let o = v.as_object()?;
    Some(RpcStatus {
        code: o.get("code").and_then(Value::as_i64)?,
        message: o
            .get("message")
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string(),
    })
}

/// The status in an error answer's body, when it is one.
pub fn parse_rpc_status(text: &str) -> Option<RpcStatus> {
    rpc_status_from(&serde_json::from_str(text).ok()?)
}

/// `SDKAddListValueBody` / `SDKRemoveListValueBody`.
pub fn list_value_body(value: &str) -> String {
    json!({ "value": value }).to_string()
}

/// `PATCH /v1beta1/lists/{name}` setting the capacity only (the gateway derives the field mask
/// from the fields present).
pub fn list_capacity_body(capacity: i64) -> String {
    json!({ "capacity": capacity.to_string() }).to_string()
}

/// `PATCH /v1beta1/counters/{name}` setting the count and the capacity (a CountSet: absolute,
/// so sending it twice is harmless).
pub fn counter_set_body(count: i64, capacity: i64) -> String {
    json!({ "count": count.to_string(), "capacity": capacity.to_string() }).to_string()
}

/// `sdkDuration` for `POST /reserve`.
pub fn duration_body(seconds: u32) -> String {
    json!({ "seconds": seconds.to_string() }).to_string()
}

/// `sdkKeyValue` for `PUT /metadata/label` and `/metadata/annotation`.
pub fn key_value_body(key: &str, value: &str) -> String {
    json!({ "key": key, "value": value }).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALLOCATED: &str = r#"{"result":{"object_meta":{"name":"gs-1","namespace":"default","uid":"u","resource_version":"7","generation":"3","creation_timestamp":"1700000000","labels":{"agones.dev/fleet":"f"},"annotations":{"deferred-engine/map":"b.glb"}},"spec":{"health":{"period_seconds":5}},"status":{"state":"Allocated","address":"10.0.0.1","ports":[{"name":"game","port":7000}],"lists":{"players":{"capacity":"16","values":["1"]}}}}}"#;

    #[test]
    fn watch_messages_parse() {
        let gs = parse_watch_message(ALLOCATED).unwrap();
        assert_eq!(gs.name, "gs-1");
        assert_eq!(gs.state, GsState::Allocated);
        assert_eq!(gs.labels["agones.dev/fleet"], "f");
        assert_eq!(gs.annotations["deferred-engine/map"], "b.glb");
        // Missing parts are empty, an unknown state is kept by name.
        let gs = parse_watch_message(r#"{"result":{"status":{"state":"Hibernating"}}}"#).unwrap();
        assert_eq!(
            (gs.state, gs.state_name.as_str()),
            (GsState::Unknown, "Hibernating")
        );
        assert!(gs.labels.is_empty() && gs.name.is_empty());
        let e = parse_watch_message(r#"{"error":{"code":14,"message":"unavailable"}}"#);
        assert_eq!(
            e,
            Err(WireError::StreamError("code 14: unavailable".into()))
        );
        for state in GsState::ALL {
            assert_eq!(GsState::parse(state.1), state.0);
            assert_eq!(state.0.name(), state.1);
        }
    }

    #[test]
    fn malformed_watch_messages_are_errors_not_panics() {
        for bad in [
            "{",
            "[]",
            "null",
            "\"result\"",
            r#"{"result":[]}"#,
            r#"{"result":{"status":{"state":7}}}"#,
            r#"{"result":{"object_meta":{"labels":{"a":1}}}}"#,
            r#"{"result":{"object_meta":"x"}}"#,
            r#"{"other":{}}"#,
            "\u{0}\u{1}binary",
        ] {
            assert!(parse_watch_message(bad).is_err(), "{bad}");
        }
        assert!(matches!(
            parse_watch_message("{\"result\":"),
            Err(WireError::Malformed(_))
        ));
    }

    #[test]
    fn the_stream_splits_into_messages_in_any_split() {
        let stream = format!("{ALLOCATED}\n\n{{garbage\n{ALLOCATED}\n{{\"result\":{{}}");
        let bytes = stream.as_bytes();
        for split in [1, 7, 100, bytes.len() - 3] {
            let mut d = WatchDecoder::default();
            let mut out = Vec::new();
            d.push(&bytes[..split], &mut out);
            d.push(&bytes[split..], &mut out);
            assert_eq!(out.len(), 3, "split {split}: {out:?}");
            assert!(out[0].is_ok() && out[1].is_err() && out[2].is_ok());
            // The unterminated tail completes with its newline.
            d.push(b"\n", &mut out);
            assert_eq!(out.len(), 4);
        }
        let mut d = WatchDecoder::new(16);
        let mut out = Vec::new();
        d.push(&[b'x'; 40], &mut out);
        d.push(b"\n{\"result\":{}}\n", &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0], Err(WireError::TooLong(16)));
        assert!(out[1].is_ok());
    }

    #[test]
    fn lists_counters_and_errors_parse() {
        let l = parse_list(r#"{"name":"players","capacity":"16","values":["3","9"]}"#).unwrap();
        assert_eq!(l.capacity, 16);
        assert_eq!(l.values, ["3", "9"]);
        let l = parse_list(r#"{"name":"players","capacity":4}"#).unwrap();
        assert!(l.values.is_empty());
        assert_eq!(l.capacity, 4);
        for bad in [
            r#"{"values":[1]}"#,
            r#"{"values":"x"}"#,
            r#"{"capacity":"lots"}"#,
            r#"{"capacity":true}"#,
            "[",
            "7",
        ] {
            assert!(parse_list(bad).is_err(), "{bad}");
        }
        assert_eq!(
            parse_counter(r#"{"name":"sessions","count":"3","capacity":"24"}"#),
            Ok(CounterStatus {
                count: 3,
                capacity: 24
            })
        );
        assert!(parse_counter(r#"{"count":"x"}"#).is_err());
        assert_eq!(
            parse_rpc_status(r#"{"code":6,"message":"already exists","details":[]}"#),
            Some(RpcStatus {
                code: CODE_ALREADY_EXISTS,
                message: "already exists".into()
            })
        );
        assert_eq!(parse_rpc_status("not json"), None);
        assert_eq!(parse_rpc_status(r#"{"message":"no code"}"#), None);
    }

    #[test]
    fn request_bodies_follow_the_proto_json_mapping() {
        let v = |s: String| serde_json::from_str::<Value>(&s).unwrap();
        assert_eq!(v(list_value_body("a\"b")), json!({"value": "a\"b"}));
        assert_eq!(v(list_capacity_body(16)), json!({"capacity": "16"}));
        assert_eq!(
            v(counter_set_body(2, 24)),
            json!({"count": "2", "capacity": "24"})
        );
        assert_eq!(v(duration_body(30)), json!({"seconds": "30"}));
        assert_eq!(
            v(key_value_body("accepting", "false")),
            json!({"key": "accepting", "value": "false"})
        );
    }
}
