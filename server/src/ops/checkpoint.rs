//! World checkpoints in the state directory: written atomically (temporary file, fsync,
//! rename, fsync of the directory), the newest few kept, each verified by a SHA-256 of its
//! payload on load. A corrupt or truncated checkpoint is reported and the previous good one is
//! used, so a crash (`kill -9` included) at any moment loses at most one interval.
//!
//! File layout: magic `ENGCKPT1`, format version u32, tick u64, payload length u64, SHA-256 of
//! the payload (32 bytes), map digest (hex, 64 bytes), then the payload (`World::save_state`).

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

const MAGIC: &[u8; 8] = b"ENGCKPT1";
const VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 8 + 8 + 32 + 64;
const PREFIX: &str = "checkpoint-";
const SUFFIX: &str = ".ckpt";

/// A checkpoint read back and verified.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checkpoint {
    pub tick: u64,
    pub map_digest: String,
    pub state: Vec<u8>,
    pub path: PathBuf,
}

/// A checkpoint file that failed verification, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rejected {
    pub path: PathBuf,
    pub reason: String,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint directory {dir}: {source}")]
    Io {
        dir: String,
        #[source]
        source: std::io::Error,
    },
    #[error("map digest must be 64 hex characters")]
    BadDigest,
}

/// The checkpoints of one server, in its state directory.
#[derive(Debug, Clone)]
pub struct CheckpointStore {
    dir: PathBuf,
    keep: usize,
}

impl CheckpointStore {
    /// Checkpoints under `state_dir/checkpoints`, keeping the newest `keep` (at least 2, so a
    /// corrupt newest one always has a predecessor).
    pub fn new(state_dir: &Path, keep: usize) -> Self {
        Self {
            dir: state_dir.join("checkpoints"),
            keep: keep.max(2),
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn io(&self, source: std::io::Error) -> CheckpointError {
        CheckpointError::Io {
            dir: self.dir.display().to_string(),
            source,
        }
    }

    /// Writes a checkpoint atomically and prunes old ones. Returns its path.
    pub fn write(
        &self,
        tick: u64,
        map_digest: &str,
        state: &[u8],
    ) -> Result<PathBuf, CheckpointError> {
        let bytes = encode(tick, map_digest, state)?;
        fs::create_dir_all(&self.dir).map_err(|e| self.io(e))?;

        let name = format!("{PREFIX}{tick:020}{SUFFIX}");
        let path = self.dir.join(&name);
        let tmp = self.dir.join(format!(".{name}.tmp"));
        let written = fs::File::create(&tmp).and_then(|mut f| {
            f.write_all(&bytes)?;
            f.sync_all()
        });
        if let Err(e) = written.and_then(|()| fs::rename(&tmp, &path)) {
            // A full disk leaves a partial temporary file: take it away (the previous
            // checkpoints are untouched), so the space is not held until the next try.
            let _ = fs::remove_file(&tmp);
            return Err(self.io(e));
        }
        if let Ok(d) = fs::File::open(&self.dir) {
            // Makes the rename durable; not every platform can sync a directory.
            let _ = d.sync_all();
        }
        self.prune()?;
        Ok(path)
    }

    /// Checkpoint files, newest (highest tick) first.
    fn files(&self) -> Result<Vec<PathBuf>, CheckpointError> {
        let entries = match fs::read_dir(&self.dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(self.io(e)),
        };
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(PREFIX) && n.ends_with(SUFFIX))
            })
            .collect();
        files.sort();
        files.reverse();
        Ok(files)
    }

    fn prune(&self) -> Result<(), CheckpointError> {
        for old in self.files()?.into_iter().skip(self.keep) {
            let _ = fs::remove_file(old);
        }
        // Temporary files left by a crash mid-write.
        if let Ok(entries) = fs::read_dir(&self.dir) {
            for e in entries.flatten() {
                let name = e.file_name();
                if name
                    .to_str()
                    .is_some_and(|n| n.starts_with('.') && n.ends_with(".tmp"))
                {
                    let _ = fs::remove_file(e.path());
                }
            }
        }
        Ok(())
    }

    /// The newest checkpoint that verifies, and every newer one that did not (with reasons).
    pub fn latest_good(&self) -> Result<(Option<Checkpoint>, Vec<Rejected>), CheckpointError> {
        let mut rejected = Vec::new();
        for path in self.files()? {
            match fs::read(&path) {
                Ok(bytes) => match verify(&bytes) {
                    Ok((tick, map_digest, state)) => {
                        return Ok((
                            Some(Checkpoint {
                                tick,
                                map_digest,
                                state,
                                path,
                            }),
                            rejected,
                        ));
                    }
                    Err(reason) => rejected.push(Rejected { path, reason }),
                },
                Err(e) => rejected.push(Rejected {
                    path,
                    reason: e.to_string(),
                }),
            }
        }
        Ok((None, rejected))
    }
}

