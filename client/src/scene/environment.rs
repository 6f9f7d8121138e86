//! The light a map gets besides its own: a hemisphere ambient (a sky colour from above, a
//! ground colour from below) and, when the map has no directional light, a default sun. A
//! third-party map with geometry but no `KHR_lights_punctual` lights would otherwise show as
//! one flat grey; with these its differently facing surfaces keep their contrast. The map
//! overrides both in its scene's `extras`:
//!
//! ```json
//! { "ambient_sky": [0.2, 0.23, 0.28], "ambient_ground": [0.07, 0.065, 0.06],
//!   "sun": { "direction": [-0.35, -0.85, -0.4], "color": [1, 0.95, 0.86], "intensity": 1.5 } }
//! ```
//!
//! `"sun": false` turns the default sun off. Colours are linear RGB, each component a finite
//! number in 0..=16; the direction is where the light shines (normalised here). A map with a
//! directional light of its own keeps today's flat ambient and no extra sun.

use glam::Vec3;
use serde_json::{Map, Value};

use super::{Light, LightKind};

/// The flat ambient of a lit map (the renderer's default).
pub const FLAT_AMBIENT: Vec3 = Vec3::new(0.10, 0.11, 0.13);
/// The hemisphere of a map without a sun: sky from above, ground from below.
pub const DEFAULT_SKY: Vec3 = Vec3::new(0.20, 0.23, 0.28);
pub const DEFAULT_GROUND: Vec3 = Vec3::new(0.07, 0.065, 0.06);
/// The default sun: the arena's colour, a little dimmer (a default material is white), from high
/// in the south-east.
pub const DEFAULT_SUN_COLOR: [f32; 3] = [1.0, 0.95, 0.86];
pub const DEFAULT_SUN_INTENSITY: f32 = 1.5;
pub const DEFAULT_SUN_DIRECTION: Vec3 = Vec3::new(-0.35, -0.85, -0.40);
/// The name of the light added when a map has no directional light.
pub const DEFAULT_SUN_NAME: &str = "default sun";

/// The light of a map besides its own.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// Ambient from above (or everywhere, when equal to `ground`).
    pub sky: Vec3,
    /// Ambient from below.
    pub ground: Vec3,
    /// The sun to add to the map's lights (none when it has a directional light of its own, or
    /// its extras turn it off). Whoever draws the map as a world adds it; a model ignores it.
    pub sun: Option<Light>,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            sky: FLAT_AMBIENT,
            ground: FLAT_AMBIENT,
            sun: None,
        }
    }
}

fn colour(v: &Value, key: &str) -> Result<Vec3, String> {
    let bad = || format!("`{key}` must be three numbers in 0..=16 (linear RGB), got {v}");
    let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(bad)?;
    let mut c = [0.0f32; 3];
    for (i, x) in a.iter().enumerate() {
        let f = x.as_f64().ok_or_else(bad)? as f32;
        if !(f.is_finite() && (0.0..=16.0).contains(&f)) {
            return Err(bad());
        }
        c[i] = f;
    }
    Ok(Vec3::from_array(c))
}

fn sun(v: &Value) -> Result<Option<Light>, String> {
    match v {
        Value::Bool(false) => return Ok(None),
        Value::Bool(true) => return Ok(Some(default_sun())),
        Value::Object(_) => {}
        _ => return Err(format!("`sun` must be false, true or an object, got {v}")),
    }
    let mut light = default_sun();
    if let Some(d) = v.get("direction") {
        let bad = || format!("`sun.direction` must be three finite numbers, not all 0, got {d}");
        let a = d.as_array().filter(|a| a.len() == 3).ok_or_else(bad)?;
        let mut dir = [0.0f32; 3];
        for (i, x) in a.iter().enumerate() {
            dir[i] = x.as_f64().ok_or_else(bad)? as f32;
        }
        let dir = Vec3::from_array(dir);
        if !dir.is_finite() || dir.length() < 1e-6 {
            return Err(bad());
        }
        light.direction = dir.normalize().to_array();
    }
    if let Some(c) = v.get("color") {
        light.color = colour(c, "sun.color")?.to_array();
    }
    if let Some(i) = v.get("intensity") {
        let f = i.as_f64().unwrap_or(f64::NAN) as f32;
        if !(f.is_finite() && (0.0..=1000.0).contains(&f)) {
            return Err(format!(
                "`sun.intensity` must be a number in 0..=1000, got {i}"
            ));
        }
        light.intensity = f;
    }
    Ok(Some(light))
}

