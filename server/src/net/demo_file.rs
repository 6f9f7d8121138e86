//! The demo file writer (I/O shell): a [`DemoSink`] whose bytes go to a file on a thread of
//! its own, so the tick never waits on the disk. The tick thread only queues records; a full
//! queue (the disk is not keeping up) or a write error (disk full, read-only, gone) makes the
//! next `write` fail with the reason, and the host stops the recording. Everything queued
//! before the failure that the disk took stays in the file, whose records are each checked on
//! reading, so a stopped recording is still a playable demo up to its last whole record.
//!
//! `finish` never blocks either: the thread flushes and closes after it. The process waits for
//! every writer still closing before it exits ([`wait_for_writers`]).

use std::fs::OpenOptions;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::Duration;

use crate::replication::demo::DemoSink;

/// Records queued at most (about ten seconds of snapshots at 30 Hz) before the recording is
/// stopped as too slow.
pub const QUEUE_RECORDS: usize = 320;

#[derive(Debug, Default)]
struct Shared {
    /// The first write error, with the file's name.
    error: Mutex<Option<String>>,
    /// Bytes on disk (flushed through the buffer) and whether the thread has ended.
    state: Mutex<(u64, bool)>,
    ended: Condvar,
}

impl Shared {
    fn fail(&self, why: String) {
        let mut e = self.error.lock().unwrap_or_else(|p| p.into_inner());
        e.get_or_insert(why);
    }

    fn error(&self) -> Option<String> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

fn writers() -> &'static Mutex<Vec<Arc<Shared>>> {
    static WRITERS: OnceLock<Mutex<Vec<Arc<Shared>>>> = OnceLock::new();
    WRITERS.get_or_init(Default::default)
}

/// Waits up to `timeout` for every demo writer to flush and close (at process exit); the
/// number still open after it.
pub fn wait_for_writers(timeout: Duration) -> usize {
    let list: Vec<Arc<Shared>> = {
        let mut w = writers().lock().unwrap_or_else(|p| p.into_inner());
        w.retain(|s| !s.state.lock().map(|s| s.1).unwrap_or(true));
        w.clone()
    };
    let mut open = 0;
    for s in list {
        let state = s.state.lock().unwrap_or_else(|p| p.into_inner());
        let (state, _) = s
            .ended
            .wait_timeout_while(state, timeout, |s| !s.1)
            .unwrap_or_else(|p| p.into_inner());
        open += usize::from(!state.1);
    }
    open
}

/// A demo being written to a file.
#[derive(Debug)]
pub struct DemoFile {
    name: String,
    tx: Option<SyncSender<Vec<u8>>>,
    shared: Arc<Shared>,
}

impl DemoFile {
    /// Creates `path` (never overwriting a file already there) and starts its writer thread.
    pub fn create(path: &Path) -> Result<DemoFile, String> {
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| format!("cannot create demo {}: {e}", path.display()))?;
        Self::spawn(file, path.display().to_string())
    }

    /// Starts a writer thread around any writer (`name` for its messages).
    pub fn spawn<W: Write + Send + 'static>(writer: W, name: String) -> Result<DemoFile, String> {
        let shared = Arc::new(Shared::default());
        let (tx, rx) = sync_channel(QUEUE_RECORDS);
        let s = shared.clone();
        let n = name.clone();
        std::thread::Builder::new()
            .name("demo-writer".into())
            .spawn(move || write_loop(writer, rx, &s, &n))
            .map_err(|e| format!("cannot start the demo writer for {name}: {e}"))?;
        writers()
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(shared.clone());
        Ok(DemoFile {
            name,
            tx: Some(tx),
            shared,
        })
    }

    /// Bytes flushed to the file so far.
    pub fn written(&self) -> u64 {
        self.shared.state.lock().map(|s| s.0).unwrap_or(0)
    }

    /// Waits up to `timeout` for the writer to end (after `finish`); whether it did.
    pub fn wait_closed(&self, timeout: Duration) -> bool {
        let state = self.shared.state.lock().unwrap_or_else(|p| p.into_inner());
        let (state, _) = self
            .shared
            .ended
            .wait_timeout_while(state, timeout, |s| !s.1)
            .unwrap_or_else(|p| p.into_inner());
        state.1
    }

    /// The path or name it writes to.
    pub fn name(&self) -> &str {
        &self.name
    }
}

fn write_loop<W: Write>(writer: W, rx: Receiver<Vec<u8>>, shared: &Shared, name: &str) {
    let mut out = BufWriter::with_capacity(256 << 10, writer);
    let mut buffered = 0u64;
    let mut failed = false;
    while let Ok(bytes) = rx.recv() {
        if let Err(e) = out.write_all(&bytes) {
            shared.fail(format!("writing demo {name}: {e}"));
            failed = true;
            break;
        }
        buffered += bytes.len() as u64;
        // Count what reached the writer, not what sits in the buffer.
        let on_disk = buffered - out.buffer().len() as u64;
        if let Ok(mut s) = shared.state.lock() {
            s.0 = on_disk;
        }
    }
    drop(rx);
    if !failed {
        if let Err(e) = out.flush() {
            shared.fail(format!("flushing demo {name}: {e}"));
        } else if let Ok(mut s) = shared.state.lock() {
            s.0 = buffered;
        }
    }
    let mut s = shared.state.lock().unwrap_or_else(|p| p.into_inner());
    s.1 = true;
    shared.ended.notify_all();
}

