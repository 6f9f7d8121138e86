//! `KHR_lights_punctual` values, checked the same way for the map loader and the client's render
//! loader so both accept the same lights. Where a light stands and points is the loader's
//! business (each composes node transforms in its own precision).

use gltf::khr_lights_punctual::Kind;

use crate::map::LightKind;

/// The kind, colour, intensity and range of a `KHR_lights_punctual` light, checked: every value
/// finite, intensity not negative, range positive, spot cones `0 <= inner < outer <= π/2`.
pub fn light_properties(
    light: &gltf::khr_lights_punctual::Light<'_>,
) -> Result<(LightKind, [f32; 3], f32, Option<f32>), String> {
    let kind = match light.kind() {
        Kind::Directional => LightKind::Directional,
        Kind::Point => LightKind::Point,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => LightKind::Spot {
            inner_cone: inner_cone_angle,
            outer_cone: outer_cone_angle,
        },
    };
    let color = light.color();
    let intensity = light.intensity();
    let range = light.range();
    let cones = match kind {
        LightKind::Spot {
            inner_cone,
            outer_cone,
        } => [inner_cone, outer_cone],
        _ => [0.0; 2],
    };
    let finite = color
        .iter()
        .chain([&intensity])
        .chain(range.iter())
        .chain(&cones)
        .all(|v| v.is_finite());
    if !finite {
        return Err("colour, intensity, range or cone angle is not finite".to_owned());
    }
    if intensity < 0.0 || range.is_some_and(|r| r <= 0.0) {
        return Err("intensity must not be negative and range must be positive".into());
    }
    if let LightKind::Spot {
        inner_cone,
        outer_cone,
    } = kind
        && !(0.0 <= inner_cone
            && inner_cone < outer_cone
            && outer_cone <= std::f32::consts::FRAC_PI_2)
    {
        return Err(format!(
            "spot cone angles must satisfy 0 <= inner ({inner_cone}) < outer ({outer_cone}) <= π/2"
        ));
    }
    Ok((kind, color, intensity, range))
}