/// The default sun (a directional light).
pub fn default_sun() -> Light {
    Light {
        name: DEFAULT_SUN_NAME.to_owned(),
        kind: LightKind::Directional,
        color: DEFAULT_SUN_COLOR,
        intensity: DEFAULT_SUN_INTENSITY,
        range: None,
        position: [0.0; 3],
        direction: DEFAULT_SUN_DIRECTION.normalize().to_array(),
    }
}

/// The environment of a map whose scene has `extras` (already parsed) and `lights`. `Err`
/// names the bad key.
pub fn environment(
    extras: Option<&Map<String, Value>>,
    lights: &[Light],
) -> Result<Environment, String> {
    let has_sun = lights
        .iter()
        .any(|l| matches!(l.kind, LightKind::Directional));
    let mut env = if has_sun {
        Environment::default()
    } else {
        Environment {
            sky: DEFAULT_SKY,
            ground: DEFAULT_GROUND,
            sun: None,
        }
    };
    let mut extra_sun = (!has_sun).then(default_sun);
    if let Some(x) = extras {
        if let Some(v) = x.get("ambient_sky") {
            env.sky = colour(v, "ambient_sky")?;
        }
        if let Some(v) = x.get("ambient_ground") {
            env.ground = colour(v, "ambient_ground")?;
        }
        if let Some(v) = x.get("sun") {
            extra_sun = sun(v)?;
        }
    }
    env.sun = extra_sun;
    Ok(env)
}

/// A scene's extras as a JSON object (`None` when absent or not an object).
pub fn extras_object(raw: Option<&str>) -> Result<Option<Map<String, Value>>, String> {
    let Some(raw) = raw else { return Ok(None) };
    match serde_json::from_str::<Value>(raw) {
        Ok(Value::Object(map)) => Ok(Some(map)),
        Ok(_) => Ok(None),
        Err(e) => Err(format!("scene extras are not valid JSON: {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(json: &str) -> Map<String, Value> {
        extras_object(Some(json)).unwrap().unwrap()
    }

    #[test]
    fn a_map_without_a_sun_gets_the_hemisphere_and_the_default_sun() {
        let env = environment(None, &[]).unwrap();
        assert_eq!((env.sky, env.ground), (DEFAULT_SKY, DEFAULT_GROUND));
        let sun = env.sun.unwrap();
        assert!(matches!(sun.kind, LightKind::Directional));
        assert!((Vec3::from_array(sun.direction).length() - 1.0).abs() < 1e-6);
        // A map with its own sun keeps the flat ambient and gets nothing added.
        let env = environment(None, &[default_sun()]).unwrap();
        assert_eq!(env, Environment::default());
    }

    #[test]
    fn extras_override_and_bad_values_are_errors_naming_the_key() {
        let x = map(
            r#"{"ambient_sky": [0.5, 0.5, 0.6], "ambient_ground": [0, 0, 0],
            "sun": {"direction": [0, -2, 0], "color": [1, 0, 0], "intensity": 4}}"#,
        );
        let env = environment(Some(&x), &[]).unwrap();
        assert_eq!(env.sky, Vec3::new(0.5, 0.5, 0.6));
        assert_eq!(env.ground, Vec3::ZERO);
        let sun = env.sun.unwrap();
        assert_eq!(sun.direction, [0.0, -1.0, 0.0]);
        assert_eq!((sun.color, sun.intensity), ([1.0, 0.0, 0.0], 4.0));
        let off = environment(Some(&map(r#"{"sun": false}"#)), &[]).unwrap();
        assert!(off.sun.is_none());
        for (json, key) in [
            (r#"{"ambient_sky": [1, 2]}"#, "ambient_sky"),
            (r#"{"ambient_ground": [1, -2, 0]}"#, "ambient_ground"),
            (r#"{"sun": {"direction": [0, 0, 0]}}"#, "sun.direction"),
            (r#"{"sun": {"color": "red"}}"#, "sun.color"),
            (r#"{"sun": {"intensity": 1e9}}"#, "sun.intensity"),
            (r#"{"sun": 3}"#, "sun"),
        ] {
            let e = environment(Some(&map(json)), &[]).unwrap_err();
            assert!(e.contains(key), "{json}: {e}");
        }
        assert!(extras_object(Some("{not json")).is_err());
    }
}
