//! What the soak binary's tests share: the binary, and a fresh scratch directory per test.

use std::path::PathBuf;

pub const BIN: &str = env!("CARGO_BIN_EXE_soak");

/// An empty directory for one test's files (kept when the test fails, for its report).
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("engine-soak-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
