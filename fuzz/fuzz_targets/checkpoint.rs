//! Fuzz target `checkpoint`; what it feeds and asserts: `engine_fuzz::checkpoint`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::checkpoint::run(data));
