//! `cargo xtask gen-assets`: builds every generated asset in memory (the arena map, the models,
//! the arena's textures as loose PNGs and `assets/README.md`), writes them, or checks that the
//! committed files match byte for byte.

pub mod arena;
pub mod glb;
pub mod materials;
pub mod math;
pub mod mesh;
pub mod models;
pub mod readme;
pub mod texture;

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

/// Folders whose files all come from the generator; `write` removes anything else in them.
pub const GENERATED_DIRS: [&str; 3] = ["assets/maps", "assets/models", "assets/textures"];

/// Every generated file: (path relative to the repository root, bytes).
///
/// # Panics
/// If PNG encoding into memory fails, which it cannot for the fixed sizes used here.
pub fn generate() -> Vec<(PathBuf, Vec<u8>)> {
    try_generate().unwrap_or_else(|e| panic!("asset generation failed: {e:#}"))
}

/// [`generate`] with errors returned.
pub fn try_generate() -> Result<Vec<(PathBuf, Vec<u8>)>> {
    let mut out = Vec::new();
    let (arena, textures) = arena::build()?;
    out.push((PathBuf::from("assets/maps/arena.glb"), arena));
    for (stem, glb) in models::build()? {
        out.push((PathBuf::from(format!("assets/models/{stem}.glb")), glb));
    }
    for t in textures {
        out.push((
            PathBuf::from(format!("assets/textures/{}.png", t.stem)),
            t.png,
        ));
    }
    let readme = readme::render(&out);
    out.push((PathBuf::from("assets/README.md"), readme.into_bytes()));
    Ok(out)
}

/// Files in the generated folders that the generator does not produce.
fn stale_files(root: &Path, outputs: &[(PathBuf, Vec<u8>)]) -> Result<Vec<PathBuf>> {
    let mut stale = Vec::new();
    for dir in GENERATED_DIRS {
        let abs = root.join(dir);
        let Ok(entries) = std::fs::read_dir(&abs) else {
            continue;
        };
        let mut names = Vec::new();
        for entry in entries {
            let entry = entry.with_context(|| format!("listing {}", abs.display()))?;
            if entry.file_type()?.is_file() {
                names.push(PathBuf::from(dir).join(entry.file_name()));
            }
        }
        names.sort();
        stale.extend(
            names
                .into_iter()
                .filter(|n| !outputs.iter().any(|(p, _)| p == n)),
        );
    }
    Ok(stale)
}

/// Differences between the generated outputs and the files under `root`, one line each; empty
/// when everything is up to date.
pub fn check(root: &Path) -> Result<Vec<String>> {
    let outputs = try_generate()?;
    let mut problems = Vec::new();
    for (rel, bytes) in &outputs {
        match std::fs::read(root.join(rel)) {
            Ok(disk) if disk == *bytes => {}
            Ok(disk) => problems.push(format!(
                "{} differs ({} bytes committed, {} generated)",
                rel.display(),
                disk.len(),
                bytes.len()
            )),
            Err(e) => problems.push(format!("{} is missing ({e})", rel.display())),
        }
    }
    for s in stale_files(root, &outputs)? {
        problems.push(format!("{} is not produced by the generator", s.display()));
    }
    Ok(problems)
}

/// What `write` did.
#[derive(Debug, Default)]
pub struct WriteReport {
    pub written: Vec<PathBuf>,
    pub unchanged: Vec<PathBuf>,
    pub removed: Vec<PathBuf>,
}

/// Writes every output under `root` (only files whose bytes change are rewritten) and removes
/// stale files from the generated folders.
pub fn write(root: &Path) -> Result<WriteReport> {
    let outputs = try_generate()?;
    let mut report = WriteReport::default();
    for (rel, bytes) in &outputs {
        let path = root.join(rel);
        if std::fs::read(&path).is_ok_and(|d| d == *bytes) {
            report.unchanged.push(rel.clone());
            continue;
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        report.written.push(rel.clone());
    }
    for rel in stale_files(root, &outputs)? {
        let path = root.join(&rel);
        std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
        report.removed.push(rel);
    }
    Ok(report)
}