impl DemoSink for DemoFile {
    fn write(&mut self, bytes: Vec<u8>) -> Result<(), String> {
        if let Some(e) = self.shared.error() {
            return Err(e);
        }
        let Some(tx) = &self.tx else {
            return Err(format!("demo {} is already closed", self.name));
        };
        match tx.try_send(bytes) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => Err(format!(
                "the disk is not keeping up with demo {} ({QUEUE_RECORDS} records waiting)",
                self.name
            )),
            Err(TrySendError::Disconnected(_)) => Err(self
                .shared
                .error()
                .unwrap_or_else(|| format!("the writer of demo {} stopped", self.name))),
        }
    }

    fn finish(&mut self) -> Result<(), String> {
        self.tx = None;
        match self.shared.error() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

impl Drop for DemoFile {
    fn drop(&mut self) {
        self.tx = None;
    }
}

/// The file name of a demo recorded under `dir` at `tick` (for `record start` without a name).
pub fn default_name(dir: &Path, tick: u64) -> PathBuf {
    dir.join(format!("demo-{tick:08}.edemo"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writer that takes `ok` bytes and then fails like a full disk.
    #[derive(Debug)]
    struct FullAfter {
        ok: usize,
        taken: Arc<Mutex<Vec<u8>>>,
    }

    impl Write for FullAfter {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            let mut t = self.taken.lock().unwrap();
            let room = self.ok.saturating_sub(t.len());
            if room == 0 {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            let n = room.min(buf.len());
            t.extend_from_slice(&buf[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn everything_written_reaches_the_file_after_finish() {
        let dir = std::env::temp_dir().join(format!("demo-file-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("a.edemo");
        let _ = std::fs::remove_file(&path);
        let mut f = DemoFile::create(&path).unwrap();
        let mut expect = Vec::new();
        for i in 0..100u32 {
            let rec = vec![i as u8; 1000 + i as usize];
            expect.extend_from_slice(&rec);
            f.write(rec).unwrap();
        }
        f.finish().unwrap();
        assert!(f.wait_closed(Duration::from_secs(10)));
        assert_eq!(f.written(), expect.len() as u64);
        assert_eq!(std::fs::read(&path).unwrap(), expect);
        // Never overwrites, and a place that cannot hold a file is an error naming it.
        let e = DemoFile::create(&path).unwrap_err();
        assert!(e.contains("a.edemo"), "{e}");
        let e = DemoFile::create(Path::new("/proc/self/demo.edemo")).unwrap_err();
        assert!(e.contains("/proc/self/demo.edemo"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_disk_fails_the_next_write_with_the_reason() {
        let taken = Arc::new(Mutex::new(Vec::new()));
        let w = FullAfter {
            ok: 10_000,
            taken: taken.clone(),
        };
        let mut f = DemoFile::spawn(w, "full.edemo".into()).unwrap();
        let mut failure = None;
        for _ in 0..2000 {
            if let Err(e) = f.write(vec![1; 4096]) {
                failure = Some(e);
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let e = failure.expect("the failure reaches the tick side");
        assert!(e.contains("full.edemo"), "{e}");
        assert!(f.finish().is_err());
        assert!(f.wait_closed(Duration::from_secs(10)));
        assert_eq!(taken.lock().unwrap().len(), 10_000);
    }

    #[test]
    fn dev_full_is_a_full_disk() {
        let Ok(file) = OpenOptions::new().write(true).open("/dev/full") else {
            return;
        };
        let mut f = DemoFile::spawn(file, "/dev/full".into()).unwrap();
        let mut failed = false;
        for _ in 0..2000 {
            if f.write(vec![0; 64 << 10]).is_err() {
                failed = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(failed, "writes to /dev/full must fail the recording");
    }

    /// A writer that never returns until released: the queue fills and the tick side is told,
    /// without waiting.
    #[test]
    fn a_stalled_disk_stops_the_recording_instead_of_the_tick() {
        #[derive(Debug)]
        struct Stalled(Arc<(Mutex<bool>, Condvar)>);
        impl Write for Stalled {
            fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
                let (m, c) = &*self.0;
                let g = m.lock().unwrap();
                let _g = c.wait_while(g, |released| !*released).unwrap();
                Ok(buf.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let gate = Arc::new((Mutex::new(false), Condvar::new()));
        // Bigger than the buffer, so the first record reaches the stalled writer.
        let mut f = DemoFile::spawn(Stalled(gate.clone()), "slow.edemo".into()).unwrap();
        let mut failure = None;
        for i in 0..QUEUE_RECORDS + 10 {
            let len = if i == 0 { 300 << 10 } else { 10 };
            if let Err(e) = f.write(vec![0; len]) {
                failure = Some(e);
                break;
            }
        }
        let e = failure.expect("a full queue fails the write at once");
        assert!(e.contains("not keeping up"), "{e}");
        *gate.0.lock().unwrap() = true;
        gate.1.notify_all();
        let _ = f.finish();
        assert!(f.wait_closed(Duration::from_secs(30)));
    }
}
