//! Fuzz target `server_msg`; what it feeds and asserts: `engine_fuzz::server_msg`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| engine_fuzz::server_msg::run(data));
