//! Entity markers: turning a node's `extras` JSON into an `EntityKind`, with typed errors for
//! missing or wrongly typed keys.

use serde_json::{Map, Value};

use crate::map::{EntityKind, PickupItem};

/// Defaults for optional elevator keys.
pub const ELEVATOR_DEFAULT_WAIT_S: f32 = 2.0;
pub const ELEVATOR_DEFAULT_SPEED: f32 = 2.0;
pub const ELEVATOR_DEFAULT_DOOR_TIMEOUT_S: f32 = 3.0;
/// A jump pad's apex above the higher of its launch point and its target, when the map does
/// not say.
pub const JUMP_PAD_DEFAULT_APEX: f32 = 1.0;
/// A pickup's time to come back, and its touch box, when the map does not say.
pub const PICKUP_DEFAULT_RESPAWN_S: f32 = 30.0;
pub const PICKUP_DEFAULT_HALF_EXTENTS: [f32; 3] = [0.5, 0.5, 0.5];

/// Longest a map may make a pickup wait, and the tallest jump-pad apex (a day, a kilometre: a
/// bigger number is a broken file).
const MAX_RESPAWN_S: f32 = 86_400.0;
const MAX_APEX: f32 = 1_000.0;

/// The node's extras as a JSON object, if it is one.
pub(crate) fn extras_object(raw: Option<&str>) -> Result<Option<Map<String, Value>>, String> {
    let Some(raw) = raw else { return Ok(None) };
    match serde_json::from_str::<Value>(raw) {
        Ok(Value::Object(map)) => Ok(Some(map)),
        Ok(_) => Ok(None),
        Err(e) => Err(format!("extras are not valid JSON: {e}")),
    }
}

