//! Fuzz target `snapshot`; what it feeds and asserts: `engine_fuzz::snapshot`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::snapshot::run(data));
