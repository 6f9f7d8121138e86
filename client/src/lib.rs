//! Rendering client: the deferred renderer (`render`, over the render data in `scene`), the
//! player's application (`app`: window, input, settings, HUD, the game over the network),
//! headless rendering of a map (`headless`), the terminal client (`connect`), the network layer
//! and bots (re-exported from `engine-netclient`), and the map report a player or map author
//! uses to check what a map file contains before joining a server with it.

pub mod app;
pub mod connect;
pub mod headless;
pub mod render;
pub mod scene;

/// The network layer and headless bots live in `engine-netclient` (no rendering there, so the
/// soak harness, `engine-soak`, can use them); re-exported so `engine_client::net` keeps working.
pub use engine_netclient::{bot, net};

use std::fmt::Write as _;

use engine_content::{EntityKind, LightKind, MapData};

/// A human-readable report of a map: geometry, named features, entities and lights.
pub fn map_report(map: &MapData) -> String {
    let mut out = String::new();
    let b = &map.bounds;
    let _ = writeln!(out, "map {} (sha256 {})", map.source, map.digest_hex());
    let _ = writeln!(
        out,
        "  world: {} triangles, {} vertices, bounds [{:.2}, {:.2}, {:.2}]..[{:.2}, {:.2}, {:.2}] m",
        map.world.triangle_count(),
        map.world.positions.len(),
        b.min[0],
        b.min[1],
        b.min[2],
        b.max[0],
        b.max[1],
        b.max[2]
    );
    let _ = writeln!(out, "  features: {}", map.features.len());
    for f in &map.features {
        let s = f.bounds.size();
        let _ = writeln!(
            out,
            "    {:<24} {:>5} tris  size {:.2} × {:.2} × {:.2} m",
            f.name,
            f.triangles.len(),
            s[0],
            s[1],
            s[2]
        );
    }
    let count =
        |pred: fn(&EntityKind) -> bool| map.entities.iter().filter(|e| pred(&e.kind)).count();
    let _ = writeln!(
        out,
        "  entities: {} ({} player spawns, {} soldiers, {} elevators, {} triggers)",
        map.entities.len(),
        count(|k| matches!(k, EntityKind::PlayerSpawn)),
        count(|k| matches!(k, EntityKind::SoldierSpawn { .. })),
        count(|k| matches!(k, EntityKind::Elevator { .. })),
        count(|k| matches!(k, EntityKind::Trigger { .. })),
    );
    let lights = |pred: fn(&LightKind) -> bool| map.lights.iter().filter(|l| pred(&l.kind)).count();
    let _ = writeln!(
        out,
        "  lights: {} directional, {} point, {} spot",
        lights(|k| matches!(k, LightKind::Directional)),
        lights(|k| matches!(k, LightKind::Point)),
        lights(|k| matches!(k, LightKind::Spot { .. })),
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_counts_the_default_map() {
        let r = map_report(engine_content::default_map_ref());
        assert!(r.starts_with("map arena.glb"), "{r}");
        assert!(r.contains("8 player spawns"), "{r}");
        assert!(r.contains("1 directional"), "{r}");
        assert!(r.contains("stairs"), "{r}");
    }
}