/// `None` when the extras do not mark an entity; `Err(problem)` when they mark one badly.
pub(crate) fn entity_kind(extras: &Map<String, Value>) -> Result<Option<EntityKind>, String> {
    let Some(tag) = extras.get("entity") else {
        return Ok(None);
    };
    let Value::String(tag) = tag else {
        return Err(format!(
            "'entity' must be a string, found {}",
            type_name(tag)
        ));
    };
    let kind = match tag.as_str() {
        "player_spawn" => EntityKind::PlayerSpawn,
        "soldier_spawn" => {
            let waypoints = match extras.get("waypoints") {
                None => Vec::new(),
                Some(Value::Array(points)) => points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| vec3(p, &format!("waypoints[{i}]")))
                    .collect::<Result<_, _>>()?,
                Some(other) => {
                    return Err(format!(
                        "'waypoints' must be an array, found {}",
                        type_name(other)
                    ));
                }
            };
            EntityKind::SoldierSpawn { waypoints }
        }
        "elevator" => {
            let floors = match extras.get("floors") {
                Some(Value::Array(floors)) if !floors.is_empty() => floors
                    .iter()
                    .enumerate()
                    .map(|(i, f)| number(f, &format!("floors[{i}]")))
                    .collect::<Result<Vec<_>, _>>()?,
                Some(Value::Array(_)) => return Err("'floors' is empty".to_owned()),
                Some(other) => {
                    return Err(format!(
                        "'floors' must be an array, found {}",
                        type_name(other)
                    ));
                }
                None => return Err("elevator needs 'floors'".to_owned()),
            };
            let wait_s = optional_number(extras, "wait")?.unwrap_or(ELEVATOR_DEFAULT_WAIT_S);
            let speed = optional_number(extras, "speed")?.unwrap_or(ELEVATOR_DEFAULT_SPEED);
            let door_timeout_s =
                optional_number(extras, "door_timeout")?.unwrap_or(ELEVATOR_DEFAULT_DOOR_TIMEOUT_S);
            if speed <= 0.0 {
                return Err(format!("'speed' must be positive, found {speed}"));
            }
            if wait_s < 0.0 || door_timeout_s < 0.0 {
                return Err("'wait' and 'door_timeout' must not be negative".to_owned());
            }
            EntityKind::Elevator {
                floors,
                wait_s,
                speed,
                door_timeout_s,
            }
        }
        "trigger" => {
            let half_extents = half_extents(extras, "trigger")?;
            let floor =
                match extras.get("floor") {
                    None => None,
                    Some(v) => Some(v.as_u64().and_then(|f| u32::try_from(f).ok()).ok_or_else(
                        || format!("'floor' must be a non-negative integer, found {v}"),
                    )?),
                };
            EntityKind::Trigger {
                half_extents,
                target: optional_string(extras, "target")?,
                action: optional_string(extras, "action")?,
                floor,
            }
        }
        "hurt" => {
            let half_extents = half_extents(extras, "hurt")?;
            let kill = optional_bool(extras, "kill")?.unwrap_or(false);
            let damage_per_s = optional_number(extras, "damage")?.unwrap_or(0.0);
            if damage_per_s < 0.0 {
                return Err(format!(
                    "'damage' must not be negative, found {damage_per_s}"
                ));
            }
            if !kill && damage_per_s == 0.0 {
                return Err("hurt needs 'damage' (per second) or 'kill': true".to_owned());
            }
            EntityKind::Hurt {
                half_extents,
                damage_per_s,
                kill,
            }
        }
        "jump_pad" => {
            let half_extents = half_extents(extras, "jump_pad")?;
            let target = required_string(extras, "target", "jump_pad")?;
            let apex = optional_number(extras, "apex")?.unwrap_or(JUMP_PAD_DEFAULT_APEX);
            if !(0.0..=MAX_APEX).contains(&apex) {
                return Err(format!("'apex' must be in 0..={MAX_APEX} m, found {apex}"));
            }
            EntityKind::JumpPad {
                half_extents,
                target,
                apex,
            }
        }
        "teleporter" => EntityKind::Teleporter {
            half_extents: half_extents(extras, "teleporter")?,
            target: required_string(extras, "target", "teleporter")?,
            keep_speed: optional_bool(extras, "keep_speed")?.unwrap_or(false),
        },
        "pickup" => {
            let item = match required_string(extras, "item", "pickup")?.as_str() {
                "health" => PickupItem::Health,
                "ammo" => PickupItem::Ammo,
                "armour" | "armor" => PickupItem::Armour,
                other => {
                    return Err(format!(
                        "'item' must be \"health\", \"ammo\" or \"armour\", found \"{other}\""
                    ));
                }
            };
            let amount = match extras.get("amount") {
                Some(v) => number(v, "amount")?,
                None => return Err("pickup needs 'amount'".to_owned()),
            };
            if amount <= 0.0 {
                return Err(format!("'amount' must be positive, found {amount}"));
            }
            let respawn_s = optional_number(extras, "respawn")?.unwrap_or(PICKUP_DEFAULT_RESPAWN_S);
            if !(0.0..=MAX_RESPAWN_S).contains(&respawn_s) {
                return Err(format!(
                    "'respawn' must be in 0..={MAX_RESPAWN_S} s, found {respawn_s}"
                ));
            }
            let half_extents = if extras.contains_key("half_extents") {
                half_extents(extras, "pickup")?
            } else {
                PICKUP_DEFAULT_HALF_EXTENTS
            };
            EntityKind::Pickup {
                item,
                amount,
                respawn_s,
                half_extents,
            }
        }
        "target" => EntityKind::Target,
        other => EntityKind::Other {
            kind: other.to_owned(),
        },
    };
    Ok(Some(kind))
}

/// A volume's positive `half_extents` (required).
fn half_extents(extras: &Map<String, Value>, what: &str) -> Result<[f32; 3], String> {
    let half_extents = match extras.get("half_extents") {
        Some(v) => vec3(v, "half_extents")?,
        None => return Err(format!("{what} needs 'half_extents'")),
    };
    if half_extents.iter().any(|h| *h <= 0.0) {
        return Err(format!(
            "'half_extents' must be positive, found {half_extents:?}"
        ));
    }
    Ok(half_extents)
}

fn required_string(extras: &Map<String, Value>, key: &str, what: &str) -> Result<String, String> {
    match optional_string(extras, key)? {
        Some(s) if !s.is_empty() => Ok(s),
        _ => Err(format!("{what} needs '{key}'")),
    }
}

fn optional_bool(extras: &Map<String, Value>, key: &str) -> Result<Option<bool>, String> {
    match extras.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Bool(b)) => Ok(Some(*b)),
        Some(other) => Err(format!(
            "'{key}' must be a boolean, found {}",
            type_name(other)
        )),
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

