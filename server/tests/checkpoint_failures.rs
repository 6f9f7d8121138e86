//! What a server operator's checkpoints do when things go wrong (issue 19): a full disk fails
//! the write with its reason, counts it in the metrics, keeps the previous good checkpoints and
//! leaves no partial file, and the writer goes on; a checkpoint of another format version is
//! rejected naming both versions and the previous one is used; `--resume` onto another map is
//! refused naming both maps.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use engine_server::net::host::HostConfig;
use engine_server::ops::checkpoint::CheckpointStore;
use engine_server::ops::metrics::Metrics;
use engine_server::ops::serve::{CheckpointJob, build_host, checkpoint_writer};
use engine_sim::world::WorldConfig;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ckpt-fail-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const DIGEST: &str = "ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01ab01";

/// The temporary file a checkpoint of `tick` is written to, pointed at /dev/full: every write
/// to it fails with ENOSPC, as on a full disk.
#[cfg(unix)]
fn fill_disk_for(dir: &std::path::Path, tick: u64) -> PathBuf {
    let tmp = dir.join(format!(".checkpoint-{tick:020}.ckpt.tmp"));
    std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
    tmp
}

#[cfg(unix)]
#[test]
fn a_full_disk_fails_the_checkpoint_keeps_the_previous_and_the_writer_goes_on() {
    let dir = temp_dir("full");
    let store = CheckpointStore::new(&dir, 3);
    store.write(10, DIGEST, b"state at ten").unwrap();
    let tmp = fill_disk_for(store.dir(), 20);
    let e = store.write(20, DIGEST, b"state at twenty").unwrap_err();
    assert!(e.to_string().contains("No space left"), "{e}");
    assert!(!tmp.exists(), "the partial file is taken away");
    let (good, rejected) = store.latest_good().unwrap();
    assert_eq!(
        good.map(|c| c.tick),
        Some(10),
        "the previous checkpoint stays"
    );
    assert!(rejected.is_empty(), "{rejected:?}");

    // The writer thread counts the failure and writes the next one.
    let metrics = Arc::new(Metrics::new(Duration::from_millis(16)));
    let (tx, thread) = checkpoint_writer(CheckpointStore::new(&dir, 3), metrics.clone());
    fill_disk_for(store.dir(), 30);
    for tick in [30, 40] {
        tx.send(CheckpointJob {
            tick,
            digest: DIGEST.into(),
            state: format!("state at {tick}").into_bytes(),
        })
        .unwrap();
    }
    drop(tx);
    thread.join().unwrap();
    assert_eq!(metrics.checkpoint_failures.load(Ordering::Relaxed), 1);
    assert_eq!(metrics.checkpoints_written.load(Ordering::Relaxed), 1);
    let (good, _) = store.latest_good().unwrap();
    assert_eq!(
        good.map(|c| (c.tick, c.state)),
        Some((40, b"state at 40".to_vec()))
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_checkpoint_of_another_format_version_is_rejected_naming_both_and_the_previous_is_used() {
    let dir = temp_dir("version");
    let store = CheckpointStore::new(&dir, 5);
    store.write(10, DIGEST, b"old").unwrap();
    let newer = store.write(20, DIGEST, b"new").unwrap();
    // The format version is the u32 after the 8-byte magic.
    let mut bytes = std::fs::read(&newer).unwrap();
    bytes[8..12].copy_from_slice(&7u32.to_le_bytes());
    std::fs::write(&newer, &bytes).unwrap();
    let (good, rejected) = store.latest_good().unwrap();
    assert_eq!(good.map(|c| c.tick), Some(10));
    assert_eq!(rejected.len(), 1);
    assert!(
        rejected[0].reason.contains("format version 7")
            && rejected[0].reason.contains("this server reads 1"),
        "{}",
        rejected[0].reason
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resuming_onto_another_map_is_refused_naming_both_maps() {
    let dir = temp_dir("map");
    let store = CheckpointStore::new(&dir, 5);
    store.write(10, DIGEST, b"a world of another map").unwrap();
    let arena = engine_content::default_map_ref();
    let Err(e) = build_host(
        arena,
        WorldConfig::default(),
        HostConfig::default(),
        &store,
        true,
    ) else {
        panic!("resumed onto another map");
    };
    let text = e.to_string();
    assert!(
        text.contains(DIGEST) && text.contains(&arena.digest_hex()) && text.contains("--resume"),
        "{text}"
    );
    // Without --resume the server starts fresh.
    let (host, how) = build_host(
        arena,
        WorldConfig::default(),
        HostConfig::default(),
        &store,
        false,
    )
    .unwrap();
    assert_eq!((host.tick(), how.as_str()), (0, "fresh world"));
    let _ = std::fs::remove_dir_all(&dir);
}