/// Bytes of a checkpoint's header; the payload follows it.
pub const HEADER_BYTES: usize = HEADER;

/// A checkpoint file's bytes for `state` at `tick` on the map with `map_digest` (64 hex
/// digits).
pub fn encode(tick: u64, map_digest: &str, state: &[u8]) -> Result<Vec<u8>, CheckpointError> {
    if map_digest.len() != 64 || !map_digest.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(CheckpointError::BadDigest);
    }
    let mut bytes = Vec::with_capacity(HEADER + state.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&tick.to_le_bytes());
    bytes.extend_from_slice(&(state.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&Sha256::digest(state));
    bytes.extend_from_slice(map_digest.as_bytes());
    bytes.extend_from_slice(state);
    Ok(bytes)
}

/// Checks a checkpoint's bytes; returns its tick, map digest and payload.
pub fn verify(bytes: &[u8]) -> Result<(u64, String, Vec<u8>), String> {
    if bytes.len() < HEADER {
        return Err(format!(
            "truncated: {} bytes, the header alone is {HEADER}",
            bytes.len()
        ));
    }
    if &bytes[..8] != MAGIC {
        return Err("not a checkpoint (bad magic)".into());
    }
    let u64_at = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != VERSION {
        return Err(format!(
            "format version {version}, this server reads {VERSION}"
        ));
    }
    let tick = u64_at(12);
    let len = u64_at(20);
    let payload = &bytes[HEADER..];
    if payload.len() as u64 != len {
        return Err(format!(
            "truncated: payload is {} bytes, header says {len}",
            payload.len()
        ));
    }
    if Sha256::digest(payload).as_slice() != &bytes[28..60] {
        return Err("payload checksum mismatch (corrupt)".into());
    }
    let digest = std::str::from_utf8(&bytes[60..124])
        .map_err(|_| "map digest is not text".to_string())?
        .to_string();
    Ok((tick, digest, payload.to_vec()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("engine-ckpt-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    const DIGEST: &str = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

    #[test]
    fn newest_good_checkpoint_wins_and_corrupt_ones_are_reported() {
        let dir = temp_dir("good");
        let store = CheckpointStore::new(&dir, 3);
        assert_eq!(store.latest_good().unwrap().0, None);
        for tick in [100u64, 200, 300, 400] {
            store
                .write(tick, DIGEST, &tick.to_le_bytes().repeat(100))
                .unwrap();
        }
        assert_eq!(
            store.files().unwrap().len(),
            3,
            "pruned to the newest three"
        );
        let (good, rejected) = store.latest_good().unwrap();
        assert_eq!(good.as_ref().map(|c| c.tick), Some(400));
        assert!(rejected.is_empty());
        assert_eq!(good.unwrap().state, 400u64.to_le_bytes().repeat(100));

        // Corrupt the newest, truncate the next: the third is used, the others reported.
        let files = store.files().unwrap();
        let mut bytes = fs::read(&files[0]).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xff;
        fs::write(&files[0], &bytes).unwrap();
        let bytes = fs::read(&files[1]).unwrap();
        fs::write(&files[1], &bytes[..bytes.len() / 2]).unwrap();
        let (good, rejected) = store.latest_good().unwrap();
        assert_eq!(good.map(|c| c.tick), Some(200));
        assert_eq!(rejected.len(), 2);
        assert!(rejected[0].reason.contains("checksum"), "{:?}", rejected[0]);
        assert!(
            rejected[1].reason.contains("truncated"),
            "{:?}",
            rejected[1]
        );
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn garbage_is_rejected_with_a_reason() {
        assert!(verify(b"short").unwrap_err().contains("truncated"));
        assert!(verify(&[0u8; 200]).unwrap_err().contains("magic"));
        let dir = temp_dir("garbage");
        let store = CheckpointStore::new(&dir, 2);
        assert!(matches!(
            store.write(1, "nothex", b"x"),
            Err(CheckpointError::BadDigest)
        ));
        let _ = fs::remove_dir_all(&dir);
    }
}
