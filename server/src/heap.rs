//! The live heap: bytes allocated and not yet freed, when the binary installs a counting
//! allocator (`server` and `soak` do) and registers it with [`set_probe`]. Resident memory (RSS)
//! also counts what the allocator keeps after frees (fragmentation, arenas, high-water marks), so
//! it rises in steps under connection churn without anything leaking; the live heap only grows
//! when something is kept. The soak judges memory growth on it, and `/metrics` exports it.

use std::sync::OnceLock;

static PROBE: OnceLock<fn() -> usize> = OnceLock::new();

/// Registers the allocator's live-bytes counter (the first registration wins).
pub fn set_probe(probe: fn() -> usize) {
    let _ = PROBE.set(probe);
}

/// Live heap bytes, if a counting allocator is registered.
pub fn live_bytes() -> Option<u64> {
    PROBE.get().map(|f| f() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_registered_probe_is_read() {
        fn probe() -> usize {
            12_345
        }
        set_probe(probe);
        assert_eq!(live_bytes(), Some(12_345));
    }
}