fn number(v: &Value, what: &str) -> Result<f32, String> {
    let n = v
        .as_f64()
        .ok_or_else(|| format!("'{what}' must be a number, found {}", type_name(v)))?;
    let f = n as f32;
    if f.is_finite() {
        Ok(f)
    } else {
        Err(format!("'{what}' = {n} does not fit an f32"))
    }
}

fn vec3(v: &Value, what: &str) -> Result<[f32; 3], String> {
    match v {
        Value::Array(a) if a.len() == 3 => {
            let mut out = [0.0; 3];
            for (k, c) in a.iter().enumerate() {
                out[k] = number(c, &format!("{what}[{k}]"))?;
            }
            Ok(out)
        }
        _ => Err(format!("'{what}' must be an array of 3 numbers, found {v}")),
    }
}

fn optional_number(extras: &Map<String, Value>, key: &str) -> Result<Option<f32>, String> {
    extras.get(key).map(|v| number(v, key)).transpose()
}

fn optional_string(extras: &Map<String, Value>, key: &str) -> Result<Option<String>, String> {
    match extras.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(other) => Err(format!(
            "'{key}' must be a string, found {}",
            type_name(other)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn kind(v: Value) -> Result<Option<EntityKind>, String> {
        let Value::Object(map) = v else {
            panic!("object expected")
        };
        entity_kind(&map)
    }

    #[test]
    fn parses_every_known_kind() {
        assert_eq!(kind(json!({"other": 1})), Ok(None));
        assert_eq!(
            kind(json!({"entity": "player_spawn"})),
            Ok(Some(EntityKind::PlayerSpawn))
        );
        assert_eq!(
            kind(json!({"entity": "soldier_spawn", "waypoints": [[1, 0, 2], [3.5, 0, -1]]})),
            Ok(Some(EntityKind::SoldierSpawn {
                waypoints: vec![[1.0, 0.0, 2.0], [3.5, 0.0, -1.0]]
            }))
        );
        assert_eq!(
            kind(json!({"entity": "elevator", "floors": [0.0, 4.0], "speed": 1.5})),
            Ok(Some(EntityKind::Elevator {
                floors: vec![0.0, 4.0],
                wait_s: ELEVATOR_DEFAULT_WAIT_S,
                speed: 1.5,
                door_timeout_s: ELEVATOR_DEFAULT_DOOR_TIMEOUT_S
            }))
        );
        assert_eq!(
            kind(
                json!({"entity": "trigger", "half_extents": [1, 2, 3], "target": "lift",
                        "action": "call", "floor": 1})
            ),
            Ok(Some(EntityKind::Trigger {
                half_extents: [1.0, 2.0, 3.0],
                target: Some("lift".into()),
                action: Some("call".into()),
                floor: Some(1)
            }))
        );
        assert_eq!(
            kind(json!({"entity": "hurt", "half_extents": [4, 1, 4], "kill": true})),
            Ok(Some(EntityKind::Hurt {
                half_extents: [4.0, 1.0, 4.0],
                damage_per_s: 0.0,
                kill: true
            }))
        );
        assert_eq!(
            kind(json!({"entity": "hurt", "half_extents": [1, 1, 1], "damage": 20})),
            Ok(Some(EntityKind::Hurt {
                half_extents: [1.0, 1.0, 1.0],
                damage_per_s: 20.0,
                kill: false
            }))
        );
        assert_eq!(
            kind(json!({"entity": "jump_pad", "half_extents": [1, 0.5, 1], "target": "ledge"})),
            Ok(Some(EntityKind::JumpPad {
                half_extents: [1.0, 0.5, 1.0],
                target: "ledge".into(),
                apex: JUMP_PAD_DEFAULT_APEX
            }))
        );
        assert_eq!(
            kind(
                json!({"entity": "teleporter", "half_extents": [1, 1, 1], "target": "out",
                        "keep_speed": true})
            ),
            Ok(Some(EntityKind::Teleporter {
                half_extents: [1.0, 1.0, 1.0],
                target: "out".into(),
                keep_speed: true
            }))
        );
        assert_eq!(
            kind(json!({"entity": "pickup", "item": "armor", "amount": 50, "respawn": 25})),
            Ok(Some(EntityKind::Pickup {
                item: PickupItem::Armour,
                amount: 50.0,
                respawn_s: 25.0,
                half_extents: PICKUP_DEFAULT_HALF_EXTENTS
            }))
        );
        assert_eq!(
            kind(json!({"entity": "target"})),
            Ok(Some(EntityKind::Target))
        );
        assert_eq!(
            kind(json!({"entity": "lamp"})),
            Ok(Some(EntityKind::Other {
                kind: "lamp".into()
            }))
        );
    }

    #[test]
    fn rejects_bad_types_with_the_key_named() {
        let cases = [
            (json!({"entity": 3}), "'entity'"),
            (
                json!({"entity": "soldier_spawn", "waypoints": [[1, "a", 2]]}),
                "waypoints[0][1]",
            ),
            (
                json!({"entity": "soldier_spawn", "waypoints": [[1, 2]]}),
                "waypoints[0]",
            ),
            (
                json!({"entity": "soldier_spawn", "waypoints": 5}),
                "'waypoints'",
            ),
            (json!({"entity": "elevator"}), "'floors'"),
            (json!({"entity": "elevator", "floors": []}), "'floors'"),
            (
                json!({"entity": "elevator", "floors": [0, true]}),
                "floors[1]",
            ),
            (
                json!({"entity": "elevator", "floors": [0], "speed": 0}),
                "'speed'",
            ),
            (
                json!({"entity": "elevator", "floors": [0], "wait": "x"}),
                "'wait'",
            ),
            (json!({"entity": "trigger"}), "'half_extents'"),
            (
                json!({"entity": "trigger", "half_extents": [1, 0, 1]}),
                "'half_extents'",
            ),
            (
                json!({"entity": "trigger", "half_extents": [1, 1, 1], "floor": -1}),
                "'floor'",
            ),
            (
                json!({"entity": "trigger", "half_extents": [1, 1, 1], "floor": 0.5}),
                "'floor'",
            ),
            (
                json!({"entity": "trigger", "half_extents": [1, 1, 1], "target": 2}),
                "'target'",
            ),
            (
                json!({"entity": "trigger", "half_extents": [1, 1, 1e300]}),
                "half_extents[2]",
            ),
            (
                json!({"entity": "hurt", "half_extents": [1, 1, 1]}),
                "'damage'",
            ),
            (
                json!({"entity": "hurt", "half_extents": [1, 1, 1], "damage": -5}),
                "'damage'",
            ),
            (
                json!({"entity": "hurt", "half_extents": [1, 1, 1], "kill": 1}),
                "'kill'",
            ),
            (
                json!({"entity": "jump_pad", "half_extents": [1, 1, 1]}),
                "'target'",
            ),
            (
                json!({"entity": "jump_pad", "half_extents": [1, 1, 1], "target": "t",
                        "apex": -1}),
                "'apex'",
            ),
            (
                json!({"entity": "teleporter", "target": "t"}),
                "'half_extents'",
            ),
            (
                json!({"entity": "teleporter", "half_extents": [1, 1, 1], "target": ""}),
                "'target'",
            ),
            (json!({"entity": "pickup", "amount": 5}), "'item'"),
            (
                json!({"entity": "pickup", "item": "rocket", "amount": 5}),
                "'item'",
            ),
            (json!({"entity": "pickup", "item": "health"}), "'amount'"),
            (
                json!({"entity": "pickup", "item": "health", "amount": 0}),
                "'amount'",
            ),
            (
                json!({"entity": "pickup", "item": "ammo", "amount": 5, "respawn": 1e9}),
                "'respawn'",
            ),
        ];
        for (v, needle) in cases {
            let e = kind(v.clone()).expect_err(&v.to_string());
            assert!(e.contains(needle), "{v}: {e}");
        }
    }

    #[test]
    fn extras_object_ignores_non_objects() {
        assert_eq!(extras_object(None), Ok(None));
        assert_eq!(extras_object(Some("[1,2]")), Ok(None));
        assert!(extras_object(Some("{\"a\":1}")).expect("valid").is_some());
        assert!(extras_object(Some("{")).is_err());
    }
}
