//! The committed generated assets are exactly what `cargo xtask gen-assets` produces, and the
//! generator is deterministic.

use std::path::Path;

#[test]
fn generated_assets_are_up_to_date() {
    let root = xtask::repo_root();
    assert!(
        Path::new(&root).join("Cargo.toml").is_file(),
        "repo root {}",
        root.display()
    );
    let outputs = xtask::assets::generate();
    let mut stale = Vec::new();
    for (rel, bytes) in &outputs {
        let disk = std::fs::read(root.join(rel)).unwrap_or_default();
        if disk != *bytes {
            stale.push(format!(
                "{} ({} bytes committed, {} generated)",
                rel.display(),
                disk.len(),
                bytes.len()
            ));
        }
    }
    assert!(
        stale.is_empty(),
        "run `cargo xtask gen-assets`; out of date: {stale:#?}"
    );
    let problems = xtask::assets::check(&root).expect("check runs");
    assert!(problems.is_empty(), "{problems:#?}");
}

#[test]
fn generation_is_deterministic() {
    let a = xtask::assets::generate();
    let b = xtask::assets::generate();
    assert_eq!(a.len(), b.len());
    for ((pa, ba), (pb, bb)) in a.iter().zip(&b) {
        assert_eq!(pa, pb);
        assert!(ba == bb, "{} differs between two runs", pa.display());
    }
    let paths: Vec<String> = a.iter().map(|(p, _)| p.display().to_string()).collect();
    for expected in [
        "assets/maps/arena.glb",
        "assets/models/player.glb",
        "assets/models/projectile.glb",
        "assets/models/elevator_platform.glb",
        "assets/README.md",
    ] {
        assert!(
            paths.iter().any(|p| p == expected),
            "{expected} missing from {paths:?}"
        );
    }
}
