//! Project automation library behind `cargo xtask`: asset generation (`assets`), the
//! lock-file policy (`lock_policy`), the offline advisory audit (`advisories`) and the
//! benchmark goals CI holds (`bench_goals`).

pub mod advisories;
pub mod assets;
pub mod bench_goals;
pub mod lock_policy;

use std::path::PathBuf;

/// The repository root (the parent of this crate's manifest directory). Read at run time when
/// cargo provides it, so a binary built from another checkout sharing the target directory
/// (CI reuses one) still looks at the tree it is run in.
pub fn repo_root() -> PathBuf {
    let manifest = std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from);
    manifest.parent().map_or(manifest.clone(), PathBuf::from)
}
