//! Fuzz target `demo`; what it feeds and asserts: `engine_fuzz::demo`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::demo::run(data));
