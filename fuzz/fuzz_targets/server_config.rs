//! Fuzz target `server_config`; what it feeds and asserts: `engine_fuzz::server_config`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::server_config::run(data));
