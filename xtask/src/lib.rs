//! Project automation library behind `cargo xtask`: asset generation (`assets`).

pub mod assets;

use std::path::PathBuf;

/// The repository root (the parent of this crate's manifest directory).
pub fn repo_root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().map_or(manifest.clone(), PathBuf::from)
}
